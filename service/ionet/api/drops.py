"""Accounting for samples a client sent that were not used: metric reason and error code."""

from __future__ import annotations

from ionet.api.errors import Code
from ionet.api.metrics import Metrics

# Tracker counter -> (metric reason, error code, what was wrong with the sample).
DROPS = {
    "dropped_duplicate": ("duplicate", Code.DUPLICATE_TIME, "a time equal to the previous one"),
    "dropped_out_of_order": ("out_of_order", Code.TIME_BACKWARDS, "a time before the previous one"),
    "dropped_nonfinite": ("non_finite", Code.NON_FINITE, "a NaN or infinite value"),
}
MALFORMED = "malformed"  # rows inside frames rejected as a whole
OUT_OF_RANGE = "out_of_range"  # finite values beyond any phone's (protocol.T_MAX etc.)
DROP_REASONS = (*(reason for reason, _, _ in DROPS.values()), MALFORMED, OUT_OF_RANGE)


def count_drops(
    metrics: Metrics, before: dict[str, int], after: dict[str, int]
) -> list[tuple[Code, int, str]]:
    """Count into metrics the drops between two Tracker counter snapshots; what to report."""
    found = []
    for key, (reason, code, what) in DROPS.items():
        n = after[key] - before[key]
        if n:
            metrics.samples_dropped.labels(reason=reason).inc(n)
            found.append((code, n, what))
    if switches := after["attachment_switches"] - before["attachment_switches"]:
        metrics.attachment_switches.inc(switches)
    # Not a drop (the samples are used, a new segment starts) and not sent as a message: the
    # counters of `end` and of a REST answer carry it.
    gaps = after["gaps_sparse"] - before["gaps_sparse"]
    if gaps:
        metrics.errors.labels(code=Code.SPARSE_GAP).inc(gaps)
    return found
