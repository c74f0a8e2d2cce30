"""Progress reporting: a tqdm bar on a terminal, plain log lines otherwise (CI, pipes, files)."""

from __future__ import annotations

import logging
import sys
from collections.abc import Iterable, Iterator
from typing import TypeVar

from tqdm import tqdm

__all__ = ["progress"]

T = TypeVar("T")
log = logging.getLogger("mindseye")


def progress(items: Iterable[T], total: int, desc: str) -> Iterator[T]:
    """Yield ``items``, showing progress on stderr."""
    if sys.stderr.isatty():
        yield from tqdm(items, total=total, desc=desc, unit="task", dynamic_ncols=True)
        return
    for i, item in enumerate(items, 1):
        yield item
        log.info("%s: %d/%d done", desc, i, total)
