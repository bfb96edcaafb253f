"""Training data: recordings on the 100 Hz grid, labels for every stride, batches, augmentation.

Labels are computed once per recording on its consecutive stride grid (a stride's dpsi is the
change from the stride before, so labels can only be subsampled after they are computed); each
epoch then draws a random subset of windows from it.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from ionet.core.features import FeatureSpec, gyro_dpsi, model_input, up_vectors
from ionet.core.labels import MIN_MOVE_M, headings, polar_labels, positions_at
from ionet.core.readers import find_recordings
from ionet.core.recording import GroundTruth, Recording
from ionet.core.resample import resample, resample_recording_segments
from ionet.core.split import select
from ionet.core.stillness import (
    ATTITUDE_SPAN,
    StillNoise,
    noise_only,
    rest_samples,
    still_noise,
)
from ionet.core.windows import STRIDE, WINDOW, stride_ends, windows_at

SOURCES: tuple[str, ...] = ("oxiod", "advio", "ridi")
JOINT = "joint"
LABEL_KINDS: tuple[str, ...] = ("travel", "smoothed")
# Heading of "smoothed" labels: the travel direction over the last second, about one gait cycle
# (two steps at ~1.8 Hz), which averages out the side-to-side sway of single steps.
SMOOTH_SPAN = 100
# Share of training windows (with `rest`) given a rest: 30 % of them wholly at rest, 25 %
# stopping in the last half second (the strides a stop is felt in before the motion detector
# holds the pose), 20 % stopping earlier, 25 % setting off after one (the walk's own label: the
# length must not lag behind the steps). Walks in these datasets rarely stop (ADVIO never), so
# without them the network has hardly seen a phone lying still, nor a walker stop or set off.
REST_SHARE = 0.2


@dataclass
class Track:
    """One recording segment on the grid, with both label kinds for every stride end."""

    name: str
    source: str
    attachment: str
    t: np.ndarray  # [N] grid times
    imu: np.ndarray  # [N, 6] float32 wire-convention samples
    gt: GroundTruth
    ends: np.ndarray  # [K] grid index of each stride's last sample (window end)
    travel: np.ndarray  # [K, 2] (dl, dpsi) from the stride's own travel direction (paper)
    smoothed: np.ndarray  # [K, 2] (dl, dpsi) along the heading of the last SMOOTH_SPAN samples
    valid: np.ndarray  # [K] bool
    offset: int = 0  # labelled stride ends this many samples before the window's end

    @property
    def stride_times(self) -> np.ndarray:
        """[K] time at which each labelled stride ends (where its pose belongs)."""
        return self.t[np.maximum(self.ends - self.offset, 0)]

    def labels(self, kind: str) -> np.ndarray:
        if kind not in LABEL_KINDS:
            raise ValueError(f"unknown label kind {kind!r}; one of {LABEL_KINDS}")
        return self.travel if kind == "travel" else self.smoothed


def smoothed_labels(
    t_grid: np.ndarray,
    gt: GroundTruth,
    ends: np.ndarray,
    offset: int = 0,
    stride: int = STRIDE,
    span: int = SMOOTH_SPAN,
) -> tuple[np.ndarray, np.ndarray]:
    """[K,2] (dl, dpsi) with psi the travel direction over `span` samples ending with the stride.

    dl is the stride's displacement projected on that heading, so integrating the labels still
    reproduces the track; the first second of a recording uses what has been travelled so far.
    """
    stop = np.asarray(ends) - offset
    start = stop - stride
    far = np.maximum(stop - span, 0)
    idx = np.clip(np.concatenate([far, start, stop]), 0, len(t_grid) - 1)
    p, ok = positions_at(gt, np.asarray(t_grid)[idx])
    k = len(stop)
    pf, p0, p1 = p[:k], p[k : 2 * k], p[2 * k :]
    ok = ok[:k] & ok[k : 2 * k] & ok[2 * k :] & (start >= 0)
    d_long = np.where(ok[:, None], p1 - pf, 0.0)
    d = np.where(ok[:, None], p1 - p0, 0.0)
    min_move = MIN_MOVE_M * span / stride
    moving = np.linalg.norm(d_long, axis=1) >= min_move
    psi0 = float(np.arctan2(d_long[moving][0, 1], d_long[moving][0, 0])) if moving.any() else 0.0
    psi = headings(d_long, psi0, min_move)
    dl = d[:, 0] * np.cos(psi) + d[:, 1] * np.sin(psi)
    dpsi = np.diff(np.concatenate([[psi0], psi]))
    return np.column_stack([dl, dpsi]), ok


def build_track(rec: Recording, offset: int = 0) -> Track:
    """Labels for every stride of a recording that is already on the uniform grid."""
    if rec.gt is None or rec.attachment is None:
        raise ValueError(f"{rec.name}: training needs ground truth and an attachment")
    ends = stride_ends(len(rec.t))
    lab = polar_labels(rec.t, rec.gt, ends, offset=offset)
    smooth, ok_s = smoothed_labels(rec.t, rec.gt, ends, offset=offset)
    return Track(
        name=rec.name,
        source=rec.source,
        attachment=rec.attachment,
        t=rec.t,
        imu=rec.imu.astype(np.float32),
        gt=rec.gt,
        ends=ends,
        travel=np.column_stack([lab.dl, lab.dpsi]),
        smoothed=smooth,
        valid=lab.valid & ok_s,
        offset=offset,
    )


def wanted(rec: Recording, attachment: str, sources: Sequence[str]) -> bool:
    """Whether a recording trains/validates the model of `attachment` ("joint": every
    recording with a known placement, RIDI "body" included, which has no class of its own)."""
    if rec.source not in sources:
        return False
    if attachment == JOINT:
        return rec.attachment is not None
    return rec.attachment == attachment


def load_tracks(
    data_root: Path,
    attachment: str,
    sources: Sequence[str],
    split: str,
    offset: int = 0,
    recordings: list[Recording] | None = None,
    table: dict[str, Any] | None = None,
) -> list[Track]:
    """Tracks of one split; whole recordings are split first, then put on the 100 Hz grid.

    `table` replaces the project's split file (tests split synthetic recordings with it).
    """
    recs = find_recordings(data_root) if recordings is None else recordings
    chosen = select([r for r in recs if wanted(r, attachment, sources)], split, table)
    tracks = []
    for rec in chosen:
        for seg in resample_recording_segments(rec):
            if len(seg.t) > WINDOW:
                tracks.append(build_track(seg, offset))
    return tracks


def jitter_track(track: Track, rng: np.random.Generator, offset: int = 0) -> Track:
    """The track as a phone with a slightly wrong, jittery clock would deliver it after the
    service's resampler: samples taken at 97-103 Hz with 1 ms timestamp noise, then put back
    on the 100 Hz grid by `core.resample`. Labels are recomputed on the new grid."""
    rate = 100.0 * rng.uniform(0.97, 1.03)
    n = int((track.t[-1] - track.t[0]) * rate)
    ts = track.t[0] + np.arange(n) / rate + rng.normal(0.0, 0.001, n)
    ts = np.clip(np.sort(ts), track.t[0], track.t[-1])
    x = np.column_stack([np.interp(ts, track.t, track.imu[:, k]) for k in range(6)])
    chunk = max(resample(ts, x), key=lambda c: len(c.t))
    rec = Recording(
        name=track.name,
        t=chunk.t,
        acc=chunk.x[:, :3],
        gyro=chunk.x[:, 3:],
        attachment=track.attachment,
        source=track.source,
        gt=track.gt,
    )
    return build_track(rec, offset)


def rotation_about(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """[B,3,3] rotations by `angle` [B] about unit `axis` [B,3] (Rodrigues)."""
    k = np.zeros((len(axis), 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    k[:, 1, 0], k[:, 2, 0], k[:, 2, 1] = axis[:, 2], -axis[:, 1], axis[:, 0]
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * k + (1 - c) * np.einsum("bij,bjk->bik", k, k)


@dataclass(frozen=True)
class Augment:
    """Per-window perturbations; magnitudes are those of uncalibrated phone IMUs."""

    rotation: bool = False  # phone turned about gravity by a uniform angle
    bias: bool = False  # acc N(0, 0.1 m/s^2), gyro N(0, 0.005 rad/s) per axis
    scale: bool = False  # 1 + N(0, 0.02) per axis
    jitter: bool = False  # clock rate and timestamp jitter through the resampler (per epoch)
    rest: bool = False  # windows ending at rest, from real still seconds, labelled no motion

    @classmethod
    def parse(cls, text: str) -> Augment:
        names = [s for s in text.split(",") if s and s != "none"]
        if names == ["all"]:
            names = list(cls.__dataclass_fields__)
        known = list(cls.__dataclass_fields__)
        bad = set(names) - set(known)
        if bad:
            raise ValueError(f"unknown augmentation {sorted(bad)}; use {known}, all or none")
        return cls(**{n: True for n in names})

    def names(self) -> list[str]:
        return [n for n in self.__dataclass_fields__ if getattr(self, n)]

    def apply(self, w: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Perturbed copy of raw windows [B,T,6] (float64); `rest` is the Sampler's (it
        needs the tracks' still seconds)."""
        w = np.array(w, dtype=np.float64)
        b = len(w)
        if self.rotation:
            # Turning the phone about the world vertical turns its readings about the
            # device-frame up axis; the world motion, hence the labels, stay the same.
            rot = rotation_about(up_vectors(w), rng.uniform(-np.pi, np.pi, b))
            w[:, :, :3] = np.einsum("bij,btj->bti", rot, w[:, :, :3])
            w[:, :, 3:] = np.einsum("bij,btj->bti", rot, w[:, :, 3:])
        if self.scale:
            w *= 1.0 + rng.normal(0.0, 0.02, (b, 1, 6))
        if self.bias:
            sd = np.array([0.1, 0.1, 0.1, 0.005, 0.005, 0.005])
            w += rng.normal(0.0, 1.0, (b, 1, 6)) * sd
        return w


