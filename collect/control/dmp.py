"""Discrete joint-space Dynamic Movement Primitives (paper section 3.4, equations 4-6).

For each joint, with time constant ``tau`` (the movement's duration)::

    tau x'   = -alpha_x x                                   (6)  canonical system, x(0) = 1
    psi_i    = exp(-h_i (x - c_i)^2)                        (5)  basis functions
    f(x)     = sum_i psi_i w_i / sum_i psi_i * x * (g - y0)       forcing term
    tau^2 y'' = alpha_y (beta_y (g - y) - tau y') + f(x)    (4)  transformation system

The paper writes (4) and (6) without ``tau``; with ``tau = 1`` they are the same. The forcing term
is normalised by the basis activations and scaled by ``x`` (so it fades out and the goal is
reached) and by ``g - y0`` (so a shape is invariant to the movement's amplitude; with
``scaling: none`` it is not, and the shape is the same acceleration profile from any start).

A DMP of ``n`` joints with ``b`` basis functions has ``n`` goal and ``n * b`` shape parameters; the
flat parameter vector used by PI^BB is ``[g (n), w (n*b, row-major per joint)]``: 7 + 28 = 35 for
the iCub's right arm.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from mindseye.config.collect import DMPConfig
from mindseye.runtime.native import native_allowed

__all__ = [
    "DMPConfig",
    "DMPTrajectory",
    "basis_centres",
    "canonical",
    "discretize",
    "forcing",
    "integrate",
    "n_params",
    "split_params",
]


def n_params(n_joints: int, cfg: DMPConfig) -> int:
    return n_joints * (1 + cfg.n_basis)


def split_params(theta: np.ndarray, n_joints: int, cfg: DMPConfig) -> tuple[np.ndarray, np.ndarray]:
    """Goal (n,) and shape weights (n, b) of a flat parameter vector."""
    theta = np.asarray(theta, dtype=float)
    if theta.shape != (n_params(n_joints, cfg),):
        raise ValueError(f"expected {n_params(n_joints, cfg)} DMP parameters, got shape {theta.shape}")
    return theta[:n_joints], theta[n_joints:].reshape(n_joints, cfg.n_basis)


def basis_centres(cfg: DMPConfig) -> tuple[np.ndarray, np.ndarray]:
    """Centres c_i (b,) spaced evenly in time, and widths h_i (b,) so that neighbours cross at
    ``width_overlap`` of their peak."""
    t = np.linspace(0.0, 1.0, cfg.n_basis)  # in units of tau
    c = np.exp(-cfg.alpha_x * t)
    if cfg.n_basis == 1:
        return c, np.array([1.0])
    gaps = np.abs(np.diff(c))
    gaps = np.append(gaps, gaps[-1])
    h = -np.log(cfg.width_overlap) / (gaps / 2.0) ** 2
    return c, h


def canonical(t: np.ndarray, cfg: DMPConfig) -> np.ndarray:
    """Closed form of (6): x(t) = exp(-alpha_x t / tau)."""
    return np.exp(-cfg.alpha_x * np.asarray(t) / cfg.duration)


class DMPTrajectory(NamedTuple):
    time: np.ndarray  # (T,) s, from 0 to duration + settle in control steps
    position: np.ndarray  # (T, n) rad
    velocity: np.ndarray  # (T, n) rad/s
    phase: np.ndarray  # (T,) canonical x
    clipped: int  # number of control steps at which a joint left its limits and was clipped


def forcing(t: np.ndarray, g: np.ndarray, y0: np.ndarray, w: np.ndarray, cfg: DMPConfig) -> np.ndarray:
    """Forcing term f (T, n) at times ``t``: it depends on time only (through x), not on y."""
    c, h = basis_centres(cfg)
    x = canonical(t, cfg)[:, None]  # (T, 1)
    psi = np.exp(-h * (x - c) ** 2)  # (T, b)
    amplitude = (g - y0) if cfg.scaling == "amplitude" else 1.0
    return (psi @ w.T) / psi.sum(axis=1, keepdims=True) * x * amplitude


def _expm(m: np.ndarray) -> np.ndarray:
    """Matrix exponential of a small matrix (scaling and squaring of a Taylor series)."""
    k = max(0, int(np.ceil(np.log2(max(np.abs(m).sum(axis=1).max(), 1e-16)))) + 1)
    a = m / 2**k
    out, term = np.eye(len(m)), np.eye(len(m))
    for i in range(1, 16):
        term = term @ a / i
        out = out + term
    for _ in range(k):
        out = out @ out
    return out


def discretize(dt: float, cfg: DMPConfig) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretization of (4) for the state s = (y - g, tau y'):
    s[k+1] = Ad s[k] + Bd f[k]. Returns Ad (2, 2) and Bd (2,)."""
    tau, a, b = cfg.duration, cfg.alpha_y, cfg.beta_y
    cont = np.array([[0.0, 1.0 / tau, 0.0], [-a * b / tau, -a / tau, 1.0 / tau], [0.0, 0.0, 0.0]])
    e = _expm(cont * dt)
    return e[:2, :2], e[:2, 2]


