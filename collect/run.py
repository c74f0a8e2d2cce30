"""The collect stage: explore in MuJoCo and log every rollout as an episode under ``data/``.

Each scene of ``collect.scenes`` is written to ``data/<scene>``. The work is cut into tasks, one per
simulated infant (``icub_tool``) or robot (``fetch_sort``); each task is run by a worker process,
which builds its own scene and writes its own shards (``infant-003-0000.mcap``, ...). Every task's
:class:`numpy.random.Generator` is spawned from the configured seed, so the data do not depend on
the number of workers.

A dataset is written to ``data/<scene>.partial`` and moved to ``data/<scene>`` when complete, so an
existing dataset is replaced only by a finished one. If the run is interrupted, the shards already
closed stay in the partial folder with an index of their episodes.
"""

from __future__ import annotations

import logging
import multiprocessing
import shutil
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np

from collect.config import CollectConfig
from collect.dataset import ROWS_SUFFIX, RotatingShardWriter, gather_rows, write_config, write_index, write_table
from collect.progress import EpisodeCounter, progress
from collect.skills import Infant, infant_events

__all__ = ["EPISODES_PER_TASK", "collect", "plan_infants", "plan_robots"]

log = logging.getLogger("mindseye")

EPISODES_PER_TASK = 100_000  # task i's episode ids start at i * EPISODES_PER_TASK

Rows = list[dict[str, Any]]


def plan_infants(cfg: CollectConfig, seed: int) -> list[Infant]:
    """The infants of the run, each with its detectable events and its own seed sequence."""
    seeds = np.random.SeedSequence(seed).spawn(len(cfg.infants.n_events))
    infants = []
    for i, (n, s) in enumerate(zip(cfg.infants.n_events, seeds)):
        events_seed, explore_seed = s.spawn(2)
        infants.append(Infant(i, infant_events(n, np.random.default_rng(events_seed)), explore_seed))
    return infants


def plan_robots(cfg: CollectConfig, seed: int):
    from collect.sorting import Robot

    # A different stream from the infants' (entropy (seed, 1)), so adding infants changes no robot.
    return [Robot(i, s) for i, s in enumerate(np.random.SeedSequence([seed, 1]).spawn(cfg.fetch_sort.robots))]


def _writer(cfg: CollectConfig, folder: Path, kind: str, index: int, tick, **common) -> RotatingShardWriter:
    """The shards of task ``index``: ``{kind}-{index:03d}-KKKK.mcap``, ids from ``index * EPISODES_PER_TASK``."""
    first = index * EPISODES_PER_TASK
    return RotatingShardWriter(
        folder,
        f"{kind}-{index:03d}",
        cfg.image_format,
        cfg.shard_episodes,
        first,
        EPISODES_PER_TASK,
        tick,
        individual=index,
        **common,
    )


def _icub_task(cfg: CollectConfig, infant: Infant, folder: Path, tick) -> Rows:
    """Worker task: one iCub scene, one infant's shards; returns its skill rows (the index rows are
    saved beside the shards, see :func:`collect.dataset.gather_rows`)."""
    from collect.icub_scene import ICubToolScene
    from collect.skills import RolloutContext, explore_infant

    scene = ICubToolScene(cfg.icub_tool)
    writer = _writer(
        cfg, folder, "infant", infant.index, tick, scene="icub_tool", skill="dmp", infant_events=",".join(infant.events)
    )
    skills = []
    try:
        ctx = RolloutContext(scene, cfg.dmp, cfg.exploration, cfg.events, cfg.pc_map, writer.begin_episode, infant)
        skills = explore_infant(ctx, cfg.pibb)
    finally:
        writer.close()
        scene.close()
    return [
        {
            "individual": infant.index,
            "infant_events": ",".join(infant.events),
            "neuron": s.neuron,
            "event": s.event,
            "target_event": s.target,
            "posture": s.posture,
            "pibb_updates": s.updates,
            "reward": s.reward,
            "converged": s.converged,
            "dmp_params": [float(v) for v in s.theta],
        }
        for s in skills
    ]


def _fetch_task(cfg: CollectConfig, robot, folder: Path, tick) -> Rows:
    """Worker task: one Fetch scene, one robot's shards (it has no side rows)."""
    from collect.fetch_scene import FetchScene
    from collect.sorting import explore_robot

    scene = FetchScene(cfg.fetch_sort.scene)
    writer = _writer(cfg, folder, "robot", robot.index, tick, scene="fetch_sort", skill="ik")
    try:
        explore_robot(scene, cfg.fetch_sort, robot, writer.begin_episode)
    finally:
        writer.close()
        scene.close()
    return []


def _run_tasks(cfg: CollectConfig, task: Callable, items: Sequence, folder: Path, scene: str, what: str, extra: Rows) -> None:
    """Run every task; the side rows they return (skills) are appended to ``extra`` as they finish.
    If tasks fail, the others still finish and the first error is raised at the end."""
    with EpisodeCounter(f"collect {scene} episodes") as counter:
        _run(cfg, task, items, folder, f"collect {scene} {what}", extra, counter.tick)


def _run(cfg: CollectConfig, task: Callable, items: Sequence, folder: Path, desc: str, extra: Rows, tick) -> None:
    if cfg.workers == 1 or len(items) == 1:
        for rows in progress((task(cfg, item, folder, tick) for item in items), len(items), desc):
            extra += rows
        return
    # spawn, not fork: each worker makes its own EGL context, which must not be inherited.
    ctx = multiprocessing.get_context("spawn")
    error: BaseException | None = None
    with ProcessPoolExecutor(max_workers=cfg.workers, mp_context=ctx) as pool:
        futures = [pool.submit(task, cfg, item, folder, tick) for item in items]
        for f in progress(as_completed(futures), len(futures), desc):
            try:
                extra += f.result()
            except Exception as exc:
                error = error or exc
    if error is not None:
        raise error


def _collect_scene(cfg: CollectConfig, scene: str, seed: int, data_dir: Path, resolved_config: str) -> Path:
    final = Path(data_dir) / scene
    partial = final.with_name(final.name + ".partial")
    if partial.exists():
        log.warning("collect %s: removing the unfinished collection left in %s", scene, partial)
        shutil.rmtree(partial)
    partial.mkdir(parents=True)
    write_config(partial, resolved_config)
    if scene == "icub_tool":
        items, task, what, side = plan_infants(cfg, seed), _icub_task, "infants", "skills.parquet"
    else:
        items, task, what, side = plan_robots(cfg, seed), _fetch_task, "robots", None
    log.info("collect %s: %d %s on %d workers -> %s", scene, len(items), what, cfg.workers, final)
    extra: Rows = []
    try:
        _run_tasks(cfg, task, items, partial, scene, what, extra)
    finally:
        # Whatever happened, every shard that was closed gets into the index, which is written last;
        # the per-task row files it is gathered from go once it is written.
        if side:
            write_table(partial, side, extra)
        rows = gather_rows(partial)
        write_index(partial, rows)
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
    failed = sum(r["failed"] for r in rows)
    log.info("collect %s: wrote %d episodes (%d failed) to %s", scene, len(rows), failed, final)
    return final


def collect(cfg: CollectConfig, *, seed: int, data_dir: Path, resolved_config: str) -> list[Path]:
    """Run the collect stage for every configured scene; returns the dataset folders."""
    return [_collect_scene(cfg, scene, seed, data_dir, resolved_config) for scene in cfg.scenes]
