"""Progress lines of the benchmarks, time-stamped, on stderr (the tables go to stdout)."""

from __future__ import annotations

import sys
import time


def log(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)
