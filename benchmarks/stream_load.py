"""Streaming load benchmark: how many real-time devices one `ionet serve` sustains.

    python -m benchmarks.stream_load                      # search the largest passing N
    python -m benchmarks.stream_load --devices 50,100,200 # fixed steps
    python -m benchmarks.stream_load --profile py-spy     # plus a profiled extra step

N simulated phones stream 100 Hz IMU data (real OxIOD recordings from ../shared when present,
synthetic walks otherwise) as 10-sample binary frames every 0.1 s over real WebSockets, from
a separate load-generator process (`benchmarks.loadgen`, one asyncio loop), against
`ionet serve` started here as a subprocess on a loopback port. Per N it reports per-device
pose rates, client-side latency (send of the frame completing a stride -> its pose received),
the server's, the generator's and the whole machine's CPU, the server's own histogram view
(batch size, latency), and the inference-only ceiling of the same ONNX models measured in the
same run. A step passes when p99 <= --p99-ms and every device gets >= --min-rate poses/s.

Results go to --out (default out/benchmarks/<time>/): results.md, results.json, latency.png.
Progress is on stderr; the markdown table is also printed on stdout.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path

import httpx
import numpy as np

from benchmarks import ceiling as ceiling_mod
from benchmarks.data import load_sources, sample_windows
from benchmarks.procstat import CpuMeter, machine_busy, rss_bytes
from benchmarks.profiling import PROFILERS, Profiler

ROOT = Path(__file__).resolve().parents[1]
HOST = "127.0.0.1"


def log(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def free_port() -> int:
    with socket.socket() as s:
        s.bind((HOST, 0))
        return int(s.getsockname()[1])


# --------------------------------------------------------------------------- server metrics


def scrape(base: str) -> dict[tuple[str, tuple[tuple[str, str], ...]], float]:
    """Every sample of /metrics as {(name, sorted labels): value}."""
    from prometheus_client.parser import text_string_to_metric_families

    try:
        text = httpx.get(f"{base}/metrics", timeout=20.0, trust_env=False).text
    except httpx.HTTPError as err:  # a saturated server: the step's own figures still count
        log(f"warning: /metrics scrape failed ({err!r}); server-side figures missing")
        return {}
    out = {}
    for fam in text_string_to_metric_families(text):
        for s in fam.samples:
            out[(s.name, tuple(sorted(s.labels.items())))] = float(s.value)
    return out


def delta(a: dict, b: dict, name: str, by: str | None = None) -> dict[str, float]:
    """Increase of counter samples `name` between scrapes, summed per label `by`."""
    out: dict[str, float] = {}
    for (n, labels), v in b.items():
        if n != name:
            continue
        key = dict(labels).get(by, "") if by else ""
        out[key] = out.get(key, 0.0) + v - a.get((n, labels), 0.0)
    return out


def histogram_quantile(q: float, a: dict, b: dict, name: str) -> float:
    """Prometheus-style quantile of histogram `name`'s increase between two scrapes."""
    buckets: dict[float, float] = {}
    for (n, labels), v in b.items():
        if n == f"{name}_bucket":
            le = float(dict(labels)["le"])
            buckets[le] = buckets.get(le, 0.0) + v - a.get((n, labels), 0.0)
    if not buckets:
        return math.nan
    bounds = sorted(buckets)
    total = buckets[bounds[-1]]
    if total <= 0:
        return math.nan
    rank, prev_le, prev_c = q * total, 0.0, 0.0
    for le in bounds:
        c = buckets[le]
        if c >= rank:
            if math.isinf(le):
                return prev_le
            return prev_le + (le - prev_le) * (rank - prev_c) / max(c - prev_c, 1e-12)
        prev_le, prev_c = le, c
    return bounds[-2] if len(bounds) > 1 else math.nan


# --------------------------------------------------------------------------- the server


@dataclass
class Server:
    base: str
    pid: int | None
    popen: subprocess.Popen[bytes] | None = None


