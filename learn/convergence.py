"""Training Q for cycles until its greedy policy settles, with checkpoints for the learning curve.

One criterion for both strategies (planning in imagination, reactive in the simulator): the greedy
policy, the most active allowed PMC neuron at each of a fixed set of probe situations (the start
situations and what the individual saw one action after them), unchanged for ``patience``
consecutive cycles. Stability counts only from the first cycle in which some trial reached the goal:
before any reward Q is zero and the policy is the affordance's, which is unchanged for a trivial
reason. A TD-error bound would not do: under motor noise the reactive targets never stop moving.
Training runs the full ``cap`` cycles so that the learning curve has every checkpoint (the weights
at convergence are kept apart), unless ``until`` says it may stop once it has converged: the
reactive strategy, whose cycles cost simulator time, stops there when no curve needs the cycles after.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np

from mindseye.learn.imagined_world import Layout, activation
from mindseye.learn.qlearning import LinearQ

__all__ = ["Curve", "greedy_policy", "train_cycles"]


class Curve(NamedTuple):
    checkpoints: dict[int, np.ndarray]  # cycles -> Q weights after that many cycles
    converged: int | None  # the cycle at which the policy had been unchanged for ``patience`` cycles
    weights: np.ndarray  # Q at convergence (at the cap when it did not converge)
    rewarded: int | None  # the first cycle in which a trial reached the goal


def greedy_policy(
    q: LinearQ,
    layout: Layout,
    probes: Sequence[np.ndarray] | np.ndarray,
    allowed: np.ndarray,
    affordance: np.ndarray | None,
) -> tuple[int, ...]:
    """The most active allowed neuron (affordance + Q) at each probe situation (``probes``: one a row)."""
    return tuple(int(np.argmax(np.where(allowed, activation(p, layout, q, affordance), -np.inf))) for p in probes)


def train_cycles(
    cycle: Callable[[int], bool],
    q: LinearQ,
    policy: Callable[[], tuple[int, ...]],
    checkpoints: Sequence[int],
    patience: int,
    cap: int,
    until: int | None = None,
) -> Curve:
    """Run ``cycle(c)`` for c = 1..cap (it trains ``q`` and says whether some trial reached the goal)
    and watch ``policy()`` after each; see the module docstring for the criterion. With ``until``,
    stop at the first cycle c >= ``until`` by which the policy has converged (None: run the cap)."""
    if patience < 1 or cap < 1:
        raise ValueError(f"patience {patience} and cap {cap} must be at least 1")
    saved: dict[int, np.ndarray] = {}
    converged = rewarded = None
    weights, last, stable = None, None, 0
    wanted = set(checkpoints)
    for c in range(1, cap + 1):
        if cycle(c) and rewarded is None:
            rewarded = c
        pol = policy()
        if rewarded is not None:
            stable = stable + 1 if pol == last else 0
        last = pol
        if converged is None and stable >= patience:
            converged, weights = c, q.w.copy()
        if c in wanted:
            saved[c] = q.w.copy()
        if until is not None and converged is not None and c >= until:
            break
    return Curve(saved, converged, q.w.copy() if weights is None else weights, rewarded)
