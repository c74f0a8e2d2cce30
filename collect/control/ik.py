"""The eight basic actions of experiment 2 as inverse-kinematics reaches (paper section 5.3).

Each action of Table 1 brings a point of the gripper to a target given relative to the object's
position ``[x, y, z]`` in the robot frame (x forward, y left, z up; see :mod:`mindseye.collect.sim.fetch_sort`):

======  ==================================  ===================================================
action  target                              meaning
======  ==================================  ===================================================
PC      (x - 0.3,  y,       z + 0.1)        prepare the gripper at the centre
PL      (x - 0.3,  y + 0.1, z + 0.1)        prepare on the left of the object
PR      (x - 0.3,  y - 0.1, z + 0.1)        prepare on the right
AC      (x - 0.15, y,       z + 0.1)        approach from the centre
AL      (x - 0.15, y + 0.1, z + 0.1)        approach from the left
AR      (x - 0.15, y - 0.1, z + 0.1)        approach from the right
ML      (x_prev,   y + 0.3, z_prev)         move the object to the left
MR      (x_prev,   y - 0.3, z_prev)         move the object to the right
======  ==================================  ===================================================

``x_prev, z_prev`` are those of the previous action's target ("ML and MR do not update the x and z
values since the two variables can be taken from the previous action").

The paper reached these targets with MoveIt; here :func:`solve_ik` does it by differential IK
(``mink``'s problem, solved for the arm's joints alone with ``daqp``), moving only the seven arm
joints, with the gripper held in one fixed orientation, and :func:`execute_action` drives the arm
there under position control so that the object is pushed by the physics. The gripper point is
the ``wrist`` site (the origin of ``wrist_roll_link``), the frame Fetch's MoveIt interface poses by
default; see :class:`ActionConfig`.

What the physics makes of the paper's offsets (gripper open, box at the placement centre): from a
prepare target (x - 0.3) the fingers are 16 cm behind the object, so ML or MR right after PC/PL/PR
sweeps past it; from an approach target (x - 0.15) the fingers reach it, so AR -> ML (AL -> MR)
pushes it 0.39 m left (right) with the leading finger, and AC -> ML/MR drags it 0.27 m between the
fingers; AL -> ML and AR -> MR move away from it. ML and MR straight after Init keep the stow
pose's x and z, which are unreachable (reached=False). Only ML and MR sweep: every other action
lifts the gripper over its start and its target (:func:`action_path`), so that no other action
moves the object (section 5.3: ML and MR "are the only actions that can lead the model to achieve
the users' goals"); straight paths swept it 7-19 cm sideways between neighbouring approach and
prepare targets (AL -> AR, PR -> AL). After ML and MR the gripper backs off out of the head
camera's view of the object (:func:`execute_action`). At AC the hand stands over the object and
hides it from the head camera whatever the gripper's pitch: that occlusion is the paper's too
(Fig. 9c; the beliefs "help the model to differentiate" such cases, section 5.2).

Beliefs (Table 2): the robot's state is its last action, with ``N/A`` after ML or MR
(:func:`mindseye.vocab.belief_after`).
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass
from types import ModuleType
from typing import TYPE_CHECKING, NamedTuple, cast

import daqp
import mink
import mujoco
import numpy as np

from mindseye.collect.sim.fetch_sort import ARM_JOINTS
from mindseye.config.collect import ActionConfig, control_substeps
from mindseye.vocab import ACTIONS, MOVE_ACTIONS, belief_after

if TYPE_CHECKING:
    from mindseye.collect.sim.fetch_sort import FetchScene, Pose

__all__ = [
    "ActionOutcome",
    "IKResult",
    "READY_POSTURE",
    "action_path",
    "action_target",
    "execute_action",
    "gripper_rotation",
    "polyline_waypoints",
    "solve_ik",
]


# The posture IK leans towards (radians, ARM_JOINTS order): the arm at AC for an object at the
# placement centre, as it unfolds from the stow pose (found once by execute_action("AC") from Init
# with no posture pull). Its family keeps the arm low and to the right of the head camera's view
# and reaches every target of the placement area; the elbow-up family would hide the table.
READY_POSTURE: tuple[float, ...] = (0.61, 1.02, -2.04, 1.68, -3.05, 1.04, -0.68)

# Table 1 offsets (dx, dy, dz) from the object position, metres.
_PREPARE_AND_APPROACH: dict[str, tuple[float, float, float]] = {
    "PC": (-0.3, 0.0, 0.1),
    "PL": (-0.3, 0.1, 0.1),
    "PR": (-0.3, -0.1, 0.1),
    "AC": (-0.15, 0.0, 0.1),
    "AL": (-0.15, 0.1, 0.1),
    "AR": (-0.15, -0.1, 0.1),
}
# Table 1 prints "y=-0.3" for both ML and MR, a typo: ML moves the object to the Left, i.e. towards +y
# in the robot frame, so its target is y + 0.3; MR's is y - 0.3.
_MOVE_DY: dict[str, float] = {"ML": 0.3, "MR": -0.3}


def action_target(action: str, object_position: np.ndarray, previous_target: np.ndarray | None = None) -> np.ndarray:
    """Gripper-point target (3,) of ``action`` for an object at ``object_position`` (3,), robot frame.

    ML and MR take x and z from ``previous_target`` (the previous action's target, or the gripper
    point's current position after Init) and need it; the other actions ignore it.
    """
    p = np.asarray(object_position, dtype=float)
    if p.shape != (3,):
        raise ValueError(f"object_position: expected shape (3,), got {p.shape}")
    if action in _PREPARE_AND_APPROACH:
        return p + np.array(_PREPARE_AND_APPROACH[action])
    if action in _MOVE_DY:
        if previous_target is None:
            raise ValueError(f"previous_target: {action} keeps x and z of the previous action and needs its target")
        prev = np.asarray(previous_target, dtype=float)
        return np.array([prev[0], p[1] + _MOVE_DY[action], prev[2]])
    raise ValueError(f"action: expected one of {', '.join(ACTIONS)}, got {action!r}")


class IKResult(NamedTuple):
    q: np.ndarray  # (7,) arm joints, ARM_JOINTS order
    reached: bool  # position and orientation within their tolerances
    position_error: float  # m, of the gripper point
    iterations: int


class ActionOutcome(NamedTuple):
    action: str
    target: np.ndarray  # (3,) gripper-point target, robot frame
    ik: IKResult  # the solve of the target (the arm's last position target)
    object_before: Pose
    object_after: Pose  # at the end of the action (after ML and MR: after the retreat)
    belief: str  # the robot's state after the action (Table 2)


def gripper_rotation(pitch_deg: float) -> np.ndarray:
    """Rotation matrix (3, 3) of the gripper frame: x forward tilted ``pitch_deg`` down, y left."""
    a = np.deg2rad(pitch_deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])  # rotation about +y by +a


class _ArmQP:
    """One differential-IK step of the arm joints alone, solved by daqp directly.

    It is the problem ``mink.solve_ik`` solves for our tasks (the frame task with unit costs, the
    posture task, ``damping`` on the diagonal, mink's configuration limit with its gain and the
    velocity limit ``step_limit``), restricted to the arm's DOFs: with every other DOF frozen by an
    equality constraint their velocities are zero, so the full problem's optimum is this one's. The
    reduction skips mink's full-size (nv) matrices and the conversions of qpsolvers, which were most
    of an action's cost; ``tests/collect/test_ik.py`` holds the two within 1e-9 rad along a path.
    """

    def __init__(self, model: mujoco.MjModel, site: int, qpos_adr: np.ndarray, dof_adr: np.ndarray, gain: float):
        self.model, self.data = model, mujoco.MjData(model)
        self.site, self.qpos_adr, self.dof_adr, self.gain = site, qpos_adr, dof_adr, gain
        joints = model.dof_jntid[dof_adr]
        limited = model.jnt_limited[joints].astype(bool)
        self.lower = np.where(limited, model.jnt_range[joints, 0], -np.inf)
        self.upper = np.where(limited, model.jnt_range[joints, 1], np.inf)
        self._jac = np.zeros((6, model.nv))
        contiguous = np.array_equal(dof_adr, np.arange(dof_adr[0], dof_adr[0] + len(dof_adr)))
        self._columns = slice(int(dof_adr[0]), int(dof_adr[-1]) + 1) if contiguous else dof_adr  # a slice is a view
        self._body = np.zeros((6, len(dof_adr)))
        self._none = np.zeros((0, len(dof_adr)))
        self._sense = np.zeros(len(dof_adr), dtype=np.intc)

    def update(self, qpos: np.ndarray) -> None:
        """Forward kinematics at ``qpos`` (nq,) (mink's ``Configuration.update``)."""
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)

    def velocity(
        self, target: np.ndarray, rest: np.ndarray, posture_cost: float, damping: float, step_limit: float
    ) -> np.ndarray | None:
        """The arm's joint step (7,) towards ``target`` (wxyz_xyz (7,)) at the current configuration,
        or None when daqp finds no solution."""
        d, site = self.data, self.site
        xmat = d.site_xmat[site]
        error, tb = _rminus_and_inverse_multiply(target, _pose(xmat, d.site_xpos[site]))  # log(T_bt), T_tb
        jac6, body = self._jac, self._body
        mujoco.mj_jacSite(self.model, d, jac6[:3], jac6[3:], site)
        arm = jac6[:, self._columns]
        r = xmat.reshape(3, 3).T
        np.matmul(r, arm[:3], out=body[:3])  # the site's Jacobian in its own frame (6, 7)
        np.matmul(r, arm[3:], out=body[3:])
        jac = -_jlog(tb) @ body
        q = d.qpos[self.qpos_adr]
        w2 = posture_cost * posture_cost
        h = jac.T @ jac
        h.flat[:: h.shape[0] + 1] += w2 + damping
        c = error @ jac + w2 * (q - rest)
        upper = np.minimum(self.gain * (self.upper - q), step_limit)
        lower = np.maximum(-self.gain * (q - self.lower), -step_limit)
        x, _, exitflag, _ = daqp.solve(h, c, self._none, upper, lower, self._sense)
        return x if exitflag > 0 else None


# SE(3) operations on wxyz_xyz arrays: mink's compiled ones where it ships them (what its own
# FrameTask uses), else its Python classes; the same numbers either way.
_lie: ModuleType | None
try:
    from mink.lie import _lie_ops_c as _lie
except ImportError:  # pragma: no cover - an older or pure-Python mink
    _lie = None


def _pose(xmat: np.ndarray, xpos: np.ndarray) -> np.ndarray:
    if _lie is not None:
        return _lie.xmat_xpos_to_wxyz_xyz(xmat, xpos)
    return mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(xmat.reshape(3, 3)), xpos).wxyz_xyz


