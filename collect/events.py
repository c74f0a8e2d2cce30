"""Interesting events (paper sections 3.3, 4.4): the six HIP detectors and the graded reward.

An event is read off a rollout's before/after situation:

* ``pull``  -- the toy was brought toward the robot into the reachable area;
* ``north`` / ``south`` / ``east`` / ``west`` -- the toy moved at least ``move_threshold`` away
  from / toward the robot / to the robot's right / to its left (whichever axis moved most), and
  was not pulled into reach;
* ``touch`` -- the tool contacted the toy and the toy barely moved (less than ``move_threshold``).

Two non-events complete the labels: ``none`` (nothing of the above) and ``lost`` (the toy left the
table or the view). The same :func:`classify` labels two kinds of evidence:

* what the robot *perceives* (:func:`observe`): the toy's position on the table estimated from
  the PC map (the red blob back-projected through the known camera onto the table, with an
  occlusion-aware fit when the arm hides part of it), and contact felt when the tool, where the
  arm's joints put it, comes within a millimetre of the toy where the first frame showed it
  (vision alone decides when the toy was hidden in that frame);
* the physics ground truth logged beside it: the toy's simulated position and tool-toy contact.

The reward that drives PI^BB (:func:`progress`) is graded: 1 means the target event's threshold
was just reached, more is better, and it grows with how far toward the target the toy moved.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np

from collect.params import param
from collect.perception import CameraModel, PCMapConfig, color_masks, masks_touch

__all__ = [
    "EVENTS",
    "LABELS",
    "EventConfig",
    "Situation",
    "TableArea",
    "ToyShape",
    "classify",
    "observe",
    "progress",
    "Sighting",
    "locate_toy",
    "toy_silhouette",
]

EVENTS: tuple[str, ...] = ("pull", "touch", "north", "south", "east", "west")
LABELS: tuple[str, ...] = (*EVENTS, "none", "lost")


@dataclass(frozen=True)
class EventConfig:
    """Thresholds of the HIP event detectors and of the reward."""

    move_threshold: float = param(0.03, gt=0.0)  # m: a displacement at least this long is a move
    nudge_threshold: float = param(0.006, ge=0.0)  # m: a visible displacement this long implies contact
    contact_gap_px: int = param(1, ge=0)  # tool and toy masks this close in a frame count as contact
    min_toy_pixels: int = param(6, ge=1)  # fewer red pixels than this: the toy is not seen
    occlusion_fraction: float = param(0.8, gt=0.0, le=1.0)  # a blob below this part of the silhouette is occluded
    min_visible: float = param(0.3, ge=0.0, le=1.0)  # a toy less visible than this is not located
    contact_visible: float = param(0.5, ge=0.0, le=1.0)  # masks touching count as contact if the toy is this visible
    felt_contact_margin: float = param(0.001, ge=0.0)  # m: tool this close to the seen toy is contact
    hidden_fraction: float = param(0.9, gt=0.0, le=1.0)  # a toy unseen at the end is hidden if this much of it is covered
    touch_reward_scale: float = param(0.05, gt=0.0)  # m: reward decay of the tool-toy distance for touch
    lost_reward: float = param(-5.0)  # reward of a rollout that loses the toy or diverges: below any push the wrong way
    contact_distance: float = param(0.001, ge=0.0)  # m: ground-truth contact, the tool this close to the toy


class TableArea(NamedTuple):
    """The table top and the reachable area on it, in world x, y (m)."""

    x_range: tuple[float, float]
    y_range: tuple[float, float]
    reach_x: float  # reachable: x < reach_x ...
    reach_y: tuple[float, float]  # ... and y inside this range

    def on_table(self, xy: np.ndarray) -> bool:
        return bool(self.x_range[0] <= xy[0] <= self.x_range[1] and self.y_range[0] <= xy[1] <= self.y_range[1])

    def in_reach(self, xy: np.ndarray) -> bool:
        return bool(xy[0] < self.reach_x and self.reach_y[0] < xy[1] < self.reach_y[1])


class Situation(NamedTuple):
    """Evidence about one rollout: toy position before and after (None if unseen/off), contact."""

    before: np.ndarray | None  # (2,) x, y
    after: np.ndarray | None  # (2,) x, y
    contact: bool


def classify(s: Situation, area: TableArea, cfg: EventConfig) -> str:
    """The label of a rollout (one of :data:`LABELS`)."""
    if s.before is None or s.after is None or not area.on_table(s.before) or not area.on_table(s.after):
        return "lost"
    d = s.after - s.before
    if area.in_reach(s.after) and not area.in_reach(s.before) and d[0] < 0:
        return "pull"
    if np.hypot(*d) >= cfg.move_threshold:
        if abs(d[0]) >= abs(d[1]):
            return "north" if d[0] > 0 else "south"
        return "west" if d[1] > 0 else "east"
    return "touch" if s.contact else "none"


class ToyShape(NamedTuple):
    """The toy as the robot knows it: an upright cylinder standing on the table."""

    radius: float
    half_height: float
    table_top: float


def toy_silhouette(
    camera: CameraModel,
    xy: np.ndarray,
    toy: ToyShape,
    shape: tuple[int, int],
    n_points: int = 24,
    window: tuple[int, int] = (0, 0),
) -> np.ndarray:
    """Boolean mask of the upright toy at ``xy`` as the camera would see it unoccluded: the whole
    image (``shape`` = (H, W)), or a window of that shape whose top-left pixel is ``window``."""
    a = np.linspace(0.0, 2 * np.pi, n_points, endpoint=False)
    ring = np.column_stack([xy[0] + toy.radius * np.cos(a), xy[1] + toy.radius * np.sin(a)])
    pts = np.vstack([np.column_stack([ring, np.full(n_points, z)]) for z in (toy.table_top, toy.table_top + 2 * toy.half_height)])
    uv = camera.project(pts) - (window[1], window[0])
    hull = cv2.convexHull(np.round(uv * 16).astype(np.int32))  # 4 fractional bits
    mask = np.zeros(shape, np.uint8)
    cv2.fillConvexPoly(mask, hull, 1, lineType=cv2.LINE_8, shift=4)
    return mask.astype(bool)


def _fit_cost(
    xy: np.ndarray, red: np.ndarray, free: np.ndarray, camera: CameraModel, toy: ToyShape, window: tuple[int, int]
) -> int:
    sil = toy_silhouette(camera, xy, toy, red.shape, window=window)
    # Red seen outside the silhouette cannot be the toy there; silhouette pixels that are neither red
    # nor hidden behind the robot or the tool would have been seen red.
    return int(np.count_nonzero(red & ~sil) + np.count_nonzero(sil & free))


class Sighting(NamedTuple):
    """The toy in one image: its estimated table position and how much of it is visible."""

    xy: np.ndarray  # (2,) m
    visible: float  # red pixels / pixels of the unoccluded silhouette at xy


def locate_toy(rgb: np.ndarray, camera: CameraModel, toy: ToyShape, pc: PCMapConfig, cfg: EventConfig) -> Sighting | None:
    """Where the toy stands in one image, or None when no red blob is seen.

    The red blob's centroid, back-projected onto the plane of the toy's middle and corrected (one
    step) by the offset the model predicts (the blob is the toy's top and near side, not its
    centre), is within a few millimetres for an unoccluded upright toy. When the arm or the tool
    hides part of it, the position is fitted instead: the silhouette must contain the red pixels,
    and whatever of it is not red must be covered by the robot or the tool (occlusion-aware
    template matching, coarse to fine over a 12 cm square).
    """
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    tool, red = color_masks(rgb, pc, hsv)
    rows, cols = np.nonzero(red)
    if rows.size < cfg.min_toy_pixels:
        return None
    plane = toy.table_top + toy.half_height
    xy = camera.backproject_to_plane(np.array([cols.mean() + 0.5, rows.mean() + 0.5]), plane)[0, :2]
    sil = toy_silhouette(camera, xy, toy, red.shape)
    srows, scols = np.nonzero(sil)
    if srows.size:
        predicted = camera.backproject_to_plane(np.array([scols.mean() + 0.5, srows.mean() + 0.5]), plane)[0, :2]
        xy = xy - (predicted - xy)
    visible = rows.size / max(srows.size, 1)
    if visible >= cfg.occlusion_fraction:
        return Sighting(xy, visible)
    occluder = tool | (hsv[..., 1] < pc.min_saturation)  # the tool's green, the robot's white and grey
    # Fit inside a window around the blob: the toy cannot be seen where no part of it is.
    pad = 40
    r0, r1 = max(rows.min() - pad, 0), rows.max() + pad + 1
    c0, c1 = max(cols.min() - pad, 0), cols.max() + pad + 1
    red, free = red[r0:r1, c0:c1], ~(red | occluder)[r0:r1, c0:c1]
    window = (int(r0), int(c0))
    best = xy
    for half, step in ((0.06, 0.01), (0.01, 0.002)):
        offsets = np.arange(-half, half + 1e-9, step)
        candidates = [best + (dx, dy) for dx in offsets for dy in offsets]
        costs = [_fit_cost(c, red, free, camera, toy, window) for c in candidates]
        best = candidates[int(np.argmin(costs))]
    return Sighting(best, visible)


def _hidden_at(rgb: np.ndarray, xy: np.ndarray, camera: CameraModel, toy: ToyShape, pc: PCMapConfig, cfg: EventConfig) -> bool:
    """Whether the robot or the tool covers (``hidden_fraction`` of) the toy's silhouette at ``xy``."""
    sil = toy_silhouette(camera, xy, toy, rgb.shape[:2])
    if not sil.any():
        return False  # out of the image
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    tool, _ = color_masks(rgb, pc, hsv)
    occluder = tool | (hsv[..., 1] < pc.min_saturation)
    return bool(occluder[sil].mean() >= cfg.hidden_fraction)


