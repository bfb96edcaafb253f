"""`ionet convert SOURCE -o OUT.csv`: any recording the service can read -> the wire CSV.

SOURCE is an OxIOD `imu*.csv`, an ADVIO or RIDI sequence folder, or a Sensor Logger export
(folder or .zip). The output has the header `t,ax,ay,az,gx,gy,gz` and every value written
exactly (shortest round-trip form), so `POST /v1/trajectory` on it gives the poses
`ionet evaluate` gives on the recording. An OUT ending in `.json` is instead a whole
`POST /v1/trajectory` JSON body: the samples and, from a Sensor Logger export's locations,
geodetic fixes (a CSV holds samples only).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from ionet.api.errors import ApiError
from ionet.api.ingest.convention import FRAMES
from ionet.cli_errors import CommandError
from ionet.convert.sensor_logger_export import is_export, read_export
from ionet.core.geodetic import GeoFix

HEADER = "t,ax,ay,az,gx,gy,gz"


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "convert",
        help="turn an OxIOD, ADVIO, RIDI or Sensor Logger recording into the wire CSV",
        description=__doc__,
    )
    p.add_argument("source", type=Path, help="recording file or folder (or a .zip export)")
    p.add_argument(
        "-o",
        "--out",
        default="-",
        help="output CSV (default: stdout), or .json: a POST /v1/trajectory body with fixes",
    )
    p.add_argument(
        "--frame",
        choices=sorted(FRAMES),
        help="Sensor Logger only: the acceleration sign, if not told from gravity",
    )
    p.set_defaults(run=run)


def read(source: Path, frame: str | None) -> tuple[np.ndarray, list[GeoFix], str]:
    """Wire rows of `source`, its fixes, and what it was read as."""
    if not source.exists():
        raise FileNotFoundError(f"{source} does not exist")
    if is_export(source):
        export = read_export(source, frame)
        sign = export.convention.frame if export.convention else "?"
        what = f"a Sensor Logger export ({sign} signs)"
        if skipped := export.located.skipped:
            what += f", {skipped} location(s) without a usable accuracy skipped"
        return export.rows, export.located.fixes, what
    from ionet.core.readers import load_recording

    rec = load_recording(source)
    rows = np.column_stack([rec.t, rec.acc, rec.gyro])
    return rows, [], f"{rec.source} recording {rec.name}"


def write(rows: np.ndarray, fixes: list[GeoFix], out: str) -> None:
    """The wire CSV, or for a .json `out` the REST body with the fixes (floats in repr, as
    the CSV's: exact)."""
    if out.endswith(".json"):
        fields = [{"t": f.t, "lat": f.lat, "lon": f.lon, "sigma_m": f.sigma_m} for f in fixes]
        body = {"samples": rows.tolist(), "fixes": fields}
        Path(out).write_text(json.dumps(body, separators=(",", ":")) + "\n")
        return
    text = "\n".join([HEADER, *(",".join(map(repr, row)) for row in rows.tolist())]) + "\n"
    if out == "-":
        sys.stdout.write(text)
    else:
        Path(out).write_text(text)


def run(args: argparse.Namespace) -> int:
    try:
        rows, fixes, what = read(args.source, args.frame)
    except (OSError, ValueError) as err:  # ExportError and the readers' errors included
        raise CommandError(str(err)) from None
    except ApiError as err:
        raise CommandError(f"{args.source}: {err.message}") from None
    write(rows, fixes, args.out)
    span = rows[-1, 0] - rows[0, 0] if len(rows) else 0.0
    where = "stdout" if args.out == "-" else args.out
    counts = f"{len(rows)} samples ({span:.1f} s)"
    if fixes:
        kept = args.out.endswith(".json")
        counts += f", {len(fixes)} fixes" + ("" if kept else " (a CSV holds none: -o OUT.json)")
    print(f"{counts} of {what} -> {where}", file=sys.stderr)
    return 0
