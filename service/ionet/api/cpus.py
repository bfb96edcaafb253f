"""How many CPUs this process may use: what the default admission capacity is counted in.

A container's `cpus:` or a pod's CPU limit is a cgroup quota, which the CPU affinity does not
show: a 2-CPU container on a 16-core host sees 16 CPUs, and would admit eight times the
streams it can serve. So the quota, where one is set, caps the affinity.
"""

from __future__ import annotations

import os
from pathlib import Path

CGROUP = Path("/sys/fs/cgroup")


def _quota(cgroup: Path) -> float | None:
    """CPUs of the cgroup's quota (v2 `cpu.max`, else v1 `cfs_quota_us`), None if unlimited
    or unreadable."""
    try:
        if (cgroup / "cpu.max").is_file():
            quota, period = (cgroup / "cpu.max").read_text().split()
            return None if quota == "max" else int(quota) / int(period)
        v1 = cgroup / "cpu"
        q = int((v1 / "cpu.cfs_quota_us").read_text())
        per = int((v1 / "cpu.cfs_period_us").read_text())
    except (OSError, ValueError, ZeroDivisionError):
        return None
    return None if q <= 0 or per <= 0 else q / per


def usable_cpus(cgroup: Path = CGROUP) -> float:
    """The CPUs this process may run on, capped by its cgroup's CPU quota (may be fractional)."""
    cpus = float(len(os.sched_getaffinity(0)))
    quota = _quota(cgroup)
    return cpus if quota is None else min(cpus, quota)