def _rminus_and_inverse_multiply(target: np.ndarray, frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if _lie is not None:
        return _lie.se3_rminus(target, frame), _lie.se3_inverse_multiply(target, frame)
    t, f = mink.SE3(wxyz_xyz=target), mink.SE3(wxyz_xyz=frame)
    return t.minus(f), (t.inverse() @ f).wxyz_xyz


def _jlog(pose: np.ndarray) -> np.ndarray:
    return _lie.se3_jlog(pose) if _lie is not None else mink.SE3(wxyz_xyz=pose).jlog()


@dataclass
class _Solver:
    """The objects reused across the solves of one model (building them allocates)."""

    configuration: mink.Configuration
    frame: mink.FrameTask
    posture: mink.PostureTask
    limits: list[mink.Limit]
    freeze: mink.DofFreezingTask
    arm: _ArmQP
    site: int
    qpos_adr: np.ndarray  # (7,) arm entries of qpos
    dof_adr: np.ndarray  # (7,) arm entries of qvel
    limited_qpos_adr: np.ndarray  # (k,) qpos entries of the limited hinge and slide joints
    limited_range: np.ndarray  # (k, 2) their ranges
    rest: np.ndarray | None = None  # (7,) the posture task's target for the arm's joints


# Per model (weakly held, so a dropped scene frees its solvers): (site, joints, step limit) -> solver.
_SOLVERS: weakref.WeakKeyDictionary[mujoco.MjModel, dict[tuple, _Solver]] = weakref.WeakKeyDictionary()


def _solver(model: mujoco.MjModel, site: str, joints: tuple[str, ...], step_limit: float) -> _Solver:
    per_model = _SOLVERS.setdefault(model, {})
    key = (site, joints, step_limit)
    if key not in per_model:
        dofs = np.array([int(model.joint(j).dofadr[0]) for j in joints])
        qpos_adr = np.array([int(model.joint(j).qposadr[0]) for j in joints])
        others = sorted(set(range(model.nv)) - set(dofs.tolist()))
        scalar = (model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE) | (model.jnt_type == mujoco.mjtJoint.mjJNT_SLIDE)
        limited = np.flatnonzero(scalar & model.jnt_limited.astype(bool))
        configuration_limit = mink.ConfigurationLimit(model)
        per_model[key] = _Solver(
            configuration=mink.Configuration(model),
            frame=mink.FrameTask(site, "site", position_cost=1.0, orientation_cost=1.0),
            posture=mink.PostureTask(model, cost=0.0),
            limits=[configuration_limit, mink.VelocityLimit(model, dict.fromkeys(joints, step_limit))],
            # Every other DOF (the fingers, the object's free joint) is held exactly by an equality
            # constraint, so the QP moves the arm joints only.
            freeze=mink.DofFreezingTask(model, dof_indices=others),
            arm=_ArmQP(model, model.site(site).id, qpos_adr, dofs, configuration_limit.gain),
            site=model.site(site).id,
            qpos_adr=qpos_adr,
            dof_adr=dofs,
            limited_qpos_adr=model.jnt_qposadr[limited],
            limited_range=model.jnt_range[limited],
        )
    return per_model[key]


def _prepare(
    model: mujoco.MjModel, qpos: np.ndarray, cfg: ActionConfig, joints: tuple[str, ...], posture: tuple[float, ...]
) -> _Solver:
    s = _solver(model, cfg.point, tuple(joints), cfg.step_limit)
    rest = np.asarray(qpos, dtype=float).copy()
    rest[s.qpos_adr] = posture
    s.rest = rest[s.qpos_adr].copy()
    if cfg.solver == "mink":
        s.posture.set_target(rest)
        cost = np.zeros(model.nv)
        cost[s.dof_adr] = cfg.posture_cost
        s.posture.set_cost(cost)
    return s


def _iterate(
    s: _Solver, qpos: np.ndarray, position: np.ndarray, rotation: np.ndarray, cfg: ActionConfig, max_iterations: int
) -> IKResult:
    """Differential IK from ``qpos`` (nq,) towards the site pose (position (3,), rotation (3, 3))."""
    goal = _pose(np.ascontiguousarray(rotation).reshape(9), np.asarray(position, dtype=float))  # wxyz_xyz (7,)
    q = np.asarray(qpos, dtype=float).copy()
    # A simulated joint can sit a hair outside its range (soft limits); mink's limit would then ask
    # it to move back while the freeze holds it, an infeasible QP. Start inside the ranges.
    q[s.limited_qpos_adr] = np.clip(q[s.limited_qpos_adr], s.limited_range[:, 0], s.limited_range[:, 1])
    use_mink = cfg.solver == "mink"
    if use_mink:
        s.frame.set_target(mink.SE3(wxyz_xyz=goal))
        conf = s.configuration
        conf.update(q)
        data = conf.data
    else:
        s.arm.update(q)
        data = s.arm.data
    tol_rot = np.deg2rad(cfg.orientation_tolerance)

    flat = rotation.reshape(9)

    def errors() -> tuple[float, float]:
        """Distance (m) and angle (rad) from the site's pose to the target (trace(R^T M) = sum(R * M))."""
        dp = data.site_xpos[s.site] - position
        cos = (float(flat @ data.site_xmat[s.site]) - 1.0) / 2.0
        return math.sqrt(float(dp @ dp)), math.acos(min(1.0, max(-1.0, cos)))

    pos_err, rot_err = errors()
    it = 0
    # Converge well inside the tolerances (a tenth), so the executed pose keeps a margin.
    while it < max_iterations and not (pos_err <= cfg.position_tolerance / 10 and rot_err <= tol_rot / 10):
        if use_mink:
            try:
                tasks, frozen = [s.frame, s.posture], [s.freeze]
                v = mink.solve_ik(conf, tasks, dt=1.0, solver="daqp", damping=cfg.damping, limits=s.limits, constraints=frozen)
            except mink.NoSolutionFound:
                break
            conf.integrate_inplace(v, 1.0)
        else:
            # _prepare set the rest posture
            step = s.arm.velocity(goal, cast(np.ndarray, s.rest), cfg.posture_cost, cfg.damping, cfg.step_limit)
            if step is None:
                break
            q[s.qpos_adr] += step  # q is the configuration the solver's data holds
            s.arm.update(q)
        it += 1
        new_pos, new_rot = errors()
        stalled = abs(new_pos - pos_err) < 1e-6 and abs(new_rot - rot_err) < 1e-6
        pos_err, rot_err = new_pos, new_rot
        if stalled:  # at the closest pose the limits allow
            break
    reached = pos_err <= cfg.position_tolerance and rot_err <= tol_rot
    return IKResult(q=data.qpos[s.qpos_adr].copy(), reached=bool(reached), position_error=pos_err, iterations=it)


def solve_ik(
    model: mujoco.MjModel,
    qpos: np.ndarray,
    target: np.ndarray,
    cfg: ActionConfig = ActionConfig(),
    joints: tuple[str, ...] = ARM_JOINTS,
    posture: tuple[float, ...] = READY_POSTURE,
) -> IKResult:
    """Arm joints that put the ``cfg.point`` site at ``target`` (3,) with the fixed gripper rotation.

    Differential IK (the QP of ``mink.solve_ik``, solved by daqp; :class:`_ArmQP`) iterated from the
    full configuration ``qpos`` (nq,), of which only the ``joints`` entries change (the other DOFs
    are frozen); a light posture task pulls the redundant DOF towards ``posture``. If the iterations
    stall short of the target (a local minimum at a joint limit) they are restarted once from
    ``posture``. An unreachable target gives ``reached=False`` and the closest joints found; it
    never raises.
    """
    s = _prepare(model, qpos, cfg, joints, posture)
    goal, rotation = np.asarray(target, dtype=float), gripper_rotation(cfg.pitch)
    result = _iterate(s, qpos, goal, rotation, cfg, cfg.max_iterations)
    if not result.reached:
        rest = np.asarray(qpos, dtype=float).copy()
        rest[s.qpos_adr] = posture
        retry = _iterate(s, rest, goal, rotation, cfg, cfg.max_iterations)
        if retry.reached or retry.position_error < result.position_error:
            result = retry._replace(iterations=result.iterations + retry.iterations)
        else:
            result = result._replace(iterations=result.iterations + retry.iterations)
    return result


def _min_jerk(s: float) -> float:
    """Minimum-jerk time profile on [0, 1]: zero velocity and acceleration at both ends."""
    return s**3 * (10 - 15 * s + 6 * s**2)


def _min_jerk_rate(s: float) -> float:
    """Derivative of :func:`_min_jerk` with respect to s."""
    return 30 * s**2 * (1 - s) ** 2


def polyline_waypoints(points: np.ndarray, n: int) -> np.ndarray:
    """``n`` positions (n, 3) along the polyline through ``points`` (k, 3), the last at its end.

    They are spaced by a minimum-jerk profile of the arc length, so the motion starts and ends at
    rest and does not stop at the corners.
    """
    pts = np.asarray(points, dtype=float)
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)  # (k-1,)
    cum = np.concatenate([[0.0], np.cumsum(seg)])  # (k,) arc length at each point
    if cum[-1] == 0.0:
        return np.repeat(pts[-1:], n, axis=0)
    arc = np.array([_min_jerk(i / n) for i in range(1, n + 1)]) * cum[-1]  # (n,)
    return np.stack([np.interp(arc, cum, pts[:, k]) for k in range(3)], axis=1)


