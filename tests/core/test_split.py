"""The split file assigns whole sequences (or contiguous blocks of one) and never overlaps."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from ionet.core.readers import find_recordings
from ionet.core.split import crop, load_split, select


def test_every_entry_is_a_known_split() -> None:
    for name, entry in load_split().items():
        if isinstance(entry, dict):
            blocks = sorted(entry.values())
            assert blocks[0][0] == 0.0 and blocks[-1][1] == 1.0, name
            assert all(a[1] == b[0] for a, b in itertools.pairwise(blocks)), name
        else:
            assert entry in ("train", "val", "test"), name


def test_unknown_split_is_rejected() -> None:
    with pytest.raises(ValueError, match="unknown split"):
        select([], "dev")


def test_split_covers_every_real_sequence_without_overlap(data_root: Path) -> None:
    recs = find_recordings(data_root)
    table = load_split()
    assert {r.name for r in recs} == set(table)
    parts = {s: select(recs, s) for s in ("train", "val", "test")}
    assert all(parts.values())
    pocket = {s: [r for r in p if r.name.startswith("oxiod/pocket")] for s, p in parts.items()}
    spans = sorted((r.t[0], r.t[-1]) for p in pocket.values() for r in p)
    assert len(spans) == 3 and all(a[1] < b[0] for a, b in itertools.pairwise(spans))
    assert len(select(recs, "all")) == len(recs)


def test_crop_keeps_ground_truth_around_the_block(data_root: Path) -> None:
    rec = find_recordings(data_root / "ridi" if (data_root / "ridi").exists() else data_root)[0]
    part = crop(rec, 0.25, 0.5)
    assert part.duration == pytest.approx(0.25 * rec.duration, abs=0.02)
    assert part.gt is not None
    assert part.gt.t[0] <= part.t[0] and part.gt.t[-1] >= part.t[-1]
    assert np.all(np.diff(part.t) > 0)
