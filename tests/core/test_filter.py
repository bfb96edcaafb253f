"""The pose filter: dead reckoning with an honest covariance, fixes, the heading found between
two fixes, outliers rejected."""

from __future__ import annotations

import itertools
import json
import math

import numpy as np

from ionet.core.filter import Fix, PoseFilter, StrideNoise
from ionet.core.integrate import integrate

NOISE = StrideNoise(length_rel=0.1, heading=0.01, bias0=0.003)


def walk(f: PoseFilter, dl: list[float], dpsi: list[float]) -> list[tuple[float, float]]:
    out = []
    for length, turn in zip(dl, dpsi, strict=True):
        f.step(length, turn, 0.1, NOISE, True)
        out.append((f.x, f.y))
    return out


def test_without_fixes_the_mean_is_the_integration_and_the_covariance_grows() -> None:
    rng = np.random.default_rng(0)
    dl, dpsi = rng.uniform(0.05, 0.15, 300), rng.normal(0, 0.02, 300)
    f = PoseFilter()
    traces = []
    for length, turn in zip(dl, dpsi, strict=True):
        f.step(float(length), float(turn), 0.1, NOISE, True)
        traces.append(f.cov()[0] + f.cov()[2])
    ref = integrate(np.arange(300), dl, dpsi)
    np.testing.assert_allclose([f.x, f.y, f.psi], [*ref.xy[-1], ref.psi[-1]], rtol=1e-12)
    assert all(b > a for a, b in itertools.pairwise(traces)) and f.frame == "local"
    still = PoseFilter()
    still.step(0.0, 0.0, 0.1, NOISE, False)
    assert still.cov() == (0.0, 0.0, 0.0)  # a still stride adds no position noise


def test_two_fixes_find_the_heading_and_later_fixes_shrink_the_uncertainty() -> None:
    f = PoseFilter()  # the local frame faces +x; the walk really goes north-east
    truth = np.array([[10.0, 20.0]]) + np.outer(np.arange(1, 601) * 0.1, [0.6, 0.8])
    rng = np.random.default_rng(1)
    errors = []
    for k in range(600):
        f.step(0.1, 0.0, 0.1, NOISE, True)
        if k % 100 == 0:
            fx, fy = truth[k] + rng.normal(0, 1.0, 2)
            assert f.fix(Fix(0.0, float(fx), float(fy), 1.0))
        errors.append(math.hypot(f.x - truth[k, 0], f.y - truth[k, 1]))
    assert f.frame == "world" and f.aligned and f.used == 6
    assert abs(f.psi - math.atan2(0.8, 0.6)) < 0.1
    assert max(errors[150:]) < 3.0 and errors[99] > 5.0  # unaligned until the second fix
    assert f.sigma_heading() < 0.3 and f.cov()[0] < 4.0  # was pi before the second fix


def test_after_one_fix_the_pose_holds_there_as_the_circle_walked_grows() -> None:
    """One fix and no heading: the walker is somewhere on a circle of the distance walked
    around it, so the pose is the fix and the covariance that circle's, both axes alike."""
    f = PoseFilter()
    f.step(0.1, 0.0, 0.1, NOISE, True)
    f.fix(Fix(0.0, 100.0, 50.0, 2.0))
    spreads = []
    for _ in range(4):
        walk(f, [0.1] * 50, [0.0] * 50)
        cxx, _, cyy = f.cov()
        spreads.append((cxx, cyy))
    assert math.hypot(f.x - 100.0, f.y - 50.0) < 0.2 and not f.aligned
    assert f.sigma_heading() > 3.0
    r2 = 20.0**2  # 200 strides of 0.1 m
    assert all(math.isclose(cxx, cyy, rel_tol=0.1) for cxx, cyy in spreads)
    assert r2 / 2 < spreads[-1][0] < r2  # the circle's r^2 / 2 and the strides' noise
    assert all(b[0] > a[0] for a, b in itertools.pairwise(spreads))
    again = PoseFilter.from_state(json.loads(json.dumps(f.state_dict())))
    assert again == f


