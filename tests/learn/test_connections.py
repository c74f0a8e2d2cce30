"""The learn stage's connections against their closed forms (equations 1-3, the softmax, the goal)."""

from __future__ import annotations

import numpy as np
import pytest
from support import chain_imagery

from mindseye.config.learn import ChoiceConfig, HebbianConfig, ImageryConfig, QConfig
from mindseye.learn.choice import softmax
from mindseye.learn.goal import goal_reward, region_mask
from mindseye.learn.hebbian import activate, hebbian_step, train_hebbian
from mindseye.learn.imagery import SituatedImagery, kohonen_step, relative_distance
from mindseye.learn.imagined_world import Layout, PlanningWorld, greedy, trial
from mindseye.learn.qlearning import LinearQ, features
from mindseye.perception.camera import CameraModel


# --- equation 1 ------------------------------------------------------------------------------------
def test_hebbian_step_is_equation_1():
    w = np.array([[0.2, 0.4, 0.0], [0.5, 0.5, 0.5]])
    pre, post = np.array([1.0, 0.0, 0.5]), np.array([1.0, 0.0])
    out = hebbian_step(w, pre, post, 0.15)
    expected = w.copy()
    expected[0] = w[0] + 0.15 * 1.0 * (pre - w[0])  # dw_ij = eta a_i (a_j - w_ij)
    np.testing.assert_allclose(out, expected)  # the inactive unit's weights stay


def test_repeated_pairs_converge_geometrically_to_the_input():
    pre = np.array([0.0, 1.0, 0.25])
    w = train_hebbian(np.tile(pre, (10, 1)), np.tile([1.0], (10, 1)), 1, HebbianConfig(eta=0.15))
    np.testing.assert_allclose(w[0], (1 - 0.85**10) * pre)  # w_n = (1 - (1 - eta)^n) a


def test_the_printed_rule_moves_an_active_inputs_weights_toward_the_output():
    """Equation 1 as printed, dw_ij = eta a_i (a_j - w_ij) with a_i pre-synaptic: from zero, after n
    presentations of one pair, w[i, j] = post_i (1 - (1 - eta pre_j)^n), closed form."""
    pre, post = np.array([0.0, 1.0, 0.25]), np.array([1.0, 0.0])
    cfg = HebbianConfig(eta=0.15, rule="printed")
    w = train_hebbian(np.tile(pre, (10, 1)), np.tile(post, (10, 1)), 2, cfg)
    np.testing.assert_allclose(w, post[:, None] * (1 - (1 - 0.15 * pre[None, :]) ** 10))
    assert (w[:, 0] == 0).all()  # an input that never fired keeps its weights
    # the instar, the same pairs: the active output's row is the input pattern's running average
    w_in = train_hebbian(np.tile(pre, (10, 1)), np.tile(post, (10, 1)), 2, HebbianConfig(eta=0.15))
    np.testing.assert_allclose(w_in, (1 - 0.85**10) * post[:, None] * pre[None, :])


def test_activation_is_the_cosine_and_zero_for_a_unit_that_never_fired():
    w = np.array([[1.0, 0.0], [1.0, 1.0], [0.0, 0.0]])
    np.testing.assert_allclose(activate(w, np.array([2.0, 0.0])), [1.0, 1 / np.sqrt(2), 0.0])


# --- equation 2 ------------------------------------------------------------------------------------
def test_only_the_winner_moves():
    im = SituatedImagery(3, Layout(1, 1, 4), ImageryConfig(eta=1.0, winner_activation=0.5, new_situation=0.3))
    a, b = np.array([1.0, 0, 0, 0]), np.array([0, 0, 1.0, 0])
    im.update(a, 0, b)
    im.update(b, 1, a)
    before = im.images.copy()
    im.update(a, 2, b)  # situation a, action 2: unit (prototype of a, 2) only
    changed = np.argwhere(np.any(im.images != before, axis=2))
    assert changed.tolist() == [[0, 2]]
    np.testing.assert_allclose(im.images[0, 2], b)  # a fresh unit holds the first next situation
    im.update(a, 2, a)
    np.testing.assert_allclose(im.images[0, 2], b + 0.5 * (a - b))  # then equation 2


