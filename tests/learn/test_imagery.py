"""The four imagery kinds (mindseye.learn.imagery) against cases whose answer is known."""

from __future__ import annotations

import numpy as np
import pytest
from support import BLOCK_LAYOUT, block

from mindseye.config.learn import ImageryConfig
from mindseye.learn.imagery import (
    ActionImagery,
    KernelImagery,
    RelativeImagery,
    imagery_from_arrays,
    make_imagery,
    map_moments,
    translate,
    tricube,
)
from mindseye.learn.imagined_world import Layout

LAY = BLOCK_LAYOUT


def test_moments_and_translation_of_a_block():
    m = map_moments(LAY.map(block(4)))[0]
    np.testing.assert_allclose(m, [1.0, 4.5, 3.5, 0.5, 0.5, 0.0])  # a square has no tilt
    np.testing.assert_array_equal(translate(LAY.map(block(4))[0], 3, 0), LAY.map(block(7))[0])  # whole cells: exact
    assert translate(LAY.map(block(22))[0], 3, 0).sum() == 0  # carried off the map: lost
    assert not map_moments(np.zeros((1, 8, 24))).any()


def test_a_bar_s_tilt_is_its_signed_covariance_and_only_the_tilt_spread_tells_the_two_turns_apart():
    diagonal, anti = np.zeros((1, 8, 24)), np.zeros((1, 8, 24))
    for i in range(4):
        diagonal[0, i, i] = anti[0, 3 - i, i] = 1.0
    # cells (i, i): centroid 1.5, variance (0 + 1 + 4 + 9) / 4 - 1.5^2 = 1.25 along each axis, covariance too
    np.testing.assert_allclose(map_moments(diagonal)[0], [1.0, 1.5, 1.5, 1.25**0.5, 1.25**0.5, 1.25**0.5])
    np.testing.assert_allclose(map_moments(anti)[0], [1.0, 1.5, 1.5, 1.25**0.5, 1.25**0.5, -(1.25**0.5)])
    lay = Layout(1, 8, 24)
    before = np.stack([diagonal.ravel(), anti.ravel()])
    for spread, expected in (("axes", [0.0, 0.0]), ("tilt", [0.0, 2 * 1.25**0.5])):
        im = RelativeImagery(1, lay, ImageryConfig(spread=spread)).fit(before, np.zeros(2, int), before)
        np.testing.assert_allclose(im.distances(diagonal.ravel(), np.arange(2)), expected)


def test_the_relative_imagery_carries_a_push_to_a_position_it_never_saw():
    im = RelativeImagery(2, LAY, ImageryConfig(neighbours=1))
    im.fit(np.stack([block(2), block(3)]), np.array([0, 0]), np.stack([block(5), block(6)]))  # action 0: 3 cells right
    np.testing.assert_array_equal(im.imagine(block(15), 0), block(18))  # never seen at 15: pushed all the same
    np.testing.assert_array_equal(im.imagine(block(15), 1), block(15))  # action 1 never done: no change


def test_an_object_that_only_moved_is_imagined_with_the_situations_own_shape():
    push = RelativeImagery(1, LAY, ImageryConfig()).fit(block(2), np.zeros(1, int), block(5))  # 3 cells right
    wide = block(10, width=4)  # an object the training never saw, twice as wide
    np.testing.assert_array_equal(push.imagine(wide, 0), block(13, width=4))  # itself, moved as that one moved
    stay = RelativeImagery(1, LAY, ImageryConfig()).fit(block(2), np.zeros(1, int), block(2))
    np.testing.assert_array_equal(stay.imagine(wide, 0), wide)  # a stay keeps the situation exactly
    # carry: after, the earlier form: the neighbour's next map, moved to the situation's centroid
    # (11.5 against 2.5: 9 cells), keeps the neighbour's shape
    after = RelativeImagery(1, LAY, ImageryConfig(carry="after")).fit(block(2), np.zeros(1, int), block(5))
    np.testing.assert_array_equal(after.imagine(wide, 0), block(14))


def test_a_channel_whose_shape_changed_is_carried_as_the_neighbours_next_map():
    # block(2) -> block(5, width 4): shifted by its centroid's 4 cells it overlaps the next map by half
    # (IoU 0.5 < rigid_iou 0.8), so the next map itself is carried (9 cells, to the situation's centroid)
    grow = RelativeImagery(1, LAY, ImageryConfig()).fit(block(2), np.zeros(1, int), block(5, width=4))
    np.testing.assert_array_equal(grow.imagine(block(11), 0), block(14, width=4))
    loose = RelativeImagery(1, LAY, ImageryConfig(rigid_iou=0.5)).fit(block(2), np.zeros(1, int), block(5, width=4))
    np.testing.assert_array_equal(loose.imagine(block(11), 0), block(15))  # at 0.5 it counts as moved: shifted by 4


