"""`pip install ./clients/python` in a fresh venv: the client alone, typed, without the service."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from test_wheel import ROOT, clean_env, fresh_venv

pytestmark = pytest.mark.packaging
SERVICE_ONLY = {"fastapi", "onnxruntime", "numpy", "uvicorn", "scipy", "matplotlib", "ionet"}


@pytest.fixture(scope="module")
def client_venv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("client")
    # A copy, so that building it leaves nothing in the checkout.
    source = shutil.copytree(
        ROOT / "clients" / "python",
        tmp / "src",
        ignore=shutil.ignore_patterns("build", "*.egg-info"),
    )
    return fresh_venv(tmp / "venv", str(source))


def test_installs_without_the_service_stack(client_venv: Path) -> None:
    listed = subprocess.run(
        [client_venv / "pip", "list", "--format=freeze"],
        capture_output=True,
        text=True,
        check=True,
        env=clean_env(),
    ).stdout
    names = {line.split("==")[0].lower() for line in listed.split()}
    assert {"ionet-client", "websockets", "httpx"} <= names
    assert names.isdisjoint(SERVICE_ONLY), names & SERVICE_ONLY
    done = subprocess.run(
        [client_venv / "python", "-c", "import ionet_client; print(ionet_client.__version__)"],
        capture_output=True,
        text=True,
        env=clean_env(),
        cwd=client_venv,
    )
    assert done.returncode == 0 and done.stdout.strip() == "0.1.0", done.stderr


def test_docs_examples_pass_mypy_strict_on_the_installed_package(
    client_venv: Path, tmp_path: Path
) -> None:
    doc = (ROOT / "docs" / "client.md").read_text()
    for i, code in enumerate(re.findall(r"^```python\n(.*?)^```", doc, flags=re.S | re.M)):
        (tmp_path / f"example{i}.py").write_text(code)
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "mypy",
            "--strict",
            "--python-executable",
            str(client_venv / "python"),
            *map(str, sorted(tmp_path.glob("*.py"))),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
        env=clean_env(),
    )
    assert done.returncode == 0, done.stdout
    assert "Success" in done.stdout
