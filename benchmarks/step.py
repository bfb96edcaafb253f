"""One step of the streaming load benchmark: N devices for a warm-up and a measured window,
and what the step measured (client-side latency percentiles, pose rates, CPU, the server's
/metrics deltas), merged over the load generators."""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from benchmarks import generators
from benchmarks.ceiling import Ceiling
from benchmarks.procstat import CpuMeter
from benchmarks.profiling import Profiler
from benchmarks.progress import log
from benchmarks.server import Server, wait_idle
from benchmarks.server_metrics import delta, histogram_quantile


@dataclass
class Step:
    devices: int
    rate_min: float
    rate_median: float
    p50_ms: float
    p95_ms: float
    p99_ms: float
    max_ms: float
    lost: int  # strides sent in the window whose pose never came
    expected: int  # strides sent in the window
    closed: int
    server_cpu: float
    loadgen_cpu: float
    machine_cpu: float
    other_cpu: float  # machine minus server and load generator: other work on the box
    server_rss_mb: float
    server_p99_ms: float
    batch_mean: float
    queue_p95_ms: float
    inference_p95_ms: float
    window_mix: dict[str, float]
    ceiling_devices: float
    send_lag_p99_ms: float
    close_reasons: dict[str, int] = field(default_factory=dict)
    errors: dict[str, float] = field(default_factory=dict)
    dropped: dict[str, float] = field(default_factory=dict)
    refused: dict[str, int] = field(default_factory=dict)  # devices refused at admission
    refused_after_max_s: float = 0.0  # the slowest refusal
    others: dict[str, dict] = field(default_factory=dict)  # other device tags' figures
    attacks: dict[str, dict] = field(default_factory=dict)
    server_rss_before_mb: float = math.nan
    passed: bool = False


def summarise(parts: list[dict]) -> dict:
    """One tag's figures merged over the load generators."""
    rates = [r for part in parts for r in part["rates"]]
    lat = np.array([x for part in parts for x in part["latencies"]]) * 1000.0
    pct = np.percentile(lat, [50, 95, 99]) if len(lat) else [math.nan] * 3
    return {
        "devices": len(rates),
        "rate_min": min(rates, default=0.0),
        "rate_median": float(np.median(rates)) if rates else 0.0,
        "p50_ms": float(pct[0]),
        "p95_ms": float(pct[1]),
        "p99_ms": float(pct[2]),
        "max_ms": float(lat.max()) if len(lat) else math.nan,
        "lost": sum(p["lost"] for p in parts),
        "expected": sum(p["expected"] for p in parts),
        "closed": sum(p["closed"] for p in parts),
        "close_reasons": merge_counts(p["close_reasons"] for p in parts),
        "refused": merge_counts(p["refused"] for p in parts),
        "refused_after_max_s": max((p["refused_after_max"] for p in parts), default=0.0),
    }


def merge_counts(parts) -> dict[str, int]:
    out: dict[str, int] = {}
    for part in parts:
        for k, v in part.items():
            out[k] = out.get(k, 0) + v
    return out


def run_step(
    args: argparse.Namespace,
    server: Server,
    sources_npz: Path,
    n_sources: int,
    n: int,
    work: Path,
    ceiling: Ceiling | None,
    profiler: Profiler | None = None,
    extra: list[dict] | None = None,
    attacks: list[dict] | None = None,
) -> Step:
    """N real-time devices (tag `device`) and, from the first generator, `extra` device specs
    (their own tags, e.g. a fast sender) and `attacks` (benchmarks.loadgen)."""
    wait_idle(server)
    rss_before = server.rss_mb()
    ws_url = "ws" + server.base.removeprefix("http") + "/v1/stream"
    ramp = 3.0 + n / 40.0
    t0 = time.monotonic() + ramp
    gens = generators.launch(args, ws_url, sources_npz, n_sources, n, work, t0, extra, attacks)
    meter = CpuMeter({**server.processes, **{f"gen{g}": p.pid for g, p in enumerate(gens)}})
    time.sleep(max(0.0, t0 + args.warmup - time.monotonic()))
    before = server.scrape()
    meter.start()
    if profiler is not None:
        profiler.start(server, args.measure)
    time.sleep(args.measure)
    cpu = meter.stop()
    after = server.scrape()
    rss = (rss_before, server.rss_mb())
    if profiler is not None:
        profiler.wait()
    results = generators.results(gens, n, work, ramp + args.warmup + args.measure + 60)

    step = _step_of(args, n, server, (before, after), cpu, rss, results, ceiling)
    step.passed = step.p99_ms <= args.p99_ms and step.rate_min >= args.min_rate and step.closed == 0
    _log_step(step)
    return step


