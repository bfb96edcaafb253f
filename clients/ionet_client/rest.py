"""`POST /v1/trajectory` from Python (standard library only)."""

from __future__ import annotations

import json
import urllib.error
import urllib.request
from typing import Any

import numpy as np


class TrajectoryError(RuntimeError):
    """The service refused the request; `status`, `code` and `message` say why."""

    def __init__(self, status: int, code: str, message: str) -> None:
        super().__init__(f"HTTP {status} {code}: {message}")
        self.status, self.code, self.message = status, code, message


def trajectory(
    base_url: str,
    samples: np.ndarray,
    attachment: str = "auto",
    initial: tuple[float, float, float] = (0.0, 0.0, 0.0),
    timeout: float = 300.0,
) -> dict[str, Any]:
    """Poses, segments, model and counters for rows [t, ax, ay, az, gx, gy, gz]."""
    x, y, psi = initial
    body = {
        "samples": np.asarray(samples, dtype=np.float64).tolist(),
        "attachment": attachment,
        "initial": {"x": x, "y": y, "psi": psi},
    }
    req = urllib.request.Request(
        base_url.rstrip("/") + "/v1/trajectory",
        data=json.dumps(body).encode(),
        headers={"Content-Type": "application/json"},
        method="POST",
    )
    try:
        with urllib.request.urlopen(req, timeout=timeout) as resp:
            return json.loads(resp.read())
    except urllib.error.HTTPError as err:
        detail = json.loads(err.read() or b"{}")
        raise TrajectoryError(err.code, detail.get("code", ""), detail.get("message", "")) from None