def test_the_nearest_transitions_decide_and_are_averaged():
    # action 0 pushes a block right where it starts left of column 8, and does nothing further right
    before = np.stack([block(1), block(2), block(12), block(13)])
    after = np.stack([block(5), block(6), block(12), block(13)])
    one = RelativeImagery(1, LAY, ImageryConfig(neighbours=1)).fit(before, np.zeros(4, int), after)
    np.testing.assert_array_equal(one.imagine(block(3), 0), block(7))  # near the pushes
    np.testing.assert_array_equal(one.imagine(block(16), 0), block(16))  # near the stays
    three = RelativeImagery(1, LAY, ImageryConfig(neighbours=3)).fit(before, np.zeros(4, int), after)
    # from column 3 the three nearest are the two pushes (+4) and the stay at 12: the mean of the maps
    np.testing.assert_allclose(three.imagine(block(3), 0), (2 * block(7) + block(3)) / 3)


def test_a_different_belief_or_colour_counts_as_far():
    lay = Layout(1, 8, 24, 2, (2,))
    grasped, free = np.array([1.0, 0.0]), np.array([0.0, 1.0])
    before = np.stack([lay.pack(LAY.map(block(4)), grasped), lay.pack(LAY.map(block(10)), free)])
    after = np.stack([lay.pack(LAY.map(block(8)), grasped), lay.pack(LAY.map(block(10)), free)])
    im = RelativeImagery(1, lay, ImageryConfig(neighbours=1)).fit(before, np.zeros(2, int), after)
    # the position is nearer the free transition, the belief is the grasped one's: the belief decides
    out = im.imagine(lay.pack(LAY.map(block(9)), grasped), 0)
    np.testing.assert_array_equal(out, lay.pack(LAY.map(block(13)), grasped))


def test_the_action_imagery_is_equation_2_as_printed():
    im = ActionImagery(2, LAY, ImageryConfig(eta=1.0, winner_activation=0.5))
    im.fit(np.stack([block(1), block(15)]), np.array([0, 0]), np.stack([block(4), block(18)]))
    expected = block(4) + 0.5 * (block(18) - block(4))  # the first image, then one step toward the second
    np.testing.assert_allclose(im.imagine(block(1), 0), expected)
    np.testing.assert_allclose(im.imagine(block(9), 0), expected)  # whatever the situation
    np.testing.assert_array_equal(im.imagine(block(9), 1), block(9))


@pytest.mark.parametrize("kind", ["kernel", "relative", "situated", "action"])
def test_each_kind_imagines_the_same_after_a_round_trip_through_its_arrays(kind, tmp_path):
    cfg = ImageryConfig(kind=kind)
    rng = np.random.default_rng(0)
    cols = rng.integers(0, 20, 12)
    before, after = np.stack([block(c) for c in cols]), np.stack([block(min(c + 2, 21)) for c in cols])
    im = make_imagery(2, LAY, cfg).fit(before, rng.integers(0, 2, 12), after)
    np.savez_compressed(tmp_path / "w.npz", kind=np.array(im.kind), **im.arrays())
    with np.load(tmp_path / "w.npz", allow_pickle=False) as z:
        back = imagery_from_arrays({k: z[k] for k in z.files}, 2, LAY, cfg)
    assert back.kind == kind and back.units == im.units > 0
    for c in (0, 7, 19):
        for a in (0, 1):
            np.testing.assert_array_equal(back.imagine(block(c), a), im.imagine(block(c), a))
            for x, y in zip(back.outcomes(block(c), a), im.outcomes(block(c), a)):
                np.testing.assert_array_equal(x, y)
    with pytest.raises(ValueError, match="learn again"):
        imagery_from_arrays(im.arrays(), 2, LAY, cfg)  # no kind: a model of an older mindseye


