"""Cross-validation: tables from rows, the drift choice, and one real fold end to end."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")

from ionet.training.crossval_report import (
    bias_markdown,
    choose_bias,
    choose_drift,
    markdown,
    resolve,
    summarise,
)

pytestmark = pytest.mark.torch


def rows(n: int = 6) -> list[dict]:
    rng = np.random.default_rng(0)
    out = []
    for i in range(n):
        for method, scale in (
            ("ionet_drift", 0.5),
            ("ionet_nodrift", 0.8),
            ("pdr", 1.0),
            ("still", 3.0),
            ("gt_direction", 0.3),
            ("gt_length_drift", 0.45),
            ("gt_length_nodrift", 0.7),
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
                }
            )
    return out


def test_drift_is_chosen_per_attachment_outside_the_test_split_only() -> None:
    r = rows()
    # Make drift worse on trolley, but only on recordings of the test split.
    for row in r:
        if row["attachment"] == "trolley" and row["method"] == "ionet_drift":
            row["ate"] *= 10 if row["sequence"] == "advio/advio-00" else 1
    split = {"advio/advio-00": "test"}
    chosen = choose_drift(r, split)
    assert chosen["attachments"] == ["handheld", "trolley"]
    split = {}
    assert choose_drift(r, split)["attachments"] == ["handheld"]


def with_bias(r: list[dict]) -> list[dict]:
    """Rows plus the gyro bias detectors: "rest" helps handheld, "short" hurts everywhere."""
    out = list(r)
    for row in r:
        m = row["method"]
        if m.startswith(("ionet_", "gt_length_", "pdr")):
            for d, f in (("rest", 0.5 if row["attachment"] == "handheld" else 1.1), ("short", 2)):
                out.append({**row, "method": f"{m}_{d}", "ate": row["ate"] * f})
    return out


def test_bias_is_chosen_on_top_of_the_drift_choice() -> None:
    r = with_bias(rows())
    chosen = choose_bias(r, {}, ["handheld"])
    assert chosen["attachments"] == {"handheld": "rest"} and chosen["detector"] == "rest"
    means = chosen["mean_ate_outside_test"]
    assert set(means["trolley"]) == {"off", "rest", "short"}
    assert means["handheld"]["rest"] == pytest.approx(0.5 * means["handheld"]["off"])
    assert choose_bias(r, {}, ["handheld"], "on")["attachments"] == {
        "handheld": "rest",
        "trolley": "rest",
    }
    assert choose_bias(r, {}, ["handheld"], "off")["attachments"] == {}
    # One detector for the manifest: "short" saving more on trolley outweighs "rest" on
    # handheld, so handheld goes without.
    for row in r:
        if row["attachment"] == "trolley" and row["method"] == "ionet_nodrift_short":
            row["ate"] *= 0.1
    assert choose_bias(r, {}, ["handheld"])["attachments"] == {"trolley": "short"}
    s = summarise(resolve(r, ["handheld"], chosen["attachments"]))
    plain = summarise(resolve(r, ["handheld"]))
    ion = s["advio/handheld"]["methods"]["ionet"]["ate"]["mean"]
    assert ion == pytest.approx(0.5 * plain["advio/handheld"]["methods"]["ionet"]["ate"]["mean"])
    table = bias_markdown(r, ["handheld"])
    assert "| IONet off | IONet rest | IONet short | PDR off |" in table
    assert "| advio/handheld | 3 |" in table


def test_summary_ratios_and_intervals() -> None:
    r = resolve(rows(), ["handheld"])
    s = summarise(r)
    assert list(s) == ["advio", "advio/handheld", "advio/trolley", "all"]
    g = s["advio/handheld"]
    assert g["n"] == 3
    ratio = g["ratios"]["pdr"]["ate"]
    assert 0.4 < ratio["ratio"] < 0.6 and ratio["ci"][0] <= ratio["ratio"] <= ratio["ci"][1]
    tro = s["advio/trolley"]["ratios"]["pdr"]["ate"]["ratio"]
    assert 0.6 < tro < 1.0  # trolley keeps the variant without drift elimination
    ate = s["all"]["methods"]["ionet"]["ate"]
    assert ate["ci"][0] <= ate["mean"] <= ate["ci"][1]
    # RPE10 undefined on one segment: means over the others, still finite.
    assert np.isfinite(s["all"]["methods"]["ionet"]["rpe10"]["mean"])
    table = markdown(s)
    assert "| advio/handheld | 3 |" in table and "IONet / PDR" in table


def test_one_real_fold_trains_exports_and_scores(data_root: Path, tmp_path: Path) -> None:
    from ionet.training.crossval import run_fold
    from ionet.training.train import TrainConfig

    cfg = TrainConfig(attachment="joint", network="stride", epochs=1, train_stride=400, threads=1)
    got = run_fold(cfg, data_root, tmp_path, 2, retrain=False)
    methods = {r["method"] for r in got}
    assert {"ionet_drift", "ionet_nodrift", "pdr", "still", "gt_direction"} <= methods
    assert {"ionet_drift_rest", "ionet_nodrift_short", "pdr_rest", "gt_length_drift_rest"} <= (
        methods
    )
    held = {r["sequence"].split("[")[0] for r in got}
    folds = json.loads((Path(__file__).parents[2] / "service/ionet/data/folds.json").read_text())
    fold2 = {n for n, f in folds["sequences"].items() if f == 2}
    assert fold2 <= held and len(held - fold2) == 1  # plus a time block of OxIOD pocket
    trained = json.loads((tmp_path / "fold2" / "summary.json").read_text())["train_tracks"]
    assert not {t.split("[")[0] for t in trained} & fold2
    assert all(np.isfinite(r["ate"]) for r in got)
