"""Experiment 2's exploration: sensorimotor experience of the Fetch robots (section 5), action
sequences from Init.

For every simulated robot, object colour and object position (the placement centre, where the paper
trains, and random test positions), the robot tries

* every action sequence up to ``exhaustive_depth`` actions from Init (a tree: each prefix is
  executed once and its end state branched, so no prefix is replayed), and
* ``random_sequences`` random sequences of ``random_length`` actions.

Every executed action is one episode: image before and after, the belief before and after
(Table 2), the object colour (the object-information units), the action and its IK result, the
object pose before and after, and the outcome, one of :data:`~mindseye.vocab.OUTCOMES`, judged from
the object's poses by :func:`mindseye.events.judge_fetch`. ``parent_episode`` links a
step to the step before it, and ``sequence`` spells the path from Init (``PR>AR>ML``).
"""

from __future__ import annotations

import itertools
import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from mindseye.collect.control.ik import execute_action
from mindseye.collect.experiments.base import Experiment, register_experiment, shard_writer
from mindseye.collect.sim.fetch_sort import ARM_JOINTS, FetchScene
from mindseye.config.collect import CollectConfig, SortingConfig
from mindseye.dataset.writer import EpisodeRecorder
from mindseye.errors import SimulationError
from mindseye.events import judge_fetch
from mindseye.vocab import ACTIONS, COLORS, INIT

__all__ = ["Robot", "explore_robot", "plan_robots", "run_robot"]

log = logging.getLogger("mindseye")


class Robot(NamedTuple):
    index: int
    seed: np.random.SeedSequence


@dataclass
class _Explorer:
    scene: FetchScene
    cfg: SortingConfig
    begin: Callable[..., EpisodeRecorder]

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
        rec.image(0.0, s.render())
        rec.joint_state(0.0, ARM_JOINTS, s.arm_qpos(), s.arm_qvel(), s.data.ctrl[s.arm_actuators])
        rec.poses(0.0, {"object": before, "gripper": s.gripper_pose()})
        try:
            out = execute_action(s, action, previous, cfg.actions)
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
                "target": out.target,
                "reached": out.ik.reached,
                "position_error": out.ik.position_error,
                "q": out.ik.q,
                "belief_before": belief,
                "belief_after": out.belief,
            },
        )
        rec.image(t, s.render())
        rec.joint_state(t, ARM_JOINTS, s.arm_qpos(), s.arm_qvel(), s.data.ctrl[s.arm_actuators])
        rec.poses(t, {"object": after, "gripper": s.gripper_pose()})
        d = after.position - before.position
        rec.record(
            "outcome", t, {"label": judged.label, "object_displacement": d, "goal": goal, "goal_reached": judged.goal_reached}
        )
        row = rec.end(
            judged.label,
            belief_after=out.belief,
            reached=bool(out.ik.reached),
            position_error=float(out.ik.position_error),
            object_dx=float(d[0]),
            object_dy=float(d[1]),
            goal_reached=judged.goal_reached,
        )
        return row["episode_id"], out.belief, out.target, True

    def tree(self, color: str, position: np.ndarray, depth: int) -> None:
        """Every sequence up to ``depth`` actions from the current (Init) state, each prefix once."""
        frontier = [(self.scene.get_state(), INIT, None, "", -1)]
        for _ in range(depth):
            nxt = []
            for state, belief, previous, sequence, parent in frontier:
                for action in ACTIONS:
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


def explore_robot(scene: FetchScene, cfg: SortingConfig, robot: Robot, begin: Callable[..., EpisodeRecorder]) -> None:
    """All the sequences one robot tries, for both colours, at the centre and random positions."""
    rng = np.random.default_rng(robot.seed)
    explorer = _Explorer(scene, cfg, begin)
    positions = [np.asarray(cfg.scene.placement_center, float)] + [
        scene.sample_position(rng) for _ in range(cfg.random_positions)
    ]
    for color, position in itertools.product(COLORS, positions):
        log.info("robot %d: %s object at (%.3f, %.3f)", robot.index, color, *position)
        scene.reset(color, position)
        explorer.tree(color, position, cfg.exhaustive_depth)
        for _ in range(cfg.random_sequences):
            scene.reset(color, position)
            explorer.random(color, position, rng)


def plan_robots(cfg: CollectConfig, seed: int) -> list[Robot]:
    # A different stream from the infants' (entropy (seed, 1)), so adding infants changes no robot.
    return [Robot(i, s) for i, s in enumerate(np.random.SeedSequence([seed, 1]).spawn(cfg.fetch_sort.robots))]


def run_robot(cfg: CollectConfig, robot: Robot, folder: Path, tick: Callable[[], None] | None) -> dict[str, list[dict]]:
    """Worker task: one Fetch scene, one robot's shards (it has no side tables)."""
    scene = FetchScene(cfg.fetch_sort.scene)
    writer = shard_writer(cfg, folder, "fetch_sort", robot.index, tick, scene.camera_model(), skill="ik")
    try:
        explore_robot(scene, cfg.fetch_sort, robot, writer.begin_episode)
    finally:
        writer.close()
        scene.close()
    return {}


register_experiment(Experiment("fetch_sort", "robots", plan_robots, run_robot))
