"""A test's choices: softmax over the PMC activation, never an unbound neuron, no learning."""

from __future__ import annotations

import numpy as np

from mindseye.config.learn import ChoiceConfig, QConfig
from mindseye.learn.imagined_world import Layout, trial
from mindseye.learn.qlearning import LinearQ

LAYOUT = Layout(1, 2, 2)


class _Counting:
    """A world that never reaches the goal and counts which actions it was asked for."""

    def __init__(self, n: int) -> None:
        self.counts = np.zeros(n, int)

    def step(self, situation, action):
        self.counts[action] += 1
        return situation, 0.0


def test_a_neuron_with_no_bound_skill_is_never_chosen_however_active():
    q = LinearQ(4, LAYOUT.dim, QConfig())
    q.w[2] = 1e6  # neuron 2 is by far the most active ...
    allowed = np.array([True, True, False, True])  # ... but has no skill
    world, rng = _Counting(4), np.random.default_rng(0)
    for _ in range(300):
        trial(world, q, np.ones(LAYOUT.dim), LAYOUT, allowed, 3, ChoiceConfig(0.1), rng, update=False)
    assert world.counts[2] == 0
    assert world.counts[[0, 1, 3]].min() > 200  # the others share the 900 choices (equal activation)


def test_a_test_trial_leaves_q_unchanged_and_a_training_trial_does_not():
    class Goal:
        def step(self, situation, action):
            return situation, 1.0

    q = LinearQ(2, LAYOUT.dim, QConfig())
    allowed = np.ones(2, bool)
    trial(Goal(), q, np.ones(LAYOUT.dim), LAYOUT, allowed, 3, ChoiceConfig(0.1), np.random.default_rng(0), update=False)
    assert not q.w.any()
    trial(Goal(), q, np.ones(LAYOUT.dim), LAYOUT, allowed, 3, ChoiceConfig(0.1), np.random.default_rng(0))
    assert q.w.any()
