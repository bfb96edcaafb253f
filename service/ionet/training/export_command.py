"""`ionet export`: trained runs -> models/ (ONNX fp32 + int8, classifier, manifest.json).

Per odometry run: export, torch/onnxruntime parity, int8 quantisation (checked for the fused
quantised LSTM), val and test metrics at both precisions through the serving code path
(`core.registry`). Then batch invariance per precision, the default model per attachment
(lowest val ATE unless named), the default precision, and a final load of the result.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import logging
import platform
import time
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np

from ionet.cli_errors import CommandError
from ionet.core.bias import GyroBiasParams
from ionet.core.features import REST_FLOOR_MPS, FeatureSpec
from ionet.core.integrate import integrate
from ionet.core.motion import MotionParams
from ionet.core.readers import DEFAULT_DATA
from ionet.core.recording import ATTACHMENTS
from ionet.core.registry import (
    MANIFEST,
    ModelRegistry,
    OdometryModel,
    open_session,
)
from ionet.training.data import JOINT, SOURCES, Track, all_windows, load_tracks
from ionet.training.manifest_rules import (
    INT8_ATE_TOLERANCE,
    LICENCES,
    OUTPUT_SEMANTICS,
    carried_over,
    classifier_entry,
    file_entry,
    lean,
    pick_defaults,
    pick_precision,
)
from ionet.training.selection_scores import evaluate, predict_chunked, summarise

log = logging.getLogger("ionet.export")


def parse_model_arg(text: str) -> tuple[Path, str]:
    """DIR or DIR:NAME (NAME defaults to the folder's name)."""
    folder, _, name = text.partition(":")
    return Path(folder), name or Path(folder).name


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("export", help="export trained runs into models/")
    p.add_argument(
        "--model",
        action="append",
        required=True,
        metavar="RUN[:NAME]",
        help="an `ionet train` run folder, optionally renamed; repeatable",
    )
    p.add_argument(
        "--reference",
        action="append",
        default=[],
        metavar="RUN[:NAME]",
        help="a run shipped for comparison only (int8 file only, never a default); repeatable",
    )
    p.add_argument(
        "--classifier",
        type=Path,
        help="the `ionet train --classifier` folder (default: keep the one in --out)",
    )
    p.add_argument(
        "--keep",
        action="append",
        default=[],
        metavar="NAME",
        help="carry a model already in --out over unchanged, as a reference; repeatable",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=Path("models"),
        help="model folder to (re)write: its *.onnx files are replaced",
    )
    p.add_argument(
        "--data",
        type=Path,
        default=DEFAULT_DATA,
        help="datasets root for the val/test scores",
    )
    p.add_argument(
        "--default",
        action="append",
        default=[],
        metavar="ATTACHMENT=NAME",
        help="force a default model (otherwise: lowest val ATE per attachment)",
    )
    p.add_argument("--fallback", help="model for attachments without their own (joint)")
    p.add_argument(
        "--drift",
        action="append",
        default=[],
        metavar="ATTACHMENT",
        help="enable heading drift elimination (core.drift) for this attachment; repeatable",
    )
    p.add_argument(
        "--gyro-bias",
        action="append",
        default=[],
        metavar="ATTACHMENT",
        help="subtract the gyro bias taken while the phone is still (core.bias) for this "
        "attachment; repeatable",
    )
    p.add_argument(
        "--precision",
        choices=["auto", "fp32", "int8"],
        default="auto",
        help="default precision of the manifest; auto: int8 if within "
        f"{INT8_ATE_TOLERANCE * 100:g} %% of fp32's val ATE",
    )
    p.add_argument("--eval", default="val,test", help="splits to score through onnxruntime")
    p.set_defaults(run=run)


def input_dims(entry: dict[str, Any]) -> list[int | None]:
    """The ONNX input shape an entry's manifest states, batch dynamic."""
    return [None, *entry["input"]["shape"][1:]]


def export_run(run_dir: Path, name: str, out: Path) -> tuple[dict[str, Any], Any]:
    """Export one run's fp32 + int8 files; the manifest entry without metrics yet."""
    from ionet.training.export import export_odometry, parity, quantize_int8
    from ionet.training.train import load_checkpoint

    net, summary = load_checkpoint(run_dir)
    spec = replace(FeatureSpec.from_dict(summary["spec"]), rest_floor_mps=REST_FLOOR_MPS)
    fp32, int8 = out / f"{name}.fp32.onnx", out / f"{name}.int8.onnx"
    export_odometry(net, fp32, spec.window, len(spec.feature_order))
    quantize_int8(fp32, int8, expected_lstms=summary["config"]["layers"])
    rng = np.random.default_rng(0)
    x = rng.normal(size=(64, spec.window, len(spec.feature_order))).astype(np.float32)
    cfg = summary["config"]
    entry = {
        "name": name,
        "attachment": cfg["attachment"],
        "formulation": {k: cfg[k] for k in ("frame", "heading", "labels", "sources", "augment")},
        "files": {"fp32": file_entry(fp32), "int8": file_entry(int8)},
        "input": {
            **spec.to_dict(),
            "tensor": "x",
            "shape": ["batch", spec.window, len(spec.feature_order)],
            "layout": "raw wire-convention samples on the 100 Hz grid (float32); "
            + (
                "the graph applies the frame and normalisation (training.graph)"
                if spec.in_graph
                else "frame and normalisation are applied by core.features.model_input"
            ),
        },
        "output": {
            "tensor": "y",
            "shape": ["batch", 2],
            "semantics": OUTPUT_SEMANTICS,
            "offset": spec.offset,
            "label_interval": f"the {spec.stride} samples ending {spec.offset} samples "
            "before the window's last sample",
            "heading": spec.heading,
            "decode": "in the graph" if spec.in_graph else "core.features.decode",
            "network": cfg.get("network", "ionet"),
        },
        "training": {
            "run": run_dir.name,
            "config": cfg,
            "split_file": "service/ionet/data/split.json",
            "train_tracks": summary["train_tracks"],
            "val_tracks": summary["val_tracks"],
            "windows_per_epoch": summary["windows_per_epoch"],
            "epochs_run": len(summary["history"]),
            "best_epoch": summary["best_epoch"],
            "train_seconds": round(summary["train_seconds"], 1),
            "seconds_per_epoch": round(summary["seconds_per_epoch"], 1),
            "hardware": f"{platform.processor() or platform.machine()}, {cfg['threads']} "
            "torch threads (CPU)",
            "torch": summary["torch"],
            "history": summary["history"],
        },
        "checks": {
            "parity_torch_vs_onnxruntime_fp32_max_abs": parity(net, fp32, x),
            "int8_quantized_lstm_ops": "DynamicQuantizeLSTM",
        },
        "data_licences": [LICENCES[s] for s in cfg["sources"]],
    }
    return entry, summary


def stream_vs_batch(model: OdometryModel, track: Track) -> float:
    """Max position difference [m] over a sequence: windows one by one vs in one batch."""
    w = all_windows(track)
    alone = np.concatenate([model.predict(w[i : i + 1]) for i in range(len(w))])
    batch = predict_chunked(model.predict, w)
    t = track.stride_times
    a = integrate(t, alone[:, 0], alone[:, 1]).xy
    b = integrate(t, batch[:, 0], batch[:, 1]).xy
    return float(np.max(np.linalg.norm(a - b, axis=1)))


def check_inputs(args: argparse.Namespace) -> None:
    """Every named run exists (checked before --out is touched); without torch this import
    fails first, and `ionet` names the train extra."""
    from ionet.training import classifier, train

    for text in [*args.model, *args.reference]:
        run_dir, _ = parse_model_arg(text)
        if not (run_dir / train.CHECKPOINT).is_file():
            raise CommandError(
                f"{run_dir} is not an `ionet train` run folder (no {train.CHECKPOINT}); "
                "pass the --out folder of `ionet train`"
            )
    if args.classifier and not (args.classifier / classifier.CHECKPOINT).is_file():
        raise CommandError(
            f"{args.classifier} holds no {classifier.CHECKPOINT}; "
            "pass the --out folder of `ionet train --classifier`"
        )


def run(args: argparse.Namespace) -> int:
    check_inputs(args)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")
    start = time.monotonic()
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    kept, old_classifier = carried_over(out, args.keep, keep_classifier=args.classifier is None)
    _remove_unkept(out, kept, old_classifier)
    splits = [s for s in args.eval.split(",") if s]
    entries = []
    track_cache: dict[tuple[str, str, int], list[Track]] = {}
    jobs = [(t, False) for t in args.model] + [(t, True) for t in args.reference]
    for text, reference in jobs:
        run_dir, name = parse_model_arg(text)
        entry, summary = export_run(run_dir, name, out)
        entry["role"] = "reference" if reference else "candidate"
        entry["metrics"] = {"val_torch_selection": lean(summary["val"])}
        _score(entry, summary["config"], out, args.data, splits, track_cache)
        if reference:
            # Scored at both precisions above; shipped as int8 only to keep models/ small.
            (out / entry["files"].pop("fp32")["file"]).unlink()
        entries.append(entry)

    defaults = pick_defaults(entries, dict(d.split("=", 1) for d in args.default))
    entries += kept
    manifest = _manifest(args, defaults, entries, out, old_classifier)
    invariance = _batch_invariance(manifest, entries, out, args.data)
    manifest["batch_invariance"] = invariance
    manifest["default_precision"], manifest["precision_reason"] = pick_precision(
        args.precision, entries, manifest["defaults"], invariance
    )

    (out / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n")
    for precision in ("fp32", "int8"):
        ModelRegistry.load(out, precision=precision)  # the result must load as the service does
    log.info(
        "wrote %s (%d models, %.1f MB) in %.0f s",
        out,
        len(entries),
        sum(p.stat().st_size for p in out.glob("*.onnx")) / 1e6,
        time.monotonic() - start,
    )
    return 0


def _remove_unkept(out: Path, kept: list[dict[str, Any]], classifier: dict | None) -> None:
    """The ONNX files of `out` that no kept entry (or kept classifier) names."""
    keep_files = {f["file"] for e in kept for f in e["files"].values()}
    if classifier:
        keep_files.add(classifier["file"])
    for old in out.glob("*.onnx"):
        if old.name not in keep_files:
            old.unlink()


def _score(
    entry: dict[str, Any],
    cfg: dict[str, Any],
    out: Path,
    data: Path,
    splits: list[str],
    track_cache: dict[tuple[str, str, int], list[Track]],
) -> None:
    """Score an exported entry at both precisions on each split, into entry["metrics"]."""
    # Every model of an attachment is scored on the same recordings (all datasets'); the
    # joint model per attachment too, so it can compete for each attachment's default.
    scored = list(ATTACHMENTS) if cfg["attachment"] == JOINT else [cfg["attachment"]]
    for precision in ("fp32", "int8"):
        sess = open_session(out, entry["files"][precision], input_dims(entry), [None, 2], 2)
        model = OdometryModel(entry, precision, sess)
        for split in splits:
            parts = {}
            for att in scored:
                key = (att, split, cfg["offset"])
                if key not in track_cache:
                    track_cache[key] = load_tracks(data, att, SOURCES, split, cfg["offset"])
                parts[att] = evaluate(model.predict, track_cache[key])
                if cfg["attachment"] == JOINT:
                    by_att = entry["metrics"].setdefault("by_attachment", {})
                    by_att.setdefault(att, {})[f"{split}_{precision}"] = lean(parts[att])
            total = summarise([p for m in parts.values() for p in m["per_track"]])
            entry["metrics"][f"{split}_{precision}"] = lean(total)
            log.info(
                "%s %s %s: ATE %.2f m, RPE10 %.2f m",
                entry["name"],
                precision,
                split,
                total["ate"],
                total["rpe10"],
            )


def _manifest(
    args: argparse.Namespace,
    defaults: dict[str, dict[str, str]],
    entries: list[dict[str, Any]],
    out: Path,
    old_classifier: dict | None,
) -> dict[str, Any]:
    """The manifest of the exported entries, without the batch-invariance measurements."""
    bias = {"attachments": sorted(args.gyro_bias), "params": asdict(GyroBiasParams())}
    return {
        "schema_version": 1,
        "created": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "about": "IONet odometry models (Chen et al., AAAI 2018) and the attachment classifier. "
        "See MODEL_CARD.md. Load with ionet.core.registry.ModelRegistry.",
        "defaults": {a: d["model"] for a, d in defaults.items()},
        "default_reasons": {a: d["reason"] for a, d in defaults.items()},
        "fallback": args.fallback,
        "models": entries,
        "licences": LICENCES,
        "classifier": classifier_entry(args.classifier, out) if args.classifier else old_classifier,
        "motion": {"params": asdict(MotionParams())},
        "heading_drift": {"attachments": sorted(args.drift)} if args.drift else None,
        "gyro_bias": bias if args.gyro_bias else None,
    }


def _batch_invariance(
    manifest: dict[str, Any], entries: list[dict[str, Any]], out: Path, data: Path
) -> dict[str, dict[str, Any]]:
    """Batch invariance per precision, measured on the handheld default: 64 windows of
    different test recordings (as the cross-session batcher mixes devices) and one whole test
    sequence streamed against its batch."""
    from ionet.training.export import batch_invariance

    probe_name = manifest["defaults"].get("handheld") or entries[0]["name"]
    probe = next(e for e in entries if e["name"] == probe_name)
    tracks = load_tracks(data, probe["attachment"], SOURCES, "test")
    rng = np.random.default_rng(0)
    mix = np.stack(
        [
            all_windows(t)[rng.integers(len(t.ends))]
            for t in tracks
            for _ in range(64 // len(tracks) + 1)
        ]
    )[:64]
    invariance = {}
    for precision in ("fp32", "int8"):
        sess = open_session(out, probe["files"][precision], input_dims(probe), [None, 2], 1)
        model = OdometryModel(probe, precision, sess)
        invariance[precision] = {
            **batch_invariance(model.predict, mix),
            "model": probe_name,
            "stream_vs_batch_max_position_diff_m": stream_vs_batch(model, tracks[0]),
            "sequence": tracks[0].name,
        }
        log.info("batch invariance %s: %s", precision, invariance[precision])
    return invariance
