"""The iCub tool-use scene of experiment 1 (paper sections 4.1-4.2).

The scene is assembled with :class:`mujoco.MjSpec` from the official ``iCubGazeboV2_5`` URDF in
the ``icub-models`` package:

* every joint except the seven of the right arm (:data:`ARM_JOINTS`) is deleted, so the body is
  fixed in place and the static bodies fuse into the world (this is what makes it fast and stable:
  the raw 32-joint URDF runs at about 1.4k steps/s and diverges);
* the right arm gets position actuators and gravity compensation;
* a table stands in front of the robot, a red cylinder toy lies on it out of the hand's reach, and
  a green rake (stick handle, flat rectangular tip) is a rigid child of the right hand, i.e. it is
  welded to the palm permanently, as in section 4.1;
* a camera sits at the right eye of the head and looks at the table; the neck joints are held, so
  the head is static and the camera is placed in world coordinates;
* only the contacts that matter are simulated: tool-toy, toy-table and tool-table, plus toy-floor
  so that a toy knocked off the table comes to rest (explicit pairs, see :mod:`.arena`).

World frame: x forward (away from the robot), y to the robot's left, z up; the origin is on the
floor under the robot's waist. "North" is +x, "west" is +y.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import mujoco
import numpy as np

from mindseye.collect.sim.arena import Table, add_arena, add_pairs, luminance, repaint, start_spec
from mindseye.collect.sim.base import ArmScene, Pose, register_scene
from mindseye.config.collect import EventConfig, ICubToolSceneConfig
from mindseye.events import TableArea, icub_scene_info, toy_at_rest, toy_in_reach

__all__ = ["ARM_JOINTS", "POSTURES", "ICubToolScene", "StepTrace", "build_icub_tool_spec"]

ARM_JOINTS: tuple[str, ...] = (
    "r_shoulder_pitch",
    "r_shoulder_roll",
    "r_shoulder_yaw",
    "r_elbow",
    "r_wrist_prosup",
    "r_wrist_pitch",
    "r_wrist_yaw",
)

# The four initial postures of section 4.2 (radians, in ARM_JOINTS order), solved by
# mindseye.collect.sim.icub_postures.solve_posture for its TIP_TARGETS with every joint at least 11 %
# of its range from either limit (tests/collect/test_icub_scene.py checks 10 % and the placement).
# The tip (the blade's centre, 2.5 cm above the table) rests at:
# * tool_behind_toy (0.486, -0.148): the blade behind the toy, its near end 1 cm behind it, the
#   handle passing to the toy's right, so the sweep back and to the right that the right arm makes
#   most easily drags the toy toward the robot;
# * small_gap (0.406, -0.003): the blade beside the toy at its depth, 0.6 cm to its left;
# * large_gap (0.398, -0.270): the blade beside the toy, 8 cm to its right, the handle turned 31
#   degrees to the robot's right (the margin does not allow it straighter);
# * larger_gap (0.497, -0.354), "tool far from toy": the blade level with the toy's back and 17 cm
#   to its right, so no straight or diagonal pull from there catches the toy.
# See docs/model-notes.md for why.
POSTURES: dict[str, tuple[float, ...]] = {
    "tool_behind_toy": (-0.151, 0.309, -0.027, 1.206, -0.234, 0.091, -0.263),
    "small_gap": (-0.028, 0.309, 0.984, 1.655, -0.306, -0.978, -0.263),
    "large_gap": (-0.028, 0.309, 0.49, 1.475, -0.355, -1.195, -0.263),
    "larger_gap": (-0.652, 0.671, -0.355, 0.437, -0.0, 0.215, -0.263),
}

_WAIST_HEIGHT = 0.63  # m, root_link above the floor: the feet of iCubGazeboV2_5 then touch it
_WHITE = (0.92, 0.92, 0.90, 1.0)  # the real iCub's covers
_GREY = (0.42, 0.43, 0.46, 1.0)  # its joints and metal parts


def _icub_urdf() -> Path:
    """Path of the iCubGazeboV2_5 URDF shipped by the ``icub-models`` package."""
    import icub_models

    return Path(icub_models.get_model_file("iCubGazeboV2_5"))


def _load_icub() -> mujoco.MjSpec:
    urdf = _icub_urdf()
    # The URDF names meshes as package://iCub/meshes/simmechanics/NAME.stl; MuJoCo knows no ROS
    # packages, so every mesh is pointed at the simmechanics folder beside the robots folder.
    meshdir = urdf.parents[2] / "meshes" / "simmechanics"
    # A new root link mounts the robot: MuJoCo fuses a URDF's root link into the world, so this
    # turns the robot half a turn about z (its root frame has x backward; ours has x forward) and
    # lifts the waist so the feet stand on the floor.
    text = urdf.read_text()
    mount = (
        '<link name="mount"/><joint name="mount_fixed_joint" type="fixed">'
        f'<origin xyz="0 0 {_WAIST_HEIGHT}" rpy="0 0 {np.pi}"/>'
        '<parent link="mount"/><child link="root_link"/></joint>'
    )
    head, sep, tail = text.partition("</robot>")
    spec = mujoco.MjSpec.from_string(head + mount + sep + tail)
    spec.compiler.discardvisual = False  # URDF default is to drop visuals; the camera needs them
    for mesh in spec.meshes:
        mesh.file = str(meshdir / os.path.basename(mesh.file))
    for joint in list(spec.joints):
        if joint.name not in ARM_JOINTS:
            spec.delete(joint)
    # The real iCub's white covers and grey metal: the model's reds would be taken for the toy.
    repaint(spec, lambda rgba: _WHITE if luminance(rgba) > 0.6 and abs(rgba[0] - rgba[2]) < 0.1 else _GREY)
    return spec


def build_icub_tool_spec(cfg: ICubToolSceneConfig) -> mujoco.MjSpec:
    """Assemble the scene as an uncompiled :class:`mujoco.MjSpec`."""
    scene = _load_icub()
    start_spec(scene, "icub_tool", cfg.timestep, cfg.image_width, cfg.image_height)
    add_arena(scene, Table(cfg.table_center, cfg.table_size, cfg.table_top), light_pos=(0.3, 0.0, 2.0), floor_half_size=2.0)
    world = scene.worldbody

    toy = world.add_body(name="toy", pos=[*cfg.toy_position, cfg.table_top + cfg.toy_half_height])
    toy.add_freejoint(name="toy")
    toy.add_geom(
        name="toy",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[cfg.toy_radius, cfg.toy_half_height, 0],
        rgba=[0.85, 0.05, 0.05, 1],
        mass=cfg.toy_mass,
        contype=0,
        conaffinity=0,
    )

    # The rake: the handle leaves the palm along the fingers' direction (-x of the r_hand frame),
    # the flat tip is across the handle (along the hand's y axis).
    hand = scene.body("r_hand")
    palm = np.array([-0.058, -0.006, 0.014])  # palm centre in the r_hand frame (the URDF's r_hand_dh_frame)
    along = np.array([-1.0, 0.0, 0.0])
    length = cfg.tool_handle_length
    tool = hand.add_body(name="tool", pos=palm.tolist())
    tool.add_geom(
        name="tool_handle",
        type=mujoco.mjtGeom.mjGEOM_CAPSULE,
        size=[cfg.tool_handle_radius, 0, 0],
        fromto=[0, 0, 0, *(along * length)],
        rgba=[0.1, 0.75, 0.15, 1],
        mass=0.05,
        contype=0,
        conaffinity=0,
    )
    tip_pos = along * (length + cfg.tool_tip_size[0])
    tool.add_geom(
        name="tool_tip",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        pos=tip_pos.tolist(),
        size=list(cfg.tool_tip_size),
        rgba=[0.1, 0.75, 0.15, 1],
        mass=0.02,
        contype=0,
        conaffinity=0,
    )
    tool.add_site(name="tool_tip", pos=tip_pos.tolist(), size=[0.005, 0, 0])

    mu = cfg.friction
    pairs = [
        ("tool_tip", "toy"),
        ("tool_handle", "toy"),
        ("toy", "table_top"),
        ("tool_tip", "table_top"),
        ("tool_handle", "table_top"),
    ]
    # Optional rolling friction of the toy on the table (condim 6; off by default, see the config):
    # it stops a toppled cylinder, which with MuJoCo's condim 3 rolls on.
    rolling = [("toy", "table_top", cfg.rolling_friction)] if cfg.rolling_friction > 0 else []
    add_pairs(scene, [(a, b, mu) for a, b in pairs], floor_object="toy", floor_friction=mu, rolling=rolling)

    for name in ARM_JOINTS:
        joint = scene.joint(name)
        joint.armature = 0.01  # rotor inertia: keeps the small wrist links stable at this timestep
        joint.damping = [0.5, 0.0, 0.0]
        act = scene.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=cfg.kp, kv=cfg.kv)
        act.ctrlrange = joint.range
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    for body in ("r_shoulder_1", "r_shoulder_2", "r_shoulder_3", "r_elbow_1", "r_forearm", "r_wrist_1", "r_hand", "tool"):
        scene.body(body).gravcomp = 1.0

    # Right eye: 34 mm to the robot's right of the head's mid-plane, at the front of the head mesh,
    # looking down at the toy's side of the table.
    eye = np.array([0.085, -0.034, 0.96])
    look_at = np.array([cfg.toy_position[0] - 0.10, cfg.toy_position[1], cfg.table_top])
    world.add_camera(name="right_eye", pos=eye.tolist(), quat=_look_at_quat(eye, look_at).tolist(), fovy=cfg.camera_fovy)
    return scene


def _look_at_quat(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Quaternion (w, x, y, z) of a MuJoCo camera at ``eye`` looking at ``target``, world z up."""
    back = eye - target
    back /= np.linalg.norm(back)  # the camera looks along its -z axis
    right = np.cross([0.0, 0.0, 1.0], back)
    right /= np.linalg.norm(right)
    up = np.cross(back, right)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.column_stack([right, up, back]).ravel())
    return quat


