"""The search for the largest N that passes: a ladder of steps up to the first failure, then
bisection between the last pass and that failure."""

from __future__ import annotations

from collections.abc import Callable

from benchmarks.step import Step


def search(run: Callable[[int], Step], start: int, max_n: int, step: int) -> list[Step]:
    """Ladder up until a step fails, then bisect to `step` devices."""
    done: dict[int, Step] = {}

    def at(n: int) -> Step:
        if n not in done:
            done[n] = run(n)
        return done[n]

    ladder = [start]
    while ladder[-1] < max_n:
        nxt = ladder[-1] * 2 if ladder[-1] < 100 else ladder[-1] + 50
        ladder.append(min(nxt, max_n))
    good, bad = 0, None
    for n in ladder:
        if at(n).passed:
            good = n
        else:
            bad = n
            break
    while bad is not None and bad - good > step:
        mid = (good + bad) // 2
        mid -= mid % step if mid - mid % step > good else 0
        if at(mid).passed:
            good = mid
        else:
            bad = mid
    return [done[n] for n in sorted(done)]
