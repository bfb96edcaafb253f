"""One binary frame layout: the service's `ionet.api.layout.frames` (numpy), the Python client's
`struct` copy (a distribution without numpy), the web page's `DataView` and docs/protocol.md
give the same bytes."""

from __future__ import annotations

import ast
import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from ionet.api.wire import layout
from ionet_client import wire as client_wire

ROOT = Path(__file__).resolve().parents[2]
# Times off any grid and IMU values float32 cannot hold: both encoders must round alike.
ROWS = np.column_stack(
    [1000.0 + np.arange(5) / 100 + 1e-7, np.random.default_rng(0).normal(0, 4, (5, 6))]
)


def test_client_struct_layout_is_the_wire_dtypes() -> None:
    assert client_wire.HEADER.size == layout.HEADER.itemsize == 8
    assert client_wire.RECORD.size == layout.RECORD.itemsize == 32
    assert client_wire.MAX_RECORDS == layout.MAX_RECORDS


@pytest.mark.parametrize("seq", [0, 7, 2**32 - 1, 2**32 + 3])
def test_client_frames_are_the_wire_encoding(seq: int) -> None:
    expected = layout.encode(seq, ROWS[:, 0], ROWS[:, 1:])
    assert client_wire.binary_frame(seq, ROWS) == expected
    assert client_wire.binary_frame(seq, ROWS[:0]) == layout.encode(seq, ROWS[:0, 0], ROWS[:0, 1:])


def test_frames_are_consecutive_encodings() -> None:
    # The load generator serialises a device's frames at once; each must be a frame alone.
    t, imu = ROWS[:4, 0], ROWS[:4, 1:]
    batch = layout.frames(2**32 - 1, t, imu, 2).tobytes()
    assert batch == layout.encode(2**32 - 1, t[:2], imu[:2]) + layout.encode(0, t[2:], imu[2:])


def test_protocol_doc_gives_the_wire_dtypes() -> None:
    doc = (ROOT / "docs" / "protocol.md").read_text()
    m = re.search(r"\(numpy: header `(\[.*?\])`, records\s+`(\[.*?\])`", doc, flags=re.S)
    assert m is not None, "docs/protocol.md lost its numpy dtypes"
    assert np.dtype(ast.literal_eval(m[1])) == layout.HEADER
    assert np.dtype(ast.literal_eval(m[2])) == layout.RECORD


@pytest.mark.skipif(shutil.which("node") is None, reason="no node to run clients/web/link.js")
def test_web_page_frames_are_the_wire_encoding() -> None:
    # link.js is a browser script: evaluated as one, its binaryFrame is the script's value.
    script = (
        "const fs = require('fs'), vm = require('vm');"
        "const encode = vm.runInThisContext("
        "  fs.readFileSync(process.argv[1], 'utf8') + '\\n;binaryFrame');"
        "const [seq, rows] = JSON.parse(fs.readFileSync(0, 'utf8'));"
        "process.stdout.write(Buffer.from(encode(seq, rows)).toString('hex'));"
    )
    link = ROOT / "clients" / "web" / "link.js"
    for seq in (5, 2**32 - 1):
        done = subprocess.run(
            ["node", "-e", script, str(link)],
            input=json.dumps([seq, ROWS.tolist()]),
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert done.returncode == 0, done.stderr
        assert bytes.fromhex(done.stdout) == layout.encode(seq, ROWS[:, 0], ROWS[:, 1:])
