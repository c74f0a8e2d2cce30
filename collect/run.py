"""The collect stage: explore in MuJoCo and log episodes to a dataset under ``data/``.

The work is planned up front as a list of episodes (posture, rollout, seed), cut into shards of
``shard_episodes``; each shard is one task for a worker process, which builds its own scene and
writes its own MCAP file. Every episode gets its own :class:`numpy.random.Generator` spawned from
the configured seed, so the data do not depend on the number of workers.

The dataset is written to ``data/<name>.partial`` and moved to ``data/<name>`` when complete, so an
existing dataset is replaced only by a finished one. If the run is interrupted, the shards already
closed stay in the partial folder with an index of their episodes.
"""

from __future__ import annotations

import logging
import multiprocessing
import shutil
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from collect.babbling import random_smooth_targets
from collect.config import CollectConfig
from collect.dataset import ShardWriter, write_config, write_index
from collect.icub_scene import ARM_JOINTS, ICubToolScene, SimulationError
from collect.progress import progress

__all__ = ["EpisodePlan", "collect", "plan_episodes", "run_babbling_episode"]

log = logging.getLogger("mindseye")


@dataclass(frozen=True)
class EpisodePlan:
    episode_id: int
    posture: str
    rollout: int
    seed: np.random.SeedSequence


def plan_episodes(cfg: CollectConfig, seed: int) -> list[EpisodePlan]:
    """Every (posture, rollout) pair of the run with its own seed sequence."""
    pairs = [(p, r) for p in cfg.postures for r in range(cfg.babbling.rollouts_per_posture)]
    seeds = np.random.SeedSequence(seed).spawn(len(pairs))
    return [EpisodePlan(i, p, r, s) for i, ((p, r), s) in enumerate(zip(pairs, seeds))]


def run_babbling_episode(scene: ICubToolScene, cfg: CollectConfig, plan: EpisodePlan, shard: ShardWriter) -> dict:
    """Roll out one random smooth motion from ``plan.posture`` and log it; returns the index row."""
    b = cfg.babbling
    rng = np.random.default_rng(plan.seed)
    scene.reset(plan.posture)
    steps = int(round(b.duration / b.control_dt))
    substeps = max(1, int(round(b.control_dt / scene.model.opt.timestep)))
    # Frame k is taken when the camera clock (k * control_dt * image_rate) passes a whole tick, so
    # the mean rate is exact even when image_rate does not divide the control rate.
    ticks = np.floor(np.arange(steps + 1) * b.control_dt * b.image_rate + 1e-9)
    take_image = np.r_[True, ticks[1:] > ticks[:-1]]
    take_image[-1] = True
    targets = random_smooth_targets(rng, scene.arm_qpos(), scene.arm_range, steps, b.control_dt, b.segment, b.amplitude)
    toy0 = scene.toy_pose().position
    rec = shard.begin_episode(
        plan.episode_id,
        scene=cfg.scene,
        individual=0,
        phase="babbling",
        skill="random",
        posture=plan.posture,
        rollout=plan.rollout,
        tip_to_toy_start=scene.tip_to_toy_distance(),
    )
    rec.record(
        "action",
        0.0,
        {
            "kind": "random_smooth",
            "segment": b.segment,
            "amplitude": b.amplitude,
            "waypoint_targets": targets[:: max(1, int(round(b.segment / b.control_dt)))],
        },
    )
    t0 = scene.time
    try:
        for k in range(steps + 1):
            t = scene.time - t0
            target = targets[min(k, steps - 1)]
            rec.joint_state(t, ARM_JOINTS, scene.arm_qpos(), scene.arm_qvel(), target)
            for name, pose in (("toy", scene.toy_pose()), ("tool_tip", scene.tool_tip_pose())):
                rec.pose(name, t, pose.position, pose.quaternion)
            if take_image[k]:
                rec.image(t, scene.render())
            if k == steps:
                break
            scene.set_arm_target(target)
            scene.step(substeps)
    except SimulationError as exc:
        log.warning("episode %d (%s) failed: %s", plan.episode_id, plan.posture, exc)
        return rec.end("failed", failed=True, error=str(exc))
    toy1 = scene.toy_pose().position
    moved = float(np.linalg.norm(toy1[:2] - toy0[:2]))
    label = "retrieved" if scene.toy_in_reach() else "moved" if moved >= cfg.moved_threshold else "still"
    rec.record("outcome", scene.time - t0, {"label": label, "toy_displacement": toy1 - toy0})
    return rec.end(
        label,
        toy_displacement=moved,
        toy_end_x=float(toy1[0]),
        toy_end_y=float(toy1[1]),
        tip_to_toy_end=scene.tip_to_toy_distance(),
    )


def _collect_shard(cfg: CollectConfig, plans: list[EpisodePlan], path: Path) -> list[dict[str, Any]]:
    """Worker task: one scene, one shard file, the given episodes."""
    scene = ICubToolScene(cfg.icub_tool)
    shard = ShardWriter(path, cfg.image_format)
    try:
        for plan in plans:
            run_babbling_episode(scene, cfg, plan, shard)
    finally:
        rows = shard.close()
        scene.close()
    return rows


def collect(cfg: CollectConfig, *, seed: int, data_dir: Path, resolved_config: str) -> Path:
    """Run the collect stage; returns the dataset folder."""
    final = Path(data_dir) / cfg.dataset
    partial = final.with_name(final.name + ".partial")
    if partial.exists():
        shutil.rmtree(partial)
    partial.mkdir(parents=True)
    write_config(partial, resolved_config)

    plans = plan_episodes(cfg, seed)
    chunks = [plans[i : i + cfg.shard_episodes] for i in range(0, len(plans), cfg.shard_episodes)]
    paths = [partial / f"shard-{i:04d}.mcap" for i in range(len(chunks))]
    log.info("collect: %d episodes in %d shards on %d workers -> %s", len(plans), len(chunks), cfg.workers, final)
    rows: list[dict[str, Any]] = []
    try:
        if cfg.workers == 1 or len(chunks) == 1:
            results = (_collect_shard(cfg, c, p) for c, p in zip(chunks, paths))
            for shard_rows in progress(results, len(chunks), "collect"):
                rows.extend(shard_rows)
        else:
            # spawn, not fork: each worker makes its own EGL context, which must not be inherited.
            ctx = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(max_workers=cfg.workers, mp_context=ctx) as pool:
                futures = [pool.submit(_collect_shard, cfg, c, p) for c, p in zip(chunks, paths)]
                for shard_rows in progress((f.result() for f in futures), len(futures), "collect"):
                    rows.extend(shard_rows)
    finally:
        # Whatever happened, the shards that were closed get an index (written last).
        write_index(partial, rows)
    if final.exists():
        shutil.rmtree(final)
    partial.rename(final)
    failed = sum(r["failed"] for r in rows)
    log.info("collect: wrote %d episodes (%d failed) to %s", len(rows), failed, final)
    return final
