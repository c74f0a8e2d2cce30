"""Distances between the rake and the toy, in numpy (what the iCub *feels* through its arm).

The robot knows its tool's shape and, through its arm's joints, where the tool is; the touch
detector asks how close the tool came to the toy where the robot saw it. That question is answered
here from logged poses, with no simulator, so that a logged episode can be judged again:

* the toy is an upright solid cylinder (:class:`Cylinder`);
* the rake is a capsule (the handle) and a box (the flat tip) fixed in the ``tool_tip`` frame
  (:class:`ToolShape`), the frame logged on ``/tf`` every control step.

Both tool parts and the cylinder are convex, so each distance is a convex minimisation: the
handle's is a golden-section search along its axis (the distance from a point moving along a
segment to a convex set is convex in the segment parameter), the box's is von Neumann's alternating
projections between the box and the cylinder (a projected gradient), accelerated by Nesterov's
momentum. Both are exact to well below the 1 mm contact margin (tested against MuJoCo's
``mj_geomDistance``). Overlapping shapes give 0 (MuJoCo gives the negative penetration depth).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from functools import cache
from typing import NamedTuple

import numpy as np

from mindseye.perception.camera import quat_to_matrix
from mindseye.runtime.native import native_allowed

__all__ = [
    "Cylinder",
    "ToolShape",
    "box_cylinder_distance",
    "closest_approach",
    "closest_approach_reference",
    "native_agrees",
    "project_to_cylinder",
    "segment_cylinder_distance",
]


class Cylinder(NamedTuple):
    """An upright solid cylinder: axis through ``center`` (x, y), from ``z0`` up to ``z1`` [m]."""

    center: np.ndarray  # (2,)
    radius: float
    z0: float
    z1: float


class ToolShape(NamedTuple):
    """The rake in the frame of its tip (origin at the blade's centre, x along the handle toward
    the tip, as the ``tool_tip`` site of the scene): a capsule handle and a box blade."""

    handle_length: float  # m
    handle_radius: float  # m
    tip_half: tuple[float, float, float]  # m, blade half extents in the tip frame

    def handle_segment(self) -> tuple[np.ndarray, np.ndarray]:
        """The handle's axis in the tip frame: from the palm to the blade (each (3,))."""
        hx = self.tip_half[0]
        return np.array([self.handle_length + hx, 0.0, 0.0]), np.array([hx, 0.0, 0.0])


def project_to_cylinder(points: np.ndarray, c: Cylinder) -> np.ndarray:
    """Closest points (..., 3) of the solid cylinder: it is a disk times an interval, so the
    projection is the disk's in x, y and the interval's in z."""
    p = np.array(points, dtype=float, copy=True)
    d = p[..., :2] - c.center
    r = np.linalg.norm(d, axis=-1, keepdims=True)
    scale = np.where(r > c.radius, c.radius / np.maximum(r, 1e-300), 1.0)
    p[..., :2] = c.center + d * scale
    p[..., 2] = np.clip(p[..., 2], c.z0, c.z1)
    return p


def _point_distance(points: np.ndarray, c: Cylinder) -> np.ndarray:
    """Distance (...,) of points (..., 3) to the solid cylinder: radial and vertical excess combined."""
    dx, dy, z = points[..., 0] - c.center[0], points[..., 1] - c.center[1], points[..., 2]
    radial = np.maximum(np.sqrt(dx * dx + dy * dy) - c.radius, 0.0)
    vertical = np.maximum(np.maximum(c.z0 - z, z - c.z1), 0.0)
    return np.sqrt(radial * radial + vertical * vertical)


def segment_cylinder_distance(
    a: np.ndarray,
    b: np.ndarray,
    c: Cylinder,
    lo: np.ndarray | None = None,
    hi: np.ndarray | None = None,
    samples: int = 33,
    tol: float = 1e-9,
) -> np.ndarray:
    """Distance (T,) from the segments a -> b (each (T, 3)) to the cylinder, over the segment
    parameter in [lo, hi] (default [0, 1]; a bracket known to hold the minimum).

    The distance along a segment is convex, so the minimum lies between the neighbours of the best
    of ``samples`` evenly spaced parameters: each round samples the bracket, all segments at once,
    and narrows it to those neighbours ((samples - 1) / 2 times narrower), until it is narrower
    than ``tol`` (a parameter, so at most ``tol`` times the segment's length off the minimum's place).
    """
    a, b = np.atleast_2d(a).astype(float), np.atleast_2d(b).astype(float)
    lo = np.zeros(len(a)) if lo is None else np.asarray(lo, float)
    hi = np.ones(len(a)) if hi is None else np.asarray(hi, float)
    u = np.linspace(0.0, 1.0, samples)
    d, rows = b - a, np.arange(len(a))
    best = np.full(len(a), np.inf)
    while True:
        s = lo[:, None] + (hi - lo)[:, None] * u  # (T, S), the bracket's ends included
        f = _point_distance(a[:, None, :] + s[..., None] * d[:, None, :], c)
        j = f.argmin(axis=1)
        best = np.minimum(best, f[rows, j])
        if (hi - lo).max() <= tol:
            return best
        lo, hi = s[rows, np.maximum(j - 1, 0)], s[rows, np.minimum(j + 1, samples - 1)]


