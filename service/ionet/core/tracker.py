"""The per-device odometry pipeline shared by streaming, REST and `ionet evaluate`.

samples -> resampler (100 Hz grid) -> last `window` samples -> one window per `stride` new
samples -> motion detector (core.motion; still strides feed the gyro bias, core.bias) ->
attachment detector (held while still) -> the bias subtracted from the gyro (where the manifest
enables it) -> [model, run by the caller] -> no length and no turn while still -> heading drift
elimination (core.drift, where the manifest enables it) -> integration -> poses.

Inference is left to the caller (`push` returns jobs, `complete` takes their outputs, and the
classifier's votes on the jobs that ask for one: `classes_of`) so the service can batch
windows across devices; `track` runs the same steps on a whole recording.
Windows of a segment's first 2 s are left-padded with its first sample (see `core.windows`).
A gap in the samples (see `core.resample`) starts a new segment: the window refills from that
point, the pose carries on from where it was, and no motion is invented across the gap.
"""

from __future__ import annotations

import bisect
from collections import Counter, defaultdict
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from ionet.core.attachment import AttachmentDetector
from ionet.core.bias import GyroBias
from ionet.core.drift import DriftEliminator
from ionet.core.filter import Fix, PoseFilter, fit_onto
from ionet.core.gait import GaitSplice
from ionet.core.geodetic import FixFrame, GeoFix
from ionet.core.integrate import Trajectory
from ionet.core.late_fixes import LATE_S, StrideInput, StrideLog, copy_filter
from ionet.core.motion import MotionDetector
from ionet.core.packed import pack, unpack
from ionet.core.registry import ModelRegistry
from ionet.core.resample import Resampler
from ionet.core.smoother import Stride, smooth
from ionet.core.windows import windows_at

# Windows of grid samples held before the history is moved back to its last window - 1: a
# few seconds, so that the move is rare and a frame only writes its own rows.
_HISTORY_WINDOWS = 4


@dataclass
class Pose:
    """Device time of the stride's last sample; metres from the origin; psi radians CCW;
    `moving` False where the motion detector (core.motion) held the phone still; the
    position's covariance (cxx, cxy, cyy) m^2 and the heading's sigma (core.filter), in
    `frame` "local" (before the first fix) or "world"."""

    t: float
    x: float
    y: float
    psi: float
    attachment: str
    moving: bool = True
    cov: tuple[float, float, float] = (0.0, 0.0, 0.0)
    sigma_heading: float = 0.0
    frame: str = "local"


@dataclass
class WindowJob:
    """One stride's window, ready for the model named `model` (the registry's choice for
    `attachment`, the detector's, which its pose carries). Where every attachment runs the
    same model, the attachment is named in `complete` ("" until then), and `classify` says the
    window goes to the classifier too (`classes_of`): its vote is then wanted only after the
    model, so a service runs the classifier beside it, batched, off the event loop."""

    index: int
    t: float
    window: np.ndarray
    attachment: str
    model: str
    moving: bool = True  # False: held still, the model's output is not used
    settled: int = 0  # a stop just seen: grid samples before it that were still too (core.motion)
    classify: bool = False  # the classifier votes on this window too: `complete` wants it


@dataclass(frozen=True)
class Drops:
    """Samples dropped, and the gaps and attachment switches, over a span of a stream (a
    stream's come from `Tracker.take_drops`, its switches from `take_switches`)."""

    duplicate: int = 0
    out_of_order: int = 0
    nonfinite: int = 0
    gaps_sparse: int = 0
    switches: int = 0

    @classmethod
    def of(cls, counters: Mapping[str, int]) -> Drops:
        """The totals in a `Tracker.counters` mapping (also a REST answer's)."""
        return cls(
            counters["dropped_duplicate"],
            counters["dropped_out_of_order"],
            counters["dropped_nonfinite"],
            counters["gaps_sparse"],
            counters["attachment_switches"],
        )


NO_DROPS = Drops()


