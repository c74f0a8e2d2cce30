"""PI^BB: black-box policy improvement with path integrals (Stulp & Sigaud), paper section 3.4.

One update: draw K parameter vectors from a Gaussian search distribution around the mean, roll
each out, turn their costs into weights with

    w_k = exp(-h (J_k - J_min) / (J_max - J_min))      (uniform when all costs are equal)

normalised to sum 1, move the mean to the weighted average of the samples, and shrink the
exploration by ``decay``. :func:`optimize` loops sample -> evaluate -> update -> record until the
mean's own rollout is good enough or the number of updates runs out.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from mindseye.config.collect import PIBBConfig

__all__ = ["PIBBConfig", "PIBBRecord", "SearchDistribution", "costs_to_weights", "optimize", "sample", "update"]


class SearchDistribution(NamedTuple):
    mean: np.ndarray  # (D,)
    std: np.ndarray  # (D,) diagonal exploration


def costs_to_weights(costs: np.ndarray, h: float) -> np.ndarray:
    """PI^BB weights (K,) of costs (K,), summing to 1; uniform if all costs are equal."""
    costs = np.asarray(costs, dtype=float)
    span = costs.max() - costs.min()
    if span <= 0.0:
        return np.full(costs.shape, 1.0 / costs.size)
    w = np.exp(-h * (costs - costs.min()) / span)
    return w / w.sum()


def sample(dist: SearchDistribution, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, D) samples of the search distribution."""
    return dist.mean + rng.standard_normal((n, dist.mean.size)) * dist.std


def update(dist: SearchDistribution, samples: np.ndarray, costs: np.ndarray, cfg: PIBBConfig) -> SearchDistribution:
    """Reward-weighted averaging of the samples; exploration decays by ``cfg.decay``."""
    w = costs_to_weights(costs, cfg.eliteness)
    return SearchDistribution(w @ samples, dist.std * cfg.decay)


class PIBBRecord(NamedTuple):
    update: int  # k, 0-based
    samples: np.ndarray  # (K, D)
    costs: np.ndarray  # (K,)
    mean_cost: float  # cost of the updated mean's rollout
    done: bool


def optimize(
    evaluate: Callable[[np.ndarray, int, int], tuple[float, bool]],
    dist: SearchDistribution,
    cfg: PIBBConfig,
    rng: np.random.Generator,
) -> tuple[SearchDistribution, list[PIBBRecord]]:
    """Run PI^BB updates.

    ``evaluate(theta, update, sample)`` rolls ``theta`` out and returns (cost, success); ``sample``
    is the sample index, or -1 for the mean's own rollout after an update. The loop stops when the
    mean succeeds (the paper's "an action based on the new mean parameters gains enough reward") and
    at least ``cfg.sample_success`` of the update's samples succeeded too: most of the movements the
    update averaged (drawn around the previous mean) caused the event as well, so the new mean does
    not sit at the edge of success.
    """
    history: list[PIBBRecord] = []
    for k in range(cfg.max_updates):
        thetas = sample(dist, cfg.n_samples, rng)
        results = [evaluate(theta, k, i) for i, theta in enumerate(thetas)]
        costs = np.array([c for c, _ in results])
        dist = update(dist, thetas, costs, cfg)
        mean_cost, mean_ok = evaluate(dist.mean, k, -1)
        done = bool(mean_ok and np.mean([ok for _, ok in results]) >= cfg.sample_success)
        history.append(PIBBRecord(k, thetas, costs, mean_cost, done))
        if done:
            break
    return dist, history
