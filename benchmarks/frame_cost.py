"""Per-frame cost of the core pipeline, the part of a stream's work that is not sockets.

    python -m benchmarks.frame_cost                 # 100 trackers, 60 s of 10-sample frames
    python -m benchmarks.frame_cost --devices 20 --seconds 30

N `Tracker`s (the shipped models, `attachment: auto`) are fed the same synthetic handheld walk
as 10-sample frames, interleaved as the service's event loop sees them, and their jobs are
completed with zero displacements (no model runs: `benchmarks.ceiling` times those). The
attachment classifier's votes are computed for the windows that want one, as the service's
inference thread does, and counted apart from the event loop's part. It reports CPU
microseconds per frame (`time.process_time`, so other load on a shared machine does not
count) and, side by side in the same run, the cost of the same samples as one REST batch
per device, whose per-call costs are paid once: the ratio says what the per-frame overhead
still is.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from ionet.core.registry import ModelRegistry
from ionet.core.synthetic import synthesize
from ionet.core.tracker import Tracker, classes_of


def streamed(
    registry: ModelRegistry, t: np.ndarray, x: np.ndarray, devices: int
) -> tuple[float, float]:
    """CPU seconds for `devices` trackers to take t, x as 10-sample frames: the event loop's,
    and the classifier's votes (the inference thread's in a service)."""
    trackers = [Tracker(registry, "auto") for _ in range(devices)]
    votes_s = 0.0
    start = time.process_time()
    for lo in range(0, len(t), 10):
        for tracker in trackers:
            jobs = tracker.push(t[lo : lo + 10], x[lo : lo + 10])
            if jobs:
                at = time.process_time()
                proba = classes_of(registry, jobs)
                votes_s += time.process_time() - at
                tracker.complete(jobs, np.zeros((len(jobs), 2)), proba)
    return time.process_time() - start - votes_s, votes_s


def batched(registry: ModelRegistry, t: np.ndarray, x: np.ndarray, devices: int) -> float:
    """CPU seconds for the same samples as one push per device."""
    start = time.process_time()
    for _ in range(devices):
        tracker = Tracker(registry, "auto")
        jobs = tracker.push(t, x)
        tracker.complete(jobs, np.zeros((len(jobs), 2)), classes_of(registry, jobs))
    return time.process_time() - start


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--devices", type=int, default=100, help="trackers fed in turn (100)")
    p.add_argument("--seconds", type=float, default=60.0, help="walk length per device (60)")
    args = p.parse_args(argv)
    registry = ModelRegistry.load()
    rec = synthesize("handheld", args.seconds, seed=1)
    t, x = rec.t + 0.003, rec.imu  # off the grid: every grid sample is interpolated
    frames = args.devices * -(-len(t) // 10)
    print(f"{args.devices} trackers, {frames} frames of 10 samples ...", file=sys.stderr)
    loop_s, votes_s = streamed(registry, t, x, args.devices)
    batch_s = batched(registry, t, x, args.devices)
    per_frame = loop_s / frames * 1e6
    print("| path | CPU s | us per 10 samples | ratio to batch |")
    print("|---|---:|---:|---:|")
    print(
        f"| streamed, 10-sample frames: the event loop's | {loop_s:.2f} | {per_frame:.0f} | "
        f"{loop_s / batch_s:.1f} |"
    )
    print(
        f"| streamed: the classifier's votes, one window a call | {votes_s:.2f} | "
        f"{votes_s / frames * 1e6:.0f} | {votes_s / batch_s:.1f} |"
    )
    print(f"| one batch per device | {batch_s:.2f} | {batch_s / frames * 1e6:.0f} | 1.0 |")
    print(f"\n100 real-time devices send 1000 frames/s: {per_frame / 1e3:.2f} of a core here.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
