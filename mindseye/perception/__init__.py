"""Perception (no simulator): the PC map, the camera model, and finding the toy in an image."""

from mindseye.perception.camera import CameraModel, calibration, from_calibration
from mindseye.perception.objects import Sighting, ToyShape, hidden_at, locate_toy, toy_silhouette
from mindseye.perception.pc_map import TOOL, TOY, centroid, color_masks, masks_touch, pc_map

__all__ = [
    "TOOL",
    "TOY",
    "CameraModel",
    "Sighting",
    "ToyShape",
    "calibration",
    "centroid",
    "color_masks",
    "from_calibration",
    "hidden_at",
    "locate_toy",
    "masks_touch",
    "pc_map",
    "toy_silhouette",
]
