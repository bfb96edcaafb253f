"""CPU time and memory of processes (and their children) from /proc; psutil when installed.

Linux only, like the service's deployment. CPU is reported in percent of one core, so 200 %
is both cores of a 2-core machine.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

try:  # optional: not a dependency of the project
    import psutil
except ImportError:  # pragma: no cover - depends on the environment
    psutil = None

_TICK = os.sysconf("SC_CLK_TCK")


def _children(pid: int) -> list[int]:
    kids: list[int] = []
    for task in Path(f"/proc/{pid}/task").glob("*/children"):
        try:
            kids.extend(int(c) for c in task.read_text().split())
        except OSError:
            continue
    return kids


def tree(pid: int) -> list[int]:
    """`pid` and all its descendants that still exist."""
    if psutil is not None:
        try:
            p = psutil.Process(pid)
            return [pid, *(c.pid for c in p.children(recursive=True))]
        except psutil.Error:
            return []
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        if Path(f"/proc/{p}").exists():
            out.append(p)
            todo.extend(_children(p))
    return out


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of one process (0 if it has gone)."""
    if psutil is not None:
        try:
            t = psutil.Process(pid).cpu_times()
            return float(t.user + t.system)
        except psutil.Error:
            return 0.0
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return 0.0
    fields = stat[stat.rindex(")") + 2 :].split()
    return (int(fields[11]) + int(fields[12])) / _TICK  # utime, stime


def rss_bytes(pid: int) -> int:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


def machine_busy() -> tuple[float, float]:
    """(busy, total) jiffies of all CPUs since boot, from /proc/stat."""
    parts = Path("/proc/stat").read_text().splitlines()[0].split()[1:]
    values = [int(v) for v in parts[:8]]
    idle = values[3] + values[4]  # idle + iowait
    total = sum(values)
    return float(total - idle), float(total)


def background_cpu(seconds: float = 3.0) -> float:
    """Percent of one core busy machine-wide while this benchmark is not running anything."""
    busy0, total0 = machine_busy()
    time.sleep(seconds)
    busy1, total1 = machine_busy()
    return 100.0 * (os.cpu_count() or 1) * (busy1 - busy0) / max(total1 - total0, 1e-9)


@dataclass
class Sample:
    at: float
    cpu: dict[int, float]
    machine: tuple[float, float]


class CpuMeter:
    """CPU of named process trees between `start()` and `stop()`."""

    def __init__(self, pids: dict[str, int]) -> None:
        self.pids = pids
        self._start: dict[str, Sample] = {}

    def _sample(self, pid: int) -> Sample:
        return Sample(time.monotonic(), {p: cpu_seconds(p) for p in tree(pid)}, machine_busy())

    def start(self) -> None:
        self._start = {name: self._sample(pid) for name, pid in self.pids.items()}

    def stop(self) -> dict[str, float]:
        """Percent of one core per name, plus "machine" (all cores, percent of one core)."""
        out: dict[str, float] = {}
        end_machine = machine_busy()
        for name, pid in self.pids.items():
            a, b = self._start[name], self._sample(pid)
            used = sum(b.cpu.get(p, 0.0) - a.cpu.get(p, 0.0) for p in b.cpu if p in a.cpu)
            # Children born in the window count from zero.
            used += sum(v for p, v in b.cpu.items() if p not in a.cpu)
            out[name] = 100.0 * used / max(b.at - a.at, 1e-9)
        first = next(iter(self._start.values()))
        busy = end_machine[0] - first.machine[0]
        total = end_machine[1] - first.machine[1]
        out["machine"] = 100.0 * (os.cpu_count() or 1) * busy / max(total, 1e-9)
        return out
