"""Experiment 2's replays, for the imagery's calibration: every action of a robot played again in
the evaluate world, with the tests' target noise, from each test task's start and from where each
first action left it, beside the probability that its imagery imagines the action reaches the goal
from there (:func:`replay_actions`)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from mindseye.errors import SimulationError
from mindseye.evaluate.icub_replays import imagined_skill_goal
from mindseye.evaluate.mind import REPLAY, EvalTask, Mind, task_rng
from mindseye.evaluate.worlds import FetchWorld
from mindseye.learn.imagery import RelativeImagery
from mindseye.vocab import ACTIONS

__all__ = ["replay_actions"]


def replay_actions(
    task: EvalTask,
    world: Callable[[np.random.Generator | None], FetchWorld],
    mind: Mind,
    tasks: Sequence[dict[str, Any]],
    reward: Callable[[np.ndarray], float],
) -> list[dict[str, Any]]:
    """Per test task (``tasks``: colour and position) and per start, the task's start (``first`` -1)
    and the situation one play of each first action left (``first``: that action, played once with
    noise), every action played ``task.replays`` times from that same simulator state, each with the
    tests' target noise: how many reached the goal as the robot judges it (its camera and the learn
    stage's goal, the reward of a test), and what the imagery imagines from the situation seen there
    (``imagined_goal``; ``recall_goal``: the single-repeat recall of the same transitions).
    ``world(rng)`` makes the world on the robot's scene with that noise."""
    recall = mind.imagery.recall() if isinstance(mind.imagery, RelativeImagery) else None
    out = []
    for t in tasks:
        starter = world(task_rng(task, REPLAY, t["task"], len(ACTIONS)) if task.motor_noise else None)
        start = starter.reset(t["color"], np.array([t["x"], t["y"]]))
        starts: list[tuple[int, np.ndarray, Any]] = [(-1, start, starter.snapshot())]
        for first in range(len(ACTIONS)):
            starter.restore(starts[0][2])
            try:
                seen, _ = starter.step(start, first)
            except SimulationError:
                continue  # no situation to start from
            starts.append((first, seen, starter.snapshot()))
        for first, seen, snap in starts:
            for action in range(len(ACTIONS)):
                player = world(task_rng(task, REPLAY, t["task"], first + 1, action) if task.motor_noise else None)
                reached = 0
                for _ in range(task.replays):
                    player.restore(snap)
                    try:
                        reached += player.step(seen, action)[1] >= 1.0  # the reward: the goal as seen after it
                    except SimulationError:
                        pass
                row = {
                    "experiment": "sorting",
                    "individual": task.individual,
                    "task": t["task"],
                    "color": t["color"],
                    "first": first,
                    "action": action,
                    "replays": task.replays,
                    "replays_retrieved": int(reached),
                }
                out.append(row | imagined_skill_goal(mind, recall, seen, action, reward))
    return out
