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

from mindseye.config.collect import CollectConfig
from mindseye.learn.imagined_world import Layout
from mindseye.perception.camera import CameraModel
from mindseye.perception.pc_map import OBJECT, TOY
from mindseye.vocab import BELIEFS, COLORS

__all__ = ["fetch_goal", "goal_reward", "icub_goal", "region_mask"]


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


def icub_goal(cfg: CollectConfig, camera: CameraModel, layout: Layout, fraction: float) -> Callable[[np.ndarray], float]:
    """PFC.2 of the tool-use task: reward 1 when the toy's channel of a situation's map lies in the
    reachable area as ``camera`` sees it (the planning world's reward, and the reactive world's)."""
    scene = cfg.icub_tool
    region = region_mask(
        camera,
        (layout.height, layout.width),
        scene.table_top + scene.toy_half_height,
        lambda x, y: (x < scene.reach_x) & (np.abs(y) < scene.reach_half_width),
    )
    return lambda s: goal_reward(layout.map(s)[TOY], region, fraction)


def fetch_goal(
    cfg: CollectConfig, camera: CameraModel, layout: Layout, fraction: float, side_offset: float
) -> Callable[[np.ndarray], float]:
    """PFC.2 of the sorting task: reward 1 when the object's channel lies on the side the users want
    for the colour the object-information units hold (no colour known: no goal)."""
    f = cfg.fetch_sort
    cy = f.scene.placement_center[1]
    z = f.scene.table_top + f.scene.object_half_size
    shape = (layout.height, layout.width)
    regions = {
        "left": region_mask(camera, shape, z, lambda x, y: y > cy + side_offset),
        "right": region_mask(camera, shape, z, lambda x, y: y < cy - side_offset),
    }

    def reward(s: np.ndarray) -> float:
        units = layout.extra(s)[len(BELIEFS) :]
        if units.max() <= 0:
            return 0.0  # no colour known: no goal
        side = f.goals.get(COLORS[int(np.argmax(units))])
        return goal_reward(layout.map(s)[OBJECT], regions[side], fraction) if side else 0.0

    return reward
