"""The benchmarks' peak memory is the process's own."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

from mindseye.runtime.peak_memory import peak_rss_mib

_CHILD = """
import numpy as np
from mindseye.runtime.peak_memory import peak_rss_mib
before = peak_rss_mib()
block = np.ones(256 * 1024 * 1024 // 8)  # 256 MiB, every page written
print(before, peak_rss_mib(), block[-1])
"""


def test_a_fresh_process_starts_small_and_grows_by_what_it_touches():
    ballast = np.ones(384 * 1024 * 1024 // 8)  # this process is large; its child must not inherit that
    assert peak_rss_mib() > 384
    before, after, last = map(
        float, subprocess.run([sys.executable, "-c", _CHILD], capture_output=True, text=True, check=True).stdout.split()
    )
    assert last == 1.0 and ballast[-1] == 1.0
    assert before < 300  # the interpreter and numpy, not this process's 384 MiB
    assert after - before > 200
