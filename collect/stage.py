"""The collect stage: explore in MuJoCo and log every rollout as an episode under ``data/``.

Each scene of ``collect.scenes`` is written to ``data/<scene>`` by its registered experiment
(:data:`mindseye.collect.exploration.EXPLORATIONS`). The work is cut into tasks, one per simulated
infant or robot; each task is run by a worker process, which builds its own scene and writes its own
shards (``infant-003-0000.mcap``, ...). Every task's :class:`numpy.random.Generator` is spawned from
the configured seed, so the data do not depend on the number of workers.

A dataset is written to ``data/<scene>.partial`` and moved to ``data/<scene>`` when complete, so an
existing dataset is replaced only by a finished one. A collection holds ``data/<scene>.lock`` while
it writes (:class:`mindseye.runtime.folder_lock.FolderLock`), and its workers die with it.

**Resume.** A task that finishes writes ``<producer>-<i>.done.json`` (its side-table rows) beside
its shards. A collection started again with the same resolved configuration as the partial folder's
``config.yaml`` keeps every finished task's shards untouched and runs only the others: an unfinished
task's shards (closed or not) are removed and it is collected again from its start. Every random
stream is keyed by the task's seed, so it writes exactly the episodes it would have written: the
episodes of the shard that was being written are re-collected, byte for byte, not recovered from the
truncated file. With another configuration the partial folder is removed and the collection starts
over. If the run is interrupted, the shards already closed stay in the partial folder with an index
of their episodes.
"""

from __future__ import annotations

import functools
import json
import logging
import shutil
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from mindseye.collect.exploration import EXPLORATIONS
from mindseye.config.collect import CollectConfig
from mindseye.config.params import ConfigError
from mindseye.config.pipeline import LoadedConfig, parse_resolved
from mindseye.dataset.format import CONFIG_PATH, PRODUCERS, ROWS_SUFFIX
from mindseye.dataset.tables import atomic_write, gather_rows, write_config, write_index, write_info, write_table
from mindseye.runtime.executor import ExecutorConfig, episode_counter, run_tasks
from mindseye.runtime.folder_lock import FolderLock

__all__ = ["collect"]

log = logging.getLogger("mindseye")

Rows = dict[str, list[dict[str, Any]]]  # side table -> rows
DONE_SUFFIX = ".done.json"  # a finished task's marker, holding its side-table rows


def _stem(scene: str, index: int) -> str:
    return f"{PRODUCERS[scene]}-{index:03d}"


def _task(cfg: CollectConfig, scene: str, folder: Path, tick, item: Any) -> None:
    """One task, then its marker: written last and atomically, so a marker means every shard of the
    task is closed and its rows file is complete."""
    rows = EXPLORATIONS[scene].run(cfg, item, folder, tick)
    text = json.dumps(rows, default=lambda v: v.item() if hasattr(v, "item") else float(v))  # numpy scalars
    atomic_write(folder / f"{_stem(scene, item.index)}{DONE_SUFFIX}", lambda p: p.write_text(text))


def _done(folder: Path) -> dict[str, Rows]:
    """The finished tasks' side rows, by file stem."""
    return {p.name[: -len(DONE_SUFFIX)]: json.loads(p.read_text()) for p in sorted(folder.glob(f"*{DONE_SUFFIX}"))}


def _same_collection(old: str, new: str) -> bool:
    """Whether two resolved configurations collect the same data: the seed and the collect section,
    whatever the number of workers (the data do not depend on it) and the later stages' sections."""
    try:
        a, b = parse_resolved(old), parse_resolved(new)
    except ConfigError:
        return False
    return a.seed == b.seed and replace(a.collect, workers=1) == replace(b.collect, workers=1)


