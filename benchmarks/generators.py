"""The load-generator processes of one step (`benchmarks.loadgen`): which devices each drives,
their configs, started together and waited for."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

from benchmarks.processes import ROOT


def device_specs(n: int, n_sources: int, procs: int, g: int) -> list[dict]:
    """Generator `g`'s share of the N real-time devices (every `procs`-th one)."""
    return [
        {
            "id": f"bench-{n}-{i}",
            "source": i % n_sources,
            # Golden-ratio phases: any first k devices (those admitted) are spread evenly.
            "offset": (i // n_sources) * 997 + 50 * i,
            "phase": (i * 0.6180339887) % 1 * 0.1,
            "clock_s": 13.7 * i,
        }
        for i in range(g, n, procs)
    ]


def launch(
    args: argparse.Namespace,
    ws_url: str,
    sources_npz: Path,
    n_sources: int,
    n: int,
    work: Path,
    t0: float,
    extra: list[dict] | None = None,
    attacks: list[dict] | None = None,
) -> list[subprocess.Popen[bytes]]:
    """The step's generators, all sending from monotonic time `t0`; the first also drives
    the `extra` device specs and the `attacks`."""
    procs = max(1, min(args.gen_procs, n))
    gens = []
    for g in range(procs):
        devs = device_specs(n, n_sources, procs, g)
        if g == 0:
            devs += extra or []
        cfg = {
            "url": ws_url,
            "sources": str(sources_npz),
            "devices": devs,
            "t0": t0,
            "attacks": attacks if g == 0 and attacks else [],
            "warmup_s": args.warmup,
            "measure_s": args.measure,
            "attachment": args.attachment,
            "result": str(work / f"gen-{n}-{g}.json"),
        }
        cfg_path = work / f"gen-{n}-{g}.config.json"
        cfg_path.write_text(json.dumps(cfg))
        gens.append(
            subprocess.Popen(
                [sys.executable, "-m", "benchmarks.loadgen", str(cfg_path)],
                cwd=ROOT,
                stdin=subprocess.DEVNULL,
            )
        )
    return gens


def results(gens: list[subprocess.Popen[bytes]], n: int, work: Path, timeout: float) -> list[dict]:
    """Each generator's figures once it exits; raises if one hangs past `timeout` or fails."""
    out = []
    for g, p in enumerate(gens):
        try:
            rc = p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            raise RuntimeError(f"load generator {g} hung at N={n}") from None
        if rc != 0:
            raise RuntimeError(f"load generator {g} failed at N={n} (exit {rc})")
        out.append(json.loads((work / f"gen-{n}-{g}.json").read_text()))
    return out
