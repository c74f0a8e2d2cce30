"""Crash safety for real: a collection killed with SIGKILL, its workers gone with it, started again.

The killed run's finished task keeps its shards untouched, the rest is collected again, and the
result is the dataset an uninterrupted run writes, byte for byte, with an index that matches the
files one to one.
"""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from support import REPO

from mindseye.dataset.reader import Dataset
from mindseye.errors import DatasetError
from mindseye.runtime.folder_lock import FolderLock

pytestmark = pytest.mark.slow

SETS = [
    "collect.scenes=[icub_tool]",
    "collect.workers=2",
    "collect.icub_tool.image_width=80",
    "collect.icub_tool.image_height=60",
    "collect.infants.explored=3",
    "collect.infants.n_events=[2]",
    "collect.exploration.babbling_rollouts=40",
    "collect.exploration.experience_repeats=1",
    "collect.pibb.max_updates=2",
    "collect.pibb.n_samples=4",
    "collect.exploration.experience_depth=1",
    "collect.shard_episodes=20",
]


def _command(root: Path, *extra: str) -> list[str]:
    cmd = [sys.executable, "-m", "mindseye", "collect", "--config", str(REPO / "pipeline.yaml"), "--set", f"data_dir={root}"]
    for s in (*SETS, *extra):
        cmd += ["--set", s]
    return cmd


def _children(pid: int) -> set[int]:
    out: set[int] = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out |= {int(c) for c in (task / "children").read_text().split()}
        except OSError:
            pass
    return out


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


def _digests(root: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(root.glob("*.mcap"))}


def test_a_killed_collection_resumes_to_the_dataset_an_uninterrupted_one_writes(tmp_path):
    killed = tmp_path / "killed"
    proc = subprocess.Popen(_command(killed), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    partial = killed / "icub_tool.partial"
    deadline = time.monotonic() + 240
    workers: set[int] = set()
    # kill once a task has finished and another is writing a shard
    while time.monotonic() < deadline and not (list(partial.glob("*.done.json")) and list(partial.glob("*.mcap.tmp"))):
        workers |= _children(proc.pid)
        assert proc.poll() is None, proc.stderr.read().decode()
        time.sleep(0.2)
    done = [p.name for p in partial.glob("*.done.json")]
    assert done and list(partial.glob("*.mcap.tmp")), "no task finished while another was writing a shard, in time"
    assert len(done) < 3, "the collection finished before it could be killed"
    workers |= _children(proc.pid)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    # the workers notice and die (the kernel's parent-death signal), so none writes on
    time.sleep(3)
    alive = {w: Path(f"/proc/{w}/cmdline").read_bytes().replace(b"\0", b" ")[:120] for w in workers if _alive(w)}
    assert workers and not alive
    finished = {p.name: p.stat().st_mtime_ns for p in partial.glob(f"{done[0].split('.')[0]}-*.mcap")}
    assert finished

    again = subprocess.run(_command(killed), capture_output=True, text=True)
    assert again.returncode == 0, again.stderr
    assert "resuming" in again.stderr
    final = killed / "icub_tool"
    assert {p.name: p.stat().st_mtime_ns for p in final.glob(f"{done[0].split('.')[0]}-*.mcap")} == finished
    ds = Dataset(final)
    assert sorted({r["file"] for r in ds.rows}) == sorted(p.name for p in final.glob("*.mcap"))
    assert not list(final.glob("*.tmp")) and not list(final.glob("*.done.json"))

    clean = tmp_path / "clean"
    assert subprocess.run(_command(clean, "collect.workers=1"), capture_output=True).returncode == 0
    assert _digests(final) == _digests(clean / "icub_tool")
    for table in ("index.parquet", "skills.parquet", "infants.parquet"):
        assert (final / table).read_bytes() == (clean / "icub_tool" / table).read_bytes(), table


def test_a_second_collection_into_a_locked_folder_is_refused(tmp_path):
    lock = tmp_path / "icub_tool.lock"
    with FolderLock(lock, str(tmp_path / "icub_tool")):
        out = subprocess.run(_command(tmp_path), capture_output=True, text=True)
    assert out.returncode == 1
    assert (
        out.stderr.strip().splitlines()[-1]
        == f"mindseye: {tmp_path / 'icub_tool'}: another mindseye process (pid {os.getpid()}) is writing it"
    )


def test_a_stale_lock_is_taken_over(tmp_path):
    lock = tmp_path / "x.lock"
    lock.write_text("999999\n")  # a process that is gone holds no flock
    with FolderLock(lock, "x"):
        assert lock.read_text() == f"{os.getpid()}\n"
        with pytest.raises(DatasetError, match=f"pid {os.getpid()}"):
            with FolderLock(lock, "x"):
                pass
