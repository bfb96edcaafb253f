"""The per-device pipeline: streamed in any chunking it equals the batch path, bit for bit."""

from __future__ import annotations

import itertools
import json
from collections import deque
from dataclasses import replace

import numpy as np
import pytest

from ionet.core.filter import Fix
from ionet.core.late_fixes import StrideLog
from ionet.core.metrics import compare, score
from ionet.core.recording import Recording
from ionet.core.registry import ModelRegistry
from ionet.core.stops import insert_rests
from ionet.core.synthetic import synthesize
from ionet.core.tracker import (
    Drops,
    Pose,
    Tracker,
    WindowJob,
    classes_of,
    run_jobs,
    segments_of,
    track,
    trajectory_of,
)
from ionet.core.windows import windows_at


@pytest.fixture(scope="module")
def registry() -> ModelRegistry:
    return ModelRegistry.load()


@pytest.fixture(scope="module")
def walk() -> Recording:
    return synthesize("handheld", duration_s=25.0, seed=3)


def stream(tracker: Tracker, t: np.ndarray, x: np.ndarray, sizes: list[int]) -> list[Pose]:
    poses: list[Pose] = []
    bounds = np.cumsum([0, *sizes])
    for a, b in itertools.pairwise(bounds):
        jobs = tracker.push(t[a:b], x[a:b])
        poses += tracker.complete(
            jobs, run_jobs(tracker.registry, jobs), classes_of(tracker.registry, jobs)
        )
    return poses


def chunk_sizes(n: int, seed: int) -> list[int]:
    rng = np.random.default_rng(seed)
    sizes: list[int] = []
    while sum(sizes) < n:
        sizes.append(int(rng.integers(1, 40)))
    sizes[-1] -= sum(sizes) - n
    return sizes


def test_streaming_equals_batch(registry: ModelRegistry, walk: Recording) -> None:
    batch = track(registry, walk.t, walk.imu).poses
    streamed = stream(Tracker(registry), walk.t, walk.imu, chunk_sizes(len(walk.t), 0))
    assert len(streamed) == len(batch)
    assert [(p.t, p.x, p.y, p.psi) for p in streamed] == [(p.t, p.x, p.y, p.psi) for p in batch]
    assert [p.attachment for p in streamed] == [p.attachment for p in batch]


