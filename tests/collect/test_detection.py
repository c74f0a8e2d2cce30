"""The HIP detectors against the physics on real 320x240 rollouts whose events are known.

Each rollout is a DMP with no shape (a straight, critically damped reach) from a posture to a goal
near another posture; what it does to the toy follows from the geometry (from the large gap, right
of the toy, a reach to the small gap's goal sweeps the blade through the toy to its left: west) and
is checked on the physics first, so that the detectors are then judged on a known event.
"""

from __future__ import annotations

import numpy as np
import pytest

from mindseye.collect.exploration.icub_tool import Infant, RolloutContext, rollout
from mindseye.collect.sim.icub_tool import POSTURES
from mindseye.config.collect import CollectConfig
from mindseye.dataset.writer import RotatingShardWriter

pytestmark = pytest.mark.slow

YAW = (0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0)  # shoulder yaw: the blade swings to the robot's left
STILL = (0.0,) * 7
# Found by a search over straight reaches between the postures. A contact outcome on an edge flips
# between CPUs (MuJoCo's floating point differs with the instruction set), so every case must keep its
# event when its goals are perturbed (EDGE_PROBES below): each caused its event in 9 of 9 reaches with
# goals perturbed by 0.02 rad. A touch from the large gap (YAW) was dropped: 6 of 9.
NORTH = (-0.44, 0.0, 0.02, 0.24, 0.0, 0.0, 0.0)  # toward the far posture, the arm raised: the blade pushes the toy away
SOUTH = (0.56, 0.0, 0.36, 0.3, 0.0, 0.0, 0.0)  # arm lowered onto the toy's back, a short drag toward the robot
CASES = [
    ("large_gap", "small_gap", STILL, "west"),  # the blade, right of the toy, sweeps through it to its left
    ("tool_behind_toy", "tool_behind_toy", YAW, "west"),
    ("small_gap", "large_gap", STILL, "east"),  # ... and from its left to its right
    ("small_gap", "tool_behind_toy", STILL, "east"),
    ("tool_behind_toy", "small_gap", YAW, "pull"),  # the blade, behind the toy, drags it into reach
    ("larger_gap", "small_gap", YAW, "pull"),  # a straight reach to the same goal from far sweeps behind it
    ("small_gap", "larger_gap", NORTH, "north"),
    ("tool_behind_toy", "large_gap", SOUTH, "south"),
    ("tool_behind_toy", "large_gap", YAW, "touch"),
    ("larger_gap", "larger_gap", STILL, "none"),
    ("large_gap", "larger_gap", STILL, "none"),
]


# Goal perturbations (rad) every case must survive: its physics outcome is then not on an edge, so a
# machine whose floating point differs does not flip it.
EDGE_PROBES = np.random.default_rng(0).normal(0.0, 0.02, (3, 7))


@pytest.fixture(scope="module")
def context(full_scene, tmp_path_factory):
    c = CollectConfig()
    writer = RotatingShardWriter(
        tmp_path_factory.mktemp("det"), "icub_tool", 0, "png", 100, 0, 1000, camera=full_scene.camera_model()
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
    for delta in EDGE_PROBES:  # and the case is away from its event's edge
        context.scene.reset(start)
        theta = np.r_[np.array(POSTURES[goal]) + offset + delta, np.zeros(28)]
        assert rollout(context, theta, 0, None, {"phase": "babbling", "posture": start}).true == event, delta
