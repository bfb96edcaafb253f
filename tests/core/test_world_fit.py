"""The world fit: a rotation and shift from the dead reckoning onto fixes, and how sure it is."""

from __future__ import annotations

import itertools
import math

import numpy as np

from ionet.core.with_fixes import _within
from ionet.core.world_fit import UNKNOWN_VAR, WorldFit


def test_one_fix_places_the_walker_at_the_fix_and_holds_the_circle_walked() -> None:
    fit = WorldFit()
    fit.add(0.0, 0.0, 100.0, 50.0, 3.0)
    x, y, (cxx, cxy, cyy) = fit.place(10.0, 0.0)
    assert fit.var == UNKNOWN_VAR and math.hypot(x - 100.0, y - 50.0) < 0.1
    # 10 m walked in a direction nobody knows: every point of that circle is inside 2 sigma.
    a = np.linspace(-math.pi, math.pi, 13)
    err = np.column_stack([100.0 + 10.0 * np.cos(a) - x, 50.0 + 10.0 * np.sin(a) - y])
    assert (_within(err, np.tile([cxx, cxy, cyy], (len(a), 1))) < 4.0).all()


def test_the_placement_is_the_mean_and_covariance_of_the_turned_point() -> None:
    """`place` against the moments of the point turned by angle errors drawn from the fit's
    variance (Monte Carlo), far from the tangent line's r^2 var."""
    fit = WorldFit()
    fit.add(0.0, 0.0, 0.0, 0.0, 3.0)
    fit.add(8.0, 0.0, 0.0, 8.0, 3.0)  # turned by 90 degrees, over a short baseline
    assert 0.1 < fit.var < 1.0
    x, y, cov = fit.place(30.0, 5.0)
    rng = np.random.default_rng(0)
    theta = fit.angle + rng.normal(0.0, math.sqrt(fit.var), 400_000)
    ux, uy = 30.0 - fit.local_c[0], 5.0 - fit.local_c[1]
    px = fit.world_c[0] + np.cos(theta) * ux - np.sin(theta) * uy
    py = fit.world_c[1] + np.sin(theta) * ux + np.cos(theta) * uy
    np.testing.assert_allclose([x, y], [px.mean(), py.mean()], atol=0.1)
    sample = np.cov(px, py)
    want = np.array([[cov[0], cov[1]], [cov[1], cov[2]]]) - fit.centre_var * np.eye(2)
    np.testing.assert_allclose(want, sample, rtol=0.02, atol=0.05)
    tangent = (ux * ux + uy * uy) * fit.var  # what a linearised rotation claims
    assert np.linalg.eigvalsh(sample).max() < 0.8 * tangent


def test_fixes_that_disagree_with_a_rigid_fit_widen_it() -> None:
    """Two fixes 40 m apart where the dead reckoning walked 30 m (it drifted): the fit's
    reduced chi-square scales the angle's and the centre's variances."""
    agree, drifted = WorldFit(), WorldFit()
    for fit, far in ((agree, 30.0), (drifted, 40.0)):
        fit.add(0.0, 0.0, 0.0, 0.0, 1.0)
        fit.add(30.0, 0.0, far, 0.0, 1.0)
    assert agree.var == 1.0 / (2 * 15.0**2) and agree.centre_var == 0.5
    chi2 = 2 * 5.0**2  # each fix 5 m from where the rigid fit puts it, sigma 1
    assert math.isclose(drifted.var, chi2 / (2 * 15.0**2)) and math.isclose(
        drifted.centre_var, chi2 / 2
    )


def test_fixes_spread_over_a_walk_give_the_rotation_and_its_sigma() -> None:
    rng = np.random.default_rng(0)
    turn = 1.2
    c, s = math.cos(turn), math.sin(turn)
    fit, sigmas = WorldFit(), []
    for k in range(8):
        lx, ly = 6.0 * k, 2.0 * math.sin(k)  # the dead reckoning's positions at the fixes
        wx, wy = 40.0 + c * lx - s * ly, -7.0 + s * lx + c * ly
        fit.add(lx, ly, wx + rng.normal(0, 1.0), wy + rng.normal(0, 1.0), 1.0)
        sigmas.append(math.sqrt(fit.var))
    assert abs(fit.angle - turn) < 3 * sigmas[-1] < 0.1
    assert all(b < a for a, b in itertools.pairwise(sigmas))  # shrinks
    x, y, _ = fit.place(42.0, 2.0 * math.sin(7))
    assert (
        math.hypot(
            x - (40.0 + c * 42.0 - s * 2 * math.sin(7)), y - (-7.0 + s * 42.0 + c * 2 * math.sin(7))
        )
        < 1.5
    )