def test_an_outlier_is_rejected_and_counted_and_the_track_does_not_jump() -> None:
    f = PoseFilter()
    for k in range(300):
        f.step(0.1, 0.0, 0.1, NOISE, True)
        if k in (0, 100, 200):
            assert f.fix(Fix(0.0, 0.1 * (k + 1), 0.0, 1.0))
    before = (f.x, f.y)
    assert not f.fix(Fix(0.0, f.x + 50.0, f.y, 3.0))  # 50 m off
    assert f.rejected == 1 and f.used == 3 and (f.x, f.y) == before


def test_a_fix_with_a_heading_aligns_at_once_and_the_state_round_trips() -> None:
    f = PoseFilter()
    walk(f, [0.1] * 50, [0.0] * 50)
    f.fix(Fix(0.0, 100.0, 50.0, 2.0, heading=math.pi / 2, sigma_heading=0.05))
    walk(f, [0.1] * 100, [0.0] * 100)
    assert f.aligned and abs(f.x - 100.0) < 1e-9 and abs(f.y - 60.0) < 1e-6
    again = PoseFilter.from_state(json.loads(json.dumps(f.state_dict())))
    assert again == f


def test_a_walker_whose_strides_the_model_shortens_gets_their_scale_from_fixes() -> None:
    """The truth walks 1 m/s east; the model says 0.8 m/s. With a scale prior, fixes every
    10 s teach the filter the walker's 1.25, and between them it walks the right length."""
    truth = np.outer(np.arange(1, 1201) * 0.1, [1.0, 0.0])
    rng = np.random.default_rng(2)
    errors = {}
    for scale0 in (0.0, 0.2):
        noise = StrideNoise(length_rel=0.05, heading=0.001, bias0=0.0, scale0=scale0)
        f, err = PoseFilter(), []
        for k in range(1200):
            f.step(0.08, 0.0, 0.1, noise, True)
            if k % 100 == 0:
                fx, fy = truth[k] + rng.normal(0, 0.5, 2)
                f.fix(Fix(0.0, float(fx), float(fy), 0.5))
            err.append(math.hypot(f.x - truth[k, 0], f.y - truth[k, 1]))
        errors[scale0] = float(np.mean(err[600:]))
        if scale0:
            assert abs(f.s - 1.25) < 0.05, f.s
        else:
            assert f.s == 1.0  # no prior: the scale is not a free state
    assert errors[0.2] < 0.5 * errors[0.0], errors


def test_a_state_saved_before_the_scale_loads_with_the_scale_fixed() -> None:
    f = PoseFilter()
    walk(f, [0.1] * 20, [0.01] * 20)
    old = f.state_dict()
    old["P"] = [old["P"][5 * i + j] for i in range(4) for j in range(4)]
    del old["s"]
    back = PoseFilter.from_state(json.loads(json.dumps(old)))
    assert back.P == f.P and back.s == 1.0 and back.cov() == f.cov()


def test_a_stride_propagates_the_covariance_as_the_jacobian_says() -> None:
    # The reference: F P F' + G Q G' in numpy, F the Jacobian of the stride's motion model.
    rng = np.random.default_rng(3)
    m = rng.normal(size=(5, 5))
    f = PoseFilter(psi=0.4, b=0.002, s=1.1, P=(m @ m.T * 0.01).ravel().tolist(), started=True)
    dl, dpsi, dt = 0.12, 0.03, 0.1
    p0, s0 = np.array(f.P).reshape(5, 5), f.s
    f.step(dl, dpsi, dt, NOISE, True)
    psi = 0.4 + dpsi - 0.002 * dt
    c, sn, big_l = math.cos(psi), math.sin(psi), s0 * dl
    jac = np.eye(5)
    jac[0, 2:] = -big_l * sn, big_l * sn * dt, dl * c
    jac[1, 2:] = big_l * c, -big_l * c * dt, dl * sn
    jac[2, 3] = -dt
    g_l, g_h = np.array([c, sn, 0.0]), np.array([-big_l * sn, big_l * c, 1.0])
    q = np.zeros((5, 5))
    var_l = (NOISE.length_rel * dl) ** 2 + NOISE.length_abs**2
    q[:3, :3] = np.outer(g_l, g_l) * var_l + np.outer(g_h, g_h) * NOISE.heading**2
    q[3, 3] = NOISE.bias_walk**2
    got = np.array(f.P).reshape(5, 5)
    np.testing.assert_allclose(got, jac @ p0 @ jac.T + q, rtol=1e-12, atol=1e-15)
    assert np.array_equal(got, got.T)
