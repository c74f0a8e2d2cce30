"""The parietal-cortex (PC) map of the paper: colour filtering of a camera image (section 3.1).

V1 holds the camera image; PC keeps only the parts of the tool (green) and of the toy (red), as a
spatial map. Here the map is a ``(2, map_height, map_width)`` array: channel :data:`TOOL` and
channel :data:`TOY`, each cell the fraction of its pixels that pass the colour filter, so a map at
the image's own resolution is a binary mask and a coarser one is its area average.
"""

from __future__ import annotations

import cv2
import numpy as np

from mindseye.config.collect import PCMapConfig

__all__ = ["TOOL", "TOY", "PCMapConfig", "centroid", "color_masks", "masks_touch", "pc_map"]

TOOL, TOY = 0, 1


def color_masks(rgb: np.ndarray, cfg: PCMapConfig, hsv: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Boolean masks (H, W) of the tool's green and the toy's red pixels of an RGB uint8 image
    (``hsv``: the image already converted with ``cv2.COLOR_RGB2HSV``, to save converting twice)."""
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"expected an (H, W, 3) uint8 RGB image, got {rgb.shape} {rgb.dtype}")
    if hsv is None:
        hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    s, v = cfg.min_saturation, cfg.min_value
    green = cv2.inRange(hsv, (cfg.green_hue[0], s, v), (cfg.green_hue[1], 255, 255))
    red = cv2.inRange(hsv, (0, s, v), (cfg.red_hue_max, 255, 255))
    red |= cv2.inRange(hsv, (180 - cfg.red_hue_max, s, v), (179, 255, 255))
    return green.astype(bool), red.astype(bool)


def pc_map(rgb: np.ndarray, cfg: PCMapConfig) -> np.ndarray:
    """PC activation (2, map_height, map_width) float32 in [0, 1]: tool and toy occupancy."""
    size = (cfg.map_width, cfg.map_height)
    # INTER_AREA averages the pixels falling into each cell, so a cell's value is its filled fraction.
    planes = [cv2.resize(m.astype(np.float32), size, interpolation=cv2.INTER_AREA) for m in color_masks(rgb, cfg)]
    return np.clip(np.stack(planes), 0.0, 1.0)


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