def integrate(theta: np.ndarray, y0: np.ndarray, dt: float, cfg: DMPConfig, limits: np.ndarray | None = None) -> DMPTrajectory:
    """Roll out the DMP from rest at ``y0``, integrated at the control period ``dt``.

    The transformation system is linear in (y - g, tau y') with a forcing term that depends on time
    only, so each control step is advanced exactly (zero-order hold of f at the step's midpoint);
    with zero shape weights the samples equal the analytical solution.

    ``limits`` (n, 2): positions are clipped into the joint limits (and the velocity of a clipped
    joint zeroed), so a trajectory never leaves them; ``clipped`` counts the steps where it happened.
    """
    y0 = np.asarray(y0, dtype=float)
    n = y0.size
    g, w = split_params(theta, n, cfg)
    if cfg.goal == "relative":
        g = y0 + g
    steps = int(round((cfg.duration + cfg.settle) / dt))
    ts = np.arange(steps + 1) * dt
    f = forcing(ts[:-1] + dt / 2, g, y0, w, cfg)  # (steps, n)
    ad, bd = discretize(dt, cfg)
    pos, vel, clipped = _recurrence(ad, bd, f, y0, g, limits, cfg.duration)
    return DMPTrajectory(ts, pos, vel, canonical(ts, cfg), clipped)


def _recurrence(
    ad: np.ndarray, bd: np.ndarray, f: np.ndarray, y0: np.ndarray, g: np.ndarray, limits: np.ndarray | None, tau: float
) -> tuple[np.ndarray, np.ndarray, int]:
    """The step-by-step recurrence of :func:`integrate`, compiled (``dmp_native``, the same numbers
    to the bit), or :func:`_recurrence_reference` with ``MINDSEYE_NATIVE=0``."""
    if not native_allowed():
        return _recurrence_reference(ad, bd, f, y0, g, limits, tau)
    from mindseye.collect.control.dmp_native import recurrence

    a00, a01, a10, a11 = (float(v) for v in ad.ravel())
    y0 = np.ravel(np.asarray(y0, float))
    g = np.asarray(g, float)
    lo, hi = (g, g) if limits is None else (np.ascontiguousarray(limits[:, 0], float), np.ascontiguousarray(limits[:, 1], float))
    f = np.ascontiguousarray(f, float)
    pos, z, clipped = recurrence(a00, a01, a10, a11, float(bd[0]), float(bd[1]), f, y0 - g, g, lo, hi, limits is not None)
    pos[0] = y0
    return pos, z / tau, int(clipped)


def _recurrence_reference(
    ad: np.ndarray, bd: np.ndarray, f: np.ndarray, y0: np.ndarray, g: np.ndarray, limits: np.ndarray | None, tau: float
) -> tuple[np.ndarray, np.ndarray, int]:
    """The step-by-step recurrence of :func:`integrate`: positions (T, n), velocities (T, n) and the
    clipped step count, for forcing terms ``f`` (T - 1, n).

    It runs on Python floats, the same IEEE operations in the same order as on (n,) arrays
    (``a00 * e + a01 * z + b0 * f``, then the clip), without an array's overhead per step. The limits
    are checked once over the whole unclipped path; from its first step outside them (if any) the
    rest is run again step by step with the clip, from the same state: the path up to there is the same.
    """
    a00, a01, a10, a11 = (float(v) for v in ad.ravel())
    b0, b1 = float(bd[0]), float(bd[1])
    y0 = np.ravel(y0)
    n, gs = len(y0), g.tolist()
    joints = range(n)
    es, zs = [[float(v) for v in y0 - g]], [[0.0] * n]  # the state before each step
    kept: dict[int, list[float]] = {}  # step -> its clipped positions (e + g is not always them again)

    def run(k0: int, limits: np.ndarray | None = None) -> int:
        e, z = es[k0], zs[k0]
        del es[k0 + 1 :], zs[k0 + 1 :]
        lo: Any  # the limits as lists of floats, None without limits (read only with them)
        hi: Any
        lo, hi = (None, None) if limits is None else (limits[:, 0].tolist(), limits[:, 1].tolist())
        clipped = 0
        for fk in f[k0:].tolist():
            e, z = [a00 * e[j] + a01 * z[j] + b0 * fk[j] for j in joints], [a10 * e[j] + a11 * z[j] + b1 * fk[j] for j in joints]
            if limits is not None:
                y = [e[j] + gs[j] for j in joints]
                if True in [y[j] < lo[j] or y[j] > hi[j] for j in joints]:  # a rare step: as on arrays, np.clip and all
                    clipped += 1
                    ya = np.array(y)
                    out = (ya < limits[:, 0]) | (ya > limits[:, 1])
                    ya = np.clip(ya, limits[:, 0], limits[:, 1])
                    kept[len(es)] = ya.tolist()
                    e, z = (ya - g).tolist(), np.where(out, 0.0, z).tolist()
            es.append(e)
            zs.append(z)
        return clipped

    run(0)
    clipped = 0
    if limits is not None and len(es) > 1:
        y = np.array(es[1:]) + g
        bad = ((y < limits[:, 0]) | (y > limits[:, 1])).any(axis=1)
        if bad.any():
            clipped = run(int(bad.argmax()), limits)
    e, z = np.array(es), np.array(zs)
    pos, vel = e + g, z / tau
    pos[0] = y0
    for k, y in kept.items():
        pos[k] = y
    return pos, vel, clipped
