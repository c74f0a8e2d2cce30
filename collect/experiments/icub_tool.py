"""Experiment 1's exploration: motor-skill discovery on the iCub (sections 3.3, 3.4, 4.4) and
sensorimotor experience.

A simulated infant is a seed plus the set of events it can detect (hypothesis 1: 2 to 6 events,
always including pull and touch). It explores in three phases, every rollout logged as an episode:

1. **babbling** -- DMPs with random goal and shape parameters, each from one of the four initial
   postures (section 4.2), until a rollout causes a detectable event the infant does not own yet;
2. **pibb** -- that DMP seeds a PI^BB refinement of its shapes toward the event (K samples per
   update, graded reward), which stops when the mean's own rollout causes the event with reward at
   least ``success_margin`` and ``sample_success`` of the update's samples caused it too, or when
   the updates run out; a mean that then causes its target event is bound to the next free PMC
   neuron (one skill per event); babbling resumes until every detectable event is owned or the
   budget is spent;
3. **experience** -- every skill is played from every initial posture and, with ``depth = 2``,
   every skill again from each situation the first one led to; these transitions (image before,
   skill, image after, toy displacement, event) are what the learn stage trains on.

A rollout (:func:`rollout`) records evidence only (frames, joint states, tool and toy poses, the
simulated tool-toy distance); its label and reward come from :func:`mindseye.events.judge_icub`,
the same function that judges a logged episode again.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from mindseye.collect.control.dmp import integrate, n_params
from mindseye.collect.control.pibb import SearchDistribution, optimize
from mindseye.collect.experiments.base import Experiment, keyed_rng, register_experiment, shard_writer
from mindseye.collect.sim.icub_tool import ARM_JOINTS, POSTURES, ICubToolScene
from mindseye.config.collect import (
    CollectConfig,
    DMPConfig,
    EventConfig,
    ExplorationConfig,
    PCMapConfig,
    PIBBConfig,
    control_substeps,
)
from mindseye.dataset.writer import EpisodeRecorder
from mindseye.errors import SimulationError
from mindseye.events import ICubRecord, ICubSceneInfo, icub_scene_info, judge_icub, judgement_columns
from mindseye.vocab import EVENTS, MOVE_EVENTS

__all__ = [
    "Infant",
    "RolloutContext",
    "RolloutResult",
    "Skill",
    "annotate_rows",
    "bind",
    "derive_infants",
    "explore_infant",
    "frame_schedule",
    "infant_events",
    "plan_infants",
    "refine",
    "rollout",
    "skill_rows",
]

log = logging.getLogger("mindseye")


class Infant(NamedTuple):
    index: int
    events: tuple[str, ...]  # the events its HIP units detect
    seed: np.random.SeedSequence  # its exploration: every random stream is keyed off it (``keyed_rng``)
    groups: tuple[int, ...] = ()  # the n_events groups it gives infants to (:func:`derive_infants`)
    derive_seed: np.random.SeedSequence | None = None


def infant_events(n_events: int, rng: np.random.Generator, moves: tuple[str, ...] = MOVE_EVENTS) -> tuple[str, ...]:
    """Pull and touch, plus ``n_events - 2`` of ``moves`` drawn at random (hypothesis 1)."""
    extra = rng.choice(list(moves), size=n_events - 2, replace=False) if n_events > 2 else []
    return ("pull", "touch", *sorted(str(e) for e in extra))


def plan_infants(cfg: CollectConfig, seed: int) -> list[Infant]:
    """The infants explored in the simulator, each detecting ``max(n_events)`` events, with its own
    seed sequence."""
    groups = tuple(cfg.infants.n_events)
    seeds = np.random.SeedSequence(seed).spawn(cfg.infants.explored)
    infants = []
    for i, s in enumerate(seeds):
        events_seed, explore_seed, derive_seed = s.spawn(3)
        events = infant_events(max(groups), np.random.default_rng(events_seed))
        infants.append(Infant(i, events, explore_seed, groups, derive_seed))
    return infants


# Keys of the streams: a babbling rollout, the PI^BB refinement it starts, an experience rollout.
_BABBLE, _REFINE, _EXPERIENCE = 0, 1, 2


def derive_infants(infant: Infant, skills: list[Skill], first_id: int) -> list[dict[str, Any]]:
    """The rows of the ``infants`` side table that ``infant`` (explored) gives: one infant per group.

    The infant of group ``n`` detects pull, touch and ``n - 2`` of the explored infant's moves (drawn
    with the infant's own stream) and keeps the skills bound to those events. Because every random
    draw of the exploration is keyed by its step (``keyed_rng``), a refinement binds only its target
    event, and the experience phase's noise is keyed by the skills' events, an ``n``-event infant with
    the same seed, explored on its own, would have found exactly these skills and logged exactly the
    experience episodes among them (``tests/collect/test_derived.py`` checks this).
    """
    moves = tuple(e for e in infant.events if e in MOVE_EVENTS)
    rows = []
    for g, n in enumerate(infant.groups):
        keep_all = n == len(infant.events) or infant.derive_seed is None
        events = infant.events if keep_all else infant_events(n, keyed_rng(infant.derive_seed, n), moves)
        rows.append(
            {
                "infant": first_id + g,
                "individual": infant.index,
                "n_events": n,
                "infant_events": ",".join(events),
                "neurons": [s.neuron for s in skills if s.event in events],
            }
        )
    return rows


class RolloutResult(NamedTuple):
    episode_id: int
    seen: str  # what the HIP units detected
    true: str  # the ground-truth event from the physics
    reward: float  # progress toward the target event (0 when there is none)
    failed: bool


class Skill(NamedTuple):
    neuron: int
    event: str  # the event the skill's rollout caused when it was bound
    target: str  # the event PI^BB refined it toward
    theta: np.ndarray  # (35,) DMP goal and shape parameters
    posture: str  # the initial posture it was discovered from
    updates: int  # PI^BB updates used
    reward: float  # the mean's final reward toward ``target``
    converged: bool
    babbling: int = -1  # the babbling rollout whose DMP the refinement started from (its PI^BB episodes carry it)


@dataclass
class RolloutContext:
    """Everything a rollout needs: the scene, the configs, and where its episode goes."""

    scene: ICubToolScene
    dmp: DMPConfig
    exploration: ExplorationConfig
    events: EventConfig
    pc_map: PCMapConfig
    begin: Callable[..., EpisodeRecorder]  # begin_episode(**meta) of the infant's writer
    infant: Infant

    def __post_init__(self) -> None:
        self.substeps = control_substeps(self.exploration.control_dt, self.scene.model.opt.timestep)
        self.info: ICubSceneInfo = icub_scene_info(self.scene.cfg)


def frame_schedule(times: np.ndarray, rate: float) -> np.ndarray:
    """Which control steps (times (T,), s) get a camera frame at ``rate`` Hz: a frame whenever the
    camera clock passes a whole tick, so the mean rate is exact, plus always the first and the last."""
    ticks = np.floor(np.asarray(times) * rate + 1e-9)
    take = np.r_[True, ticks[1:] > ticks[:-1]]
    take[-1] = True
    return take


def rollout(ctx: RolloutContext, theta: np.ndarray, image_rate: float, target: str | None, meta: dict[str, Any]) -> RolloutResult:
    """Play one DMP from the scene's current state, log its evidence as an episode, judge it."""
    scene = ctx.scene
    y0 = scene.arm_qpos()
    traj = integrate(theta, y0, ctx.exploration.control_dt, ctx.dmp, scene.arm_range)
    steps = len(traj.time) - 1
    take_image = frame_schedule(traj.time, image_rate)
    rec = ctx.begin(**meta, target_event=target or "", dmp_params=[float(v) for v in theta], dmp_clipped=traj.clipped)
    rec.record("action", 0.0, {"kind": "dmp", "theta": theta, "y0": y0, "duration": ctx.dmp.duration})
    t0 = scene.time
    times, distance = np.zeros(steps + 1), np.zeros(steps + 1)  # s, m per control step
    tool_pos, tool_quat, toy_pos = np.zeros((steps + 1, 3)), np.zeros((steps + 1, 4)), np.zeros((steps + 1, 3))
    frames: list[np.ndarray] = []
    error = ""
    k = 0
    try:
        for k in range(steps + 1):
            times[k] = t = scene.time - t0
            rec.joint_state(t, ARM_JOINTS, scene.arm_qpos(), scene.arm_qvel(), traj.position[k])
            toy, tip = scene.toy_pose(), scene.tool_tip_pose()
            rec.poses(t, {"toy": toy, "tool_tip": tip})
            toy_pos[k], tool_pos[k], tool_quat[k] = toy.position, tip.position, tip.quaternion
            distance[k] = scene.tool_toy_distance()
            if take_image[k]:
                frames.append(scene.render())
                rec.image(t, frames[-1])
            if k == steps:
                break
            scene.set_arm_target(traj.position[k + 1])
            scene.step(ctx.substeps)
    except SimulationError as exc:
        error = str(exc)
    n = k + 1  # control steps recorded
    record = ICubRecord(
        frames, scene.camera_model(), tool_pos[:n], tool_quat[:n], toy_pos[:n], distance[:n], target or "", bool(error)
    )
    t_end = float(times[n - 1])
    rec.record("evidence", t_end, {"step_time": times[:n], "tool_toy_distance": distance[:n]})
    judged = judge_icub(record, ctx.info, ctx.events, ctx.pc_map)
    columns = judgement_columns(judged, record)
    if error:
        row = rec.end("failed", failed=True, error=error, **columns)
        return RolloutResult(row["episode_id"], judged.detected, judged.true, judged.reward, True)
    rec.record(
        "outcome",
        t_end,
        {
            "label": judged.detected,
            "true_event": judged.true,
            "reward": judged.reward,
            "toy_displacement": toy_pos[n - 1] - toy_pos[0],
            "min_tool_toy_distance": judged.min_distance,
            "contact": judged.contact,
        },
    )
    row = rec.end(judged.detected, **columns)
    return RolloutResult(row["episode_id"], judged.detected, judged.true, judged.reward, False)


