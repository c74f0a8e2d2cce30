"""The Fetch's outcomes as pure functions of what an action recorded (experiment 2, section 5).

:func:`fetch_outcome` labels an action by the object's displacement
(physics); :func:`perceive_fetch` is what the robot sees of it: the object's colour in the image
before the action (the object-information units, section 5.2) and where the image after it shows
the object.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from mindseye.config.collect import FetchSceneConfig, PCMapConfig, SortingConfig
from mindseye.perception.camera import CameraModel
from mindseye.perception.fetch_object import locate_object, object_shape
from mindseye.perception.objects import Sighting
from mindseye.perception.pc_map import detect_color

__all__ = ["FetchJudgement", "FetchPerception", "fetch_outcome", "judge_fetch", "object_on_table", "perceive_fetch"]


class FetchJudgement(NamedTuple):
    label: str  # one of OUTCOMES
    goal_reached: bool  # the object went to the side the users want for its colour


class FetchPerception(NamedTuple):
    """What the robot sees of one action: the object information and where the object went."""

    color: str  # detected in the image before the action (section 5.2), "" if no object is seen there
    after: Sighting | None  # the object located in the image after it, None if not seen


def perceive_fetch(
    before: np.ndarray, after: np.ndarray, camera: CameraModel, cfg: SortingConfig, pc: PCMapConfig
) -> FetchPerception:
    """Colour detection on the image ``before`` an action and the object's place in the image
    ``after`` it ((H, W, 3) uint8 RGB each): at collection or on a logged episode alike."""
    return FetchPerception(
        detect_color(before, pc, cfg.min_object_pixels),
        locate_object(after, camera, object_shape(cfg.scene), pc, cfg.min_object_pixels, cfg.occlusion_fraction),
    )


def object_on_table(position: np.ndarray, scene: FetchSceneConfig) -> bool:
    """Whether the object (its centre, (3,)) still rests on the table top: not pushed off, not lifted."""
    x, y, z = position
    (tx, ty), (sx, sy) = scene.table_center, scene.table_size
    on_top = abs(z - (scene.table_top + scene.object_half_size)) < 0.01
    return bool(on_top and abs(x - tx) <= sx and abs(y - ty) <= sy)


def fetch_outcome(before: np.ndarray, after: np.ndarray, on_table: bool, threshold: float) -> str:
    """What an action did to the object (positions (3,) before and after, physics), one of OUTCOMES.

    ``knocked_off`` if it left the table; ``not_moved`` if it moved less than ``threshold`` along
    both x and y; otherwise named by the axis it moved most along: ``moved_left`` (+y) or
    ``moved_right`` sideways, ``pushed_forward`` (+x, away from the robot) or ``pushed_back``.
    """
    if not on_table:
        return "knocked_off"
    dx, dy = after[0] - before[0], after[1] - before[1]
    if max(abs(dx), abs(dy)) < threshold:
        return "not_moved"
    if abs(dy) >= abs(dx):
        return "moved_left" if dy > 0 else "moved_right"
    return "pushed_forward" if dx > 0 else "pushed_back"


def judge_fetch(before: np.ndarray, after: np.ndarray, goal: str, cfg: SortingConfig) -> FetchJudgement:
    """Label one action from the object's position before and after it (each (3,), physics)."""
    label = fetch_outcome(before, after, object_on_table(after, cfg.scene), cfg.moved_threshold)
    return FetchJudgement(label, (label == "moved_left" and goal == "left") or (label == "moved_right" and goal == "right"))
