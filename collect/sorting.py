"""Sensorimotor experience of the Fetch robots (paper section 5): action sequences from Init.

For every simulated robot, object colour and object position (the placement centre, where the paper
trains, and random test positions), the robot tries

* every action sequence up to ``exhaustive_depth`` actions from Init (a tree: each prefix is
  executed once and its end state branched, so no prefix is replayed), and
* ``random_sequences`` random sequences of ``random_length`` actions.

Every executed action is one episode: image before and after, the belief before and after
(Table 2), the object colour (the object-information units), the action and its IK result, the
object pose before and after, and the outcome, one of :data:`OUTCOMES`. ``parent_episode`` links a
step to the step before it, and ``sequence`` spells the path from Init (``PR>AR>ML``).
"""

from __future__ import annotations

import itertools
import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

import numpy as np

from collect.dataset import EpisodeRecorder
from collect.fetch_scene import ARM_JOINTS, COLORS, FetchScene, FetchSceneConfig
from collect.ik import ACTIONS, INIT, ActionConfig, execute_action
from collect.params import param
from collect.sim import SimulationError

__all__ = ["OUTCOMES", "Robot", "SortingConfig", "explore_robot", "outcome_label"]

log = logging.getLogger("mindseye")

OUTCOMES: tuple[str, ...] = ("moved_left", "moved_right", "not_moved", "knocked_off")


@dataclass(frozen=True)
class SortingConfig:
    """The Fetch experiment: scene, actions, what the robots try, and the users' goals."""

    scene: FetchSceneConfig = field(default_factory=FetchSceneConfig)
    actions: ActionConfig = field(default_factory=ActionConfig)
    robots: int = param(1, ge=1)
    random_positions: int = param(2, ge=0)  # test positions per colour, besides the centre
    exhaustive_depth: int = param(2, ge=0, le=4)  # every sequence up to this length from Init
    random_sequences: int = param(4, ge=0)  # per colour and position
    random_length: int = param(3, ge=1)
    moved_threshold: float = param(0.05, gt=0.0)  # m sideways: less is "not moved"
    goals: dict[str, Literal["left", "right"]] = field(default_factory=lambda: {"red": "left", "blue": "right"})

    def __post_init__(self) -> None:
        unknown = [c for c in self.goals if c not in COLORS]
        if unknown:
            raise ValueError(f"goals: unknown colour {unknown[0]!r} (expected some of: {', '.join(COLORS)})")


class Robot(NamedTuple):
    index: int
    seed: np.random.SeedSequence


def outcome_label(before: np.ndarray, after: np.ndarray, on_table: bool, threshold: float) -> str:
    """What an action did to the object: moved left (+y) or right, not moved, or knocked off."""
    if not on_table:
        return "knocked_off"
    dy = after[1] - before[1]
    if abs(dy) < threshold:
        return "not_moved"
    return "moved_left" if dy > 0 else "moved_right"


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
        label = outcome_label(before.position, after.position, s.object_on_table(), cfg.moved_threshold)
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
        reached_goal = (label == "moved_left" and goal == "left") or (label == "moved_right" and goal == "right")
        rec.record("outcome", t, {"label": label, "object_displacement": d, "goal": goal, "goal_reached": reached_goal})
        row = rec.end(
            label,
            belief_after=out.belief,
            reached=bool(out.ik.reached),
            position_error=float(out.ik.position_error),
            object_dx=float(d[0]),
            object_dy=float(d[1]),
            goal_reached=bool(reached_goal),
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
