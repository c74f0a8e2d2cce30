"""Infants and their skills, without a simulator: events per infant, PI^BB refinement and binding."""

from __future__ import annotations

import numpy as np
import pytest

from mindseye.collect.experiments.icub_tool import RolloutResult, Skill, bind, frame_schedule, plan_infants, refine
from mindseye.config.collect import CollectConfig, ExplorationConfig, InfantsConfig, PIBBConfig
from mindseye.vocab import EVENTS


def test_infants_always_detect_pull_and_touch():
    infants = plan_infants(CollectConfig(infants=InfantsConfig(n_events=(2, 3, 4, 5, 6, 6))), seed=0)
    for infant, n in zip(infants, (2, 3, 4, 5, 6, 6)):
        assert len(infant.events) == n and infant.events[:2] == ("pull", "touch")
        assert set(infant.events) <= set(EVENTS)
    assert infants[4].events == infants[5].events  # all six either way
    again = plan_infants(CollectConfig(infants=InfantsConfig(n_events=(2, 3, 4, 5, 6, 6))), seed=0)
    assert [i.events for i in again] == [i.events for i in infants]


@pytest.mark.parametrize(
    ("rate", "frames"),
    [(0.0, 2), (10.0, 21), (4.0, 9), (50.0, 101), (1000.0, 101)],  # 2 s at 50 Hz control: 101 steps
)
def test_frame_schedule_counts(rate, frames):
    times = np.arange(101) * 0.02
    take = frame_schedule(times, rate)
    assert take[0] and take[-1] and take.sum() == frames


class ScriptedRolls:
    """Rollouts whose results are scripted by the mean's update number (a test double for the scene)."""

    def __init__(self, mean_results: list[tuple[str, float]]):
        self.mean_results = mean_results
        self.thetas: list[np.ndarray] = []

    def __call__(self, theta, target, meta):
        self.thetas.append(np.array(theta))
        if meta["pibb_sample"] < 0:
            seen, reward = self.mean_results[meta["pibb_update"]]
            return RolloutResult(len(self.thetas), seen, seen, reward, False)
        return RolloutResult(len(self.thetas), "none", "none", -float(np.sum(theta**2)), False)


PIBB = PIBBConfig(n_samples=4, max_updates=3)
EX = ExplorationConfig()


def test_the_bound_skill_is_the_final_pibb_mean():
    rolls = ScriptedRolls([("touch", 0.5), ("pull", 1.3), ("pull", 2.0)])  # success at the second update
    skill = refine(rolls, np.ones(35), "pull", "small_gap", PIBB, EX, np.random.default_rng(0))
    assert skill.event == "pull" and skill.converged and skill.updates == 2 and skill.reward == 1.3
    np.testing.assert_array_equal(skill.theta, rolls.thetas[-1])  # the mean whose rollout was judged last
    bound = bind(skill, ("pull", "touch"), [])
    assert bound.neuron == 0 and bound.theta is skill.theta


def test_a_refinement_ending_on_another_event_binds_that_event():
    rolls = ScriptedRolls([("none", 0.2), ("none", 0.4), ("touch", 0.9)])  # out of updates, mean touches
    skill = refine(rolls, np.ones(35), "pull", "small_gap", PIBB, EX, np.random.default_rng(0))
    assert not skill.converged and skill.target == "pull" and skill.event == "touch" and skill.updates == 3
    earlier = [Skill(0, "pull", "pull", np.zeros(35), "small_gap", 1, 1.5, True)]
    assert bind(skill, ("pull", "touch"), earlier).neuron == 1


@pytest.mark.parametrize("last", ["none", "lost", "west"])  # nothing, or an event this infant cannot detect
def test_a_refinement_ending_on_no_detectable_event_binds_nothing(last):
    rolls = ScriptedRolls([("none", 0.1), ("none", 0.2), (last, 0.3)])
    skill = refine(rolls, np.ones(35), "pull", "small_gap", PIBB, EX, np.random.default_rng(0))
    assert bind(skill, ("pull", "touch"), []) is None
