"""The collect stage: explore in MuJoCo and log every rollout as an episode under ``data/``.

Each scene of ``collect.scenes`` is written to ``data/<scene>`` by its registered experiment
(:data:`mindseye.collect.experiments.EXPERIMENTS`). The work is cut into tasks, one per simulated
infant or robot; each task is run by a worker process, which builds its own scene and writes its own
shards (``infant-003-0000.mcap``, ...). Every task's :class:`numpy.random.Generator` is spawned from
the configured seed, so the data do not depend on the number of workers.

A dataset is written to ``data/<scene>.partial`` and moved to ``data/<scene>`` when complete, so an
existing dataset is replaced only by a finished one. If the run is interrupted, the shards already
closed stay in the partial folder with an index of their episodes.
"""

from __future__ import annotations

import logging
import multiprocessing
import shutil
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from mindseye.collect.experiments import EXPERIMENTS, Experiment
from mindseye.config.collect import CollectConfig
from mindseye.dataset.format import ROWS_SUFFIX
from mindseye.dataset.writer import gather_rows, write_config, write_index, write_info, write_table
from mindseye.progress import EpisodeCounter, progress

__all__ = ["collect"]

log = logging.getLogger("mindseye")

Rows = dict[str, list[dict[str, Any]]]  # side table -> rows


def _run(cfg: CollectConfig, exp: Experiment, items: Sequence, folder: Path, desc: str, side: Rows, tick) -> None:
    """Run every task; the side rows they return are added to ``side`` as they finish. If tasks fail,
    the others still finish and the first error is raised at the end."""

    def keep(rows: Rows) -> None:
        for name, table in rows.items():
            side.setdefault(name, []).extend(table)

    if cfg.workers == 1 or len(items) == 1:
        for rows in progress((exp.run(cfg, item, folder, tick) for item in items), len(items), desc):
            keep(rows)
        return
    # spawn, not fork: each worker makes its own EGL context, which must not be inherited.
    ctx = multiprocessing.get_context("spawn")
    error: BaseException | None = None
    with ProcessPoolExecutor(max_workers=cfg.workers, mp_context=ctx) as pool:
        futures = [pool.submit(exp.run, cfg, item, folder, tick) for item in items]
        for f in progress(as_completed(futures), len(futures), desc):
            try:
                keep(f.result())
            except Exception as exc:
                error = error or exc
    if error is not None:
        raise error


def _side_order(row: dict[str, Any]) -> tuple:
    return tuple(row.get(k, 0) for k in ("infant", "individual", "neuron"))


def _collect_scene(cfg: CollectConfig, scene: str, seed: int, data_dir: Path, resolved_config: str) -> Path:
    exp = EXPERIMENTS[scene]
    final = Path(data_dir) / scene
    partial = final.with_name(final.name + ".partial")
    if partial.exists():
        log.warning("collect %s: removing the unfinished collection left in %s", scene, partial)
        shutil.rmtree(partial)
    partial.mkdir(parents=True)
    write_info(partial, scene, cfg.image_format, exp.side_tables)
    write_config(partial, resolved_config)
    items = exp.plan(cfg, seed)
    log.info("collect %s: %d %s on %d workers -> %s", scene, len(items), exp.individuals, cfg.workers, final)
    side: Rows = {}
    try:
        with EpisodeCounter(f"collect {scene} episodes") as counter:
            _run(cfg, exp, items, partial, f"collect {scene} {exp.individuals}", side, counter.tick)
    finally:
        # Whatever happened, every shard that was closed gets into the index, which is written last;
        # the per-task row files it is gathered from go once it is written.
        for name in exp.side_tables:
            write_table(partial, name, sorted(side.get(name, []), key=_side_order))
        rows = gather_rows(partial)
        if exp.annotate is not None:
            exp.annotate(rows, side)
        write_index(partial, rows, scene)
        for path in partial.glob(f"*{ROWS_SUFFIX}"):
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


def collect(cfg: CollectConfig, *, seed: int, data_dir: Path, resolved_config: str) -> list[Path]:
    """Run the collect stage for every configured scene; returns the dataset folders."""
    return [_collect_scene(cfg, scene, seed, data_dir, resolved_config) for scene in cfg.scenes]
