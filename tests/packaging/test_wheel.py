"""The built wheel, installed into a fresh venv outside the repository, serves its own models.

Slow (builds a wheel, installs its dependencies from pip's cache or index): marked `packaging`.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import httpx
import numpy as np
import pytest

from ionet.core.synthetic import synthesize
from server_process import free_port, running

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.packaging


def clean_env() -> dict[str, str]:
    """No source tree on the path and no model directory: only what was installed."""
    drop = {"PYTHONPATH", "IONET_MODELS", "VIRTUAL_ENV"}
    return {k: v for k, v in os.environ.items() if k not in drop and not k.startswith("IONET_")}


def build_wheel(source: Path, out: Path) -> Path:
    """`pip wheel` of `source` with this interpreter's setuptools (no download needed)."""
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "-q",
            "--no-deps",
            "--no-build-isolation",
            "-w",
            str(out),
            str(source),
        ],
        check=True,
        capture_output=True,
        timeout=300,
    )
    (wheel,) = out.glob("*.whl")
    return wheel


def fresh_venv(where: Path, *requirements: str) -> Path:
    """A new venv at `where` with `requirements` pip-installed; its bin/ folder."""
    subprocess.run([sys.executable, "-m", "venv", str(where)], check=True, timeout=120)
    bin_dir = where / "bin"
    subprocess.run(
        [bin_dir / "pip", "install", "-q", "--disable-pip-version-check", *requirements],
        check=True,
        cwd=where,
        env=clean_env(),
        timeout=900,
    )
    return bin_dir


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("wheel")
    wheel = build_wheel(ROOT, tmp / "dist")
    return fresh_venv(tmp / "venv", str(wheel))


def test_wheel_ships_every_file_of_models(installed: Path) -> None:
    code = (
        "import importlib.resources as r, json\n"
        "d = r.files('ionet.models')\n"
        "print(json.dumps(sorted(p.name for p in d.iterdir())))\n"
    )
    out = subprocess.run(
        [installed / "python", "-c", code],
        capture_output=True,
        text=True,
        env=clean_env(),
        cwd=installed,
        check=True,
    )
    checkpoints = {".pt", ".pth", ".ckpt"}
    shipped = {
        p.name for p in (ROOT / "models").iterdir() if p.is_file() and p.suffix not in checkpoints
    }
    assert "manifest.json" in shipped and set(json.loads(out.stdout)) >= shipped


def test_installed_serve_answers_readyz_and_rest(installed: Path, tmp_path: Path) -> None:
    port = free_port()
    cmd = [str(installed / "ionet"), "serve", "--host", "127.0.0.1", "--port", str(port)]
    base = f"http://127.0.0.1:{port}"
    env = {**clean_env(), "IONET_LOG_LEVEL": "warning"}
    with running(cmd, tmp_path / "serve.log", base + "/readyz", env, tmp_path, timeout=120):
        rec = synthesize("handheld", duration_s=10.0, seed=3)
        samples = np.column_stack([rec.t, rec.imu]).tolist()
        r = httpx.post(
            base + "/v1/trajectory", json={"samples": samples}, timeout=60, trust_env=False
        )
        assert r.status_code == 200, r.text
        body = r.json()
        assert len(body["poses"]) > 0
        models = httpx.get(base + "/v1/models", timeout=5, trust_env=False).json()
        assert models == json.loads((ROOT / "models" / "manifest.json").read_text())
        # The phone page ships in the wheel too (package data ionet.web).
        page = httpx.get(base + "/", timeout=5, trust_env=False)
        assert page.status_code == 200 and "ionet phone page" in page.text
        assert httpx.get(base + "/app.js", timeout=5, trust_env=False).status_code == 200


def test_installed_cli_explains_what_the_runtime_leaves_out(
    installed: Path, tmp_path: Path
) -> None:
    csv = tmp_path / "walk.csv"
    csv.write_text(
        "t,ax,ay,az,gx,gy,gz\n" + "".join(f"{i / 100},0,0,9.81,0,0,0\n" for i in range(300))
    )

    def ionet(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [installed / "ionet", *args],
            capture_output=True,
            text=True,
            env=clean_env(),
            cwd=tmp_path,
            timeout=120,
        )

    replay = ionet("replay", "--data", str(csv))  # the client is a distribution of its own
    assert replay.returncode == 1 and "Traceback" not in replay.stderr
    assert "pip install ./clients/python" in replay.stderr
    plots = ionet("evaluate", "--synthetic", "--method", "still", "--plots", str(tmp_path / "p"))
    assert plots.returncode == 1 and "Traceback" not in plots.stderr
    assert "pip install 'ionet[plots]'" in plots.stderr
    assert ionet("--version").stdout.strip() == "ionet 0.1.0"
