"""`ionet replay` against the real server: a user CSV in, one CSV row per pose out."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from conftest import Server, replay, serve, walk


@pytest.mark.parametrize("binary", [False, True], ids=["json", "binary"])
def test_replay_writes_the_rest_poses(server: Server, tmp_path: Path, binary: bool) -> None:
    rows = walk("handheld", 5.0, seed=8)
    rows[:, 1:] = rows[:, 1:].astype(np.float32)  # so binary frames carry the same values
    out = tmp_path / "poses.csv"
    args = ["--out", str(out), "--frame", "7", *(["--binary"] if binary else [])]
    done = replay(server.ws, rows, tmp_path, *args)
    assert done.returncode == 0, done.stderr
    assert "user/walk: 50 poses, 0 dropped" in done.stderr
    with out.open() as f:
        got = list(csv.DictReader(f))
    rest = server.post("/v1/trajectory", json={"samples": rows.tolist()}).json()["poses"]
    assert [r["recording"] for r in got] == ["user/walk"] * 50
    assert [{k: float(r[k]) for k in "txy"} for r in got] == [
        {k: p[k] for k in "txy"} for p in rest
    ]
    assert [r["moving"] for r in got] == ["1" if p["moving"] else "0" for p in rest]


def test_a_paced_replay_shows_its_progress(tmp_path: Path) -> None:
    """On the default stream rate (1.5x real time after a 5 s burst) a 20 s walk takes ~10 s:
    a note says why up front, and progress lines come every 2 s."""
    rows = walk("handheld", 20.0, seed=9)
    with serve(tmp_path / "ionet.log", env={"IONET_STREAM_RATE": "1.5"}) as srv:
        done = replay(srv.ws, rows, tmp_path, "--out", str(tmp_path / "poses.csv"), timeout=120)
    assert done.returncode == 0, done.stderr
    lines = done.stderr.splitlines()
    assert "fair share" in lines[0] and "1.5x real time" in lines[0]
    progress = [line for line in lines if " of 20 s, " in line]
    assert progress, done.stderr
    assert lines[-1] == "user/walk: 200 poses, 0 dropped"
