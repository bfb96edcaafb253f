"""The pose CSV of `ionet replay` and `ionet bridge`: one row per pose, `moving` as 1 or 0."""

from __future__ import annotations

import asyncio
import csv
import io
from collections.abc import AsyncIterator, Mapping
from typing import Any

from ionet.pose_csv import COLUMNS, write_poses

POSE = {"type": "pose", "t": 0.1, "x": 1.5, "y": -0.25, "psi": 0.125, "attachment": "pocket"}


async def messages(*msgs: Mapping[str, Any]) -> AsyncIterator[Mapping[str, Any]]:
    for msg in msgs:
        yield msg


def test_rows_have_moving_last_as_1_or_0() -> None:
    out = io.StringIO()
    end = {"type": "end", "poses": 3}
    filt = {"cov": [0.5, -0.125, 0.25], "sigma_heading": 0.0625, "frame": "world"}
    sent = [
        {**POSE, "moving": True, **filt},
        {**POSE, "t": 0.2, "moving": False},
        {**POSE, "t": 0.3},
    ]
    got = asyncio.run(write_poses(messages(*sent, end), out, "test", prefix="rec,"))
    assert got == end
    rows = list(csv.DictReader(io.StringIO(f"recording,{COLUMNS}\n" + out.getvalue())))
    assert [r["moving"] for r in rows] == ["1", "0", "1"]  # no `moving` (older server): 1
    assert rows[0] == {
        "recording": "rec",
        "t": "0.1",
        "x": "1.5",
        "y": "-0.25",
        "psi": "0.125",
        "attachment": "pocket",
        "moving": "1",
        "cxx": "0.5",
        "cxy": "-0.125",
        "cyy": "0.25",
        "sigma_heading": "0.0625",
        "world": "1",
    }
    assert rows[1]["cxx"] == rows[1]["world"] == ""  # a server from before the filter
    assert COLUMNS.split(",")[:5] == ["t", "x", "y", "psi", "attachment"]  # older columns first
