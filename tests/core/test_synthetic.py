"""Synthetic walks: sensors consistent with the track, plausible and distinct per attachment."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from numpy.lib.stride_tricks import sliding_window_view

from ionet.core.recording import ATTACHMENTS, GRAVITY
from ionet.core.synthetic import REST_S, synthesize, trajectory

G = np.array([0.0, 0.0, GRAVITY])


def skew(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def midpoints(x: np.ndarray) -> np.ndarray:
    """Values halfway between samples: 4-point cubic inside, 3-point quadratic at the ends."""
    m = np.empty((len(x) - 1, *x.shape[1:]))
    m[1:-1] = (-x[:-3] + 9 * x[1:-2] + 9 * x[2:-1] - x[3:]) / 16
    m[0] = (3 * x[0] + 6 * x[1] - x[2]) / 8
    m[-1] = (-x[-3] + 6 * x[-2] + 3 * x[-1]) / 8
    return m


def strapdown(
    t: np.ndarray,
    acc: np.ndarray,
    gyro: np.ndarray,
    r0: np.ndarray,
    v0: np.ndarray,
    p0: np.ndarray,
) -> np.ndarray:
    """Reference INS: RK4 on (R, v, p) with R' = R [w]x, v' = R f - g, p' = v.

    Fourth order (second order schemes drift ~0.5 m in 20 s on the swinging attachments, from
    coning), with R projected back onto SO(3) after each step.
    """
    h = t[1] - t[0]
    acc_mid, gyro_mid = midpoints(acc), midpoints(gyro)

    def rate(r: np.ndarray, v: np.ndarray, w: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, ...]:
        return r @ skew(w), r @ f - G, v

    r, v, p = r0.copy(), v0.copy(), p0.copy()
    out = [p]
    for k in range(len(t) - 1):
        k1 = rate(r, v, gyro[k], acc[k])
        k2 = rate(r + h / 2 * k1[0], v + h / 2 * k1[1], gyro_mid[k], acc_mid[k])
        k3 = rate(r + h / 2 * k2[0], v + h / 2 * k2[1], gyro_mid[k], acc_mid[k])
        k4 = rate(r + h * k3[0], v + h * k3[1], gyro[k + 1], acc[k + 1])
        r, v, p = (
            s + h / 6 * (a + 2 * b + 2 * c + d)
            for s, a, b, c, d in zip((r, v, p), k1, k2, k3, k4, strict=True)
        )
        u, _, vt = np.linalg.svd(r)
        r = u @ vt
        out.append(p)
    return np.array(out)


@pytest.mark.parametrize("attachment", ATTACHMENTS)
@pytest.mark.parametrize("seed", [0, 1])
def test_strapdown_of_noise_free_sensors_reproduces_the_track(attachment: str, seed: int) -> None:
    rec = synthesize(attachment, duration_s=20.0, seed=seed, noise=False)
    truth = trajectory(attachment, duration_s=20.0, seed=seed)
    assert rec.gt is not None and rec.path_length() > 10.0
    p = strapdown(rec.t, rec.acc, rec.gyro, truth.R[0], truth.v[0], truth.p[0])
    # Measured <= 2.5 mm over the 20 s (10-25 m) walk; an inconsistency shows as metres.
    assert np.linalg.norm(p[:, :2] - rec.gt.xy, axis=1).max() < 0.01
    np.testing.assert_allclose(p, truth.p, atol=0.01)


@pytest.mark.parametrize("attachment", ATTACHMENTS)
def test_standing_still_reads_gravity_only(attachment: str) -> None:
    clean = synthesize(attachment, duration_s=10.0, seed=3, noise=False)
    rest = clean.t < REST_S
    np.testing.assert_allclose(np.linalg.norm(clean.acc[rest], axis=1), GRAVITY, rtol=1e-12)
    assert np.all(clean.gyro[rest] == 0.0)
    noisy = synthesize(attachment, duration_s=10.0, seed=3)
    # Only the bias (0.05 m/s^2 per axis) and averaged-out white noise remain.
    assert abs(np.linalg.norm(noisy.acc[rest], axis=1).mean() - GRAVITY) < 0.3
    assert np.abs(noisy.gyro[rest].mean(axis=0)).max() < 0.02


def walking_stats(attachment: str, seed: int) -> dict[str, Any]:
    rec = synthesize(attachment, duration_s=60.0, seed=seed)
    truth = trajectory(attachment, duration_s=60.0, seed=seed)
    walk = rec.t > REST_S + 1.0
    vertical = np.einsum("nij,nj->ni", truth.R, rec.acc)[walk, 2]
    acc_norm = np.linalg.norm(rec.acc[walk], axis=1)
    spectrum = np.abs(np.fft.rfft(acc_norm - acc_norm.mean()))
    return {
        "vertical_std": float(vertical.std()),
        "gyro_mean": float(np.linalg.norm(rec.gyro[walk], axis=1).mean()),
        "up_in_device": rec.acc[walk].mean(axis=0) / GRAVITY,
        "acc_peak_hz": float(np.fft.rfftfreq(int(walk.sum()), 0.01)[spectrum.argmax()]),
    }


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_attachments_have_distinct_signatures(seed: int) -> None:
    s = {a: walking_stats(a, seed) for a in ATTACHMENTS}
    gait = ("handheld", "pocket", "handbag")
    # Trolley: no gait bounce.
    assert all(s["trolley"]["vertical_std"] < 0.05 * s[a]["vertical_std"] for a in gait)
    assert all(s[a]["vertical_std"] > 0.8 for a in gait)
    # Pocket and handbag swing: far more rotation than a hand holding the phone steady.
    assert s["pocket"]["gyro_mean"] > 2.5 * s["handheld"]["gyro_mean"]
    assert s["handbag"]["gyro_mean"] > 1.5 * s["handheld"]["gyro_mean"]
    # Where gravity sits in the phone: screen up (z) on the trolley, z and the pitched top (+y)
    # in the hand, along the phone's long axis (y) in a trouser pocket.
    assert s["trolley"]["up_in_device"][2] > 0.98
    up = s["handheld"]["up_in_device"]
    assert up[2] > 0.7 and 0.2 < up[1] < 0.7
    assert abs(s["pocket"]["up_in_device"][1]) > 0.9
    # Steps at 1.6 to 2 Hz dominate the handheld bounce.
    assert 1.55 < s["handheld"]["acc_peak_hz"] < 2.05


@pytest.mark.parametrize(("attachment", "tol"), [("trolley", 1e-3), ("handheld", 0.08)])
@pytest.mark.parametrize("seed", [0, 5])
def test_gyro_yaw_about_gravity_integrates_to_the_track_heading(
    attachment: str, tol: float, seed: int
) -> None:
    rec = synthesize(attachment, duration_s=60.0, seed=seed, noise=False)
    truth = trajectory(attachment, duration_s=60.0, seed=seed)
    assert rec.gt is not None
    up = truth.R[:, 2, :]  # world z in device coordinates
    yaw_rate = np.einsum("ni,ni->n", rec.gyro, up)
    yaw = np.concatenate([[0.0], np.cumsum((yaw_rate[1:] + yaw_rate[:-1]) / 2 * 0.01)])
    assert np.ptp(yaw) > 2.0  # the walk really turns
    # Track heading from 1 s chords on straight stretches: in a turn a phone held ahead of the
    # body legitimately moves along a tangent other than the walking direction. One second
    # spans about a stride, so the handheld sway mostly cancels; its wobble is the tolerance.
    chord = rec.gt.xy[100:] - rec.gt.xy[:-100]
    straight = np.linalg.norm(chord, axis=1) > 0.6
    straight &= np.ptp(sliding_window_view(truth.heading, 101), axis=1) < 1e-3
    assert straight.mean() > 0.1
    heading = np.arctan2(chord[:, 1], chord[:, 0])
    lag = np.exp(1j * (heading - yaw[50:-50]))[straight]
    assert np.abs(np.angle(lag / lag.mean())).max() < tol


def test_seed_determines_the_recording_and_noise_keeps_the_motion() -> None:
    a = synthesize("pocket", duration_s=15.0, seed=7)
    b = synthesize("pocket", duration_s=15.0, seed=7)
    c = synthesize("pocket", duration_s=15.0, seed=8)
    clean = synthesize("pocket", duration_s=15.0, seed=7, noise=False)
    assert a.gt is not None and b.gt is not None and c.gt is not None and clean.gt is not None
    assert np.array_equal(a.imu, b.imu) and np.array_equal(a.gt.xy, b.gt.xy)
    assert not np.allclose(a.gt.xy, c.gt.xy)
    assert np.array_equal(clean.gt.xy, a.gt.xy)
    residual = a.imu - clean.imu
    assert 0.0 < np.abs(residual).mean() < 0.2


def test_recording_metadata_and_sampling() -> None:
    rec = synthesize("handbag", duration_s=12.0, seed=4, rate_hz=200.0)
    assert (rec.name, rec.attachment, rec.source) == (
        "synthetic/handbag/seed4",
        "handbag",
        "synthetic",
    )
    assert len(rec.t) == 2401 and rec.duration == pytest.approx(12.0)
    assert np.allclose(np.diff(rec.t), 0.005)
    assert rec.gt is not None and np.array_equal(rec.gt.t, rec.t)
    assert np.isfinite(rec.imu).all()


def test_invalid_arguments_are_refused() -> None:
    with pytest.raises(ValueError, match="attachment"):
        synthesize("body")
    with pytest.raises(ValueError, match="positive"):
        synthesize("handheld", duration_s=0.0)
