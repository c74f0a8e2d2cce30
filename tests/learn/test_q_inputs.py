"""The Q-learner's two input forms and steps (equation 3): block shares of |x|^2 and the normalised
step's fixed point, at several map resolutions."""

from __future__ import annotations

import numpy as np
import pytest

from mindseye.config.learn import QConfig
from mindseye.learn.imagined_world import Layout
from mindseye.learn.qlearning import LinearQ, features

BLOCKS = QConfig(input="blocks", step="normalised")  # the default form: the Fetch's belief x colour only
WITH = QConfig(input="blocks", step="normalised", conjunction="with")  # the conjunction beside the blocks
PAPER = QConfig(input="paper", step="fixed")
RESOLUTIONS = [(3, 4), (24, 32), (240, 320)]


def _map(h: int, w: int, area: float, channels: int = 1) -> np.ndarray:
    """An object covering ``area`` of the view, in the top-left corner."""
    pc = np.zeros((channels, h, w))
    pc[:, : max(1, round(h * np.sqrt(area))), : max(1, round(w * np.sqrt(area)))] = 1.0
    return pc


@pytest.mark.parametrize(("h", "w"), RESOLUTIONS)
@pytest.mark.parametrize("area", [0.01, 0.25])
def test_every_block_carries_a_quarter_of_the_fetch_input_with_the_conjunction_beside(h, w, area):
    layout = Layout(1, h, w, 7, (4, 3))  # four beliefs, three colours
    belief, colour = np.eye(4)[2], np.eye(3)[1]
    x = layout.q_input(layout.pack(_map(h, w, area), np.r_[belief, colour]), WITH)
    assert x.size == layout.q_dim(WITH) == h * w + 4 + 3 + 12
    m = h * w
    shares = [x[:m] @ x[:m], x[m : m + 4] @ x[m : m + 4], x[m + 4 : m + 7] @ x[m + 4 : m + 7], x[m + 7 :] @ x[m + 7 :]]
    np.testing.assert_allclose(shares, [1.0, 1.0, 1.0, 1.0], rtol=1e-12)  # each block 1/4 of |x|^2 = 4
    conj = x[m + 7 :].reshape(4, 3)
    assert conj[2, 1] == pytest.approx(1.0) and np.count_nonzero(conj) == 1  # belief AND colour: one unit


@pytest.mark.parametrize(("h", "w"), RESOLUTIONS)
@pytest.mark.parametrize("area", [0.01, 0.25])
def test_the_default_fetch_input_is_half_map_half_conjunction(h, w, area):
    layout = Layout(1, h, w, 7, (4, 3))
    x = layout.q_input(layout.pack(_map(h, w, area), np.r_[np.eye(4)[2], np.eye(3)[1]]), BLOCKS)
    m = h * w
    assert BLOCKS.conjunction == "only" and x.size == layout.q_dim(BLOCKS) == m + 12
    np.testing.assert_allclose([x[:m] @ x[:m], x[m:] @ x[m:]], [1.0, 1.0], rtol=1e-12)
    assert x[m:].reshape(4, 3)[2, 1] == pytest.approx(1.0) and np.count_nonzero(x[m:]) == 1


@pytest.mark.parametrize(("mode", "size", "blocks"), [("none", 7, 3), ("only", 12, 2), ("with", 19, 4)])
def test_the_conjunction_can_be_left_out_or_stand_alone(mode, size, blocks):
    """The ablation's forms: the blocks without their conjunction, or the map and the conjunction only."""
    layout = Layout(1, 3, 4, 7, (4, 3))
    cfg = QConfig(input="blocks", step="normalised", conjunction=mode)
    x = layout.q_input(layout.pack(_map(3, 4, 0.25), np.r_[np.eye(4)[2], np.eye(3)[1]]), cfg)
    assert x.size == layout.q_dim(cfg) == 12 + size
    assert x @ x == pytest.approx(blocks)  # the map and each remaining block: unit norm
    if mode == "only":
        assert x[12:].reshape(4, 3)[2, 1] == pytest.approx(1.0) and np.count_nonzero(x[12:]) == 1


@pytest.mark.parametrize(("h", "w"), RESOLUTIONS)
def test_the_papers_input_is_dominated_by_the_map(h, w):
    layout = Layout(1, h, w, 7, (4, 3))
    x = layout.q_input(layout.pack(_map(h, w, 0.0016), np.r_[np.eye(4)[0], np.eye(3)[0]]), PAPER)
    units = x[h * w :] @ x[h * w :]
    assert x.size == layout.q_dim(PAPER) == h * w + 7 and units == 2.0  # the units as they are
    # the map's share depends on the area it covers, scaled to the paper's 76,800 cells
    np.testing.assert_allclose(x[: h * w] @ x[: h * w], 76800 * _map(h, w, 0.0016).sum() / (h * w), rtol=1e-12)


def test_an_empty_block_stays_empty():
    x = features(np.zeros((1, 2, 2)), WITH, np.r_[1.0, 0, 0, 0, 0, 0], (4, 2))
    np.testing.assert_array_equal(x[:4], 0.0)  # no object seen
    np.testing.assert_array_equal(x[8:], 0.0)  # no colour: no conjunction either
    assert x[4] == 1.0


@pytest.mark.parametrize(("h", "w"), RESOLUTIONS)
def test_the_normalised_step_reaches_the_fixed_point_of_a_two_state_chain(h, w):
    """s0 -a-> s1 -a-> goal (reward 1): Q(s1, a) = 1 and Q(s0, a) = gamma. The two maps overlap (the
    toy moved by a quarter of its size), so their inputs are not orthogonal; at alpha = 0.5 the error
    shrinks geometrically whatever the resolution: within 1e-3 after 40 sweeps."""
    gamma = 0.8
    layout = Layout(1, h, w)
    s0 = _map(h, w, 0.25)
    s1 = np.roll(s0, max(1, int(s0[0].any(axis=0).sum()) // 4), axis=2)
    x0, x1 = (layout.q_input(layout.pack(s), BLOCKS) for s in (s0, s1))
    assert 0.3 < x0 @ x1 < 1.0
    q = LinearQ(1, layout.q_dim(BLOCKS), BLOCKS)
    for _ in range(40):
        q.update(x0, 0, 0.0, x1)
        q.update(x1, 0, 1.0, None)
    np.testing.assert_allclose([q.values(x0)[0], q.values(x1)[0]], [gamma, 1.0], atol=1e-3)


def test_one_normalised_update_moves_q_alpha_of_the_way():
    for alpha in (0.25, 0.5, 1.0):
        cfg = QConfig(input="blocks", step="normalised", alpha=alpha)
        x = features(_map(24, 32, 0.1), cfg)
        q = LinearQ(2, x.size, cfg)
        q.w[1] = 0.3 * x
        q.update(x, 1, 1.0, None)
        assert q.values(x)[1] == pytest.approx(0.3 + alpha * 0.7)


def test_the_paper_step_is_eta_times_the_input():
    cfg = PAPER
    x = features(_map(24, 32, 0.1), cfg)
    q = LinearQ(1, x.size, cfg)
    q.update(x, 0, 1.0, None)
    assert q.values(x)[0] == pytest.approx(1e-4 * (x @ x))


def test_extra_blocks_must_add_up():
    with pytest.raises(ValueError, match="add up"):
        Layout(1, 2, 2, 7, (4, 2))