def test_the_repeats_of_a_situation_are_drawn_as_often_as_each_was_logged():
    # two logged repeats from column 2 (one pushed the block 8 cells, one left it), one from column 3
    # (1 cell away: within same_situation 1.0) that pushed it, and a stay from column 12
    before = np.stack([block(2), block(2), block(3), block(12)])
    after = np.stack([block(10), block(2), block(11), block(12)])
    im = RelativeImagery(1, LAY, ImageryConfig()).fit(before, np.zeros(4, int), after)
    np.testing.assert_array_equal(im.repeats(block(2), 0), [0, 1, 2])
    tight = RelativeImagery(1, LAY, ImageryConfig(same_situation=0.5)).fit(before, np.zeros(4, int), after)
    np.testing.assert_array_equal(tight.repeats(block(2), 0), [0, 1])  # column 3 is a cell away
    rng = np.random.default_rng(0)
    draws = [tight.sample(block(2), 0, rng) for _ in range(2000)]
    pushed = np.mean([np.array_equal(d, block(10)) for d in draws])
    stayed = np.mean([np.array_equal(d, block(2)) for d in draws])
    assert pushed + stayed == 1.0 and abs(pushed - 0.5) < 0.04  # 2000 fair draws: 0.5 +- 0.011 (1 sd)
    np.testing.assert_array_equal(tight.imagine(block(2), 0), block(10))  # nearest: the first repeat, always
    # drawn from column 1 (a cell from both repeats) they are carried there, as the nearest one is
    assert {tuple(np.flatnonzero(tight.sample(block(1), 0, rng))) for _ in range(50)} == {
        tuple(np.flatnonzero(block(9))),
        tuple(np.flatnonzero(block(1))),
    }
    # from column 7 the nearest is column 3 (4 cells) and column 12 is 5 cells away, as column 2 is;
    # but 12 is 9 cells from 3, so it is not one of 3's repeats: repeats are measured from the nearest
    np.testing.assert_array_equal(im.repeats(block(7), 0), [0, 1, 2])
    # the draws are the injected generator's: the same seed draws the same, another seed otherwise
    seq = [
        [int(np.flatnonzero(tight.sample(block(2), 0, g))[0]) for _ in range(60)] for g in map(np.random.default_rng, (1, 1, 2))
    ]
    assert seq[0] == seq[1] != seq[2]
    never = RelativeImagery(2, LAY, ImageryConfig()).fit(before, np.zeros(4, int), after)
    np.testing.assert_array_equal(never.sample(block(7), 1, rng), block(7))  # an action never done: no change


# --- the kernel imagery -----------------------------------------------------------------------------
def _kernel(before, actions, after, **cfg) -> KernelImagery:
    return KernelImagery(2, LAY, ImageryConfig(kind="kernel", **cfg)).fit(np.stack(before), np.asarray(actions), np.stack(after))


def test_the_tricube_kernel():
    np.testing.assert_allclose(tricube(np.array([0.0, 0.5, -0.5, 1.0, 3.0])), [1.0, (1 - 1 / 8) ** 3, (1 - 1 / 8) ** 3, 0.0, 0.0])


def test_the_kernel_imagery_is_the_mean_shift_where_every_training_situation_is_far():
    from support import transitions

    from mindseye.learn.scoring import mean_shift, mean_shift_predict

    # action 0 pushed the block 3 cells and 1 cell: its mean shift is 2 cells
    before, after = [block(1), block(4)], [block(4), block(5)]
    im = _kernel(before, [0, 0], after, reaches=(2.0,))
    shifts = mean_shift(transitions(LAY, before, [0, 0], after), 2)
    for col in (12, 20):  # 8 and more cells from both: beyond the reach
        p, nexts = im.outcomes(block(col), 0)
        np.testing.assert_array_equal(p, [1.0])
        np.testing.assert_allclose(nexts[0], mean_shift_predict(block(col), 0, shifts, LAY))
        np.testing.assert_array_equal(im.imagine(block(col), 0), block(col + 2))
    np.testing.assert_array_equal(im.imagine(block(12), 1), block(12))  # an action never done: no change
    np.testing.assert_allclose(im.mean_shift(0, leave_out=0), [[1.0, 0.0]])  # without the first push: the second's


def test_the_kernel_imagery_recalls_the_exact_repeat_of_a_training_situation():
    # one logged transition from column 4 that pushed the block 3 cells; others 8 and more cells away
    im = _kernel([block(4), block(12), block(20)], [0, 0, 0], [block(7), block(12), block(20)], reaches=(64.0,))
    p, nexts = im.outcomes(block(4), 0)
    np.testing.assert_array_equal(p, [1.0])
    np.testing.assert_array_equal(nexts[0], block(7))
    np.testing.assert_array_equal(im.imagine(block(4), 0), block(7))


