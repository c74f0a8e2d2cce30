"""What every MuJoCo scene of the pipeline shares once compiled: divergence checks, state
branching, the arm's joints and the robot's camera (the arena they are built in is in :mod:`.arena`)."""

from __future__ import annotations

from typing import NamedTuple

import mujoco
import numpy as np

from mindseye.errors import SimulationError
from mindseye.perception.camera import CameraModel

__all__ = [
    "FULL_STATE",
    "SCENE_CLASSES",
    "ArmScene",
    "Pose",
    "SimulationError",
    "get_state",
    "hide_unseen_static",
    "make_renderer",
    "make_scene",
    "register_scene",
    "set_state",
    "step_checked",
]

FULL_STATE = mujoco.mjtState.mjSTATE_INTEGRATION  # physics, controls and solver warm start
_BAD_STATE = slice(int(mujoco.mjtWarning.mjWARN_BADQPOS), int(mujoco.mjtWarning.mjWARN_BADQACC) + 1)  # qpos, qvel, qacc


class Pose(NamedTuple):
    """A rigid pose in the world frame."""

    position: np.ndarray  # (3,) m
    quaternion: np.ndarray  # (4,) w, x, y, z (MuJoCo order)


def step_checked(model: mujoco.MjModel, data: mujoco.MjData, n: int, scene: str, bad: np.ndarray | None = None) -> None:
    """Advance ``n`` steps; raise :class:`SimulationError` naming ``scene`` if the state diverged.

    MuJoCo checks qpos, qvel and qacc every step; on a NaN/Inf or a huge value it resets the state
    itself (time included) and only counts a warning. The counters are cleared before stepping, so
    every divergence is seen, also after :func:`set_state`, which restores no counters. ``bad``: the
    view ``data.warning.number[_BAD_STATE]``, kept by a caller that steps every control period.
    """
    bad = data.warning.number[_BAD_STATE] if bad is None else bad  # a view, counted in place by mj_step
    bad.fill(0)
    t0 = data.time
    mujoco.mj_step(model, data, nstep=n)
    if any(bad.tolist()) or data.time < t0:
        raise SimulationError(f"{scene}: non-finite state at t={t0:.3f} s (the simulation diverged)")


def get_state(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """The full integration state, to branch several rollouts from one situation."""
    state = np.empty(mujoco.mj_stateSize(model, FULL_STATE))
    mujoco.mj_getState(model, data, state, FULL_STATE)
    return state


def set_state(model: mujoco.MjModel, data: mujoco.MjData, state: np.ndarray) -> None:
    mujoco.mj_setState(model, data, state, FULL_STATE)
    mujoco.mj_forward(model, data)


def make_renderer(model: mujoco.MjModel, height: int, width: int) -> mujoco.Renderer:
    """An offscreen renderer for a robot camera: shadows, reflections and skybox off."""
    renderer = mujoco.Renderer(model, height, width)
    flags = renderer.scene.flags
    for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION, mujoco.mjtRndFlag.mjRND_SKYBOX):
        flags[flag] = False
    return renderer


HIDDEN_GROUP = mujoco.mjNGROUP - 1  # the geom group of geoms the robot's camera can never see


def hide_unseen_static(
    model: mujoco.MjModel, data: mujoco.MjData, renderer: mujoco.Renderer, camera: int
) -> tuple[mujoco.MjvOption, tuple[int, ...]]:
    """Move the static geoms that a static ``camera`` can never see into :data:`HIDDEN_GROUP` and
    return an option that skips that group, with the ids of the geoms moved.

    The iCub's URDF brings 250k mesh faces of torso, legs and head, of which the eye sees a few
    thousand; the software renderer still transforms and clips all of them. A static geom is never
    seen if a segmentation render with every moving geom removed shows none of its pixels: static
    geoms stay where they are, and moving ones can only hide more. Visual only: physics, contacts
    and the model's geoms are unchanged. Nothing is hidden if the camera moves or the group is in use.
    """
    option = mujoco.MjvOption()
    static = model.body_weldid[model.geom_bodyid] == 0
    if model.body_weldid[model.cam_bodyid[camera]] != 0 or (model.geom_group == HIDDEN_GROUP).any():
        return option, ()
    group = model.geom_group.copy()
    option.geomgroup[HIDDEN_GROUP] = 0
    try:
        model.geom_group[~static] = HIDDEN_GROUP
        renderer.enable_segmentation_rendering()
        renderer.update_scene(data, camera=camera, scene_option=option)
        seg = renderer.render()
    finally:
        renderer.disable_segmentation_rendering()
        model.geom_group[:] = group
    seen = np.zeros(model.ngeom, bool)
    ids = seg[..., 0][seg[..., 1] == mujoco.mjtObj.mjOBJ_GEOM]
    seen[ids[ids >= 0]] = True
    hidden = np.flatnonzero(static & ~seen)
    model.geom_group[hidden] = HIDDEN_GROUP
    return option, tuple(int(g) for g in hidden)