class StepRows(NamedTuple):
    """What a rollout logs of its first ``n`` control steps (row k: step k), read off a :class:`StepTrace`."""

    arm_position: np.ndarray  # (n, 7) rad
    arm_velocity: np.ndarray  # (n, 7) rad/s
    arm_target: np.ndarray  # (n, 7) rad, the target the arm was driven toward to get there
    toy_position: np.ndarray  # (n, 3) m
    toy_quaternion: np.ndarray  # (n, 4) w, x, y, z
    tool_position: np.ndarray  # (n, 3) m, the tool_tip frame
    tool_quaternion: np.ndarray  # (n, 4) w, x, y, z

    def joints(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The joint positions, velocities and targets."""
        return self.arm_position, self.arm_velocity, self.arm_target

    def poses(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """The poses of the logged frames (the ``/tf`` frames ``toy`` and ``tool_tip``)."""
        return {"toy": (self.toy_position, self.toy_quaternion), "tool_tip": (self.tool_position, self.tool_quaternion)}


@dataclass(frozen=True)
class StepTrace:
    """A rollout's state at each control step, kept as whole rows of MuJoCo's arrays while it runs
    (a few copies a step, :meth:`ICubToolScene.trace`) and read out after it (:meth:`rows`)."""

    qpos: np.ndarray  # (size, nq)
    qvel: np.ndarray  # (size, nv)
    arm_target: np.ndarray  # (size, 7) rad
    tip_xpos: np.ndarray  # (size, 3) m, the tool_tip site
    tip_xmat: np.ndarray  # (size, 9), its rotation matrix, row-major
    arm_qpos_adr: np.ndarray
    arm_dof_adr: np.ndarray
    toy_qpos_adr: int

    def rows(self, n: int) -> StepRows:
        """The first ``n`` steps: the values :meth:`ICubToolScene.arm_qpos`, ``arm_qvel``, ``toy_pose``
        and ``tool_tip_pose`` gave at each."""
        toy = self.toy_qpos_adr
        quat = np.zeros((n, 4))
        for k in range(n):
            mujoco.mju_mat2Quat(quat[k], self.tip_xmat[k])
        return StepRows(
            np.ascontiguousarray(self.qpos[:n, self.arm_qpos_adr]),  # (mixed indexing may not give C order)
            np.ascontiguousarray(self.qvel[:n, self.arm_dof_adr]),
            self.arm_target[:n].copy(),
            self.qpos[:n, toy : toy + 3].copy(),
            self.qpos[:n, toy + 3 : toy + 7].copy(),
            self.tip_xpos[:n].copy(),
            quat,
        )


@register_scene("icub_tool")
@dataclass
class ICubToolScene(ArmScene):
    """Compiled scene with the derived quantities the pipeline needs (dm_control's Physics role)."""

    cfg: ICubToolSceneConfig = field(default_factory=ICubToolSceneConfig)
    name = "icub_tool"
    at_rest: bool = True  # whether the toy was at rest when the last :meth:`play` ended

    def __post_init__(self) -> None:
        self._compile(build_icub_tool_spec(self.cfg), ARM_JOINTS, "right_eye", self.cfg.image_width, self.cfg.image_height)
        self.arm_range = self.model.jnt_range[[self.model.joint(j).id for j in ARM_JOINTS]].copy()  # (7, 2)
        self.toy_qpos_adr = self.model.joint("toy").qposadr[0]
        self._tip_site = self.model.site("tool_tip").id
        self._toy_geom = self.model.geom("toy").id
        self._tool_geoms = (self.model.geom("tool_tip").id, self.model.geom("tool_handle").id)
        # Views of MuJoCo's arrays (they stay valid as long as the data): the per-step copies of :meth:`trace`.
        d = self.data
        self._rows = (d.qpos, d.qvel, d.site_xpos[self._tip_site], d.site_xmat[self._tip_site])

    # -- state -------------------------------------------------------------------------------
    def reset(self, posture: str | np.ndarray, toy_xy: tuple[float, float] | None = None) -> None:
        """Put the arm in a named posture (or joint vector) at rest and the toy on the table."""
        q = np.asarray(POSTURES[posture] if isinstance(posture, str) else posture, dtype=float)
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self.arm_qpos_adr] = q
        self.data.ctrl[:] = q
        x, y = self.cfg.toy_position if toy_xy is None else toy_xy
        self.data.qpos[self.toy_qpos_adr : self.toy_qpos_adr + 7] = [
            x,
            y,
            self.cfg.table_top + self.cfg.toy_half_height,
            1,
            0,
            0,
            0,
        ]
        mujoco.mj_forward(self.model, self.data)

    def set_arm_target(self, q: np.ndarray) -> None:
        """Position-actuator targets (7,), clipped to the joint limits of the iCub model."""
        np.clip(q, self.arm_range[:, 0], self.arm_range[:, 1], out=self.data.ctrl)

    def toy_pose(self) -> Pose:
        adr = self.toy_qpos_adr
        return Pose(self.data.qpos[adr : adr + 3].copy(), self.data.qpos[adr + 3 : adr + 7].copy())

    def tool_tip_pose(self) -> Pose:
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, self.data.site_xmat[self._tip_site])
        return Pose(self.data.site_xpos[self._tip_site].copy(), quat)

    def new_trace(self, size: int) -> StepTrace:
        """An empty trace of ``size`` control steps for :meth:`trace`."""
        m, n = self.model, len(self.arm_qpos_adr)
        qpos, qvel, arm_target, tip_xpos, tip_xmat = (np.zeros((size, k)) for k in (m.nq, m.nv, n, 3, 9))
        return StepTrace(qpos, qvel, arm_target, tip_xpos, tip_xmat, self.arm_qpos_adr, self.arm_dof_adr, int(self.toy_qpos_adr))

    def trace(self, out: StepTrace, k: int, target: np.ndarray) -> None:
        """Copy the current state into row ``k`` of ``out`` (``out.rows`` reads the logged values from it)."""
        qpos, qvel, xpos, xmat = self._rows
        out.qpos[k] = qpos
        out.qvel[k] = qvel
        out.arm_target[k] = target
        out.tip_xpos[k] = xpos
        out.tip_xmat[k] = xmat

    def tip_to_toy_distance(self) -> float:
        """Horizontal distance between the tool tip's centre and the toy's axis (m)."""
        return float(np.linalg.norm(self.tool_tip_pose().position[:2] - self.toy_pose().position[:2]))

    def play(
        self, targets: np.ndarray, substeps: int, settle_steps: int, events: EventConfig
    ) -> Iterator[tuple[int, np.ndarray]]:
        """Execute a joint trajectory, then hold the arm where it is until the toy is at rest.

        Yields ``(k, target)`` for the control step k = 0, 1, ... whose state is current (0: the
        start), with the joint target (7,) the arm was driven toward to get there, before the scene
        steps on: first the movement (``targets`` (T, 7); step k drives toward ``targets[k + 1]``),
        then the settle phase, which holds the arm at the joint positions it had when the movement
        ended (it stops pushing: a tool blocked by the toy would otherwise keep shoving it) until the
        toy is at rest (:func:`mindseye.events.toy_at_rest`, the test the judgement applies to the
        logged poses) or ``settle_steps`` control steps have passed. It ends at the first step from
        the movement's last (T - 1) on at which the toy is at rest: a toy already at rest then adds
        no step. The caller reads :attr:`at_rest` afterwards. Raises :class:`SimulationError` if the
        physics diverges.
        """
        last = len(targets) - 1
        t0 = self.time
        times, positions = np.zeros(last + settle_steps + 1), np.zeros((last + settle_steps + 1, 3))
        toy = self.data.qpos[self.toy_qpos_adr : self.toy_qpos_adr + 3]  # a view: the toy's position now
        target = np.asarray(targets[0], float)
        drive = np.clip(targets, self.arm_range[:, 0], self.arm_range[:, 1])  # what set_arm_target puts in ctrl, for every step
        ctrl = self.data.ctrl
        k = 0
        while True:
            yield k, target
            times[k] = self.time - t0
            positions[k] = toy
            if k >= last:
                self.at_rest = toy_at_rest(times[: k + 1], positions[: k + 1], events)
                if self.at_rest or k >= last + settle_steps:
                    return
                if k == last:
                    target = self.arm_qpos()
                    self.set_arm_target(target)  # held there
            else:
                target = np.asarray(targets[k + 1], float)
                ctrl[:] = drive[k + 1]
            self.step(substeps)
            k += 1

    def tool_toy_distance(self, distmax: float = 0.2) -> float:
        """Smallest signed distance between the tool (tip or handle) and the toy, capped at ``distmax`` (m)."""
        m, d, toy = self.model, self.data, self._toy_geom
        tip, handle = self._tool_geoms
        return min(
            mujoco.mj_geomDistance(m, d, tip, toy, distmax, None), mujoco.mj_geomDistance(m, d, handle, toy, distmax, None)
        )

    def table_area(self) -> TableArea:
        """The table top and the reachable area in world x, y: the frame of the event detectors."""
        return icub_scene_info(self.cfg).area

    def toy_in_reach(self) -> bool:
        """Whether the toy is on the table in the reachable area (retrieval success, section 4.2)."""
        return toy_in_reach(self.toy_pose().position, icub_scene_info(self.cfg))
