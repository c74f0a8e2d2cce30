"""The parietal-cortex (PC) map of the paper: colour filtering of a camera image (section 3.1).

V1 holds the camera image; PC keeps only the parts of the tool (green) and of the toy (red), as a
spatial map. Here the map is a ``(2, map_height, map_width)`` array: channel :data:`TOOL` and
channel :data:`TOY`, each cell the fraction of its pixels that pass the colour filter, so a map at
the image's own resolution is a binary mask and a coarser one is its area average.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from collect.params import param

__all__ = ["TOOL", "TOY", "PCMapConfig", "centroid", "color_masks", "pc_map"]

TOOL, TOY = 0, 1


@dataclass(frozen=True)
class PCMapConfig:
    """Resolution of the PC map and the HSV bands of the two colours (OpenCV ranges: H 0-179)."""

    map_width: int = param(32, ge=1, le=4096)
    map_height: int = param(24, ge=1, le=4096)
    # Red wraps around hue 0: a pixel is red when H <= red_hue_max or H >= 180 - red_hue_max.
    red_hue_max: int = param(8, ge=0, le=89)
    green_hue: tuple[int, int] = param((40, 85), ge=0, le=179)
    min_saturation: int = param(120, ge=0, le=255)
    min_value: int = param(50, ge=0, le=255)


def color_masks(rgb: np.ndarray, cfg: PCMapConfig) -> tuple[np.ndarray, np.ndarray]:
    """Boolean masks (H, W) of the tool's green and the toy's red pixels of an RGB uint8 image."""
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"expected an (H, W, 3) uint8 RGB image, got {rgb.shape} {rgb.dtype}")
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    h, s, v = hsv[..., 0], hsv[..., 1], hsv[..., 2]
    vivid = (s >= cfg.min_saturation) & (v >= cfg.min_value)
    green = vivid & (h >= cfg.green_hue[0]) & (h <= cfg.green_hue[1])
    red = vivid & ((h <= cfg.red_hue_max) | (h >= 180 - cfg.red_hue_max))
    return green, red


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
