"""The felt distance (:func:`mindseye.scenes.geometry.closest_approach`) compiled by numba, the same
floating-point operations in the same order, so the same numbers to the bit.

numpy's small products are not plain sums: on this library's reference machines its 3-term
matrix-vector products (through OpenBLAS) are ``fma(x2, y2, fma(x0, y0, x1 y1))``, a grid of points
times the stacked rotations ``fma(x2, y2, fma(x1, y1, x0 y0))``, the 2-term ones
``fma(x0, y0, x1 y1)``, the einsums ``"ti,ti->t"`` and ``"tij,tj->ti"`` ``(x0 y0 + x2 y2) + x1 y1``
and ``"tji,tj->ti"`` ``(x0 y0 + x1 y1) + x2 y2``; the kernels below spell each one out (``_fma`` is
LLVM's fused multiply-add). Which kernel a numpy build picks depends on the machine, so the compiled
path is used only after :func:`agrees` has found it equal to the reference on a set of tracks that
reach every branch (``geometry.closest_approach`` checks once per process and otherwise keeps the
reference). ``MINDSEYE_NATIVE=0`` keeps the reference without asking.

The branch and bound's order (numpy's ``argsort``) and its batches (``array_split``) stay numpy's: the
batch a pose is solved in decides how many rounds its segment search runs.
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

__all__ = ["blade_solve", "bounds", "handle_solve"]


@intrinsic
def _fma(typingctx, a, b, c):  # noqa: ARG001 (numba's signature)
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):  # noqa: ARG001
        double = ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.fma", [double], ir.FunctionType(double, [double, double, double]))
        return builder.call(fn, args)

    return sig, codegen


@njit(cache=True, inline="always")
def _matvec(x0, x1, x2, y0, y1, y2):  # numpy's (T, 3) @ (3,)
    return _fma(x2, y2, _fma(x0, y0, x1 * y1))


@njit(cache=True, inline="always")
def _grid(x0, x1, x2, y0, y1, y2):  # numpy's (G, 3) @ (T, 3, 3).T
    return _fma(x2, y2, _fma(x1, y1, x0 * y0))


@njit(cache=True, inline="always")
def _ein(x0, x1, x2, y0, y1, y2):  # numpy's einsum "ti,ti->t" and "tij,tj->ti"
    return (x0 * y0 + x2 * y2) + x1 * y1


@njit(cache=True, inline="always")
def _point_distance(px, py, pz, cx, cy, radius, z0, z1):
    dx, dy = px - cx, py - cy
    radial = max(math.sqrt(dx * dx + dy * dy) - radius, 0.0)
    vertical = max(max(z0 - pz, pz - z1), 0.0)
    return math.sqrt(radial * radial + vertical * vertical)


@njit(cache=True, inline="always")
def _axis_distance(a, b, s, cx, cy, radius, z0, z1):
    """The distance of the point at parameter ``s`` of the segment a -> b (rows (3,)) to the cylinder."""
    return _point_distance(a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1]), a[2] + s * (b[2] - a[2]), cx, cy, radius, z0, z1)


@njit(cache=True, inline="always")
def _project(px, py, pz, cx, cy, radius, z0, z1):
    dx, dy = px - cx, py - cy
    r = math.sqrt(dx * dx + dy * dy)
    scale = radius / max(r, 1e-300) if r > radius else 1.0
    return cx + dx * scale, cy + dy * scale, min(max(pz, z0), z1)


@njit(cache=True, inline="always")
def _direction(px, py, pz, cx, cy, radius, z0, z1):
    qx, qy, qz = _project(px, py, pz, cx, cy, radius, z0, z1)
    gx, gy, gz = px - qx, py - qy, pz - qz
    norm = max(math.sqrt((gx * gx + gy * gy) + gz * gz), 1e-300)
    return gx / norm, gy / norm, gz / norm


@njit(cache=True, inline="always")
def _support(nx, ny, nz, cx, cy, radius, z0, z1, single):
    # n[:, :2] @ centre: a plain dot product where numpy's call had one row, else OpenBLAS's
    dot = nx * cx + ny * cy if single else _fma(nx, cx, ny * cy)
    return (dot + radius * math.sqrt(nx * nx + ny * ny)) + max(nz * z0, nz * z1)


@njit(cache=True, inline="always")
def _separation(nx, ny, nz, p, rot, half, cx, cy, radius, z0, z1, single):
    # R^T n ("tji,tj->ti"), its absolute value times the half extents ((T, 3) @ (3,))
    u0 = abs((rot[0, 0] * nx + rot[1, 0] * ny) + rot[2, 0] * nz)
    u1 = abs((rot[0, 1] * nx + rot[1, 1] * ny) + rot[2, 1] * nz)
    u2 = abs((rot[0, 2] * nx + rot[1, 2] * ny) + rot[2, 2] * nz)
    extent = (u0 * half[0] + u1 * half[1]) + u2 * half[2] if single else _matvec(u0, u1, u2, half[0], half[1], half[2])
    box_min = _ein(nx, ny, nz, p[0], p[1], p[2]) - extent
    return box_min - _support(nx, ny, nz, cx, cy, radius, z0, z1, single)


@njit(cache=True)
def bounds(p, q, palm, blade, s, grid, half, handle_radius, cx, cy, radius, z0, z1):
    """Everything of ``closest_approach`` before the exact solves: per pose (T,) the handle's and
    the blade's lower bounds, the best handle sample k and blade sample g, the handle's axis ends
    a, b (T, 3), the rotations (T, 3, 3) and the blade's best sample points (T, 3); and the best
    upper bound over the track."""
    n_poses = p.shape[0]
    rot = np.empty((n_poses, 3, 3))
    a, b, start = np.empty((n_poses, 3)), np.empty((n_poses, 3)), np.empty((n_poses, 3))
    handle_lower, blade_lower = np.empty(n_poses), np.empty(n_poses)
    k_best, g_best = np.empty(n_poses, np.int64), np.empty(n_poses, np.int64)
    handle_upper_min, blade_upper_min = np.inf, np.inf
    for t in range(n_poses):
        w, x, y, z = q[t, 0], q[t, 1], q[t, 2], q[t, 3]
        norm = math.sqrt(((w * w + x * x) + y * y) + z * z)
        w, x, y, z = w / norm, x / norm, y / norm, z / norm
        r = rot[t]
        r[0, 0], r[0, 1], r[0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
        r[1, 0], r[1, 1], r[1, 2] = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
        r[2, 0], r[2, 1], r[2, 2] = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
        for i in range(3):
            a[t, i] = p[t, i] + _matvec(r[i, 0], r[i, 1], r[i, 2], palm[0], palm[1], palm[2])
            b[t, i] = p[t, i] + _matvec(r[i, 0], r[i, 1], r[i, 2], blade[0], blade[1], blade[2])
        # the handle: samples along its axis
        best_d, best_k = np.inf, 0
        for j in range(s.shape[0]):
            d = _axis_distance(a[t], b[t], s[j], cx, cy, radius, z0, z1)
            if d < best_d or (j == 0 and not d > best_d):  # argmin: the first of the smallest
                best_d, best_k = d, j
        k_best[t] = best_k
        handle_upper_min = min(handle_upper_min, best_d - handle_radius)
        sk = s[best_k]
        nx, ny, nz = _direction(
            a[t, 0] + sk * (b[t, 0] - a[t, 0]),
            a[t, 1] + sk * (b[t, 1] - a[t, 1]),
            a[t, 2] + sk * (b[t, 2] - a[t, 2]),
            cx,
            cy,
            radius,
            z0,
            z1,
        )
        na = _ein(nx, ny, nz, a[t, 0], a[t, 1], a[t, 2])
        nb = _ein(nx, ny, nz, b[t, 0], b[t, 1], b[t, 2])
        handle_lower[t] = (min(na, nb) - handle_radius) - _support(nx, ny, nz, cx, cy, radius, z0, z1, n_poses == 1)
        # the blade: a grid of points over it
        best_d, best_g = np.inf, 0
        for gi in range(grid.shape[0]):
            gx = p[t, 0] + _grid(grid[gi, 0], grid[gi, 1], grid[gi, 2], r[0, 0], r[0, 1], r[0, 2])
            gy = p[t, 1] + _grid(grid[gi, 0], grid[gi, 1], grid[gi, 2], r[1, 0], r[1, 1], r[1, 2])
            gz = p[t, 2] + _grid(grid[gi, 0], grid[gi, 1], grid[gi, 2], r[2, 0], r[2, 1], r[2, 2])
            d = _point_distance(gx, gy, gz, cx, cy, radius, z0, z1)
            if d < best_d or (gi == 0 and not d > best_d):
                best_d, best_g = d, gi
                start[t, 0], start[t, 1], start[t, 2] = gx, gy, gz
        g_best[t] = best_g
        blade_upper_min = min(blade_upper_min, best_d)
        nx, ny, nz = _direction(start[t, 0], start[t, 1], start[t, 2], cx, cy, radius, z0, z1)
        blade_lower[t] = _separation(nx, ny, nz, p[t], r, half, cx, cy, radius, z0, z1, n_poses == 1)
    best = min(max(handle_upper_min, 0.0), blade_upper_min)
    return best, handle_lower, blade_lower, k_best, g_best, a, b, rot, start


@njit(cache=True)
def handle_solve(a, b, lo, hi, u, tol, cx, cy, radius, z0, z1):
    """``geometry.segment_cylinder_distance`` of one batch of poses (rows of a, b (n, 3))."""
    n, m = a.shape[0], u.shape[0]
    lo, hi = lo.copy(), hi.copy()
    best = np.full(n, np.inf)
    s = np.empty(m)
    while True:
        widest = -np.inf
        for t in range(n):
            widest = max(widest, hi[t] - lo[t])
        for t in range(n):
            width = hi[t] - lo[t]
            f_best, j_best = np.inf, 0
            for j in range(m):
                s[j] = lo[t] + width * u[j]
                f = _axis_distance(a[t], b[t], s[j], cx, cy, radius, z0, z1)
                if f < f_best or (j == 0 and not f > f_best):
                    f_best, j_best = f, j
            best[t] = min(best[t], f_best)
            lo[t], hi[t] = s[max(j_best - 1, 0)], s[min(j_best + 1, m - 1)]
        if widest <= tol:
            return best


@njit(cache=True, inline="always")
def _to_box(qx, qy, qz, c, r, half):
    vx, vy, vz = qx - c[0], qy - c[1], qz - c[2]
    u0 = min(max((r[0, 0] * vx + r[1, 0] * vy) + r[2, 0] * vz, -half[0]), half[0])
    u1 = min(max((r[0, 1] * vx + r[1, 1] * vy) + r[2, 1] * vz, -half[1]), half[1])
    u2 = min(max((r[0, 2] * vx + r[1, 2] * vy) + r[2, 2] * vz, -half[2]), half[2])
    return (
        c[0] + _ein(r[0, 0], r[0, 1], r[0, 2], u0, u1, u2),
        c[1] + _ein(r[1, 0], r[1, 1], r[1, 2], u0, u1, u2),
        c[2] + _ein(r[2, 0], r[2, 1], r[2, 2], u0, u1, u2),
    )


@njit(cache=True)
def blade_solve(center, rotation, half, start, tol, max_iterations, cx, cy, radius, z0, z1):
    """``geometry.box_cylinder_distance`` of one batch of boxes, iterated together as numpy does:
    a row's arithmetic depends on whether it is the only one still active."""
    n = center.shape[0]
    best = np.empty(n)
    x, prev = np.empty((n, 3)), np.empty((n, 3))
    tk, d_last = np.ones(n), np.full(n, np.inf)
    active = np.ones(n, np.bool_)
    for t in range(n):
        x[t, 0], x[t, 1], x[t, 2] = _to_box(start[t, 0], start[t, 1], start[t, 2], center[t], rotation[t], half)
        prev[t] = x[t]
    n_active = n
    for _ in range(max_iterations):
        single = n_active == 1
        for t in range(n):
            if not active[t]:
                continue
            c, r = center[t], rotation[t]
            qx, qy, qz = _project(x[t, 0], x[t, 1], x[t, 2], cx, cy, radius, z0, z1)
            gx, gy, gz = x[t, 0] - qx, x[t, 1] - qy, x[t, 2] - qz
            d = math.sqrt((gx * gx + gy * gy) + gz * gz)
            norm = max(d, 1e-300)
            sep = _separation(gx / norm, gy / norm, gz / norm, c, r, half, cx, cy, radius, z0, z1, single)
            if d < 1e-12 or d - sep < tol:
                best[t] = d
                active[t] = False
                n_active -= 1
                continue
            if d > d_last[t]:
                tk[t] = 1.0
            t_next = (1.0 + math.sqrt(1.0 + 4.0 * tk[t] * tk[t])) / 2.0
            m = (tk[t] - 1.0) / t_next
            y0 = x[t, 0] + m * (x[t, 0] - prev[t, 0])
            y1 = x[t, 1] + m * (x[t, 1] - prev[t, 1])
            y2 = x[t, 2] + m * (x[t, 2] - prev[t, 2])
            prev[t] = x[t]
            px, py, pz = _project(y0, y1, y2, cx, cy, radius, z0, z1)
            x[t, 0], x[t, 1], x[t, 2] = _to_box(px, py, pz, c, r, half)
            tk[t], d_last[t] = t_next, d
        if n_active == 0:
            return best
    for t in range(n):
        if active[t]:
            qx, qy, qz = _project(x[t, 0], x[t, 1], x[t, 2], cx, cy, radius, z0, z1)
            gx, gy, gz = x[t, 0] - qx, x[t, 1] - qy, x[t, 2] - qz
            best[t] = math.sqrt((gx * gx + gy * gy) + gz * gz)
    return best
