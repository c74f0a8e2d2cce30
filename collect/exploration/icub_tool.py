"""Experiment 1's exploration: motor-skill discovery on the iCub (sections 3.3, 3.4, 4.4) and
sensorimotor experience.

A simulated infant is a seed plus the set of events it can detect (hypothesis 1: 2 to 6 events,
always including pull and touch). It explores in three phases, every rollout logged as an episode:

1. **babbling** -- DMPs with random goal and shape parameters, each from one of the four initial
   postures (section 4.2), until a rollout causes a detectable event the infant does not own yet;
   the goals are drawn around the start posture with a spread scaled to each joint's range and kept
   ``goal_margin`` of the range inside its limits;
2. **pibb** -- that DMP seeds a PI^BB refinement of its shapes toward the event (K samples per
   update, graded reward). Every rollout is executed with the experience phase's motor noise, and
   the mean is rolled out ``mean_rollouts`` times: the refinement stops when most of the mean's
   rollouts cause the event with reward at least ``success_margin`` and ``sample_success`` of the
   update's samples caused it too, or when the updates run out; a mean most of whose rollouts cause
   its target event is bound to the next free PMC neuron (one skill per event); babbling resumes
   until every detectable event is owned or the budget is spent;
3. **experience** -- every skill is played from every initial posture and, with ``depth = 2``,
   every skill again from each situation the first one led to; these transitions (image before,
   skill, image after, toy displacement, event) are what the learn stage trains on.

Every rollout goes on after its movement, holding the arm still, until the toy is at rest (at most
``settle_time``), and is judged then: one judgement time for every outcome.

A rollout (:func:`rollout`) records evidence only (frames, joint states, tool and toy poses, the
simulated tool-toy distance); its label and reward come from :func:`mindseye.events.judge_icub`,
the same function that judges a logged episode again.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple, cast

import numpy as np

from mindseye.collect.control.dmp import integrate, n_params
from mindseye.collect.control.motor_noise import dmp_noise
from mindseye.collect.control.pibb import SearchDistribution, optimize
from mindseye.collect.exploration.base import Exploration, register_exploration, shard_writer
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
from mindseye.runtime.seeds import ICUB_STEP, infant_seeds, keyed_rng
from mindseye.vocab import EVENTS, MOVE_EVENTS

__all__ = [
    "Infant",
    "RolloutContext",
    "RolloutResult",
    "Skill",
    "annotate_rows",
    "babbling_theta",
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
    index: int  # type: ignore[assignment]  # shadows tuple.index; tests and collect/stage.py read infant.index
    events: tuple[str, ...]  # the events its HIP units detect
    seed: np.random.SeedSequence  # its exploration: every random stream is keyed off it (``keyed_rng``)
    groups: tuple[int, ...] = ()  # the n_events groups it gives infants to (:func:`derive_infants`)
    derive_seed: np.random.SeedSequence | None = None


def infant_events(n_events: int, rng: np.random.Generator, moves: tuple[str, ...] = MOVE_EVENTS) -> tuple[str, ...]:
    """Pull and touch, plus ``n_events - 2`` of ``moves`` drawn at random (hypothesis 1)."""
    extra: np.ndarray | list[str] = rng.choice(list(moves), size=n_events - 2, replace=False) if n_events > 2 else []
    return ("pull", "touch", *sorted(str(e) for e in extra))


def plan_infants(cfg: CollectConfig, seed: int) -> list[Infant]:
    """The infants explored in the simulator, each detecting ``max(n_events)`` events, with its own
    seed sequence."""
    groups = tuple(cfg.infants.n_events)
    infants = []
    for i, (events_seed, explore_seed, derive_seed) in enumerate(infant_seeds(seed, cfg.infants.explored)):
        events = infant_events(max(groups), np.random.default_rng(events_seed))
        infants.append(Infant(i, events, explore_seed, groups, derive_seed))
    return infants


# Keys of the streams: a babbling rollout, the PI^BB refinement it starts, an experience rollout, the
# motor noise of a PI^BB rollout.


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
        derive_seed = cast(np.random.SeedSequence, infant.derive_seed)  # read only when not keep_all: then set
        events = infant.events if keep_all else infant_events(n, keyed_rng(derive_seed, n), moves)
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


def _tick(t: float | np.ndarray, rate: float):
    return np.floor(np.asarray(t) * rate + 1e-9)


def frame_schedule(times: np.ndarray, rate: float) -> np.ndarray:
    """Which control steps (times (T,), s) get a camera frame at ``rate`` Hz: a frame whenever the
    camera clock passes a whole tick, so the mean rate is exact, plus always the first and the last
    (the rule :func:`rollout` applies step by step)."""
    ticks = _tick(times, rate)
    take = np.r_[True, ticks[1:] > ticks[:-1]]
    take[-1] = True
    return take


def rollout(ctx: RolloutContext, theta: np.ndarray, image_rate: float, target: str | None, meta: dict[str, Any]) -> RolloutResult:
    """Play one DMP from the scene's current state, then hold the arm still until the toy is at rest
    (at most ``settle_time``); log the whole of it as an episode and judge it at its end."""
    scene, ex = ctx.scene, ctx.exploration
    y0 = scene.arm_qpos()
    traj = integrate(theta, y0, ex.control_dt, ctx.dmp, scene.arm_range)
    last = len(traj.time) - 1
    settle_steps = ex.settle_steps
    rec = ctx.begin(**meta, target_event=target or "", dmp_params=[float(v) for v in theta], dmp_clipped=traj.clipped)
    rec.record("action", 0.0, {"kind": "dmp", "theta": theta, "y0": y0, "duration": ctx.dmp.duration})
    t0 = scene.time
    size = last + settle_steps + 1
    times, distance = np.zeros(size), np.zeros(size)  # s, m per control step
    trace = scene.new_trace(size)  # written out after the rollout, in one pass
    images: dict[int, np.ndarray] = {}  # control step -> its camera frame
    error = ""
    k, framed = 0, -1  # the step recorded last, and the last step with a frame
    tick = -1.0  # the camera clock's last whole tick

    def frame(k: int) -> None:
        nonlocal framed
        images[k] = scene.render()
        framed = k

    try:
        for k, q_target in scene.play(traj.position, ctx.substeps, settle_steps, ctx.events):
            times[k] = t = scene.time - t0
            scene.trace(trace, k, q_target)
            distance[k] = scene.tool_toy_distance()
            now = math.floor(t * image_rate + 1e-9)  # the rule of frame_schedule, step by step
            if k == 0 or now > tick:
                frame(k)
            tick = now
        if framed != k:
            frame(k)  # the last frame: the toy at rest (or the settle time spent)
    except SimulationError as exc:
        error = str(exc)
    finally:  # also when something else went wrong: what ran is logged
        n = k + 1  # control steps recorded
        rows = trace.rows(n)
        rec.steps(times[:n], ARM_JOINTS, *rows.joints(), rows.poses(), images)
    frames = list(images.values())
    settle_time = float(times[n - 1] - times[min(last, n - 1)])
    record = ICubRecord(
        frames,
        scene.camera_model(),
        rows.tool_position,
        rows.tool_quaternion,
        rows.toy_position,
        distance[:n],
        target or "",
        bool(error),
        times[:n],
        settle_time,
    )
    t_end = float(times[n - 1])
    evidence = {"step_time": times[:n], "tool_toy_distance": distance[:n], "settle_time": settle_time}
    rec.record("evidence", t_end, evidence)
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
            "toy_displacement": rows.toy_position[n - 1] - rows.toy_position[0],
            "min_tool_toy_distance": judged.min_distance,
            "contact": judged.contact,
        },
    )
    row = rec.end(judged.detected, **columns)
    return RolloutResult(row["episode_id"], judged.detected, judged.true, judged.reward, False)


# --- PI^BB refinement and skill binding ------------------------------------------------------------
Roll = Callable[[np.ndarray, str, dict[str, Any]], RolloutResult]  # (theta, target, meta) -> result, from the posture


def refine(
    roll: Roll,
    theta0: np.ndarray,
    target: str,
    posture: str,
    pibb: PIBBConfig,
    ex: ExplorationConfig,
    rng: np.random.Generator,
    noise: Callable[[int, int, int], np.ndarray] | None = None,
) -> Skill:
    """Refine ``theta0`` toward ``target`` with PI^BB; the result is the final mean and what its own
    rollouts caused (``neuron`` is -1 until :func:`bind` gives it one).

    Every rollout executes its parameters plus ``noise(update, sample, rollout)`` (the experience
    phase's motor noise; None: exactly as drawn), and the mean is rolled out ``pibb.mean_rollouts``
    times: it succeeds when more than half of them cause the target event with at least
    ``ex.success_margin``, and its event is what most of them caused.
    """
    n = len(ARM_JOINTS)
    std = np.r_[np.full(n, ex.pibb_goal_std), np.full(np.size(theta0) - n, ex.pibb_weight_std)]
    last: list[RolloutResult] = []

    def evaluate(theta: np.ndarray, k: int, i: int) -> tuple[float, bool]:
        results = []
        for r in range(pibb.mean_rollouts if i < 0 else 1):
            executed = theta if noise is None else theta + noise(k, i, r)
            meta = {"phase": "pibb", "posture": posture, "pibb_update": k, "pibb_sample": i, "repeat": r}
            results.append(roll(executed, target, meta))
        if i < 0:
            last[:] = results
        ok = [res.seen == target and res.reward >= ex.success_margin for res in results]
        return -float(np.mean([res.reward for res in results])), 2 * sum(ok) > len(ok)

    dist, history = optimize(evaluate, SearchDistribution(np.asarray(theta0, float), std), pibb, rng)
    seen = [res.seen for res in last]
    event = target if 2 * seen.count(target) > len(seen) else max(set(seen), key=lambda e: (seen.count(e), e))
    reward = float(np.mean([res.reward for res in last]))
    return Skill(-1, event, target, dist.mean, posture, len(history), reward, history[-1].done)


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


def babbling_theta(
    y0: np.ndarray, limits: np.ndarray, ex: ExplorationConfig, dmp: DMPConfig, rng: np.random.Generator
) -> np.ndarray:
    """A random DMP from the start posture ``y0`` (7,) with joint ``limits`` (7, 2): goals drawn around
    ``y0`` with ``goal_std`` (a fraction of each joint's range, or radians) and kept ``goal_margin``
    of each range inside its limits, shape weights with ``weight_std`` (the paper gives no distribution)."""
    n = len(y0)
    lo, hi = limits[:, 0], limits[:, 1]
    span = hi - lo
    std = ex.goal_std * span if ex.goal_std_unit == "range" else np.full(n, ex.goal_std)
    goal = np.clip(y0 + rng.normal(0.0, 1.0, n) * std, lo + ex.goal_margin * span, hi - ex.goal_margin * span)
    if dmp.goal == "relative":
        goal = goal - y0  # the same movement, written as a displacement from the start
    return np.r_[goal, rng.normal(0.0, ex.weight_std, n_params(n, dmp) - n)]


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
        rng = keyed_rng(infant.seed, ICUB_STEP["babble"], b)
        posture = postures[int(rng.integers(len(postures)))]
        scene.reset(posture)
        theta = babbling_theta(scene.arm_qpos(), scene.arm_range, ex, ctx.dmp, rng)
        res = rollout(ctx, theta, ex.search_image_rate, None, {"phase": "babbling", "posture": posture, "babbling": b})
        if res.seen in infant.events and res.seen not in owned:
            log.info("infant %d: babbling rollout %d caused %s; refining with PI^BB", infant.index, b, res.seen)

            def roll(theta: np.ndarray, target: str, meta: dict[str, Any], posture: str = posture, b: int = b) -> RolloutResult:
                scene.reset(posture)
                return rollout(ctx, theta, ex.search_image_rate, target, {**meta, "babbling": b})

            def noise(k: int, i: int, r: int, b: int = b) -> np.ndarray:
                return dmp_noise(ex, n_params(n, ctx.dmp), keyed_rng(infant.seed, ICUB_STEP["refine_noise"], b, k, i + 1, r))

            refined = refine(
                roll,
                theta,
                res.seen,
                posture,
                pibb,
                ex,
                keyed_rng(infant.seed, ICUB_STEP["refine"], b),
                noise if pibb.execution_noise else None,
            )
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

    def noisy(skill: Skill, *key: int) -> np.ndarray:
        return skill.theta + dmp_noise(ex, skill.theta.size, keyed_rng(ctx.infant.seed, ICUB_STEP["experience"], *key))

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
                # The rollout ended with the toy at rest (or its settle time spent): the next skill starts there.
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


register_exploration(
    Exploration("icub_tool", "infants", plan_infants, run_infant, side_tables=("skills", "infants"), annotate=annotate_rows)
)
