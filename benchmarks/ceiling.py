"""Inference-only ceiling: windows/s of the shipped ONNX models, nothing else running.

The models are loaded through `ionet.core.registry.ModelRegistry` with the service's own
precision and onnxruntime thread settings and run on batches of the service's batch size, one
thread per model as the service's batch workers do. The attachment classifier is timed the way
the stream pipeline calls it (one window per 10-sample frame, batch 1). Each figure is a
ceiling: a device needs 10 windows/s, so windows/s / 10 devices is the most one core could
serve if the service did nothing but run models.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from benchmarks.progress import log

if TYPE_CHECKING:
    from ionet.api.settings import Settings

STRIDES_PER_S = 10.0


@dataclass
class Ceiling:
    precision: str
    intra_threads: int
    batch: int
    model_wps: dict[str, float]  # model name -> windows/s at `batch`
    model_wps_b1: dict[str, float]  # the same at batch 1 (no batching at all)
    precision_of: dict[str, str]  # the precision each model actually ran at
    classifier_wps: float | None  # windows/s at batch 1, None: no classifier shipped

    def devices(self, mix: dict[str, float], with_classifier: bool) -> float:
        """Devices one core could serve for a mix {model: share of windows}."""
        total = sum(mix.values()) or 1.0
        per_window = sum(share / total / self.model_wps[m] for m, share in mix.items())
        if with_classifier and self.classifier_wps:
            per_window += 1.0 / self.classifier_wps
        return 1.0 / (STRIDES_PER_S * per_window)


def _rate(fn, n_windows: int, seconds: float) -> float:
    """Windows per CPU-second of `fn` (which handles `n_windows` per call), timed for about
    `seconds`. The process's CPU time, not the wall clock: with one intra-op thread the two
    agree on an idle machine, and other load on a shared one does not skew the figure."""
    fn()  # warm: first calls allocate buffers
    calls, start = 0, time.process_time()
    while True:
        fn()
        calls += 1
        elapsed = time.process_time() - start
        if elapsed >= seconds and calls >= 3:
            return calls * n_windows / elapsed


def measure(
    windows: np.ndarray,
    models_dir: Path | None,
    precision: str | None,
    intra_threads: int,
    batch: int,
    seconds: float = 2.0,
    model_names: list[str] | None = None,
) -> Ceiling:
    """Time every model (or `model_names`) on real windows [M >= batch, 200, 6]."""
    from ionet.core.registry import ModelRegistry

    reg = ModelRegistry.load(models_dir, precision, intra_threads)
    if len(windows) < batch:
        windows = np.concatenate([windows] * (batch // len(windows) + 1))
    big = np.ascontiguousarray(windows[:batch], dtype=np.float32)
    one = big[:1]
    names = model_names or sorted(reg.models)
    names = [n for n in names if n in reg.models] or sorted(reg.models)
    wps, wps1 = {}, {}
    for name in names:
        model = reg.model(name)
        wps[name] = _rate(lambda m=model: m.predict(big), batch, seconds)
        wps1[name] = _rate(lambda m=model: m.predict(one), 1, seconds / 2)
    cls = None
    if reg.classifier is not None:
        clf = reg.classifier
        cls = _rate(lambda: clf.predict_proba(one), 1, seconds / 2)
    own = {n: reg.model(n).precision for n in names}
    return Ceiling(reg.precision, intra_threads, batch, wps, wps1, own, cls)


def at_service_settings(sources: list[tuple[str, np.ndarray]], settings: Settings) -> Ceiling:
    """The ceiling at the service's own models, precision, threads and batch size (its
    `Settings`), each figure logged: measured before a load benchmark starts its server."""
    from benchmarks.data import sample_windows

    log("measuring the inference-only ceiling (no server running)")
    ceiling = measure(
        sample_windows(sources),
        settings.models,
        settings.precision,
        settings.intra_threads,
        settings.batch_size,
    )
    for m, w in ceiling.model_wps.items():
        log(f"  {m}: {w:.0f} windows/s at batch {ceiling.batch} = {w / 10:.0f} devices")
    if ceiling.classifier_wps:
        log(f"  classifier: {ceiling.classifier_wps:.0f} windows/s at batch 1")
    return ceiling


def main(argv: list[str] | None = None) -> int:
    """Windows/s per model by batch size and precision (`python -m benchmarks.ceiling`)."""
    import argparse
    import os
    import platform

    from benchmarks.data import load_sources, sample_windows

    p = argparse.ArgumentParser(prog="python -m benchmarks.ceiling", description=main.__doc__)
    p.add_argument("--models", type=Path, help="model directory (default: shipped models/)")
    p.add_argument("--precisions", default="fp32,int8")
    p.add_argument("--batches", default="1,4,8,16,32,64")
    p.add_argument("--intra-threads", type=int, default=1)
    p.add_argument("--seconds", type=float, default=1.5, help="per measurement")
    p.add_argument(
        "--model",
        help="comma-separated model names, timed side by side in this run "
        "(default: the manifest's first default)",
    )
    args = p.parse_args(argv)
    _, sources = load_sources(None)
    windows = sample_windows(sources, 128)
    batches = [int(b) for b in args.batches.split(",")]
    if args.model is None:
        from ionet.core.registry import ModelRegistry

        args.model = next(iter(ModelRegistry.load(args.models).defaults.values()))
    names = args.model.split(",")
    print(
        f"windows/s on one thread ({args.intra_threads} intra-op), {os.cpu_count()} CPUs, "
        f"{platform.processor() or platform.machine()}; devices = windows/s / 10\n"
    )
    print("| model | precision | " + " | ".join(f"B={b}" for b in batches) + " |")
    print("|---|---|" + "---:|" * len(batches))
    rows: dict[tuple[str, str], list[float]] = {}
    for precision in args.precisions.split(","):
        for b in batches:
            c = measure(windows, args.models, precision, args.intra_threads, b, args.seconds, names)
            for name in names:
                rows.setdefault((name, c.precision_of[name]), []).append(c.model_wps[name])
    for (name, precision), cells in rows.items():
        print(f"| {name} | {precision} | " + " | ".join(f"{v:.0f}" for v in cells) + " |")
    if len(names) > 1:
        base = rows.get((names[-1], "fp32"))
        if base:
            print(f"\nratio to {names[-1]} fp32:")
            for (name, precision), cells in rows.items():
                ratios = " | ".join(f"{v / r:.1f}x" for v, r in zip(cells, base, strict=True))
                print(f"| {name} | {precision} | {ratios} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
