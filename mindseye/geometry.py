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

from typing import NamedTuple

import numpy as np

from mindseye.perception.camera import quat_to_matrix

__all__ = [
    "Cylinder",
    "ToolShape",
    "box_cylinder_distance",
    "project_to_cylinder",
    "segment_cylinder_distance",
    "tool_cylinder_distance",
]

_GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0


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
    return np.linalg.norm(points - project_to_cylinder(points, c), axis=-1)


def segment_cylinder_distance(a: np.ndarray, b: np.ndarray, c: Cylinder, iterations: int = 60) -> np.ndarray:
    """Distance (T,) from the segments a -> b (each (T, 3)) to the cylinder (golden-section search)."""
    a, b = np.atleast_2d(a).astype(float), np.atleast_2d(b).astype(float)
    lo, hi = np.zeros(len(a)), np.ones(len(a))
    x1, x2 = hi - _GOLDEN * (hi - lo), lo + _GOLDEN * (hi - lo)

    def f(s: np.ndarray) -> np.ndarray:
        return _point_distance(a + s[:, None] * (b - a), c)

    f1, f2 = f(x1), f(x2)
    for _ in range(iterations):
        left = f1 < f2  # the minimum lies in [lo, x2]
        hi = np.where(left, x2, hi)
        lo = np.where(left, lo, x1)
        x1n = np.where(left, hi - _GOLDEN * (hi - lo), x2)
        x2n = np.where(left, x1, lo + _GOLDEN * (hi - lo))
        x1, x2 = x1n, x2n
        f1, f2 = f(x1), f(x2)
    ends = np.minimum(f(np.zeros(len(a))), f(np.ones(len(a))))
    return np.minimum(np.minimum(f1, f2), ends)


def _separation(n: np.ndarray, center: np.ndarray, rotation: np.ndarray, half: np.ndarray, c: Cylinder) -> np.ndarray:
    """Lower bound (T,) on the box-cylinder distance from a unit direction n (T, 3): the gap between
    the two sets' support planes along n (weak duality)."""
    box_min = np.einsum("ti,ti->t", n, center) - np.abs(np.einsum("tji,tj->ti", rotation, n)) @ half
    cyl_max = n[:, :2] @ c.center + c.radius * np.linalg.norm(n[:, :2], axis=1) + np.maximum(n[:, 2] * c.z0, n[:, 2] * c.z1)
    return box_min - cyl_max


def box_cylinder_distance(
    center: np.ndarray, rotation: np.ndarray, half: np.ndarray, c: Cylinder, tol: float = 1e-7, max_iterations: int = 5000
) -> np.ndarray:
    """Distance (T,) from boxes (centres (T, 3), rotations (T, 3, 3), half extents (3,)) to the cylinder.

    Minimises ``h(p) = dist(p, C)^2 / 2`` over the box, whose gradient ``p - P_C(p)`` is 1-Lipschitz:
    a projected-gradient step of length 1 is ``P_box(P_C(p))`` (alternating projections), and
    Nesterov's momentum (FISTA, restarted when the distance grows) speeds it up. Each box stops once
    the distance found is within ``tol`` of the separating-plane lower bound, a certificate of
    accuracy, or when the shapes overlap (distance 0).
    """
    center, rotation = np.atleast_2d(center).astype(float), np.asarray(rotation, float).reshape(-1, 3, 3)
    half = np.asarray(half, float)
    best = np.zeros(len(center))
    active = np.arange(len(center))
    cc, rr = center, rotation

    def to_box(q: np.ndarray) -> np.ndarray:
        u = np.einsum("tji,tj->ti", rr, q - cc)  # into the box frame: R^T (q - c)
        return cc + np.einsum("tij,tj->ti", rr, np.clip(u, -half, half))

    x = prev = to_box(project_to_cylinder(cc, c))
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


def tool_cylinder_distance(
    tip_position: np.ndarray, tip_quaternion: np.ndarray, tool: ToolShape, c: Cylinder, cap: float = np.inf
) -> np.ndarray:
    """Distance (T,) between the whole tool, at each logged tip pose, and the cylinder, capped at ``cap``.

    Args:
        tip_position: Shape (T, 3), the ``tool_tip`` frame's origin [m].
        tip_quaternion: Shape (T, 4), its orientation, w, x, y, z.
    """
    p = np.atleast_2d(np.asarray(tip_position, float))
    rot = np.stack([quat_to_matrix(q) for q in np.atleast_2d(tip_quaternion)])  # (T, 3, 3)
    out = np.full(len(p), float(cap))
    # Only poses whose bounding sphere comes within the cap are worth an exact distance.
    palm_local, blade_local = tool.handle_segment()
    reach = float(np.linalg.norm(palm_local)) + tool.handle_radius
    near = _point_distance(p, c) - reach < cap
    if not near.any():
        return out
    idx = np.flatnonzero(near)
    pn, rn = p[idx], rot[idx]
    a = pn + rn @ palm_local
    b = pn + rn @ blade_local
    handle = segment_cylinder_distance(a, b, c) - tool.handle_radius
    blade = box_cylinder_distance(pn, rn, np.asarray(tool.tip_half), c)
    out[idx] = np.minimum(np.maximum(np.minimum(handle, blade), 0.0), cap)
    return out
