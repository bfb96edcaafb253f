"""Plain-text tables and the JSON file of evaluation records."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ionet.evaluation.runner import Record

METRICS = (
    "ate",
    "rte60",
    "rpe10",
    "p90",
    "end_pct",
    "err50",
    "err100",
    "length_pct",
    "length10_pct",
)
# Columns of the aggregate tables: (metric, statistic).
SUMMARY = (
    ("ate", "median"),
    ("ate", "mean"),
    ("rpe10", "median"),
    ("rpe10", "mean"),
    ("rte60", "median"),
    ("p90", "median"),
    ("end_pct", "median"),
    ("length10_pct", "median"),
)

Cell = str | float | int


def _cell(v: Cell) -> str:
    if isinstance(v, float):
        return "-" if math.isnan(v) else f"{v:.2f}"
    return str(v)


def format_table(header: Sequence[str], rows: Sequence[Sequence[Cell]]) -> str:
    """Aligned plain-text table: text left-aligned, numbers right-aligned, NaN shown as '-'."""
    text = [[_cell(v) for v in row] for row in rows]
    numeric = [all(not isinstance(row[i], str) for row in rows) for i in range(len(header))]
    width = [
        max(len(h), *(len(r[i]) for r in text)) if text else len(h) for i, h in enumerate(header)
    ]

    def line(cells: Sequence[str]) -> str:
        parts = [
            c.rjust(w) if num else c.ljust(w)
            for c, w, num in zip(cells, width, numeric, strict=True)
        ]
        return "  ".join(parts).rstrip()

    rule = "  ".join("-" * w for w in width)
    return "\n".join([line(header), rule, *(line(r) for r in text)])


def sequence_table(records: Sequence[Record]) -> str:
    """One row per (sequence, method) with every metric."""
    header = ["sequence", "attachment", "method", "duration_s", "path_m", *METRICS]
    rows: list[list[Cell]] = [
        [
            r.sequence,
            r.attachment,
            r.method,
            r.duration_s,
            r.path_m,
            *(getattr(r, m) for m in METRICS),
        ]
        for r in records
    ]
    return format_table(header, rows)


def stops_table(records: Sequence[Record]) -> str:
    """One row per (sequence, method): how far the track moves while the phone is still."""
    fields = ("still_min", "still_m_per_min", "rest_added_max_m", "rest_ate_growth_pct")
    rows: list[list[Cell]] = [
        [r.sequence, r.method, *(getattr(r, f) for f in fields)] for r in records
    ]
    return format_table(["sequence", "method", *fields], rows)


@dataclass
class Aggregate:
    """Statistics of one method's records within one group (an attachment, a source...)."""

    group: str
    method: str
    n: int
    median: dict[str, float]
    mean: dict[str, float]


def _stat(values: list[float], fn: str) -> float:
    # Undefined metrics (NaN: e.g. err100 on a short walk) are left out, not counted as zero.
    finite = [v for v in values if math.isfinite(v)]
    if not finite:
        return float("nan")
    return float(np.median(finite) if fn == "median" else np.mean(finite))


def aggregate(records: Sequence[Record], key: str) -> list[Aggregate]:
    """Per value of the record field `key` (sorted) and per method (in first-seen order)."""
    methods = list(dict.fromkeys(r.method for r in records))
    groups = sorted({getattr(r, key) for r in records})
    out = []
    for g in groups:
        for m in methods:
            sel = [r for r in records if getattr(r, key) == g and r.method == m]
            if not sel:
                continue
            values = {k: [getattr(r, k) for r in sel] for k in METRICS}
            out.append(
                Aggregate(
                    group=g,
                    method=m,
                    n=len(sel),
                    median={k: _stat(v, "median") for k, v in values.items()},
                    mean={k: _stat(v, "mean") for k, v in values.items()},
                )
            )
    return out


def aggregate_table(records: Sequence[Record], key: str) -> str:
    """Medians and means per group and method, the methods of a group side by side."""
    header = [key, "method", "n", *(f"{m} {s}" for m, s in SUMMARY)]
    rows: list[list[Cell]] = [
        [a.group, a.method, a.n, *(getattr(a, s)[m] for m, s in SUMMARY)]
        for a in aggregate(records, key)
    ]
    return format_table(header, rows)


def write_json(path: Path, records: Sequence[Record]) -> None:
    """The records as a JSON list (undefined metrics as null)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps([r.to_json() for r in records], indent=1) + "\n")
