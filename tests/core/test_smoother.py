"""REST's smoothing: the track fitted onto every fix, filtered forward, smoothed back."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ionet.core.registry import ModelRegistry
from ionet.core.synthetic import synthesize
from ionet.core.tracker import track, trajectory_of
from ionet.core.with_fixes import FixPlan, absolute_ate, draw_fixes, smooth_track


def test_smoothing_puts_every_pose_in_the_world_frame_and_uses_later_fixes() -> None:
    registry = ModelRegistry.load()
    walk = synthesize("handheld", duration_s=180.0, seed=7)
    assert walk.gt is not None
    plain = track(registry, walk.t, walk.imu).poses
    # The app's world frame: the truth's, turned and moved away from the local one.
    plan = FixPlan(every_s=40.0, sigma_m=2.0)
    fixes = draw_fixes(walk.gt, plain[0].t, plain[-1].t, plan, walk.name)
    forward = track(registry, walk.t, walk.imu, fixes=fixes)
    smoothed = track(registry, walk.t, walk.imu, fixes=fixes, smoothed=True)
    assert {p.frame for p in smoothed.poses} == {"world"}
    assert smoothed.counters["fixes_used"] + smoothed.counters["fixes_rejected"] == len(fixes)

    def ate(poses: list) -> float:
        return absolute_ate(trajectory_of(poses), walk.gt, fixes[0].t)

    assert ate(smoothed.poses) < ate(forward.poses)
    # Smoothing also narrows the uncertainty between fixes, before the calibrated factor
    # widens it to what the smoothed poses' errors are (StrideNoise.smoothed_scale).
    mid = len(plain) // 2
    scale = registry.stride_noise[smoothed.poses[mid].attachment].smoothed_scale
    assert smoothed.poses[mid].cov[0] / scale < forward.poses[mid].cov[0]


def test_one_fix_gives_no_heading_to_smooth_with() -> None:
    registry = ModelRegistry.load()
    walk = synthesize("pocket", duration_s=30.0, seed=2)
    assert walk.gt is not None
    fixes = draw_fixes(walk.gt, 1.0, 2.0, FixPlan(every_s=60.0), walk.name)
    forward = track(registry, walk.t, walk.imu, fixes=fixes).poses
    assert track(registry, walk.t, walk.imu, fixes=fixes, smoothed=True).poses == forward


def test_the_calibrated_factor_widens_the_smoothed_covariance_alone() -> None:
    registry = ModelRegistry.load()
    walk = synthesize("handheld", duration_s=120.0, seed=3)
    assert walk.gt is not None
    plain = trajectory_of(track(registry, walk.t, walk.imu).poses)
    fixes = draw_fixes(walk.gt, plain.t[0], plain.t[-1], FixPlan(every_s=30.0), walk.name)
    noise = registry.stride_noise["handheld"]
    one = smooth_track(plain, fixes, replace(noise, smoothed_scale=1.0))
    three = smooth_track(plain, fixes, replace(noise, smoothed_scale=3.0))
    assert one is not None and three is not None
    assert np.array_equal(one.track.xy, three.track.xy)  # the means are the smoother's own
    assert np.allclose(three.cov, 3.0 * one.cov) and one.cov[:, 0].min() > 0
