"""The PC map: colour filtering into tool and toy planes (section 3.1)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from mindseye.config.collect import PCMapConfig
from mindseye.perception.pc_map import TOOL, TOY, centroid, color_masks, masks_touch, pc_map


def _hsv_pixel(h: int, s: int, v: int) -> np.ndarray:
    """A 1x1 RGB image with exactly this OpenCV HSV (H 0-179), checked by converting back."""
    rgb = cv2.cvtColor(np.array([[[h, s, v]]], np.uint8), cv2.COLOR_HSV2RGB)
    back = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)[0, 0]
    assert tuple(back) == (h, s, v), (h, s, v, tuple(back))
    return rgb


def _canvas() -> np.ndarray:
    img = np.full((24, 32, 3), (140, 100, 60), np.uint8)  # the table's brown
    img[4:8, 20:28] = (220, 20, 20)  # a red block: 4 x 8 pixels
    img[16:20, 0:4] = (30, 190, 40)  # a green block: 4 x 4 pixels
    img[0:2, 0:32] = (235, 235, 230)  # white robot cover
    img[22:24, 0:32] = (107, 110, 117)  # grey robot joint
    return img


def test_masks_select_only_red_and_green():
    green, red = color_masks(_canvas(), PCMapConfig())
    assert red.sum() == 32 and red[4:8, 20:28].all()
    assert green.sum() == 16 and green[16:20, 0:4].all()


def test_map_cells_hold_filled_fractions():
    cfg = PCMapConfig(map_width=8, map_height=6)  # 4 x 4 pixel cells
    m = pc_map(_canvas(), cfg)
    assert m.shape == (2, 6, 8) and m.dtype == np.float32
    expected_toy = np.zeros((6, 8))
    expected_toy[1, 5:7] = 1.0
    np.testing.assert_allclose(m[TOY], expected_toy, atol=1e-6)
    assert m[TOOL][4, 0] == pytest.approx(1.0) and m[TOOL].sum() == pytest.approx(1.0)


def test_centroid_closed_form():
    cfg = PCMapConfig(map_width=32, map_height=24)
    m = pc_map(_canvas(), cfg)
    np.testing.assert_allclose(centroid(m[TOY]), [23.5, 5.5])  # block columns 20..27, rows 4..7
    np.testing.assert_allclose(centroid(m[TOOL]), [1.5, 17.5])
    assert centroid(np.zeros((3, 3))) is None


def test_red_hue_wraps_around_zero():
    img = np.zeros((1, 2, 3), np.uint8)
    img[0, 0] = (230, 10, 40)  # red leaning to magenta: hue just below 180
    img[0, 1] = (230, 40, 10)  # red leaning to orange: hue just above 0
    _, red = color_masks(img, PCMapConfig())
    assert red.all()


@pytest.mark.parametrize(
    ("hsv", "red", "green"),
    [
        ((8, 200, 200), True, False),  # red_hue_max = 8 is in ...
        ((9, 200, 200), False, False),  # ... 9 is not
        ((172, 200, 200), True, False),  # the wrap: 180 - 8 = 172 is red ...
        ((171, 200, 200), False, False),  # ... 171 is not
        ((40, 200, 200), False, True),  # green_hue = (40, 85), both ends in
        ((85, 200, 200), False, True),
        ((39, 200, 200), False, False),
        ((86, 200, 200), False, False),
        ((0, 120, 200), True, False),  # min_saturation = 120 is in ...
        ((0, 119, 200), False, False),  # ... 119 (the robot's white and grey) is not
        ((60, 255, 25), False, True),  # min_value = 25 is in ...
        ((60, 255, 24), False, False),  # ... 24 (a dark shadow) is not
    ],
)
def test_colour_thresholds_at_their_edges(hsv, red, green):
    g, r = color_masks(_hsv_pixel(*hsv), PCMapConfig())
    assert (bool(r[0, 0]), bool(g[0, 0])) == (red, green)


def test_a_blue_object_is_neither_toy_nor_tool():
    """The Fetch's blue object (its rendered colour and the pure hue) passes neither filter."""
    img = np.zeros((1, 3, 3), np.uint8)
    img[0, 0] = (13, 38, 217)  # the blue material (0.05, 0.15, 0.85)
    img[0, 1] = (0, 0, 255)
    img[0, 2] = (40, 60, 120)  # a shaded blue
    green, red = color_masks(img, PCMapConfig())
    assert not red.any() and not green.any()


def test_masks_touch_within_the_gap():
    a = np.zeros((5, 9), bool)
    b = np.zeros((5, 9), bool)
    a[2, 2] = True
    b[2, 5] = True  # two empty pixels between them
    assert not masks_touch(a, b, 1) and not masks_touch(a, b, 2) and masks_touch(a, b, 3)
    assert not masks_touch(a, np.zeros_like(b), 3)


def test_rejects_non_rgb_input():
    with pytest.raises(ValueError, match=r"expected an \(H, W, 3\) uint8 RGB image, got \(4, 4\) uint8"):
        pc_map(np.zeros((4, 4), np.uint8), PCMapConfig())


