"""The motor noise of both robots, drawn from an injected generator; collection and the evaluate
stage's worlds call the same functions, so a skill or an action is executed under one noise model.

* :func:`dmp_noise`: the iCub's execution noise on a DMP's parameters (experience phase, PI^BB's
  noisy rollouts, experiment 1's worlds);
* :func:`target_noise`: the Fetch's noise on an IK action's target position (experiment 2).
"""

from __future__ import annotations

import numpy as np

from mindseye.collect.sim.icub_tool import ARM_JOINTS
from mindseye.config.collect import ExplorationConfig

__all__ = ["dmp_noise", "target_noise"]


def dmp_noise(ex: ExplorationConfig, size: int, rng: np.random.Generator) -> np.ndarray:
    """Execution noise (size,) of a DMP's parameters: ``motor_noise_goal`` rad on each of the 7 goals,
    ``motor_noise_weight`` on each shape weight."""
    n = len(ARM_JOINTS)
    return np.r_[rng.normal(0.0, ex.motor_noise_goal, n), rng.normal(0.0, ex.motor_noise_weight, size - n)]


def target_noise(std: float, rng: np.random.Generator | None) -> np.ndarray | None:
    """Gaussian noise (3,) of standard deviation ``std`` m on an action's target; None (no draw) without
    a generator or with ``std`` 0."""
    return rng.normal(0.0, std, 3) if rng is not None and std > 0 else None