def server_env(args: argparse.Namespace) -> dict[str, str]:
    env = {"IONET_MAX_SESSIONS_PER_CLIENT": "100000"}  # every simulated phone is 127.0.0.1
    for opt, var in (("precision", "IONET_PRECISION"), ("batch_size", "IONET_BATCH_SIZE"),
                     ("deadline_ms", "IONET_BATCH_DEADLINE_MS"),
                     ("intra_threads", "IONET_INTRA_THREADS")):  # fmt: skip
        value = getattr(args, opt)
        if value is not None:
            env[var] = str(value)
    if args.models:
        env["IONET_MODELS"] = str(Path(args.models).resolve())
    return env


def effective_settings(env: dict[str, str]):
    """The service's Settings as the subprocess will see them."""
    from ionet.api.settings import Settings

    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        return Settings()
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@contextlib.contextmanager
def start_server(
    args: argparse.Namespace, out: Path, prefix: list[str] | None = None, tag: str = "server"
) -> Iterator[Server]:
    port = free_port()
    cmd = [*(prefix or [sys.executable]), "-m", "ionet.cli", "serve", "--host", HOST,
           "--port", str(port)]  # fmt: skip
    log_path = out / f"{tag}.log"
    with log_path.open("wb") as fh:
        popen = subprocess.Popen(
            cmd, stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, cwd=ROOT,
            env={**os.environ, **server_env(args), "IONET_LOG_LEVEL": "warning"},
        )  # fmt: skip
    base = f"http://{HOST}:{port}"
    try:
        deadline = time.monotonic() + 120
        while True:
            if popen.poll() is not None:
                raise RuntimeError(f"ionet serve exited ({popen.returncode}); see {log_path}")
            with contextlib.suppress(httpx.HTTPError):
                r = httpx.get(f"{base}/readyz", timeout=2, trust_env=False)
                if r.status_code == 200:
                    break
                if '"failed"' in r.text:
                    raise RuntimeError(f"ionet serve failed to start: {r.text}; see {log_path}")
            if time.monotonic() > deadline:
                raise TimeoutError(f"ionet serve not ready after 120 s; see {log_path}")
            time.sleep(0.25)
        log(f"{tag}: ionet serve pid {popen.pid} ready at {base}")
        yield Server(base, popen.pid, popen)
    finally:
        if popen.poll() is None:
            popen.send_signal(signal.SIGINT)  # graceful: lets cProfile write its output
            try:
                popen.wait(30)
            except subprocess.TimeoutExpired:
                popen.kill()
                popen.wait(10)


def background_cpu(seconds: float = 3.0) -> float:
    """Percent of one core busy machine-wide while this benchmark is not running anything."""
    busy0, total0 = machine_busy()
    time.sleep(seconds)
    busy1, total1 = machine_busy()
    return 100.0 * (os.cpu_count() or 1) * (busy1 - busy0) / max(total1 - total0, 1e-9)


