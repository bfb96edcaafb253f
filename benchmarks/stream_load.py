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

# This module is the command line; each job is a module of its own: benchmarks.server (the
# server), benchmarks.generators and benchmarks.loadgen (the devices), benchmarks.step (one
# step and its figures), benchmarks.search, benchmarks.ceiling, benchmarks.load_report.

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from dataclasses import asdict
from pathlib import Path

from benchmarks import ceiling as ceiling_mod
from benchmarks.data import load_sources, save_sources
from benchmarks.load_report import markdown, plot
from benchmarks.processes import ROOT
from benchmarks.procstat import background_cpu
from benchmarks.profiling import PROFILERS
from benchmarks.progress import log
from benchmarks.search import search
from benchmarks.server import effective_settings, server_env, start_server
from benchmarks.step import Step, run_step


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="python -m benchmarks.stream_load",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--devices", help="comma-separated N to run (default: search)")
    p.add_argument("--start", type=int, default=25, help="first N of the search (25)")
    p.add_argument("--max-devices", type=int, default=400, help="search no further (400)")
    p.add_argument("--step", type=int, default=10, help="search resolution in devices (10)")
    p.add_argument("--warmup", type=float, default=6.0, help="seconds before measuring (6)")
    p.add_argument("--measure", type=float, default=20.0, help="seconds measured (20)")
    p.add_argument("--p99-ms", type=float, default=50.0, help="latency budget (50)")
    p.add_argument("--min-rate", type=float, default=9.5, help="poses/s every device needs")
    p.add_argument("--gen-procs", type=int, default=1, help="load-generator processes (1)")
    p.add_argument(
        "--replicas",
        type=int,
        default=1,
        help="ionet serve processes behind nginx (deploy/nginx/ionet.conf); 1: "
        "the one process, no nginx (1)",
    )
    p.add_argument("--attachment", default="auto", help="hello attachment (auto)")
    p.add_argument("--precision", choices=["fp32", "int8"], help="IONET_PRECISION")
    p.add_argument("--batch-size", type=int, help="IONET_BATCH_SIZE")
    p.add_argument("--deadline-ms", type=float, help="IONET_BATCH_DEADLINE_MS")
    p.add_argument("--intra-threads", type=int, help="IONET_INTRA_THREADS")
    p.add_argument("--models", help="model directory (IONET_MODELS)")
    p.add_argument(
        "--admit-load",
        type=float,
        default=0.0,
        help="IONET_ADMIT_LOAD (default 0: every device offered is served)",
    )
    p.add_argument("--data", type=Path, help="datasets folder (default ../shared/datasets)")
    p.add_argument("--out", type=Path, help="results folder (default out/benchmarks/<time>)")
    p.add_argument("--profile", choices=sorted(PROFILERS), help="profile one extra step")
    p.add_argument(
        "--profile-devices",
        type=int,
        help="N of the profiled step (default: the largest passing N)",
    )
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
    save_sources(sources, sources_npz)

    ceiling = None if args.no_ceiling else ceiling_mod.at_service_settings(sources, settings)

    meta = {
        "data": kind,
        "sources": len(sources),
        "cpus": os.cpu_count(),
        "precision": ceiling.precision if ceiling else (settings.precision or "manifest"),
        "batch_size": settings.batch_size,
        "deadline_ms": settings.batch_deadline_ms,
        "intra_threads": settings.intra_threads,
        "attachment": args.attachment,
        "warmup": args.warmup,
        "measure": args.measure,
        "gen_procs": args.gen_procs,
        "p99_ms": args.p99_ms,
        "min_rate": args.min_rate,
        "background_cpu": background,
    }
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
    (out / "results.json").write_text(
        json.dumps(
            {
                "meta": meta,
                "steps": [asdict(s) for s in steps],
                "ceiling": asdict(ceiling) if ceiling else None,
            },
            indent=2,
        )
    )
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
        print(
            f"\nProfile at N={n} ({args.profile}; p99 {prof_step.p99_ms:.1f} ms while "
            f"profiled):\n\n{summary}"
        )
    log(f"results in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
