"""A skill PI^BB accepts under the experience phase's motor noise works when it is replayed under
fresh draws of that noise, as the evaluate stage plays it (real 320x240 rollouts)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mindseye.collect.control.motor_noise import dmp_noise
from mindseye.collect.exploration.icub_tool import (
    Infant,
    RolloutContext,
    refine,
    rollout,
)
from mindseye.collect.sim.icub_tool import POSTURES
from mindseye.config.collect import CollectConfig
from mindseye.dataset.writer import RotatingShardWriter

pytestmark = pytest.mark.slow

# A straight reach from the tool-behind-toy posture that pulls the toy into reach: the goal of the
# small-gap posture with the shoulder yawed 0.3 rad (tests/collect/test_detection.py checks the event).
START = "tool_behind_toy"
GOAL = np.array(POSTURES["small_gap"]) + (0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0)


@pytest.fixture(scope="module")
def context(full_scene, tmp_path_factory):
    c = CollectConfig()
    writer = RotatingShardWriter(
        tmp_path_factory.mktemp("noise"), "icub_tool", 0, "raw", 100, 0, 100, camera=full_scene.camera_model()
    )
    yield (
        c,
        RolloutContext(
            full_scene,
            c.dmp,
            c.exploration,
            c.events,
            c.pc_map,
            writer.begin_episode,
            Infant(0, ("pull", "touch"), np.random.SeedSequence(0)),
        ),
    )
    writer.close()


def test_a_skill_accepted_under_noise_succeeds_in_most_noisy_replays(context):
    c, ctx = context
    ex = c.exploration
    pibb = dataclasses.replace(c.pibb, max_updates=3)

    def roll(theta, target, meta):
        ctx.scene.reset(START)
        return rollout(ctx, theta, ex.search_image_rate, target, meta)

    def noise(k, i, r):
        return dmp_noise(ex, GOAL.size + 28, np.random.default_rng([1, k, i + 1, r]))

    skill = refine(roll, np.r_[GOAL, np.zeros(28)], "pull", START, pibb, ex, np.random.default_rng(0), noise)
    assert skill.converged and skill.event == "pull"  # accepted: most of its mean's noisy rollouts pulled

    replays = []
    for seed in range(5):  # fresh noise, none of it seen by the refinement
        ctx.scene.reset(START)
        theta = skill.theta + dmp_noise(ex, skill.theta.size, np.random.default_rng([2, seed]))
        replays.append(rollout(ctx, theta, 0.0, None, {"phase": "experience", "posture": START}).true)
    assert replays.count("pull") >= 4, replays  # the toy in reach and at rest
