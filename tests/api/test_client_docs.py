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


def examples() -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", DOC.read_text(), flags=re.S | re.M)


def test_the_page_has_examples() -> None:
    assert len(examples()) == 3


@pytest.mark.parametrize("index", range(3))
def test_example_runs(server: Server, index: int, tmp_path: Path) -> None:
    script = tmp_path / f"example{index}.py"
    script.write_text(examples()[index])
    env = child_env({"IONET_WS": server.ws, "IONET_HTTP": server.http})
    done = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=120, env=env,
        cwd=tmp_path,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "poses" in done.stdout
    if index == 0:  # "a phone lying still": it stays put, held still from its first pose
        poses = [line for line in done.stdout.splitlines() if " s  x=" in line]
        assert poses and all(line.endswith("x=0.00 y=0.00 still") for line in poses)


def test_examples_pass_mypy_strict(tmp_path: Path) -> None:
    for i, code in enumerate(examples()):
        (tmp_path / f"example{i}.py").write_text(code)
    done = subprocess.run(
        [sys.executable, "-m", "mypy", "--strict", *map(str, sorted(tmp_path.glob("*.py")))],
        capture_output=True, text=True, timeout=300, cwd=tmp_path,
        env=child_env({"MYPYPATH": str(ROOT / "clients" / "python")}),
    )  # fmt: skip
    assert done.returncode == 0, done.stdout