def wait_idle(base: str, timeout: float = 60.0) -> None:
    """Until the previous step's sessions are gone (ionet_sessions == 0)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if scrape(base).get(("ionet_sessions", ()), 1.0) == 0.0:
            return
        time.sleep(0.5)
    log(f"warning: sessions still open after {timeout:.0f} s")


# --------------------------------------------------------------------------- one step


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
        "devices": len(rates), "rate_min": min(rates, default=0.0),
        "rate_median": float(np.median(rates)) if rates else 0.0,
        "p50_ms": float(pct[0]), "p95_ms": float(pct[1]), "p99_ms": float(pct[2]),
        "max_ms": float(lat.max()) if len(lat) else math.nan,
        "lost": sum(p["lost"] for p in parts), "expected": sum(p["expected"] for p in parts),
        "closed": sum(p["closed"] for p in parts),
        "close_reasons": merge_counts(p["close_reasons"] for p in parts),
        "refused": merge_counts(p["refused"] for p in parts),
        "refused_after_max_s": max((p["refused_after_max"] for p in parts), default=0.0),
    }  # fmt: skip


def run_step(
    args: argparse.Namespace,
    server: Server,
    sources_npz: Path,
    n_sources: int,
    n: int,
    work: Path,
    ceiling: ceiling_mod.Ceiling | None,
    profiler: Profiler | None = None,
    extra: list[dict] | None = None,
    attacks: list[dict] | None = None,
) -> Step:
    """N real-time devices (tag `device`) and, from the first generator, `extra` device specs
    (their own tags, e.g. a fast sender) and `attacks` (benchmarks.loadgen)."""
    wait_idle(server.base)
    rss_before = rss_bytes(server.pid) / 2**20 if server.pid else math.nan
    ws_url = "ws" + server.base.removeprefix("http") + "/v1/stream"
    ramp = 3.0 + n / 40.0
    t0 = time.monotonic() + ramp
    procs = max(1, min(args.gen_procs, n))
    gens = []
    for g in range(procs):
        devs = [
            {"id": f"bench-{n}-{i}", "source": i % n_sources,
             # Golden-ratio phases: any first k devices (those admitted) are spread evenly.
             "offset": (i // n_sources) * 997 + 50 * i, "phase": (i * 0.6180339887) % 1 * 0.1,
             "clock_s": 13.7 * i}
            for i in range(g, n, procs)
        ]  # fmt: skip
        if g == 0:
            devs += extra or []
        cfg = {
            "url": ws_url, "sources": str(sources_npz), "devices": devs, "t0": t0,
            "attacks": attacks if g == 0 and attacks else [],
            "warmup_s": args.warmup, "measure_s": args.measure, "attachment": args.attachment,
            "result": str(work / f"gen-{n}-{g}.json"),
        }  # fmt: skip
        cfg_path = work / f"gen-{n}-{g}.config.json"
        cfg_path.write_text(json.dumps(cfg))
        gens.append(subprocess.Popen(
            [sys.executable, "-m", "benchmarks.loadgen", str(cfg_path)], cwd=ROOT,
            stdin=subprocess.DEVNULL,
        ))  # fmt: skip
    meter = CpuMeter({"server": server.pid or 0, **{f"gen{g}": p.pid for g, p in enumerate(gens)}})
    time.sleep(max(0.0, t0 + args.warmup - time.monotonic()))
    before = scrape(server.base)
    meter.start()
    if profiler is not None:
        profiler.start(server, args.measure)
    time.sleep(args.measure)
    cpu = meter.stop()
    after = scrape(server.base)
    rss = rss_bytes(server.pid) / 2**20 if server.pid else math.nan
    if profiler is not None:
        profiler.wait()
    results = []
    for g, p in enumerate(gens):
        try:
            rc = p.wait(timeout=ramp + args.warmup + args.measure + 60)
        except subprocess.TimeoutExpired:
            p.kill()
            raise RuntimeError(f"load generator {g} hung at N={n}") from None
        if rc != 0:
            raise RuntimeError(f"load generator {g} failed at N={n} (exit {rc})")
        results.append(json.loads((work / f"gen-{n}-{g}.json").read_text()))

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
        server_rss_before_mb=rss_before,
        server_cpu=cpu["server"],
        loadgen_cpu=sum(v for k, v in cpu.items() if k.startswith("gen")),
        machine_cpu=cpu["machine"],
        other_cpu=max(
            0.0,
            cpu["machine"] - cpu["server"] - sum(v for k, v in cpu.items() if k.startswith("gen")),
        ),
        server_rss_mb=rss,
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
    step.passed = step.p99_ms <= args.p99_ms and step.rate_min >= args.min_rate and step.closed == 0
    log(
        f"N={n:4d} rate min/med {step.rate_min:5.2f}/{step.rate_median:5.2f}  "
        f"p50/95/99 {step.p50_ms:6.1f}/{step.p95_ms:6.1f}/{step.p99_ms:6.1f} ms  "
        f"cpu server {step.server_cpu:5.1f}% gen {step.loadgen_cpu:5.1f}% "
        f"other {step.other_cpu:5.1f}%  batch {step.batch_mean:5.1f}  "
        f"{'PASS' if step.passed else 'FAIL'}"
    )
    if step.refused:
        log(f"  refused at admission: {step.refused} (slowest {step.refused_after_max_s:.2f} s)")
    for tag, fig in step.others.items():
        log(f"  {tag}: {fig['devices']} device(s), p99 {fig['p99_ms']:.1f} ms, "
            f"rate min {fig['rate_min']:.2f}")  # fmt: skip
    if step.closed:
        log(f"  {step.closed} connection(s) closed early: {step.close_reasons}")
    if step.errors:
        log(f"  errors reported by the server: {step.errors}")
    return step


def merge_counts(parts) -> dict[str, int]:
    out: dict[str, int] = {}
    for part in parts:
        for k, v in part.items():
            out[k] = out.get(k, 0) + v
    return out


# --------------------------------------------------------------------------- search & report


def search(run, start: int, max_n: int, step: int) -> list[Step]:
    """Ladder up until a step fails, then bisect to `step` devices."""
    done: dict[int, Step] = {}

    def at(n: int) -> Step:
        if n not in done:
            done[n] = run(n)
        return done[n]

    ladder = [start]
    while ladder[-1] < max_n:
        nxt = ladder[-1] * 2 if ladder[-1] < 100 else ladder[-1] + 50
        ladder.append(min(nxt, max_n))
    good, bad = 0, None
    for n in ladder:
        if at(n).passed:
            good = n
        else:
            bad = n
            break
    while bad is not None and bad - good > step:
        mid = (good + bad) // 2
        mid -= mid % step if mid - mid % step > good else 0
        if at(mid).passed:
            good = mid
        else:
            bad = mid
    return [done[n] for n in sorted(done)]


def fmt(v: float, spec: str = ".1f") -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, spec)


def markdown(steps: list[Step], ceiling: ceiling_mod.Ceiling | None, meta: dict) -> str:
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
    ax3.plot(n, [s.server_cpu for s in steps], color="black", alpha=0.5, ls=":",
             label="server CPU %")  # fmt: skip
    ax3.set_ylabel("server CPU [% of one core]")
    ax2.legend(loc="lower left", fontsize=8)
    ax3.legend(loc="lower right", fontsize=8)
    ax2.grid(alpha=0.3)
    fig.suptitle("ionet streaming load (one `ionet serve`)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m benchmarks.stream_load", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("--devices", help="comma-separated N to run (default: search)")
    p.add_argument("--start", type=int, default=25, help="first N of the search (25)")
    p.add_argument("--max-devices", type=int, default=400, help="search no further (400)")
    p.add_argument("--step", type=int, default=10, help="search resolution in devices (10)")
    p.add_argument("--warmup", type=float, default=6.0, help="seconds before measuring (6)")
    p.add_argument("--measure", type=float, default=20.0, help="seconds measured (20)")
    p.add_argument("--p99-ms", type=float, default=50.0, help="latency budget (50)")
    p.add_argument("--min-rate", type=float, default=9.5, help="poses/s every device needs")
    p.add_argument("--gen-procs", type=int, default=1, help="load-generator processes (1)")
    p.add_argument("--attachment", default="auto", help="hello attachment (auto)")
    p.add_argument("--precision", choices=["fp32", "int8"], help="IONET_PRECISION")
    p.add_argument("--batch-size", type=int, help="IONET_BATCH_SIZE")
    p.add_argument("--deadline-ms", type=float, help="IONET_BATCH_DEADLINE_MS")
    p.add_argument("--intra-threads", type=int, help="IONET_INTRA_THREADS")
    p.add_argument("--models", help="model directory (IONET_MODELS)")
    p.add_argument("--data", type=Path, help="datasets folder (default ../shared/datasets)")
    p.add_argument("--out", type=Path, help="results folder (default out/benchmarks/<time>)")
    p.add_argument("--profile", choices=sorted(PROFILERS), help="profile one extra step")
    p.add_argument("--profile-devices", type=int,
                   help="N of the profiled step (default: the largest passing N)")  # fmt: skip
    p.add_argument("--no-ceiling", action="store_true", help="skip the inference ceiling")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="ionet-bench-"))  # sources and generator files
    try:
        return run(args, work)
    finally:
        shutil.rmtree(work, ignore_errors=True)


def run(args: argparse.Namespace, work: Path) -> int:
    out = args.out or ROOT / "out" / "benchmarks" / time.strftime("%Y%m%d-%H%M%S")
    out.mkdir(parents=True, exist_ok=True)
    env = server_env(args)
    settings = effective_settings(env)

    background = background_cpu()
    log(f"background CPU before start: {background:.0f} % of one core")
    if background > 20:
        log("warning: other work is running on this machine; the figures will be pessimistic")
    kind, sources = load_sources(args.data)
    log(f"{kind} data: {len(sources)} recordings")
    sources_npz = work / "sources.npz"
    np.savez(sources_npz, **{f"s{i:03d}": imu for i, (_, imu) in enumerate(sources)})

    ceiling = None
    if not args.no_ceiling:
        log("measuring the inference-only ceiling (no server running)")
        ceiling = ceiling_mod.measure(
            sample_windows(sources), settings.models, settings.precision,
            settings.intra_threads, settings.batch_size,
        )  # fmt: skip
        for m, w in ceiling.model_wps.items():
            log(f"  {m}: {w:.0f} windows/s at batch {ceiling.batch} = {w / 10:.0f} devices")
        if ceiling.classifier_wps:
            log(f"  classifier: {ceiling.classifier_wps:.0f} windows/s at batch 1")

    meta = {
        "data": kind, "sources": len(sources), "cpus": os.cpu_count(),
        "precision": ceiling.precision if ceiling else (settings.precision or "manifest"),
        "batch_size": settings.batch_size, "deadline_ms": settings.batch_deadline_ms,
        "intra_threads": settings.intra_threads, "attachment": args.attachment,
        "warmup": args.warmup, "measure": args.measure, "gen_procs": args.gen_procs,
        "p99_ms": args.p99_ms, "min_rate": args.min_rate, "background_cpu": background,
    }  # fmt: skip
    with start_server(args, out) as server:

        def one(n: int) -> Step:
            return run_step(args, server, sources_npz, len(sources), n, work, ceiling)

        if args.devices:
            steps = [one(int(n)) for n in args.devices.split(",")]
        else:
            steps = search(one, args.start, args.max_devices, args.step)

    passing = [s.devices for s in steps if s.passed]
    report = markdown(steps, ceiling, meta)
    (out / "results.md").write_text(report)
    (out / "results.json").write_text(json.dumps(
        {"meta": meta, "steps": [asdict(s) for s in steps],
         "ceiling": asdict(ceiling) if ceiling else None}, indent=2))  # fmt: skip
    plot(steps, out / "latency.png", args.p99_ms, args.min_rate)
    print(report)

    if args.profile:
        n = args.profile_devices or (max(passing) if passing else steps[0].devices)
        profiler = PROFILERS[args.profile](out)
        log(f"profiling with {args.profile} at N={n}")
        with start_server(args, out, prefix=profiler.server_prefix(), tag="server-profiled") as s:
            prof_step = run_step(args, s, sources_npz, len(sources), n, work, ceiling, profiler)
        summary = profiler.summary()
        (out / "profile.txt").write_text(summary)
        print(f"\nProfile at N={n} ({args.profile}; p99 {prof_step.p99_ms:.1f} ms while "
              f"profiled):\n\n{summary}")  # fmt: skip
    log(f"results in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
