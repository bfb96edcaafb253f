"""Usable CPUs: the affinity, capped by a cgroup CPU quota (v2 and v1 layouts)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from ionet.api.cpus import usable_cpus

AFFINITY = float(len(os.sched_getaffinity(0)))


def _v2(root: Path, text: str) -> Path:
    root.mkdir(exist_ok=True)
    (root / "cpu.max").write_text(text)
    return root


def _v1(root: Path, quota: str, period: str = "100000") -> Path:
    (root / "cpu").mkdir(parents=True, exist_ok=True)
    (root / "cpu" / "cpu.cfs_quota_us").write_text(quota)
    (root / "cpu" / "cpu.cfs_period_us").write_text(period)
    return root


def test_without_a_quota_the_affinity_counts(tmp_path: Path) -> None:
    assert usable_cpus(tmp_path) == AFFINITY  # no cgroup files at all
    assert usable_cpus(_v2(tmp_path / "v2", "max 100000\n")) == AFFINITY
    assert usable_cpus(_v1(tmp_path / "v1", "-1")) == AFFINITY


@pytest.mark.parametrize("layout", ["v2", "v1"])
def test_a_quota_caps_the_affinity(tmp_path: Path, layout: str) -> None:
    def root(quota: int) -> Path:
        where = tmp_path / f"{layout}-{quota}"
        if layout == "v2":
            return _v2(where, f"{quota} 100000\n")
        return _v1(where, f"{quota}\n")

    assert usable_cpus(root(50000)) == min(AFFINITY, 0.5)
    assert usable_cpus(root(100000 * 64)) == AFFINITY  # a quota above the host's CPUs


def test_an_unreadable_quota_is_no_quota(tmp_path: Path) -> None:
    assert usable_cpus(_v2(tmp_path / "a", "garbage\n")) == AFFINITY
    assert usable_cpus(_v2(tmp_path / "b", "100000 0\n")) == AFFINITY
    assert usable_cpus(_v1(tmp_path / "c", "x")) == AFFINITY
