"""Accounting for samples a client sent that were not used: metric reason and error code."""

from __future__ import annotations

from ionet.api.errors import Code
from ionet.api.prometheus import Metrics
from ionet.core.tracker import Drops

# Drops field -> (metric reason, error code, what was wrong with the sample).
DROPS = {
    "duplicate": ("duplicate", Code.DUPLICATE_TIME, "a time equal to the previous one"),
    "out_of_order": ("out_of_order", Code.TIME_BACKWARDS, "a time before the previous one"),
    "nonfinite": ("non_finite", Code.NON_FINITE, "a NaN or infinite value"),
}
MALFORMED = "malformed"  # rows inside frames rejected as a whole
OUT_OF_RANGE = "out_of_range"  # finite values beyond any phone's (protocol.T_MAX etc.)
DROP_REASONS = (*(reason for reason, _, _ in DROPS.values()), MALFORMED, OUT_OF_RANGE)


def count_drops(metrics: Metrics, drops: Drops) -> list[tuple[Code, int, str]]:
    """Count `drops` into metrics; what to report to the client."""
    found = []
    for field, (reason, code, what) in DROPS.items():
        n = getattr(drops, field)
        if n:
            metrics.samples_dropped.labels(reason=reason).inc(n)
            found.append((code, n, what))
    if drops.switches:
        metrics.attachment_switches.inc(drops.switches)
    # Not a drop (the samples are used, a new segment starts): counted as an error here; the
    # stream's session says so in a `sparse_gap` message, the counters of `end` and of a REST
    # answer carry it.
    if drops.gaps_sparse:
        metrics.errors.labels(code=Code.SPARSE_GAP).inc(drops.gaps_sparse)
    return found
