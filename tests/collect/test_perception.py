"""The PC map: colour filtering into tool and toy planes (section 3.1)."""

from __future__ import annotations

import numpy as np
import pytest

from collect.perception import TOOL, TOY, PCMapConfig, centroid, color_masks, pc_map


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


def test_rejects_non_rgb_input():
    with pytest.raises(ValueError, match=r"expected an \(H, W, 3\) uint8 RGB image, got \(4, 4\) uint8"):
        pc_map(np.zeros((4, 4), np.uint8), PCMapConfig())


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
