"""Cross-validation tables: means over held-out segments with bootstrap 95 % intervals,
IONet's ratio to PDR and to standing still (paired bootstrap), per dataset and attachment."""

from __future__ import annotations

import warnings
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

BOOTSTRAP = 2000
METRICS = ("ate", "rpe10")


def base_name(sequence: str) -> str:
    """The recording a (possibly cropped) segment comes from."""
    return sequence.split("[")[0]


def choose_drift(rows: list[dict[str, Any]], split: dict[str, Any]) -> dict[str, Any]:
    """Attachments for which drift elimination lowers mean ATE, judged only on recordings
    outside the test split (cross-validated scores, so no recording judges its own model)."""
    seen: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for r in rows:
        if r["method"].startswith("ionet_") and split.get(base_name(r["sequence"])) != "test":
            seen[r["attachment"]][r["method"]].append(r["ate"])
    means = {a: {m: float(np.mean(v)) for m, v in per.items()} for a, per in sorted(seen.items())}
    chosen = [a for a, m in means.items() if m["ionet_drift"] < m["ionet_nodrift"]]
    return {"attachments": chosen, "mean_ate_outside_test": means}


def choose_bias(
    rows: list[dict[str, Any]], split: dict[str, Any], drift: list[str], mode: str = "choose"
) -> dict[str, Any]:
    """Gyro bias (core.bias) on top of the drift choice, judged on recordings outside the test
    split. A device has one gyro and the manifest one detector, switched on per attachment:
    "choose" takes the detector whose attachments (those where it lowers mean ATE) save the
    most ATE in total; "on" the at-rest detector for every attachment; "off" none."""
    seen: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for r in rows:
        a, m = r["attachment"], r["method"]
        stem = f"ionet_{'drift' if a in drift else 'nodrift'}"
        outside = split.get(base_name(r["sequence"])) != "test"
        if outside and (m == stem or m.startswith(f"{stem}_")):
            seen[a][m.removeprefix(stem).removeprefix("_") or "off"].append(r["ate"])
    means = {a: {d: float(np.mean(v)) for d, v in per.items()} for a, per in sorted(seen.items())}
    saved: dict[str, float] = defaultdict(float)  # total ATE saved per detector [m]
    helps: dict[str, list[str]] = defaultdict(list)
    for a, per in seen.items():
        for d, v in per.items():
            if d != "off" and np.mean(v) < np.mean(per["off"]):
                saved[d] += float(np.sum(per["off"]) - np.sum(v))
                helps[d].append(a)
    detector = None
    if mode == "on":
        detector, helps["rest"] = "rest", sorted(seen)
    elif mode == "choose" and saved:
        detector = max(saved, key=lambda d: saved[d])
    chosen = {a: detector for a in sorted(helps[detector])} if detector else {}
    return {
        "detector": detector,
        "attachments": chosen,
        "ate_saved_outside_test": dict(saved),
        "mean_ate_outside_test": means,
    }


def resolve(
    rows: list[dict[str, Any]], drift: list[str], bias: dict[str, str] | None = None
) -> list[dict[str, Any]]:
    """Rows with "ionet" and "gt_length" taken from the variant chosen per attachment."""
    bias = bias or {}
    out = []
    for r in rows:
        m, a = r["method"], r["attachment"]
        for stem in ("ionet", "gt_length"):
            if m.startswith(f"{stem}_"):
                want = "drift" if a in drift else "nodrift"
                want += f"_{bias[a]}" if a in bias else ""
                if m == f"{stem}_{want}":
                    out.append({**r, "method": stem})
        out.append(r)
    return out


def _paired_ratio(a: np.ndarray, b: np.ndarray, seed: int = 0) -> tuple[float, float, float]:
    """mean(a) / mean(b) over the pairs where both are defined, with a bootstrap 95 % interval."""
    ok = np.isfinite(a) & np.isfinite(b)
    a, b = a[ok], b[ok]
    j = np.random.default_rng(seed).integers(len(a), size=(BOOTSTRAP, len(a)))
    lo, hi = np.percentile(a[j].mean(axis=1) / b[j].mean(axis=1), [2.5, 97.5])
    return float(a.mean() / b.mean()), float(lo), float(hi)


