"""The goal (PFC.2): the region of the PC map where the toy (object) must be, and the reward.

The region is computed from the logged camera, not from the simulator: each map cell's centre is
back-projected onto the plane of the toy's (object's) middle, and the cell belongs to the goal when
that point does (the iCub's reachable area; the Fetch's side of the table for the object's colour).
A situation, seen or imagined, is rewarded 1 when at least ``fraction`` of its toy (object) channel
lies inside the region.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from mindseye.perception.camera import CameraModel

__all__ = ["goal_reward", "region_mask"]


def region_mask(
    camera: CameraModel, map_shape: tuple[int, int], plane_z: float, inside: Callable[[np.ndarray, np.ndarray], np.ndarray]
) -> np.ndarray:
    """Boolean (map_height, map_width): the cells whose centre, back-projected onto z = ``plane_z``,
    satisfies ``inside(x, y)`` (cells whose ray misses the plane in front of the camera are out)."""
    h, w = map_shape
    rows, cols = np.indices((h, w))
    uv = np.column_stack([((cols + 0.5) * camera.width / w).ravel(), ((rows + 0.5) * camera.height / h).ravel()])
    points = camera.backproject_to_plane(uv, plane_z)
    in_front = ((points - camera.position) @ camera.rotation)[:, 2] < 0  # the camera looks along its -z
    return (in_front & inside(points[:, 0], points[:, 1])).reshape(h, w)


def goal_reward(channel: np.ndarray, region: np.ndarray, fraction: float) -> float:
    """1.0 when at least ``fraction`` of the channel's mass lies in ``region``, else 0.0 (0.0 for an
    empty channel: nothing seen is no goal)."""
    total = float(np.sum(channel))
    if total <= 1e-9:
        return 0.0
    return 1.0 if float(np.sum(channel[region])) / total >= fraction else 0.0
