"""Experiment 2's exploration: sensorimotor experience of the Fetch robots (section 5), action
sequences from Init.

Every simulated robot (its own seed, section 5.4) tries, for both object colours,

* at the placement centre, where the paper trains (section 5.5: "each robot was trained only on
  the cases that the red or blue object was placed on the center"): every action sequence up to
  ``exhaustive_depth`` actions from Init (a tree: each prefix is executed once and its end state
  branched, so no prefix is replayed), and ``random_sequences`` random sequences of
  ``random_length`` actions. The object is placed afresh for every tree and random sequence, with
  ``placement_noise`` around the centre;
* ``test_positions`` test tasks (section 5.5: 10 tests per robot, the objects "placed randomly"),
  each a position drawn uniformly in the placement area and a colour, alternating red and blue:
  the sequences up to ``test_depth`` actions from Init (every action first, then those of
  ``test_then``: by default the X>M pairs, since every sorting plan ends with a move), so that a
  test's first image and what each short sequence does there are on record, and the evaluate stage
  knows what was possible at each test. Learning must not use them (``split = "test"``).

Every action is executed with ``motor_noise`` on its target, so no two robots have the same
experience (section 5.4: "different robots will have different experiences with objects during
the exploration phase"). Training and test draw from two streams of the robot's seed, so a change
to one leaves the other as it was.

Every executed action is one episode: image before and after, the belief before and after
(Table 2), the object colour and the colour detected in the image before the action (the
object-information units), the action and its IK result, the object pose before and after, the
object's place as the image after the action shows it, and the outcome, one of
:data:`~mindseye.vocab.OUTCOMES`, judged from the object's poses by :func:`mindseye.events.judge_fetch`.
``parent_episode`` links a step to the step before it, and ``sequence`` spells the path from Init
(``PR>AR>ML``).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from mindseye.collect.control.ik import execute_action
from mindseye.collect.control.motor_noise import target_noise
from mindseye.collect.exploration.base import Exploration, register_exploration, shard_writer
from mindseye.collect.sim.fetch_sort import ARM_JOINTS, FetchScene
from mindseye.config.collect import CollectConfig, PCMapConfig, SortingConfig
from mindseye.dataset.writer import EpisodeRecorder
from mindseye.errors import SimulationError
from mindseye.events import judge_fetch, perceive_fetch
from mindseye.runtime.seeds import FETCH_SPLIT, fetch_robot_seeds, keyed_rng
from mindseye.vocab import ACTIONS, COLORS, INIT, Color

__all__ = ["Robot", "Task", "centre_placement", "explore_robot", "plan_robots", "robot_tasks", "run_robot"]

log = logging.getLogger("mindseye")

TRAIN, TEST = "train", "test"


class Robot(NamedTuple):
    index: int  # type: ignore[assignment]  # shadows tuple.index; tests and collect/stage.py read robot.index
    seed: np.random.SeedSequence


class Task(NamedTuple):
    """One test task of a robot: where the object is and its colour."""

    number: int  # the task's place among the robot's tests, from 0 (not ``index``: that is tuple.index)
    color: Color
    position: np.ndarray  # (2,) x, y


def robot_tasks(scene: FetchScene, cfg: SortingConfig, rng: np.random.Generator) -> list[Task]:
    """The robot's ``cfg.test_positions`` test tasks: uniform positions, colours alternating."""
    return [Task(k, COLORS[k % len(COLORS)], scene.sample_position(rng)) for k in range(cfg.test_positions)]


def centre_placement(cfg: SortingConfig, rng: np.random.Generator) -> np.ndarray:
    """Where the object lands when it is put at the centre: ``placement_noise`` around it (2,),
    kept inside the placement area."""
    c, h = np.asarray(cfg.scene.placement_center, float), np.asarray(cfg.scene.placement_half_extents, float)
    return np.clip(c + rng.normal(0.0, cfg.placement_noise, 2), c - h, c + h)


