"""The affordance (equation 1, C1) learns from an individual's own experience: two robots with the
same exploration tree but different random sequences get different affordances; the same
experience in the same order gives the same one; ``ours`` shuffles the examples' order, the paper
variant keeps the logged one."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from support import transitions

from mindseye.config.learn import LearnConfig
from mindseye.learn.imagined_world import Layout
from mindseye.learn.train import train_model
from mindseye.learn.transitions import Transitions

_LAYOUT = Layout(1, 4, 5, 10, (8, 2))  # a 5x4 object map, 8 beliefs, 2 colours
_CFG = LearnConfig()
_CFG = replace(_CFG, planning=replace(_CFG.planning, cycles_converged=2, curve=(1, 2), patience=1))


def _experience(seed: int, n: int) -> Transitions:
    """n transitions that all had their effect, in 8 actions, with random maps and one-hot units."""
    rng = np.random.default_rng(seed)
    before = np.zeros((n, _LAYOUT.dim))
    before[:, : _LAYOUT.map_size] = rng.random((n, _LAYOUT.map_size)) < 0.3
    before[np.arange(n), _LAYOUT.map_size + rng.integers(0, 8, n)] = 1.0  # a belief
    before[np.arange(n), _LAYOUT.map_size + 8 + rng.integers(0, 2, n)] = 1.0  # a colour
    return transitions(_LAYOUT, before, rng.integers(0, 8, n), before.copy(), moved=np.zeros(n, bool))


def _join(a: Transitions, b: Transitions) -> Transitions:
    fields = {k: np.concatenate([getattr(a, k), getattr(b, k)]) for k in ("episode_id", "action", "before", "after")}
    fields |= {k: np.concatenate([getattr(a, k), getattr(b, k)]) for k in ("held_out", "moved", "effect", "event", "start")}
    fields |= {k: np.concatenate([getattr(a, k), getattr(b, k)]) for k in ("parent_action", "group")}
    return replace(a, **fields)


def _affordances(tr: Transitions, individual: int) -> dict[str, np.ndarray]:
    starts = {"red": tr.before[0]}
    keys = {"paper": 1, "ours": 2, "converged": 0, "affordance": 99}
    rng = lambda v, c: np.random.default_rng([individual, keys[v], keys.get(str(c), c)])  # noqa: E731
    model = train_model(tr, 8, np.ones(8, bool), {"tests": starts, "all": starts}, lambda s: 0.0, _CFG, rng, [1], _LAYOUT.dim)
    return model.affordance


def test_robots_with_different_experience_have_different_affordances():
    tree = _experience(0, 40)  # the exploration tree every robot runs
    mine, theirs = _join(tree, _experience(1, 12)), _join(tree, _experience(2, 12))  # their random sequences
    a, b = _affordances(mine, 0), _affordances(theirs, 0)
    for variant in ("paper", "ours"):
        assert np.abs(a[variant] - b[variant]).max() > 0.01
    same = _affordances(mine, 0)  # the same experience and generator: the same affordance
    for variant in ("paper", "ours"):
        np.testing.assert_array_equal(same[variant], a[variant])


def test_ours_shuffles_the_order_and_the_paper_variant_keeps_it():
    tr = _join(_experience(0, 40), _experience(1, 12))
    one, other = _affordances(tr, 0), _affordances(tr, 1)  # two individuals' generators
    np.testing.assert_array_equal(one["paper"], other["paper"])  # the logged order: no generator involved
    assert np.abs(one["ours"] - other["ours"]).max() > 0.01  # each individual's own order


def test_the_paper_variant_is_equation_1_in_closed_form_and_skips_what_had_no_effect():
    """Five examples of action 3 from one situation x: the instar rule gives row 3 = x (1 - (1 - eta)^5),
    the printed rule row 3 = 1 - (1 - eta x)^5 per input; the other rows stay 0, and two examples of
    action 5 that had no effect are not learned from."""
    rng = np.random.default_rng(3)
    x, y = np.zeros(_LAYOUT.dim), np.zeros(_LAYOUT.dim)
    x[: _LAYOUT.map_size] = rng.random(_LAYOUT.map_size) < 0.4
    y[: _LAYOUT.map_size] = rng.random(_LAYOUT.map_size) < 0.4
    x[_LAYOUT.map_size + 2] = y[_LAYOUT.map_size + 4] = x[_LAYOUT.map_size + 8] = y[_LAYOUT.map_size + 9] = 1.0
    tr = transitions(_LAYOUT, [x] * 5 + [y] * 2, [3] * 5 + [5] * 2, [x] * 5 + [y] * 2, effect=[True] * 5 + [False] * 2)
    for rule in ("instar", "printed"):
        cfg = replace(_CFG, hebbian=replace(_CFG.hebbian, rule=rule))
        eta = cfg.hebbian.eta
        rng_of = lambda v, c: np.random.default_rng([0, len(v), 0 if c == "converged" else 1])  # noqa: E731
        starts = {"red": x}
        model = train_model(
            tr, 8, np.ones(8, bool), {"tests": starts, "all": starts}, lambda s: 0.0, cfg, rng_of, [1], _LAYOUT.dim
        )
        w = model.affordance["paper"]
        expected = x * (1 - (1 - eta) ** 5) if rule == "instar" else 1 - (1 - eta * x) ** 5
        np.testing.assert_allclose(w[3], expected, rtol=1e-12, atol=1e-15)
        assert not np.delete(w, 3, axis=0).any()  # action 5 had no effect; no other action was taken
