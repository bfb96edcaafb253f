"""`ionet convert SOURCE -o OUT.csv`: any recording the service can read -> the wire CSV.

SOURCE is an OxIOD `imu*.csv`, an ADVIO or RIDI sequence folder, or a Sensor Logger export
(folder or .zip). The output has the header `t,ax,ay,az,gx,gy,gz` and every value written
exactly (shortest round-trip form), so `POST /v1/trajectory` on it gives the poses
`ionet evaluate` gives on the recording.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from ionet.api.errors import ApiError
from ionet.api.ingest.convention import FRAMES
from ionet.cli_errors import CommandError
from ionet.convert.sensor_logger_export import is_export, read_export

HEADER = "t,ax,ay,az,gx,gy,gz"


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "convert",
        help="turn an OxIOD, ADVIO, RIDI or Sensor Logger recording into the wire CSV",
        description=__doc__,
    )
    p.add_argument("source", type=Path, help="recording file or folder (or a .zip export)")
    p.add_argument("-o", "--out", default="-", help="output CSV (default: stdout)")
    p.add_argument(
        "--frame", choices=sorted(FRAMES),
        help="Sensor Logger only: the acceleration sign, if not told from gravity",
    )  # fmt: skip
    p.set_defaults(run=run)


def read(source: Path, frame: str | None) -> tuple[np.ndarray, str]:
    """Wire rows of `source`, and what it was read as."""
    if not source.exists():
        raise FileNotFoundError(f"{source} does not exist")
    if is_export(source):
        rows, convention = read_export(source, frame)
        sign = convention.frame if convention else "?"
        return rows, f"a Sensor Logger export ({sign} signs)"
    from ionet.core.readers import load_recording

    rec = load_recording(source)
    return np.column_stack([rec.t, rec.acc, rec.gyro]), f"{rec.source} recording {rec.name}"


def write(rows: np.ndarray, out: str) -> None:
    text = "\n".join([HEADER, *(",".join(map(repr, row)) for row in rows.tolist())]) + "\n"
    if out == "-":
        sys.stdout.write(text)
    else:
        Path(out).write_text(text)


def run(args: argparse.Namespace) -> int:
    try:
        rows, what = read(args.source, args.frame)
    except (OSError, ValueError) as err:  # ExportError and the readers' errors included
        raise CommandError(str(err)) from None
    except ApiError as err:
        raise CommandError(f"{args.source}: {err.message}") from None
    write(rows, args.out)
    span = rows[-1, 0] - rows[0, 0] if len(rows) else 0.0
    where = "stdout" if args.out == "-" else args.out
    print(f"{len(rows)} samples ({span:.1f} s) of {what} -> {where}", file=sys.stderr)
    return 0
