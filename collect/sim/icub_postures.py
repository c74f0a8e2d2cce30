"""How the four initial postures of section 4.2 are derived: inverse kinematics of the tool tip with
every joint kept away from its limits.

Section 4.2 names the situations (the tool's tip behind the toy, a small gap, two larger gaps) but
gives no numbers. A situation is a :class:`TipTarget`: where the blade's centre rests and which way
the handle points. :func:`solve_posture` finds the arm posture that puts the tip there, with every
joint at least ``margin`` of its range from either limit, so that a skill started from a posture
moves freely in every direction instead of being clipped at a limit (a DMP's path and its motor
noise both need room on both sides). The position is matched first; where the margin does not allow
the handle's direction, the direction gives way (the large gap turns the handle 31 degrees to the
robot's right).

The numbers in :data:`mindseye.collect.sim.icub_tool.POSTURES` are this function's output for
:data:`TIP_TARGETS` (``tests/collect/test_icub_scene.py`` checks the placement and the margin);
call it again when the scene's geometry changes. It needs SciPy's bounded least squares.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import mujoco
import numpy as np

__all__ = ["TIP_TARGETS", "PostureSolution", "TipTarget", "joint_margins", "solve_posture"]


class TipTarget(NamedTuple):
    """Where a posture puts the rake's blade (the ``tool_tip`` site), in the world frame."""

    position: tuple[float, float, float]  # the blade's centre [m]
    handle: tuple[float, float, float]  # unit direction from the palm to the blade
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)  # the blade's normal: flat on the table


# The toy stands at (0.42, -0.10) with a 3 cm radius; the table top is at 0.58 m, and the blade's
# centre 2.5 cm above it (its lower edge 5 mm above the table).
TIP_TARGETS: dict[str, TipTarget] = {
    # The blade behind the toy, its near end 1 cm behind it, the handle passing to the toy's right.
    "tool_behind_toy": TipTarget((0.488, -0.150, 0.605), (1.0, -0.01, -0.09)),
    # The blade beside the toy at its depth: a small gap on its left, a large one on its right.
    "small_gap": TipTarget((0.407, -0.004, 0.605), (0.99, 0.0, -0.07)),
    "large_gap": TipTarget((0.393, -0.270, 0.605), (0.97, -0.21, -0.07)),
    # "Tool far from toy": the blade level with the toy's back and 17 cm to its right.
    "larger_gap": TipTarget((0.499, -0.359, 0.613), (0.94, -0.23, -0.25)),
}


class PostureSolution(NamedTuple):
    q: np.ndarray  # (7,) rad, in ARM_JOINTS order
    position_error: float  # m
    handle_error: float  # degrees between the handle's direction and the target's


def joint_margins(q: np.ndarray, limits: np.ndarray) -> np.ndarray:
    """Each joint's distance to its nearer limit as a fraction of its range, (n,) for ``q`` (n,) and
    ``limits`` (n, 2)."""
    q = np.asarray(q, float)
    span = limits[:, 1] - limits[:, 0]
    return np.minimum(q - limits[:, 0], limits[:, 1] - q) / span


def solve_posture(
    model: mujoco.MjModel,
    qpos_adr: np.ndarray,
    limits: np.ndarray,
    site: str,
    target: TipTarget,
    margin: float,
    rng: np.random.Generator,
    starts: int = 40,
    direction_weight: float = 0.3,
    initial: np.ndarray | None = None,
) -> PostureSolution:
    """The arm posture (inside ``limits`` shrunk by ``margin`` of each range) closest to ``target``.

    Args:
        model: the compiled scene; its arm joints are at ``qpos_adr`` (n,) with ``limits`` (n, 2).
        site: the tool tip's site.
        margin: the fraction of each joint's range kept from either limit (0.1: 10 %).
        rng: draws the random restarts of the least-squares solve (``starts`` of them; the first starts
            from ``initial``, or from the middle of the shrunk ranges).
        direction_weight: how much a 0.01 change of the handle's or the blade's unit vectors costs
            against 1 mm of the tip's position.
    """
    from scipy.optimize import least_squares

    data = mujoco.MjData(model)
    sid = model.site(site).id
    span = limits[:, 1] - limits[:, 0]
    lo, hi = limits[:, 0] + margin * span, limits[:, 1] - margin * span
    goal, handle, up = (np.asarray(v, float) for v in target)
    handle = handle / np.linalg.norm(handle)

    def pose(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        data.qpos[qpos_adr] = q
        mujoco.mj_kinematics(model, data)
        return data.site_xpos[sid].copy(), data.site_xmat[sid].reshape(3, 3).copy()

    def residual(q: np.ndarray) -> np.ndarray:
        pos, rot = pose(q)
        # The site's -x axis runs from the palm along the handle, its z axis is the blade's normal.
        return np.r_[
            (pos - goal) / 1e-3, direction_weight * (-rot[:, 0] - handle) / 0.01, direction_weight * (rot[:, 2] - up) / 0.01
        ]

    best: Any = None  # scipy's OptimizeResult (untyped) of the best start so far
    for k in range(starts):
        if k == 0:
            start = (lo + hi) / 2 if initial is None else np.clip(initial, lo, hi)
        else:
            start = rng.uniform(lo, hi)
        sol = least_squares(residual, start, bounds=(lo, hi))
        if best is None or sol.cost < best.cost:
            best = sol
    pos, rot = pose(best.x)
    angle = float(np.degrees(np.arccos(np.clip(-rot[:, 0] @ handle, -1.0, 1.0))))
    return PostureSolution(best.x, float(np.linalg.norm(pos - goal)), angle)
