"""Motor-skill discovery on the iCub (paper sections 3.3, 3.4, 4.4) and sensorimotor experience.

A simulated infant is a seed plus the set of events it can detect (hypothesis 1: 2 to 6 events,
always including pull and touch). It explores in three phases, every rollout logged as an episode:

1. **babbling** -- DMPs with random goal and shape parameters, each from one of the four initial
   postures (section 4.2), until a rollout causes a detectable event the infant does not own yet;
2. **pibb** -- that DMP seeds a PI^BB refinement toward the event (K samples per update, graded
   reward); when the mean's own rollout causes the event with reward at least ``success_margin``
   (or the updates run out), the mean is bound to a free PMC neuron as a skill for the event its
   rollout caused (so several neurons may serve one event, as the paper notes); babbling resumes
   until every detectable event is owned, the 10 neurons are used, or the budget is spent;
3. **experience** -- every skill is played from every initial posture and, with ``depth = 2``,
   every skill again from each situation the first one led to; these transitions (image before,
   skill, image after, toy displacement, event) are what the learn stage trains on.

What the HIP detectors see decides events; the PI^BB reward is computed from the logged physics
(toy displacement, tool-toy distance), see the README's model notes.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from collect.dataset import EpisodeRecorder
from collect.dmp import DMPConfig, integrate, n_params
from collect.events import EVENTS, EventConfig, Situation, ToyShape, classify, locate_toy, observe, progress
from collect.icub_scene import ARM_JOINTS, POSTURES, ICubToolScene
from collect.params import param
from collect.perception import PCMapConfig
from collect.pibb import PIBBConfig, SearchDistribution, optimize
from collect.sim import SimulationError

__all__ = [
    "ExplorationConfig",
    "Infant",
    "RolloutContext",
    "RolloutResult",
    "Skill",
    "explore_infant",
    "frame_schedule",
    "infant_events",
    "rollout",
]

log = logging.getLogger("mindseye")


@dataclass(frozen=True)
class ExplorationConfig:
    """Budgets and noise of the three phases."""

    n_neurons: int = param(10, ge=1)  # PMC neurons (section 4.3)
    babbling_rollouts: int = param(1000, ge=1)  # budget per infant
    goal_std: float = param(0.5, ge=0.0)  # rad: babbling goals around the start posture
    weight_std: float = param(300.0, ge=0.0)  # babbling shape weights
    pibb_goal_std: float = param(0.1, ge=0.0)  # initial PI^BB exploration of the goals (rad) ...
    pibb_weight_std: float = param(30.0, ge=0.0)  # ... and of the shape weights
    success_margin: float = param(1.2, gt=0.0)  # reward the mean must reach (1 = event threshold)
    experience_repeats: int = param(1, ge=1)
    experience_depth: int = param(2, ge=1, le=2)
    settle_time: float = param(2.0, ge=0.0)  # s at most, waiting for the toy to come to rest between skills
    settle_speed: float = param(1e-3, gt=0.0)  # m/s (and rad/s): below this the toy is at rest
    motor_noise_goal: float = param(0.02, ge=0.0)  # rad, per execution in the experience phase
    motor_noise_weight: float = param(5.0, ge=0.0)
    control_dt: float = param(0.02, gt=0.0, le=0.2)  # s between DMP targets
    search_image_rate: float = param(0.0, ge=0.0)  # Hz during babbling and PI^BB (0: first and last frame)
    experience_image_rate: float = param(10.0, ge=0.0)  # Hz during experience


class Infant(NamedTuple):
    index: int
    events: tuple[str, ...]  # the events its HIP units detect
    seed: np.random.SeedSequence


def infant_events(n_events: int, rng: np.random.Generator) -> tuple[str, ...]:
    """Pull and touch, plus ``n_events - 2`` of the four moves drawn at random (hypothesis 1)."""
    moves = [e for e in EVENTS if e not in ("pull", "touch")]
    extra = rng.choice(moves, size=n_events - 2, replace=False) if n_events > 2 else []
    return ("pull", "touch", *sorted(str(e) for e in extra))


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


def frame_schedule(times: np.ndarray, rate: float) -> np.ndarray:
    """Which control steps (times (T,), s) get a camera frame at ``rate`` Hz: a frame whenever the
    camera clock passes a whole tick, so the mean rate is exact, plus always the first and the last."""
    ticks = np.floor(np.asarray(times) * rate + 1e-9)
    take = np.r_[True, ticks[1:] > ticks[:-1]]
    take[-1] = True
    return take


def rollout(ctx: RolloutContext, theta: np.ndarray, image_rate: float, target: str | None, meta: dict[str, Any]) -> RolloutResult:
    """Play one DMP from the scene's current state, log it as an episode, detect its event."""
    scene, ex = ctx.scene, ctx.exploration
    y0 = scene.arm_qpos()
    traj = integrate(theta, y0, ex.control_dt, ctx.dmp, scene.arm_range)
    substeps = max(1, int(round(ex.control_dt / scene.model.opt.timestep)))
    steps = len(traj.time) - 1
    take_image = frame_schedule(traj.time, image_rate)
    rec = ctx.begin(**meta, target_event=target or "", dmp_params=[float(v) for v in theta], dmp_clipped=traj.clipped)
    rec.record("action", 0.0, {"kind": "dmp", "theta": theta, "y0": y0, "duration": ctx.dmp.duration})
    toy0 = scene.toy_pose().position
    t0 = scene.time
    frames: list[np.ndarray] = []
    min_distance, contact = np.inf, False
    felt: float | None = None
    toy_shape = ToyShape(scene.cfg.toy_radius, scene.cfg.toy_half_height, scene.cfg.table_top)
    try:
        for k in range(steps + 1):
            t = scene.time - t0
            rec.joint_state(t, ARM_JOINTS, scene.arm_qpos(), scene.arm_qvel(), traj.position[k])
            toy, tip = scene.toy_pose(), scene.tool_tip_pose()
            rec.poses(t, {"toy": toy, "tool_tip": tip})
            if take_image[k]:
                frames.append(scene.render())
                rec.image(t, frames[-1])
                if k == 0:
                    felt = _place_belief(ctx, frames[0], toy_shape)
            if k == steps:
                break
            scene.set_arm_target(traj.position[k + 1])
            scene.step(substeps)
            distance = scene.tool_toy_distance()
            min_distance = min(min_distance, distance)
            contact |= distance <= ctx.events.contact_distance
            if felt is not None:
                felt = min(felt, scene.tool_seen_toy_distance())
    except SimulationError as exc:
        reward = ctx.events.lost_reward if target else 0.0
        row = rec.end("failed", failed=True, error=str(exc), detected_event="lost", true_event="lost", reward=reward)
        return RolloutResult(row["episode_id"], "lost", "lost", reward, True)
    toy1 = scene.toy_pose().position
    area = scene.table_area()
    on_table = toy1[2] > scene.cfg.table_top
    truth = Situation(toy0[:2], toy1[:2] if on_table else None, contact)
    seen = observe(frames, scene.camera_model(), toy_shape, ctx.pc_map, ctx.events, felt)
    label_seen, label_true = classify(seen, area, ctx.events), classify(truth, area, ctx.events)
    reward = progress(target, truth.before, truth.after, min_distance, contact, area, ctx.events) if target else 0.0
    d = toy1 - toy0
    rec.record(
        "outcome",
        scene.time - t0,
        {
            "label": label_seen,
            "true_event": label_true,
            "reward": reward,
            "toy_displacement": d,
            "min_tool_toy_distance": min_distance,
            "contact": contact,
        },
    )
    row = rec.end(
        label_seen,
        detected_event=label_seen,
        true_event=label_true,
        reward=reward,
        toy_dx=float(d[0]),
        toy_dy=float(d[1]),
        toy_end_z=float(toy1[2]),
        contact=bool(contact),
        min_tool_toy_distance=float(min_distance),
        toy_in_reach=scene.toy_in_reach(),
        felt_tool_toy_distance=float("nan") if felt is None else float(felt),
        seen_before_x=_coord(seen.before, 0),
        seen_before_y=_coord(seen.before, 1),
        seen_after_x=_coord(seen.after, 0),
        seen_after_y=_coord(seen.after, 1),
        seen_contact=bool(seen.contact),
    )
    return RolloutResult(row["episode_id"], label_seen, label_true, reward, False)


