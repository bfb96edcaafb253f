"""Progress lines of the benchmarks, time-stamped, on stderr (the tables go to stdout), and the
results of a scenario benchmark written out."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path


def log(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def publish(out: Path, rows: list[dict], report: str) -> int:
    """`report` (markdown) and `rows` (JSON) into `out`, the report on stdout; the exit
    status: 0 if every row passed."""
    (out / "results.md").write_text(report)
    (out / "results.json").write_text(json.dumps(rows, indent=2))
    print(report)
    log(f"results in {out}")
    return 0 if all(r["passed"] for r in rows) else 1
