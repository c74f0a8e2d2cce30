"""Where the toy is in a camera image (the HIP detectors' eyes, section 3.3).

The toy is a red upright cylinder on the table. :func:`locate_toy` reads its table position from
the red blob of one image, back-projected through the known camera; when the arm or the tool hides
part of it the position is fitted so that the silhouette contains the red pixels and whatever of it
is not red is covered by the robot (occlusion-aware template matching). Everything here works on a
logged image and a logged :class:`~mindseye.perception.camera.CameraModel`: no simulator.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Literal, NamedTuple, cast

import cv2
import numpy as np

from mindseye.config.collect import EventConfig, PCMapConfig
from mindseye.perception.camera import CameraModel
from mindseye.perception.pc_map import check_rgb, color_masks, red_mask

__all__ = ["Sighting", "ToyShape", "blob_window", "fit_position", "hidden_at", "locate_toy", "toy_silhouette"]


class ToyShape(NamedTuple):
    """The toy as the robot knows it: an upright cylinder standing on the table."""

    radius: float
    half_height: float
    table_top: float


def _outline_uv(camera: CameraModel, xys: np.ndarray, toy: ToyShape, n_points: int = 24) -> np.ndarray:
    """Pixel coordinates (N, 2 n_points, 2) of the toy's bottom and top rims at each of ``xys`` (N, 2)."""
    a = np.linspace(0.0, 2 * np.pi, n_points, endpoint=False)
    ring = toy.radius * np.column_stack([np.cos(a), np.sin(a)])  # (n, 2)
    xys = np.atleast_2d(xys)
    pts = np.empty((len(xys), 2, n_points, 3))
    pts[..., :2] = xys[:, None, None, :] + ring
    pts[:, 0, :, 2], pts[:, 1, :, 2] = toy.table_top, toy.table_top + 2 * toy.half_height
    return camera.project(pts.reshape(-1, 3)).reshape(len(xys), 2 * n_points, 2)


