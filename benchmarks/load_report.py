"""The streaming load benchmark's report: the markdown table of its steps and the inference
ceiling, and the latency / pose-rate figure."""

from __future__ import annotations

import math
from pathlib import Path

from benchmarks.ceiling import Ceiling
from benchmarks.step import Step


def fmt(v: float, spec: str = ".1f") -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, spec)


def markdown(steps: list[Step], ceiling: Ceiling | None, meta: dict) -> str:
    lines = [
        f"Data: {meta['data']} ({meta['sources']} recordings); precision {meta['precision']}, "
        f"batch size {meta['batch_size']}, deadline {meta['deadline_ms']} ms, "
        f"intra threads {meta['intra_threads']}; attachment `{meta['attachment']}`; "
        f"warm-up {meta['warmup']} s, measured {meta['measure']} s per step; "
        f"{meta['gen_procs']} load-generator process(es); {meta['cpus']} CPUs; "
        f"background load before the run {meta['background_cpu']:.0f} % of one core.",
        "",
        "| N | refused | poses/s min | poses/s median | p50 ms | p95 ms | p99 ms | lost % "
        "| server p99 ms | mean batch | server CPU % | loadgen CPU % | other CPU % | ceiling N "
        "| N / ceiling | pass |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|:---:|",
    ]
    for s in steps:
        ratio = (
            s.devices / s.ceiling_devices if s.ceiling_devices == s.ceiling_devices else math.nan
        )
        lines.append(
            f"| {s.devices} | {sum(s.refused.values())} "
            f"| {fmt(s.rate_min, '.2f')} | {fmt(s.rate_median, '.2f')} "
            f"| {fmt(s.p50_ms)} | {fmt(s.p95_ms)} | {fmt(s.p99_ms)} "
            f"| {fmt(100 * s.lost / max(s.expected, 1), '.1f')} | {fmt(s.server_p99_ms)} "
            f"| {fmt(s.batch_mean)} | {fmt(s.server_cpu, '.0f')} | {fmt(s.loadgen_cpu, '.0f')} "
            f"| {fmt(s.other_cpu, '.0f')} | {fmt(s.ceiling_devices, '.0f')} "
            f"| {fmt(ratio, '.2f')} | {'yes' if s.passed else 'no'} |"
        )
    passing = [s.devices for s in steps if s.passed]
    largest = max(passing) if passing else "none"
    lines += [
        "",
        f"Largest passing N: **{largest}** (p99 <= {meta['p99_ms']:g} ms and every device "
        f">= {meta['min_rate']:g} poses/s).",
    ]
    if ceiling is not None:
        lines += [
            "",
            f"Inference-only ceiling ({ceiling.precision}, {ceiling.intra_threads} intra-op "
            f"thread(s), one thread per model):",
            "",
            f"| model | windows/s at batch {ceiling.batch} | devices | windows/s at batch 1 "
            "| devices |",
            "|---|---:|---:|---:|---:|",
        ]
        for m, w in ceiling.model_wps.items():
            w1 = ceiling.model_wps_b1[m]
            lines.append(f"| {m} | {w:.0f} | {w / 10:.0f} | {w1:.0f} | {w1 / 10:.0f} |")
        if ceiling.classifier_wps:
            c = ceiling.classifier_wps
            lines.append(f"| attachment classifier | - | - | {c:.0f} | {c / 10:.0f} |")
    return "\n".join(lines) + "\n"


def plot(steps: list[Step], path: Path, p99_budget: float, min_rate: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = [s.devices for s in steps]
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    for attr, label in (("p50_ms", "p50"), ("p95_ms", "p95"), ("p99_ms", "p99")):
        ax1.plot(n, [getattr(s, attr) for s in steps], marker="o", label=label)
    ax1.plot(n, [s.server_p99_ms for s in steps], ls=":", marker=".", label="server p99")
    ax1.axhline(p99_budget, color="red", ls="--", lw=1, label=f"{p99_budget:g} ms budget")
    ceilings = [s.ceiling_devices for s in steps if s.ceiling_devices == s.ceiling_devices]
    for ax in (ax1, ax2):
        if ceilings:
            ax.axvline(ceilings[-1], color="grey", ls="-.", lw=1, label="inference ceiling")
    ax1.set_yscale("log")
    ax1.set_ylabel("pose latency, client side [ms]")
    ax1.legend(loc="best", fontsize=8)
    ax1.grid(alpha=0.3, which="both")
    ax2.plot(n, [s.rate_min for s in steps], marker="o", label="poses/s, slowest device")
    ax2.plot(n, [s.rate_median for s in steps], marker=".", label="poses/s, median device")
    ax2.axhline(min_rate, color="red", ls="--", lw=1)
    ax2.set_ylabel("poses / s per device")
    ax2.set_xlabel("devices streaming (N)")
    ax3 = ax2.twinx()
    ax3.plot(
        n, [s.server_cpu for s in steps], color="black", alpha=0.5, ls=":", label="server CPU %"
    )
    ax3.set_ylabel("server CPU [% of one core]")
    ax2.legend(loc="lower left", fontsize=8)
    ax3.legend(loc="lower right", fontsize=8)
    ax2.grid(alpha=0.3)
    fig.suptitle("ionet streaming load (one `ionet serve`)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
