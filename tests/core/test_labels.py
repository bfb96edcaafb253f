"""Polar labels, windows and integration: round trips on every real sequence."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ionet.core.integrate import Integrator, integrate
from ionet.core.labels import CENTRAL_OFFSET, LAST_OFFSET, polar_labels, positions_at
from ionet.core.readers import find_recordings
from ionet.core.recording import GroundTruth, Recording
from ionet.core.windows import WINDOW, make_windows, stride_ends, windows_at


@pytest.fixture(scope="module")
def recordings(data_root: Path) -> list[Recording]:
    return find_recordings(data_root)


def grid(rec: Recording) -> np.ndarray:
    return rec.t[0] + np.arange(int(rec.duration * 100)) / 100.0


def round_trip_error(rec: Recording, offset: int) -> float:
    """Largest distance between integrated labels and ground truth, as % of the path."""
    tg = grid(rec)
    ends = stride_ends(len(tg))
    lab = polar_labels(tg, rec.gt, ends, offset=offset)
    stop = ends - offset
    truth, ok = positions_at(rec.gt, tg[np.clip(stop, 0, None)])
    start, _ = positions_at(rec.gt, tg[[max(stop[0] - 10, 0)]])
    traj = integrate(tg[np.clip(stop, 0, None)], lab.dl, lab.dpsi, *start[0], lab.psi0)
    err = np.linalg.norm(traj.xy - truth, axis=1)[ok & lab.valid]
    return 100.0 * float(err.max()) / rec.path_length()


@pytest.mark.parametrize("offset", [LAST_OFFSET, CENTRAL_OFFSET])
def test_labels_integrate_back_to_ground_truth(recordings: list[Recording], offset: int) -> None:
    worst = {r.name: round_trip_error(r, offset) for r in recordings}
    assert len(worst) == 37
    assert max(worst.values()) < 1.0, sorted(worst.items(), key=lambda kv: -kv[1])[:3]


def test_vicon_glitches_do_not_become_labels(recordings: list[Recording]) -> None:
    rec = next(r for r in recordings if r.name == "oxiod/handheld/data1/3")
    tg = grid(rec)
    lab = polar_labels(tg, rec.gt, stride_ends(len(tg)))
    assert (~lab.valid).sum() > 0
    # A stride is 0.1 s: even running stays far below 0.5 m; jumps would not.
    assert np.abs(lab.dl).max() < 0.5


def test_standing_still_gives_zero_heading_change() -> None:
    t = np.arange(0, 20, 0.01)
    rng = np.random.default_rng(0)
    xy = np.where((t < 5)[:, None], 0.0, np.column_stack([t - 5, np.zeros_like(t)]))
    xy[t >= 10] = xy[t < 10][-1]  # walks 5 m along +x then stands still
    xy += rng.normal(0, 0.001, xy.shape)  # mm tracking jitter
    lab = polar_labels(t, GroundTruth(t, xy), stride_ends(len(t)))
    still = t[lab.ends] > 11
    assert np.isfinite(lab.dpsi).all()
    assert np.abs(lab.dpsi[still]).max() == 0.0
    assert lab.psi0 == pytest.approx(0.0, abs=0.05)


def test_windows_are_left_padded_with_first_sample() -> None:
    x = np.arange(300, dtype=np.float64)[:, None] * np.ones((1, 6))
    wins, ends = make_windows(x)
    assert wins.shape == (29, WINDOW, 6)
    assert ends[0] == 10 and ends[-1] == 290
    assert (wins[0, :190, 0] == 0).all() and wins[0, -1, 0] == 10
    np.testing.assert_array_equal(wins[-1, :, 0], np.arange(91, 291))
    np.testing.assert_array_equal(windows_at(x, np.array([199]))[0, :, 0], np.arange(200))


def test_integrator_in_chunks_equals_batch() -> None:
    rng = np.random.default_rng(1)
    dl, dpsi = rng.uniform(0, 0.2, 500), rng.normal(0, 0.1, 500)
    batch = integrate(np.arange(500), dl, dpsi, 1.0, 2.0, 0.5)
    it = Integrator(1.0, 2.0, 0.5)
    parts = [it.step(dl[a:b], dpsi[a:b]) for a, b in [(0, 7), (7, 250), (250, 500)]]
    np.testing.assert_array_equal(np.vstack([p[0] for p in parts]), batch.xy)
    np.testing.assert_array_equal(np.concatenate([p[1] for p in parts]), batch.psi)


def test_integration_is_the_papers_cartesian_projection() -> None:
    traj = integrate(np.arange(4), [1.0, 1.0, 1.0, 1.0], [0.0, np.pi / 2, np.pi / 2, np.pi / 2])
    np.testing.assert_allclose(traj.xy, [[1, 0], [1, 1], [0, 1], [0, 0]], atol=1e-12)
