"""Cross-validation tables: means over held-out segments with bootstrap 95 % intervals,
IONet's ratio to PDR and to standing still (paired bootstrap), per dataset and attachment."""

from __future__ import annotations

import warnings
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from ionet.core.recording import ATTACHMENTS

BOOTSTRAP = 2000
METRICS = ("ate", "rpe10")
# The heading add-on variants every held-out segment is scored with (crossval.score_fold):
# (heading drift elimination, core.drift; gyro bias from verified rest, core.bias). "plain" is
# the gyro's own heading with the model's lengths.
ADDONS: dict[str, tuple[bool, bool]] = {
    "plain": (False, False),
    "drift": (True, False),
    "bias": (False, True),
    "drift_bias": (True, True),
}


def base_name(sequence: str) -> str:
    """The recording a (possibly cropped) segment comes from."""
    return sequence.split("[")[0]


# A heading add-on ships for an attachment only if it lowers the mean ATE and no segment's ATE
# exceeds plain gyro heading's by more than this: users see single walks, not means.
WORST_RATIO = 1.10


def choice_group(attachment: str) -> str:
    """The manifest attachment whose settings a segment judges: RIDI "body" has no class of
    its own, and the service runs it as handheld where the classifier says so."""
    return attachment if attachment in ATTACHMENTS else "handheld"


def choose_addons(rows: list[dict[str, Any]], split: dict[str, Any]) -> dict[str, Any]:
    """Per attachment, the add-on variant (crossval.ADDONS) with the lowest mean ATE among
    those that lower plain's mean and keep every segment within `WORST_RATIO` of plain's ATE,
    judged on recordings outside the test split (cross-validated scores, so no recording
    judges its own model); "plain" where none passes."""
    ate: dict[str, dict[str, dict[str, float]]] = defaultdict(lambda: defaultdict(dict))
    for r in rows:
        variant = r["method"].removeprefix("ionet_")
        if variant in ADDONS and split.get(base_name(r["sequence"])) != "test":
            ate[choice_group(r["attachment"])][variant][r["sequence"]] = r["ate"]
    table: dict[str, dict[str, dict[str, Any]]] = {}
    chosen: dict[str, str] = {}
    for a, per in sorted(ate.items()):
        seqs = sorted(per["plain"])
        plain = np.array([per["plain"][q] for q in seqs])
        table[a] = {}
        for variant, got in per.items():
            v = np.array([got[q] for q in seqs])
            worst = float(np.max(v / np.maximum(plain, 1e-9)))
            table[a][variant] = {
                "mean": float(v.mean()),
                "worst_ratio": worst,
                "passes": variant == "plain"
                or bool(v.mean() < plain.mean() and worst <= WORST_RATIO),
            }
        passing = [v for v, d in table[a].items() if d["passes"]]
        chosen[a] = min(passing, key=lambda v: table[a][v]["mean"])
    return {"attachments": chosen, "outside_test": table, "worst_ratio": WORST_RATIO}


def resolve(rows: list[dict[str, Any]], chosen: dict[str, str]) -> list[dict[str, Any]]:
    """Rows with "ionet" and "gt_length" taken from the variant chosen per attachment."""
    out = []
    for r in rows:
        want = chosen.get(choice_group(r["attachment"]), "plain")
        for stem in ("ionet", "gt_length"):
            if r["method"] == f"{stem}_{want}":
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
    if "ionet_plain" in values:  # the worst segment against plain gyro heading
        ratio = values["ionet"]["ate"] / np.maximum(values["ionet_plain"]["ate"], 1e-9)
        worst = int(np.nanargmax(ratio))
        out["worst_vs_plain"] = {"ratio": float(ratio[worst]), "sequence": seqs[worst]}
    out["stops"] = stops(rows)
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