def _prepare(partial: Path, scene: str, items: Sequence, resolved_config: str) -> list[Any]:
    """Keep a partial folder of the same collection (returns the tasks still to run) or start a new one."""
    config = partial / CONFIG_PATH
    if partial.exists() and config.is_file() and _same_collection(config.read_text(), resolved_config):
        done = _done(partial)
        todo = [item for item in items if _stem(scene, item.index) not in done]
        for item in todo:  # an unfinished task starts again: its shards and rows go
            for path in partial.glob(f"{_stem(scene, item.index)}-*"):
                path.unlink()
            (partial / f"{_stem(scene, item.index)}{ROWS_SUFFIX}").unlink(missing_ok=True)
        log.info("collect %s: resuming %s: %d of %d tasks done", scene, partial, len(items) - len(todo), len(items))
        return todo
    if partial.exists():
        log.warning("collect %s: removing the unfinished collection of another configuration left in %s", scene, partial)
        shutil.rmtree(partial)
    partial.mkdir(parents=True)
    return list(items)


def _side_order(row: dict[str, Any]) -> tuple:
    return tuple(row.get(k, 0) for k in ("infant", "individual", "neuron"))


def _collect_scene(
    cfg: CollectConfig, scene: str, seed: int, data_dir: Path, resolved_config: str, executor: ExecutorConfig
) -> Path:
    final = Path(data_dir) / scene
    with FolderLock(final.with_name(final.name + ".lock"), str(final)):
        return _collect_locked(cfg, scene, seed, final, resolved_config, executor)


def _collect_locked(
    cfg: CollectConfig, scene: str, seed: int, final: Path, resolved_config: str, executor: ExecutorConfig
) -> Path:
    exp = EXPLORATIONS[scene]
    partial = final.with_name(final.name + ".partial")
    items = exp.plan(cfg, seed)
    todo = _prepare(partial, scene, items, resolved_config)
    write_info(partial, scene, cfg.image_format, exp.side_tables, **dict(exp.info or {}))
    write_config(partial, resolved_config)
    log.info("collect %s: %d %s on %d workers -> %s", scene, len(todo), exp.individuals, cfg.workers, final)
    try:
        # Every task runs to its end even if another fails; then the first failure is raised.
        with episode_counter(f"collect {scene} episodes", cfg.workers, executor) as counter:
            task = functools.partial(_task, cfg, scene, partial, counter.tick)
            run_tasks(task, todo, cfg.workers, f"collect {scene} {exp.individuals}", executor)
    finally:
        # Whatever happened, every shard that was closed gets into the index, which is written last.
        side: Rows = {}
        for rows_of_task in _done(partial).values():
            for name, table in rows_of_task.items():
                side.setdefault(name, []).extend(table)
        for name in exp.side_tables:
            write_table(partial, name, sorted(side.get(name, []), key=_side_order))
        rows = gather_rows(partial)
        if exp.annotate is not None:
            exp.annotate(rows, side)
        write_index(partial, rows, scene)
    # Complete: the per-task row files and markers the index was gathered from go.
    for path in [*partial.glob(f"*{ROWS_SUFFIX}"), *partial.glob(f"*{DONE_SUFFIX}")]:
        path.unlink()
    # Swap in the finished dataset; until the last rename, the old one is still there (as .old).
    old = final.with_name(final.name + ".old")
    if old.exists():
        shutil.rmtree(old)
    if final.exists():
        final.rename(old)
    partial.rename(final)
    if old.exists():
        shutil.rmtree(old)
    failed = sum(bool(r["failed"]) for r in rows)
    log.info("collect %s: wrote %d episodes (%d failed) to %s", scene, len(rows), failed, final)
    return final


def collect(loaded: LoadedConfig, *, strict: bool = False) -> list[Path]:
    """Run the collect stage for every configured scene of ``loaded``
    (:func:`~mindseye.config.pipeline.load_pipeline`); returns the dataset folders.

    The three stages share this signature. Collect has no damaged input to go on past: a task that
    fails stops it (the finished individuals are kept in the partial folder and resumed), so
    ``strict`` changes nothing here.
    """
    del strict  # the stages' common signature
    cfg = loaded.config
    return [
        _collect_scene(cfg.collect, scene, cfg.seed, loaded.data_dir, loaded.to_yaml(), cfg.executor)
        for scene in cfg.collect.scenes
    ]
