"""The imagery's scores and baselines (mindseye.learn.scoring) against hand-computed cases."""

from __future__ import annotations

import numpy as np
from support import BLOCK_LAYOUT as LAY
from support import block

from mindseye.config.learn import ImageryConfig
from mindseye.learn.imagery import RelativeImagery
from mindseye.learn.scoring import binary_iou, imagery_scores, mean_shift, mean_shift_predict, repeat_agreement
from mindseye.learn.transitions import Transitions


def transitions(before, action, after, moved=None, group=None) -> Transitions:
    n = len(action)
    return Transitions(
        LAY,
        np.arange(n),
        np.asarray(action),
        np.stack(before),
        np.stack(after),
        np.zeros(n, bool),
        np.ones(n, bool) if moved is None else np.asarray(moved),
        np.ones(n, bool),
        -np.ones(n, int),
        np.array([""] * n, object),
        -np.ones(n, int),
        np.array([""] * n if group is None else group, object),
        None,
    )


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
    shifted = mean_shift_predict(block(6), 0, mean_shift(train, 1), LAY) >= cfg.occupied
    assert s["moved"]["mean_shift_iou"] == binary_iou(shifted, block(9) >= cfg.occupied)
    assert s["all"]["channels"]["object"] == {
        "iou": 1.0,
        "no_change_iou": s["all"]["no_change_iou"],
        "mean_shift_iou": s["all"]["mean_shift_iou"],
    }
    assert s["repeat_agreement"] == {"pairs": 0, "iou": None}


def test_the_repeat_agreement_pairs_the_repeats_of_a_group():
    after = np.stack([block(4), block(5), block(4), block(10)])
    out = repeat_agreement((np.array(["a", "a", "a", ""], object), after, LAY), 0.25)
    # pairs (0,1): 2 of 6 cells, (0,2): identical, (1,2): 2 of 6; the ungrouped one pairs with nothing
    assert out["pairs"] == 3 and np.isclose(out["iou"], (1 / 3 + 1 + 1 / 3) / 3)
