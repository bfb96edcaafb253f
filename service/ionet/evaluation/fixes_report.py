"""`ionet evaluate --fixes-every S`: the filter between fixes against reset-at-fixes and PDR
through the same filter, and the uncertainty's coverage (core.with_fixes)."""

from __future__ import annotations

import sys
import warnings
from collections import defaultdict

import numpy as np

from ionet.core.baselines.ionet_method import shipped
from ionet.core.baselines.pdr import pdr
from ionet.core.recording import Recording
from ionet.core.with_fixes import COVERAGE_1, COVERAGE_2, FixPlan, FixScores, score_recording
from ionet.evaluation.report import format_table

HEADER = (
    "sequence",
    "fixes",
    "rejected",
    "filter",
    "smoothed",
    "pdr+filter",
    "reset",
    "filter/reset",
    "smoothed/reset",
    "1s fixed",
    "2s fixed",
    "1s plain",
    "2s plain",
    "1s smoothed",
    "2s smoothed",
)


def _row(name: str, s: FixScores) -> list[str | float | int]:
    nan = float("nan")
    return [
        name,
        s.fixes_used + s.fixes_rejected,
        s.fixes_rejected,
        s.filter,
        s.smoothed,
        s.pdr_filter,
        s.reset,
        s.filter / s.reset if s.reset else nan,
        s.smoothed / s.reset if s.reset else nan,
        s.with_fixes.one,
        s.with_fixes.two,
        s.without.one,
        s.without.two,
        s.smoothed_coverage.one,
        s.smoothed_coverage.two,
    ]


def fixes_report(
    recordings: list[Recording], plan: FixPlan, attachment: str, precision: str | None
) -> str:
    """Per recording and per dataset: absolute ATE [m] from the first fix, and the shares of
    true positions inside the 1- and 2-sigma ellipses with fixes, without, and smoothed."""
    rows, by_source = [], defaultdict(list)
    for k, rec in enumerate(recordings, 1):
        print(f"fixes: {k}/{len(recordings)} {rec.name}", file=sys.stderr, flush=True)
        registry = shipped(precision)
        hint = rec.attachment if attachment == "true" else None
        mode = hint if hint in registry.attachments else "auto"
        s = score_recording(registry, rec, mode, pdr(rec), plan).scores
        rows.append(_row(rec.name, s))
        by_source[rec.source].append(s)
    means: list[list[str | float | int]] = []
    for source, scores in sorted(by_source.items()):
        table = np.array([_row("", s)[1:] for s in scores], dtype=np.float64)
        with warnings.catch_warnings():  # a column no recording defines stays NaN, shown "-"
            warnings.simplefilter("ignore", RuntimeWarning)
            means.append([f"{source} (mean)", *np.nanmean(table, axis=0).tolist()])
    return (
        f"fixes every {plan.every_s:g} s, sigma {plan.sigma_m:g} m (seed {plan.seed}), in a "
        f"world frame turned per recording; ATE [m] from the first fix, no alignment; "
        f"coverage: a 2-D Gaussian gives "
        f"{COVERAGE_1:.0%} (1s) and {COVERAGE_2:.0%} (2s)\n\n" + format_table(HEADER, rows + means)
    )
