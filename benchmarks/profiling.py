"""Profilers for one benchmark step: py-spy (sampling, every thread) or cProfile (main thread).

py-spy attaches to the running server for the measured window (`--nonblocking`, so it never
pauses the process) and samples every thread, the batch workers' onnxruntime calls included;
its collapsed stacks (profile.raw.txt) also feed flamegraph tools. cProfile runs the server
under `python -m cProfile` and sees only the event-loop thread, with exact call counts.
"""

from __future__ import annotations

import io
import re
import shutil
import subprocess
import sys
from collections import Counter
from pathlib import Path
from typing import Any

RATE_HZ = 100
_LINE = re.compile(r"^(?P<stack>.*) (?P<count>\d+)$")
_FRAME = re.compile(r"^(?P<func>.*) \((?P<file>[^()]*?)(?::\d+)?\)$")


class Profiler:
    def __init__(self, out: Path) -> None:
        self.out = out

    def server_prefix(self) -> list[str]:
        """Command that runs `-m ionet.cli serve ...` for the profiled server."""
        return [sys.executable]

    def start(self, server: Any, seconds: float) -> None:
        """Called when the measured window opens."""

    def wait(self) -> None:
        """Called when it closes."""

    def summary(self) -> str:
        """Human-readable findings, after the server has exited."""
        raise NotImplementedError


def _frame_name(frame: str) -> str:
    m = _FRAME.match(frame.strip())
    if not m:
        return frame.strip()
    path = m.group("file")
    short = "/".join(Path(path).parts[-2:]) if path else ""
    return f"{m.group('func')} ({short})"


# Where a sample's time goes: the innermost frame of a known part of the stack decides.
COMPONENTS = (
    ("onnxruntime", "model run (onnxruntime)"),
    ("ionet/core/", "ionet.core: resample, windows, classifier features, integrate"),
    ("ionet/api/", "ionet.api: sessions, batching, outbox, protocol"),
    ("prometheus_client", "metrics (prometheus_client)"),
    ("websockets/", "WebSocket framing (websockets)"),
    ("uvicorn/", "HTTP/WebSocket server (uvicorn)"),
    ("starlette/", "ASGI framework (starlette, fastapi)"),
    ("fastapi/", "ASGI framework (starlette, fastapi)"),
    ("asyncio/", "event loop and sockets (asyncio)"),
    ("selectors.py", "event loop and sockets (asyncio)"),
    ("json/", "JSON"),
)


# Leaves that are a thread waiting, not working: py-spy's --nonblocking idle detection lets
# some through (an epoll wait, a worker waiting for its next batch).
IDLE_LEAVES = ("EpollSelector.select ", "Condition.wait ", "Event.wait ", "Thread.join ")


def component(frames: list[str]) -> str:
    for frame in reversed(frames):
        for needle, name in COMPONENTS:
            if needle in frame:
                return name
    return "other"


def summarize_collapsed(text: str, seconds: float, top: int = 20) -> str:
    """Per-thread CPU and the hottest functions of py-spy `--format raw --threads` output."""
    threads: Counter[str] = Counter()
    self_time: Counter[str] = Counter()
    inclusive: Counter[str] = Counter()
    parts: Counter[tuple[str, str]] = Counter()
    total = 0
    for line in text.splitlines():
        m = _LINE.match(line)
        if not m:
            continue
        count = int(m.group("count"))
        head, *frames = m.group("stack").split(";")
        if frames and frames[-1].startswith(IDLE_LEAVES):
            continue
        thread = head.split(":", 1)[1].strip() if ":" in head else head
        thread = re.sub(r"\d+$", "N", thread)  # pool threads: one row per pool
        threads[thread] += count
        total += count
        parts[(thread, component(frames))] += count
        names = [_frame_name(f) for f in frames]
        if names:
            self_time[names[-1]] += count
        for name in set(names):
            inclusive[name] += count
    if not total:
        return "no samples (is py-spy allowed to ptrace the server?)\n"
    expected = RATE_HZ * seconds
    # py-spy counts a thread whenever it is not idle, runnable-but-waiting-for-a-core
    # included: "threads active" can exceed the CPU the process got on a busy machine.
    out = [
        f"{total} samples at {RATE_HZ} Hz over {seconds:.0f} s "
        f"(= {total / expected:.2f} threads active on average)",
        "",
        "| thread | threads active | share |",
        "|---|---:|---:|",
    ]
    for name, c in threads.most_common():
        out.append(f"| {name} | {c / expected:.2f} | {100 * c / total:.1f} % |")
    out += ["", "| thread | component | share |", "|---|---|---:|"]
    for (thread, part), c in parts.most_common():
        if c / total >= 0.005:
            out.append(f"| {thread} | {part} | {100 * c / total:.1f} % |")
    for title, counter in (("self", self_time), ("inclusive", inclusive)):
        out += ["", f"| top {top} by {title} time | share |", "|---|---:|"]
        for name, c in counter.most_common(top):
            out.append(f"| `{name}` | {100 * c / total:.1f} % |")
    return "\n".join(out) + "\n"


class PySpy(Profiler):
    extra: tuple[str, ...] = ()

    def __init__(self, out: Path) -> None:
        super().__init__(out)
        exe = shutil.which("py-spy") or str(Path(sys.executable).with_name("py-spy"))
        if not Path(exe).exists():
            raise SystemExit("py-spy is not installed: .venv/bin/pip install py-spy")
        self.exe = exe
        self.raw = out / "profile.raw.txt"
        self.proc: subprocess.Popen[bytes] | None = None
        self.seconds = 0.0

    def start(self, server: Any, seconds: float) -> None:
        self.seconds = seconds
        self.proc = subprocess.Popen(
            [
                self.exe,
                "record",
                "--pid",
                str(server.pid),
                "--duration",
                f"{seconds:.0f}",
                "--rate",
                str(RATE_HZ),
                "--format",
                "raw",
                "--threads",
                "--nonblocking",
                "--output",
                str(self.raw),
                *self.extra,
            ],
            stdout=subprocess.DEVNULL,
            stderr=(self.out / "py-spy.log").open("wb"),
        )

    def wait(self) -> None:
        if self.proc is not None:
            self.proc.wait(timeout=self.seconds + 30)

    def summary(self) -> str:
        text = self.raw.read_text() if self.raw.exists() else ""
        return summarize_collapsed(text, self.seconds)


class PySpyGil(PySpy):
    """Only samples of the thread holding the GIL: "threads active" is then the share of
    wall time the GIL was held (near 1.0: the process is bound by Python, not by cores)."""

    extra = ("--gil",)

    def summary(self) -> str:
        return "GIL holders only (py-spy --gil)\n\n" + super().summary()


class CProfile(Profiler):
    def __init__(self, out: Path) -> None:
        super().__init__(out)
        self.stats = out / "server.pstats"

    def server_prefix(self) -> list[str]:
        return [sys.executable, "-m", "cProfile", "-o", str(self.stats)]

    def summary(self) -> str:
        import pstats

        if not self.stats.exists():
            return "cProfile wrote no statistics (did the server exit cleanly on SIGINT?)\n"
        buf = io.StringIO()
        st = pstats.Stats(str(self.stats), stream=buf)
        st.strip_dirs().sort_stats("tottime").print_stats(25)
        st.sort_stats("cumulative").print_stats(25)
        return buf.getvalue()


PROFILERS: dict[str, type[Profiler]] = {
    "py-spy": PySpy,
    "py-spy-gil": PySpyGil,
    "cprofile": CProfile,
}
