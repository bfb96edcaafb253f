"""The world fit: a rotation and shift from the dead reckoning onto fixes, and how sure it is."""

from __future__ import annotations

import itertools
import math

import numpy as np

from ionet.core.world_fit import UNKNOWN_VAR, WorldFit


def test_one_fix_places_the_track_but_not_its_heading() -> None:
    fit = WorldFit()
    fit.add(0.0, 0.0, 100.0, 50.0, 3.0)
    x, y, var = fit.place(10.0, 0.0)
    assert (x, y) == (110.0, 50.0) and fit.var == UNKNOWN_VAR
    assert var > 100.0 * 9  # a circle of the walked distance: any direction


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
