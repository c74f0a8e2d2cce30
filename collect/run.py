"""The collect stage: explore in MuJoCo and log every rollout as an episode under ``data/``.

Each simulated infant is one task for a worker process, which builds its own scene and writes its
own shards (``infant-003-0000.mcap``, ...). Every infant's :class:`numpy.random.Generator` is
spawned from the configured seed, so the data do not depend on the number of workers.

The dataset is written to ``data/<name>.partial`` and moved to ``data/<name>`` when complete, so an
existing dataset is replaced only by a finished one. If the run is interrupted, the shards already
closed stay in the partial folder with an index of their episodes.
"""

from __future__ import annotations

import logging
import multiprocessing
import shutil
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from collect.config import CollectConfig
from collect.dataset import RotatingShardWriter, write_config, write_index, write_table
from collect.icub_scene import ICubToolScene
from collect.progress import progress
from collect.skills import Infant, explore_infant, infant_events

__all__ = ["EPISODES_PER_INFANT", "collect", "plan_infants"]

log = logging.getLogger("mindseye")

EPISODES_PER_INFANT = 100_000  # infant i's episode ids start at i * EPISODES_PER_INFANT


def plan_infants(cfg: CollectConfig, seed: int) -> list[Infant]:
    """The infants of the run, each with its detectable events and its own seed sequence."""
    seeds = np.random.SeedSequence(seed).spawn(len(cfg.infants.n_events))
    infants = []
    for i, (n, s) in enumerate(zip(cfg.infants.n_events, seeds)):
        events_seed, explore_seed = s.spawn(2)
        infants.append(Infant(i, infant_events(n, np.random.default_rng(events_seed)), explore_seed))
    return infants


def _collect_infant(cfg: CollectConfig, infant: Infant, folder: Path) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Worker task: one scene, one infant's shards; returns its index rows and skill rows."""
    scene = ICubToolScene(cfg.icub_tool)
    writer = RotatingShardWriter(
        folder,
        f"infant-{infant.index:03d}",
        cfg.image_format,
        cfg.shard_episodes,
        infant.index * EPISODES_PER_INFANT,
        scene=cfg.scene,
        individual=infant.index,
        skill="dmp",
        infant_events=",".join(infant.events),
    )
    skills = []
    try:
        ctx = {
            "scene": scene,
            "dmp": cfg.dmp,
            "exploration": cfg.exploration,
            "events": cfg.events,
            "pc_map": cfg.pc_map,
            "begin": writer.begin_episode,
        }
        skills = explore_infant(ctx, infant, cfg.pibb)
    finally:
        rows = writer.close()
        scene.close()
    skill_rows = [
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
    return rows, skill_rows


def collect(cfg: CollectConfig, *, seed: int, data_dir: Path, resolved_config: str) -> Path:
    """Run the collect stage; returns the dataset folder."""
    final = Path(data_dir) / cfg.dataset
    partial = final.with_name(final.name + ".partial")
    if partial.exists():
        shutil.rmtree(partial)
    partial.mkdir(parents=True)
    write_config(partial, resolved_config)

    infants = plan_infants(cfg, seed)
    log.info("collect: %d infants on %d workers -> %s", len(infants), cfg.workers, final)
    rows: list[dict[str, Any]] = []
    skills: list[dict[str, Any]] = []
    try:
        if cfg.workers == 1 or len(infants) == 1:
            results = (_collect_infant(cfg, infant, partial) for infant in infants)
            for r, s in progress(results, len(infants), "collect infants"):
                rows += r
                skills += s
        else:
            # spawn, not fork: each worker makes its own EGL context, which must not be inherited.
            ctx = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(max_workers=cfg.workers, mp_context=ctx) as pool:
                futures = [pool.submit(_collect_infant, cfg, infant, partial) for infant in infants]
                for r, s in progress((f.result() for f in futures), len(futures), "collect infants"):
                    rows += r
                    skills += s
    finally:
        # Whatever happened, the shards that were closed get an index (written last).
        write_table(partial, "skills.parquet", skills)
        write_index(partial, rows)
    if final.exists():
        shutil.rmtree(final)
    partial.rename(final)
    failed = sum(r["failed"] for r in rows)
    log.info("collect: wrote %d episodes (%d failed) and %d skills to %s", len(rows), failed, len(skills), final)
    return final
