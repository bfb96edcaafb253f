"""A whole recording's fixes in both directions: the Rauch-Tung-Striebel smoother over the
pose filter's strides (`POST /v1/trajectory` with `"smooth": true`).

The forward filter (core.filter) gives each stride's prediction and, after its fixes, its
update; the backward pass carries every later fix back to earlier strides:
C = P_k F' (P_{k+1|k})^-1, m_k^s = m_k + C (m_{k+1}^s - m_{k+1|k}),
P_k^s = P_k + C (P_{k+1}^s - P_{k+1|k}) C'. A stride whose state was set rather than
updated (the world frame placed at a fix before its heading is known, a stop taking back
strides) starts a new chain: nothing is carried across it. A batch-only pass, in numpy.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from ionet.core.filter import PSI, B, N, S, X, Y

if TYPE_CHECKING:  # the tracker records strides for this module: no import back at run time
    from ionet.core.tracker import Pose

JITTER = 1e-12  # added to a prediction's covariance so that a zero-variance one inverts


@dataclass(frozen=True)
class Stride:
    """One stride of the forward filter: its input (dl, dt), the predicted mean (x, y, psi,
    b, s) and covariance, the updated ones after its fixes, and whether its state was set."""

    dl: float
    dt: float
    prior: tuple[float, ...]
    prior_P: tuple[float, ...]
    post: tuple[float, ...]
    post_P: tuple[float, ...]
    reset: bool


def _jacobian(s: Stride) -> np.ndarray:
    psi, scale = s.prior[PSI], s.prior[S]
    c, sn = math.cos(psi), math.sin(psi)
    L = scale * s.dl
    F = np.eye(N)
    F[X, PSI], F[X, B], F[X, S] = -L * sn, L * sn * s.dt, s.dl * c
    F[Y, PSI], F[Y, B], F[Y, S] = L * c, -L * c * s.dt, s.dl * sn
    F[PSI, B] = -s.dt
    return F


def smooth(
    poses: list[Pose], strides: list[Stride], scales: Mapping[str, float] | None = None
) -> list[Pose]:
    """`poses` (one per stride, from the forward pass) with the smoothed means and
    covariances, each covariance times its pose's attachment's calibrated factor in
    `scales` (1 for one it does not name: `StrideNoise.smoothed_scale`)."""
    if not strides:
        return poses
    scales = scales or {}
    m = np.array(strides[-1].post)
    P = np.array(strides[-1].post_P).reshape(N, N)
    out = [_pose(poses[-1], m, P, scales.get(poses[-1].attachment, 1.0))]
    for k in range(len(strides) - 2, -1, -1):
        here, after = strides[k], strides[k + 1]
        m_k, P_k = np.array(here.post), np.array(here.post_P).reshape(N, N)
        if after.reset:
            m, P = m_k, P_k
        else:
            F = _jacobian(after)
            Pp = np.array(after.prior_P).reshape(N, N) + JITTER * np.eye(N)
            C = np.linalg.solve(Pp, F @ P_k).T  # P_k F' Pp^-1, Pp and P_k symmetric
            m = m_k + C @ (m - np.array(after.prior))
            P = P_k + C @ (P - Pp) @ C.T
        out.append(_pose(poses[k], m, P, scales.get(poses[k].attachment, 1.0)))
    return out[::-1]


def _pose(p: Pose, m: np.ndarray, P: np.ndarray, scale: float) -> Pose:
    cov = (scale * float(P[X, X]), scale * float(P[X, Y]), scale * float(P[Y, Y]))
    sigma = math.sqrt(max(scale * float(P[PSI, PSI]), 0.0))
    return replace(p, x=float(m[X]), y=float(m[Y]), psi=float(m[PSI]), cov=cov, sigma_heading=sigma)
