"""Infants and their skills, without a simulator: events per infant, PI^BB refinement and binding."""

from __future__ import annotations

import numpy as np
import pytest

from mindseye.collect.exploration.icub_tool import (
    RolloutResult,
    Skill,
    bind,
    derive_infants,
    frame_schedule,
    plan_infants,
    refine,
)
from mindseye.config.collect import CollectConfig, ExplorationConfig, InfantsConfig, PIBBConfig
from mindseye.runtime.seeds import keyed_rng
from mindseye.vocab import EVENTS


def test_explored_infants_detect_the_largest_group_and_derive_one_infant_per_group():
    cfg = CollectConfig(infants=InfantsConfig(explored=3, n_events=(2, 3, 4, 5, 6)))
    infants = plan_infants(cfg, seed=0)
    assert [i.index for i in infants] == [0, 1, 2]
    assert all(i.events[:2] == ("pull", "touch") and sorted(i.events) == sorted(EVENTS) for i in infants)
    skills = [Skill(n, e, e, np.zeros(35), "small_gap", 1, 1.5, True) for n, e in enumerate(("touch", "west", "pull", "north"))]
    rows = derive_infants(infants[1], skills, first_id=5)
    assert [r["infant"] for r in rows] == [5, 6, 7, 8, 9] and {r["individual"] for r in rows} == {1}
    for r, n in zip(rows, (2, 3, 4, 5, 6)):
        events = r["infant_events"].split(",")
        assert r["n_events"] == n == len(events) and events[:2] == ["pull", "touch"] and set(events) <= set(EVENTS)
        assert r["neurons"] == [s.neuron for s in skills if s.event in events]  # its skills, in the order found
    assert rows[0]["neurons"] == [0, 2] and rows[-1]["neurons"] == [0, 1, 2, 3]
    groups = [tuple(r["infant_events"] for r in derive_infants(i, skills, 0)) for i in infants]
    assert len(set(groups)) > 1  # each explored infant draws its own moves
    again = plan_infants(cfg, seed=0)
    assert [derive_infants(i, skills, 0) for i in again] == [derive_infants(i, skills, 0) for i in infants]


def test_a_smaller_largest_group_explores_fewer_events():
    (infant,) = plan_infants(CollectConfig(infants=InfantsConfig(explored=1, n_events=(2, 3))), seed=4)
    assert len(infant.events) == 3 and infant.events[:2] == ("pull", "touch")
    rows = derive_infants(infant, [], 0)
    assert [r["infant_events"] for r in rows] == ["pull,touch", ",".join(infant.events)]


def test_random_streams_are_keyed_by_step_not_by_draws_before():
    seed = np.random.SeedSequence(7).spawn(2)[1]
    a = keyed_rng(seed, 0, 5).normal(size=3)
    np.testing.assert_array_equal(a, keyed_rng(seed, 0, 5).normal(size=3))
    assert not np.allclose(a, keyed_rng(seed, 0, 6).normal(size=3)) and not np.allclose(a, keyed_rng(seed, 1, 5).normal(size=3))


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


PIBB = PIBBConfig(n_samples=4, max_updates=3, sample_success=0.0)  # the mean alone decides
EX = ExplorationConfig()


def test_the_bound_skill_is_the_final_pibb_mean():
    rolls = ScriptedRolls([("touch", 0.5), ("pull", 1.3), ("pull", 2.0)])  # success at the second update
    skill = refine(rolls, np.ones(35), "pull", "small_gap", PIBB, EX, np.random.default_rng(0))
    assert skill.event == "pull" and skill.converged and skill.updates == 2 and skill.reward == 1.3
    np.testing.assert_array_equal(skill.theta, rolls.thetas[-1])  # the mean whose rollout was judged last
    bound = bind(skill, ("pull", "touch"), [])
    assert bound.neuron == 0 and bound.theta is skill.theta


def test_a_refinement_ending_on_another_event_binds_nothing():
    rolls = ScriptedRolls([("none", 0.2), ("none", 0.4), ("touch", 0.9)])  # out of updates, the mean touches
    skill = refine(rolls, np.ones(35), "pull", "small_gap", PIBB, EX, np.random.default_rng(0))
    assert not skill.converged and skill.target == "pull" and skill.event == "touch" and skill.updates == 3
    assert bind(skill, ("pull", "touch"), []) is None