def _coord(xy: np.ndarray | None, i: int) -> float:
    return float("nan") if xy is None else float(xy[i])


def _place_belief(ctx: RolloutContext, first_frame: np.ndarray, toy: ToyShape) -> float | None:
    """Put the believed toy where the first frame shows it; the felt distance starts there (or None)."""
    sighting = locate_toy(first_frame, ctx.scene.camera_model(), toy, ctx.pc_map, ctx.events)
    if sighting is None or sighting.visible < ctx.events.min_visible:
        return None
    ctx.scene.place_seen_toy(sighting.xy)
    return ctx.scene.tool_seen_toy_distance()


def _refine(
    ctx: RolloutContext, theta0: np.ndarray, target: str, posture: str, pibb: PIBBConfig, rng: np.random.Generator
) -> Skill:
    ex, n = ctx.exploration, len(ARM_JOINTS)
    std = np.r_[np.full(n, ex.pibb_goal_std), np.full(n_params(n, ctx.dmp) - n, ex.pibb_weight_std)]
    last: dict[str, Any] = {}

    def evaluate(theta: np.ndarray, k: int, i: int) -> tuple[float, bool]:
        ctx.scene.reset(posture)
        res = rollout(
            ctx, theta, ex.search_image_rate, target, {"phase": "pibb", "posture": posture, "pibb_update": k, "pibb_sample": i}
        )
        if i < 0:
            last.update(result=res, update=k)
        return -res.reward, (res.seen == target and res.reward >= ex.success_margin)

    dist, history = optimize(evaluate, SearchDistribution(np.asarray(theta0, float), std), pibb, rng)
    res: RolloutResult = last["result"]
    return Skill(-1, res.seen, target, dist.mean, posture, len(history), res.reward, history[-1].done)


