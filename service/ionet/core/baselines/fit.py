"""Refit PDR's Weinberg constant on the training split and write `weinberg.json`.

Usage: python -m ionet.core.baselines.fit [--data ../shared/datasets] [--out FILE]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ionet.core.baselines.pdr import WEINBERG_FILE, fit_to_json, fit_weinberg
from ionet.core.readers import DEFAULT_DATA, find_recordings
from ionet.core.resample import resample_recording_segments
from ionet.core.split import select


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m ionet.core.baselines.fit", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--out", type=Path, default=Path(__file__).with_name(WEINBERG_FILE))
    args = parser.parse_args(argv)
    if not args.data.exists():
        parser.error(f"{args.data} does not exist")
    # Only the training split: K is a model parameter, and val/test must stay unseen.
    train = select(find_recordings(args.data), "train")
    grid = [seg for rec in train if rec.gt is not None for seg in resample_recording_segments(rec)]
    fit = fit_weinberg(grid)
    args.out.write_text(fit_to_json(fit))
    print(
        f"K = {fit.k:.4f} from {fit.steps} steps of {len(fit.sequences)} training sequences "
        f"(rms residual {fit.rms_residual_m:.3f} m) -> {args.out}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