@dataclass
class _Explorer:
    scene: FetchScene
    cfg: SortingConfig
    pc: PCMapConfig
    begin: Callable[..., EpisodeRecorder]
    rng: np.random.Generator  # motor noise of the phase being explored
    split: str = TRAIN
    test_task: int = -1

    def __post_init__(self) -> None:
        self.camera = self.scene.camera_model()  # the head camera does not move

    def step(
        self,
        action: str,
        color: str,
        position: np.ndarray,
        belief: str,
        previous: np.ndarray | None,
        sequence: str,
        parent: int,
        kind: str,
    ) -> tuple[int, str, np.ndarray | None, bool]:
        """Execute one action from the current state and log it; returns (episode id, belief after,
        target, ok)."""
        s, cfg = self.scene, self.cfg
        goal = cfg.goals.get(color, "")
        path = f"{sequence}>{action}" if sequence else action
        rec = self.begin(
            phase=kind,
            split=self.split,
            test_task=self.test_task,
            color=color,
            object_x=float(position[0]),
            object_y=float(position[1]),
            belief=belief,
            action=action,
            sequence=path,
            depth=path.count(">") + 1,
            parent_episode=parent,
            goal=goal,
        )
        t0 = s.time
        before = s.object_pose()
        image_before = s.render()
        rec.image(0.0, image_before)
        rec.joint_state(0.0, ARM_JOINTS, s.arm_qpos(), s.arm_qvel(), s.data.ctrl[s.arm_actuators])
        rec.poses(0.0, {"object": before, "gripper": s.gripper_pose()})
        noise = target_noise(cfg.motor_noise, self.rng)
        try:
            out = execute_action(s, action, previous, cfg.actions, noise)
        except SimulationError as exc:
            row = rec.end("failed", failed=True, error=str(exc), belief_after="", reached=False)
            return row["episode_id"], "", None, False
        t = s.time - t0
        after = out.object_after
        judged = judge_fetch(before.position, after.position, goal, cfg)
        rec.record(
            "action",
            0.0,
            {
                "kind": "ik",
                "action": action,
                "target": out.target if noise is None else out.target + noise,  # where the arm was sent
                "reached": out.ik.reached,
                "position_error": out.ik.position_error,
                "q": out.ik.q,
                "belief_before": belief,
                "belief_after": out.belief,
            },
        )
        image_after = s.render()
        rec.image(t, image_after)
        rec.joint_state(t, ARM_JOINTS, s.arm_qpos(), s.arm_qvel(), s.data.ctrl[s.arm_actuators])
        rec.poses(t, {"object": after, "gripper": s.gripper_pose()})
        d = after.position - before.position
        rec.record(
            "outcome", t, {"label": judged.label, "object_displacement": d, "goal": goal, "goal_reached": judged.goal_reached}
        )
        seen = perceive_fetch(image_before, image_after, self.camera, cfg, self.pc)
        nan = float("nan")
        row = rec.end(
            judged.label,
            belief_after=out.belief,
            reached=bool(out.ik.reached),
            position_error=float(out.ik.position_error),
            object_dx=float(d[0]),
            object_dy=float(d[1]),
            object_after_x=float(after.position[0]),
            object_after_y=float(after.position[1]),
            goal_reached=judged.goal_reached,
            detected_color=seen.color,
            seen_after_x=nan if seen.after is None else float(seen.after.xy[0]),
            seen_after_y=nan if seen.after is None else float(seen.after.xy[1]),
        )
        return row["episode_id"], out.belief, out.target, True

    def tree(self, color: str, position: np.ndarray, depth: int, then: Sequence[str] = ()) -> None:
        """Every sequence up to ``depth`` actions from the current (Init) state, each prefix once: every
        action first, then the actions of ``then`` (every action when empty)."""
        # (state, belief, previous target, sequence, parent episode) of each prefix to extend
        frontier: list[tuple[np.ndarray, str, np.ndarray | None, str, int]] = [(self.scene.get_state(), INIT, None, "", -1)]
        for level in range(depth):
            nxt = []
            for state, belief, previous, sequence, parent in frontier:
                for action in ACTIONS if level == 0 or not then else then:
                    self.scene.set_state(state)
                    episode, belief2, target, ok = self.step(
                        action, color, position, belief, previous, sequence, parent, "exhaustive"
                    )
                    if ok and self.scene.object_on_table():
                        path = f"{sequence}>{action}" if sequence else action
                        nxt.append((self.scene.get_state(), belief2, target, path, episode))
            frontier = nxt

    def random(self, color: str, position: np.ndarray, rng: np.random.Generator) -> None:
        belief, previous, sequence, parent = INIT, None, "", -1
        for _ in range(self.cfg.random_length):
            action = str(rng.choice(ACTIONS))
            parent, belief, previous, ok = self.step(action, color, position, belief, previous, sequence, parent, "random")
            sequence = f"{sequence}>{action}" if sequence else action
            if not ok or not self.scene.object_on_table():
                break


def explore_robot(
    scene: FetchScene,
    cfg: SortingConfig,
    robot: Robot,
    begin: Callable[..., EpisodeRecorder],
    pc: PCMapConfig,
) -> None:
    """All one robot tries: training at the centre for both colours, then its test tasks (``pc``:
    the colour filter the robot sees with)."""
    # Two keyed streams of the robot's seed, so exploring the same robot twice gives the same data.
    train_rng, test_rng = keyed_rng(robot.seed, FETCH_SPLIT["train"]), keyed_rng(robot.seed, FETCH_SPLIT["test"])
    explorer = _Explorer(scene, cfg, pc, begin, train_rng)
    for color in COLORS:
        position = centre_placement(cfg, train_rng)
        log.info("robot %d: training, %s object at (%.3f, %.3f)", robot.index, color, *position)
        scene.reset(color, position)
        explorer.tree(color, position, cfg.exhaustive_depth)
        for _ in range(cfg.random_sequences):
            position = centre_placement(cfg, train_rng)
            scene.reset(color, position)
            explorer.random(color, position, train_rng)
    explorer.split, explorer.rng = TEST, test_rng
    for task in robot_tasks(scene, cfg, test_rng):
        log.info("robot %d: test %d, %s object at (%.3f, %.3f)", robot.index, task.number, task.color, *task.position)
        explorer.test_task = task.number
        scene.reset(task.color, task.position)
        explorer.tree(task.color, task.position, cfg.test_depth, cfg.test_then)


def plan_robots(cfg: CollectConfig, seed: int) -> list[Robot]:
    # A different stream from the infants' (entropy (seed, 1)), so adding infants changes no robot.
    return [Robot(i, s) for i, s in enumerate(fetch_robot_seeds(seed, cfg.fetch_sort.robots))]


def run_robot(cfg: CollectConfig, robot: Robot, folder: Path, tick: Callable[[], None] | None) -> dict[str, list[dict]]:
    """Worker task: one Fetch scene, one robot's shards (it has no side tables)."""
    scene = FetchScene(cfg.fetch_sort.scene)
    writer = shard_writer(cfg, folder, "fetch_sort", robot.index, tick, scene.camera_model(), skill="ik")
    try:
        explore_robot(scene, cfg.fetch_sort, robot, writer.begin_episode, cfg.pc_map)
    finally:
        writer.close()
        scene.close()
    return {}


register_exploration(Exploration("fetch_sort", "robots", plan_robots, run_robot))
