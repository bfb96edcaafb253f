"""Cross-validation folds: every recording scored by a model that never saw it.

Folds are made per dataset and attachment (so each fold mixes datasets like the whole does),
by whole recording; an attachment that a dataset has only one recording of (OxIOD pocket) is
cut into one contiguous time block per fold instead, with `gap_s` left out on both sides of
the scored block so no training window overlaps it. The assignment is committed as
`ionet/data/folds.json` and read from there, like the train/val/test split.
"""

from __future__ import annotations

import json
from collections import defaultdict
from importlib import resources
from pathlib import Path
from typing import Any

from ionet.core.recording import Recording

FOLDS = 5
GAP_S = 3.0  # > one 2 s window plus the 1 s of smoothed-label history
BLOCKS = "blocks"


def make_folds(recordings: list[Recording], k: int = FOLDS) -> dict[str, Any]:
    """Round-robin assignment by (dataset, attachment), continuing the rotation across groups
    so that small groups do not all land in fold 0."""
    groups: dict[tuple[str, str], list[str]] = defaultdict(list)
    for rec in recordings:
        groups[(rec.source, rec.attachment or "unknown")].append(rec.name)
    table: dict[str, int | str] = {}
    nxt = 0
    for key in sorted(groups):
        names = sorted(groups[key])
        if len(names) == 1:
            table[names[0]] = BLOCKS
            continue
        for name in names:
            table[name] = nxt % k
            nxt += 1
    return {
        "about": "Cross-validation folds (see core/folds.py and docs/crossval.md): a fold "
        "number per recording, or 'blocks' for one cut into a time block per fold.",
        "k": k,
        "gap_s": GAP_S,
        "sequences": dict(sorted(table.items())),
    }


BY_USER = "folds_by_user.json"  # one walker per fold (docs/crossval.md, length across users)


def load_folds(path: Path | str | None = None) -> dict[str, Any]:
    """The committed folds (`folds.json`), those by walker (BY_USER), or a file's."""
    if path is None or str(path) == BY_USER:
        name = "folds.json" if path is None else BY_USER
        return json.loads(resources.files("ionet.data").joinpath(name).read_text())
    return json.loads(Path(path).read_text())


def _blocks(k: int, test: int, val: int, gap: float) -> dict[str, list[list[float]]]:
    """Time fractions per split for a recording cut into k blocks, gaps around test and val."""
    edges = [i / k for i in range(k + 1)]
    out: dict[str, list[list[float]]] = {
        "test": [[edges[test], edges[test + 1]]],
        "val": [[edges[val] + gap, edges[val + 1] - gap]],
        "train": [],
    }
    held = sorted([(edges[test], edges[test + 1]), (edges[val], edges[val + 1])])
    lo = 0.0
    for a, b in held:
        if a - gap - lo > gap:
            out["train"].append([lo, a - gap] if lo == 0.0 else [lo + gap, a - gap])
        lo = b
    if 1.0 - lo > 2 * gap:
        out["train"].append([lo + gap, 1.0])
    return out


def fold_table(
    folds: dict[str, Any], test: int, durations: dict[str, float]
) -> dict[str, str | dict[str, list[list[float]]]]:
    """A `core.split.select` table for fold `test`: that fold is "test", the next one "val"
    (early stopping), the rest "train"."""
    k = int(folds["k"])
    val = (test + 1) % k
    table: dict[str, str | dict[str, list[list[float]]]] = {}
    for name, fold in folds["sequences"].items():
        if fold == BLOCKS:
            if name in durations:
                table[name] = _blocks(k, test, val, float(folds["gap_s"]) / durations[name])
        else:
            table[name] = "test" if fold == test else "val" if fold == val else "train"
    return table
