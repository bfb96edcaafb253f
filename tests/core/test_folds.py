"""Cross-validation folds: stratified, each recording held out once, blocks kept apart."""

from __future__ import annotations

from collections import Counter

import numpy as np

from ionet.core.folds import BLOCKS, BY_USER, fold_table, load_folds, make_folds
from ionet.core.readers import find_recordings
from ionet.core.split import select
from ionet.core.synthetic import synthesize


def recordings():
    recs = []
    for i, (source, att) in enumerate(
        [("oxiod", "handheld")] * 4 + [("advio", "handheld")] * 6 + [("oxiod", "pocket")]
    ):
        r = synthesize(att, 30.0, seed=i)
        recs.append(r.__class__(**{**r.__dict__, "name": f"{source}/{att}/{i}", "source": source}))
    return recs


def test_every_recording_is_held_out_exactly_once_and_folds_mix_datasets() -> None:
    recs = recordings()
    folds = make_folds(recs, k=3)
    table = folds["sequences"]
    assert table["oxiod/pocket/10"] == BLOCKS
    per_fold = Counter(v for v in table.values() if v != BLOCKS)
    assert max(per_fold.values()) - min(per_fold.values()) <= 1
    durations = {r.name: r.duration for r in recs}
    held = Counter()
    for k in range(3):
        t = fold_table(folds, k, durations)
        tests = {r.name for r in select(recs, "test", t) if "[" not in r.name}
        vals = {r.name for r in select(recs, "val", t) if "[" not in r.name}
        trains = {r.name for r in select(recs, "train", t) if "[" not in r.name}
        assert not (tests & trains) and not (tests & vals) and not (vals & trains)
        held.update(tests)
        assert {n.split("/")[0] for n in tests} == {"oxiod", "advio"}
    assert set(held.values()) == {1} and len(held) == len(recs) - 1


def test_time_blocks_leave_a_gap_around_the_held_out_block() -> None:
    recs = recordings()
    folds = make_folds(recs, k=3)
    pocket = [r for r in recs if r.attachment == "pocket"]
    covered = []
    for k in range(3):
        t = fold_table(folds, k, {r.name: r.duration for r in recs})
        test = select(pocket, "test", t)[0]
        covered.append(test.t)
        for split in ("train", "val"):
            for block in select(pocket, split, t):
                gap = min(abs(block.t[0] - test.t[-1]), abs(test.t[0] - block.t[-1]))
                assert gap >= folds["gap_s"] - 0.02
    allt = np.concatenate(covered)
    assert len(np.unique(allt)) == len(pocket[0].t)  # the test blocks tile the recording


def test_committed_folds_cover_the_datasets(data_root) -> None:
    recs = find_recordings(data_root)
    assert load_folds()["sequences"] == make_folds(recs, load_folds()["k"])["sequences"]


def test_folds_by_walker_hold_out_every_walk_of_one_person_and_train_on_the_rest() -> None:
    by_user, whole = load_folds(BY_USER), load_folds()
    assert set(by_user["sequences"]) == set(whole["sequences"])
    durations = dict.fromkeys(whole["sequences"], 60.0)
    for fold in range(by_user["k"]):
        table = fold_table(by_user, fold, durations)
        held = sorted(n for n, v in table.items() if v == "test")
        people = {
            n.split("/")[2] if n.startswith("oxiod") else n.split("/")[1].split("_")[0]
            for n in held
        }
        assert len(held) >= 1 and len(people) == 1, held
        others = [n for n, v in by_user["sequences"].items() if v >= by_user["k"]]
        assert all(table[n] == "train" for n in others)  # ADVIO, trolley, pocket: always
    assert by_user["sequences"]["advio/advio-01"] >= by_user["k"]