def observe(
    frames: Sequence[np.ndarray],
    camera: CameraModel,
    toy: ToyShape,
    pc: PCMapConfig,
    cfg: EventConfig,
    felt_distance: float | None = None,
) -> Situation:
    """What the robot perceives of a rollout from its camera frames (and its arm's joints).

    The toy's position before (after) is read from the first (last) frame in which enough of it is
    visible (``min_visible``); a frame where the arm hides almost all of it tells nothing. When no
    red at all is left in the last frame, the toy is gone (off the table or out of view) unless the
    robot or the tool covers the place where it was last seen. Contact
    is perceived when the tool, where the arm's joints put it, came within ``felt_contact_margin``
    of the toy where the first frame showed it (``felt_distance``, the closest approach). Without
    that distance (the toy was hidden at the start), vision alone decides: the toy was visibly
    nudged, or the tool's and the toy's masks touch in a frame where the toy is mostly visible
    (when the tool hides the toy their masks touch at the occlusion boundary, which is no evidence).
    """
    sightings: dict[int, Sighting | None] = {}

    def sighting(k: int) -> Sighting | None:
        if k not in sightings:
            sightings[k] = locate_toy(frames[k], camera, toy, pc, cfg)
        return sightings[k]

    def first_good(order: Sequence[int]) -> np.ndarray | None:
        """The first frame in ``order`` where the toy is visible enough, else the most visible one."""
        seen = []
        for k in order:
            s = sighting(k)
            if s is not None and s.visible >= cfg.min_visible:
                return s.xy
            if s is not None:
                seen.append(s)
        return max(seen, key=lambda s: s.visible).xy if seen else None

    n = len(frames)
    before = first_good(range(n))  # at the start a hidden toy is just hidden
    after = first_good(range(n - 1, -1, -1))
    if after is not None and sighting(n - 1) is None and not _hidden_at(frames[-1], after, camera, toy, pc, cfg):
        after = None  # no red at the end, and nothing in front of where it was: the toy is gone
    if felt_distance is not None:
        return Situation(before, after, felt_distance <= cfg.felt_contact_margin)
    contact = before is not None and after is not None and np.hypot(*(after - before)) >= cfg.nudge_threshold
    if not contact:
        for k, rgb in enumerate(frames):
            tool, red = color_masks(rgb, pc)
            if masks_touch(red, tool, cfg.contact_gap_px):
                s = sighting(k)
                if s is not None and s.visible >= cfg.contact_visible:
                    contact = True
                    break
    return Situation(before, after, contact)


def progress(
    target: str,
    before: np.ndarray,
    after: np.ndarray | None,
    min_distance: float,
    contact: bool,
    area: TableArea,
    cfg: EventConfig,
) -> float:
    """Graded reward toward ``target``: >= 1 once its threshold is reached, larger the further.

    ``min_distance`` is the closest the tool came to the toy during the rollout (m).
    """
    if after is None:
        return cfg.lost_reward
    d = after - before
    moved = float(np.hypot(*d))
    if target == "touch":
        if not contact:
            return float(np.exp(-max(min_distance, 0.0) / cfg.touch_reward_scale))
        # In contact: best when the toy stays put, below 1 once it is moved rather than touched.
        return 2.0 - moved / cfg.move_threshold
    if target == "pull":
        to_go = max(before[0] - area.reach_x, 1e-6)
        return float((before[0] - after[0]) / to_go)
    axis, sign = {"north": (0, 1.0), "south": (0, -1.0), "west": (1, 1.0), "east": (1, -1.0)}[target]
    return float(sign * d[axis] / cfg.move_threshold)
