"""The success judges on hand-made end states: the physics' and the camera's judgement."""

from __future__ import annotations

import numpy as np
import pytest

from mindseye.config.collect import EventConfig, ICubToolSceneConfig, PCMapConfig, SortingConfig
from mindseye.evaluate.judge import fetch_sorted, toy_retrieved
from mindseye.events import icub_scene_info
from mindseye.perception.camera import CameraModel
from mindseye.perception.fetch_object import object_shape, object_silhouette
from mindseye.perception.objects import toy_silhouette

ICUB = ICubToolSceneConfig()
INFO = icub_scene_info(ICUB)
SORT = SortingConfig()
PC = PCMapConfig()
EVENTS = EventConfig()
TOY_Z = ICUB.table_top + ICUB.toy_half_height
OBJ_Z = SORT.scene.table_top + SORT.scene.object_half_size
# Straight down from 0.9 m above the point (x0, y0): image right = world -y, image up = world +x.
DOWN = np.column_stack([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def _camera(x0: float, y0: float, z: float) -> CameraModel:
    return CameraModel(320, 240, 60.0, np.array([x0, y0, z + 0.9]), DOWN)


def _frame(mask: np.ndarray | None, rgb: tuple[int, int, int]) -> np.ndarray:
    img = np.full((240, 320, 3), (150, 140, 120), np.uint8)  # an unsaturated table
    if mask is not None:
        img[mask] = rgb
    return img


@pytest.mark.parametrize(
    ("xy", "physics"),
    [((0.30, -0.10), True), ((0.42, -0.10), False), ((0.30, 0.35), False)],
)
def test_toy_retrieved_by_physics_and_camera(xy, physics):
    cam = _camera(0.36, -0.08, TOY_Z)
    frame = _frame(toy_silhouette(cam, np.array(xy), INFO.toy, (240, 320)), (220, 20, 20))
    judged = toy_retrieved(np.array([*xy, TOY_Z]), True, frame, cam, INFO, EVENTS, PC)
    assert judged.physics is physics
    assert judged.camera is physics  # the painted toy stands where the physics puts it


def test_a_toy_off_the_table_or_unseen_is_not_retrieved():
    cam = _camera(0.36, -0.08, TOY_Z)
    fallen = toy_retrieved(np.array([0.30, -0.10, 0.1]), True, _frame(None, (0, 0, 0)), cam, INFO, EVENTS, PC)
    assert fallen == (False, False)
    # in reach by the physics, but the camera sees no red: only the physics says retrieved
    hidden = toy_retrieved(np.array([0.30, -0.10, TOY_Z]), True, _frame(None, (0, 0, 0)), cam, INFO, EVENTS, PC)
    assert hidden == (True, False)


def test_a_toy_still_rolling_is_not_retrieved():
    """In reach and in view, but moving when the test ended: neither judge calls it retrieved."""
    cam = _camera(0.36, -0.08, TOY_Z)
    frame = _frame(toy_silhouette(cam, np.array([0.30, -0.10]), INFO.toy, (240, 320)), (220, 20, 20))
    assert toy_retrieved(np.array([0.30, -0.10, TOY_Z]), False, frame, cam, INFO, EVENTS, PC) == (False, False)


@pytest.mark.parametrize(
    ("color", "end_y", "physics", "camera"),
    [
        ("red", 0.20, True, True),  # red goes left (+y)
        ("blue", 0.20, False, False),  # blue goes right
        ("blue", -0.20, True, True),
        ("red", 0.08, True, False),  # moved left past the threshold but not into the camera's goal region
        ("red", 0.02, False, False),  # not moved
    ],
)
def test_fetch_sorted(color, end_y, physics, camera):
    shape = object_shape(SORT.scene)
    cam = _camera(0.8, 0.0, OBJ_Z)
    rgb = (220, 20, 20) if color == "red" else (20, 40, 220)
    start, end = np.array([0.8, 0.0, OBJ_Z]), np.array([0.8, end_y, OBJ_Z])
    frame = _frame(object_silhouette(cam, end[:2], shape, (240, 320)), rgb)
    judged = fetch_sorted(start, end, frame, cam, color, SORT, PC, side_offset=0.15)
    assert judged == (physics, camera)


def test_an_object_knocked_off_the_table_is_not_sorted():
    cam = _camera(0.8, 0.0, OBJ_Z)
    start, end = np.array([0.8, 0.0, OBJ_Z]), np.array([0.8, 0.5, 0.05])
    assert fetch_sorted(start, end, _frame(None, (0, 0, 0)), cam, "red", SORT, PC, 0.15) == (False, False)
