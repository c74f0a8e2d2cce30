"""The Hebbian affordance connections (equation 1), pure numpy.

The paper prints ``dw_ij = eta a_i (a_j - w_ij)`` with a_i the pre-synaptic (situation) unit and a_j
the post-synaptic (PMC) one: an active input unit's weights move toward the output pattern (an
outstar, ``rule: printed``). We use the other direction by default (``rule: instar``): when output
unit i is active, its weights move toward the input pattern, so w_i is a running average of the
situations in which unit i fired and its cosine with a situation says how much that situation
resembles them. Experiment 1 trains C1 (PC -> HIP: which situation leads to which interesting event)
and C2 (PC -> PMC: which skill a situation affords) this way; experiment 2 its C1 (PC + beliefs +
object units -> PMC).
"""

from __future__ import annotations

import numpy as np

from mindseye.config.learn import HebbianConfig

__all__ = ["activate", "hebbian_step", "train_hebbian"]


def hebbian_step(w: np.ndarray, pre: np.ndarray, post: np.ndarray, eta: float, rule: str = "instar") -> np.ndarray:
    """One update of equation 1, on weights (n_out, n_in) with output unit i's weights in row i, for
    input activation ``pre`` (n_in,) and output activation ``post`` (n_out,):

    * ``instar``: ``w + eta * post[:, None] * (pre[None, :] - w)``, gated by the output unit;
    * ``printed``: ``w + eta * pre[None, :] * (post[:, None] - w)``, gated by the input unit.
    """
    if rule == "printed":
        return w + eta * pre[None, :] * (post[:, None] - w)
    return w + eta * post[:, None] * (pre[None, :] - w)


def train_hebbian(pre: np.ndarray, post: np.ndarray, n_out: int, cfg: HebbianConfig) -> np.ndarray:
    """Weights (n_out, n_in) after presenting the pairs (pre[k], post[k]) in order, from zero."""
    pre, post = np.asarray(pre, float), np.asarray(post, float)
    w = np.zeros((n_out, pre.shape[1]))
    for a_in, a_out in zip(pre, post):
        w = hebbian_step(w, a_in, a_out, cfg.eta, cfg.rule)
    return w


def activate(w: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The output pattern (n_out,) a situation x (n_in,) evokes: the cosine of x with each unit's
    weights, in [0, 1] for non-negative inputs (0 for a unit that never fired)."""
    norms = np.linalg.norm(w, axis=1) * np.linalg.norm(x)
    out = np.zeros(len(w))
    ok = norms > 0
    out[ok] = (w[ok] @ x) / norms[ok]
    return out
