"""Where the Fetch's object is in a camera image, whatever its colour (experiment 2, section 5).

The object is one red or blue box (or upright cylinder) resting on the table. :func:`locate_object`
reads its table position from the red-or-blue blob of one image (the PC map's object channel,
:func:`mindseye.perception.pc_map.object_masks`), back-projected through the known camera; when the
arm hides part of it, the position is fitted so that the silhouette contains the object's pixels
and whatever of it is not object-coloured is covered by the robot (occlusion-aware template
matching, as :func:`mindseye.perception.objects.locate_toy` does for the iCub's toy). Everything here
works on a logged image and a logged :class:`~mindseye.perception.camera.CameraModel`: no simulator.
"""

from __future__ import annotations

from typing import Literal, NamedTuple

import cv2
import numpy as np

from mindseye.config.collect import FetchSceneConfig, PCMapConfig
from mindseye.perception.camera import CameraModel
from mindseye.perception.objects import Sighting, blob_window, fit_position
from mindseye.perception.pc_map import object_masks

__all__ = ["ObjectShape", "Sighting", "locate_object", "object_shape", "object_silhouette", "silhouette_area"]

_CORRECTIONS = 3  # fixed-point steps from the blob's centre to the object's


class ObjectShape(NamedTuple):
    """The object as the robot knows it: its shape, half size and the table it rests on [m]."""

    kind: Literal["box", "cylinder"]
    half_size: float  # half edge of the box; radius and half height of the cylinder
    table_top: float


def object_shape(cfg: FetchSceneConfig) -> ObjectShape:
    return ObjectShape(cfg.object_shape, cfg.object_half_size, cfg.table_top)


def _outline(xy: np.ndarray, shape: ObjectShape, n_points: int = 24) -> np.ndarray:
    """Points (N, 3) whose convex hull is the object at ``xy`` (a box upright and unturned)."""
    h = shape.half_size
    if shape.kind == "box":
        base = np.array([[sx, sy] for sx in (-h, h) for sy in (-h, h)])
    else:
        a = np.linspace(0.0, 2 * np.pi, n_points, endpoint=False)
        base = h * np.column_stack([np.cos(a), np.sin(a)])
    ring = np.asarray(xy, float)[:2] + base
    return np.vstack([np.column_stack([ring, np.full(len(ring), z)]) for z in (shape.table_top, shape.table_top + 2 * h)])


def _hull(camera: CameraModel, xy: np.ndarray, shape: ObjectShape, window: tuple[int, int]) -> np.ndarray:
    """Convex hull of the object's image, in OpenCV coordinates with 4 fractional bits (k, 1, 2)."""
    # Our pixel (i, j) covers [i, i + 1); OpenCV draws with pixel centres at integer coordinates.
    uv = camera.project(_outline(xy, shape)) - (window[1] + 0.5, window[0] + 0.5)
    return cv2.convexHull(np.round(uv * 16).astype(np.int32))


def object_silhouette(
    camera: CameraModel, xy: np.ndarray, shape: ObjectShape, size: tuple[int, int], window: tuple[int, int] = (0, 0)
) -> np.ndarray:
    """Boolean mask of the object at ``xy`` as the camera would see it unoccluded: the whole image
    (``size`` = (H, W)), or a window of that size whose top-left pixel is ``window`` (row, column).
    Every pixel the outline touches is in it.

    A box is drawn unturned: a push can turn it, which moves its outline's centre by well under the
    tolerance the figures use (a box 4.5 cm wide turned 45 degrees grows by 0.9 cm at most).
    """
    mask = np.zeros(size, np.uint8)
    cv2.fillConvexPoly(mask, _hull(camera, xy, shape, window), 1, lineType=cv2.LINE_8, shift=4)
    return mask.astype(bool)


def silhouette_area(camera: CameraModel, xy: np.ndarray, shape: ObjectShape) -> float:
    """Area [px^2] of the unoccluded object's image at ``xy`` (the outline's, not its pixel count:
    at a few pixels across, the pixels an outline touches are up to half as many again)."""
    return float(cv2.contourArea(_hull(camera, xy, shape, (0, 0)))) / 256.0


def _outline_centroid(camera: CameraModel, xy: np.ndarray, shape: ObjectShape) -> np.ndarray:
    """Area centroid (u, v) of the unoccluded object's image, in our pixel coordinates."""
    uv = camera.project(_outline(xy, shape)).astype(np.float32)
    m = cv2.moments(cv2.convexHull(uv))
    return np.array([m["m10"] / m["m00"], m["m01"] / m["m00"]])


def locate_object(
    rgb: np.ndarray,
    camera: CameraModel,
    shape: ObjectShape,
    pc: PCMapConfig,
    min_pixels: int,
    occlusion_fraction: float,
) -> Sighting | None:
    """Where the object rests on the table in one image, or None when fewer than ``min_pixels``
    red or blue pixels are seen.

    The blob's centroid is back-projected onto the plane of the object's middle and corrected (a
    few fixed-point steps) by the offset the model predicts (the blob is the object's top and near side, not its
    centre). When the blob covers less than ``occlusion_fraction`` of the silhouette's area
    (``Sighting.visible``, at most 1), the
    position is fitted instead, coarse to fine over a 12 cm square: the silhouette must contain the
    object's pixels, and whatever of it is not object-coloured must be covered by the robot (its
    white and grey, below ``pc.min_saturation``).
    """
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    red, blue = object_masks(rgb, pc, hsv)
    seen = red | blue
    rows, cols = np.nonzero(seen)
    if rows.size < min_pixels:
        return None
    plane = shape.table_top + shape.half_size
    xy = camera.backproject_to_plane(np.array([cols.mean() + 0.5, rows.mean() + 0.5]), plane)[0, :2]
    blob = xy
    for _ in range(_CORRECTIONS):
        # The outline's area centroid, not its pixels': smooth in xy, so the steps converge.
        predicted = camera.backproject_to_plane(_outline_centroid(camera, xy, shape), plane)[0, :2]
        xy = xy - (predicted - blob)
    # The blob's edge pixels are mixed with the table's colour and pass the filter or not: a whole
    # object is seen as 0.8-1.2 of its outline's area.
    visible = min(1.0, rows.size / max(silhouette_area(camera, xy, shape), 1.0))
    if visible >= occlusion_fraction:
        return Sighting(xy, visible)
    r0, r1, c0, c1 = blob_window(rows, cols)
    robot = hsv[..., 1] < pc.min_saturation
    obj, free = seen[r0:r1, c0:c1], ~(seen | robot)[r0:r1, c0:c1]
    window = (r0, c0)

    def cost(c: np.ndarray) -> int:
        s = object_silhouette(camera, c, shape, obj.shape, window)
        # Object pixels outside the silhouette cannot be the object there; silhouette pixels that are
        # neither object-coloured nor behind the robot would have been seen.
        return int(np.count_nonzero(obj & ~s) + np.count_nonzero(s & free))

    # A pixel is about 1 cm on the table at 160 x 120: many candidates tie, and their middle is the
    # estimate (the first of them would pull towards a corner of the grid).
    return Sighting(fit_position(xy, lambda cs: [cost(c) for c in cs], ties="mean"), visible)
