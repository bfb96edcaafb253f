"""`ionet evaluate`: score odometry methods on recordings and print side-by-side tables."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from ionet.cli_errors import CommandError, read_recordings
from ionet.core.baselines import method_names
from ionet.core.baselines.ionet_method import ATTACHMENT_MODES
from ionet.core.readers import DEFAULT_DATA
from ionet.core.recording import ATTACHMENTS, Recording
from ionet.core.registry import PRECISIONS, ModelError
from ionet.core.split import SPLITS, select
from ionet.core.synthetic import synthesize
from ionet.core.with_fixes import FixPlan
from ionet.evaluation.fixes_report import fixes_report
from ionet.evaluation.report import aggregate_table, sequence_table, stops_table, write_json
from ionet.evaluation.runner import Run, prepare, run_all

DEFAULT_METHODS = "ionet,pdr,sins,still"
SYNTHETIC_S = 120.0


def parse_methods(text: str) -> list[str]:
    """'pdr,still' -> ['pdr', 'still'], every name checked against the registry."""
    names = [m.strip() for m in text.split(",") if m.strip()]
    unknown = [m for m in names if m not in method_names()]
    if not names or unknown:
        raise argparse.ArgumentTypeError(
            f"unknown method(s) {unknown or text!r}; choose from {','.join(method_names())}"
        )
    return list(dict.fromkeys(names))


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "evaluate",
        help="score odometry methods against ground truth",
        description=__doc__ + " Metrics: docs/metrics.md; baselines: docs/baselines.md.",
    )
    p.add_argument(
        "--method",
        type=parse_methods,
        default=parse_methods(DEFAULT_METHODS),
        help=f"comma-separated, of {','.join(method_names())} (default: {DEFAULT_METHODS})",
    )
    p.add_argument(
        "--data",
        type=Path,
        default=DEFAULT_DATA,
        help="dataset folder, one recording, or a CSV/JSON file",
    )
    p.add_argument(
        "--synthetic",
        action="store_true",
        help=f"score synthetic walks ({SYNTHETIC_S:.0f} s per attachment) instead of --data",
    )
    p.add_argument(
        "--split",
        choices=SPLITS,
        default=None,
        help="split of service/ionet/data/split.json; 'all' takes every recording "
        "found (default: test, or all when --data holds a single recording)",
    )
    p.add_argument(
        "--attachment",
        choices=ATTACHMENT_MODES,
        default="auto",
        help="ionet: let the classifier pick each window's model (auto), or use the "
        "recording's labelled attachment (true)",
    )
    p.add_argument(
        "--precision",
        choices=PRECISIONS,
        default=None,
        help="ionet: model precision (default: the manifest's default)",
    )
    p.add_argument("--json", type=Path, help="write the per-sequence records here")
    p.add_argument(
        "--plots",
        type=Path,
        help="write PNG tracks and error CDFs into this folder (needs the plots extra: "
        "pip install 'ionet[plots]')",
    )
    p.add_argument(
        "--fixes-every",
        type=float,
        metavar="S",
        help="also score dead reckoning between position fixes drawn from the ground truth "
        "every S seconds: the filter, PDR through it, reset at each fix (docs/uncertainty.md)",
    )
    p.add_argument(
        "--fix-sigma",
        type=float,
        default=3.0,
        metavar="M",
        help="with --fixes-every: the fixes' noise, m per axis (default %(default)s)",
    )
    p.set_defaults(run=run)


def load(data: Path, split: str | None, synthetic: bool) -> tuple[list[Recording], str]:
    """The recordings to score and a line saying where they came from."""
    if synthetic:
        recs = [synthesize(a, SYNTHETIC_S, seed=0) for a in ATTACHMENTS]
        return (
            recs,
            f"NOTE: --synthetic: these are SYNTHETIC recordings "
            f"({len(recs)} x {SYNTHETIC_S:.0f} s, one per attachment), not real data",
        )
    if not data.exists():
        raise CommandError(
            f"--data {data} does not exist; pass a dataset folder or file, "
            "or --synthetic for synthetic walks"
        )
    found = read_recordings(data)
    chosen = split or ("all" if len(found) == 1 else "test")
    origin = f"data: {data} (split {chosen}, {len(found)} recordings found)"
    return select(found, chosen), origin


def run(args: argparse.Namespace) -> int:
    write_plots: Callable[[Path, Sequence[Run]], list[Path]] | None = None
    if args.plots:  # before any work: a missing extra should not cost a whole evaluation
        try:
            from ionet.evaluation import plots
        except ImportError as err:
            raise CommandError(f"--plots: {err}") from None
        write_plots = plots.write_plots
    recordings, origin = load(args.data, args.split, args.synthetic)
    print(origin)
    no_gt = [r.name for r in recordings if r.gt is None]
    if no_gt:
        print(f"skipped, no ground truth to score against: {', '.join(no_gt)}", file=sys.stderr)
    recordings = prepare([r for r in recordings if r.gt is not None])
    if not recordings:
        print("nothing to evaluate: no recording with ground truth selected", file=sys.stderr)
        return 1
    options = {"ionet": {"attachment": args.attachment, "precision": args.precision}}
    try:
        runs = run_all(args.method, recordings, options=options)
    except ModelError as err:
        raise CommandError(
            f"{err} (--precision, or IONET_MODELS for another model folder)"
        ) from None
    records = [r.record for r in runs]
    print(
        f"\n{len(recordings)} sequences, methods {', '.join(args.method)} "
        "(errors in m, end_pct in % of path; '-' = undefined, see docs/metrics.md)\n"
    )
    print(sequence_table(records))
    print(
        "\nstops (docs/metrics.md#stops): minutes the truth stood still and the track's metres "
        "per such minute; three 20 s rests inserted: the most one added [m], the ATE's growth [%]\n"
    )
    print(stops_table(records))
    for key in ("attachment", "source"):
        print(f"\nper {key}:\n{aggregate_table(records, key)}")
    if args.fixes_every:
        plan = FixPlan(every_s=args.fixes_every, sigma_m=args.fix_sigma)
        print("\nbetween fixes (docs/uncertainty.md):\n")
        print(fixes_report(recordings, plan, args.attachment, args.precision))
    if args.json:
        write_json(args.json, records)
        print(f"\nwrote {len(records)} records to {args.json}")
    if write_plots is not None:
        files = write_plots(args.plots, runs)
        print(f"wrote {len(files)} plots under {args.plots}")
    if args.synthetic:  # repeated last: the tables above must not be mistaken for real results
        print(f"\n{origin}")
    return 0