def explore_infant(ctx: RolloutContext, pibb: PIBBConfig) -> list[Skill]:
    """Babbling and PI^BB refinement, then the experience phase; returns ``ctx.infant``'s skills."""
    scene, ex, infant = ctx.scene, ctx.exploration, ctx.infant
    rng = np.random.default_rng(infant.seed)
    postures = list(POSTURES)
    skills: list[Skill] = []
    owned: set[str] = set()
    n = len(ARM_JOINTS)
    for b in range(ex.babbling_rollouts):
        if set(infant.events) <= owned or len(skills) >= ex.n_neurons:
            break
        posture = postures[int(rng.integers(len(postures)))]
        scene.reset(posture)
        y0 = scene.arm_qpos()
        goal = np.clip(y0 + rng.normal(0.0, ex.goal_std, n), scene.arm_range[:, 0], scene.arm_range[:, 1])
        theta = np.r_[goal, rng.normal(0.0, ex.weight_std, n_params(n, ctx.dmp) - n)]
        res = rollout(ctx, theta, ex.search_image_rate, None, {"phase": "babbling", "posture": posture, "babbling": b})
        if res.seen in infant.events and res.seen not in owned:
            log.info("infant %d: babbling rollout %d caused %s; refining with PI^BB", infant.index, b, res.seen)
            skill = _refine(ctx, theta, res.seen, posture, pibb, rng)
            if skill.event in infant.events:
                skill = skill._replace(neuron=len(skills))
                skills.append(skill)
                owned.add(skill.event)
                log.info(
                    "infant %d: neuron %d <- %s (target %s, %d updates, reward %.2f)",
                    infant.index,
                    skill.neuron,
                    skill.event,
                    _target_name(skill),
                    skill.updates,
                    skill.reward,
                )
    _experience(ctx, skills, rng)
    return skills


def _target_name(skill: Skill) -> str:
    return skill.target if skill.target == skill.event else f"{skill.target}, caused {skill.event}"


def _experience(ctx: RolloutContext, skills: list[Skill], rng: np.random.Generator) -> None:
    scene, ex = ctx.scene, ctx.exploration
    n = len(ARM_JOINTS)

    def noisy(skill: Skill) -> np.ndarray:
        noise = np.r_[rng.normal(0.0, ex.motor_noise_goal, n), rng.normal(0.0, ex.motor_noise_weight, skill.theta.size - n)]
        return skill.theta + noise

    for repeat in range(ex.experience_repeats):
        for posture in POSTURES:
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
                first = rollout(ctx, noisy(skill), ex.experience_image_rate, None, meta)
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
                    rollout(ctx, noisy(second), ex.experience_image_rate, None, meta2)
