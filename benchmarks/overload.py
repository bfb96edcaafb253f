"""Overload, fairness and hostile frames against one `ionet serve` (capacity and fairness):

    python -m benchmarks.overload                     # every scenario
    python -m benchmarks.overload --only flood,attack

capacity  twice the server's hard cap offered (--offered N for another count): as many are
          admitted as the measured load lets in (IONET_ADMIT_LOAD), never more than the
          cap; the admitted keep p99 <= 100 ms and >= 9.5 poses/s; the rest are refused
          (`overloaded`, 1013) within 1 s.
flood     one client at 10x real time beside 50 real-time ones: their p99 <= 50 ms.
attack    the amplifying frame (1000 samples 0.24 s apart) and a 1 MiB frame beside 20
          real-time devices: their p99 <= 100 ms; the server's RSS returns within 50 MB.

The devices, the load generator and the server are those of `benchmarks.stream_load`; the
generator runs on the same machine. Results: --out (results.md, results.json).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from benchmarks.data import load_sources, save_sources
from benchmarks.progress import log, publish
from benchmarks.server import start_server, wait_idle
from benchmarks.step import Step, run_step
from benchmarks.stream_load import parse_args
from ionet.api.wire import layout

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ("capacity", "flood", "attack")


def hostile_frames() -> dict[str, bytes]:
    """The two frames of the attack scenario, as binary stream frames."""
    still = [0.0, 0.0, 9.81, 0.0, 0.0, 0.0]
    sparse = np.array([[k * 0.24, *still] for k in range(1000)])
    n = ((1 << 20) - layout.HEADER.itemsize) // layout.RECORD.itemsize  # records that fill 1 MiB
    # 20 Hz, the sparsest input still bridged: the most grid samples a frame can make.
    dense = np.array([[k * 0.05, *still] for k in range(n)])
    return {
        "amplify": layout.encode(0, sparse[:, 0], sparse[:, 1:]),
        "mib": layout.encode(0, dense[:, 0], dense[:, 1:]),
    }


def scenario(name: str, capacity: int, offered: int | None) -> dict:
    """Devices (real-time), extra device specs, attacks and the bars of one scenario."""
    if name == "capacity":
        n = offered or 2 * capacity
        return {"devices": n, "extra": [], "attacks": [], "p99_ms": 100.0}
    if name == "flood":
        fast = {
            "id": "flood",
            "source": 0,
            "offset": 7,
            "phase": 0.05,
            "speed": 10.0,
            "tag": "fast",
        }
        return {"devices": 50, "extra": [fast], "attacks": [], "p99_ms": 50.0}
    frames = hostile_frames()
    attacks = [
        {"id": f"attack-{k}", "at_s": 2.0 + 4 * i, "frame": f.hex()}
        for i, (k, f) in enumerate(frames.items())
    ]
    return {"devices": 20, "extra": [], "attacks": attacks, "p99_ms": 100.0}


def markdown(rows: list[dict]) -> str:
    lines = [
        "| scenario | devices | refused | slowest refusal s | p99 ms | poses/s min | closed "
        "| RSS before / after MB | other | pass |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---|:---:|",
    ]
    for r in rows:
        s = r["step"]
        other = "; ".join(
            [
                f"{t}: {f['devices']} dev, poses/s {f['rate_median']:.1f}"
                for t, f in s["others"].items()
            ]
            + [f"{k}: close {a['close']}, {a['messages']}" for k, a in s["attacks"].items()]
        )
        lines.append(
            f"| {r['name']} | {s['devices']} | {sum(s['refused'].values())} "
            f"| {s['refused_after_max_s']:.2f} | {s['p99_ms']:.1f} | {s['rate_min']:.2f} "
            f"| {s['closed']} | {s['server_rss_before_mb']:.0f} / {r['rss_after_mb']:.0f} "
            f"| {other} | {'yes' if r['passed'] else 'no'} |"
        )
    return "\n".join(lines) + "\n"


def verdict(name: str, bars: dict, step: Step, rss_after: float, capacity: int) -> bool:
    ok = step.p99_ms <= bars["p99_ms"] and step.rate_min >= 9.5 and step.closed == 0
    if name == "capacity":  # admitted by measured load, never more than the hard cap
        admitted = step.devices - sum(step.refused.values())
        ok = ok and 0 < admitted <= capacity and step.refused_after_max_s <= 1.0
    if name == "attack":
        ok = ok and rss_after - step.server_rss_before_mb <= 50.0
    return ok


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m benchmarks.overload",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--only", default=",".join(SCENARIOS), help="comma-separated scenarios")
    p.add_argument("--offered", type=int, help="devices of `capacity` (default 2 x capacity)")
    p.add_argument("--warmup", type=float, default=6.0, help="seconds before measuring (6)")
    p.add_argument("--measure", type=float, default=20.0, help="seconds measured (20)")
    p.add_argument("--data", type=Path, help="datasets folder (default ../shared/datasets)")
    p.add_argument("--out", type=Path, help="results folder (default out/benchmarks/<time>)")
    p.add_argument("--replicas", type=int, default=1, help="as benchmarks.stream_load's (1)")
    args = p.parse_args(argv)
    base = parse_args(
        [
            "--warmup",
            str(args.warmup),
            "--measure",
            str(args.measure),
            "--replicas",
            str(args.replicas),
        ]
    )
    base.data, base.no_ceiling = args.data, True
    base.admit_load = None  # the service's own admission, by measured load
    out = args.out or ROOT / "out" / "benchmarks" / time.strftime("overload-%Y%m%d-%H%M%S")
    out.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="ionet-overload-"))
    try:
        kind, sources = load_sources(args.data)
        npz = work / "sources.npz"
        save_sources(sources, npz)
        log(f"{kind} data: {len(sources)} recordings")
        rows = []
        with start_server(base, out) as server:
            capacity = int(server.scrape()[("ionet_capacity_sessions", ())])
            for name in args.only.split(","):
                bars = scenario(name, capacity, args.offered)
                base.p99_ms = bars["p99_ms"]
                log(f"{name}: {bars['devices']} real-time devices, capacity {capacity}")
                step = run_step(
                    base,
                    server,
                    npz,
                    len(sources),
                    bars["devices"],
                    work,
                    None,
                    extra=bars["extra"],
                    attacks=bars["attacks"],
                )
                wait_idle(server)
                time.sleep(2.0)
                rss_after = server.rss_mb()
                passed = verdict(name, bars, step, rss_after, capacity)
                log(f"{name}: {'PASS' if passed else 'FAIL'} (RSS after {rss_after:.0f} MB)")
                rows.append(
                    {
                        "name": name,
                        "step": asdict(step),
                        "rss_after_mb": rss_after,
                        "passed": passed,
                    }
                )
        return publish(out, rows, markdown(rows))
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
