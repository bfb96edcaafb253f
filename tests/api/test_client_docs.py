"""docs/client.md's examples run against a real server and pass `mypy --strict`."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import Server
from server_process import ROOT, child_env

DOC = ROOT / "docs" / "client.md"
# The package's own page (PyPI shows it): read apart from the repository, so self-contained.
PACKAGE_README = ROOT / "clients" / "python" / "README.md"


def examples(doc: Path = DOC) -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", doc.read_text(), flags=re.S | re.M)


def test_the_page_has_examples() -> None:
    assert len(examples()) == 4


def run_example(code: str, server: Server, folder: Path) -> subprocess.CompletedProcess[str]:
    """An example as a user runs it: its own file, the server's URLs in the environment."""
    script = folder / "example.py"
    script.write_text(code)
    env = child_env({"IONET_WS": server.ws, "IONET_HTTP": server.http})
    return subprocess.run(
        [sys.executable, str(script)],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
        cwd=folder,
    )


@pytest.mark.parametrize("index", range(4))
def test_example_runs(server: Server, index: int, tmp_path: Path) -> None:
    done = run_example(examples()[index], server, tmp_path)
    assert done.returncode == 0, done.stderr
    assert "poses" in done.stdout
    if index == 0:  # "a phone lying still": it stays put, held still from its first pose
        poses = [line for line in done.stdout.splitlines() if " s  x=" in line]
        assert poses and all(line.endswith("x=0.00 y=0.00 still") for line in poses)
    if index == 3:  # the watcher saw every pose of the stream
        assert done.stdout.splitlines()[-1] == "29 poses watched", done.stdout


def test_the_package_readme_example_runs(server: Server, tmp_path: Path) -> None:
    (code,) = examples(PACKAGE_README)
    done = run_example(code, server, tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "29 poses streamed, 29 watched, 29 posted"


def test_the_package_readme_links_nothing_relative() -> None:
    targets = re.findall(r"\]\(([^)]*)\)", PACKAGE_README.read_text())
    assert all(t.startswith(("https://", "#")) for t in targets), targets


def test_examples_pass_mypy_strict(tmp_path: Path) -> None:
    for i, code in enumerate([*examples(), *examples(PACKAGE_README)]):
        (tmp_path / f"example{i}.py").write_text(code)
    done = subprocess.run(
        [sys.executable, "-m", "mypy", "--strict", *map(str, sorted(tmp_path.glob("*.py")))],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
        env=child_env({"MYPYPATH": str(ROOT / "clients" / "python")}),
    )
    assert done.returncode == 0, done.stdout
