"""`ionet crossval`: train every fold, score held-out recordings, print the tables."""

from __future__ import annotations

import argparse
import json
import logging
import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict
from pathlib import Path
from typing import Any

from ionet.cli_errors import CommandError
from ionet.core.folds import BY_USER, load_folds
from ionet.core.readers import DEFAULT_DATA
from ionet.training.config import NETWORKS, TrainConfig
from ionet.training.train_command import add_shape_options


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "crossval",
        help="cross-validate the joint model by whole recording (IONet vs PDR vs still)",
        description="Each fold of ionet/data/folds.json is held out in turn: a joint model is "
        "trained on the other folds (the next fold for early stopping) and the held-out "
        "recordings are scored through the serving path.",
    )
    p.add_argument("--data", type=Path, default=DEFAULT_DATA, help="datasets root")
    p.add_argument("--out", type=Path, required=True, help="folder for fold runs and tables")
    p.add_argument("--folds", default="all", help="comma-separated fold numbers, or all")
    p.add_argument(
        "--fold-file",
        help="the fold assignment: a JSON file like service/ionet/data/folds.json, or "
        f"{BY_USER} for one walker per fold (default: folds.json, by whole recording)",
    )
    p.add_argument("--jobs", type=int, default=2, help="folds trained side by side")
    p.add_argument("--retrain", action="store_true", help="train even where a fold has a model")
    p.add_argument(
        "--network",
        choices=NETWORKS,
        default="stride",
        help="as `ionet train --network`",
    )
    add_shape_options(p)
    p.add_argument("--augment", default="all", help="as `ionet train --augment`")
    p.add_argument("--epochs", type=int, default=15, help="most epochs per fold")
    p.add_argument("--patience", type=int, default=4, help="early-stopping patience (epochs)")
    p.add_argument("--max-minutes", type=float, default=30.0, help="time budget per fold")
    p.add_argument("--train-stride", type=int, default=10, help="as `ionet train`")
    p.add_argument("--seed", type=int, default=0, help="fold k trains with seed + k")
    p.add_argument("--dropout", type=float, default=0.25, help="LSTM dropout")
    p.add_argument("--weight-decay", type=float, default=0.0, help="AdamW's decoupled decay")
    p.add_argument(
        "--fixes-every",
        type=float,
        default=60.0,
        help="score each held-out segment also with a fix drawn from its truth every this many "
        "seconds (core.with_fixes)",
    )
    p.add_argument("--fix-sigma", type=float, default=3.0, help="the fixes' noise, m per axis")
    p.add_argument(
        "--write-uncertainty",
        type=Path,
        metavar="MANIFEST",
        help="write the stride noise calibrated on the held-out tracks outside test into this "
        "manifest's uncertainty block (training.calibrate; default: only report it)",
    )
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ionet.core.split import load_split
    from ionet.core.with_fixes import FixPlan
    from ionet.training.calibrate import markdown as calibration_markdown
    from ionet.training.calibrate import uncertainty_block
    from ionet.training.crossval import run_fold, score_fixes_fold
    from ionet.training.crossval_report import (
        addons_markdown,
        choose_addons,
        fixes_markdown,
        fixes_summary,
        length_by_walker,
        length_markdown,
        markdown,
        plot,
        resolve,
        summarise,
    )
    from ionet.training.data import JOINT

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")
    if not args.data.is_dir():
        raise CommandError(f"no datasets at {args.data}; pass --data DIR (OxIOD, ADVIO, RIDI)")
    k = int(load_folds(args.fold_file)["k"])
    folds = list(range(k)) if args.folds == "all" else [int(f) for f in args.folds.split(",")]
    cfg = TrainConfig(
        attachment=JOINT,
        network=args.network,
        hidden=args.hidden,
        embed=args.embed,
        chunk=args.chunk,
        augment=args.augment,
        epochs=args.epochs,
        patience=args.patience,
        max_minutes=args.max_minutes,
        train_stride=args.train_stride,
        seed=args.seed,
        dropout=args.dropout,
        weight_decay=args.weight_decay,
        threads=1,
    )
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "config.json").write_text(json.dumps(asdict(cfg), indent=1))
    ctx = mp.get_context("spawn")  # torch and onnxruntime threads do not survive fork
    with ProcessPoolExecutor(max_workers=args.jobs, mp_context=ctx) as pool:
        futures = [
            pool.submit(run_fold, cfg, args.data, args.out, f, args.retrain, args.fold_file)
            for f in folds
        ]
        rows = [r for fut in futures for r in fut.result()]
        choice = choose_addons(rows, load_split())
        plan = FixPlan(every_s=args.fixes_every, sigma_m=args.fix_sigma)
        chosen = choice["attachments"]
        futures = [
            pool.submit(score_fixes_fold, args.data, args.out, f, chosen, plan, args.fold_file)
            for f in folds
        ]
        fix_rows = [r for fut in futures for r in fut.result()]
    summary = {
        "addons": choice,
        "groups": summarise(resolve(rows, chosen)),
        "fixes": fixes_summary(fix_rows),
        "length_by_walker": length_by_walker(rows),
    }
    calibrated = _calibrate(args.out, fix_rows, args.jobs)
    if args.write_uncertainty:
        _write_uncertainty(args.write_uncertainty, uncertainty_block(calibrated))
    (args.out / "rows.json").write_text(json.dumps(rows, indent=1))
    (args.out / "fix_rows.json").write_text(json.dumps(fix_rows, indent=1))
    (args.out / "uncertainty.json").write_text(json.dumps(calibrated, indent=1))
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1))
    table = (
        markdown(summary["groups"])
        + addons_markdown(choice)
        + length_markdown(summary["length_by_walker"])
        + fixes_markdown(summary["fixes"], plan.every_s, plan.sigma_m)
        + calibration_markdown(calibrated)
    )
    (args.out / "crossval.md").write_text(table)
    plot(summary["groups"], args.out / "crossval.png")
    print(table)
    return 0


def _calibrate(out: Path, fix_rows: list[dict[str, Any]], jobs: int) -> dict[str, Any]:
    """The stride noise per attachment calibrated on the held-out tracks the fixes pass saved,
    starting from the shipped manifest's."""
    from ionet.core.filter import stride_noise_of
    from ionet.core.registry import DEFAULT_MODELS_DIR, MANIFEST
    from ionet.core.split import load_split
    from ionet.training.calibrate import calibrate, load_held_out
    from ionet.training.crossval_report import base_name, choice_group

    shipped = json.loads((DEFAULT_MODELS_DIR / MANIFEST).read_text())
    current = stride_noise_of(shipped)
    groups = {r["sequence"]: choice_group(r["attachment"]) for r in fix_rows}
    segments = load_held_out(out, groups, load_split(), base_name)
    return calibrate(segments, current, jobs)


def _write_uncertainty(manifest: Path, block: dict[str, dict[str, float]]) -> None:
    doc = json.loads(manifest.read_text())
    doc["uncertainty"] = {
        "about": "per-stride noise of the filter (core.filter.StrideNoise) per attachment, "
        "calibrated on the cross-validated held-out tracks outside the test split by `ionet "
        "crossval --write-uncertainty` (training.calibrate): the grid value whose 1- and "
        "2-sigma ellipses, without fixes and with a fix a minute, hold shares of the true "
        "positions nearest a 2-D Gaussian's (docs/uncertainty.md); body walks judged handheld",
        "attachments": block,
    }
    manifest.write_text(json.dumps(doc, indent=1) + "\n")
