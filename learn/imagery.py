"""The imagery connection (equation 2, supervised Kohonen), pure numpy: the mental image in PFC.1.

Equation 2 as printed links only the winning PMC neuron to PFC.1, so the image would depend on the
action alone. Here the image depends on the situation too: a unit is a pair (situation prototype k,
action a). The situation's winner is its nearest prototype (relative L1 distance); a situation
farther than ``new_situation`` from every prototype gets a prototype of its own (up to
``max_prototypes``), otherwise the winning prototype moves toward it by the same rule. Then only the
winning unit (k, a) moves toward the observed next situation s':

    w[k, a] += eta * a_win * (s' - w[k, a])

With ``eta * a_win = 1`` a unit holds the last next situation seen, below 1 a running average; above
1 it overshoots (w -> 2 s' - w for eta = 2, a_win = 1, the paper's values) and never settles, which
the config refuses. A unit starts holding the first next situation it sees (so that a unit seen
once is not a blend of a zero map and the truth).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mindseye.config.learn import ImageryConfig

__all__ = ["Imagery", "kohonen_step", "relative_distance"]


def kohonen_step(w: np.ndarray, target: np.ndarray, eta: float, a_win: float) -> np.ndarray:
    """Equation 2 for the winner: ``w + eta * a_win * (target - w)``."""
    return w + eta * a_win * (target - w)


def relative_distance(prototypes: np.ndarray, x: np.ndarray) -> np.ndarray:
    """L1 distance of x (D,) to each prototype (K, D), relative to the larger of their masses."""
    mass = np.maximum(np.abs(prototypes).sum(axis=1), np.abs(x).sum())
    return np.abs(prototypes - x).sum(axis=1) / np.maximum(mass, 1e-12)


@dataclass
class Imagery:
    """Prototypes of situations and, per (prototype, action), the imagined next situation."""

    n_actions: int
    dim: int
    cfg: ImageryConfig = field(default_factory=ImageryConfig)
    prototypes: np.ndarray = field(init=False)  # (K, D)
    images: np.ndarray = field(init=False)  # (K, A, D) imagined next situations
    trained: np.ndarray = field(init=False)  # (K, A) bool: the unit has seen a transition

    def __post_init__(self) -> None:
        self.prototypes = np.zeros((0, self.dim))
        self.images = np.zeros((0, self.n_actions, self.dim))
        self.trained = np.zeros((0, self.n_actions), bool)

    def winner(self, situation: np.ndarray) -> int:
        """The nearest prototype's index (-1 when there is none)."""
        if not len(self.prototypes):
            return -1
        return int(np.argmin(relative_distance(self.prototypes, situation)))

    def _learn_situation(self, s: np.ndarray) -> int:
        c = self.cfg
        if len(self.prototypes):
            d = relative_distance(self.prototypes, s)
            k = int(np.argmin(d))
            if d[k] <= c.new_situation or len(self.prototypes) >= c.max_prototypes:
                self.prototypes[k] = kohonen_step(self.prototypes[k], s, c.eta, c.winner_activation)
                return k
        self.prototypes = np.vstack([self.prototypes, s])
        self.images = np.concatenate([self.images, np.zeros((1, self.n_actions, self.dim))])
        self.trained = np.vstack([self.trained, np.zeros(self.n_actions, bool)])
        return len(self.prototypes) - 1

    def update(self, s: np.ndarray, action: int, s_next: np.ndarray) -> None:
        """Learn one transition (situation, action index, next situation)."""
        s, s_next = np.asarray(s, float), np.asarray(s_next, float)
        k = self._learn_situation(s)
        c = self.cfg
        if not self.trained[k, action]:
            self.images[k, action] = s_next  # a unit starts holding the first next situation it sees
            self.trained[k, action] = True
        else:
            self.images[k, action] = kohonen_step(self.images[k, action], s_next, c.eta, c.winner_activation)

    def fit(self, before: np.ndarray, actions: np.ndarray, after: np.ndarray) -> Imagery:
        for s, a, s_next in zip(before, actions, after):
            self.update(s, int(a), s_next)
        return self

    def imagine(self, situation: np.ndarray, action: int) -> np.ndarray:
        """The next situation imagined for ``action`` from ``situation``: the winning unit's image
        (nearest prototype, this action); the situation unchanged if that unit never saw a transition
        (nothing is imagined for what was never experienced)."""
        k = self.winner(situation)
        if k < 0 or not self.trained[k, action]:
            return np.asarray(situation, float).copy()
        return self.images[k, action].copy()

    def arrays(self) -> dict[str, np.ndarray]:
        return {"prototypes": self.prototypes, "images": self.images, "trained": self.trained}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], cfg: ImageryConfig) -> Imagery:
        k, a, d = arrays["images"].shape
        out = cls(a, d, cfg)
        out.prototypes, out.images, out.trained = arrays["prototypes"], arrays["images"], arrays["trained"].astype(bool)
        return out
