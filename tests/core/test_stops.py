"""Stops in the evaluation: rests inserted into a walk, and drift while the truth stands still."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ionet.core.baselines.ionet_method import ionet
from ionet.core.baselines.still import still
from ionet.core.integrate import Trajectory
from ionet.core.labels import positions_at
from ionet.core.readers import find_recordings
from ionet.core.resample import resample_recording_segments
from ionet.core.stops import device_stills, insert_rests, rest_effect, still_drift, walk_times
from ionet.core.synthetic import synthesize


def test_inserted_rests_hold_the_truth_and_map_back_to_the_walk() -> None:
    walk = synthesize("pocket", duration_s=30.0, seed=1)
    assert walk.gt is not None
    rested, spans = insert_rests(walk, [10.0, 20.0], 5.0, None)
    assert len(rested.t) == len(walk.t) + 1000 and np.all(np.diff(rested.t) > 0)
    assert rested.gt is not None
    for t0, t1 in spans:
        p, _ = positions_at(rested.gt, np.linspace(t0, t1, 20))
        assert np.ptp(p, axis=0).max() < 1e-9  # standing still through the rest
    traj = Trajectory(t=rested.t, xy=np.zeros((len(rested.t), 2)), psi=np.zeros(len(rested.t)))
    back = walk_times(traj, spans)
    np.testing.assert_allclose(back.t, walk.t, atol=1e-9)
    after = int(np.searchsorted(walk.t, 20.0))  # the walk goes on where it was cut
    np.testing.assert_array_equal(rested.imu[-(len(walk.t) - after) :], walk.imu[after:])


def test_still_drift_counts_only_where_the_truth_stands_still() -> None:
    walk = synthesize("handheld", duration_s=20.0, seed=1)  # 2 s still at the start
    assert walk.gt is not None
    t = walk.t[::10]
    moved, minutes = still_drift(still(walk), walk.gt)
    assert moved == 0.0 and 0.0 < minutes < 2.5 / 60
    creeping = Trajectory(t=t, xy=np.column_stack([0.01 * t, 0 * t]), psi=0 * t)
    moved, minutes = still_drift(creeping, walk.gt)
    assert np.isclose(moved / minutes, 0.6, rtol=0.1)  # 1 cm/s is 0.6 m a minute


def test_standing_still_loses_nothing_to_the_rests() -> None:
    walk = synthesize("handheld", duration_s=40.0, seed=4)
    effect = rest_effect(still, walk, None)
    assert effect.added_m == (0.0, 0.0, 0.0)
    assert effect.ate_with_rests == effect.ate and effect.growth_pct == 0.0


def test_a_real_walk_with_three_rests_holds_them(data_root: Path) -> None:
    """Done when of the motion issue: each 20 s rest inserted into a real walk (the device's
    own still moments) adds at most 0.1 m, and the walk's ATE grows by at most 5 %."""
    recs = find_recordings(data_root / "oxiod" / "multi users" / "user2")
    walk = next(s for r in recs if r.name.endswith("/4") for s in resample_recording_segments(r))
    effect = rest_effect(lambda r: ionet(r, "true"), walk, device_stills([walk])[0])
    assert max(effect.added_m) <= 0.1
    assert effect.growth_pct <= 5.0
