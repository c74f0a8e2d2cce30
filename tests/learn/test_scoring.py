"""The imagery's scores and baselines (mindseye.learn.scoring) against hand-computed cases."""

from __future__ import annotations

import numpy as np
import pytest
from support import BLOCK_LAYOUT as LAY
from support import block
from support import transitions as support_transitions

from mindseye.config.learn import ImageryConfig
from mindseye.learn.imagery import RelativeImagery
from mindseye.learn.scoring import binary_iou, imagery_scores, mean_shift, mean_shift_predict, repeat_agreement
from mindseye.learn.transitions import Transitions


def transitions(before, action, after, moved=None, group=None) -> Transitions:
    fields = {} if moved is None else {"moved": np.asarray(moved)}
    fields |= {} if group is None else {"group": np.array(group, object)}
    return support_transitions(LAY, before, action, after, **fields)


def test_binary_iou():
    a, b = np.zeros(10, bool), np.zeros(10, bool)
    a[:4], b[2:8] = True, True
    assert binary_iou(a, b) == 2 / 8 and binary_iou(a, a) == 1.0 and binary_iou(a & ~a, b & ~b) is None


def test_the_mean_shift_baseline_by_hand():
    # action 0 moved the block 2 and then 4 cells right: its mean shift is 3; action 1 never moved it
    train = transitions([block(1), block(10), block(5)], [0, 0, 1], [block(3), block(14), block(5)])
    shifts = mean_shift(train, 3)
    np.testing.assert_allclose(shifts[0, 0], [3.0, 0.0])
    np.testing.assert_allclose(shifts[1:], 0.0)  # action 1 did not move it; action 2 never trained
    np.testing.assert_array_equal(mean_shift_predict(block(6), 0, shifts, LAY), block(9))
    np.testing.assert_array_equal(mean_shift_predict(block(6), 2, shifts, LAY), block(6))


def test_scores_of_an_imagery_against_its_baselines():
    cfg = ImageryConfig(neighbours=1)
    # training: action 0 pushes 3 cells right from the left, 1 cell from the right half
    train = transitions([block(1), block(4), block(14)], [0, 0, 0], [block(4), block(7), block(15)])
    im = RelativeImagery(1, LAY, cfg).fit(train.before, train.action, train.after)
    # held out: a push from 6 (to 9, imagined 9) and a small one from 16 (to 17, imagined 17), which
    # does not count as moved; the mean shift (+5/3 cells) lands between
    test = transitions([block(6), block(16)], [0, 0], [block(9), block(17)], moved=[True, False])
    s = imagery_scores(im, train, test, 1, ("object",), cfg)
    assert s["kind"] == "relative" and s["units"] == 3 and s["transitions"] == 2
    assert s["all"]["iou"] == 1.0 and s["moved"]["iou"] == 1.0 and s["moved"]["transitions"] == 1
    # no change: block(6) vs block(9) share no cell (0); block(16) vs block(17) share 2 of 6 cells
    assert s["all"]["no_change_iou"] == (0 + 2 / 6) / 2 and s["moved"]["no_change_iou"] == 0.0
    # the mean shift is 7/3 cells: block(6) lands on columns 8-10 (8 and 10 partly, above a quarter),
    # the real one on 9-10: 4 of 6 cells; block(16) on 18-20 against 17-18: 2 of 8 cells
    assert np.isclose(s["moved"]["mean_shift_iou"], 4 / 6) and np.isclose(s["all"]["mean_shift_iou"], (4 / 6 + 2 / 8) / 2)
    # per-cell Brier scores over the 8 x 24 cells: the exact imagery 0; no change 8 and 4 wrong cells;
    # the mean shift 2 (two extra partial cells) and 6 (4 extra, 2 missed)
    assert s["all"]["brier"] == 0.0 and s["all"]["no_change_brier"] == (8 + 4) / 2 / 192
    assert np.isclose(s["all"]["mean_shift_brier"], (2 + 6) / 2 / 192)
    assert s["all"]["channels"]["object"] == {
        "iou": 1.0,
        "no_change_iou": s["all"]["no_change_iou"],
        "mean_shift_iou": s["all"]["mean_shift_iou"],
        "brier": 0.0,
        "no_change_brier": s["all"]["no_change_brier"],
        "mean_shift_brier": s["all"]["mean_shift_brier"],
    }
    assert s["seen"]["transitions"] == 2 and "bandwidth" not in s
    assert s["repeat_agreement"] == {"pairs": 0, "iou": None}