class Tracker:
    """One device's state: small and serialisable (`state_dict` / `from_state`)."""

    def __init__(
        self,
        registry: ModelRegistry,
        attachment: str = "auto",
        initial: tuple[float, float, float] = (0.0, 0.0, 0.0),
        record: bool = False,
    ) -> None:
        self.registry = registry
        # With `record`, every stride of the filter, for the smoother (core.smoother).
        self.strides: list[Stride] | None = [] if record else None
        served = registry.served()
        for model in served:
            if model.offset != 0:
                # Poses carry the time of the window's last sample: that needs last-stride labels.
                raise ValueError(f"{model.name} labels an interval other than the last stride")
        self.shape = registry.stream_shape()
        self.window, self.stride = self.shape.window, self.shape.stride
        classifier = registry.classifier
        # Only every k-th window is scored; a switch still needs `switch_windows` strides.
        self.every = classifier.every_strides if classifier else 1
        self.detector = AttachmentDetector(
            classes=classifier.classes if classifier else registry.attachments,
            switch_windows=-(-classifier.switch_windows // self.every) if classifier else 1,
        )
        self.detector.set_override(attachment)
        self._override = self.detector.override  # as of the next window cut
        # The model every window runs, where no class changes it: windows are then named in
        # `complete`, and overrides set meanwhile wait there for their window (index, value).
        self._blind = registry.blind_model() if classifier else None
        self._overrides: list[tuple[int, str | None]] = []
        self._moved = False  # a moving window has been cut: the detector has a class
        self.resampler = Resampler(self.shape.rate_hz)
        self.filter = PoseFilter(*initial)
        self._fixes: list[Fix] = []  # not yet due: applied at the first stride at their time
        self.fix_frame = FixFrame()  # the fixes' kind, and a geodetic frame's anchor
        self.drift = DriftEliminator(registry.drift_params)
        self.bias = GyroBias(registry.bias_params)
        params = registry.motion_params
        self.motion = MotionDetector(params) if params is not None else None
        # The last strides' inputs, to apply a late fix at its own time (core.late_fixes).
        self.log = StrideLog(round(LATE_S * self.shape.rate_hz / self.stride))
        # Poses (x, y, psi) after the last strides, as far back as a stop can take them (and
        # the one before, for the share of the stride the stop began in).
        self._trail: list[tuple[float, float, float]] = []
        self._trail_len = params.max_settle(self.stride) + 2 if params is not None else 0
        self.gait = GaitSplice(self.window, self.stride)
        self._segment = -1
        self._count = 0  # grid samples seen in the current segment
        # The segment's recent grid samples (at least its last window - 1): rows :_held of _buf.
        self._buf = np.empty((_HISTORY_WINDOWS * self.window, 6))
        self._held = 0
        self._phase: int | None = None  # which windows the classifier scores (see push)
        self._issued = 0  # jobs handed out
        self._completed = 0  # jobs integrated
        self._models: dict[str, str] = {}  # attachment -> model name, asked once each
        self._taken = self._drop_totals()  # as of the last take_drops
        self._switched = 0  # as of the last take_switches

    def set_attachment(self, value: str) -> None:
        """ "auto" returns to detection; any attachment overrides it from the next window."""
        self._override = self.detector.parse(value)
        if self._blind is not None and self._completed < self._issued:
            self._overrides.append((self._issued, self._override))  # named in `complete`
        else:
            self.detector.override = self._override

    def _overrides_until(self, index: int) -> None:
        """Apply the overrides set before window `index` was cut."""
        while self._overrides and self._overrides[0][0] <= index:
            self.detector.override = self._overrides.pop(0)[1]

    @property
    def counters(self) -> dict[str, int]:
        r = self.resampler
        return {
            "samples": r.accepted,
            "dropped_duplicate": r.dropped_duplicate,
            "dropped_out_of_order": r.dropped_out_of_order,
            "dropped_nonfinite": r.dropped_nonfinite,
            "segments": r.segments,
            "gaps_sparse": r.gaps_sparse,
            "windows": self._issued,
            "attachment_switches": self.detector.switches,
            "heading_corrections": self.drift.corrections,
            "bias_updates": self.bias.updates,
            "still_strides": self.motion.still_strides if self.motion else 0,
            "fixes_used": self.filter.used,
            "fixes_rejected": self.filter.rejected,
        }

    def _drop_totals(self) -> tuple[int, ...]:
        """The counts behind `Drops` that `push` makes, in its field order."""
        r = self.resampler
        return (r.dropped_duplicate, r.dropped_out_of_order, r.dropped_nonfinite, r.gaps_sparse)

    def take_drops(self) -> Drops:
        """What was dropped (and the gaps) since the previous call; the switches come from
        `take_switches` (`complete` makes them where it names the windows)."""
        now = self._drop_totals()
        if now == self._taken:
            return NO_DROPS  # the usual frame: nothing to build
        taken, self._taken = self._taken, now
        return Drops(*(a - b for a, b in zip(now, taken, strict=True)))

    def take_switches(self) -> int:
        """Attachment switches since the previous call."""
        taken, self._switched = self._switched, self.detector.switches
        return self._switched - taken

    def _model_for(self, attachment: str) -> str:
        name = self._models.get(attachment)
        if name is None:
            name = self._models[attachment] = self.registry.odometry(attachment).name
        return name

    @property
    def anchor(self) -> tuple[float, float] | None:
        """(lat, lon) of the world frame's origin where the fixes are geodetic (core.geodetic)."""
        anchor = self.fix_frame.anchor
        return None if anchor is None else (anchor[0], anchor[1])

    def add_fix(self, fix: Fix | GeoFix) -> None:
        """A position fix, applied after the first stride that ends at or after its time; one
        whose stride has passed, within LATE_S, by re-running the filter from before that
        stride (`_apply_late`); an older one after the next stride. A geodetic one is turned
        into metres at once; MixedFixes (a ValueError) for a fix of the other kind."""
        metric = self.fix_frame.metric(fix)
        if not self._apply_late(metric):
            bisect.insort(self._fixes, metric, key=lambda f: f.t)

    def push(self, t: np.ndarray, x: np.ndarray) -> list[WindowJob]:
        """Take raw samples t [N], x [N, 6]; return the windows whose strides they complete."""
        jobs: list[WindowJob] = []
        for chunk in self.resampler.push(t, x):
            if chunk.segment != self._segment:
                self._segment, self._count, self._held = chunk.segment, 0, 0
                if self.motion is not None:
                    self.motion.restart()
                self.gait.restart()
            if self._phase is None and len(chunk.t):
                # From the stream's first grid sample, which no chunking moves (the first
                # chunk with a window does move: that made streams differ from REST).
                self._phase = int(chunk.t[0] * self.shape.rate_hz / self.stride) % self.every
            m = len(chunk.x)
            hist = self._append(chunk.x)
            base = self._count + m - len(hist)  # segment index of hist[0]
            first = -(-max(self._count, self.stride) // self.stride) * self.stride
            ends = range(first, self._count + m, self.stride)
            if ends:
                jobs += self._cut(hist, ends, base, chunk.t[ends[0] - self._count :])
            self._count += m
        return jobs

    def _append(self, x: np.ndarray) -> np.ndarray:
        """Add grid samples to the segment's history; returns it [n, 6]. The history is one
        buffer filled in place (a frame copies 10 rows, not 200), moved back to its last
        window - 1 rows when full."""
        m, keep = len(x), min(self._held, self.window - 1)
        if self._held + m > len(self._buf):
            grown = np.empty((max(len(self._buf), keep + m), 6))
            grown[:keep] = self._buf[self._held - keep : self._held]
            self._buf, self._held = grown, keep
        self._buf[self._held : self._held + m] = x
        self._held += m
        return self._buf[: self._held]

    def _tail(self) -> np.ndarray:
        """The segment's last window - 1 grid samples (fewer at its start)."""
        return self._buf[max(self._held - (self.window - 1), 0) : self._held]

    def _motion(
        self, raw: np.ndarray, ends: range
    ) -> tuple[np.ndarray, list[bool], list[int], list[list[float]]]:
        """Per window [K, window, 6] ending at segment indices `ends`: the windows the models
        see (after a rest, with the gait spliced in: core.gait), whether the phone moves, the
        strides a stop takes back, and the gyro bias as of its stride (still strides update it
        first)."""
        if self.motion is None:
            return raw, [True] * len(ends), [0] * len(ends), [self.bias.bias] * len(ends)
        back, w = self.motion.params.lookback, self.window
        moving, settled, biases = [], [], []
        spliced: dict[int, np.ndarray] = {}
        for j, e in enumerate(ends):
            was_still = self.motion.still
            # Only this segment's own samples: the padding of its start is flat, not still.
            moves = self.motion.update(raw[j, w - min(back, w, e + 1) :], self.stride)
            if moves:
                if was_still:
                    self.gait.set_off(raw[j])
                if self.gait.resumed:
                    spliced[j] = self.gait.apply(raw[j])
            elif not was_still:
                self.gait.stopped(raw[j], e + 1, self.motion.settled)
            if self.motion.run > self.bias.params.settle:
                self.bias.update(raw[j, w - self.stride :, 3:6])
            moving.append(moves)
            settled.append(self.motion.settled)
            biases.append(self.bias.bias)  # replaced, never mutated, by update
        if spliced:
            raw = raw.copy()  # a view of the history in the streaming case
            for j, win in spliced.items():
                raw[j] = win
        return raw, moving, settled, biases

    def _cut(self, hist: np.ndarray, ends: range, base: int, t: np.ndarray) -> list[WindowJob]:
        """Jobs for the windows ending at segment indices `ends` (a stride apart; history row
        `e - base`); t[0] is the grid time of the first one's last sample."""
        w, rel = self.window, [e - base for e in ends]
        if len(rel) == 1 and rel[0] >= w - 1:  # the streaming case: a view, no index arrays
            raw = hist[None, rel[0] - w + 1 : rel[0] + 1]
        else:
            raw = windows_at(hist, np.array(rel), w)
        raw, moving, settled, biases = self._motion(raw, ends)
        # By the window's index in the stream, so chunking does not change which; at a phase
        # from the stream's own clock, so that streams do not all score at once.
        phase = self._phase or 0  # set by push, from this stream's first grid sample
        scored = [(self._issued + phase + j) % self.every == 0 for j in range(len(rel))]
        if not self._moved and True in moving:
            scored[moving.index(True)] = True  # the first moving window: a class at once
            self._moved = True
        # No classifier runs where none ships or the client named the attachment, nor on a
        # phone at rest (a resting phone looks like a trolley; its class is the one before).
        classifier = self.registry.classifier if self._override is None else None
        picked = [on and moving[j] and classifier is not None for j, on in enumerate(scored)]
        blind = self._blind  # a window is then named in `complete`, from its vote if picked
        votes = iter(())
        if blind is None and classifier is not None and True in picked:
            votes = iter(classifier.predict_proba(raw[picked].astype(np.float32)))
        jobs: list[WindowJob] = []
        for j in range(len(rel)):
            vote = next(votes) if picked[j] and blind is None else None
            name = "" if blind else self.detector.name(moving[j], vote)
            if name in self.registry.bias_attachments:
                fixed = raw[j].copy()
                fixed[:, 3:6] -= biases[j]
                win = fixed.astype(np.float32)
            else:
                win = raw[j].astype(np.float32)
            t_end = float(t[j * self.stride])
            model = blind or self._model_for(name)
            classify = blind is not None and picked[j]
            jobs.append(
                WindowJob(self._issued, t_end, win, name, model, moving[j], settled[j], classify)
            )
            self._issued += 1
        return jobs

    def complete(
        self, jobs: list[WindowJob], out: np.ndarray, proba: np.ndarray | None = None
    ) -> list[Pose]:
        """Integrate model outputs out [K, 2] = (dl, dpsi) of `jobs`, which must come in order;
        `proba`: the class probabilities of those with `classify`, in order (`classes_of`)."""
        out = np.asarray(out, dtype=np.float64).reshape(len(jobs), 2)
        for k, job in enumerate(jobs):
            if job.index != self._completed + k:
                raise ValueError(f"job {job.index} completed out of order")
        names = self._names(jobs, proba)
        moving = [j.moving for j in jobs]
        if not all(moving):
            out = out.copy()  # the caller's array stays as the model gave it
            out[np.logical_not(moving)] = 0.0  # at rest: the pose holds, position and heading
        drift = self.registry.drift_attachments
        active = [j.moving and name in drift for j, name in zip(jobs, names, strict=True)]
        dpsi = self.drift.step(out[:, 0], out[:, 1], active) if any(active) else out[:, 1]
        poses = self._integrate(jobs, names, out[:, 0].tolist(), np.asarray(dpsi).tolist())
        self._completed += len(jobs)
        return poses

    def _names(self, jobs: list[WindowJob], proba: np.ndarray | None) -> list[str]:
        """Each job's attachment: as cut, or, for a blind model's, named here in order."""
        if self._blind is None:
            return [job.attachment for job in jobs]
        wanted, given = sum(job.classify for job in jobs), 0 if proba is None else len(proba)
        if wanted != given:
            raise ValueError(f"{wanted} window(s) to classify, {given} vote(s) given")
        votes = iter(() if proba is None else proba)
        names = []
        for job in jobs:
            self._overrides_until(job.index)
            names.append(self.detector.name(job.moving, next(votes) if job.classify else None))
        self._overrides_until(self._completed + len(jobs))
        return names

    def _integrate(
        self, jobs: list[WindowJob], names: list[str], dl: list[float], dpsi: list[float]
    ) -> list[Pose]:
        """The filter's strides (core.filter) and the fixes due at each."""
        poses = []
        for job, name, length, turn in zip(jobs, names, dl, dpsi, strict=True):
            due: list[Fix] = []
            while self._fixes and self._fixes[0].t <= job.t:
                due.append(self._fixes.pop(0))
            stride = StrideInput(job.t, job.settled, name, job.moving, length, turn, tuple(due))
            poses.append(self._stride(stride))
        return poses

    def _stride(self, s: StrideInput) -> Pose:
        """One stride through the filter, then its fixes. A stop takes back its `settled`
        samples: the pose returns to where it was before them (they were still: what their
        strides walked and turned was the model's lag and the gyro's bias), along the stride
        the stop began in by its quiet share, but never to before a fix."""
        f, dt, trail = self.filter, self.stride / self.shape.rate_hz, self._trail
        self.log.before(f, trail)
        n, part = divmod(s.settled, self.stride)
        taken = min(n, len(trail) - 1)
        if taken > 0:
            f.x, f.y, f.psi = trail[-taken - 1]
        if part and taken == n and len(trail) > n + 1:
            # The model's length is the window's pace over the whole stride: its still share
            # was not walked. Its turn is the gyro's over samples of which the still ones
            # turned nothing, so it stays.
            (x0, y0, _), (x1, y1, p1) = trail[-n - 2], trail[-n - 1]
            w = part / self.stride
            f.x, f.y, f.psi = x1 - w * (x1 - x0), y1 - w * (y1 - y0), p1
            taken += 1
        if taken > 0:
            trail[-taken:] = [(f.x, f.y, f.psi)] * taken
        f.step(s.dl, s.dpsi, dt, self.registry.stride_noise[s.attachment], s.moving)
        if self.strides is not None:  # only the smoother needs the prediction
            prior, prior_P = f.mean(), tuple(f.P)
        placed = False
        for fix in s.due:
            placed |= f.frame == "local" or not f.aligned  # set, not updated
            f.fix(fix)
        if s.due:
            trail.clear()
        if self.strides is not None:
            post = f.mean()
            # A stop's take-back moves the mean only, a known shift: the smoother runs
            # through it. A fix that set the state (the first, or the first in the world
            # frame) breaks the chain.
            self.strides.append(Stride(s.dl, dt, prior, prior_P, post, tuple(f.P), placed))
        if self._trail_len:
            trail.append((f.x, f.y, f.psi))
            del trail[: -self._trail_len]
        self.log.after(s)
        return Pose(
            s.t, f.x, f.y, f.psi, s.attachment, s.moving, f.cov(), f.sigma_heading(), f.frame
        )

    def _apply_late(self, fix: Fix) -> bool:
        """A fix whose stride the filter has passed (within LATE_S): the filter re-run from
        the kept state before that stride, the fix applied there. The poses already given
        stand; the state after is a batch's that knew the fix. False where it is not late,
        or too old to re-run (then it waits for the next stride)."""
        back = self.log.rewind(fix.t)
        if back is None:
            return False
        snap, inputs, at = back
        self.filter, self._trail = copy_filter(snap.filter), list(snap.trail)
        for k, s in enumerate(inputs):
            if k == at:
                due = sorted([*s.due, fix], key=lambda f: f.t)  # stable: as insort orders them
                s = replace(s, due=tuple(due))
            self._stride(s)
        return True

    def new_segment(self) -> None:
        """The next sample starts a new segment (the pose carries on), whatever its time."""
        self.resampler.break_segment()

    @property
    def resume_t(self) -> float | None:
        """Device time of the last sample taken: a client resuming sends what came after."""
        return self.resampler.last_t

    def state_dict(self) -> dict[str, Any]:
        """Plain JSON-able state (the registry is not part of it)."""
        det = self.detector.state_dict()
        tail = self._tail()
        return {
            "resampler": self.resampler.state_dict(),
            "filter": self.filter.state_dict(),
            "fixes": [asdict(f) for f in self._fixes],
            "fix_frame": asdict(self.fix_frame),
            "drift": self.drift.state_dict(),
            "bias": self.bias.state_dict(),
            "motion": self.motion.state_dict() if self.motion else None,
            "detector": {**det, "classes": list(self.detector.classes)},
            "segment": self._segment,
            "count": self._count,
            "tail": pack(tail),
            "issued": self._issued,
            "completed": self._completed,
            "phase": self._phase,
            "trail": [list(p) for p in self._trail],
            "gait": self.gait.state_dict(),
        }

    @classmethod
    def from_state(cls, state: dict[str, Any], registry: ModelRegistry) -> Tracker:
        tr = cls(registry)
        tr.resampler = Resampler.from_state(state["resampler"])
        if "filter" in state:
            tr.filter = PoseFilter.from_state(state["filter"])
            tr._fixes = [Fix(**f) for f in state["fixes"]]
            if "fix_frame" in state:
                tr.fix_frame = FixFrame(**state["fix_frame"])
            elif tr.filter.used or tr.filter.rejected or tr._fixes:  # from before geodetic ones
                tr.fix_frame = FixFrame("metric")
        else:  # states from before the filter: its mean, no uncertainty yet
            tr.filter = PoseFilter(**state["integrator"])
        tr.drift = DriftEliminator.from_state(state["drift"])
        det = dict(state["detector"])
        tr.detector = AttachmentDetector(**{**det, "classes": tuple(det["classes"])})
        tr._override, tr._moved = tr.detector.override, tr.detector.current is not None
        tr._segment, tr._count = int(state["segment"]), int(state["count"])
        # States saved before verified-rest bias (a block estimator's, with "pending") or
        # before the motion stage start those stages afresh.
        if "bias" in state and "pending" not in state["bias"]:
            tr.bias = GyroBias.from_state(state["bias"])
        if state.get("motion") and tr.motion is not None:
            tr.motion = MotionDetector.from_state(state["motion"])
        tr._append(unpack(state["tail"], 6))
        tr._issued, tr._completed = int(state["issued"]), int(state["completed"])
        tr._phase = state.get("phase", 0)  # states from before the phase scored from 0
        tr._trail = [(float(x), float(y), float(h)) for x, y, h in state.get("trail", [])]
        if "gait" in state:  # states from before the splice have none
            tr.gait.load(state["gait"])
        tr._taken, tr._switched = tr._drop_totals(), tr.detector.switches
        return tr


def run_jobs(registry: ModelRegistry, jobs: list[WindowJob]) -> np.ndarray:
    """[K, 2] outputs for `jobs`, one call per model (the batch path)."""
    out = np.zeros((len(jobs), 2))
    groups: dict[str, list[int]] = defaultdict(list)
    for k, job in enumerate(jobs):
        groups[job.model].append(k)
    for name, idx in groups.items():
        batch = np.stack([jobs[k].window for k in idx])
        out[idx] = registry.model(name).predict(batch)
    return out


def classes_of(registry: ModelRegistry, jobs: list[WindowJob]) -> np.ndarray | None:
    """The class probabilities of the `jobs` to classify, in order (None where none is)."""
    wanted = [job.window for job in jobs if job.classify]
    if not wanted or registry.classifier is None:
        return None
    return registry.classifier.predict_proba(np.stack(wanted))


def segments_of(poses: list[Pose]) -> list[tuple[float, float, str]]:
    """Runs of consecutive poses computed with the same attachment: (t0, t1, attachment)."""
    runs: list[tuple[float, float, str]] = []
    for p in poses:
        if runs and runs[-1][2] == p.attachment:
            runs[-1] = (runs[-1][0], p.t, p.attachment)
        else:
            runs.append((p.t, p.t, p.attachment))
    return runs


@dataclass
class TrackResult:
    """A whole recording's poses, attachment segments (t0, t1, attachment), the tracker's
    counters, the number of windows each model ran and, where the fixes were geodetic, the
    world frame's anchor (lat, lon)."""

    poses: list[Pose]
    segments: list[tuple[float, float, str]]
    counters: dict[str, int]
    windows: Counter[str]
    anchor: tuple[float, float] | None


def track(
    registry: ModelRegistry,
    t: np.ndarray,
    x: np.ndarray,
    attachment: str = "auto",
    initial: tuple[float, float, float] = (0.0, 0.0, 0.0),
    fixes: Iterable[Fix | GeoFix] = (),
    smoothed: bool = False,
) -> TrackResult:
    """A whole recording through one `Tracker`, one call per model. `smoothed` (with fixes):
    every fix used in both directions (`_smoothed`)."""
    tracker = Tracker(registry, attachment, initial)
    for fix in fixes:
        tracker.add_fix(fix)
    jobs = tracker.push(t, x)
    out, proba = run_jobs(registry, jobs), classes_of(registry, jobs)
    if smoothed and tracker._fixes:
        poses, counters = _smoothed(registry, tracker, jobs, out, proba, attachment, initial)
    else:
        poses, counters = tracker.complete(jobs, out, proba), tracker.counters
    windows = Counter(j.model for j in jobs)
    return TrackResult(poses, segments_of(poses), counters, windows, tracker.anchor)


def _smoothed(
    registry: ModelRegistry,
    tracker: Tracker,
    jobs: list[WindowJob],
    out: np.ndarray,
    proba: np.ndarray | None,
    attachment: str,
    initial: tuple[float, float, float],
) -> tuple[list[Pose], dict[str, int]]:
    """A batch knows every fix at once: the dead reckoning is fitted onto all of them
    (core.world_fit) to place the whole track in the world frame with its heading, then
    filtered forward with the fixes as gated updates, then smoothed back (core.smoother).
    The jobs' windows are inferred once; only the integration runs three times."""
    fixes = list(tracker._fixes)
    plain = Tracker(registry, attachment, initial).complete(jobs, out, proba)
    fit = fit_onto([p.t for p in plain], [(p.x, p.y) for p in plain], fixes)
    if fit is None:
        return tracker.complete(jobs, out, proba), tracker.counters
    forward = Tracker(registry, attachment, initial, record=True)
    pf = forward.filter
    pf.place_by(fit)
    for f in fixes:
        forward.add_fix(f)
    poses = forward.complete(jobs, out, proba)
    assert forward.strides is not None
    # What completing counts is the forward pass's: the rest is the samples' and windows'.
    done = ("attachment_switches", "heading_corrections", "fixes_used", "fixes_rejected")
    counters = {**tracker.counters, **{k: forward.counters[k] for k in done}}
    scales = {a: noise.smoothed_scale for a, noise in registry.stride_noise.items()}
    return smooth(poses, forward.strides, scales), counters


def trajectory_of(poses: list[Pose]) -> Trajectory:
    """The tracker's poses as a Trajectory (what the metrics score)."""
    return Trajectory(
        t=np.array([p.t for p in poses]),
        xy=np.array([[p.x, p.y] for p in poses]).reshape(-1, 2),
        psi=np.array([p.psi for p in poses]),
    )