def action_path(
    action: str, start: np.ndarray, target: np.ndarray, from_init: bool, cfg: ActionConfig = ActionConfig()
) -> np.ndarray:
    """Corner points (k, 3) of the gripper point's Cartesian path from ``start`` (3,) to ``target`` (3,).

    * ML and MR (not out of Init) sweep straight to their target at the height they start from: the
      sweep is what moves the object (section 5.3: "the only actions that can lead the model to
      achieve the users' goals");
    * every other action rises ``cfg.clearance`` above the higher of its start and target, travels
      there and comes straight down onto its target: the fingers, about 1 cm above the table at the
      approach targets, would otherwise sweep through an object 4.5 cm high on the way between two
      of them (AL -> AR, PR -> AL);
    * out of Init (and for ML and MR straight out of Init) the path goes through a point
      ``cfg.clearance`` above the target: the straight line from the stow pose would drag the
      fingertips over the table's edge.
    """
    start, target = np.asarray(start, dtype=float), np.asarray(target, dtype=float)
    up = np.array([0.0, 0.0, cfg.clearance])
    if from_init:
        points = [start, target + up, target]
    elif action in MOVE_ACTIONS:
        points = [start, target]
    else:
        top = max(start[2], target[2]) + cfg.clearance
        points = [start, np.array([start[0], start[1], top]), np.array([target[0], target[1], top]), target]
    kept = [points[0]] + [b for a, b in zip(points, points[1:]) if np.linalg.norm(b - a) > 1e-9]
    return np.array(kept)


