"""Worker processes that end with their parent: every worker pool's initializer.

On Linux the kernel sends the worker SIGKILL when the process that started it dies
(``prctl(PR_SET_PDEATHSIG)``); as a second line, a daemon thread checks once a second that the
parent is still the one it started with. A killed ``mindseye collect`` so leaves no orphaned worker
writing into its folder.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import sys
import threading
import time

__all__ = ["die_with_parent"]

_PR_SET_PDEATHSIG = 1


def _watch(parent: int, period: float) -> None:
    while True:
        time.sleep(period)
        if os.getppid() != parent:
            os._exit(1)  # the parent is gone: stop at once, without flushing anything half written


def die_with_parent(period: float = 1.0) -> None:
    """Make this (worker) process end when its parent does."""
    parent = os.getppid()
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != parent:  # the parent died before the request took effect
        os._exit(1)
    threading.Thread(target=_watch, args=(parent, period), daemon=True, name="mindseye-parent-watch").start()