@pytest.mark.parametrize("start_s", [0.66, 1.37, 1000.25])
def test_which_windows_are_classified_does_not_depend_on_chunking(
    registry: ModelRegistry, start_s: float
) -> None:
    """The classifier scores every k-th window at a phase of the stream's clock: from its
    first sample, not from the first chunk that completes a window (which moves with the
    frames; a stream then switched attachment strides later than REST)."""
    rec = synthesize("handheld", duration_s=13.0, seed=7)
    t = start_s + rec.t
    batch = Tracker(registry)
    want = batch.complete(
        jobs := batch.push(t, rec.imu), run_jobs(registry, jobs), classes_of(registry, jobs)
    )
    streamed = Tracker(registry)
    got = stream(streamed, t, rec.imu, [10] * (len(t) // 10) + [len(t) % 10])
    assert streamed.state_dict()["phase"] == batch.state_dict()["phase"]
    assert [(p.t, p.x, p.y, p.psi, p.attachment) for p in got] == [
        (p.t, p.x, p.y, p.psi, p.attachment) for p in want
    ]


def test_a_pose_for_every_stride_from_the_start(registry: ModelRegistry, walk: Recording) -> None:
    result = track(registry, walk.t, walk.imu)
    poses, segments = result.poses, result.segments
    assert sum(result.windows.values()) == len(poses) == result.counters["windows"]
    assert len(poses) == (len(walk.t) - 1) // 10
    np.testing.assert_allclose([p.t for p in poses], walk.t[10::10][: len(poses)], atol=1e-9)
    assert segments[0][0] == poses[0].t and segments[-1][1] == poses[-1].t
    assert all(np.isfinite([p.x, p.y, p.psi]).all() for p in poses)


def test_override_wins(registry: ModelRegistry, walk: Recording) -> None:
    result = track(registry, walk.t, walk.imu, attachment="trolley")
    poses, segments = result.poses, result.segments
    assert {p.attachment for p in poses} == {"trolley"}
    assert segments == [(poses[0].t, poses[-1].t, "trolley")]


def test_initial_pose_is_the_origin_of_the_track(registry: ModelRegistry, walk: Recording) -> None:
    a = track(registry, walk.t[:400], walk.imu[:400]).poses
    b = track(registry, walk.t[:400], walk.imu[:400], initial=(5.0, -2.0, 0.0)).poses
    assert b[0].x - a[0].x == pytest.approx(5.0) and b[0].y - a[0].y == pytest.approx(-2.0)


def test_state_round_trip_resumes_identically(registry: ModelRegistry, walk: Recording) -> None:
    whole = stream(Tracker(registry), walk.t, walk.imu, [len(walk.t)])
    first = Tracker(registry)
    half = len(walk.t) // 2 + 3
    part1 = stream(first, walk.t[:half], walk.imu[:half], [half])
    resumed = Tracker.from_state(json.loads(json.dumps(first.state_dict())), registry)
    rest = len(walk.t) - half
    part2 = stream(resumed, walk.t[half:], walk.imu[half:], [rest])
    assert [(p.t, p.x, p.y) for p in part1 + part2] == [(p.t, p.x, p.y) for p in whole]


def test_gap_starts_a_new_segment_without_inventing_motion(
    registry: ModelRegistry, walk: Recording
) -> None:
    t = walk.t.copy()
    t[1000:] += 5.0  # the phone sent nothing for 5 s
    tracker = Tracker(registry)
    poses = stream(tracker, t, walk.imu, [len(t)])
    assert tracker.counters["segments"] == 2
    times = np.array([p.t for p in poses])
    assert not ((times > t[999]) & (times < t[1000])).any()
    # Both segments give a pose per stride of their own.
    assert len(poses) == (1000 - 1) // 10 + (len(t) - 1000 - 1) // 10


def test_new_segment_starts_one_at_the_next_sample_and_the_pose_carries_on(
    registry: ModelRegistry, walk: Recording
) -> None:
    tracker = Tracker(registry)
    assert tracker.resume_t is None
    first = stream(tracker, walk.t[:1000], walk.imu[:1000], [1000])
    assert tracker.resume_t == walk.t[999]
    tracker.new_segment()
    assert tracker.resume_t is None
    rest = stream(tracker, walk.t[1000:], walk.imu[1000:], [len(walk.t) - 1000])
    # No gap in time, yet a second segment: a pose per stride of its own, from where the
    # first one ended.
    assert tracker.counters["segments"] == 2 and len(rest) == (len(walk.t) - 1000 - 1) // 10
    assert np.hypot(rest[0].x - first[-1].x, rest[0].y - first[-1].y) < 0.5


def test_drops_are_counted(registry: ModelRegistry, walk: Recording) -> None:
    t, x = walk.t[:300].copy(), walk.imu[:300].copy()
    t[100] = t[99]  # duplicate
    t[200] = t[150]  # back in time
    x[250, 2] = np.nan
    tracker = Tracker(registry)
    stream(tracker, t, x, [300])
    c = tracker.counters
    assert (c["dropped_duplicate"], c["dropped_out_of_order"], c["dropped_nonfinite"]) == (1, 1, 1)
    assert c["samples"] == 297


def test_take_drops_gives_each_drop_once(registry: ModelRegistry, walk: Recording) -> None:
    t, x = walk.t[:300].copy(), walk.imu[:300].copy()
    t[100] = t[99]  # duplicate, in the first half
    x[250, 2] = np.nan  # in the second
    tracker = Tracker(registry)
    stream(tracker, t[:150], x[:150], [150])
    assert tracker.take_drops() == Drops(duplicate=1)
    assert tracker.take_drops() == Drops()
    stream(tracker, t[150:], x[150:], [150])
    resumed = Tracker.from_state(json.loads(json.dumps(tracker.state_dict())), registry)
    assert tracker.take_drops() == Drops(nonfinite=1)
    assert resumed.take_drops() == Drops()  # a resumed stream does not report old drops again
    assert Drops.of(tracker.counters) == Drops(duplicate=1, nonfinite=1)


def test_each_job_names_the_registry_model_of_its_attachment(
    registry: ModelRegistry, walk: Recording
) -> None:
    for attachment in (*registry.attachments, "auto"):
        jobs = Tracker(registry, attachment).push(walk.t[:400], walk.imu[:400])
        assert jobs and all(j.model == registry.odometry(j.attachment).name for j in jobs)


def _carried_walk() -> tuple[np.ndarray, np.ndarray]:
    """20 s in a hand, then 20 s on a trolley: the classifier's votes change the class."""
    a, b = synthesize("handheld", 20.0, seed=3), synthesize("trolley", 20.0, seed=4)
    return np.concatenate([a.t, b.t + a.t[-1] + 0.01]), np.vstack([a.imu, b.imu])


def test_one_model_names_its_windows_on_completion_as_the_cut_would(
    registry: ModelRegistry,
) -> None:
    """Where every attachment runs one model, the tracker names a window in `complete`, so a
    service runs the classifier beside the model, off its event loop. However late the
    completions come, and whatever the client sets meanwhile, the poses and their
    attachments are those of naming each window as it is cut (the tracker's other path,
    which per-attachment models need)."""
    assert registry.blind_model() is not None
    t, x = _carried_walk()
    overrides = {1500: "pocket", 2310: "auto"}  # sample index -> the client's choice
    deferred, inline = Tracker(registry), Tracker(registry)
    inline._blind = None  # the other path, on the same models
    late: deque[list[WindowJob]] = deque()
    got: list[Pose] = []
    want: list[Pose] = []
    for lo in range(0, len(t), 10):
        if lo in overrides:
            deferred.set_attachment(overrides[lo])
            inline.set_attachment(overrides[lo])
        jobs = inline.push(t[lo : lo + 10], x[lo : lo + 10])
        want += inline.complete(jobs, run_jobs(registry, jobs))
        late.append(deferred.push(t[lo : lo + 10], x[lo : lo + 10]))
        while len(late) > 7 or (late and lo + 10 >= len(t)):  # 0.7 s behind, then the rest
            jobs = late.popleft() + (late.popleft() if late else [])  # two frames' at once
            got += deferred.complete(jobs, run_jobs(registry, jobs), classes_of(registry, jobs))
    seen = [p.attachment for p in want]
    assert {"handheld", "pocket", "trolley"} <= set(seen)  # votes, an override, votes again
    assert [(p.t, p.x, p.y, p.psi, p.attachment, p.moving) for p in got] == [
        (p.t, p.x, p.y, p.psi, p.attachment, p.moving) for p in want
    ]
    assert deferred.counters == inline.counters
    assert deferred.state_dict() == inline.state_dict()
    assert deferred.take_switches() == inline.counters["attachment_switches"] >= 2
    assert deferred.take_switches() == 0  # each switch once


def test_windows_to_classify_want_their_votes(registry: ModelRegistry, walk: Recording) -> None:
    tracker = Tracker(registry)
    jobs = tracker.push(walk.t[:300], walk.imu[:300])
    assert any(j.classify for j in jobs) and {j.attachment for j in jobs} == {""}
    with pytest.raises(ValueError, match="to classify"):
        tracker.complete(jobs, run_jobs(registry, jobs))


def test_completing_out_of_order_is_refused(registry: ModelRegistry, walk: Recording) -> None:
    tracker = Tracker(registry)
    jobs = tracker.push(walk.t[:300], walk.imu[:300])
    with pytest.raises(ValueError, match="out of order"):
        tracker.complete(jobs[1:], np.zeros((len(jobs) - 1, 2)))


def test_segments_group_consecutive_attachments() -> None:
    poses = [Pose(float(i), 0, 0, 0, a) for i, a in enumerate("aabbba")]
    assert segments_of(poses) == [(0.0, 1.0, "a"), (2.0, 4.0, "b"), (5.0, 5.0, "a")]


@pytest.fixture(scope="module")
def biased() -> tuple[ModelRegistry, Recording]:
    """A registry with the gyro bias stage on for every attachment, and a walk that rests 10 s
    after its first second, whose gyro reads 20 mrad/s too much about its (vertical) z axis:
    0.5 rad of heading over 25 s."""
    reg = ModelRegistry.load()
    reg.bias_attachments = frozenset(reg.attachments)
    w, _ = insert_rests(synthesize("handheld", duration_s=25.0, seed=3), [1.0], 10.0, None)
    return reg, replace(w, gyro=w.gyro + np.array([0.0, 0.0, 0.02]))


@pytest.fixture(scope="module")
def unbiased() -> ModelRegistry:
    """The shipped models with the gyro bias stage off."""
    reg = ModelRegistry.load()
    reg.bias_attachments = frozenset()
    return reg


def test_gyro_bias_streams_bit_for_bit_and_straightens_the_track(
    biased: tuple[ModelRegistry, Recording], unbiased: ModelRegistry
) -> None:
    reg, w = biased
    batch = track(reg, w.t, w.imu, attachment="handheld")
    tracker = Tracker(reg, "handheld")
    streamed = stream(tracker, w.t, w.imu, chunk_sizes(len(w.t), 1))
    assert [(p.t, p.x, p.y, p.psi) for p in streamed] == [
        (p.t, p.x, p.y, p.psi) for p in batch.poses
    ]
    assert batch.counters["bias_updates"] == tracker.counters["bias_updates"] >= 1
    assert w.gt is not None
    off = track(unbiased, w.t, w.imu, attachment="handheld")
    ate = {
        k: score(compare(trajectory_of(r.poses), w.gt)).ate
        for k, r in (("on", batch), ("off", off))
    }
    assert ate["on"] < 0.7 * ate["off"]


def test_gyro_bias_state_resumes_and_old_states_still_load(
    biased: tuple[ModelRegistry, Recording], unbiased: ModelRegistry
) -> None:
    reg, w = biased
    half = len(w.t) // 2 + 3
    for r, old in ((reg, False), (unbiased, True)):
        whole = stream(Tracker(r), w.t, w.imu, [len(w.t)])
        first = Tracker(r)
        part1 = stream(first, w.t[:half], w.imu[:half], [half])
        state = json.loads(json.dumps(first.state_dict()))
        if old:  # a checkpoint written before verified-rest bias and the motion stage
            state["bias"] = {"params": {"block": 50}, "bias": [0.1, 0, 0], "pending": {}}
            state["tail_bias"] = state["tail"]
            del state["motion"]
        resumed = Tracker.from_state(state, r)
        part2 = stream(resumed, w.t[half:], w.imu[half:], [len(w.t) - half])
        assert [(p.t, p.x, p.y) for p in part1 + part2] == [(p.t, p.x, p.y) for p in whole]


def test_window_and_stride_come_from_the_served_models() -> None:
    registry = ModelRegistry.load()
    assert (Tracker(registry).window, Tracker(registry).stride) == (
        registry.odometry("handheld").window,
        registry.odometry("handheld").stride,
    )
    other = next(m for m in registry.models.values() if m not in registry.served())
    registry.defaults["pocket"] = other.name
    other.stride *= 2
    with pytest.raises(ValueError, match="differ in"):
        Tracker(registry)
    other.stride //= 2
    other.offset = 10
    with pytest.raises(ValueError, match="other than the last stride"):
        Tracker(registry)


def rest(seconds: float, up: tuple[float, ...], seed: int = 0, noise: float = 0.02) -> np.ndarray:
    """A phone lying still: gravity along `up`, a gyro bias and sensor-like noise [n, 6]
    (`noise` 0.04: quiet but not hushed, core.motion)."""
    rng = np.random.default_rng(seed)
    n = int(seconds * 100)
    u = np.asarray(up) / np.linalg.norm(up)
    acc = 9.81 * u + rng.normal(scale=0.05, size=3) + rng.normal(scale=noise, size=(n, 3))
    gyro = rng.normal(scale=0.01, size=3) + rng.normal(scale=3e-3, size=(n, 3))
    return np.hstack([acc, gyro])


@pytest.mark.parametrize("up", [(0, 0, 1), (0, 1, 0), (0.3, 0.5, 0.8)], ids=str)
def test_a_phone_at_rest_stays_put_in_every_attachment(registry: ModelRegistry, up) -> None:
    x = rest(60.0, up)
    t = np.arange(len(x)) / 100.0
    for attachment in ("auto", *registry.attachments):
        result = track(registry, t, x, attachment)
        end = result.poses[-1]
        assert np.hypot(end.x, end.y) < 0.2 and abs(end.psi) < 1e-9, attachment
        assert np.mean([p.moving for p in result.poses]) <= 0.05
        assert result.counters["attachment_switches"] == 0
        if attachment == "auto":  # a resting phone is not called a trolley
            assert {p.attachment for p in result.poses} == {registry.attachments[0]}


@pytest.mark.parametrize("noise", [0.02, 0.04], ids=["hushed", "quiet"])
def test_the_network_alone_holds_a_phone_at_rest(noise: float) -> None:
    """The second line: with the motion detector off, the network's own length at rest is
    under the model's floor (rest_floor_mps), while a walk's strides keep their length."""
    alone = ModelRegistry.load()
    alone.motion_params = None
    for k, up in enumerate([(0, 0, 1), (0, 1, 0), (0.3, 0.5, 0.8), (-0.6, 0.1, -0.8)]):
        x = rest(60.0, up, seed=k, noise=noise)
        for attachment in alone.attachments:
            end = track(alone, np.arange(len(x)) / 100.0, x, attachment).poses[-1]
            assert np.hypot(end.x, end.y) < 0.05, (up, attachment)
    model = alone.model(alone.defaults["handheld"])
    walk = synthesize("handheld", duration_s=25.0, seed=3)
    raw = model.predict(windows_at(walk.imu, np.arange(200, len(walk.t), 10)))
    assert model.spec.rest_floor_mps > 0 and np.mean(raw[:, 0] == 0.0) < 0.01


def with_rest(
    walk: Recording, cut: int, up: tuple[float, ...] | None = None, noise: float = 0.02
) -> tuple[np.ndarray, np.ndarray]:
    """The times and samples of the walk with a 20 s rest at `cut`, at the walk's attitude
    there by default."""
    x = walk.imu
    up = up or tuple(x[cut - 50 : cut, :3].mean(axis=0))
    x = np.vstack([x[:cut], rest(20.0, up, noise=noise), x[cut:]])
    return np.arange(len(x)) / 100.0, x


@pytest.mark.parametrize("noise", [0.02, 0.04])
def test_a_rest_holds_the_pose_and_the_attachment_bit_for_bit_streamed(
    registry: ModelRegistry, walk: Recording, noise: float
) -> None:
    cut = 1500
    t, x = with_rest(walk, cut, noise=noise)
    batch = track(registry, t, x, "auto")
    streamed = stream(Tracker(registry, "auto"), t, x, chunk_sizes(len(t), 2))
    assert streamed == batch.poses
    during = [p for p in batch.poses if cut / 100 + 1.0 < p.t < cut / 100 + 20.0]
    before = next(p for p in reversed(batch.poses) if p.t <= cut / 100)
    assert not any(p.moving for p in during)
    assert {p.attachment for p in during} == {before.attachment}
    assert len({(p.x, p.y, p.psi) for p in during}) == 1  # held exactly
    assert batch.counters["still_strides"] >= len(during)


def test_the_motion_state_resumes_mid_rest(registry: ModelRegistry) -> None:
    x = rest(10.0, (0, 0, 1))
    t = np.arange(len(x)) / 100.0
    whole = stream(Tracker(registry), t, x, [len(t)])
    first = Tracker(registry)
    part1 = stream(first, t[:503], x[:503], [503])
    resumed = Tracker.from_state(json.loads(json.dumps(first.state_dict())), registry)
    part2 = stream(resumed, t[503:], x[503:], [len(t) - 503])
    assert part1 + part2 == whole
    assert resumed.motion is not None and resumed.motion.still


def test_a_stop_takes_back_the_length_of_the_strides_its_tests_found_quiet(
    registry: ModelRegistry, walk: Recording
) -> None:
    t, x = with_rest(walk, 1500, noise=0.04)  # seen after two quiet strides, not at once
    tracker = Tracker(registry, "handheld")
    jobs = tracker.push(t, x)
    poses = tracker.complete(jobs, run_jobs(registry, jobs), classes_of(registry, jobs))
    k = next(i for i, j in enumerate(jobs) if j.settled and j.t > 15.0)
    n, part = divmod(jobs[k].settled, 10)  # whole strides, and samples of the one before
    assert n >= 1 and not poses[k].moving and all(p.moving for p in poses[k - n : k])
    begun, end = poses[k - n - 2], poses[k - n - 1]  # the stride the rest began in
    w = part / 10
    want = (end.x - w * (end.x - begun.x), end.y - w * (end.y - begun.y))
    assert np.allclose((poses[k].x, poses[k].y), want, rtol=0, atol=1e-12)
    assert np.hypot(poses[k - 1].x - poses[k].x, poses[k - 1].y - poses[k].y) > 0.01
    # The rest began at sample `cut`: what the strides over it walked is all taken back.
    assert abs(poses[k].t - 0.1 * (n + 1) - part / 100 - 15.0) < 0.03


def test_after_a_rest_the_model_sees_the_walk_of_before_unless_the_phone_was_put_down(
    registry: ModelRegistry, walk: Recording
) -> None:
    cut = 1500
    for up, spliced in ((None, True), ((0.0, 0.0, 1.0), False)):  # held as before; put flat
        t, x = with_rest(walk, cut, up)
        jobs = Tracker(registry, "handheld").push(t, x)
        ends = np.rint(np.array([j.t for j in jobs]) * 100).astype(int)
        go = next(
            i
            for i, j in enumerate(jobs)
            if i and j.moving and not jobs[i - 1].moving and j.t > cut / 100 + 10
        )
        raw = [x[e - 199 : e + 1].astype(np.float32) for e in ends[go : go + 25]]
        seen = [j.window for j in jobs[go : go + 25]]
        assert np.array_equal(seen[20], raw[20])  # the rest has left the window
        if not spliced:
            assert all(np.array_equal(a, b) for a, b in zip(seen, raw, strict=True))
            continue
        assert np.array_equal(seen[0][-10:], raw[0][-10:])  # the new stride's own samples
        # The walk before the stop: at least MIN_GAIT of its last rows (the stop's window held
        # 200, less its quiet ones).
        walked = [x[g - 150 : g].astype(np.float32) for g in range(cut - 40, cut + 41)]
        assert any(np.array_equal(seen[0][-160:-10], w) for w in walked)


def test_the_gait_after_a_rest_resumes_mid_set_off(
    registry: ModelRegistry, walk: Recording
) -> None:
    t, x = with_rest(walk, 1500)
    whole = stream(Tracker(registry), t, x, [len(t)])
    go = 1500 + 2000 + 50  # 0.5 s after the rest
    first = Tracker(registry)
    part1 = stream(first, t[:go], x[:go], [go])
    assert first.gait.resumed  # mid splice
    resumed = Tracker.from_state(json.loads(json.dumps(first.state_dict())), registry)
    assert part1 + stream(resumed, t[go:], x[go:], [len(t) - go]) == whole


def test_fixes_stream_bit_for_bit_as_in_one_batch(registry: ModelRegistry, walk: Recording) -> None:
    """Fixes interleaved at random frame boundaries, each sent before its time arrives, give
    the batch's poses (REST's)."""
    rng = np.random.default_rng(5)
    fixes = [
        Fix(float(t), float(rng.normal(0, 20)), float(rng.normal(0, 20)), 3.0)
        for t in (2.0, 9.5, 16.0, 22.0)
    ]
    batch = track(registry, walk.t, walk.imu, fixes=fixes)
    assert batch.counters["fixes_used"] + batch.counters["fixes_rejected"] == 4
    for seed in range(3):
        tracker, pending, poses = Tracker(registry), list(fixes), []
        bounds = np.cumsum([0, *chunk_sizes(len(walk.t), seed)])
        for a, b in itertools.pairwise(bounds):
            while pending and pending[0].t >= walk.t[a] and rng.random() < 0.5:
                tracker.add_fix(pending.pop(0))  # sent early, at a random frame boundary
            while pending and pending[0].t <= walk.t[b - 1]:
                tracker.add_fix(pending.pop(0))  # at the latest with its time's samples
            jobs = tracker.push(walk.t[a:b], walk.imu[a:b])
            poses += tracker.complete(jobs, run_jobs(registry, jobs), classes_of(registry, jobs))
        assert poses == batch.poses
    world = [p for p in batch.poses if p.t >= 2.0]
    assert {p.frame for p in world} == {"world"} and batch.poses[0].frame == "local"


def test_a_late_fix_is_applied_at_its_own_time_as_the_batch_applies_it(
    registry: ModelRegistry, walk: Recording
) -> None:
    """Fixes that arrive 0.5-7.5 s after their time, at random frame boundaries: from each
    arrival on the stream's poses are the batch's that knew every fix from the start."""
    rng = np.random.default_rng(7)
    fixes = [
        Fix(float(t), float(rng.normal(0, 20)), float(rng.normal(0, 20)), 3.0)
        for t in (2.0, 9.5, 16.0, 22.0)
    ]
    delays = (0.5, 3.0, 7.5, 1.0)
    batch = track(registry, walk.t, walk.imu, fixes=fixes).poses
    for seed in range(3):
        tracker, poses, last = Tracker(registry), [], 0
        pending = sorted((f.t + d, k) for k, (f, d) in enumerate(zip(fixes, delays, strict=True)))
        bounds = np.cumsum([0, *chunk_sizes(len(walk.t), seed)])
        for a, b in itertools.pairwise(bounds):
            while pending and pending[0][0] <= walk.t[a]:
                tracker.add_fix(fixes[pending.pop(0)[1]])  # the 22 s fix before the 16 s one
                last = len(poses)
            jobs = tracker.push(walk.t[a:b], walk.imu[a:b])
            poses += tracker.complete(jobs, run_jobs(registry, jobs), classes_of(registry, jobs))
        assert not pending and poses[last:] == batch[last:] and poses[:last] != batch[:last]
        assert tracker.counters["fixes_used"] + tracker.counters["fixes_rejected"] == 4


def test_a_fix_older_than_the_kept_strides_waits_for_the_next_stride(
    registry: ModelRegistry, walk: Recording
) -> None:
    tracker = Tracker(registry)
    tracker.log = StrideLog(20)  # 2 s of strides kept
    poses = stream(tracker, walk.t[:1500], walk.imu[:1500], [1500])
    tracker.add_fix(Fix(float(poses[-40].t), 5.0, 5.0, 1.0))  # 4 s back: too old
    assert tracker.counters["fixes_used"] == 0  # not re-run: it waits
    after = stream(tracker, walk.t[1500:], walk.imu[1500:], [len(walk.t) - 1500])
    assert tracker.counters["fixes_used"] == 1 and (after[0].x, after[0].y) == (5.0, 5.0)


def test_the_filter_and_its_pending_fixes_resume(registry: ModelRegistry, walk: Recording) -> None:
    fixes = [Fix(5.0, 1.0, 2.0, 2.0), Fix(20.0, 30.0, 5.0, 2.0)]
    whole = track(registry, walk.t, walk.imu, fixes=fixes).poses
    first = Tracker(registry)
    for f in fixes:
        first.add_fix(f)
    part1 = stream(first, walk.t[:1200], walk.imu[:1200], [1200])
    resumed = Tracker.from_state(json.loads(json.dumps(first.state_dict())), registry)
    assert resumed._fixes == fixes[1:]
    assert part1 + stream(resumed, walk.t[1200:], walk.imu[1200:], [len(walk.t) - 1200]) == whole