def test_winner_step_at_most_one_converges_and_the_papers_step_oscillates():
    target, w = np.array([1.0, 0.0]), np.array([0.0, 1.0])
    half, paper = w.copy(), w.copy()
    trace = []
    for _ in range(30):
        half = kohonen_step(half, target, 2.0, 0.25)  # eta * a_win = 0.5
        paper = kohonen_step(paper, target, 2.0, 1.0)  # the paper's eta = 2, a_win = 1
        trace.append(paper.copy())
    np.testing.assert_allclose(half, target, atol=1e-8)
    np.testing.assert_allclose(trace[-1], w)  # w <-> 2t - w, for ever
    np.testing.assert_allclose(trace[-2], 2 * target - w)
    with pytest.raises(ValueError, match="overshoots"):
        ImageryConfig(eta=2.0, winner_activation=1.0)


def test_the_image_depends_on_the_situation_as_well_as_the_action():
    im = SituatedImagery(2, Layout(1, 1, 3), ImageryConfig(eta=1.0, winner_activation=1.0))
    s1, s2 = np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
    im.update(s1, 0, np.array([0, 0, 1.0]))
    im.update(s2, 0, np.array([0.5, 0.5, 0]))
    np.testing.assert_allclose(im.imagine(s1 * 0.9, 0), [0, 0, 1.0])  # the nearest prototype's image
    np.testing.assert_allclose(im.imagine(s2, 0), [0.5, 0.5, 0])
    np.testing.assert_allclose(im.imagine(s2, 1), s2)  # never experienced: nothing changes
    assert len(im.prototypes) == 2 and relative_distance(im.prototypes, s1)[0] == 0


# --- equation 3 ------------------------------------------------------------------------------------
def test_q_learning_on_a_chain_converges_to_the_known_values():
    # states 0 -> 1 -> 2 (goal, reward 1) by action 0; action 1 stays put. Tabular features.
    gamma = 0.8
    q = LinearQ(2, 3, QConfig(eta=0.5, gamma=gamma, input="paper", step="fixed"))
    x = np.eye(3)
    rng = np.random.default_rng(0)
    for _ in range(300):
        s = 0
        for _ in range(6):
            a = int(rng.integers(2))
            s2 = s + 1 if a == 0 else s
            goal = s2 == 2
            q.update(x[s], a, 1.0 if goal else 0.0, None if goal else x[s2])
            if goal:
                break
            s = s2
    np.testing.assert_allclose(q.w[0, :2], [gamma, 1.0], atol=1e-3)  # Q(1, go) = 1, Q(0, go) = gamma
    np.testing.assert_allclose(q.w[1, :2], [gamma**2, gamma], atol=1e-3)  # staying costs a step


