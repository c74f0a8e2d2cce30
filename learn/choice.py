"""The choice of the next PMC neuron: a softmax over its activation (section 4.5), pure numpy."""

from __future__ import annotations

import numpy as np

__all__ = ["choose", "softmax"]


def softmax(activation: np.ndarray, temperature: float, allowed: np.ndarray | None = None) -> np.ndarray:
    """Choice probabilities exp(a / T) / sum, over the ``allowed`` neurons only (the others 0:
    a neuron with no bound skill never wins)."""
    a = np.asarray(activation, float) / temperature
    mask = np.ones(a.shape, bool) if allowed is None else np.asarray(allowed, bool)
    if not mask.any():
        raise ValueError("no neuron can be chosen")
    z = np.where(mask, a - a[mask].max(), -np.inf)
    p = np.exp(z)
    return p / p.sum()


def choose(activation: np.ndarray, temperature: float, rng: np.random.Generator, allowed: np.ndarray | None = None) -> int:
    return int(rng.choice(len(activation), p=softmax(activation, temperature, allowed)))
