"""The binary frame layout (docs/protocol.md): the one numpy definition, for the service, the
benchmarks and the tests.

Little-endian header `uint32 seq, uint16 count, uint16 flags=0`, then `count` records of
`float64 t` and 6 x `float32` (ax, ay, az, gx, gy, gz), 32 bytes each. The Python client is a
distribution of its own without numpy, and the service does not depend on it, so
`ionet_client.wire` writes the same layout with `struct`; tests/clients/test_wire_layout.py
holds it, and the web page's `binaryFrame` (clients/web/link.js), to these bytes.
"""

from __future__ import annotations

import numpy as np

HEADER = np.dtype([("seq", "<u4"), ("count", "<u2"), ("flags", "<u2")])
RECORD = np.dtype([("t", "<f8"), ("imu", "<f4", (6,))])
SEQ_MOD = 1 << 32
MAX_RECORDS = int(np.iinfo(HEADER["count"]).max)


def frame_dtype(count: int) -> np.dtype:
    """One whole frame of `count` records (numpy packs the fields: no padding)."""
    return np.dtype([("head", HEADER), ("records", RECORD, (count,))])


def frames(seq0: int, t: np.ndarray, imu: np.ndarray, count: int) -> np.ndarray:
    """Samples t [N] s, imu [N, 6] as frames of `count` records, seq counting from `seq0`
    (N a multiple of `count`); times stay float64, IMU values are rounded to float32."""
    n = len(t) // count if count else 1  # no samples: one empty frame
    out = np.zeros(n, frame_dtype(count))
    out["head"]["seq"] = (seq0 + np.arange(n)) % SEQ_MOD
    out["head"]["count"] = count
    out["records"]["t"] = np.reshape(t, (n, count))
    out["records"]["imu"] = np.reshape(imu, (n, count, 6))
    return out


def encode(seq: int, t: np.ndarray, imu: np.ndarray) -> bytes:
    """One binary frame of samples t [N] s, imu [N, 6]."""
    return frames(seq, t, imu, len(t)).tobytes()