def test_an_owned_event_is_not_bound_twice():
    skill = Skill(-1, "pull", "pull", np.ones(35), "small_gap", 2, 1.5, True)
    earlier = [Skill(0, "touch", "touch", np.zeros(35), "small_gap", 1, 1.5, True)]
    assert bind(skill, ("pull", "touch"), earlier).neuron == 1
    assert bind(skill, ("pull", "touch"), [*earlier, skill._replace(neuron=1)]) is None


@pytest.mark.parametrize("last", ["none", "lost", "west"])  # nothing, or an event this infant cannot detect
def test_a_refinement_ending_on_no_detectable_event_binds_nothing(last):
    rolls = ScriptedRolls([("none", 0.1), ("none", 0.2), (last, 0.3)])
    skill = refine(rolls, np.ones(35), "pull", "small_gap", PIBB, EX, np.random.default_rng(0))
    assert bind(skill, ("pull", "touch"), []) is None


class MeanRolls(ScriptedRolls):
    """The mean's rollouts scripted one by one within an update (``mean_rollouts`` of them)."""

    def __init__(self, per_update: list[list[tuple[str, float]]]):
        super().__init__([])
        self.per_update = per_update
        self.metas: list[dict] = []

    def __call__(self, theta, target, meta):
        self.thetas.append(np.array(theta))
        self.metas.append(dict(meta))
        if meta["pibb_sample"] < 0:
            seen, reward = self.per_update[meta["pibb_update"]][meta["repeat"]]
            return RolloutResult(len(self.thetas), seen, seen, reward, False)
        return RolloutResult(len(self.thetas), "pull", "pull", 1.5, False)  # every sample succeeds


def test_the_mean_succeeds_when_most_of_its_rollouts_do():
    cfg = PIBBConfig(n_samples=4, max_updates=3, mean_rollouts=3, sample_success=0.5)
    one_of_three = [("pull", 1.5), ("none", 0.3), ("touch", 0.8)]
    two_of_three = [("pull", 1.5), ("touch", 0.8), ("pull", 1.3)]
    rolls = MeanRolls([one_of_three, two_of_three, two_of_three])
    skill = refine(rolls, np.ones(35), "pull", "small_gap", cfg, EX, np.random.default_rng(0))
    assert skill.converged and skill.updates == 2 and skill.event == "pull"
    assert skill.reward == pytest.approx((1.5 + 0.8 + 1.3) / 3)  # the mean of its last rollouts
    means = [m for m in rolls.metas if m["pibb_sample"] < 0]
    assert [(m["pibb_update"], m["repeat"]) for m in means] == [(0, 0), (0, 1), (0, 2), (1, 0), (1, 1), (1, 2)]
    # A mean most of whose rollouts cause another event is that event's, and binds nothing.
    rolls = MeanRolls([[("touch", 1.5), ("touch", 1.4), ("pull", 1.3)]] * 3)
    skill = refine(rolls, np.ones(35), "pull", "small_gap", cfg, EX, np.random.default_rng(0))
    assert not skill.converged and skill.event == "touch" and bind(skill, ("pull", "touch"), []) is None


def test_every_pibb_rollout_is_executed_with_its_own_motor_noise():
    cfg = PIBBConfig(n_samples=3, max_updates=2, mean_rollouts=2, sample_success=1.0)
    rolls = MeanRolls([[("none", 0.1)] * 2] * 2)
    keys = []

    def noise(k: int, i: int, r: int) -> np.ndarray:
        keys.append((k, i, r))
        return np.full(35, 1000.0 * len(keys))

    refine(rolls, np.zeros(35), "pull", "small_gap", cfg, EX, np.random.default_rng(0), noise)
    assert keys == [
        (0, 0, 0),
        (0, 1, 0),
        (0, 2, 0),
        (0, -1, 0),
        (0, -1, 1),
        (1, 0, 0),
        (1, 1, 0),
        (1, 2, 0),
        (1, -1, 0),
        (1, -1, 1),
    ]
    # PI^BB keeps the goals (pibb_goal_std 0): every goal drawn, and the mean's, is 0, so what was
    # executed is exactly its own noise; the update averaged the samples as drawn, not as executed.
    executed_goal = np.array([t[0] for t in rolls.thetas])
    np.testing.assert_array_equal(executed_goal, 1000.0 * np.arange(1, 11))