def test_the_effective_q_step_is_the_same_at_two_pc_resolutions():
    cfg = QConfig(input="paper", step="fixed")  # the paper's eta on the scaled map
    steps = []
    for h, w in ((24, 32), (48, 64)):
        pc = np.zeros((2, h, w))
        pc[1, h // 4 : h // 2, w // 4 : w // 2] = 1.0  # the same area of the view
        x = features(pc, cfg)
        q = LinearQ(3, x.size, cfg)
        q.update(x, 1, 1.0, None)
        steps.append(q.values(x)[1])
    assert steps[0] > 0.01
    np.testing.assert_allclose(steps[0], steps[1], rtol=1e-12)


def test_softmax_closed_form_and_unbound_neurons_never_win():
    p = softmax(np.array([1.0, 0.0, 5.0]), 0.5, np.array([True, True, False]))
    np.testing.assert_allclose(p, [np.exp(2) / (np.exp(2) + 1), 1 / (np.exp(2) + 1), 0.0])
    with pytest.raises(ValueError):
        softmax(np.zeros(2), 1.0, np.zeros(2, bool))


# --- the goal and the planning world ---------------------------------------------------------------
def _down_camera() -> CameraModel:
    return CameraModel(40, 30, 60.0, np.array([0.0, 0.0, 1.0]), np.eye(3))  # looking straight down


def test_the_goal_region_is_where_the_cells_back_project():
    region = region_mask(_down_camera(), (3, 4), 0.0, lambda x, y: x < 0.0)  # image left = world -x
    np.testing.assert_array_equal(region, np.tile([True, True, False, False], (3, 1)))
    channel = np.zeros((3, 4))
    channel[1, 1], channel[1, 2] = 0.6, 0.4
    assert goal_reward(channel, region, 0.5) == 1.0 and goal_reward(channel, region, 0.7) == 0.0
    assert goal_reward(np.zeros((3, 4)), region, 0.5) == 0.0  # nothing seen is no goal


def test_planning_finds_the_two_step_plan_in_imagination():
    layout, cells, im = chain_imagery()  # action 0 moves the toy one cell on, action 1 does nothing
    world = PlanningWorld(im, lambda s: float(s[2] > 0.5))
    q = LinearQ(2, 3, QConfig(eta=1e-4, reference_cells=3 * 10**4, input="paper", step="fixed"))
    rng = np.random.default_rng(0)
    for _ in range(30):
        trial(world, q, cells[0], layout, np.ones(2, bool), 3, ChoiceConfig(temperature=0.1), rng)
    assert greedy(PlanningWorld(im, world.reward), q, cells[0], layout, np.ones(2, bool), 3) == (True, (0, 0))
    assert world.steps >= 30


def test_q_trained_on_sampled_repeats_prefers_the_action_that_reaches_the_goal_every_time():
    """Action 0 pushed the block into the goal in both of its logged repeats, action 1 in one of two
    (its first). Recalling the nearest repeat, both always reach the goal and Q(s, 1) -> 1; drawing the
    repeats, a failed push leaves the block where it was, so Q(s, 1) averages 1 and gamma max Q(s) =
    0.8 to 1/2 + 0.8/2 = 0.9, and the greedy choice is action 0."""
    from support import BLOCK_LAYOUT, block

    from mindseye.learn.imagery import RelativeImagery

    before = np.stack([block(2)] * 4)
    after = np.stack([block(10), block(10), block(10), block(2)])
    im = RelativeImagery(2, BLOCK_LAYOUT, ImageryConfig()).fit(before, np.array([0, 0, 1, 1]), after)
    reward = lambda s: float(BLOCK_LAYOUT.map(s)[0, :, 9:].sum() > 0)  # noqa: E731 (the goal: right of column 9)
    cfg = QConfig(input="blocks", step="normalised", alpha=0.5)
    allowed, x = np.ones(2, bool), BLOCK_LAYOUT.q_input(block(2), cfg)
    values = {}
    for mode in ("nearest", "sampled"):
        rng = np.random.default_rng(1)
        world = PlanningWorld(im, reward, rng=None if mode == "nearest" else rng)
        q = LinearQ(2, BLOCK_LAYOUT.q_dim(cfg), cfg)
        trace = []
        for _ in range(400):
            trial(world, q, block(2), BLOCK_LAYOUT, allowed, 1, ChoiceConfig(temperature=1.0), rng)
            trace.append(q.values(x))
        values[mode] = np.mean(trace[100:], axis=0)
    np.testing.assert_allclose(values["nearest"], [1.0, 1.0], atol=1e-6)
    assert values["sampled"][0] == pytest.approx(1.0, abs=1e-6)
    assert values["sampled"][1] == pytest.approx(0.9, abs=0.03)  # a running average of fair draws of 1 and 0.8
    assert greedy(PlanningWorld(im, reward), q, block(2), BLOCK_LAYOUT, allowed, 1).actions == (0,)


def test_the_paper_variant_keeps_the_papers_form_whatever_ours_is_set_to():
    from dataclasses import replace

    from mindseye.config.learn import LearnConfig, variant_config

    base = LearnConfig()
    ours = replace(base, planning=replace(base.planning, imagined="sampled", train_starts="all"))
    assert variant_config(ours, "ours") is ours
    paper = variant_config(ours, "paper")
    assert (paper.planning.imagined, paper.planning.train_starts) == ("nearest", "tests")
    assert (paper.q.input, paper.q.step, paper.hebbian.order) == ("paper", "fixed", "logged")
    with pytest.raises(ValueError, match="unknown variant"):
        variant_config(ours, "mine")


def test_the_learn_stage_trains_ours_on_drawn_repeats_when_asked():
    """train_model wires ``planning.imagined`` and ``successor``: the two actions of the test above,
    trained for 30 cycles; ``nearest`` gives both Q 1 at the start, ``sampled`` leaves the unreliable
    one below, ``expected`` holds it at its expected value."""
    from dataclasses import replace

    from support import BLOCK_LAYOUT, block, transitions

    from mindseye.config.learn import LearnConfig
    from mindseye.learn.train import train_model

    n = 4
    tr = transitions(
        BLOCK_LAYOUT, [block(2)] * n, [0, 0, 1, 1], [block(10), block(10), block(10), block(2)], start=np.array(["a"] * n, object)
    )
    reward = lambda s: float(BLOCK_LAYOUT.map(s)[0, :, 9:].sum() > 0)  # noqa: E731
    starts = {"a": block(2)}
    x = BLOCK_LAYOUT.q_input(block(2), LearnConfig().q)
    q_at_start = {}
    for mode, successor in (("nearest", "drawn"), ("sampled", "drawn"), ("expected", "drawn"), ("expected", "likeliest")):
        cfg = replace(LearnConfig(), variants=("ours",), choice=ChoiceConfig(temperature=1.0))  # both actions tried
        planning = replace(cfg.planning, imagined=mode, successor=successor, max_steps=1, cycles_converged=2, curve=(1,))
        cfg = replace(cfg, planning=planning)
        rng = lambda v, c: np.random.default_rng([0, len(str(c))])  # noqa: E731
        model = train_model(tr, 2, np.ones(2, bool), {"tests": starts, "all": starts}, reward, cfg, rng, [30], BLOCK_LAYOUT.dim)
        q_at_start[mode, successor] = model.q["ours_30"] @ x
    # the kernel imagery's mean image of action 1 (half the block pushed into the goal) is a goal
    assert q_at_start["nearest", "drawn"][1] > 0.99  # 1 - 2^-k after its k-th update
    assert q_at_start["sampled", "drawn"][0] > 0.99 and q_at_start["sampled", "drawn"][1] < 0.95  # its last draw failed
    # the expectation: Q(s, 1) = 1/2 + 1/2 gamma Q(s, 0) = 0.9, whichever outcome the trials go on from
    for successor in ("drawn", "likeliest"):
        np.testing.assert_allclose(q_at_start["expected", successor], [1.0, 0.9], atol=0.02)


class _TwoOutcomes:
    """A 1x1x3 imagery: from cell 0 action 0 reaches the goal (cell 2) with probability p and cell 1
    otherwise, action 1 stays; from cell 1 action 0 reaches the goal surely."""

    kind, units = "two-outcome", 3

    def __init__(self, p: float) -> None:
        self.p, self.cells = p, np.eye(3)

    def outcomes(self, s, a):
        c = int(np.argmax(s))
        if a == 1 or c == 2:
            return np.ones(1), s[None].copy()
        if c == 1:
            return np.ones(1), self.cells[2][None]
        return np.array([self.p, 1 - self.p]), self.cells[[2, 1]]

    def imagine(self, s, a):
        p, nexts = self.outcomes(s, a)
        return p @ nexts


def test_expected_value_q_equals_its_closed_form_on_a_two_outcome_chain():
    """Q(1, go) = 1; Q(0, go) = p + (1 - p) gamma Q(1, go); Q(0, stay) = gamma Q(0, go); the normalised
    step of alpha 1/2 on one-hot inputs converges geometrically to them."""
    p, gamma = 0.3, 0.8
    layout = Layout(1, 1, 3)
    im = _TwoOutcomes(p)
    world = PlanningWorld(im, lambda s: float(s[2] > 0.5), rng=np.random.default_rng(0), expected=True)
    cfg = QConfig(input="paper", step="normalised", alpha=0.5, gamma=gamma, reference_cells=3)
    q = LinearQ(2, 3, cfg)
    rng = np.random.default_rng(1)
    for _ in range(400):
        trial(world, q, im.cells[0], layout, np.ones(2, bool), 3, ChoiceConfig(temperature=1.0), rng)
    go0 = p + (1 - p) * gamma * 1.0
    np.testing.assert_allclose(q.w[0, :2], [go0, 1.0], atol=1e-6)
    np.testing.assert_allclose(q.w[1, 0], gamma * go0, atol=1e-6)
    # one outcome of probability 1: the expected update is equation 3's
    a, b = LinearQ(2, 3, cfg), LinearQ(2, 3, cfg)
    a.w[:] = b.w[:] = np.arange(6).reshape(2, 3) / 10
    assert a.update(np.eye(3)[0], 0, 0.0, np.eye(3)[1]) == b.update_expected(np.eye(3)[0], 0, [(1.0, 0.0, np.eye(3)[1])])
    np.testing.assert_array_equal(a.w, b.w)


def test_a_test_chooses_by_expected_value_where_the_most_probable_outcome_hides_it():
    """From cell 0, action 0 reaches the goal with probability 0.3 (most probably it does not), action
    1 stays. Trained on the most probable outcome both are worth 0: nothing tells them apart; trained
    on the expectation action 0 is worth 0.3, and the greedy plan's success probability over the
    imagined outcomes is 0.3."""
    from mindseye.learn.imagined_world import success_probability

    layout, reward = Layout(1, 1, 3), lambda s: float(s[2] > 0.5)  # noqa: E731

    class NoRescue(_TwoOutcomes):  # from cell 1 nothing reaches the goal
        def outcomes(self, s, a):
            return (np.ones(1), s[None].copy()) if int(np.argmax(s)) == 1 else super().outcomes(s, a)

    im = NoRescue(0.3)
    cfg = QConfig(input="paper", step="normalised", alpha=0.5, reference_cells=3)
    values = {}
    for expected in (False, True):
        q, rng = LinearQ(2, 3, cfg), np.random.default_rng(2)
        world = PlanningWorld(im, reward, rng=None, expected=expected)  # without rng: the most probable outcome
        for _ in range(200):
            trial(world, q, im.cells[0], layout, np.ones(2, bool), 1, ChoiceConfig(temperature=1.0), rng)
        values[expected] = q.values(im.cells[0])
    np.testing.assert_allclose(values[False], [0.0, 0.0])
    np.testing.assert_allclose(values[True], [0.3, 0.8 * 0.3], atol=1e-9)  # staying: gamma times the best from cell 0
    q = LinearQ(2, 3, cfg)
    q.w[:, 0] = values[True]
    world = PlanningWorld(im, reward, expected=True)
    assert greedy(world, q, im.cells[0], layout, np.ones(2, bool), 1).actions == (0,)
    assert success_probability(world, q, im.cells[0], layout, np.ones(2, bool), 1) == pytest.approx(0.3)
    # with two steps the failed branch stays at cell 1 and cannot recover: still 0.3
    assert success_probability(world, q, im.cells[0], layout, np.ones(2, bool), 2) == pytest.approx(0.3)
