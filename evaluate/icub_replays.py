"""Experiment 1's replays: every skill (and every logged retrieving two-skill plan) of an explored
iCub played again in the evaluate world, beside what its logged repeats did and what its imagery
imagines (:func:`replay_skills`), and the noise-limited ceiling they give (:func:`plan_ceiling`)."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from mindseye.collect.sim.icub_tool import ICubToolScene
from mindseye.dataset.reader import Dataset
from mindseye.errors import SimulationError
from mindseye.evaluate.mind import REPLAY, REPLAY_PLAN, EvalTask, Mind, task_rng
from mindseye.evaluate.worlds import ICubWorld
from mindseye.learn.imagery import RelativeImagery
from mindseye.learn.imagined_world import Layout
from mindseye.learn.scoring import goal_probability
from mindseye.vocab import POSTURES, SITUATIONS

__all__ = ["imagined_skill_goal", "plan_ceiling", "replay_skills"]


def imagined_skill_goal(
    mind: Mind, recall: RelativeImagery | None, start: np.ndarray, action: int, reward: Callable[[np.ndarray], float]
) -> dict[str, float]:
    """What the mind imagines one action does from ``start``: the probability of the goal over its
    imagery's imagined outcomes (``imagined_goal``), and whether the single-repeat ``recall`` of the
    same transitions (:meth:`RelativeImagery.recall`) shows the goal (``recall_goal``, 0 or 1; absent
    without one)."""
    out = {"imagined_goal": goal_probability(mind.imagery, start, action, reward)}
    if recall is not None:
        out["recall_goal"] = goal_probability(recall, start, action, reward)
    return out


def replay_skills(
    task: EvalTask,
    ds: Dataset,
    scene: ICubToolScene,
    thetas: dict[int, np.ndarray],
    events: dict[int, str],
    mind: Mind | None = None,
    reward: Callable[[np.ndarray], float] | None = None,
    plans: bool = False,
) -> list[dict[str, Any]]:
    """Every skill of the explored individual played ``task.replays`` times from every initial posture
    in the evaluate world (with the test's motor noise), judged at rest by the physics, beside what its
    logged experience repeats did there: whether "possible" (read off the log) and the physics of a
    test (the simulator now) agree on what one skill does. With a ``mind`` (the infant that owns every
    skill) each row also holds what its imagery imagines the skill does from that posture's start
    (:func:`imagined_skill_goal`), so that the imagined probability of the goal can be held against the
    replays' rate (its calibration).

    With ``plans``, every two-skill plan that retrieved the toy in one of its logged repeats at least
    is replayed too, from the test situations only (rows with ``second`` >= 0; a first skill that
    leaves the toy rolling fails the plan): with the single skills' rows they give each infant's
    noise-limited ceiling (:func:`plan_ceiling`)."""
    logged: dict[tuple[str, int, int], list[bool]] = {}
    mine = {r["episode_id"]: r for r in ds.rows if r["individual"] == task.individual and r["phase"] == "experience"}
    mine = {k: r for k, r in mine.items() if not r["failed"]}
    for r in mine.values():
        if r["chain_parent"] == -1:
            logged.setdefault((r["posture"], int(r["neuron"]), -1), []).append(bool(r["toy_in_reach"]))
        elif (parent := mine.get(r["chain_parent"])) is not None:
            logged.setdefault((parent["posture"], int(parent["neuron"]), int(r["neuron"])), []).append(bool(r["toy_in_reach"]))
    out = []
    collect, lc = ds.config.collect, task.learn
    layout = Layout(2, lc.map_height, lc.map_width)  # the world's camera is not read here
    viewer = ICubWorld(scene, collect, thetas, mind.layout, reward) if mind is not None and reward is not None else None
    recall = mind.imagery.recall() if mind is not None and isinstance(mind.imagery, RelativeImagery) else None
    for p, posture in enumerate(POSTURES):
        start = viewer.reset(posture) if viewer is not None else None  # the start as the mind sees it; moves nothing
        for neuron in sorted(events):
            rng = task_rng(task, REPLAY, neuron, p) if task.motor_noise else None
            retrieved = _replay(ICubWorld(scene, collect, thetas, layout, lambda _: 0.0, rng), posture, (neuron,), task.replays)
            repeats = logged.get((posture, neuron, -1), [])
            out.append(
                {
                    "experiment": "tool_use",
                    "individual": task.individual,
                    "neuron": neuron,
                    "second": -1,
                    "event": events[neuron],
                    "posture": posture,
                    "logged_repeats": len(repeats),
                    "logged_retrieved": sum(repeats),
                    "replays": len(retrieved),
                    "replays_retrieved": sum(retrieved),
                }
            )
            if viewer is not None and reward is not None and mind is not None and mind.allowed[neuron]:
                assert start is not None  # the viewer's start
                out[-1] |= imagined_skill_goal(mind, recall, start, neuron, reward)
    retrieving = sorted(k for k, v in logged.items() if plans and k[2] >= 0 and k[0] in SITUATIONS.values() and any(v))
    for posture, first, second in retrieving:
        p = POSTURES.index(posture)
        rng = task_rng(task, REPLAY_PLAN, first, second, p) if task.motor_noise else None
        player = ICubWorld(scene, collect, thetas, layout, lambda _: 0.0, rng)
        retrieved = _replay(player, posture, (first, second), task.replays)
        repeats = logged.get((posture, first, -1), [])  # a first skill that lost the toy had no second: a failure
        out.append(
            {
                "experiment": "tool_use",
                "individual": task.individual,
                "neuron": first,
                "second": second,
                "event": f"{events[first]}>{events[second]}",
                "posture": posture,
                "logged_repeats": len(repeats),
                "logged_retrieved": sum(logged.get((posture, first, second), [])),
                "replays": len(retrieved),
                "replays_retrieved": sum(retrieved),
            }
        )
    return out


def _replay(player: ICubWorld, posture: str, skills: Sequence[int], n: int) -> list[bool]:
    """``n`` plays of ``skills`` in a row from ``posture``, each with the player's motor noise: whether
    each left the toy in reach, at rest (a skill that leaves it rolling ends the plan, failed, as a
    physics that diverges does)."""
    out = []
    for _ in range(n):
        player.reset(posture)
        try:
            at_rest = all(player.play(player.noisy(np.asarray(player.skills[k], float))) for k in skills)
        except SimulationError:
            at_rest = False
        out.append(bool(at_rest and player.scene.toy_in_reach()))
    return out


def plan_ceiling(skills: Iterable[int], posture: str, max_steps: int, replays: Iterable[Mapping[str, Any]]) -> float | None:
    """The noise-limited ceiling of a test from ``posture`` of an infant that owns ``skills`` (neurons):
    the best replay success rate (:func:`replay_skills`' rows) of its plans of at most ``max_steps`` skills,
    one or two, that retrieved the toy in one of their logged repeats at least; 0 where it has none,
    None where the posture was not replayed."""
    mine = set(int(n) for n in skills)
    rows = [r for r in replays if r["posture"] == posture and r["replays"]]
    if not rows:
        return None
    return max(
        (
            r["replays_retrieved"] / r["replays"]
            for r in rows
            if r["logged_retrieved"] > 0
            and int(r["neuron"]) in mine
            and ((second := int(r.get("second", -1))) == -1 or (max_steps >= 2 and second in mine))
        ),
        default=0.0,
    )
