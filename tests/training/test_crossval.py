"""Cross-validation: tables from rows, the add-on choice (mean and worst segment), and one real
fold end to end."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")

from ionet.training.crossval_report import (
    addons_markdown,
    choose_addons,
    fixes_markdown,
    fixes_summary,
    length_by_walker,
    length_markdown,
    markdown,
    resolve,
    summarise,
    walker_of,
)

pytestmark = pytest.mark.torch


def rows(n: int = 6) -> list[dict]:
    rng = np.random.default_rng(0)
    out = []
    for i in range(n):
        for method, scale in (
            ("ionet_drift", 0.5),
            ("ionet_plain", 0.8),
            ("ionet_bias", 1.0),
            ("ionet_drift_bias", 1.1),
            ("pdr", 1.0),
            ("still", 3.0),
            ("gt_direction", 0.3),
            ("gt_length_drift", 0.45),
            ("gt_length_plain", 0.7),
        ):
            base = 2.0 + rng.random()
            out.append(
                {
                    "sequence": f"advio/advio-{i:02d}",
                    "source": "advio",
                    "attachment": "handheld" if i % 2 else "trolley",
                    "method": method,
                    "ate": scale * base,
                    "rpe10": scale * base / 2 if i else None,
                    "still_moved_m": 0.01,
                    "still_min": 0.5,
                    **({"rest_added_m": 0.02, "rest_ate_growth_pct": 1.0} if i < 2 else {}),
                }
            )
    return out


def test_an_addon_that_hurts_one_segment_is_not_shipped_whatever_the_mean() -> None:
    r = rows()
    chosen = choose_addons(r, {})
    assert chosen["attachments"] == {"handheld": "drift", "trolley": "drift"}
    # Drift much better on average for trolley, but 20 % worse than plain on one walk.
    plain = {x["sequence"]: x["ate"] for x in r if x["method"] == "ionet_plain"}
    for row in r:
        if row["attachment"] == "trolley" and row["method"] == "ionet_drift":
            row["ate"] = (
                1.2 * plain["advio/advio-00"] if row["sequence"] == "advio/advio-00" else 0.1
            )
    chosen = choose_addons(r, {})
    assert chosen["attachments"]["trolley"] == "plain"  # bias and both are worse than plain
    d = chosen["outside_test"]["trolley"]["drift"]
    assert not d["passes"] and d["worst_ratio"] == pytest.approx(1.2)
    # The choice never looks at the test split: with that walk in it, drift ships.
    assert choose_addons(r, {"advio/advio-00": "test"})["attachments"]["trolley"] == "drift"
    table = addons_markdown(chosen)
    assert "| attachment | plain | drift | bias | drift_bias | shipped |" in table
    assert "(1.20) ✗" in table and table.rstrip().endswith("| plain |")


def test_body_segments_judge_the_handheld_settings() -> None:
    r = [{**x, "attachment": "body"} if x["attachment"] == "trolley" else x for x in rows()]
    assert set(choose_addons(r, {})["attachments"]) == {"handheld"}


def test_summary_ratios_and_intervals() -> None:
    r = resolve(rows(), {"handheld": "drift", "trolley": "plain"})
    s = summarise(r)
    assert list(s) == ["advio", "advio/handheld", "advio/trolley", "all"]
    g = s["advio/handheld"]
    assert g["n"] == 3
    ratio = g["ratios"]["pdr"]["ate"]
    assert 0.4 < ratio["ratio"] < 0.7 and ratio["ci"][0] <= ratio["ratio"] <= ratio["ci"][1]
    tro = s["advio/trolley"]["ratios"]["pdr"]["ate"]["ratio"]
    assert 0.6 < tro < 1.0  # trolley keeps the variant without drift elimination
    ate = s["all"]["methods"]["ionet"]["ate"]
    assert ate["ci"][0] <= ate["mean"] <= ate["ci"][1]
    # RPE10 undefined on one segment: means over the others, still finite.
    assert np.isfinite(s["all"]["methods"]["ionet"]["rpe10"]["mean"])
    assert s["advio/handheld"]["worst_vs_plain"]["ratio"] < 1.0
    assert s["advio/trolley"]["worst_vs_plain"]["ratio"] == pytest.approx(1.0)
    stops = s["all"]["stops"]["ionet"]
    assert stops["still_m_per_min"] == pytest.approx(0.02) and stops["rest_added_max_m"] == 0.02
    table = markdown(s)
    assert "| advio/handheld | 3 |" in table and "IONet / PDR" in table
    assert "worst segment, ATE / plain" in table and "| all | 3.0 | 0.02 |" in table


def test_fixes_summary_pools_coverage_by_pose_and_takes_ratios_of_means() -> None:
    def row(source: str, ate: float, n: int, one: float) -> dict:
        return {
            "source": source,
            "filter": ate,
            "smoothed": ate / 2,
            "pdr_filter": 2 * ate,
            "reset": 4 * ate,
            "fixes_used": 3,
            "fixes_rejected": 1,
            "with_fixes": {"n": n, "one": one, "two": 0.9},
            "without": {"n": 0, "one": float("nan"), "two": float("nan")},
            "smoothed_coverage": {"n": n, "one": one / 2, "two": 0.8},
        }

    s = fixes_summary(
        [row("advio", 1.0, 100, 0.2), row("advio", 3.0, 300, 0.6), row("ridi", 1, 0, 0)]
    )
    a = s["advio"]
    assert a["ate"]["filter"] == 2.0 and a["filter_vs_reset"] == 0.25
    assert a["smoothed_vs_reset"] == 0.125 and a["filter_vs_pdr_filter"] == 0.5
    assert a["with_fixes"] == {"n": 400, "one": pytest.approx(0.5), "two": pytest.approx(0.9)}
    assert a["without"]["one"] is None and s["all"]["n"] == 3 and s["all"]["fixes_rejected"] == 3
    assert a["smoothed_coverage"] == {
        "n": 400,
        "one": pytest.approx(0.25),
        "two": pytest.approx(0.8),
    }
    table = fixes_markdown(s, 60, 3)
    assert "| advio | 2 | 2.00 | 1.00 | 4.00 | 8.00 | **0.25** | **0.12** | 0.50 | 8 (2) |" in table
    assert "| 50% / 90% | - | 25% / 80% |" in table and "| ridi | 1 |" in table


def test_length_by_walker_judges_the_distance_walked_per_person() -> None:
    assert walker_of("oxiod/multi users/user2/4") == "oxiod user2"
    assert walker_of("ridi/hang_bag_speed1[0.75:1.00]") == "ridi hang"
    assert walker_of("advio/advio-01") is None and walker_of("oxiod/trolley/data2/1") is None
    # dan_0: learned 5 % short, Weinberg 20 % long (but the smaller ATE); dan_1 the other way.
    walks = [((-5.0, 1.0), (20.0, 0.5)), ((12.0, 2.0), (-4.0, 3.0))]
    got = [
        {
            "sequence": f"ridi/dan_{k}",
            "method": m,
            "length_pct": pct,
            "length10_pct": 2 * abs(pct),
            "ate": ate,
        }
        for k, pair in enumerate(walks)
        for m, (pct, ate) in zip(("gt_direction", "pdr_gt_direction"), pair, strict=True)
    ] + [{"sequence": "advio/advio-01", "method": "gt_direction", "length_pct": 1.0}]
    by = length_by_walker(got)
    assert list(by) == ["ridi dan"] and by["ridi dan"]["loses"] == ["ridi/dan_1"]
    row = "| ridi dan | 2 | 8.5 | 12.0 | 17.0 | 24.0 | 1.50 | 1.75 | ridi/dan_1 |"
    assert row in length_markdown(by)


def test_one_real_fold_trains_exports_and_scores(data_root: Path, tmp_path: Path) -> None:
    from ionet.core.with_fixes import FixPlan
    from ionet.training.calibrate import load_held_out
    from ionet.training.config import TrainConfig
    from ionet.training.crossval import run_fold, score_fixes_fold

    cfg = TrainConfig(attachment="joint", network="stride", epochs=1, train_stride=400, threads=1)
    got = run_fold(cfg, data_root, tmp_path, 2, retrain=False)
    methods = {r["method"] for r in got}
    assert {"ionet_plain", "ionet_drift", "ionet_bias", "ionet_drift_bias"} <= methods
    assert {"ionet_nomotion", "pdr", "still", "gt_direction", "gt_length_drift_bias"} <= methods
    assert "pdr_gt_direction" in methods
    ionet = [r for r in got if r["method"] == "ionet_plain"]
    assert all("rest_added_m" in r and r["still_min"] >= 0 for r in ionet)
    held = {r["sequence"].split("[")[0] for r in got}
    folds = json.loads((Path(__file__).parents[2] / "service/ionet/data/folds.json").read_text())
    fold2 = {n for n, f in folds["sequences"].items() if f == 2}
    assert fold2 <= held and len(held - fold2) == 1  # plus a time block of OxIOD pocket
    trained = json.loads((tmp_path / "fold2" / "summary.json").read_text())["train_tracks"]
    assert not {t.split("[")[0] for t in trained} & fold2
    assert all(np.isfinite(r["ate"]) for r in got)
    # With fixes, through the add-ons chosen per attachment and the shipped stride noise.
    fixed = score_fixes_fold(data_root, tmp_path, 2, {"pocket": "drift"}, FixPlan(every_s=20))
    assert {r["sequence"] for r in fixed} == {r["sequence"] for r in ionet}
    long = [r for r in fixed if r["fixes_used"] + r["fixes_rejected"] >= 2]
    assert long and all(np.isfinite(r["filter"]) and np.isfinite(r["reset"]) for r in long)
    assert sum(r["with_fixes"]["n"] > 0 for r in long) >= len(long) - 1  # one short block
    assert sum(r["smoothed_coverage"]["n"] > 0 for r in long) >= len(long) - 1
    assert all(r["without"]["n"] > 0 for r in fixed)
    # The tracks the stride noise is calibrated on, one per held-out segment.
    groups = {r["sequence"]: "handheld" for r in fixed}
    held = load_held_out(tmp_path, groups, {}, lambda name: name)
    assert [h.name for h in held] == [r["sequence"] for r in fixed]
    assert all(len(h.gt.t) > 1 and h.fixes and h.fixes[0].t == h.track.t[0] for h in held)
    manifest = json.loads((tmp_path / "fold2" / "models" / "manifest.json").read_text())
    shipped = json.loads((Path(__file__).parents[2] / "models/manifest.json").read_text())
    assert manifest["uncertainty"] == shipped["uncertainty"]