def execute_action(
    scene: FetchScene,
    action: str,
    previous_target: np.ndarray | None = None,
    cfg: ActionConfig = ActionConfig(),
    motor_noise: np.ndarray | None = None,
) -> ActionOutcome:
    """Perform ``action`` in the physics; the object moves only if the gripper pushes it.

    ``previous_target`` is the previous action's target (ML and MR keep its x and z); ``None`` means
    the robot is in Init, and then ML and MR use the gripper point's current (stow) position.
    ``motor_noise`` (3,) is added to the target the arm is sent to (the robot's execution error,
    section 5.4); the returned ``target`` is Table 1's, the one the next ML or MR takes x and z from.
    The arm's position targets are streamed every ``cfg.control_dt`` over ``cfg.duration``, then
    the IK solution of the target is held for ``cfg.settle``:

    * ``path="cartesian"`` (default): the gripper point follows the polyline of :func:`action_path`,
      timed by a minimum-jerk profile of its length, while the gripper turns to its fixed rotation in
      the first ``cfg.turn`` of the time; each waypoint is solved by IK from the previous one. A
      sideways move then sweeps at constant height, as "move the object left" means;
    * ``path="joint"``: the joints go straight (minimum-jerk) from the current ones to the IK
      solution and the gripper strays from the straight line: 4 cm forward during AR -> ML, and out
      of Init its fingers hit the object on the way to AC or AR (8-10 cm push).

    After ML and MR the gripper then retreats ``cfg.retreat`` straight back (-x) over
    ``cfg.retreat_duration`` and holds there for ``cfg.settle``: at the end of a push the hand stands
    between the head camera and the object (the occlusion during the action, Fig. 9c), and the image
    after the action must show where the object went. The retreat is 15 cm back from wherever the
    hand ended (after an approach A* that is the prepare distance of Table 1, x - 0.3 from where it
    pushed, where PC, PL and PR leave the object in view; after P* > M* it is x - 0.45); its IK
    result is not checked (an unreachable retreat, as after a move straight out of Init, leaves the
    hand at the closest joints). The next action starts from there, and a following ML or MR still
    takes x and z from this move's target, so it sweeps forward and sideways from the retreat.

    If IK does not reach the target, the arm still goes to the closest joints found.
    """
    before = scene.object_pose()
    start = scene.site_pose(cfg.point)
    from_init = previous_target is None
    target = action_target(action, before.position, start.position if from_init else previous_target)
    sent = target if motor_noise is None else target + np.asarray(motor_noise, dtype=float)
    scene.set_gripper(cfg.gripper_opening)
    qpos = scene.data.qpos.copy()
    q_start = scene.data.ctrl[scene.arm_actuators].copy()  # the arm's current position targets
    qpos[scene.arm_qpos_adr] = q_start
    n = control_substeps(cfg.duration, cfg.control_dt)  # control periods of the move
    steps = control_substeps(cfg.control_dt, scene.model.opt.timestep)  # physics steps of one
    settle = max(0, round(cfg.settle / scene.model.opt.timestep))

    if cfg.path == "joint":
        ik = solve_ik(scene.model, qpos, sent, cfg)
        for i in range(1, n + 1):
            speed = _min_jerk_rate(i / n) / cfg.duration  # d(blend)/dt, 1/s
            scene.set_arm_target(q_start + _min_jerk(i / n) * (ik.q - q_start), speed * (ik.q - q_start))
            scene.step(steps)
        qpos[scene.arm_qpos_adr] = ik.q
    else:
        qpos = _follow(scene, qpos, action_path(action, start.position, sent, from_init, cfg), n, steps, cfg)
        ik = solve_ik(scene.model, qpos, sent, cfg)  # polish the last waypoint into a full solve
        scene.set_arm_target(ik.q)
        qpos[scene.arm_qpos_adr] = ik.q
    scene.step(settle)
    after = scene.object_pose()
    if action in MOVE_ACTIONS and cfg.retreat > 0:
        here = scene.site_pose(cfg.point).position
        back = here - np.array([cfg.retreat, 0.0, 0.0])
        m = control_substeps(cfg.retreat_duration, cfg.control_dt)
        qpos = _follow(scene, qpos, np.array([here, back]), m, steps, cfg)
        scene.set_arm_target(solve_ik(scene.model, qpos, back, cfg).q)
        scene.step(settle)
        after = scene.object_pose()
    return ActionOutcome(action, target, ik, before, after, belief_after(action))