@pytest.mark.slow
def test_rendered_toy_centroid_follows_the_toy(full_scene):
    """On real renders: moving the toy to the robot's left (+y) moves its map centroid left."""
    cfg = PCMapConfig(map_width=64, map_height=48)
    s = full_scene
    s.reset("larger_gap")
    here = pc_map(s.render(), cfg)
    x, y = s.cfg.toy_position
    s.reset("larger_gap", toy_xy=(x, y + 0.08))
    left = pc_map(s.render(), cfg)
    s.reset("larger_gap", toy_xy=(x - 0.08, y))
    nearer = pc_map(s.render(), cfg)
    c0, c_left, c_near = centroid(here[TOY]), centroid(left[TOY]), centroid(nearer[TOY])
    assert c_left[0] < c0[0] - 2  # columns: left in the image
    assert c_near[1] > c0[1] + 2  # rows: nearer the robot is lower in the image
    assert here[TOY].sum() > 1.0 and here[TOOL].sum() > 1.0  # both objects are seen
    # Only the toy is red: its map mass sits around its centroid, nothing elsewhere.
    rows, cols = np.nonzero(here[TOY] > 0)
    assert np.hypot(cols - c0[0], rows - c0[1]).max() < 6


def test_fit_position_finds_the_grid_minimum_of_a_batched_cost():
    from mindseye.perception.objects import fit_position

    target = np.array([0.4213, -0.0871])
    calls = []

    def costs(candidates):
        calls.append(len(candidates))
        return np.rint(1e6 * ((candidates - target) ** 2).sum(axis=1))

    best = fit_position(np.array([0.40, -0.10]), costs)
    assert calls == [13 * 13, 11 * 11]  # the coarse then the fine stage, each in one call
    np.testing.assert_allclose(best, [0.422, -0.088], atol=1e-9)  # the fine grid's point nearest the target


def test_toy_silhouettes_in_a_window_are_the_image_silhouette_cut_out():
    from mindseye.perception.camera import CameraModel
    from mindseye.perception.objects import ToyShape, toy_silhouette

    tilt = np.radians(20)  # looking down at the table, a little forward
    rotation = np.array([[1, 0, 0], [0, np.cos(tilt), -np.sin(tilt)], [0, np.sin(tilt), np.cos(tilt)]])
    camera = CameraModel(160, 120, 60.0, np.array([0.42, -0.2, 1.0]), rotation)
    toy = ToyShape(0.03, 0.025, 0.58)
    xy = np.array([0.42, -0.05])
    whole = toy_silhouette(camera, xy, toy, (120, 160))
    assert 20 < whole.sum() < 120 * 160 // 2
    part = toy_silhouette(camera, xy, toy, (40, 50), window=(30, 40))
    np.testing.assert_array_equal(part, whole[30:70, 40:90])


def test_pixel_centroid_is_the_index_arrays_mean_to_the_bit():
    from mindseye.perception.objects import _pixel_centroid

    rng = np.random.default_rng(3)
    for density in (0.0, 0.001, 0.05, 0.5, 1.0):
        mask = (rng.random((240, 320)) < density).astype(np.uint8)
        n, centre = _pixel_centroid(mask * 255, 255)
        rows, cols = np.nonzero(mask)
        assert n == rows.size
        if n:  # exactly what averaging the index arrays gives, not merely close
            assert centre[0] == cols.mean() + 0.5 and centre[1] == rows.mean() + 0.5
        else:
            assert centre is None
    n, centre = _pixel_centroid(np.pad(np.ones((3, 2), np.uint8), ((5, 0), (7, 0))), 1)  # rows 5-7, columns 7-8
    assert n == 6 and centre.tolist() == [8.0, 6.5]


def test_locate_toy_reads_the_blob_as_the_index_arrays_do():
    """The red blob's count and centroid (OpenCV's row and column sums) give the sighting that the
    blob's pixel indices give, for a visible toy and for one a grey occluder hides the most of."""
    from mindseye.config.collect import EventConfig
    from mindseye.perception.camera import CameraModel
    from mindseye.perception.objects import ToyShape, locate_toy, toy_silhouette

    tilt = np.radians(20)
    rotation = np.array([[1, 0, 0], [0, np.cos(tilt), -np.sin(tilt)], [0, np.sin(tilt), np.cos(tilt)]])
    camera = CameraModel(160, 120, 60.0, np.array([0.42, -0.2, 1.0]), rotation)
    toy, plane = ToyShape(0.03, 0.025, 0.58), 0.58 + 0.025
    pc, ev = PCMapConfig(), EventConfig()
    for xy, hide in ((np.array([0.42, -0.05]), 0), (np.array([0.40, -0.03]), 0), (np.array([0.43, -0.06]), 7)):
        sil = toy_silhouette(camera, xy, toy, (120, 160))
        img = np.full((120, 160, 3), (140, 100, 60), np.uint8)
        img[sil] = (220, 20, 20)
        if hide:  # a grey bar over the blob's top rows
            top = np.nonzero(sil.any(axis=1))[0]
            img[: top[0] + hide + 1] = np.where(sil[: top[0] + hide + 1, :, None], (107, 110, 117), img[: top[0] + hide + 1])
        s = locate_toy(img, camera, toy, pc, ev)
        rows, cols = np.nonzero(color_masks(img, pc)[1])
        guess = camera.backproject_to_plane(np.array([cols.mean() + 0.5, rows.mean() + 0.5]), plane)[0, :2]
        srows, scols = np.nonzero(toy_silhouette(camera, guess, toy, (120, 160)))
        predicted = camera.backproject_to_plane(np.array([scols.mean() + 0.5, srows.mean() + 0.5]), plane)[0, :2]
        assert s.visible == rows.size / srows.size
        if s.visible >= ev.occlusion_fraction:
            assert np.array_equal(s.xy, guess - (predicted - guess))
        else:  # the occlusion-aware fit: near the true place
            assert hide and np.linalg.norm(s.xy - xy) < 0.01