# --- PI^BB refinement and skill binding ------------------------------------------------------------
Roll = Callable[[np.ndarray, str, dict[str, Any]], RolloutResult]  # (theta, target, meta) -> result, from the posture


def refine(
    roll: Roll, theta0: np.ndarray, target: str, posture: str, pibb: PIBBConfig, ex: ExplorationConfig, rng: np.random.Generator
) -> Skill:
    """Refine ``theta0`` toward ``target`` with PI^BB; the result is the final mean and what its own
    rollout caused (``neuron`` is -1 until :func:`bind` gives it one)."""
    n = len(ARM_JOINTS)
    std = np.r_[np.full(n, ex.pibb_goal_std), np.full(np.size(theta0) - n, ex.pibb_weight_std)]
    last: dict[str, Any] = {}

    def evaluate(theta: np.ndarray, k: int, i: int) -> tuple[float, bool]:
        res = roll(theta, target, {"phase": "pibb", "posture": posture, "pibb_update": k, "pibb_sample": i})
        if i < 0:
            last.update(result=res, update=k)
        return -res.reward, (res.seen == target and res.reward >= ex.success_margin)

    dist, history = optimize(evaluate, SearchDistribution(np.asarray(theta0, float), std), pibb, rng)
    res: RolloutResult = last["result"]
    return Skill(-1, res.seen, target, dist.mean, posture, len(history), res.reward, history[-1].done)


