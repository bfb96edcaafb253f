"""Cross-validation: per fold, train on the other folds, export, and score the held-out
recordings through the serving path (`core.registry` + `core.tracker`), beside PDR (its
Weinberg K refitted on the same training folds), standing still and two oracles.

A second pass (`score_fixes_fold`), once the add-ons are chosen, scores each held-out segment
with fixes drawn from its ground truth (core.with_fixes): the filter, REST's smoothing, PDR
through the same filter and reset-at-fixes, and the uncertainty's coverage.

The oracles split the error: "gt_direction" walks the model's per-stride length along the
ground truth's direction of travel, "gt_length" the ground truth's length along the model's
heading. Whichever of the two is closer to the model's own error is what limits it.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import asdict, replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from ionet.core.baselines.pdr import fit_weinberg, pdr
from ionet.core.baselines.still import still
from ionet.core.folds import fold_table, load_folds
from ionet.core.integrate import Trajectory
from ionet.core.labels import positions_at
from ionet.core.metrics import compare, score
from ionet.core.motion import MotionParams
from ionet.core.readers import find_recordings
from ionet.core.recording import ATTACHMENTS, Recording
from ionet.core.registry import DEFAULT_MODELS_DIR, MANIFEST, ModelRegistry
from ionet.core.resample import resample_recording_segments
from ionet.core.split import select
from ionet.core.stops import Method, device_stills, rest_effect, still_drift
from ionet.core.tracker import track, trajectory_of
from ionet.core.with_fixes import FixPlan, FixRun, score_recording
from ionet.training.config import TrainConfig
from ionet.training.crossval_report import ADDONS
from ionet.training.train import CHECKPOINT, fit

log = logging.getLogger("ionet.crossval")
MODEL_NAME = "fold-joint"
# Per fold: each held-out segment's poses without fixes, its truth at their times and its
# fixes, for the stride noise's calibration (training.calibrate).
HELD_OUT = "held_out.npz"
# Every held-out segment goes through the serving path (motion detector on) with each add-on
# variant of crossval_report.ADDONS; "ionet_nomotion" is plain without the motion stage, to
# show what that stage does.
EVERY = frozenset(ATTACHMENTS)


def grid(recs: list[Recording]) -> list[Recording]:
    return [seg for rec in recs if rec.gt is not None for seg in resample_recording_segments(rec)]


def export_fold(run: Path) -> ModelRegistry:
    """The fold's model as a one-model registry serving every attachment (fp32)."""
    from ionet.training.export_command import export_run

    out = run / "models"
    out.mkdir(exist_ok=True)
    entry, _ = export_run(run, MODEL_NAME, out)
    shipped = json.loads((DEFAULT_MODELS_DIR / MANIFEST).read_text())
    manifest = {
        "schema_version": 1,
        "about": f"cross-validation model of {run.name}; not for shipping",
        "defaults": dict.fromkeys(ATTACHMENTS, MODEL_NAME),
        "fallback": MODEL_NAME,
        "models": [{**entry, "role": "candidate"}],
        "classifier": None,
        "default_precision": "fp32",
        "heading_drift": {"attachments": sorted(ATTACHMENTS)},
        # The shipped stride noise, calibrated on fold models like these (docs/uncertainty.md).
        "uncertainty": shipped.get("uncertainty"),
    }
    (out / MANIFEST).write_text(json.dumps(manifest, indent=1))
    return ModelRegistry.load(out, precision="fp32")


def oracle(traj: Trajectory, rec: Recording, keep: str) -> Trajectory:
    """The track rebuilt stride by stride from the model's length and the truth's direction
    (keep="length") or the truth's length and the model's heading (keep="direction")."""
    assert rec.gt is not None
    p, ok = positions_at(rec.gt, traj.t)
    d_true = np.diff(p, axis=0, prepend=p[:1])
    d_true[~ok] = 0.0
    d_model = np.diff(traj.xy, axis=0, prepend=traj.xy[:1])
    if keep == "length":
        n = np.linalg.norm(d_true, axis=1, keepdims=True)
        unit = np.where(n > 1e-6, d_true / np.maximum(n, 1e-12), 0.0)
        step = np.linalg.norm(d_model, axis=1, keepdims=True) * unit
    else:
        heading = np.column_stack([np.cos(traj.psi), np.sin(traj.psi)])
        step = np.linalg.norm(d_true, axis=1, keepdims=True) * heading
    return Trajectory(t=traj.t, xy=traj.xy[0] + np.cumsum(step, axis=0), psi=traj.psi)


def ionet_track(registry: ModelRegistry, rec: Recording) -> Trajectory:
    mode = rec.attachment if rec.attachment in registry.attachments else "auto"
    return trajectory_of(track(registry, rec.t, rec.imu, attachment=mode).poses)


