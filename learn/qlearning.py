"""Q-learning (equation 3) on a linear map from the situation to the PMC neurons, pure numpy.

``Q(s, a) = W[a] . x(s)``; after choosing a in s and reaching s' with reward r, only the chosen
neuron's weights move:

    W[a] += eta * (r + gamma * max_a' Q(s', a') - Q(s, a)) * x(s)

(the standard target; the paper prints ``r - gamma max Q``, read as a typo: with a minus, a reward
one step ahead would lower the value of the step before it). At the goal the target is r alone.

The paper's eta = 1e-4 multiplies the inputs, so the change of Q per update is eta * delta * |x|^2,
which grows with the number of map cells: :func:`features` scales the map part of x by
sqrt(reference_cells / cells), so |x|^2 of a map is the same at any PC resolution (the area its
objects cover times the reference cells), and the effective step with it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mindseye.config.learn import QConfig

__all__ = ["LinearQ", "features", "map_scale"]


def map_scale(height: int, width: int, cfg: QConfig) -> float:
    """The factor on a PC map of height x width cells per channel that keeps |x|^2 resolution-free."""
    return float(np.sqrt(cfg.reference_cells / (height * width)))


def features(pc: np.ndarray, cfg: QConfig, extra: np.ndarray | None = None) -> np.ndarray:
    """The Q-learner's input: the flattened PC map (C, H, W), scaled (:func:`map_scale`), then
    ``extra`` units (the Fetch's beliefs and object information) as they are."""
    pc = np.asarray(pc, float)
    x = pc.ravel() * map_scale(pc.shape[-2], pc.shape[-1], cfg)
    return x if extra is None else np.concatenate([x, np.asarray(extra, float)])


@dataclass
class LinearQ:
    n_actions: int
    dim: int
    cfg: QConfig = field(default_factory=QConfig)
    w: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.w = np.zeros((self.n_actions, self.dim))

    def values(self, x: np.ndarray) -> np.ndarray:
        return self.w @ x

    def update(
        self, x: np.ndarray, action: int, reward: float, x_next: np.ndarray | None, allowed: np.ndarray | None = None
    ) -> float:
        """One step of equation 3 (``allowed``: the neurons that can win in s'); ``x_next`` is None at
        the goal, where the target is the reward alone. Returns the TD error."""
        future = 0.0
        if x_next is not None:
            q_next = self.values(x_next)
            if allowed is not None:
                q_next = q_next[allowed]
            future = float(q_next.max()) if q_next.size else 0.0
        delta = reward + self.cfg.gamma * future - float(self.w[action] @ x)
        self.w[action] += self.cfg.eta * delta * x
        return delta