def _follow(scene: FetchScene, qpos: np.ndarray, points: np.ndarray, n: int, steps: int, cfg: ActionConfig) -> np.ndarray:
    """Stream the arm along the polyline ``points`` (k, 3) in ``n`` control periods of ``steps``
    physics steps, turning the gripper to its fixed rotation in the first ``cfg.turn`` of them.
    Returns ``qpos`` (nq,) with the last waypoint's arm joints."""
    qpos = qpos.copy()
    s = _prepare(scene.model, qpos, cfg, ARM_JOINTS, READY_POSTURE)
    turned = np.array([_min_jerk(min(1.0, i / (n * cfg.turn))) for i in range(1, n + 1)])
    rotations = _slerp(_site_rotation(s, qpos), gripper_rotation(cfg.pitch), turned)
    q_prev = qpos[scene.arm_qpos_adr].copy()
    for waypoint, rotation in zip(polyline_waypoints(points, n), rotations):
        step = _iterate(s, qpos, waypoint, rotation, cfg, cfg.waypoint_iterations)
        qpos[scene.arm_qpos_adr] = step.q
        scene.set_arm_target(step.q, (step.q - q_prev) / cfg.control_dt)
        q_prev = step.q
        scene.step(steps)
    return qpos


def _site_rotation(s: _Solver, qpos: np.ndarray) -> np.ndarray:
    """Rotation (3, 3) of the solver's site at ``qpos`` (forward kinematics on the solver's data)."""
    s.configuration.update(np.asarray(qpos, dtype=float).copy())
    return s.configuration.data.site_xmat[s.site].reshape(3, 3).copy()