def bind(skill: Skill, events: tuple[str, ...], skills: list[Skill]) -> Skill | None:
    """Bind a refined skill to the next free PMC neuron if its mean caused the event it was refined
    toward (and the infant detects it); otherwise nothing is bound and babbling goes on.

    A refinement whose mean ends on another event binds nothing (the paper's "normalized goal and shape
    parameters correspond to one specific skill or a movement that causes an interesting event",
    section 4.4): one skill per event, found the same way whatever else the infant can detect, which is
    what lets an infant with fewer events be derived from one with more (:func:`derive_infants`).
    """
    if skill.event != skill.target or skill.event not in events or any(s.event == skill.event for s in skills):
        return None
    return skill._replace(neuron=len(skills))


def explore_infant(ctx: RolloutContext, pibb: PIBBConfig) -> list[Skill]:
    """Babbling and PI^BB refinement, then the experience phase; returns ``ctx.infant``'s skills."""
    scene, ex, infant = ctx.scene, ctx.exploration, ctx.infant
    postures = list(POSTURES)
    skills: list[Skill] = []
    owned: set[str] = set()
    n = len(ARM_JOINTS)
    for b in range(ex.babbling_rollouts):
        if set(infant.events) <= owned or len(skills) >= ex.n_neurons:
            break
        rng = keyed_rng(infant.seed, _BABBLE, b)
        posture = postures[int(rng.integers(len(postures)))]
        scene.reset(posture)
        y0 = scene.arm_qpos()
        goal = np.clip(y0 + rng.normal(0.0, ex.goal_std, n), scene.arm_range[:, 0], scene.arm_range[:, 1])
        if ctx.dmp.goal == "relative":
            goal = goal - y0  # the same movement, written as a displacement from the start
        theta = np.r_[goal, rng.normal(0.0, ex.weight_std, n_params(n, ctx.dmp) - n)]
        res = rollout(ctx, theta, ex.search_image_rate, None, {"phase": "babbling", "posture": posture, "babbling": b})
        if res.seen in infant.events and res.seen not in owned:
            log.info("infant %d: babbling rollout %d caused %s; refining with PI^BB", infant.index, b, res.seen)

            def roll(theta: np.ndarray, target: str, meta: dict[str, Any], posture: str = posture, b: int = b) -> RolloutResult:
                scene.reset(posture)
                return rollout(ctx, theta, ex.search_image_rate, target, {**meta, "babbling": b})

            refined = refine(roll, theta, res.seen, posture, pibb, ex, keyed_rng(infant.seed, _REFINE, b))
            skill = bind(refined._replace(babbling=b), infant.events, skills)
            if skill is None:
                log.info("infant %d: refinement of babbling %d ended on %s: not bound", infant.index, b, refined.event)
                continue
            skills.append(skill)
            owned.add(skill.event)
            log.info(
                "infant %d: neuron %d <- %s (%d updates, reward %.2f)",
                infant.index,
                skill.neuron,
                skill.event,
                skill.updates,
                skill.reward,
            )
    _experience(ctx, skills)
    return skills