def _cylinder_support(n: np.ndarray, c: Cylinder) -> np.ndarray:
    """max over the cylinder of n . y, for unit directions n (T, 3)."""
    return n[:, :2] @ c.center + c.radius * np.linalg.norm(n[:, :2], axis=1) + np.maximum(n[:, 2] * c.z0, n[:, 2] * c.z1)


def _separation(n: np.ndarray, center: np.ndarray, rotation: np.ndarray, half: np.ndarray, c: Cylinder) -> np.ndarray:
    """Lower bound (T,) on the box-cylinder distance from a unit direction n (T, 3): the gap between
    the two sets' support planes along n (weak duality)."""
    box_min = np.einsum("ti,ti->t", n, center) - np.abs(np.einsum("tji,tj->ti", rotation, n)) @ half
    return box_min - _cylinder_support(n, c)


def _direction(points: np.ndarray, c: Cylinder) -> np.ndarray:
    """Unit directions (T, 3) from the cylinder to points (T, 3) outside it."""
    gap = points - project_to_cylinder(points, c)
    return gap / np.maximum(np.linalg.norm(gap, axis=-1), 1e-300)[:, None]


def box_cylinder_distance(
    center: np.ndarray,
    rotation: np.ndarray,
    half: np.ndarray,
    c: Cylinder,
    start: np.ndarray | None = None,
    tol: float = 1e-6,
    max_iterations: int = 500,
) -> np.ndarray:
    """Distance (T,) from boxes (centres (T, 3), rotations (T, 3, 3), half extents (3,)) to the cylinder.

    Minimises ``h(p) = dist(p, C)^2 / 2`` over the box, whose gradient ``p - P_C(p)`` is 1-Lipschitz:
    a projected-gradient step of length 1 is ``P_box(P_C(p))`` (alternating projections), and
    Nesterov's momentum (FISTA, restarted when the distance grows) speeds it up. Each box stops once
    the distance found is within ``tol`` of the separating-plane lower bound, a certificate of
    accuracy, or when the shapes overlap (distance 0). A box whose face is nearly parallel to the
    cylinder's top converges slowly; if ``max_iterations`` run out, its entry is the distance found
    so far, an upper bound (a few micrometres off in the worst case seen). ``start`` (T, 3): points of
    the boxes to start from (default: the boxes' points nearest the cylinder's centre).
    """
    center, rotation = np.atleast_2d(center).astype(float), np.asarray(rotation, float).reshape(-1, 3, 3)
    half = np.asarray(half, float)
    best = np.zeros(len(center))
    active = np.arange(len(center))
    cc, rr = center, rotation

    def to_box(q: np.ndarray) -> np.ndarray:
        u = np.einsum("tji,tj->ti", rr, q - cc)  # into the box frame: R^T (q - c)
        return cc + np.einsum("tij,tj->ti", rr, np.clip(u, -half, half))

    x = prev = to_box(project_to_cylinder(cc, c)) if start is None else to_box(np.atleast_2d(start).astype(float))
    t = np.ones(len(x))
    d_last = np.full(len(x), np.inf)
    for _ in range(max_iterations):
        q = project_to_cylinder(x, c)
        gap = x - q
        d = np.linalg.norm(gap, axis=-1)
        n = gap / np.maximum(d, 1e-300)[:, None]
        done = (d < 1e-12) | (d - _separation(n, cc, rr, half, c) < tol)
        best[active[done]] = d[done]
        if done.all():
            return best
        keep = ~done
        active, cc, rr = active[keep], cc[keep], rr[keep]
        x, prev, t, d, d_last = x[keep], prev[keep], t[keep], d[keep], d_last[keep]
        restart = d > d_last  # momentum overshot: start it again from here
        t = np.where(restart, 1.0, t)
        t_next = (1.0 + np.sqrt(1.0 + 4.0 * t * t)) / 2.0
        y = x + ((t - 1.0) / t_next)[:, None] * (x - prev)
        prev, x, t, d_last = x, to_box(project_to_cylinder(y, c)), t_next, d
    best[active] = np.linalg.norm(x - project_to_cylinder(x, c), axis=-1)
    return best


# Sample points on the parts, for bounds (tip frame, blade centre at the origin).
_HANDLE_SAMPLES = 33  # along the axis
_BLADE_GRID = (3, 9, 3)  # along the blade's half extents
_BATCH = 8  # poses solved together


