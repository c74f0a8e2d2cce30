"""Progress reporting: a tqdm bar on a terminal, plain log lines otherwise (CI, pipes, files)."""

from __future__ import annotations

import logging
import multiprocessing
import sys
import threading
from collections.abc import Iterable, Iterator
from typing import Any, TypeVar

from tqdm import tqdm

__all__ = ["EpisodeCounter", "progress"]

T = TypeVar("T")
log = logging.getLogger("mindseye")


def _bars() -> bool:
    """Progress bars on a terminal, unless the command is quiet (``-q``: mindseye's log from WARNING on)."""
    return sys.stderr.isatty() and log.isEnabledFor(logging.INFO)


def progress(items: Iterable[T], total: int, desc: str) -> Iterator[T]:
    """Yield ``items``, showing progress on stderr."""
    if _bars():
        yield from tqdm(items, total=total, desc=desc, unit="task", dynamic_ncols=True)
        return
    for i, item in enumerate(items, 1):
        yield item
        log.info("%s: %d/%d done", desc, i, total)


class EpisodeCounter:
    """Counts the episodes that worker processes finish, and shows the count as it grows.

    Use as a context manager; hand :attr:`tick` (picklable) to the tasks, which call ``tick()``
    after each episode. On a terminal a bar counts up; otherwise a line is logged every ``every``.
    """

    def __init__(self, desc: str, every: int = 200) -> None:
        self.desc, self.every = desc, every
        self._manager: Any = None
        self.tick: Any = None

    def __enter__(self) -> EpisodeCounter:
        from multiprocessing.managers import SyncManager

        from mindseye.runtime.parent_death import die_with_parent

        # the manager's server process ends with this one, like the stages' workers
        self._manager = SyncManager(ctx=multiprocessing.get_context("spawn"))
        self._manager.start(die_with_parent)
        queue = self._manager.Queue()
        self.tick = Tick(queue)
        self._thread = threading.Thread(target=self._show, args=(queue,), daemon=True)
        self._thread.start()
        return self

    def _show(self, queue: Any) -> None:
        bar = tqdm(desc=self.desc, unit="episode", dynamic_ncols=True) if _bars() else None
        count = 0
        while queue.get() is not None:
            count += 1
            if bar is not None:
                bar.update()
            elif count % self.every == 0:
                log.info("%s: %d episodes", self.desc, count)
        if bar is not None:
            bar.close()

    def __exit__(self, *exc: object) -> None:
        self.tick.queue.put(None)
        self._thread.join(timeout=5)
        self._manager.shutdown()


class Tick:
    """Picklable callable putting one tick on a manager queue."""

    def __init__(self, queue: Any) -> None:
        self.queue = queue

    def __call__(self) -> None:
        self.queue.put(1)
