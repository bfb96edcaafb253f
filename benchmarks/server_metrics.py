"""The server's own view from /metrics: scrapes, counter increases and histogram quantiles
between two scrapes (as Prometheus computes them)."""

from __future__ import annotations

import math

import httpx

from benchmarks.progress import log


def scrape(base: str) -> dict[tuple[str, tuple[tuple[str, str], ...]], float]:
    """Every sample of /metrics as {(name, sorted labels): value}."""
    from prometheus_client.parser import text_string_to_metric_families

    try:
        text = httpx.get(f"{base}/metrics", timeout=20.0, trust_env=False).text
    except httpx.HTTPError as err:  # a saturated server: the step's own figures still count
        log(f"warning: /metrics scrape failed ({err!r}); server-side figures missing")
        return {}
    out = {}
    for fam in text_string_to_metric_families(text):
        for s in fam.samples:
            out[(s.name, tuple(sorted(s.labels.items())))] = float(s.value)
    return out


def delta(a: dict, b: dict, name: str, by: str | None = None) -> dict[str, float]:
    """Increase of counter samples `name` between scrapes, summed per label `by`."""
    out: dict[str, float] = {}
    for (n, labels), v in b.items():
        if n != name:
            continue
        key = dict(labels).get(by, "") if by else ""
        out[key] = out.get(key, 0.0) + v - a.get((n, labels), 0.0)
    return out


def histogram_quantile(q: float, a: dict, b: dict, name: str) -> float:
    """Prometheus-style quantile of histogram `name`'s increase between two scrapes."""
    buckets: dict[float, float] = {}
    for (n, labels), v in b.items():
        if n == f"{name}_bucket":
            le = float(dict(labels)["le"])
            buckets[le] = buckets.get(le, 0.0) + v - a.get((n, labels), 0.0)
    if not buckets:
        return math.nan
    bounds = sorted(buckets)
    total = buckets[bounds[-1]]
    if total <= 0:
        return math.nan
    rank, prev_le, prev_c = q * total, 0.0, 0.0
    for le in bounds:
        c = buckets[le]
        if c >= rank:
            if math.isinf(le):
                return prev_le
            return prev_le + (le - prev_le) * (rank - prev_c) / max(c - prev_c, 1e-12)
        prev_le, prev_c = le, c
    return bounds[-2] if len(bounds) > 1 else math.nan
