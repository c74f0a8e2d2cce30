"""Random smooth arm motions: the placeholder exploration that proves scene, renderer and format.

The motor-skill stage replaces this with DMP / PI^BB exploration; until then a rollout follows
random joint-space waypoints joined by minimum-jerk segments, so velocities and accelerations are
continuous and vanish at every waypoint.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from collect.params import param

__all__ = ["BabblingConfig", "minimum_jerk", "random_smooth_targets"]


@dataclass(frozen=True)
class BabblingConfig:
    """One babbling rollout: duration, control rate, camera rate and the waypoints' spread."""

    rollouts_per_posture: int = param(2, ge=1)
    duration: float = param(3.0, gt=0.0)  # s
    control_dt: float = param(0.02, gt=0.0, le=0.2)  # s between position targets
    image_rate: float = param(10.0, gt=0.0)  # Hz; the first and the last frame are always logged
    segment: float = param(0.75, gt=0.0)  # s between random waypoints
    amplitude: float = param(0.3, ge=0.0, le=3.2)  # rad, waypoint spread around the initial posture


def minimum_jerk(tau: np.ndarray) -> np.ndarray:
    """Minimum-jerk blend s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 on [0, 1]."""
    tau = np.clip(tau, 0.0, 1.0)
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)


def random_smooth_targets(
    rng: np.random.Generator, q0: np.ndarray, limits: np.ndarray, steps: int, dt: float, segment: float, amplitude: float
) -> np.ndarray:
    """Joint targets (steps, n) starting at ``q0``, through uniform waypoints within ``amplitude``.

    ``limits`` is (n, 2); waypoints are clipped into it, and so, by convexity of the blend, is every
    target.
    """
    q0 = np.asarray(q0, dtype=float)
    n_seg = max(1, int(np.ceil(steps * dt / segment)))
    waypoints = [q0]
    for _ in range(n_seg):
        waypoints.append(np.clip(q0 + rng.uniform(-amplitude, amplitude, q0.shape), limits[:, 0], limits[:, 1]))
    wp = np.stack(waypoints)  # (n_seg + 1, n)
    t = np.arange(1, steps + 1) * dt
    k = np.minimum((t // segment).astype(int), n_seg - 1)
    s = minimum_jerk((t - k * segment) / segment)[:, None]
    return wp[k] + s * (wp[k + 1] - wp[k])
