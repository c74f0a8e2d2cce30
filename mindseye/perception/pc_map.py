"""The parietal-cortex (PC) map of the paper: colour filtering of a camera image (sections 3.1, 5.2).

V1 holds the camera image; PC keeps only the parts that matter, as a spatial map, each cell the
fraction of its pixels that pass the colour filter (a map at the image's own resolution is a binary
mask, a coarser one its area average):

* the iCub's map (:func:`pc_map`, experiment 1) is ``(2, map_height, map_width)``: channel
  :data:`TOOL` (the tool's green) and channel :data:`TOY` (the toy's red);
* the Fetch's map (:func:`object_map`, experiment 2) is ``(1, map_height, map_width)``: channel
  :data:`OBJECT`, the object's place whatever its colour (red or blue). Its colour is not a place
  but the object information (section 5.2: "Color detection is used to identify color of the
  object ... and will be stored in the object information units"): :func:`detect_color`.
"""

from __future__ import annotations

import cv2
import numpy as np

from mindseye.config.collect import PCMapConfig

__all__ = [
    "OBJECT",
    "TOOL",
    "TOY",
    "PCMapConfig",
    "centroid",
    "check_rgb",
    "color_masks",
    "detect_color",
    "masks_touch",
    "object_map",
    "object_masks",
    "pc_map",
    "red_mask",
]

TOOL, TOY = 0, 1  # the iCub's map
OBJECT = 0  # the Fetch's map


def color_masks(rgb: np.ndarray, cfg: PCMapConfig, hsv: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Boolean masks (H, W) of the tool's green and the toy's red pixels of an RGB uint8 image
    (``hsv``: the image already converted with ``cv2.COLOR_RGB2HSV``, to save converting twice)."""
    check_rgb(rgb)
    if hsv is None:
        hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    s, v = cfg.min_saturation, cfg.min_value
    green = cv2.inRange(hsv, (cfg.green_hue[0], s, v), (cfg.green_hue[1], 255, 255))
    return green.astype(bool), red_mask(hsv, cfg).astype(bool)


def red_mask(hsv: np.ndarray, cfg: PCMapConfig) -> np.ndarray:
    """The toy's red pixels of an HSV image (``cv2.COLOR_RGB2HSV``) as a uint8 mask (H, W) of 0 and
    255: :func:`color_masks`' red, in the form OpenCV sums fastest (``cv2.reduce``)."""
    s, v = cfg.min_saturation, cfg.min_value
    red: np.ndarray = cv2.inRange(hsv, (0, s, v), (cfg.red_hue_max, 255, 255))  # uint8 (cv2's MatLike also allows floats)
    red |= cv2.inRange(hsv, (180 - cfg.red_hue_max, s, v), (179, 255, 255))
    return red


def object_masks(rgb: np.ndarray, cfg: PCMapConfig, hsv: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Boolean masks (H, W) of the red and the blue pixels of an RGB uint8 image (the Fetch's
    object colours, :data:`mindseye.vocab.COLORS`); red is :func:`color_masks`' red."""
    check_rgb(rgb)
    if hsv is None:
        hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    _, red = color_masks(rgb, cfg, hsv)
    blue = cv2.inRange(hsv, (cfg.blue_hue[0], cfg.min_saturation, cfg.min_value), (cfg.blue_hue[1], 255, 255))
    return red, blue.astype(bool)


def detect_color(rgb: np.ndarray, cfg: PCMapConfig, min_pixels: int) -> str:
    """The object's colour in an image: ``"red"`` or ``"blue"``, whichever has more pixels, if it has
    at least ``min_pixels``; ``""`` when no object is seen (hidden by the arm, or gone)."""
    red, blue = object_masks(rgb, cfg)
    n_red, n_blue = int(red.sum()), int(blue.sum())
    if max(n_red, n_blue) < min_pixels:
        return ""
    return "red" if n_red >= n_blue else "blue"


def object_map(rgb: np.ndarray, cfg: PCMapConfig) -> np.ndarray:
    """The Fetch's PC activation (1, map_height, map_width) float32 in [0, 1]: object occupancy,
    red and blue alike (one object on the table, section 5.2)."""
    red, blue = object_masks(rgb, cfg)
    return _resize([red | blue], cfg)


def check_rgb(rgb: np.ndarray) -> None:
    """Raise ValueError unless ``rgb`` is an (H, W, 3) uint8 image."""
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"expected an (H, W, 3) uint8 RGB image, got {rgb.shape} {rgb.dtype}")


def _resize(masks: list[np.ndarray], cfg: PCMapConfig) -> np.ndarray:
    size = (cfg.map_width, cfg.map_height)
    # INTER_AREA averages the pixels falling into each cell, so a cell's value is its filled fraction.
    planes = [cv2.resize(m.astype(np.float32), size, interpolation=cv2.INTER_AREA) for m in masks]
    return np.clip(np.stack(planes), 0.0, 1.0)


def pc_map(rgb: np.ndarray, cfg: PCMapConfig) -> np.ndarray:
    """The iCub's PC activation (2, map_height, map_width) float32 in [0, 1]: tool and toy occupancy."""
    return _resize(list(color_masks(rgb, cfg)), cfg)


def centroid(plane: np.ndarray) -> np.ndarray | None:
    """Activation-weighted centroid (column, row) of one PC plane, in cell units; None if empty."""
    total = float(plane.sum())
    if total <= 0.0:
        return None
    rows, cols = np.indices(plane.shape)
    return np.array([(cols * plane).sum() / total, (rows * plane).sum() / total])


def masks_touch(a: np.ndarray, b: np.ndarray, gap_px: int) -> bool:
    """Whether two boolean masks overlap or come within ``gap_px`` pixels of each other."""
    if not a.any() or not b.any():
        return False
    if gap_px <= 0:
        return bool((a & b).any())
    kernel = np.ones((2 * gap_px + 1, 2 * gap_px + 1), np.uint8)
    return bool((cv2.dilate(a.astype(np.uint8), kernel) & b).any())
