"""Peak resident memory of this process, for the benchmarks.

``resource.getrusage(RUSAGE_SELF).ru_maxrss`` is not it for a spawned worker: Linux carries the high
water mark of the forked copy of the parent across ``execve``, so a fresh worker reports at least its
parent's size. ``VmHWM`` in ``/proc/self/status`` belongs to the process's own address space.
"""

from __future__ import annotations

import resource
from pathlib import Path

__all__ = ["peak_rss_mib"]


def peak_rss_mib() -> float:
    """The peak resident set size of this process's address space, MiB."""
    status = Path("/proc/self/status")
    if status.is_file():
        for line in status.read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024  # kB
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # elsewhere: kB on Linux, bytes on macOS