def stops(rows: list[dict[str, Any]]) -> dict[str, dict[str, float | None]]:
    """Per method with the measures (core.stops): metres moved per minute of the truth's
    stillness over all segments, the most one inserted rest added, and the largest ATE growth
    the inserted rests caused (None where not measured)."""
    out: dict[str, dict[str, float | None]] = {}
    for method in ("ionet", "ionet_nomotion", "pdr"):
        mine = [r for r in rows if r["method"] == method and "still_min" in r]
        if not mine:
            continue
        minutes = sum(r["still_min"] for r in mine)
        rested = [r for r in mine if r.get("rest_added_m") is not None]
        out[method] = {
            "still_min": minutes,
            "still_m_per_min": sum(r["still_moved_m"] for r in mine) / minutes if minutes else None,
            "rest_added_max_m": max((r["rest_added_m"] for r in rested), default=None),
            "rest_growth_max_pct": max((r["rest_ate_growth_pct"] for r in rested), default=None),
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


def walker_of(sequence: str) -> str | None:
    """The person who walked a recording, where the datasets say (OxIOD's folders, RIDI's
    name prefix); None for ADVIO's rig and the trolley, whose length no walker sets."""
    parts = base_name(sequence).split("/")
    if parts[0] == "oxiod" and parts[1] in ("multi users", "handheld"):
        return f"oxiod {parts[2]}" if parts[1] == "multi users" else f"oxiod handheld {parts[2]}"
    if parts[0] == "ridi":
        return f"ridi {parts[1].split('_')[0]}"
    return None


# Per walker, from the rows of the length-alone tracks (each method's own length along the
# true direction): the learned length's and Weinberg's.
LENGTHS = {"learned": "gt_direction", "weinberg": "pdr_gt_direction"}


def length_by_walker(rows: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per walker: how far off the learned length's distance is against Weinberg's (PDR's
    steps), over the whole walk and over 10 s, the same tracks' ATE, and the segments where
    the learned distance is the further off. The distance is the judge: along the true
    direction in a room the walker loops in, a track 40 % too long keeps a small ATE."""
    by_seq: dict[str, dict[str, dict[str, Any]]] = defaultdict(dict)
    for r in rows:
        for name, method in LENGTHS.items():
            if r["method"] == method:
                by_seq[r["sequence"]][name] = r
    out: dict[str, dict[str, Any]] = {}
    for seq in sorted(by_seq):
        who = walker_of(seq)
        if who is None or len(by_seq[seq]) < len(LENGTHS):
            continue
        d = out.setdefault(who, {"segments": []})
        d["segments"].append(seq)
        for name, r in by_seq[seq].items():
            for key in ("length_pct", "length10_pct", "ate"):
                d.setdefault(f"{name}_{key}", []).append(r[key])
    for d in out.values():
        learned, weinberg = np.abs(d["learned_length_pct"]), np.abs(d["weinberg_length_pct"])
        d["loses"] = [q for q, a, b in zip(d["segments"], learned, weinberg, strict=True) if a > b]
    return out


def length_markdown(by: dict[str, dict[str, Any]]) -> str:
    lines = [
        "\nLength by walker: each method's own length along the true direction (learned: the "
        "network's; Weinberg: PDR's steps); distance walked against the truth's, mean of "
        "|error| over the walks [%], the same over 10 s, and the ATE [m]\n",
        "| walker | segments | learned | Weinberg | learned, 10 s | Weinberg, 10 s | "
        "ATE learned | ATE Weinberg | where learned is further off |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for who, d in by.items():
        cells = [
            np.mean(np.abs(d["learned_length_pct"])),
            np.mean(np.abs(d["weinberg_length_pct"])),
            np.mean(d["learned_length10_pct"]),
            np.mean(d["weinberg_length10_pct"]),
            np.mean(d["learned_ate"]),
            np.mean(d["weinberg_ate"]),
        ]
        loses = ", ".join(d["loses"]) or "-"
        lines.append(
            f"| {who} | {len(d['segments'])} | "
            + " | ".join(f"{v:.1f}" if k < 4 else f"{v:.2f}" for k, v in enumerate(cells))
            + f" | {loses} |"
        )
    return "\n".join(lines) + "\n"


FIX_ATES = ("filter", "smoothed", "pdr_filter", "reset")


def _pooled(cells: list[dict[str, Any]]) -> dict[str, float | int | None]:
    """Coverage over every judged pose of the segments (each segment's share weighted by its
    pose count)."""
    n = sum(c["n"] for c in cells)
    if not n:
        return {"n": 0, "one": None, "two": None}
    return {k: sum(c["n"] * c[k] for c in cells if c["n"]) / n for k in ("one", "two")} | {"n": n}


def fixes_summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Per dataset and all: mean absolute ATE [m] from the first fix of each way to use the
    fixes, the filter's and the smoother's ratio to reset-at-fixes and to PDR through the same
    filter, the fix counts, and pooled coverage with fixes, without and smoothed."""
    groups: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        groups[r["source"]].append(r)
        groups["all"].append(r)
    out = {}
    for g in sorted(groups, key=lambda g: (g == "all", g)):
        mine = groups[g]
        with warnings.catch_warnings():  # a segment too short for a fix has NaN ATEs
            warnings.simplefilter("ignore", RuntimeWarning)
            ate = {k: float(np.nanmean([r[k] for r in mine])) for k in FIX_ATES}
        out[g] = {
            "n": len(mine),
            "ate": ate,
            "filter_vs_reset": ate["filter"] / ate["reset"],
            "smoothed_vs_reset": ate["smoothed"] / ate["reset"],
            "filter_vs_pdr_filter": ate["filter"] / ate["pdr_filter"],
            "fixes_used": sum(r["fixes_used"] for r in mine),
            "fixes_rejected": sum(r["fixes_rejected"] for r in mine),
            "with_fixes": _pooled([r["with_fixes"] for r in mine]),
            "without": _pooled([r["without"] for r in mine]),
            # Rows scored before the smoothed poses' coverage was: not measured.
            "smoothed_coverage": _pooled([r.get("smoothed_coverage", {"n": 0}) for r in mine]),
        }
    return out


def fixes_markdown(summary: dict[str, Any], every_s: float, sigma_m: float) -> str:
    """The fixes table: ATE of each way, the ratios, and coverage (1 / 2 sigma)."""

    def pct(c: dict[str, Any]) -> str:
        return "-" if c["one"] is None else f"{c['one']:.0%} / {c['two']:.0%}"

    lines = [
        f"\nWith a fix every {every_s:g} s (sigma {sigma_m:g} m, drawn from the truth in a "
        "world frame turned per recording): mean absolute ATE [m] from the first fix; "
        "coverage: the share of true positions inside the 1- / 2-sigma ellipses (a 2-D "
        "Gaussian gives 39 % / 86 %)\n",
        "| group | n | filter | smoothed | PDR + filter | reset | filter / reset | "
        "smoothed / reset | filter / PDR + filter | fixes (rejected) | coverage with fixes | "
        "without | smoothed |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for g, s in summary.items():
        a = s["ate"]
        lines.append(
            f"| {g} | {s['n']} | {a['filter']:.2f} | {a['smoothed']:.2f} | "
            f"{a['pdr_filter']:.2f} | {a['reset']:.2f} | **{s['filter_vs_reset']:.2f}** | "
            f"**{s['smoothed_vs_reset']:.2f}** | {s['filter_vs_pdr_filter']:.2f} | "
            f"{s['fixes_used'] + s['fixes_rejected']} ({s['fixes_rejected']}) | "
            f"{pct(s['with_fixes'])} | {pct(s['without'])} | {pct(s['smoothed_coverage'])} |"
        )
    return "\n".join(lines) + "\n"


def _cell(d: dict[str, Any]) -> str:
    lo, hi = d["ci"]
    return f"{d['mean']:.2f} [{lo:.2f}, {hi:.2f}]"


def _ratio(d: dict[str, Any]) -> str:
    lo, hi = d["ci"]
    return f"**{d['ratio']:.2f}** [{lo:.2f}, {hi:.2f}]"


def _worst(s: dict[str, Any]) -> str:
    w = s.get("worst_vs_plain")
    return f"{w['ratio']:.2f} ({w['sequence']})" if w else "-"


def _num(v: float | None, fmt: str = ".2f") -> str:
    return "-" if v is None else format(v, fmt)


def markdown(summary: dict[str, Any]) -> str:
    """Two tables (ATE, RPE10): means with 95 % intervals, ratios, the oracle split and the
    worst segment against plain gyro heading; then the stops table."""
    lines = []
    for m, title in (("ate", "ATE [m]"), ("rpe10", "RPE10 [m]")):
        lines += [
            f"\n{title}, mean over held-out segments [bootstrap 95 % interval]\n",
            "| group | n | IONet | PDR | still | IONet / PDR | IONet / still | "
            "oracle: true direction | oracle: true length | worst segment, ATE / plain |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for g, s in summary.items():
            me = s["methods"]
            lines.append(
                f"| {g} | {s['n']} | {_cell(me['ionet'][m])} | {_cell(me['pdr'][m])} | "
                f"{_cell(me['still'][m])} | {_ratio(s['ratios']['pdr'][m])} | "
                f"{_ratio(s['ratios']['still'][m])} | {me['gt_direction'][m]['mean']:.2f} | "
                f"{me['gt_length'][m]['mean']:.2f} | {_worst(s) if m == 'ate' else '-'} |"
            )
    lines += [
        "\nStops (core.stops): metres moved per minute the truth stands still (its minutes), "
        "and with three 20 s rests inserted into each walk the most one rest added and the "
        "largest growth of a walk's ATE\n",
        "| group | still min | IONet m/min | no motion stage m/min | PDR m/min | "
        "IONet rest adds, max m | IONet ATE growth, max % |",
        "|---|---|---|---|---|---|---|",
    ]
    for g, s in summary.items():
        st = s["stops"]
        io, off, pd = (st.get(k, {}) for k in ("ionet", "ionet_nomotion", "pdr"))
        lines.append(
            f"| {g} | {_num(io.get('still_min'), '.1f')} | {_num(io.get('still_m_per_min'))} | "
            f"{_num(off.get('still_m_per_min'))} | {_num(pd.get('still_m_per_min'))} | "
            f"{_num(io.get('rest_added_max_m'))} | {_num(io.get('rest_growth_max_pct'), '+.1f')} |"
        )
    return "\n".join(lines) + "\n"


def addons_markdown(choice: dict[str, Any]) -> str:
    """The add-on choice: per attachment and variant, mean ATE outside the test split, the
    worst segment's ATE / plain's, and whether it passes."""
    lines = [
        f"\nHeading add-ons outside the test split: mean ATE [m] (worst segment / plain; "
        f"passes: lower mean, no segment over {choice['worst_ratio']:.2f} x plain)\n",
        "| attachment | " + " | ".join(ADDONS) + " | shipped |",
        "|---|" + "---|" * (len(ADDONS) + 1),
    ]
    for a, per in choice["outside_test"].items():
        cells = []
        for v in ADDONS:
            d = per.get(v)
            mark = "" if d is None or d["passes"] else " ✗"
            cells.append("-" if d is None else f"{d['mean']:.2f} ({d['worst_ratio']:.2f}){mark}")
        lines.append(f"| {a} | " + " | ".join(cells) + f" | {choice['attachments'][a]} |")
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
