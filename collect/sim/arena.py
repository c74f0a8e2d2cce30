"""The arena both scenes are built in (dm_control's ``manipulation/shared/arenas``): physics options,
light, floor, table, the robot repainted so that colour filtering sees only the task's objects, and
explicit contact pairs.

Every geom of a scene has ``contype = conaffinity = 0``; only the pairs a scene declares collide.
That keeps the physics fast and the arms free to pass through the table, which the tasks never need.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import NamedTuple

import mujoco

__all__ = ["FLOOR_RGBA", "TABLE_RGBA", "Table", "add_arena", "add_pairs", "repaint", "start_spec"]

FLOOR_RGBA = (0.35, 0.33, 0.30, 1.0)
TABLE_RGBA = (0.55, 0.40, 0.25, 1.0)


class Table(NamedTuple):
    """A box table standing on the floor: centre (x, y), half extents (x, y), top height [m]."""

    center: tuple[float, float]
    size: tuple[float, float]
    top: float


def start_spec(spec: mujoco.MjSpec, name: str, timestep: float, width: int, height: int) -> None:
    """Physics and rendering options every scene uses: implicit-fast integration at ``timestep``,
    an offscreen buffer large enough for the camera, no shadow maps (the camera renders none) and no
    multisampling: a robot's camera image is not antialiased, and on a software renderer (Mesa's
    llvmpipe, this project's CI) the 4 samples of MuJoCo's default made a 320x240 frame cost twice
    as much (14 ms against 7.6 ms; the images differ on 4 % of their pixels, all on edges)."""
    spec.modelname = name
    spec.option.timestep = timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.visual.global_.offwidth = max(640, width)
    spec.visual.global_.offheight = max(480, height)
    spec.visual.quality.shadowsize = 0
    spec.visual.quality.offsamples = 0


def repaint(spec: mujoco.MjSpec, paint: Callable[[tuple[float, ...]], tuple[float, float, float, float]]) -> None:
    """Give every geom loaded so far the colour ``paint(rgba)`` and take it out of collisions.

    Robot models come in saturated colours (the iCub's reds, the Fetch's blues and e-stop red) that
    the colour filter of the PC map would take for the toy or the object.
    """
    for geom in spec.geoms:
        geom.rgba = paint(tuple(geom.rgba))
        geom.contype = 0
        geom.conaffinity = 0


def luminance(rgba: tuple[float, ...]) -> float:
    return 0.3 * rgba[0] + 0.59 * rgba[1] + 0.11 * rgba[2]


def add_arena(
    spec: mujoco.MjSpec,
    table: Table,
    light_pos: tuple[float, float, float],
    floor_half_size: float,
    ambient: tuple[float, float, float] | None = None,
) -> None:
    """A light from above (no shadows), the floor plane and the table (geoms ``floor``, ``table_top``)."""
    world = spec.worldbody
    light = {"ambient": list(ambient)} if ambient is not None else {}
    world.add_light(name="sun", pos=list(light_pos), dir=[0, 0, -1], castshadow=False, diffuse=[0.7, 0.7, 0.7], **light)
    world.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[floor_half_size, floor_half_size, 0.1],
        rgba=list(FLOOR_RGBA),
        contype=0,
        conaffinity=0,
    )
    (tx, ty), (sx, sy) = table.center, table.size
    body = world.add_body(name="table", pos=[tx, ty, table.top / 2])
    body.add_geom(
        name="table_top",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[sx, sy, table.top / 2],
        rgba=list(TABLE_RGBA),
        contype=0,
        conaffinity=0,
    )


def add_pairs(
    spec: mujoco.MjSpec,
    pairs: Iterable[tuple[str, str, float]],
    floor_object: str,
    floor_friction: float,
    rolling: Iterable[tuple[str, str, float]] = (),
) -> None:
    """Contact pairs ``(geom, geom, sliding friction)`` with condim 3; ``rolling`` pairs ``(geom, geom,
    rolling friction [m])`` get condim 6 instead, with torsional friction too (the sliding friction is
    the one ``pairs`` gives them); plus ``floor_object`` against the floor with rolling friction, so
    that a toy or object knocked off the table comes to rest (a toppled cylinder would otherwise roll
    for ever)."""
    rolls = {frozenset((a, b)): r for a, b, r in rolling}
    for a, b, mu in pairs:
        r = rolls.get(frozenset((a, b)))
        if r is None:
            spec.add_pair(name=f"{a}-{b}", geomname1=a, geomname2=b, condim=3, friction=[mu, mu, 0.005, 0.0001, 0.0001])
        else:
            spec.add_pair(name=f"{a}-{b}", geomname1=a, geomname2=b, condim=6, friction=[mu, mu, 0.005, r, r])
    mu = floor_friction
    spec.add_pair(
        name=f"{floor_object}-floor", geomname1=floor_object, geomname2="floor", condim=6, friction=[mu, mu, 0.01, 0.01, 0.01]
    )
