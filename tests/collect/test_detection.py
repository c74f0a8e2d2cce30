"""The HIP detectors against the physics on real 320x240 rollouts whose events are known.

Each rollout is a DMP with no shape (a straight, critically damped reach) from a posture to a goal
near another posture; what it does to the toy follows from the geometry (a shoulder-yaw sweep of
+0.3 rad swings the blade to the robot's left through the toy: west) and is checked on the physics
first, so that the detectors are then judged on a known event.
"""

from __future__ import annotations

import numpy as np
import pytest

from mindseye.collect.experiments.icub_tool import Infant, RolloutContext, rollout
from mindseye.collect.sim.icub_tool import POSTURES
from mindseye.config.collect import CollectConfig
from mindseye.dataset.writer import RotatingShardWriter

pytestmark = pytest.mark.slow

YAW = (0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0)  # shoulder yaw: the blade swings to the robot's left
RIGHT = (0.0, 0.0, -0.3, 0.0, 0.0, 0.0, 0.0)  # ... and to its right
ELBOW = (0.0, 0.0, 0.0, 0.4, 0.0, 0.0, 0.0)  # the elbow bends: the blade comes back toward the robot
PITCH = (0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # the shoulder lowers the arm
STILL = (0.0,) * 7
CASES = [
    ("small_gap", "small_gap", YAW, "west"),
    ("large_gap", "large_gap", YAW, "west"),
    ("larger_gap", "small_gap", YAW, "west"),  # the far posture's blade sweeps in beside the toy
    ("tool_behind_toy", "tool_behind_toy", RIGHT, "east"),  # the handle, left of the toy, pushes it
    ("tool_behind_toy", "small_gap", YAW, "south"),  # the blade, behind the toy, drags it back a little
    ("tool_behind_toy", "large_gap", ELBOW, "pull"),  # ... and into reach
    ("tool_behind_toy", "larger_gap", ELBOW, "north"),
    ("tool_behind_toy", "small_gap", ELBOW, "touch"),
    ("small_gap", "tool_behind_toy", PITCH, "touch"),
    ("larger_gap", "larger_gap", STILL, "none"),
    ("large_gap", "larger_gap", STILL, "none"),
]


@pytest.fixture(scope="module")
def context(full_scene, tmp_path_factory):
    c = CollectConfig()
    writer = RotatingShardWriter(
        tmp_path_factory.mktemp("det"), "icub_tool", 0, "png", 100, 0, 100, camera=full_scene.camera_model()
    )
    infant = Infant(0, ("pull", "touch"), np.random.SeedSequence(0))
    yield RolloutContext(full_scene, c.dmp, c.exploration, c.events, c.pc_map, writer.begin_episode, infant)
    writer.close()


@pytest.mark.parametrize(("start", "goal", "offset", "event"), CASES)
def test_the_detectors_see_the_known_event(context, start, goal, offset, event):
    assert context.scene.cfg.image_width == 320
    context.scene.reset(start)
    theta = np.r_[np.array(POSTURES[goal]) + offset, np.zeros(28)]
    result = rollout(context, theta, context.exploration.experience_image_rate, None, {"phase": "babbling", "posture": start})
    assert result.true == event  # the physics did what the geometry says
    assert result.seen == event  # and the robot perceived it
