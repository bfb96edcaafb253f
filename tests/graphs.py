"""A directed graph's cycle, for the tests that keep the arrows one way (test_layering's
imports, test_call_graph's calls)."""

from __future__ import annotations

from collections.abc import Iterable, Mapping


def cycle_in(graph: Mapping[str, Iterable[str]]) -> list[str] | None:
    """A cycle of the graph (its nodes in order, the first repeated at the end), or None; a
    node that points nowhere needs no entry."""
    done: set[str] = set()
    for start in graph:
        path, stack = [start], [iter(sorted(graph[start]))]
        while stack:
            nxt = next(stack[-1], None)
            if nxt is None:
                done.add(path.pop())
                stack.pop()
            elif nxt in path:
                return [*path[path.index(nxt) :], nxt]
            elif nxt not in done:
                path.append(nxt)
                stack.append(iter(sorted(graph.get(nxt, ()))))
    return None