def test_the_repeats_of_one_situation_share_its_probability_and_a_near_one_is_hedged_with_the_prior():
    # three logged repeats from column 2: one pushed the block 8 cells, two left it in place
    im = _kernel([block(2)] * 3, [0, 0, 0], [block(10), block(2), block(2)], reaches=(4.0,))
    p, nexts = im.outcomes(block(2), 0)
    np.testing.assert_allclose(p, [1 / 3, 1 / 3, 1 / 3])
    np.testing.assert_array_equal(nexts, np.stack([block(10), block(2), block(2)]))
    np.testing.assert_allclose(im.imagine(block(2), 0), (block(10) + 2 * block(2)) / 3)
    # 2 cells away (half the reach): alpha = tricube(1/2) = 0.67 to the repeats (equally far: equal
    # weights), carried there; the rest to the mean shift (8/3 cells)
    p, nexts = im.outcomes(block(4), 0)
    alpha = (1 - 1 / 8) ** 3
    np.testing.assert_allclose(p, [alpha / 3] * 3 + [1 - alpha])
    np.testing.assert_array_equal(nexts[0], block(12))
    np.testing.assert_allclose(nexts[3], LAY.pack(translate(LAY.map(block(4))[0], 8 / 3, 0)[None]))
    draws = [im.sample(block(2), 0, g) for g in map(np.random.default_rng, range(600))]
    pushed = np.mean([np.array_equal(d, block(10)) for d in draws])
    assert abs(pushed - 1 / 3) < 0.06  # 600 fair draws: 1/3 +- 0.019 (1 sd)


def test_the_bandwidth_grows_with_the_nearest_distance():
    # logged pushes of 4 cells at columns 2 and 3, a stay at column 9
    im = _kernel([block(2), block(3), block(9)], [0, 0, 0], [block(6), block(7), block(9)], bandwidths=(1.0,), reaches=(256.0,))
    assert im.bandwidth == 1.0 and im.reach == 256.0
    p, _ = im.outcomes(block(2), 0)
    np.testing.assert_allclose(p, [1.0])  # at a logged situation: its one repeat (column 3 is farther)
    # from column 5 the nearest (3) is 2 cells away, column 2 is 3 (within 1 x 2 cells more), 9 is 4
    # (2 more: the edge of the ratio, weight 0)
    p, nexts = im.outcomes(block(5), 0)
    alpha = float(tricube(np.array(2 / 256)))
    w = np.array([1.0, (1 - 0.5**3) ** 3])
    np.testing.assert_allclose(p, list(alpha * w / w.sum()) + [1 - alpha])
    np.testing.assert_array_equal(nexts[0], block(9))  # the push from 3, carried to 5


def test_the_widths_are_chosen_by_leave_one_out_on_the_training_transitions_alone():
    """Action 0 pushes a block 4 cells where it starts left of column 8 and nothing further right,
    logged once at each of four places. Left out, a transition's nearest other is 2 cells away and
    did the same: a long reach (trust it) scores near 0, a reach of 1 cell (the others' mean shift)
    misses."""
    cols = [1, 3, 12, 14]
    before = [block(c) for c in cols]
    after = [block(c + 4) if c < 8 else block(c) for c in cols]
    im = _kernel(before, [0] * 4, after, bandwidths=(1.0,), reaches=(1.0, 256.0))
    assert (im.bandwidth, im.reach) == (1.0, 256.0) and im.validation[(1.0, 256.0)] < 1e-9
    # by hand for reach 1: each transition imagined as the others' mean shift, 4/3 cells for a push,
    # 8/3 for a stay. A push from 1 lands on columns 2-4 (2 and 4 partly, at 2/3 and 1/3, both above
    # a quarter) against 5-6: 6 + 4 wrong cells; a stay at 12 on 14-16 against 12-13: 6 + 4 too
    assert im.validation[(1.0, 1.0)] == pytest.approx(10 / 192)
    # logged twice at each place, a transition's own repeat (distance 0) is left in: any reach recalls it
    twice = _kernel(before * 2, [0] * 8, after * 2, bandwidths=(1.0,), reaches=(1.0, 256.0))
    assert twice.validation == {(1.0, 1.0): 0.0, (1.0, 256.0): 0.0} and twice.reach == 1.0  # a tie: the smaller