def _fill(uv: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """The filled convex hull of image points ``uv`` (M, 2) as a boolean mask of ``shape``."""
    hull = cv2.convexHull(np.round(uv * 16).astype(np.int32))  # 4 fractional bits
    mask = np.zeros(shape, np.uint8)
    cv2.fillConvexPoly(mask, hull, 1, lineType=cv2.LINE_8, shift=4)
    return mask.view(bool)


def _pixel_centroid(mask: np.ndarray, value: int) -> tuple[int, np.ndarray | None]:
    """(count, centroid (column, row) + 0.5) of the pixels of a uint8 mask (H, W) of 0 and ``value``:
    the same numbers as counting and averaging ``np.nonzero``'s indices (the sums are exact
    integers), a few times faster (OpenCV's row and column sums instead of the index arrays)."""
    columns = cv2.reduce(mask, 0, cv2.REDUCE_SUM, dtype=cv2.CV_32S)[0].astype(np.int64)
    total = int(columns.sum()) // value
    if total == 0:
        return 0, None
    rows = cv2.reduce(mask, 1, cv2.REDUCE_SUM, dtype=cv2.CV_32S)[:, 0].astype(np.int64)
    sum_c, sum_r = int(columns @ np.arange(mask.shape[1])) // value, int(rows @ np.arange(mask.shape[0])) // value
    return total, np.array([sum_c / total + 0.5, sum_r / total + 0.5])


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
    return _fill(_outline_uv(camera, xy, toy, n_points)[0] - (window[1], window[0]), shape)


def _fit_costs(
    xys: np.ndarray, red: np.ndarray, free: np.ndarray, camera: CameraModel, toy: ToyShape, window: tuple[int, int]
) -> np.ndarray:
    # Red seen outside the silhouette cannot be the toy there; silhouette pixels that are neither red
    # nor hidden behind the robot or the tool would have been seen red. All candidates are projected
    # at once; the masks are filled one by one.
    out = np.empty(len(xys), np.int64)
    n_red = np.count_nonzero(red)
    for i, uv in enumerate(_outline_uv(camera, xys, toy) - (window[1], window[0])):
        sil = _fill(uv, red.shape)
        out[i] = n_red - np.count_nonzero(red & sil) + np.count_nonzero(sil & free)
    return out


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
    check_rgb(rgb)
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    red8 = red_mask(hsv, pc)
    n_red, blob = _pixel_centroid(red8, 255)
    if n_red < cfg.min_toy_pixels:
        return None
    plane = toy.table_top + toy.half_height
    # n_red >= min_toy_pixels (a config bound >= 1): the blob has a centroid
    xy = camera.backproject_to_plane(cast(np.ndarray, blob), plane)[0, :2]
    sil = toy_silhouette(camera, xy, toy, red8.shape).view(np.uint8)
    n_sil, centre = _pixel_centroid(sil, 1)
    if centre is not None:
        predicted = camera.backproject_to_plane(centre, plane)[0, :2]
        xy = xy - (predicted - xy)
    visible = n_red / max(n_sil, 1)
    if visible >= cfg.occlusion_fraction:
        return Sighting(xy, visible)
    tool, red = color_masks(rgb, pc, hsv)
    occluder = tool | (hsv[..., 1] < pc.min_saturation)  # the tool's green, the robot's white and grey
    # Fit inside a window around the blob: the toy cannot be seen where no part of it is.
    rows, cols = np.nonzero(red)
    r0, r1, c0, c1 = blob_window(rows, cols)
    red, free = red[r0:r1, c0:c1], ~(red | occluder)[r0:r1, c0:c1]
    window = (r0, c0)
    best = fit_position(xy, lambda c: _fit_costs(c, red, free, camera, toy, window))
    return Sighting(best, visible)


FIT_PAD = 40  # px around the blob searched by the occlusion-aware fits
FIT_STAGES = ((0.06, 0.01), (0.01, 0.002))  # (half width, step) of the coarse and the fine grid [m]


def blob_window(rows: np.ndarray, cols: np.ndarray, pad: int = FIT_PAD) -> tuple[int, int, int, int]:
    """Rows r0:r1 and columns c0:c1 of the window ``pad`` pixels around a blob's pixels."""
    return int(max(rows.min() - pad, 0)), int(rows.max() + pad + 1), int(max(cols.min() - pad, 0)), int(cols.max() + pad + 1)


def fit_position(
    start: np.ndarray,
    costs: Callable[[np.ndarray], np.ndarray | Sequence[float]],
    stages: tuple[tuple[float, float], ...] = FIT_STAGES,
    ties: Literal["first", "mean"] = "first",
) -> np.ndarray:
    """Coarse-to-fine grid search of a table position (2,) around ``start`` minimising a cost
    (each stage a square of ``half`` width at ``step``, centred on the best of the stage before;
    ``costs`` maps the stage's candidates (N, 2) to their costs (N,)).
    Among equal costs the first candidate wins, or with ``ties="mean"`` their middle."""
    best = np.asarray(start, float)
    for half, step in stages:
        offsets = np.arange(-half, half + 1e-9, step)
        candidates = np.array([best + (dx, dy) for dx in offsets for dy in offsets])
        c = np.asarray(costs(candidates))
        best = candidates[int(np.argmin(c))] if ties == "first" else candidates[c == c.min()].mean(axis=0)
    return best


def hidden_at(rgb: np.ndarray, xy: np.ndarray, camera: CameraModel, toy: ToyShape, pc: PCMapConfig, cfg: EventConfig) -> bool:
    """Whether the robot or the tool covers (``hidden_fraction`` of) the toy's silhouette at ``xy``."""
    sil = toy_silhouette(camera, xy, toy, rgb.shape[:2])
    if not sil.any():
        return False  # out of the image
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    tool, _ = color_masks(rgb, pc, hsv)
    occluder = tool | (hsv[..., 1] < pc.min_saturation)
    return bool(occluder[sil].mean() >= cfg.hidden_fraction)
