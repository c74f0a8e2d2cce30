"""The reactive worlds: a skill or action played overtly in MuJoCo, the next situation seen through
the robot's camera (section 4.6's "reactive" strategy, and every test of both experiments).

Each world answers :class:`mindseye.learn.imagined_world.World`'s ``step(situation, action)`` like the
planning world does, so the same :func:`mindseye.learn.imagined_world.trial` trains and tests in either. The
``situation`` argument is what the individual believes; the world acts from the simulator's state,
which :meth:`reset` puts at a test's start. The next situation is built from the camera frame the
way the learn stage builds it from a logged episode's last frame (the PC map at the learn stage's
resolution, and for the Fetch the belief and object-information units), and the reward is the
learn stage's goal (PFC.2), so the individual judges success by its eyes.

Both worlds count what the simulator did (``physics_steps``, ``actions``) for the cost comparison
of the strategies.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from mindseye.collect.control.dmp import integrate
from mindseye.collect.control.ik import execute_action
from mindseye.collect.control.motor_noise import dmp_noise, target_noise
from mindseye.collect.sim.fetch_sort import FetchScene
from mindseye.collect.sim.icub_tool import ICubToolScene
from mindseye.config.collect import CollectConfig, control_substeps
from mindseye.learn.imagined_world import Layout
from mindseye.learn.transitions import fetch_units, learn_map_config, one_hot
from mindseye.perception.pc_map import detect_color, object_map, pc_map
from mindseye.vocab import ACTIONS, BELIEFS, INIT, Color, belief_after

__all__ = ["FetchWorld", "ICubWorld"]


@dataclass
class ICubWorld:
    """The tool-use scene: an action is a skill's DMP (its bound neuron -> parameters), played with the
    experience phase's motor noise (``rng``; None plays the parameters as they are)."""

    scene: ICubToolScene
    cfg: CollectConfig
    skills: dict[int, np.ndarray]  # neuron -> DMP parameters (35,)
    layout: Layout
    reward: Callable[[np.ndarray], float]
    rng: np.random.Generator | None = None
    physics_steps: int = 0
    actions: int = 0
    frame: np.ndarray | None = field(default=None, repr=False)  # the last camera frame
    at_rest: bool = True  # the toy came to rest after the last skill

    def __post_init__(self) -> None:
        ex = self.cfg.exploration
        self._substeps = control_substeps(ex.control_dt, self.scene.model.opt.timestep)
        self._pc = learn_map_config(self.cfg.pc_map, self.layout.width, self.layout.height)

    def see(self) -> np.ndarray:
        """Render the camera and return the situation it shows."""
        self.frame = self.scene.render()
        return self.layout.pack(pc_map(self.frame, self._pc))

    def reset(self, posture: str) -> np.ndarray:
        self.scene.reset(posture)
        self.at_rest = True
        return self.see()

    def noisy(self, theta: np.ndarray) -> np.ndarray:
        """DMP parameters plus one draw of the experience phase's motor noise (unchanged without ``rng``)."""
        if self.rng is None:
            return theta
        return theta + dmp_noise(self.cfg.exploration, theta.size, self.rng)

    def play(self, theta: np.ndarray) -> bool:
        """Play DMP parameters from the current state and hold the arm still until the toy rests
        (at most ``settle_time``), as a collected rollout does; returns whether it came to rest.
        Raises SimulationError if the physics diverges."""
        s, ex = self.scene, self.cfg.exploration
        traj = integrate(theta, s.arm_qpos(), ex.control_dt, self.cfg.dmp, s.arm_range)
        steps = sum(1 for _ in s.play(traj.position, self._substeps, ex.settle_steps, self.cfg.events))
        self.physics_steps += (steps - 1) * self._substeps  # the first step is the start
        self.actions += 1
        self.at_rest = s.at_rest
        return self.at_rest

    def step(self, situation: np.ndarray, action: int) -> tuple[np.ndarray, float]:
        at_rest = self.play(self.noisy(np.asarray(self.skills[action], float)))
        nxt = self.see()  # the frame at the end of the rollout, the toy at rest, as the logged episodes' last frame
        return nxt, self.reward(nxt) if at_rest else 0.0  # a toy still rolling is no goal yet


@dataclass
class FetchWorld:
    """The sorting scene: an action is one of Table 1's eight, by IK, with the target noise of the
    exploration (``rng``; None: exactly on target)."""

    scene: FetchScene
    cfg: CollectConfig
    layout: Layout
    reward: Callable[[np.ndarray], float]
    rng: np.random.Generator | None = None
    physics_steps: int = 0
    actions: int = 0
    frame: np.ndarray | None = field(default=None, repr=False)
    belief: str = INIT
    units: str = ""  # the colour in the object-information units ("" none yet)
    _previous: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        self._pc = learn_map_config(self.cfg.pc_map, self.layout.width, self.layout.height)

    def see(self) -> np.ndarray:
        self.frame = self.scene.render()
        # The units keep the colour last seen when the hand hides the object (mindseye.scenes.fetch_figures.object_units).
        self.units = detect_color(self.frame, self.cfg.pc_map, self.cfg.fetch_sort.min_object_pixels) or self.units
        beliefs = one_hot(BELIEFS.index(self.belief), len(BELIEFS))
        return self.layout.pack(object_map(self.frame, self._pc), np.r_[beliefs, fetch_units(self.units)])

    def reset(self, color: Color, position: np.ndarray) -> np.ndarray:
        self.scene.reset(color, np.asarray(position, float))
        self.belief, self.units, self._previous = INIT, "", None
        return self.see()

    def snapshot(self) -> tuple[np.ndarray, str, str, np.ndarray | None, np.ndarray | None]:
        """Everything :meth:`step` goes on from (the physics, the belief and units, the last target,
        the last frame), to play several actions from one situation (:meth:`restore`)."""
        return self.scene.get_state(), self.belief, self.units, self._previous, self.frame

    def restore(self, snap: tuple[np.ndarray, str, str, np.ndarray | None, np.ndarray | None]) -> None:
        state, self.belief, self.units, self._previous, self.frame = snap
        self.scene.set_state(state)

    def step(self, situation: np.ndarray, action: int) -> tuple[np.ndarray, float]:
        f = self.cfg.fetch_sort
        name = ACTIONS[action]
        noise = target_noise(f.motor_noise, self.rng)
        t0 = self.scene.time
        out = execute_action(self.scene, name, self._previous, f.actions, noise)
        self.physics_steps += int(round((self.scene.time - t0) / self.scene.model.opt.timestep))
        self.actions += 1
        self._previous = out.target
        self.belief = belief_after(name)  # Table 2, as the learn stage's transitions
        nxt = self.see()
        return nxt, self.reward(nxt)