def test_the_channels_are_pooled_and_nothing_predicted_where_nothing_is_scores_one():
    from mindseye.learn.imagined_world import Layout

    lay = Layout(2, 8, 24)
    one, empty = LAY.map(block(4))[0], np.zeros((8, 24))

    def situation(a, b):
        return lay.pack(np.stack([a, b]))

    # channel 0 imagined right (4 cells), channel 1 imagined at 4 while it is at 5 (2 of 6 cells)
    train = support_transitions(lay, [situation(one, one)], [0], [situation(one, LAY.map(block(4))[0])])
    test = support_transitions(
        lay, [situation(one, one), situation(empty, empty)], [0, 0],
        [situation(one, LAY.map(block(5))[0]), situation(empty, empty)], held_out=np.ones(2, bool),
    )  # fmt: skip
    im = RelativeImagery(1, lay, ImageryConfig(neighbours=1)).fit(train.before, train.action, train.after)
    s = imagery_scores(im, train, test, 1, ("a", "b"), ImageryConfig(neighbours=1))
    # the first transition, pooled: (4 + 2) / (4 + 6) for the imagery and for no change alike; the
    # second holds nothing: no change imagines nothing there (1), the imagery its neighbour's objects (0)
    assert np.isclose(s["all"]["iou"], (6 / 10 + 0.0) / 2) and s["all"]["empty"] == 1
    assert np.isclose(s["all"]["no_change_iou"], (6 / 10 + 1.0) / 2)
    assert np.isclose(s["all"]["channels"]["b"]["no_change_iou"], (2 / 6 + 1.0) / 2)
    assert s["all"]["channels"]["a"]["iou"] == 0.5 and s["all"]["channels"]["a"]["no_change_iou"] == 1.0


def test_the_repeat_agreement_pairs_the_repeats_of_a_group():
    after = np.stack([block(4), block(5), block(4), block(10)])
    out = repeat_agreement(np.array(["a", "a", "a", ""], object), after, LAY, 0.25)
    # pairs (0,1): 2 of 6 cells, (0,2): identical, (1,2): 2 of 6; the ungrouped one pairs with nothing
    assert out["pairs"] == 3 and np.isclose(out["iou"], (1 / 3 + 1 + 1 / 3) / 3)


def test_a_hedged_imagery_beats_a_confident_miss_on_the_brier_score_and_the_empty_maps_are_counted_apart():
    from mindseye.learn.imagery import KernelImagery

    # two logged repeats from column 2: one pushed the block 8 cells, one left it in place
    train = transitions([block(2), block(2)], [0, 0], [block(10), block(2)])
    cfg = ImageryConfig(kind="kernel", bandwidths=(1.0,), reaches=(4.0,))
    im = KernelImagery(1, LAY, cfg).fit(train.before, train.action, train.after)
    # a third repeat held out pushed it; and one whose real next map is empty (it left the map)
    test = transitions([block(2), block(2)], [0, 0], [block(10), LAY.pack(np.zeros((1, 8, 24)))])
    s = imagery_scores(im, train, test, 1, ("object",), cfg)
    # the imagery gives each of the 4 + 4 cells probability 1/2: 8 cells of squared error 1/4 on the
    # first; on the second the same 8 cells wrong by 1/2 each, nothing real
    assert np.isclose(s["all"]["brier"], (8 / 4 + 8 / 4) / 2 / 192)
    # the mean shift (+4 cells) misses both: 8 wrong cells, then 4 wrong cells
    assert np.isclose(s["all"]["mean_shift_brier"], (8 + 4) / 2 / 192)
    assert s["all"]["empty"] == 1 and s["seen"]["transitions"] == 1 and s["seen"]["empty"] == 0
    assert (s["bandwidth"], s["reach"]) == (1.0, 4.0) and list(s["validation_brier"]) == ["1 4"]


def test_the_goal_calibration_is_the_brier_score_of_the_imagined_goal_probability():
    from mindseye.learn.imagery import KernelImagery
    from mindseye.learn.scoring import goal_calibration

    # two logged repeats from column 2: one pushed the block into the goal (right of column 9), one not
    train = transitions([block(2), block(2)], [0, 0], [block(10), block(2)])
    im = KernelImagery(1, LAY, ImageryConfig(kind="kernel")).fit(train.before, train.action, train.after)
    reward = lambda s: float(LAY.map(s)[0, :, 9:].sum() > 0)  # noqa: E731
    # held out: one push that reached the goal, one that did not
    test = transitions([block(2), block(2)], [0, 0], [block(10), block(2)])
    c = goal_calibration(im, test, reward)
    assert c["transitions"] == 2 and c["goal_rate"] == 0.5
    assert c["brier"] == pytest.approx(0.25)  # 1/2 against 1 and against 0
    assert c["recall_brier"] == 0.5  # the nearest repeat (the first, pushed): sure, right once, wrong once


def test_no_held_out_transition_scores_nothing():
    from mindseye.learn.imagery import KernelImagery
    from mindseye.learn.scoring import goal_calibration

    train = transitions([block(2), block(4)], [0, 0], [block(5), block(7)])
    im = KernelImagery(1, LAY, ImageryConfig(kind="kernel")).fit(train.before, train.action, train.after)
    empty = transitions([block(2)], [0], [block(5)], moved=[True])
    empty = empty.select(np.zeros(1, bool))
    s = imagery_scores(im, train, empty, 1, ("object",), ImageryConfig(kind="kernel"))
    assert s["transitions"] == 0 and s["all"]["iou"] is None and s["all"]["brier"] is None and s["seen"]["transitions"] == 0
    assert goal_calibration(im, empty, lambda s: 0.0) == {"transitions": 0, "goal_rate": None, "brier": None}
