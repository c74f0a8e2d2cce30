"""PI^BB (section 3.4): the weighting formula and convergence on a known quadratic cost."""

from __future__ import annotations

import numpy as np
import pytest

from mindseye.collect.control.pibb import PIBBConfig, SearchDistribution, costs_to_weights, optimize, update


def test_weights_match_the_formula():
    costs = np.array([3.0, 1.0, 2.0, 5.0])
    w = costs_to_weights(costs, h=10.0)
    raw = np.exp(-10.0 * (costs - 1.0) / 4.0)
    np.testing.assert_allclose(w, raw / raw.sum())
    assert w.argmax() == 1 and w.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(costs_to_weights(np.full(5, 2.5), h=10.0), np.full(5, 0.2))


def test_update_is_the_weighted_mean_and_decays_exploration():
    samples = np.array([[0.0, 0.0], [2.0, 4.0]])
    dist = update(SearchDistribution(np.zeros(2), np.ones(2)), samples, np.array([1.0, 1.0]), PIBBConfig(decay=0.5))
    np.testing.assert_allclose(dist.mean, [1.0, 2.0])
    np.testing.assert_allclose(dist.std, [0.5, 0.5])


def _quadratic(target: np.ndarray):
    def evaluate(theta, k, i):
        cost = float(np.sum((theta - target) ** 2))
        return cost, False

    return evaluate


def test_converges_on_a_quadratic_cost():
    target = np.array([1.0, -2.0, 0.5, 3.0])
    cfg = PIBBConfig(n_samples=10, max_updates=40, decay=0.95)
    mean_costs = []
    for seed in range(20):
        dist, history = optimize(
            _quadratic(target), SearchDistribution(np.zeros(4), np.ones(4)), cfg, np.random.default_rng(seed)
        )
        mean_costs.append([h.mean_cost for h in history])
        assert np.linalg.norm(dist.mean - target) < 0.15 * np.linalg.norm(target)
    curve = np.mean(mean_costs, axis=0)
    # In expectation the cost falls monotonically (averaged over 20 runs, checked in blocks of 5 updates).
    blocks = curve[: 40 // 5 * 5].reshape(-1, 5).mean(axis=1)
    assert (np.diff(blocks) < 0).all()
    assert curve[-1] < 0.02 * curve[0]


def test_stops_when_the_mean_is_good_enough():
    target = np.array([0.5, 0.5])

    def evaluate(theta, k, i):
        cost = float(np.sum((theta - target) ** 2))
        return cost, cost < 0.05

    dist, history = optimize(
        evaluate, SearchDistribution(np.zeros(2), np.full(2, 0.5)), PIBBConfig(max_updates=50), np.random.default_rng(1)
    )
    assert history[-1].done and len(history) < 50
    assert history[-1].mean_cost < 0.05 and all(not h.done for h in history[:-1])
    assert np.mean(history[-1].costs < 0.05) >= 0.5  # half the samples around the final mean succeed too
    assert history[0].samples.shape == (10, 2) and history[0].costs.shape == (10,)


@pytest.mark.parametrize(("sample_success", "updates"), [(0.0, 1), (0.5, 3), (1.0, 4)])
def test_the_samples_must_succeed_as_well_as_the_mean(sample_success, updates):
    """Scripted successes: the mean always succeeds; 2, 4, 6 then 10 of the 10 samples do per update."""
    succeeding = {0: 2, 1: 4, 2: 6, 3: 10}

    def evaluate(theta, k, i):
        return 0.0, i < 0 or i < succeeding[k]

    cfg = PIBBConfig(max_updates=4, sample_success=sample_success)
    _, history = optimize(evaluate, SearchDistribution(np.zeros(2), np.ones(2)), cfg, np.random.default_rng(0))
    assert len(history) == updates and history[-1].done