def targets(raw: np.ndarray, labels: np.ndarray, spec: FeatureSpec) -> np.ndarray:
    """[B,2] network targets in output units for raw windows and their (dl, dpsi) labels."""
    y = np.array(labels, dtype=np.float64)
    if spec.heading == "gyro_corrected":
        y[:, 1] -= gyro_dpsi(raw, spec)
    elif spec.heading == "gyro":
        y[:, 1] = 0.0  # unused output; its loss weight is zero
    return y / np.asarray(spec.output_scale)


class Sampler:
    """Random windows from a set of tracks, one subset per epoch."""

    def __init__(
        self,
        tracks: list[Track],
        label_kind: str,
        train_stride: int,
        augment: Augment,
        offset: int = 0,
    ):
        self.tracks = tracks
        self.label_kind = label_kind
        self.keep = max(1, train_stride // STRIDE)  # one window in `keep` strides per epoch
        self.augment = augment
        self.offset = offset
        # Still moments per source (a device), for rest windows with that device's own noise.
        found: dict[str, list[StillNoise]] = {}
        for tr in tracks if augment.rest else []:
            if (still := still_noise(tr.imu)) is not None:
                found.setdefault(tr.source, []).append(still)
        self.still = {src: StillNoise.pooled(parts) for src, parts in found.items()}
        self.any_still = StillNoise.pooled([p for parts in found.values() for p in parts])

    def epoch_tracks(self, rng: np.random.Generator) -> list[Track]:
        if not self.augment.jitter:
            return self.tracks
        # Half the tracks are re-sampled each epoch, so clean grids stay in the mix.
        return [jitter_track(t, rng, self.offset) if rng.random() < 0.5 else t for t in self.tracks]

    def epoch(
        self, rng: np.random.Generator, batch: int
    ) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """Raw windows [B,200,6] and labels [B,2] for one epoch, shuffled."""
        tracks = self.epoch_tracks(rng)
        picks = []
        for i, tr in enumerate(tracks):
            idx = np.flatnonzero(tr.valid)
            idx = idx[(idx + int(rng.integers(self.keep))) % self.keep == 0]
            picks.append(np.column_stack([np.full(len(idx), i), idx]))
        order = np.concatenate(picks)
        order = order[rng.permutation(len(order))]
        for lo in range(0, len(order), batch):
            rows = order[lo : lo + batch]
            w = np.stack([windows_at(tracks[i].imu, tracks[i].ends[[k]])[0] for i, k in rows])
            y = np.stack([tracks[i].labels(self.label_kind)[k] for i, k in rows])
            if self.augment.rest:
                w, y = self.rest_windows(w, y, [tracks[i].source for i in rows[:, 0]], rng)
            if any(self.augment.names()):
                w = self.augment.apply(w, rng)
            yield w, y

    def rest_windows(
        self, w: np.ndarray, y: np.ndarray, sources: list[str], rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        """A `REST_SHARE` of the windows given a rest: ending at rest (from within the last
        stride up to the whole window), labelled with the stride's walking part only (0 for a
        stride wholly at rest), or starting at rest and walking from up to a stride before the
        end, labelled as walked. The rest samples are the window's own device's still moments
        where its source has any, else every source's, else `noise_only`'s."""
        w, y = np.array(w, dtype=np.float64), np.array(y, dtype=np.float64)
        size = w.shape[1]
        for i in np.flatnonzero(rng.random(len(w)) < REST_SHARE):
            still = self.still.get(sources[i]) or self.any_still or noise_only(rng)
            kind = rng.random()
            if kind >= 0.75:  # setting off: rest, then the walk's last samples
                n = int(rng.integers(STRIDE, size - STRIDE))
                up = w[i, n : n + ATTITUDE_SPAN, :3].mean(axis=0)
                w[i, :n] = rest_samples(still, n, up, rng)
                continue
            if kind < 0.3:
                n = size
            elif kind < 0.55:
                n = int(rng.integers(STRIDE // 2, 5 * STRIDE))
            else:
                n = int(rng.integers(5 * STRIDE, size))
            before = w[i, : size - n] if n < size else w[i]
            up = before[-ATTITUDE_SPAN:, :3].mean(axis=0)
            w[i, size - n :] = rest_samples(still, n, up, rng)
            y[i] *= max(STRIDE - n, 0) / STRIDE  # the stride's share walked before the stop
        return w, y

    def count(self) -> int:
        return sum(int(t.valid.sum()) // self.keep for t in self.tracks)


def input_stats(
    tracks: list[Track], spec: FeatureSpec, rng: np.random.Generator, n: int = 4000
) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Per-channel mean and std of the network input (in `spec.frame`) over sampled windows."""
    rows = [(i, k) for i, t in enumerate(tracks) for k in np.flatnonzero(t.valid)]
    pick = rng.choice(len(rows), size=min(n, len(rows)), replace=False)
    w = np.stack(
        [windows_at(tracks[rows[p][0]].imu, tracks[rows[p][0]].ends[[rows[p][1]]])[0] for p in pick]
    )
    x = model_input(w, replace(spec, mean=(0.0,) * 6, std=(1.0,) * 6)).astype(np.float64)
    std = np.maximum(x.std(axis=(0, 1)), 1e-3)
    return tuple(float(v) for v in x.mean(axis=(0, 1))), tuple(float(v) for v in std)


def output_scale(tracks: list[Track], label_kind: str, spec: FeatureSpec) -> tuple[float, float]:
    """Std of the targets, so both outputs are learned at unit scale (see `targets`)."""
    y = np.concatenate([t.labels(label_kind)[t.valid] for t in tracks])
    s_l = float(np.std(y[:, 0]))
    if spec.heading == "gyro_corrected":
        # The correction's spread: labels minus gyro over a sample of windows.
        rows = [(t, k) for t in tracks for k in np.flatnonzero(t.valid)[::25]]
        w = np.stack([windows_at(t.imu, t.ends[[k]])[0] for t, k in rows])
        lab = np.array([t.labels(label_kind)[k, 1] for t, k in rows])
        s_psi = float(np.std(lab - gyro_dpsi(w, spec)))
    else:
        s_psi = float(np.std(y[:, 1]))
    return max(s_l, 1e-3), max(s_psi, 1e-4)


def all_windows(track: Track) -> np.ndarray:
    """[K,200,6] float32 windows for every stride of a track (evaluation order)."""
    return windows_at(track.imu, track.ends)