def _slerp(r0: np.ndarray, r1: np.ndarray, fractions: np.ndarray) -> np.ndarray:
    """Rotations (n, 3, 3) from ``r0`` (3, 3) towards ``r1`` by each of ``fractions`` (n,) of the
    angle between them, about their fixed relative axis: ``r0 exp(f log(r0^T r1))`` (Rodrigues)."""
    rel = r0.T @ r1
    angle = math.acos(min(1.0, max(-1.0, (np.trace(rel) - 1.0) / 2.0)))
    if angle < 1e-12:
        return np.repeat(r0[None], len(fractions), axis=0)
    if angle > math.pi - 1e-6:  # the axis is ill-conditioned near a half turn: mink's quaternion slerp
        start, end = mink.SO3.from_matrix(r0), mink.SO3.from_matrix(r1)
        return np.stack([start.interpolate(end, float(f)).as_matrix() for f in fractions])
    axis = np.array([rel[2, 1] - rel[1, 2], rel[0, 2] - rel[2, 0], rel[1, 0] - rel[0, 1]])
    axis = axis / np.linalg.norm(axis)
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    a = np.asarray(fractions, dtype=float)[:, None, None] * angle
    steps = np.eye(3) + np.sin(a) * k + (1.0 - np.cos(a)) * (k @ k)
    return r0 @ steps
