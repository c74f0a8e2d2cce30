"""The convergence criterion of Q training: the greedy policy unchanged for ``patience`` cycles
after the first reward."""

from __future__ import annotations

import numpy as np
import pytest
from support import chain_imagery

from mindseye.config.learn import ChoiceConfig, QConfig
from mindseye.learn.convergence import greedy_policy, train_cycles
from mindseye.learn.imagined_world import PlanningWorld, trial
from mindseye.learn.qlearning import LinearQ


def _scripted(policies, rewards):
    """A training whose policy after cycle c is policies[c - 1] and whose reward is rewards[c - 1]."""
    q = LinearQ(1, 1)
    state = {"c": 0}

    def cycle(c):
        state["c"] = c
        q.w[0, 0] = c
        return rewards[c - 1]

    return q, cycle, lambda: policies[state["c"] - 1]


def test_it_converges_once_the_policy_holds_for_patience_cycles():
    policies = [(0,), (1,), (1,), (0,), (0,), (0,), (0,), (0,), (0,), (0,)]
    q, cycle, policy = _scripted(policies, [False, True] + [True] * 8)
    curve = train_cycles(cycle, q, policy, (1, 5, 10), patience=3, cap=10)
    # rewarded from cycle 2; the policy changes at 4 and then holds at 5, 6, 7
    assert curve.rewarded == 2 and curve.converged == 7
    assert curve.weights[0, 0] == 7 and sorted(curve.checkpoints) == [1, 5, 10]  # trained on to the cap
    assert curve.checkpoints[10][0, 0] == 10


def test_until_stops_at_convergence_once_the_curve_needs_no_more_cycles():
    policies = [(0,), (1,), (1,), (0,), (0,), (0,), (0,), (0,), (0,), (0,)]
    ran = []

    def run(until):
        q, cycle, policy = _scripted(policies, [False, True] + [True] * 8)
        counted = lambda c: ran.append(c) or cycle(c)  # noqa: E731
        return train_cycles(counted, q, policy, (1, 5, 9), patience=3, cap=10, until=until)

    curve = run(0)  # converged at 7: stops there, the checkpoint at 9 never reached
    assert curve.converged == 7 and ran[-1] == 7 and sorted(curve.checkpoints) == [1, 5]
    ran.clear()
    curve = run(9)  # a curve that needs cycle 9 trains on to it, and keeps the weights of cycle 7
    assert ran[-1] == 9 and curve.weights[0, 0] == 7 and sorted(curve.checkpoints) == [1, 5, 9]
    ran.clear()
    q, cycle, policy = _scripted([(c % 2,) for c in range(10)], [True] * 10)
    assert train_cycles(cycle, q, policy, (), patience=2, cap=10, until=0).converged is None  # never: the cap


def test_no_reward_no_convergence():
    q, cycle, policy = _scripted([(0,)] * 10, [False] * 10)
    curve = train_cycles(cycle, q, policy, (10,), patience=3, cap=10)
    assert curve.converged is None and curve.rewarded is None and curve.weights[0, 0] == 10


def test_a_policy_that_keeps_changing_does_not_converge():
    q, cycle, policy = _scripted([(c % 2,) for c in range(10)], [True] * 10)
    assert train_cycles(cycle, q, policy, (), patience=2, cap=10).converged is None
    with pytest.raises(ValueError):
        train_cycles(cycle, q, policy, (), patience=0, cap=10)


def test_planning_on_a_chain_converges_and_stops_changing():
    """The toy at cell 0, 1 or 2 of a 1x1x3 map; action 0 moves it on, action 1 does nothing; the
    goal is cell 2. With the normalised step the greedy policy (go, go) settles within 100 cycles."""
    layout, cells, im = chain_imagery()  # action 0 moves the toy one cell on, action 1 does nothing
    cfg = QConfig(input="blocks", step="normalised")
    q = LinearQ(2, layout.q_dim(cfg), cfg)
    world = PlanningWorld(im, lambda s: float(s[2] > 0.5))
    rng = np.random.default_rng(0)
    allowed = np.ones(2, bool)

    def cycle(c):
        return trial(world, q, cells[0], layout, allowed, 3, ChoiceConfig(temperature=0.1), rng).success

    curve = train_cycles(cycle, q, lambda: greedy_policy(q, layout, cells[:2], allowed, None), (100,), 5, 100)
    assert curve.converged is not None and curve.converged < 100
    q.w = curve.weights
    assert greedy_policy(q, layout, cells[:2], allowed, None) == (0, 0)