def closest_approach(
    tip_position: np.ndarray, tip_quaternion: np.ndarray, tool: ToolShape, c: Cylinder, cap: float = np.inf
) -> float:
    """The smallest distance between the tool and the cylinder over a track of tip poses, capped at ``cap``.

    Points sampled on each part give, at every pose, an upper bound (the nearest sample's distance)
    and a lower bound (the gap between the supporting planes of the part and of the cylinder normal
    to that sample's direction). Poses are then solved exactly in order of their lower bounds until
    no bound can beat the best distance found (branch and bound: typically one batch of a few poses).
    Compiled (:mod:`mindseye.scenes.geometry_native`) where that agrees with
    :func:`closest_approach_reference` to the bit on this machine; non-finite poses, a zero quaternion
    and an empty track take the reference.

    Args:
        tip_position: Shape (T, 3), the ``tool_tip`` frame's origin [m].
        tip_quaternion: Shape (T, 4), its orientation, w, x, y, z.
    """
    p = np.atleast_2d(np.asarray(tip_position, float))
    q = np.atleast_2d(np.asarray(tip_quaternion, float))
    # The compiled path takes tracks the reference computes without a warning: finite poses, no zero quaternion.
    if len(p) and _use_native() and np.isfinite(p).all() and np.isfinite(q).all() and (q != 0.0).any(axis=1).all():
        return _closest_approach_native(p, q, tool, c, cap)
    return closest_approach_reference(p, q, tool, c, cap)


def closest_approach_reference(
    tip_position: np.ndarray, tip_quaternion: np.ndarray, tool: ToolShape, c: Cylinder, cap: float = np.inf
) -> float:
    """:func:`closest_approach` in numpy: the reference the compiled path is checked against."""
    p = np.atleast_2d(np.asarray(tip_position, float))
    rot = quat_to_matrix(np.atleast_2d(tip_quaternion))  # (T, 3, 3)
    palm_local, blade_local = tool.handle_segment()
    a, b = p + rot @ palm_local, p + rot @ blade_local  # (T, 3) the handle's axis
    rows = np.arange(len(p))
    s, grid = _samples(tool)  # (S,) along the handle's axis, (G, 3) over the blade
    # Handle (a capsule): samples along its axis.
    axis_points = a[:, None, :] + s[None, :, None] * (b - a)[:, None, :]  # (T, S, 3)
    d_axis = _point_distance(axis_points, c)
    k = d_axis.argmin(axis=1)
    handle_upper = d_axis[rows, k] - tool.handle_radius
    n = _direction(axis_points[rows, k], c)
    handle_lower = (
        np.minimum(np.einsum("ti,ti->t", n, a), np.einsum("ti,ti->t", n, b)) - tool.handle_radius - _cylinder_support(n, c)
    )
    # Blade (a box): a grid of points over it.
    half = np.asarray(tool.tip_half, float)
    grid_points = p[:, None, :] + grid @ rot.transpose(0, 2, 1)  # (T, G, 3)
    d_grid = _point_distance(grid_points, c)
    g = d_grid.argmin(axis=1)
    blade_upper = d_grid[rows, g]
    blade_lower = _separation(_direction(grid_points[rows, g], c), p, rot, half, c)
    best = float(min(max(handle_upper.min(), 0.0), blade_upper.min()))
    if best <= 0.0:  # a sample point lies inside the cylinder: the shapes overlap
        return 0.0
    result = min(best, cap)
    h = 1.0 / (_HANDLE_SAMPLES - 1)
    lo, hi = np.maximum(s[k] - h, 0.0), np.minimum(s[k] + h, 1.0)  # the convex minimum is next to the best sample
    result = _branch_and_bound(
        handle_lower, result, lambda i: segment_cylinder_distance(a[i], b[i], c, lo[i], hi[i]) - tool.handle_radius
    )
    result = _branch_and_bound(
        blade_lower, result, lambda i: box_cylinder_distance(p[i], rot[i], half, c, start=grid_points[i, g[i]])
    )
    return float(min(max(result, 0.0), cap))