def _experience(ctx: RolloutContext, skills: list[Skill]) -> None:
    scene, ex = ctx.scene, ctx.exploration
    n = len(ARM_JOINTS)

    def noisy(skill: Skill, *key: int) -> np.ndarray:
        rng = keyed_rng(ctx.infant.seed, _EXPERIENCE, *key)
        noise = np.r_[rng.normal(0.0, ex.motor_noise_goal, n), rng.normal(0.0, ex.motor_noise_weight, skill.theta.size - n)]
        return skill.theta + noise

    def code(skill: Skill) -> int:  # noise is keyed by the skills' events, not by their neuron numbers
        return EVENTS.index(skill.event)

    for repeat in range(ex.experience_repeats):
        for p, posture in enumerate(POSTURES):
            for skill in skills:
                scene.reset(posture)
                meta = {
                    "phase": "experience",
                    "posture": posture,
                    "neuron": skill.neuron,
                    "skill_event": skill.event,
                    "repeat": repeat,
                    "chain_parent": -1,
                }
                first = rollout(ctx, noisy(skill, repeat, p, code(skill), 0), ex.experience_image_rate, None, meta)
                if ex.experience_depth < 2 or first.failed or first.true == "lost":
                    continue  # a toy that left the table is no situation to act from
                # A pushed toy may still be rolling: the next skill starts once it is at rest.
                try:
                    scene.settle(ex.settle_time, ex.settle_speed)
                except SimulationError as exc:
                    log.warning(
                        "infant %d: the scene diverged while settling after episode %d: %s",
                        ctx.infant.index,
                        first.episode_id,
                        exc,
                    )
                    continue
                state = scene.get_state()
                for second in skills:
                    scene.set_state(state)
                    meta2 = {
                        **meta,
                        "posture": f"after:{first.episode_id}",
                        "neuron": second.neuron,
                        "skill_event": second.event,
                        "chain_parent": first.episode_id,
                    }
                    rollout(ctx, noisy(second, repeat, p, code(skill), 1 + code(second)), ex.experience_image_rate, None, meta2)


# --- the worker task -------------------------------------------------------------------------------
def skill_rows(infant: Infant, skills: list[Skill]) -> list[dict[str, Any]]:
    """The rows of the ``skills`` side table for one infant."""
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
            "babbling": s.babbling,
            "dmp_params": [float(v) for v in s.theta],
        }
        for s in skills
    ]


def run_infant(cfg: CollectConfig, infant: Infant, folder: Path, tick: Callable[[], None] | None) -> dict[str, list[dict]]:
    """Worker task: one iCub scene, one infant's shards; returns its side-table rows (the index rows
    are saved beside the shards, see :func:`mindseye.dataset.writer.gather_rows`)."""
    scene = ICubToolScene(cfg.icub_tool)
    writer = shard_writer(
        cfg, folder, "icub_tool", infant.index, tick, scene.camera_model(), skill="dmp", infant_events=",".join(infant.events)
    )
    skills: list[Skill] = []
    try:
        ctx = RolloutContext(scene, cfg.dmp, cfg.exploration, cfg.events, cfg.pc_map, writer.begin_episode, infant)
        skills = explore_infant(ctx, cfg.pibb)
    finally:
        writer.close()
        scene.close()
    first = infant.index * len(infant.groups)
    return {"skills": skill_rows(infant, skills), "infants": derive_infants(infant, skills, first)}


def annotate_rows(rows: list[dict[str, Any]], side: dict[str, list[dict[str, Any]]]) -> None:
    """Give every PI^BB episode the neuron its refinement was bound to (-1: none), once all are known."""
    bound = {(s["individual"], s["babbling"]): s["neuron"] for s in side.get("skills", [])}
    for r in rows:
        if r["phase"] == "pibb":
            r["neuron"] = bound.get((r["individual"], r["babbling"]), -1)


register_experiment(
    Experiment("icub_tool", "infants", plan_infants, run_infant, side_tables=("skills", "infants"), annotate=annotate_rows)
)