class ArmScene:
    """What both scenes share once compiled (dm_control's Physics role): stepping with divergence
    checks, the arm's joints, state branching and the robot's camera.

    A subclass sets ``name`` and calls :meth:`_compile` from its ``__post_init__``.
    """

    name = "scene"
    model: mujoco.MjModel
    data: mujoco.MjData

    def _compile(self, spec: mujoco.MjSpec, arm_joints: tuple[str, ...], camera: str, width: int, height: int) -> None:
        spec.fuse_static()
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.arm_qpos_adr = np.array([self.model.joint(j).qposadr[0] for j in arm_joints])
        self.arm_dof_adr = np.array([self.model.joint(j).dofadr[0] for j in arm_joints])
        self._bad_state = self.data.warning.number[_BAD_STATE]  # kept for step_checked (every control step)
        self._camera = self.model.camera(camera).id
        self._image_size = (height, width)
        self._renderer: mujoco.Renderer | None = None
        self._render_option: mujoco.MjvOption | None = None
        mujoco.mj_forward(self.model, self.data)  # places the (static) camera: camera_model() is valid now

    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps; raise :class:`SimulationError` on a diverged state."""
        step_checked(self.model, self.data, n, self.name, self._bad_state)

    @property
    def time(self) -> float:
        return float(self.data.time)

    def arm_qpos(self) -> np.ndarray:
        return self.data.qpos[self.arm_qpos_adr].copy()

    def arm_qvel(self) -> np.ndarray:
        return self.data.qvel[self.arm_dof_adr].copy()

    def get_state(self) -> np.ndarray:
        """The full physics state, to branch several rollouts from one situation."""
        return get_state(self.model, self.data)

    def set_state(self, state: np.ndarray) -> None:
        set_state(self.model, self.data, state)

    @property
    def render_option(self) -> mujoco.MjvOption:
        """The visualisation option of the robot's camera: it skips the static geoms that camera can
        never see (:func:`hide_unseen_static`), so every image is the same as with all geoms drawn."""
        if self._render_option is None:
            if self._renderer is None:
                self._renderer = make_renderer(self.model, *self._image_size)
            self._render_option, self.hidden_geoms = hide_unseen_static(self.model, self.data, self._renderer, self._camera)
        return self._render_option

    def render(self) -> np.ndarray:
        """RGB image (H, W, 3) uint8 from the robot's camera; shadows, reflections and skybox off."""
        option = self.render_option
        if self._renderer is None:  # closed since
            self._renderer = make_renderer(self.model, *self._image_size)
        self._renderer.update_scene(self.data, camera=self._camera, scene_option=option)
        return self._renderer.render()

    def camera_model(self) -> CameraModel:
        """The robot camera's intrinsics and pose, for projecting between image and world."""
        height, width = self._image_size
        return CameraModel(
            width,
            height,
            float(self.model.cam_fovy[self._camera]),
            self.data.cam_xpos[self._camera].copy(),
            self.data.cam_xmat[self._camera].reshape(3, 3).copy(),
        )

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


SCENE_CLASSES: dict[str, type] = {}  # name -> scene class, filled by @register_scene (dm_control's @SUITE.add)


def register_scene(name: str):
    """Class decorator: make a scene buildable by name with :func:`make_scene`."""

    def add(cls: type) -> type:
        SCENE_CLASSES[name] = cls
        return cls

    return add


def make_scene(name: str, cfg: object) -> ArmScene:
    """Build the registered scene ``name`` from its config (e.g. ``make_scene("icub_tool", cfg)``)."""
    if name not in SCENE_CLASSES:
        raise KeyError(f"unknown scene {name!r} (expected one of: {', '.join(sorted(SCENE_CLASSES))})")
    return SCENE_CLASSES[name](cfg)
