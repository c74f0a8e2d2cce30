"""The Fetch object-classification scene of experiment 2 (paper section 5.1).

The scene is assembled with :class:`mujoco.MjSpec` from the Fetch model shipped by
``gymnasium-robotics`` (``envs/assets/fetch/robot.xml`` with its ``shared.xml`` defaults, materials
and STL meshes):

* the base stands still at the origin: its three slide joints, the mocap body and the mocap weld
  that the gymnasium environments drive the gripper with are deleted;
* the torso and head joints are deleted too, not locked by actuators: the paper's robot never moves
  them, a deleted joint cannot drift, and the static bodies fuse into the world (fewer DOFs, faster
  steps; the joint-less gripper link also fuses into the wrist roll link). The torso height and the
  head tilt become fixed body offsets set by the config;
* the seven arm joints (:data:`ARM_JOINTS`) get stiff position actuators with near-critical joint
  damping over the model's armature, plus gravity compensation; the two gripper fingers get their own position
  actuators (the gymnasium envs' gain);
* a table stands in front of the robot and one box or cylinder, red or blue, lies on it with a free
  joint (:meth:`FetchScene.reset`);
* the head camera (``head_camera_rgb``) looks down at the table, the head tilted by the config;
* only the contacts that matter are simulated (explicit pairs, see :mod:`.arena`): fingers and
  gripper link against the object, the object against the table, the fingers against the table,
  and the object against the floor so that an object pushed off the table comes to rest.

Robot frame = world frame: the base link sits at the origin, x forward, y to the robot's left, z up,
the origin on the floor under the base's centre. Every position this module returns (object,
gripper, sites) is in this frame, so it is the paper's object location "relative to the position of
the robot" (section 5.3).
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import mujoco
import numpy as np

from mindseye.collect.sim.arena import Table, add_arena, add_pairs, luminance, repaint, start_spec
from mindseye.collect.sim.base import ArmScene, Pose, register_scene
from mindseye.config.collect import FetchSceneConfig
from mindseye.events import object_on_table
from mindseye.vocab import COLORS

__all__ = ["ARM_JOINTS", "COLOR_RGBA", "FINGER_JOINTS", "INIT_POSTURE", "FetchScene", "build_fetch_spec"]

ARM_JOINTS: tuple[str, ...] = (
    "robot0:shoulder_pan_joint",
    "robot0:shoulder_lift_joint",
    "robot0:upperarm_roll_joint",
    "robot0:elbow_flex_joint",
    "robot0:forearm_roll_joint",
    "robot0:wrist_flex_joint",
    "robot0:wrist_roll_joint",
)
FINGER_JOINTS: tuple[str, ...] = ("robot0:r_gripper_finger_joint", "robot0:l_gripper_finger_joint")

# The "Init" state of Table 2: the arm in Fetch's stow (tuck) pose of Fig. 9a, the joint values of
# Fetch's own tuck-arm script (radians, in ARM_JOINTS order).
INIT_POSTURE: tuple[float, ...] = (1.32, 1.40, -0.2, 1.72, 0.0, 1.66, 0.0)

# The object's colours (vocab.COLORS): the same red as the iCub's toy, a saturated blue.
COLOR_RGBA: dict[str, tuple[float, float, float, float]] = {
    "red": (0.85, 0.05, 0.05, 1.0),
    "blue": (0.05, 0.15, 0.85, 1.0),
}

# Sites added to the gripper (positions in the gripper_link frame, whose x axis points out of the
# fingers). "grip" is between the fingers, 2 cm towards the fingertips from their centre (the
# gymnasium model's robot0:grip site); "wrist" is the origin of wrist_roll_link, the frame Fetch's
# MoveIt interface (moveit_python) poses by default, 0.1664 m behind the gripper link.
_GRIP_SITE = "grip"
_WRIST_SITE = "wrist"
_ARM_BODIES = (
    "robot0:shoulder_pan_link",
    "robot0:shoulder_lift_link",
    "robot0:upperarm_roll_link",
    "robot0:elbow_flex_link",
    "robot0:forearm_roll_link",
    "robot0:wrist_flex_link",
    "robot0:wrist_roll_link",
    "robot0:gripper_link",
    "robot0:r_gripper_finger_link",
    "robot0:l_gripper_finger_link",
)
_FINGER_GEOMS = ("robot0:r_gripper_finger_link", "robot0:l_gripper_finger_link")
_GRIPPER_GEOM = "robot0:gripper_link"
_UNLIMITED_RANGE = 2 * np.pi  # rad: position-target range of the unlimited roll joints
_FINGER_RANGE = (0.0, 0.05)  # m per finger, the model's joint range
_HEAD_TILT_REF = 0.06  # rad: the model's head_tilt_joint has ref=0.06, i.e. its body frame is at q=0.06


def _fetch_assets() -> Path:
    """Folder of the Fetch assets of ``gymnasium-robotics``, found without importing the package."""
    spec = importlib.util.find_spec("gymnasium_robotics")
    if spec is None or not spec.submodule_search_locations:
        raise ModuleNotFoundError("the Fetch model comes from the gymnasium-robotics package, which is not installed")
    return Path(next(iter(spec.submodule_search_locations))) / "envs" / "assets"


def _rot_y(angle: float) -> list[float]:
    """Quaternion (w, x, y, z) of a rotation by ``angle`` radians about y."""
    return [float(np.cos(angle / 2)), 0.0, float(np.sin(angle / 2)), 0.0]


def _load_fetch() -> mujoco.MjSpec:
    assets = _fetch_assets()
    fetch = assets / "fetch"
    xml = (
        "<mujoco>"
        f'<compiler angle="radian" meshdir="{assets / "stls" / "fetch"}" texturedir="{assets / "textures"}"/>'
        f'<include file="{fetch / "shared.xml"}"/>'
        f'<worldbody><include file="{fetch / "robot.xml"}"/></worldbody>'
        "</mujoco>"
    )
    return mujoco.MjSpec.from_string(xml)


def build_fetch_spec(cfg: FetchSceneConfig) -> mujoco.MjSpec:
    """Assemble the scene as an uncompiled :class:`mujoco.MjSpec` (no object colour yet: see reset)."""
    scene = _load_fetch()
    start_spec(scene, "fetch_sort", cfg.timestep, cfg.image_width, cfg.image_height)

    # The gymnasium envs move the base on slides and the gripper by a mocap weld; here the base is
    # fixed and the arm has actuators, so both go. The skybox and the block texture are unused.
    for eq in list(scene.equalities):
        scene.delete(eq)
    scene.delete(scene.body("robot0:mocap"))
    for tex in list(scene.textures):
        scene.delete(tex)
    for exclude in list(scene.excludes):  # body-pair exclusions: moot, contacts are explicit pairs
        scene.delete(exclude)
    for joint in list(scene.joints):
        if joint.name not in ARM_JOINTS and joint.name not in FINGER_JOINTS:
            scene.delete(joint)  # base slides, torso lift, head pan and tilt
    scene.body("robot0:base_link").pos = [0.0, 0.0, 0.0]  # the robot frame is the world frame
    torso = scene.body("robot0:torso_lift_link")
    torso.pos = [torso.pos[0], torso.pos[1], torso.pos[2] + cfg.torso_lift]
    scene.body("robot0:head_tilt_link").quat = _rot_y(np.deg2rad(cfg.head_tilt) - _HEAD_TILT_REF)
    scene.camera("head_camera_rgb").fovy = cfg.camera_fovy

    # The model paints some links a saturated blue and the e-stop red: those would pass the colour
    # filter that tells the object's colour, so the robot is repainted in two greys.
    repaint(scene, lambda rgba: (0.80, 0.80, 0.78, 1.0) if luminance(rgba) > 0.6 else (0.36, 0.36, 0.37, 1.0))

    for name in ARM_JOINTS:
        joint = scene.joint(name)
        # The model's forearm roll has a 10 N m / rad spring about 0, which would pull the joint off
        # its position target (a steady error); the actuator holds it instead.
        joint.stiffness = [0.0, 0.0, 0.0]
        # Damping near critical for the gain and the model's armature (1, 2.75 on the forearm roll):
        # the model's own 50 (3.5 on the forearm roll) leaves the stiff arm ringing for seconds.
        # It costs no tracking lag: set_arm_target leads the target by damping / kp * velocity.
        joint.damping = [cfg.arm_damping, 0.0, 0.0]
        act = scene.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=cfg.arm_kp)
        lo, hi = joint.range if joint.limited == mujoco.mjtLimited.mjLIMITED_TRUE else (-_UNLIMITED_RANGE, _UNLIMITED_RANGE)
        act.ctrlrange = [lo, hi]
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    for name in FINGER_JOINTS:
        act = scene.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=cfg.finger_kp)
        act.ctrlrange = list(_FINGER_RANGE)
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    for body in _ARM_BODIES:
        scene.body(body).gravcomp = 1.0

    gripper = scene.body("robot0:gripper_link")
    for site in list(scene.sites):
        scene.delete(site)  # robot0:grip, replaced by the two named sites below
    gripper.add_site(name=_GRIP_SITE, pos=[0.02, 0.0, 0.0], size=[0.005, 0, 0], rgba=[0, 0, 0, 0])
    scene.body("robot0:wrist_roll_link").add_site(name=_WRIST_SITE, pos=[0.0, 0.0, 0.0], size=[0.005, 0, 0], rgba=[0, 0, 0, 0])

    add_arena(
        scene,
        Table(cfg.table_center, cfg.table_size, cfg.table_top),
        light_pos=(0.5, 0.0, 2.5),
        floor_half_size=3.0,
        ambient=(0.25, 0.25, 0.25),
    )
    world = scene.worldbody

    h = cfg.object_half_size
    obj = world.add_body(name="object", pos=[*cfg.placement_center, cfg.table_top + h])
    obj.add_freejoint(name="object")
    shape = mujoco.mjtGeom.mjGEOM_BOX if cfg.object_shape == "box" else mujoco.mjtGeom.mjGEOM_CYLINDER
    obj.add_geom(
        name="object",
        type=shape,
        size=[h, h, h] if cfg.object_shape == "box" else [h, h, 0],
        rgba=list(COLOR_RGBA["red"]),
        mass=cfg.object_mass,
        contype=0,
        conaffinity=0,
    )

    f, ff = cfg.friction, cfg.finger_friction
    pairs = [
        (_FINGER_GEOMS[0], "object", ff),
        (_FINGER_GEOMS[1], "object", ff),
        (_GRIPPER_GEOM, "object", ff),
        ("object", "table_top", f),
        (_FINGER_GEOMS[0], "table_top", f),
        (_FINGER_GEOMS[1], "table_top", f),
    ]
    add_pairs(scene, pairs, floor_object="object", floor_friction=f)
    return scene


@register_scene("fetch_sort")
@dataclass
class FetchScene(ArmScene):
    """Compiled scene with the derived quantities the pipeline needs (dm_control's Physics role)."""

    cfg: FetchSceneConfig = field(default_factory=FetchSceneConfig)
    name = "fetch_sort"

    def __post_init__(self) -> None:
        self._compile(build_fetch_spec(self.cfg), ARM_JOINTS, "head_camera_rgb", self.cfg.image_width, self.cfg.image_height)
        m = self.model
        self.arm_actuators = np.array([m.actuator(j).id for j in ARM_JOINTS])
        self.finger_actuators = np.array([m.actuator(j).id for j in FINGER_JOINTS])
        self.finger_qpos_adr = np.array([m.joint(j).qposadr[0] for j in FINGER_JOINTS])
        self.arm_range = m.actuator_ctrlrange[self.arm_actuators].copy()  # (7, 2); unlimited roll joints: +-2 pi
        self._lead = m.dof_damping[self.arm_dof_adr] / m.actuator_gainprm[self.arm_actuators, 0]  # (7,) s
        self.object_qpos_adr = m.joint("object").qposadr[0]
        self.object_dof_adr = m.joint("object").dofadr[0]
        self._object_geom = m.geom("object").id
        self._grip_site = m.site(_GRIP_SITE).id

    # -- state -------------------------------------------------------------------------------
    def reset(
        self,
        color: Literal["red", "blue"] = "red",
        xy: tuple[float, float] | np.ndarray | None = None,
        arm_q: np.ndarray | tuple[float, ...] = INIT_POSTURE,
        gripper_opening: float = 0.0,
    ) -> None:
        """Arm at rest in ``arm_q`` (the Init stow pose by default), one object of ``color`` at ``xy``.

        ``xy`` defaults to the placement centre; ``gripper_opening`` is the gap between the fingers (m).
        """
        if color not in COLORS:
            raise ValueError(f"color: expected one of {', '.join(COLORS)}, got {color!r}")
        mujoco.mj_resetData(self.model, self.data)
        q = np.asarray(arm_q, dtype=float)
        self.data.qpos[self.arm_qpos_adr] = q
        self.set_arm_target(q)
        self.set_gripper(gripper_opening)
        self.data.qpos[self.finger_qpos_adr] = self.data.ctrl[self.finger_actuators]
        self.model.geom_rgba[self._object_geom] = COLOR_RGBA[color]
        x, y = self.cfg.placement_center if xy is None else xy
        adr = self.object_qpos_adr
        self.data.qpos[adr : adr + 7] = [x, y, self.cfg.table_top + self.cfg.object_half_size, 1, 0, 0, 0]
        mujoco.mj_forward(self.model, self.data)

    def sample_position(self, rng: np.random.Generator) -> np.ndarray:
        """A test position (x, y), uniform in the placement area (section 5.5: random positions)."""
        c, h = np.asarray(self.cfg.placement_center), np.asarray(self.cfg.placement_half_extents)
        return c + rng.uniform(-h, h)

    def set_arm_target(self, q: np.ndarray, qvel: np.ndarray | None = None) -> None:
        """Position targets of the seven arm joints (7,), clipped to their ranges.

        With the desired joint velocities ``qvel`` (7,), the target leads by ``damping / kp * qvel``:
        the actuator's spring then supplies the force the joint's viscous damping takes, so a moving
        arm tracks its path instead of lagging behind it (by 0.05 rad at 3 rad/s otherwise).
        """
        if qvel is not None:
            q = np.asarray(q) + self._lead * np.asarray(qvel)
        self.data.ctrl[self.arm_actuators] = np.clip(q, self.arm_range[:, 0], self.arm_range[:, 1])

    def set_gripper(self, opening: float) -> None:
        """Target gap between the fingers (m, 0 = closed, 0.1 = fully open), half per finger."""
        self.data.ctrl[self.finger_actuators] = np.clip(opening / 2, *_FINGER_RANGE)

    def object_pose(self) -> Pose:
        adr = self.object_qpos_adr
        return Pose(self.data.qpos[adr : adr + 3].copy(), self.data.qpos[adr + 3 : adr + 7].copy())

    def site_pose(self, site: str) -> Pose:
        """Pose of a site: ``grip`` (between the fingers) or ``wrist`` (wrist_roll_link origin)."""
        sid = self.model.site(site).id
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, self.data.site_xmat[sid])
        return Pose(self.data.site_xpos[sid].copy(), quat)

    def gripper_pose(self) -> Pose:
        """Pose of the ``grip`` site between the fingers; its x axis points out of the fingers."""
        return self.site_pose(_GRIP_SITE)

    def object_on_table(self) -> bool:
        """Whether the object still rests on the table top (not pushed off, not lifted)."""
        return object_on_table(self.object_pose().position, self.cfg)