def score_fold(
    registry: ModelRegistry, test: list[Recording], train: list[Recording], fold: int
) -> list[dict[str, Any]]:
    """One row per (held-out segment, method): its scores, its still-drift over the truth's
    still moments and, for IONet and PDR, what three inserted 20 s rests do (core.stops)."""
    k = fit_weinberg(train).k
    # The methods whose rests are scored too; each runs once here and once on the rests.
    methods: dict[str, Method] = {"pdr": partial(pdr, k=k)}
    for variant, (drift, bias) in ADDONS.items():
        methods[f"ionet_{variant}"] = partial(_variant_track, registry, drift, bias, True)
    methods["ionet_nomotion"] = partial(_variant_track, registry, False, False, False)
    rows = []
    for rec, still_of in zip(test, device_stills(test, train), strict=True):
        assert rec.gt is not None
        tracks = {"still": still(rec)} | {name: run(rec) for name, run in methods.items()}
        for variant in ADDONS:
            model = tracks[f"ionet_{variant}"]
            tracks[f"gt_length_{variant}"] = oracle(model, rec, "direction")
        # The model's length along the true direction, and Weinberg's (PDR's steps).
        tracks["gt_direction"] = oracle(tracks["ionet_plain"], rec, "length")
        tracks["pdr_gt_direction"] = oracle(tracks["pdr"], rec, "length")
        for method, traj in tracks.items():
            s = score(compare(traj, rec.gt))
            moved, minutes = still_drift(traj, rec.gt)
            row = {
                "sequence": rec.name,
                "source": rec.source,
                "attachment": rec.attachment,
                "fold": fold,
                "method": method,
                "duration_s": float(rec.t[-1] - rec.t[0]),
                **asdict(s),
                "still_moved_m": moved,
                "still_min": minutes,
            }
            if method in methods:
                e = rest_effect(methods[method], rec, still_of, plain=traj)
                row |= {"rest_added_m": max(e.added_m), "rest_ate_growth_pct": e.growth_pct}
            rows.append(row)
    return rows


def _variant_track(
    registry: ModelRegistry, drift: bool, bias: bool, motion: bool, rec: Recording
) -> Trajectory:
    """`rec` through the serving path with the given add-ons and motion stage."""
    registry.drift_attachments = EVERY if drift else frozenset()
    registry.bias_attachments = EVERY if bias else frozenset()
    registry.motion_params = MotionParams() if motion else None
    return ionet_track(registry, rec)


def run_fold(
    cfg: TrainConfig, data: Path, out: Path, fold: int, retrain: bool, folds: str | None = None
) -> list[dict]:
    """Train (unless a checkpoint is there), export and score one fold of `folds` (a file, or
    the committed folds.json); rows also to disk."""
    _log_as(fold)
    recs, table = _fold_split(data, fold, folds)
    run = out / f"fold{fold}"
    t0 = time.monotonic()
    if retrain or not (run / CHECKPOINT).is_file():
        fit(replace(cfg, seed=cfg.seed + fold), data, run, recs, progress=False, table=table)
    else:
        log.info("reusing %s", run / CHECKPOINT)
    registry = export_fold(run)
    test = grid(select(recs, "test", table))
    train = grid(select(recs, "train", table))
    rows = score_fold(registry, test, train, fold)
    (run / "scores.json").write_text(json.dumps(rows, indent=1))
    log.info("done in %.0f s: %d held-out segments", time.monotonic() - t0, len(test))
    return rows


def _log_as(fold: int) -> None:
    logging.basicConfig(
        level=logging.INFO,
        format=f"%(asctime)s fold {fold} %(message)s",
        datefmt="%H:%M:%S",
        force=True,
    )


def _fold_split(data: Path, fold: int, folds: str | None) -> tuple[list[Recording], dict[str, Any]]:
    recs = find_recordings(data)
    return recs, fold_table(load_folds(folds), fold, {r.name: r.duration for r in recs})


def score_fixes_fold(
    data: Path,
    out: Path,
    fold: int,
    chosen: dict[str, str],
    plan: FixPlan,
    folds: str | None = None,
) -> list[dict[str, Any]]:
    """One row per held-out segment of `fold` (its model exported by `run_fold`) with fixes
    drawn by `plan`, through the add-ons `chosen` per attachment (crossval_report.choose_addons)."""
    _log_as(fold)
    recs, table = _fold_split(data, fold, folds)
    registry = ModelRegistry.load(out / f"fold{fold}" / "models", precision="fp32")
    registry.drift_attachments = frozenset(a for a, v in chosen.items() if ADDONS[v][0])
    registry.bias_attachments = frozenset(a for a, v in chosen.items() if ADDONS[v][1])
    k = fit_weinberg(grid(select(recs, "train", table))).k
    rows: list[dict[str, Any]] = []
    arrays: dict[str, np.ndarray] = {}
    for i, rec in enumerate(grid(select(recs, "test", table))):
        mode = rec.attachment if rec.attachment in registry.attachments else "auto"
        got = score_recording(registry, rec, mode, pdr(rec, k=k), plan)
        rows.append(
            {
                "sequence": rec.name,
                "source": rec.source,
                "attachment": rec.attachment,
                "fold": fold,
                **asdict(got.scores),
            }
        )
        arrays |= {f"{i}.{key}": a for key, a in _held_out(got).items()}
    arrays["names"] = np.array([r["sequence"] for r in rows])
    np.savez_compressed(out / f"fold{fold}" / HELD_OUT, allow_pickle=False, **arrays)
    log.info("%d held-out segments with fixes", len(rows))
    return rows


def _held_out(got: FixRun) -> dict[str, np.ndarray]:
    t = np.array([p.t for p in got.plain])
    truth, ok = positions_at(got.world, t)  # in the fixes' frame
    return {
        "t": t,
        "xy": np.array([(p.x, p.y) for p in got.plain]).reshape(-1, 2),
        "psi": np.array([p.psi for p in got.plain]),
        "truth": truth,
        "ok": ok,
        "fixes": np.array([(f.t, f.x, f.y, f.sigma_m) for f in got.fixes]).reshape(-1, 4),
    }
