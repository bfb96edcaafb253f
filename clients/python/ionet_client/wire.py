"""Encoding of sample frames (docs/protocol.md); samples are rows [t, ax, ay, az, gx, gy, gz].

Rows may be any sequence of 7 numbers per row, numpy arrays included (read via `tolist`).
The binary layout is the service's `ionet.api.wire.layout`, written here with `struct` so
that the client needs neither numpy nor the service (tests/clients/test_wire_layout.py holds
the two to the same bytes).
"""

from __future__ import annotations

import json
import struct
from collections.abc import Sequence
from typing import Any, Protocol, TypeAlias


class SupportsToList(Protocol):
    """Array-likes such as numpy arrays."""

    def tolist(self) -> Any: ...


Rows: TypeAlias = Sequence[Sequence[float]] | SupportsToList
HEADER = struct.Struct("<IHH")  # seq, count, flags
RECORD = struct.Struct("<d6f")  # t as float64, ax..gz as float32
MAX_RECORDS = 0xFFFF


def rows_of(samples: Rows) -> list[list[float]]:
    """`samples` as a list of 7-float rows; a ValueError names what is wrong."""
    rows = samples.tolist() if not isinstance(samples, Sequence) else samples
    try:
        out = [[float(v) for v in row] for row in rows]
    except TypeError:
        raise ValueError("samples must be [N, 7] rows [t, ax..gz] of numbers") from None
    if any(len(row) != 7 for row in out):
        raise ValueError("samples must be [N, 7] rows [t, ax..gz], some row has not 7 values")
    return out


def json_frame(seq: int, samples: Rows) -> str:
    """A text `imu` frame; values keep full float64 precision."""
    return json.dumps({"type": "imu", "seq": seq % (1 << 32), "samples": rows_of(samples)})


def binary_frame(seq: int, samples: Rows) -> bytes:
    """A binary frame: times stay float64, IMU values are rounded to float32."""
    rows = rows_of(samples)
    if len(rows) > MAX_RECORDS:
        raise ValueError(f"a binary frame holds at most {MAX_RECORDS} samples, got {len(rows)}")
    try:
        body = b"".join(RECORD.pack(*row) for row in rows)
    except OverflowError:  # beyond float32's range: the server would reject it anyway
        raise ValueError("an IMU value is out of float32 range") from None
    return HEADER.pack(seq % (1 << 32), len(rows), 0) + body