def _step_of(
    args: argparse.Namespace,
    n: int,
    server: Server,
    scrapes: tuple[dict, dict],
    cpu: dict[str, float],
    rss: tuple[float, float],
    results: list[dict],
    ceiling: Ceiling | None,
) -> Step:
    """The step's figures: the generators' results, the server's metrics between two scrapes,
    the CPU each process used meanwhile and the server's memory before and after."""
    before, after = scrapes
    server_cpu = sum(cpu[name] for name in server.processes)
    tags = {t for res in results for t in res["by_tag"]}
    figures = {t: summarise([r["by_tag"][t] for r in results if t in r["by_tag"]]) for t in tags}
    main = figures.pop("device")
    windows = delta(before, after, "ionet_windows_total", "model")
    mix = {m: v for m, v in windows.items() if v > 0}
    bsum = sum(delta(before, after, "ionet_batch_size_sum", "model").values())
    bcount = sum(delta(before, after, "ionet_batch_size_count", "model").values())
    ceil_n = math.nan
    if ceiling is not None and mix and all(m in ceiling.model_wps for m in mix):
        ceil_n = ceiling.devices(mix, with_classifier=args.attachment == "auto")
    step = Step(
        devices=n,  # offered; the figures are of the admitted ones
        **{k: v for k, v in main.items() if k != "devices"},
        others=figures,
        attacks={k: v for r in results for k, v in r.get("attacks", {}).items()},
        server_rss_before_mb=rss[0],
        server_cpu=server_cpu,
        loadgen_cpu=sum(v for k, v in cpu.items() if k.startswith("gen")),
        machine_cpu=cpu["machine"],
        other_cpu=max(
            0.0,
            cpu["machine"] - server_cpu - sum(v for k, v in cpu.items() if k.startswith("gen")),
        ),
        server_rss_mb=rss[1],
        server_p99_ms=1000 * histogram_quantile(0.99, before, after, "ionet_pose_latency_seconds"),
        batch_mean=bsum / bcount if bcount else math.nan,
        queue_p95_ms=1000 * histogram_quantile(0.95, before, after, "ionet_queue_wait_seconds"),
        inference_p95_ms=1000 * histogram_quantile(0.95, before, after, "ionet_inference_seconds"),
        window_mix={m: v / args.measure for m, v in mix.items()},
        ceiling_devices=ceil_n,
        send_lag_p99_ms=1000 * max(r["send_lag_p99"] for r in results),
        errors={k: v for k, v in delta(before, after, "ionet_errors_total", "code").items() if v},
        dropped={
            f"samples:{k}": v
            for k, v in delta(before, after, "ionet_samples_dropped_total", "reason").items()
            if v
        },
    )
    poses_dropped = sum(delta(before, after, "ionet_poses_dropped_total").values())
    if poses_dropped:
        step.dropped["poses"] = poses_dropped
    return step


def _log_step(step: Step) -> None:
    log(
        f"N={step.devices:4d} rate min/med {step.rate_min:5.2f}/{step.rate_median:5.2f}  "
        f"p50/95/99 {step.p50_ms:6.1f}/{step.p95_ms:6.1f}/{step.p99_ms:6.1f} ms  "
        f"cpu server {step.server_cpu:5.1f}% gen {step.loadgen_cpu:5.1f}% "
        f"other {step.other_cpu:5.1f}%  batch {step.batch_mean:5.1f}  "
        f"{'PASS' if step.passed else 'FAIL'}"
    )
    if step.refused:
        log(f"  refused at admission: {step.refused} (slowest {step.refused_after_max_s:.2f} s)")
    for tag, fig in step.others.items():
        log(
            f"  {tag}: {fig['devices']} device(s), p99 {fig['p99_ms']:.1f} ms, "
            f"rate min {fig['rate_min']:.2f}"
        )
    if step.closed:
        log(f"  {step.closed} connection(s) closed early: {step.close_reasons}")
    if step.errors:
        log(f"  errors reported by the server: {step.errors}")
