"""The parietal-cortex (PC) map of the paper: colour filtering of a camera image (section 3.1).

V1 holds the camera image; PC keeps only the parts of the tool (green) and of the toy (red), as a
spatial map. Here the map is a ``(2, map_height, map_width)`` array: channel :data:`TOOL` and
channel :data:`TOY`, each cell the fraction of its pixels that pass the colour filter, so a map at
the image's own resolution is a binary mask and a coarser one is its area average.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np

from collect.params import param

__all__ = ["TOOL", "TOY", "CameraModel", "PCMapConfig", "centroid", "color_masks", "masks_touch", "pc_map"]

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
    min_value: int = param(25, ge=0, le=255)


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


class CameraModel(NamedTuple):
    """A pinhole camera as MuJoCo renders it: it looks along its -z axis, x right, y up.

    Pixel coordinates (u, v) run right and down from the image's top-left corner, in pixels, with
    pixel (i, j) covering [i, i + 1) x [j, j + 1).
    """

    width: int
    height: int
    fovy: float  # degrees, vertical
    position: np.ndarray  # (3,) world
    rotation: np.ndarray  # (3, 3) camera axes as columns, in world coordinates

    @property
    def focal(self) -> float:
        return 0.5 * self.height / np.tan(np.radians(self.fovy) / 2)

    def project(self, points: np.ndarray) -> np.ndarray:
        """World points (N, 3) -> pixel coordinates (N, 2)."""
        pc = (np.atleast_2d(points) - self.position) @ self.rotation  # (N, 3) in the camera frame
        depth = -pc[:, 2]
        u = self.width / 2 + self.focal * pc[:, 0] / depth
        v = self.height / 2 - self.focal * pc[:, 1] / depth
        return np.column_stack([u, v])

    def backproject_to_plane(self, uv: np.ndarray, z: float) -> np.ndarray:
        """Pixel coordinates (N, 2) -> world points (N, 3) on the horizontal plane at height ``z``."""
        uv = np.atleast_2d(uv)
        rays_c = np.column_stack(
            [(uv[:, 0] - self.width / 2) / self.focal, -(uv[:, 1] - self.height / 2) / self.focal, -np.ones(len(uv))]
        )
        rays = rays_c @ self.rotation.T
        s = (z - self.position[2]) / rays[:, 2]
        return self.position + s[:, None] * rays
