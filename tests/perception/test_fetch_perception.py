"""What the Fetch sees, without a simulator: the object channel, colour detection, the object's place."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from mindseye.config.collect import PCMapConfig
from mindseye.config.params import from_mapping
from mindseye.errors import ConfigError
from mindseye.perception.camera import CameraModel
from mindseye.perception.fetch_object import ObjectShape, locate_object, object_silhouette, silhouette_area
from mindseye.perception.pc_map import OBJECT, TOY, color_masks, detect_color, object_map, object_masks, pc_map

RED, BLUE, TABLE, GREY = (220, 20, 20), (13, 38, 217), (140, 100, 60), (107, 110, 117)


def _hsv_pixel(h: int, s: int, v: int) -> np.ndarray:
    rgb = cv2.cvtColor(np.array([[[h, s, v]]], np.uint8), cv2.COLOR_HSV2RGB)
    assert tuple(cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)[0, 0]) == (h, s, v)
    return rgb


def _canvas(color: tuple[int, int, int]) -> np.ndarray:
    img = np.full((24, 32, 3), TABLE, np.uint8)
    img[4:8, 20:28] = color  # a 4 x 8 pixel object
    img[0:2] = (235, 235, 230)  # the robot's white
    return img


def test_the_object_channel_sees_a_red_and_a_blue_object_at_the_same_place_alike():
    cfg = PCMapConfig(map_width=8, map_height=6)  # 4 x 4 pixel cells
    red, blue = object_map(_canvas(RED), cfg), object_map(_canvas(BLUE), cfg)
    assert red.shape == (1, 6, 8) and red.dtype == np.float32
    expected = np.zeros((6, 8))
    expected[1, 5:7] = 1.0
    np.testing.assert_allclose(red[OBJECT], expected, atol=1e-6)
    np.testing.assert_array_equal(red, blue)
    # The iCub's map is unchanged: its toy channel is red only.
    assert pc_map(_canvas(RED), cfg)[TOY].sum() == pytest.approx(2.0) and pc_map(_canvas(BLUE), cfg)[TOY].sum() == 0.0


def test_object_masks_split_red_from_blue_and_red_is_the_toys_red():
    img = _canvas(RED)
    img[16:20, 0:4] = BLUE
    red, blue = object_masks(img, PCMapConfig())
    assert red.sum() == 32 and blue.sum() == 16 and blue[16:20, 0:4].all()
    np.testing.assert_array_equal(red, color_masks(img, PCMapConfig())[1])


@pytest.mark.parametrize(
    ("hsv", "blue"),
    [
        ((100, 200, 200), True),  # blue_hue = (100, 130), both ends in
        ((130, 200, 200), True),
        ((99, 200, 200), False),
        ((131, 200, 200), False),
        ((116, 120, 200), True),  # min_saturation = 120 is in ...
        ((116, 119, 200), False),  # ... 119 is not
        ((116, 255, 24), False),  # min_value = 25: a dark shadow is not
    ],
)
def test_blue_thresholds_at_their_edges(hsv, blue):
    red, found = object_masks(_hsv_pixel(*hsv), PCMapConfig())
    assert bool(found[0, 0]) == blue and not red.any()


def test_colour_detection():
    cfg = PCMapConfig()
    assert detect_color(_canvas(RED), cfg, 6) == "red" and detect_color(_canvas(BLUE), cfg, 6) == "blue"
    assert detect_color(_canvas(RED), cfg, 33) == ""  # 32 pixels: fewer than asked for, nothing seen
    both = _canvas(BLUE)
    both[4:5, 20:28] = RED  # 8 red and 24 blue pixels: the larger blob is the object
    assert detect_color(both, cfg, 6) == "blue"
    assert detect_color(np.full((8, 8, 3), TABLE, np.uint8), cfg, 1) == ""


def test_pc_config_rejects_overlapping_hue_bands():
    with pytest.raises(ConfigError, match=r"^pc\.blue_hue: \[60, 110\] overlaps the red or the green band$"):
        from_mapping(PCMapConfig, {"blue_hue": [60, 110]}, prefix="pc")
    with pytest.raises(ConfigError, match=r"^pc\.blue_hue: expected \[low, high\], got \[130, 100\]$"):
        from_mapping(PCMapConfig, {"blue_hue": [130, 100]}, prefix="pc")


# -- the object's place from an image ----------------------------------------------------------


def _head_camera(width: int = 160, height: int = 120) -> CameraModel:
    """A camera like the Fetch's head camera: 1 m up, 0.16 m forward, looking down 45 degrees."""
    a = np.deg2rad(45.0)
    forward = np.array([np.cos(a), 0.0, -np.sin(a)])
    x = np.array([0.0, -1.0, 0.0])  # image right = the robot's right
    z = -forward  # a MuJoCo camera looks along its -z
    return CameraModel(width, height, 60.0, np.array([0.165, 0.02, 1.02]), np.column_stack([x, np.cross(z, x), z]))


BOX = ObjectShape("box", 0.0225, 0.40)


def _picture(camera: CameraModel, xy: np.ndarray, color=RED, shape: ObjectShape = BOX) -> np.ndarray:
    """The object painted on the table where at least half of a pixel shows it (8 x 8 supersampling)."""
    k, (h, w) = 8, (camera.height, camera.width)
    fine = object_silhouette(camera._replace(width=k * w, height=k * h), xy, shape, (k * h, k * w))
    img = np.full((h, w, 3), TABLE, np.uint8)
    img[fine.reshape(h, k, w, k).mean(axis=(1, 3)) >= 0.5] = color
    return img


@pytest.mark.parametrize("shape", [BOX, ObjectShape("cylinder", 0.0225, 0.40)], ids=["box", "cylinder"])
@pytest.mark.parametrize("color", [RED, BLUE], ids=["red", "blue"])
def test_an_unoccluded_object_is_located_from_its_blob(shape, color):
    camera = _head_camera()
    for xy in ([0.80, 0.0], [0.74, 0.10], [0.86, -0.10]):
        xy = np.array(xy)
        found = locate_object(_picture(camera, xy, color, shape), camera, shape, PCMapConfig(), 6, 0.8)
        assert np.linalg.norm(found.xy - xy) < 0.003 and found.visible > 0.9


def test_a_half_hidden_object_is_fitted_to_what_shows_and_what_covers_it():
    camera, xy = _head_camera(), np.array([0.80, 0.03])
    img = _picture(camera, xy)
    rows, cols = np.nonzero(object_silhouette(camera, xy, BOX, img.shape[:2]))
    img[rows.min() + (rows.max() - rows.min()) // 2 :, cols.min() - 3 : cols.max() + 4] = GREY  # the hand over its near half
    naive = locate_object(img, camera, BOX, PCMapConfig(), 6, 0.0)  # no fit: the visible half's centre
    found = locate_object(img, camera, BOX, PCMapConfig(), 6, 0.8)
    assert found.visible < 0.7
    # Within a pixel (1.3 cm along x on the table at 160 x 120), where the blob's centre is 2 cm off.
    assert np.linalg.norm(found.xy - xy) < 0.008 and np.linalg.norm(naive.xy - xy) > 0.015


def test_no_object_no_place():
    camera = _head_camera()
    assert locate_object(np.full((120, 160, 3), TABLE, np.uint8), camera, BOX, PCMapConfig(), 6, 0.8) is None
    area = silhouette_area(camera, np.array([0.8, 0.0]), BOX)
    assert 20 < area < object_silhouette(camera, np.array([0.8, 0.0]), BOX, (120, 160)).sum()
