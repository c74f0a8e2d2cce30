"""An exclusive lock on the folder a stage writes, for a ``with`` block.

:class:`FolderLock` is an exclusive ``flock`` on a lock file beside the folder, holding the owner's
process id. The kernel releases it when its holder dies, so a stale lock (a dead process) is taken
over; a live one is refused with one line naming its process.
"""

from __future__ import annotations

import fcntl
import logging
import os
from pathlib import Path
from types import TracebackType

from mindseye.errors import DatasetError

__all__ = ["FolderLock"]

log = logging.getLogger("mindseye")


class FolderLock:
    """An exclusive lock on ``path`` (a ``<folder>.lock`` file), for a ``with`` block."""

    def __init__(self, path: Path, what: str) -> None:
        self.path, self.what = Path(path), what
        self._fd: int | None = None

    def __enter__(self) -> FolderLock:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise DatasetError(f"{self.what}: another mindseye process (pid {holder}) is writing it") from None
        previous = os.pread(fd, 64, 0).decode(errors="replace").strip()
        if previous:
            log.warning("%s: taking over the lock of process %s, which is gone", self.what, previous)
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd = fd
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        if self._fd is not None:
            os.ftruncate(self._fd, 0)  # an empty lock file: released cleanly
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None
        # The file stays: unlinking it would let a waiting process lock the old inode while another
        # creates a new one.
