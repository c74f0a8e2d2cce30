"""The DMP's step-by-step recurrence (:func:`mindseye.collect.control.dmp._recurrence`) compiled by
numba: the same IEEE operations in the same order (``(a00 e + a01 z) + b0 f``, then the clip into
the joint limits), so the same trajectory to the bit (``tests/collect/test_dmp.py`` holds it to the
array recurrence and to the reference on Python floats). numba contracts no multiply-add into a
fused one unless asked (``fastmath``), so there is no machine-dependent rounding to check for.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["recurrence"]


@njit(cache=True, inline="always")
def _clip(y, lo, hi):  # pragma: no cover (compiled)
    """numpy's clip of arrays: max then min, the second operand on a tie (so 0.0 clipped to an upper
    limit of -0.0 is -0.0), NaN kept."""
    y = y if (y > lo or y != y) else lo
    return y if (y < hi or y != y) else hi


@njit(cache=True)
def recurrence(a00, a01, a10, a11, b0, b1, f, e0, g, lo, hi, clip):  # pragma: no cover (compiled)
    """Positions (T, n), velocities' numerators z (T, n) and the clipped step count, from the state
    ``e0 = y0 - g`` at rest, for forcing terms ``f`` (T - 1, n); with ``clip`` a step whose position
    leaves [lo, hi] is clipped there and its velocity zeroed."""
    steps, n = f.shape
    pos, zs = np.empty((steps + 1, n)), np.zeros((steps + 1, n))
    e, z = e0.copy(), np.zeros(n)
    e_next, z_next = np.empty(n), np.empty(n)
    for j in range(n):
        pos[0, j] = e[j] + g[j]
    clipped = 0
    for k in range(steps):
        for j in range(n):
            e_next[j] = a00 * e[j] + a01 * z[j] + b0 * f[k, j]
            z_next[j] = a10 * e[j] + a11 * z[j] + b1 * f[k, j]
        e, e_next = e_next, e
        z, z_next = z_next, z
        out = False
        if clip:
            for j in range(n):
                y = e[j] + g[j]
                if y < lo[j] or y > hi[j]:
                    out = True
        if out:
            clipped += 1
            for j in range(n):
                y = e[j] + g[j]
                if y < lo[j] or y > hi[j]:
                    z[j] = 0.0
                y = _clip(y, lo[j], hi[j])
                pos[k + 1, j] = y
                e[j] = y - g[j]
        else:
            for j in range(n):
                pos[k + 1, j] = e[j] + g[j]
        zs[k + 1] = z
    return pos, zs, clipped
