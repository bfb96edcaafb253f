"""The README's commands, run as written.

The "Use it" commands run in a scratch folder laid out like a checkout (`.venv/bin/ionet`
there runs this interpreter's `ionet`, `../shared` is the datasets' folder) against a real
`ionet serve`; only the port is changed from 8000 to a free one. `make` targets are
checked with `make -n` (running them would run this suite, or serve until stopped); the
evaluation command takes minutes and is covered by tests/evaluation.
"""

from __future__ import annotations

import csv
import json
import os
import re
import shlex
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from server_process import free_port, running

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def blocks(section: str, tag: str = "") -> list[list[str]]:
    """The commands (continuation lines joined) of each ```sh block in `## section` whose
    fence carries `tag` ("server": blocks that need a running service)."""
    body = README.split(f"## {section}\n", 1)[1].split("\n## ", 1)[0]
    fence = re.escape(f"```sh {tag}".rstrip())
    out = []
    for block in re.findall(fence + r"\n(.*?)```", body, re.S):
        joined = re.sub(r"\\\n\s*", " ", block)
        out.append([line.split("  #")[0].strip() for line in joined.splitlines() if line.strip()])
    return out


def env() -> dict[str, str]:
    path = os.pathsep.join([str(ROOT / "service"), str(ROOT / "clients" / "python")])
    return {**os.environ, "PYTHONPATH": path, "IONET_LOG_LEVEL": "warning"}


def checkout(tmp: Path, data: Path | None = None) -> Path:
    """A folder where the README's relative paths mean what they mean in a checkout."""
    work = tmp / "ionet"
    (work / ".venv" / "bin").mkdir(parents=True)
    ionet = work / ".venv" / "bin" / "ionet"
    ionet.write_text(f'#!/bin/sh\nexec {shlex.quote(sys.executable)} -m ionet.cli "$@"\n')
    ionet.chmod(0o755)
    if data is not None:
        (tmp / "shared").symlink_to(data.parent)
    return work


@pytest.fixture
def port(tmp_path: Path) -> Iterator[int]:
    free = free_port()
    cmd = [sys.executable, "-m", "ionet.cli", "serve", "--port", str(free)]  # the default host
    with running(cmd, tmp_path / "serve.log", f"http://127.0.0.1:{free}/readyz", env()):
        yield free


def test_use_it_commands_run_as_written(data_root: Path, tmp_path: Path, port: int) -> None:
    start, commands = blocks("Use it", "server")
    assert start == ["make run"]
    work = checkout(tmp_path, data_root)
    for command in commands:
        command = command.replace(":8000", f":{port}")
        done = subprocess.run(
            ["bash", "-c", command],
            cwd=work,
            env=env(),
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert done.returncode == 0, f"{command}\n{done.stdout[-2000:]}\n{done.stderr[-2000:]}"
    # Every output under out/ (git-ignored), none beside the checkout's files.
    assert sorted(p.name for p in work.iterdir()) == [".venv", "out"]
    assert sorted(p.name for p in (work / "out").iterdir()) == [
        "poses.json",
        "replayed.csv",
        "walk.csv",
    ]
    rest = json.loads((work / "out" / "poses.json").read_text())["poses"]
    with (work / "out" / "replayed.csv").open() as fh:
        replayed = [row for row in csv.reader(fh) if row and row[0] != "recording"]
    assert len(replayed) == len(rest) > 1000
    streamed = np.array([[float(v) for v in row[1:5]] for row in replayed])
    posted = np.array([[p["t"], p["x"], p["y"], p["psi"]] for p in rest])
    np.testing.assert_allclose(streamed, posted, rtol=0, atol=1e-6)


def test_make_targets_exist() -> None:
    targets = set(re.findall(r"^make (\w+)", README, re.M))
    assert {"run", "test"} <= targets
    for target in sorted(targets):
        done = subprocess.run(["make", "-n", target], cwd=ROOT, capture_output=True, timeout=60)
        assert done.returncode == 0, done.stderr


def test_help_commands_run(tmp_path: Path) -> None:
    (commands,) = blocks("Evaluate, train, export")
    helps = [c for c in commands if c.endswith("--help")]
    assert helps
    work = checkout(tmp_path)
    for command in helps:
        path = f"{work / '.venv' / 'bin'}{os.pathsep}{os.environ['PATH']}"  # `ionet`: the shim
        done = subprocess.run(
            ["bash", "-c", command],
            cwd=work,
            env={**env(), "PATH": path},
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert done.returncode == 0 and "usage: ionet" in done.stdout, command