def _column(by_seq: dict[str, dict[str, Any]], seqs: list[str], metric: str) -> np.ndarray:
    got = [by_seq[q][metric] for q in seqs]
    return np.array([np.nan if v is None else v for v in got], dtype=np.float64)


def bias_markdown(rows: list[dict[str, Any]], drift: list[str]) -> str:
    """Mean ATE and RPE10 per group with each gyro bias detector or none ("off"), for IONet
    (the drift choice applied) and PDR on the same corrected gyro; with a detector, also its
    ratio to "off" on the same segments [paired bootstrap 95 % interval]."""
    detectors = sorted(
        {r["method"].removeprefix("pdr_") for r in rows if r["method"].startswith("pdr_")}
    )
    cols = ["off", *detectors]
    per: dict[str, dict[str, dict[str, dict[str, Any]]]] = defaultdict(lambda: defaultdict(dict))
    for r in rows:
        a, m = r["attachment"], r["method"]
        stem = f"ionet_{'drift' if a in drift else 'nodrift'}"
        for d in cols:
            tail = "" if d == "off" else f"_{d}"
            for method, name in ((f"{stem}{tail}", "ionet"), (f"pdr{tail}", "pdr")):
                if m == method:
                    for g in (r["source"], f"{r['source']}/{a}", "all"):
                        per[g][f"{name}:{d}"][r["sequence"]] = r
    order = sorted(per, key=lambda g: (g == "all", "/" in g, g))
    head = " | ".join(f"{n} {d}" for n in ("IONet", "PDR") for d in cols)
    lines = []
    for metric, title in (("ate", "ATE [m]"), ("rpe10", "RPE10 [m]")):
        lines += [
            f"\nGyro bias, {title}: mean over held-out segments by detector (off: none); "
            "(detector / off [paired 95 % interval])\n",
            f"| group | n | {head} |",
            "|---|---|" + "---|" * (2 * len(cols)),
        ]
        for g in order:
            seqs = sorted(per[g]["ionet:off"])
            cells = []
            for n in ("ionet", "pdr"):
                off = _column(per[g][f"{n}:off"], seqs, metric)
                for d in cols:
                    v = _column(per[g][f"{n}:{d}"], seqs, metric)
                    cell = f"{np.nanmean(v):.2f}" if np.isfinite(v).any() else "-"
                    if d != "off" and np.isfinite(v).any():
                        ratio, lo, hi = _paired_ratio(v, off)
                        cell += f" ({ratio:.2f} [{lo:.2f}, {hi:.2f}])"
                    cells.append(cell)
            lines.append(f"| {g} | {len(seqs)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _resample_means(values: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Mean of each bootstrap resample; NaN where a resample drew only undefined values
    (RPE10 of segments shorter than 10 s), left out of the percentiles."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(values[idx], axis=1)


def summarise_group(rows: list[dict[str, Any]], seed: int = 0) -> dict[str, Any]:
    """Per method and metric: mean and 95 % interval; IONet / PDR and IONet / still ratios."""
    by: dict[str, dict[str, dict[str, float]]] = defaultdict(dict)
    for r in rows:
        by[r["method"]][r["sequence"]] = {m: np.nan if r[m] is None else r[m] for m in METRICS}
    seqs = sorted(by["ionet"])
    rng = np.random.default_rng(seed)
    idx = rng.integers(len(seqs), size=(BOOTSTRAP, len(seqs)))
    out: dict[str, Any] = {"n": len(seqs), "methods": {}, "ratios": {}}
    values: dict[str, dict[str, np.ndarray]] = {}
    for method, per in by.items():
        values[method] = {m: np.array([per[s][m] for s in seqs], dtype=np.float64) for m in METRICS}
        out["methods"][method] = {}
        for m in METRICS:
            v = values[method][m]
            boot = _resample_means(v, idx)
            lo, hi = (
                np.nanpercentile(boot, [2.5, 97.5]) if np.isfinite(boot).any() else (np.nan,) * 2
            )
            out["methods"][method][m] = {"mean": float(np.nanmean(v)), "ci": [float(lo), float(hi)]}
    for base in ("pdr", "still"):
        out["ratios"][base] = {}
        for m in METRICS:
            a, b = values["ionet"][m], values[base][m]
            ok = np.isfinite(a) & np.isfinite(b)
            a, b = a[ok], b[ok]
            if not len(a):
                out["ratios"][base][m] = {"ratio": float("nan"), "ci": [float("nan")] * 2}
                continue
            j = rng.integers(len(a), size=(BOOTSTRAP, len(a)))
            boot = a[j].mean(axis=1) / b[j].mean(axis=1)
            lo, hi = np.percentile(boot, [2.5, 97.5])
            out["ratios"][base][m] = {
                "ratio": float(a.mean() / b.mean()),
                "ci": [float(lo), float(hi)],
            }
    return out


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Groups: each dataset, each (dataset, attachment) with 2+ segments' worth, and all."""
    groups: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        groups[r["source"]].append(r)
        groups[f"{r['source']}/{r['attachment']}"].append(r)
        groups["all"].append(r)
    order = sorted(groups, key=lambda g: (g == "all", "/" in g, g))
    return {g: summarise_group(groups[g]) for g in order}


def _cell(d: dict[str, Any]) -> str:
    lo, hi = d["ci"]
    return f"{d['mean']:.2f} [{lo:.2f}, {hi:.2f}]"


def _ratio(d: dict[str, Any]) -> str:
    lo, hi = d["ci"]
    return f"**{d['ratio']:.2f}** [{lo:.2f}, {hi:.2f}]"


def markdown(summary: dict[str, Any]) -> str:
    """Two tables (ATE, RPE10): means with 95 % intervals, ratios, and the oracle split."""
    lines = []
    for m, title in (("ate", "ATE [m]"), ("rpe10", "RPE10 [m]")):
        lines += [
            f"\n{title}, mean over held-out segments [bootstrap 95 % interval]\n",
            "| group | n | IONet | PDR | still | IONet / PDR | IONet / still | "
            "oracle: true direction | oracle: true length |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for g, s in summary.items():
            me = s["methods"]
            lines.append(
                f"| {g} | {s['n']} | {_cell(me['ionet'][m])} | {_cell(me['pdr'][m])} | "
                f"{_cell(me['still'][m])} | {_ratio(s['ratios']['pdr'][m])} | "
                f"{_ratio(s['ratios']['still'][m])} | {me['gt_direction'][m]['mean']:.2f} | "
                f"{me['gt_length'][m]['mean']:.2f} |"
            )
    return "\n".join(lines) + "\n"


def plot(summary: dict[str, Any], path: Path) -> None:
    """Bars per dataset group: IONet, PDR, still (ATE and RPE10) with 95 % intervals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = [g for g in summary if "/" not in g]
    methods = ("ionet", "pdr", "still", "gt_direction", "gt_length")
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    x = np.arange(len(groups))
    w = 0.8 / len(methods)
    for ax, m in zip(axes, METRICS, strict=True):
        for i, method in enumerate(methods):
            cells = [summary[g]["methods"][method][m] for g in groups]
            mean = np.array([c["mean"] for c in cells])
            err = np.abs(np.array([c["ci"] for c in cells]).T - mean)
            ax.bar(x + (i - 2) * w, mean, w, yerr=err, capsize=2, label=method)
        ax.set_xticks(x, groups)
        ax.set_ylabel(f"{m.upper()} [m]")
        ax.set_title(f"cross-validated {m.upper()} (mean, 95 % CI)")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