def _branch_and_bound(lower: np.ndarray, result: float, exact: Callable[[np.ndarray], np.ndarray]) -> float:
    """The smallest of ``result`` and the exact distances ``exact(poses)`` of the poses whose lower
    bound could beat it, solved in batches of :data:`_BATCH` in order of their bounds (numpy's
    ``argsort`` and ``array_split``: the batch a pose is solved in decides how many rounds its
    segment search runs)."""
    order = np.argsort(lower)
    for chunk in np.array_split(order, max(1, len(order) // _BATCH)):
        chunk = chunk[lower[chunk] < result]
        if chunk.size == 0:
            break
        result = min(result, float(exact(chunk).min()))
    return result


# --- the compiled path (mindseye.scenes.geometry_native) ------------------------------------------
log = logging.getLogger("mindseye")


def _samples(tool: ToolShape) -> tuple[np.ndarray, np.ndarray]:
    """The handle's axis parameters (S,) and the blade's grid of points (G, 3), in the tool's frame."""
    half = np.asarray(tool.tip_half, float)
    axes = [np.linspace(-e, e, m) for e, m in zip(half, _BLADE_GRID)]
    return np.linspace(0.0, 1.0, _HANDLE_SAMPLES), np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def _closest_approach_native(p: np.ndarray, q: np.ndarray, tool: ToolShape, c: Cylinder, cap: float) -> float:
    from mindseye.scenes import geometry_native as native

    s, grid = _samples(tool)
    half = np.asarray(tool.tip_half, float)
    palm, blade = tool.handle_segment()
    shape = (float(c.center[0]), float(c.center[1]), float(c.radius), float(c.z0), float(c.z1))
    hr = float(tool.handle_radius)
    best, handle_lower, blade_lower, k, _, a, b, rot, start = native.bounds(p, q, palm, blade, s, grid, half, hr, *shape)
    if best <= 0.0:  # a sample point lies inside the cylinder: the shapes overlap
        return 0.0
    result = min(best, cap)
    h = 1.0 / (_HANDLE_SAMPLES - 1)
    lo, hi = np.maximum(s[k] - h, 0.0), np.minimum(s[k] + h, 1.0)
    result = _branch_and_bound(
        handle_lower, result, lambda i: native.handle_solve(a[i], b[i], lo[i], hi[i], s, 1e-9, *shape) - hr
    )
    result = _branch_and_bound(blade_lower, result, lambda i: native.blade_solve(p[i], rot[i], half, start[i], 1e-6, 500, *shape))
    return float(min(max(result, 0.0), cap))


def check_tracks(rng: np.random.Generator, n_tracks: int = 96) -> list[tuple[np.ndarray, np.ndarray, ToolShape, Cylinder]]:
    """Tracks of tool poses passing a toy that reach every branch of :func:`closest_approach`: the
    handle's and the blade's exact solves (their batches), overlaps, and a blade lying flat above
    the toy's top (the slow case, to the iteration cap)."""
    tool = ToolShape(0.3, 0.01, (0.015, 0.06, 0.01))
    toy = Cylinder(np.array([-0.3, 0.05]), 0.03, 0.55, 0.63)
    out = []
    for i in range(n_tracks):
        n = int(rng.integers(1, 30))
        if i % 8 == 7:  # the blade flat above the toy
            q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)) + rng.normal(0.0, 1e-4, (n, 4))
            p = np.array([*toy.center, toy.z1 + tool.tip_half[2] + 1e-3]) + rng.normal(0.0, [0.01, 0.01, 1e-4], (n, 3))
        else:  # passing by at a few millimetres to a few centimetres
            heading = rng.uniform(0.0, 2 * np.pi)
            gap = toy.radius + tool.tip_half[1] + rng.uniform(0.0, 0.06)
            beside = toy.center + gap * np.array([np.cos(heading), np.sin(heading)])
            centre = np.array([*beside, rng.uniform(toy.z0, toy.z1 + 0.05)])
            p = centre + np.cumsum(rng.normal(0.0, 0.004, (n, 3)), axis=0)
            q = rng.normal(size=4) + np.cumsum(rng.normal(0.0, 0.05, (n, 4)), axis=0)
        out.append((p, q, tool, toy))
    return out


def native_agrees(tracks: list[tuple[np.ndarray, np.ndarray, ToolShape, Cylinder]], cap: float = np.inf) -> bool:
    """Whether the compiled path gives the reference's distance to the bit on every track."""
    for p, q, tool, toy in tracks:
        ref = closest_approach_reference(p, q, tool, toy, cap)
        got = _closest_approach_native(np.atleast_2d(p).astype(float), np.atleast_2d(q).astype(float), tool, toy, cap)
        if np.float64(ref).tobytes() != np.float64(got).tobytes():
            return False
    return True


def _use_native() -> bool:
    """The compiled path, unless ``MINDSEYE_NATIVE=0`` (read at each call, as the DMP reads it) or
    :func:`_native_here` says no."""
    return native_allowed() and _native_here()


@cache
def _native_here() -> bool:
    """Whether numba is there and the compiled path agrees with the reference to the bit on
    :func:`check_tracks` on this machine (checked once per process)."""
    try:
        import mindseye.scenes.geometry_native  # noqa: F401
    except ImportError as exc:  # pragma: no cover (numba is a dependency)
        log.warning("felt distance: numba unavailable (%s); the numpy reference is used", exc)
        return False
    if not native_agrees(check_tracks(np.random.default_rng(0))):
        log.warning("felt distance: the compiled path differs from the numpy reference on this machine; the reference is used")
        return False
    return True
