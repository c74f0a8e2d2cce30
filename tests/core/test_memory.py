"""The benchmarks' peak memory is the process's own."""

from __future__ import annotations

import numpy as np

from mindseye.memory import peak_rss_mib


def test_peak_memory_grows_by_what_is_touched():
    before = peak_rss_mib()
    block = np.ones(256 * 1024 * 1024 // 8)  # 256 MiB, every page written
    after = peak_rss_mib()
    assert block[-1] == 1.0
    assert after - before > 200
