"""Whether a test succeeded, judged from its end state twice: by the physics and by the camera.

Pure functions of what a test recorded (the object's pose, the final camera frame), so a reader can
judge a hand-made end state the same way (``tests/evaluate/test_judge.py``). The physics judgement
is the task's definition (section 4.2: the toy lies in the reachable area; section 5.3: the object
went to the side the users want for its colour); the camera's is what the robot itself could tell.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from mindseye.config.collect import EventConfig, PCMapConfig, SortingConfig
from mindseye.events import ICubSceneInfo, judge_fetch, toy_in_reach
from mindseye.perception.camera import CameraModel
from mindseye.perception.fetch_object import locate_object, object_shape
from mindseye.perception.objects import locate_toy

__all__ = ["Judged", "fetch_sorted", "toy_retrieved"]


class Judged(NamedTuple):
    physics: bool
    camera: bool


def toy_retrieved(
    toy_position: np.ndarray,
    at_rest: bool,
    frame: np.ndarray,
    camera: CameraModel,
    scene: ICubSceneInfo,
    events: EventConfig,
    pc: PCMapConfig,
) -> Judged:
    """Experiment 1: the toy (its centre (3,), physics) rests on the table in the reachable area; the
    camera's judgement: the final frame locates the toy (at least ``min_visible`` of it seen) there.
    A toy still rolling (``at_rest`` False) is retrieved by neither: it is not yet anywhere."""
    seen = locate_toy(frame, camera, scene.toy, pc, events)
    by_camera = seen is not None and seen.visible >= events.min_visible and scene.area.in_reach(np.asarray(seen.xy))
    return Judged(bool(at_rest and toy_in_reach(np.asarray(toy_position, float), scene)), bool(at_rest and by_camera))


def fetch_sorted(
    start: np.ndarray,
    end: np.ndarray,
    frame: np.ndarray,
    camera: CameraModel,
    color: str,
    cfg: SortingConfig,
    pc: PCMapConfig,
    side_offset: float,
) -> Judged:
    """Experiment 2: the object (centre (3,) at the test's start and end, physics) moved to its
    colour's side (:func:`mindseye.events.judge_fetch`, from start to end); the camera's judgement:
    the final frame locates the object on that side, beyond ``side_offset`` from the placement centre
    (the learn stage's goal region)."""
    goal = cfg.goals.get(color, "")
    physics = judge_fetch(np.asarray(start, float), np.asarray(end, float), goal, cfg).goal_reached
    seen = locate_object(frame, camera, object_shape(cfg.scene), pc, cfg.min_object_pixels, cfg.occlusion_fraction)
    by_camera = False
    if seen is not None and goal:
        dy = float(seen.xy[1]) - cfg.scene.placement_center[1]
        by_camera = dy > side_offset if goal == "left" else dy < -side_offset
    return Judged(bool(physics), bool(by_camera))
