"""The eight actions of Table 1: targets, IK checked by forward kinematics, and their physical effect."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from mindseye.collect.control.ik import (
    READY_POSTURE,
    action_path,
    action_target,
    execute_action,
    gripper_rotation,
    polyline_waypoints,
    solve_ik,
)
from mindseye.collect.sim.fetch_sort import ARM_JOINTS, FetchScene, build_fetch_spec
from mindseye.config.collect import ActionConfig, FetchSceneConfig
from mindseye.config.params import from_mapping
from mindseye.errors import ConfigError
from mindseye.vocab import ACTIONS, BELIEFS, belief_after

pytestmark = pytest.mark.slow

CFG = ActionConfig()


@pytest.fixture(scope="module")
def scene():
    """The real Fetch scene; IK and physics do not need images, so they are tiny."""
    s = FetchScene(FetchSceneConfig(image_width=16, image_height=16))
    yield s
    s.close()


def _placements(scene) -> list[tuple[float, float]]:
    """The placement centre (the paper's training position) and the four corners of the area."""
    (cx, cy), (hx, hy) = scene.cfg.placement_center, scene.cfg.placement_half_extents
    return [(cx, cy)] + [(cx + sx * hx, cy + sy * hy) for sx in (-1, 1) for sy in (-1, 1)]


def _site_pose(model: mujoco.MjModel, qpos: np.ndarray, site: str) -> tuple[np.ndarray, np.ndarray]:
    """Forward kinematics (mj_kinematics) of ``site`` at ``qpos``: position (3,), rotation (3, 3)."""
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    sid = model.site(site).id
    return data.site_xpos[sid].copy(), data.site_xmat[sid].reshape(3, 3).copy()


def _check_by_fk(scene, qpos: np.ndarray, q: np.ndarray, target: np.ndarray) -> None:
    full = qpos.copy()
    full[scene.arm_qpos_adr] = q
    pos, rot = _site_pose(scene.model, full, CFG.point)
    assert np.linalg.norm(pos - target) <= CFG.position_tolerance
    angle = np.arccos(np.clip((np.trace(gripper_rotation(CFG.pitch).T @ rot) - 1) / 2, -1, 1))
    assert np.rad2deg(angle) <= CFG.orientation_tolerance


# -- Table 1 and Table 2 ---------------------------------------------------------------------


def test_targets_follow_table_1():
    obj = np.array([0.8, 0.05, 0.4225])
    expected = {
        "PC": [0.5, 0.05, 0.5225],
        "PL": [0.5, 0.15, 0.5225],
        "PR": [0.5, -0.05, 0.5225],
        "AC": [0.65, 0.05, 0.5225],
        "AL": [0.65, 0.15, 0.5225],
        "AR": [0.65, -0.05, 0.5225],
    }
    for action, target in expected.items():
        np.testing.assert_allclose(action_target(action, obj), target, atol=1e-12)
    previous = np.array([0.61, -0.2, 0.53])
    # ML and MR keep x and z of the previous target; ML goes left (+y), MR right (Table 1's "y=-0.3"
    # for both is a typo).
    np.testing.assert_allclose(action_target("ML", obj, previous), [0.61, 0.35, 0.53], atol=1e-12)
    np.testing.assert_allclose(action_target("MR", obj, previous), [0.61, -0.25, 0.53], atol=1e-12)


def test_bad_action_arguments_raise():
    obj = np.zeros(3)
    with pytest.raises(ValueError, match=r"^previous_target: ML keeps x and z of the previous action and needs its target$"):
        action_target("ML", obj)
    with pytest.raises(ValueError, match=r"^action: expected one of PC, PL, PR, AC, AL, AR, ML, MR, got 'XX'$"):
        action_target("XX", obj)
    with pytest.raises(ValueError, match=r"^object_position: expected shape \(3,\), got \(2,\)$"):
        action_target("PC", obj[:2])


def test_beliefs_are_the_last_action_of_table_2():
    assert BELIEFS == ("Init", "PC", "PL", "PR", "AC", "AL", "AR", "N/A")
    assert [belief_after(a) for a in ACTIONS] == ["PC", "PL", "PR", "AC", "AL", "AR", "N/A", "N/A"]
    with pytest.raises(ValueError, match=r"^action: expected one of PC, PL, PR, AC, AL, AR, ML, MR, got 'Init'$"):
        belief_after("Init")


def test_action_config_is_checked():
    with pytest.raises(ConfigError, match=r"^ik\.control_dt: 3\.0 is longer than the duration 2\.0$"):
        from_mapping(ActionConfig, {"control_dt": 3.0}, prefix="ik")
    with pytest.raises(ConfigError, match=r"^ik\.path: expected one of 'cartesian', 'joint', got 'straight'$"):
        from_mapping(ActionConfig, {"path": "straight"}, prefix="ik")


# -- inverse kinematics ----------------------------------------------------------------------


@pytest.mark.parametrize("corner", range(5), ids=["centre", "near-right", "near-left", "far-right", "far-left"])
def test_every_action_is_reached_from_init(scene, corner):
    xy = _placements(scene)[corner]
    scene.reset("red", xy)
    init, obj = scene.data.qpos.copy(), scene.object_pose().position
    for action in ACTIONS[:6]:
        target = action_target(action, obj)
        result = solve_ik(scene.model, init, target)
        assert result.reached, (action, result)
        _check_by_fk(scene, init, result.q, target)
        # ML and MR take x and z from the action before: solve them from where it left the arm.
        after = init.copy()
        after[scene.arm_qpos_adr] = result.q
        for move in ("ML", "MR"):
            move_target = action_target(move, obj, target)
            moved = solve_ik(scene.model, after, move_target)
            assert moved.reached, (action, move, moved)
            _check_by_fk(scene, after, moved.q, move_target)


def test_move_straight_after_init_is_unreachable(scene):
    """After Init, ML keeps the stow pose's x and z: 5 cm in front of the base, inside the robot."""
    scene.reset("red")
    stow = scene.site_pose(CFG.point).position
    np.testing.assert_allclose(stow, [0.055, -0.140, 0.571], atol=1e-3)
    for move in ("ML", "MR"):
        result = solve_ik(scene.model, scene.data.qpos, action_target(move, scene.object_pose().position, stow))
        assert not result.reached and result.position_error > CFG.position_tolerance


def test_unreachable_target_fails_cleanly(scene):
    scene.reset("red")
    target = np.array([2.0, 0.0, 2.0])
    result = solve_ik(scene.model, scene.data.qpos, target)
    assert not result.reached
    assert 1 <= result.iterations <= 2 * CFG.max_iterations
    pos, _ = _site_pose(scene.model, _with_arm(scene, result.q), CFG.point)
    assert result.position_error == pytest.approx(np.linalg.norm(pos - target))
    assert result.position_error > 1.0  # the arm stretches towards it and stops at about 1.1 m from the shoulder
    lo, hi = scene.arm_range[:, 0], scene.arm_range[:, 1]
    assert ((result.q >= lo) & (result.q <= hi)).all()


def _with_arm(scene, q: np.ndarray) -> np.ndarray:
    qpos = scene.data.qpos.copy()
    qpos[scene.arm_qpos_adr] = q
    return qpos


def _fetch_with_a_torso_joint() -> tuple[mujoco.MjModel, np.ndarray]:
    """The Fetch with its torso lift put back as a slide joint (at its lower limit), the arm at READY_POSTURE."""
    spec = build_fetch_spec(FetchSceneConfig())
    spec.body("robot0:torso_lift_link").add_joint(
        name="torso", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1], range=[0.0, 0.4], limited=mujoco.mjtLimited.mjLIMITED_TRUE
    )
    spec.fuse_static()
    model = spec.compile()
    qpos = model.qpos0.copy()
    qpos[[model.joint(j).qposadr[0] for j in ARM_JOINTS]] = READY_POSTURE
    return model, qpos


def test_ik_moves_only_the_arm_joints():
    """With a torso joint put back, a target above the arm's reach is out of reach: the torso is frozen."""
    model, qpos = _fetch_with_a_torso_joint()
    arm = [model.joint(j).qposadr[0] for j in ARM_JOINTS]
    qpos[[model.joint(j).qposadr[0] for j in ("robot0:r_gripper_finger_joint", "robot0:l_gripper_finger_joint")]] = 0.05
    target = np.array([0.6, 0.0, 1.45])  # 0.8 m from the shoulder, the arm reaches 0.67 m; with the torso up it is in reach

    frozen = solve_ik(model, qpos, target)
    assert not frozen.reached
    after = qpos.copy()
    after[arm] = frozen.q
    pos, _ = _site_pose(model, after, CFG.point)
    # The reported error is that of the returned arm joints with every other DOF as given: nothing else moved.
    assert frozen.position_error == pytest.approx(np.linalg.norm(pos - target), abs=1e-12)

    free = solve_ik(model, qpos, target, joints=(*ARM_JOINTS, "torso"), posture=(*READY_POSTURE, 0.0))
    assert free.reached and free.q[-1] > 0.1  # only by lifting the torso


def test_ik_from_a_neighbouring_solution_is_fast_and_continuous(scene):
    """Re-solving from the previous action's joints converges in a few iterations to nearby joints."""
    scene.reset("red")
    obj = scene.object_pose().position
    ar = solve_ik(scene.model, scene.data.qpos, action_target("AR", obj))
    again = solve_ik(scene.model, _with_arm(scene, ar.q), action_target("AR", obj))
    assert again.reached and again.iterations <= 5
    assert np.abs(again.q - ar.q).max() < 0.01


# -- execution in the physics ----------------------------------------------------------------


def test_polyline_waypoints_start_at_rest_pass_the_corner_and_end_at_the_goal():
    points = np.array([[0.0, 0.0, 0.0], [0.3, 0.0, 0.0], [0.3, 0.0, -0.1]])
    w = polyline_waypoints(points, 100)
    assert w.shape == (100, 3)
    np.testing.assert_allclose(w[-1], points[-1])
    assert np.linalg.norm(w[0]) < 1e-4  # minimum jerk: the first step is tiny
    on_first = np.isclose(w[:, 2], 0.0) & (w[:, 0] <= 0.3 + 1e-12)
    on_second = np.isclose(w[:, 0], 0.3) & (w[:, 2] <= 1e-12)
    assert (on_first | on_second).all() and on_second.sum() > 5  # on the polyline, round the corner
    assert (np.diff(w[:, 0]) >= -1e-12).all() and (np.diff(w[:, 2]) <= 1e-12).all()  # never back
    np.testing.assert_allclose(polyline_waypoints(points[:1], 3), np.repeat(points[:1], 3, axis=0))


def _run(scene, actions, xy=None, cfg=CFG):
    scene.reset("red", xy)
    start = scene.object_pose().position
    previous, outcomes = None, []
    for action in actions:
        outcome = execute_action(scene, action, previous, cfg)
        previous = outcome.target
        outcomes.append(outcome)
    return start, outcomes


@pytest.mark.parametrize("action", ACTIONS[:6])
def test_each_action_puts_the_arm_at_its_target_without_touching_the_object(scene, action):
    start, (outcome,) = _run(scene, [action])
    assert outcome.ik.reached and outcome.belief == action
    assert np.linalg.norm(scene.site_pose(CFG.point).position - outcome.target) < 0.003  # the physical arm is there
    assert np.linalg.norm(outcome.object_after.position - start) < 0.003
    np.testing.assert_array_equal(outcome.object_before.position, start)


@pytest.mark.parametrize(
    ("actions", "direction"),
    [(["PR", "AR", "ML"], 1), (["PL", "AL", "MR"], -1), (["PC", "AC", "ML"], 1), (["PC", "AC", "MR"], -1)],
)
def test_approach_then_move_pushes_the_object_sideways(scene, actions, direction):
    start, outcomes = _run(scene, actions)
    assert all(o.ik.reached for o in outcomes)
    assert outcomes[-1].belief == "N/A"
    dx, dy, dz = scene.object_pose().position - start
    # From the side (AR, AL) the leading finger sweeps the box to 0.3 m + finger offset + half box;
    # from the centre (AC) the box sits between the open fingers and is dragged by the trailing one.
    expected = 0.388 if actions[0] != "PC" else 0.271
    assert direction * dy == pytest.approx(expected, abs=0.02)
    assert abs(dx) < 0.03 and abs(dz) < 1e-3
    assert scene.object_on_table()


def test_pushes_work_at_the_random_test_positions(scene):
    """The paper trains at the centre and tests at random positions; the push works there too."""
    rng = np.random.default_rng(3)
    for _ in range(2):
        xy = scene.sample_position(rng)
        start, _ = _run(scene, ["PR", "AR", "ML"], xy)
        assert scene.object_pose().position[1] - start[1] > 0.35
        start, _ = _run(scene, ["PL", "AL", "MR"], xy)
        assert scene.object_pose().position[1] - start[1] < -0.35


@pytest.mark.parametrize("actions", [["PR", "ML"], ["PL", "MR"], ["AL", "ML"], ["AR", "MR"]])
def test_moves_that_miss_the_object_leave_it(scene, actions):
    """At x - 0.3 the fingers pass 16 cm behind the object; from the far side a move sweeps away from it."""
    start, outcomes = _run(scene, actions)
    assert all(o.ik.reached for o in outcomes)
    assert np.linalg.norm(scene.object_pose().position - start) < 0.01


def test_joint_path_reaches_the_ik_solution(scene):
    start, (outcome,) = _run(scene, ["PC"], cfg=ActionConfig(path="joint"))
    assert outcome.ik.reached
    np.testing.assert_allclose(scene.arm_qpos(), outcome.ik.q, atol=2e-3)
    assert np.linalg.norm(scene.object_pose().position - start) < 0.003


def test_move_after_init_goes_as_close_as_it_can_and_stays_stable(scene):
    start, (outcome,) = _run(scene, ["ML"])
    assert not outcome.ik.reached and outcome.belief == "N/A"
    assert np.isfinite(scene.data.qpos).all()
    assert np.linalg.norm(scene.object_pose().position - start) < 0.003


def test_execution_is_deterministic(scene):
    _, first = _run(scene, ["PR", "AR", "ML"], (0.77, 0.03))
    _, second = _run(scene, ["PR", "AR", "ML"], (0.77, 0.03))
    np.testing.assert_array_equal(first[-1].object_after.position, second[-1].object_after.position)
    np.testing.assert_array_equal(first[-1].ik.q, second[-1].ik.q)


def test_long_random_action_sequences_stay_finite(scene):
    rng = np.random.default_rng(0)
    for _ in range(3):
        scene.reset("blue", scene.sample_position(rng))
        previous = None
        for action in rng.choice(ACTIONS, size=6):
            previous = execute_action(scene, str(action), previous).target
            assert np.isfinite(scene.data.qpos).all()
        lo, hi = scene.arm_range[:, 0] - 0.05, scene.arm_range[:, 1] + 0.05
        assert ((scene.arm_qpos() >= lo) & (scene.arm_qpos() <= hi)).all()


# -- paths that keep clear of the object, and an after-image that shows it -------------------


def test_non_move_paths_rise_over_start_and_target_and_moves_sweep_straight():
    start, target = np.array([0.65, -0.1, 0.52]), np.array([0.65, 0.1, 0.53])
    up = CFG.clearance + 0.53  # above the higher of the two
    np.testing.assert_allclose(
        action_path("AL", start, target, False), [start, [0.65, -0.1, up], [0.65, 0.1, up], target], atol=1e-12
    )
    np.testing.assert_allclose(action_path("ML", start, target, False), [start, target])
    # Out of Init every action goes through a point above its target; repeated corners are dropped.
    np.testing.assert_allclose(action_path("ML", start, target, True), [start, target + [0, 0, CFG.clearance], target])
    np.testing.assert_allclose(action_path("PC", start, start, False), [start, start + [0, 0, CFG.clearance], start])


# The pairs whose straight path swept the object before the paths were raised (8-19 cm sideways).
SWEPT = [["AL", "AR"], ["AR", "AL"], ["AC", "AL"], ["AC", "AR"], ["AL", "PR"], ["AR", "PL"], ["PR", "AL"], ["PL", "AR"]]


@pytest.mark.parametrize("actions", SWEPT, ids=[">".join(a) for a in SWEPT])
def test_a_non_move_action_next_to_the_object_leaves_it_in_place(scene, actions):
    start, outcomes = _run(scene, actions)
    assert all(o.ik.reached for o in outcomes)
    assert np.linalg.norm(scene.object_pose().position - start) < 0.005
    assert np.linalg.norm(scene.site_pose(CFG.point).position - outcomes[-1].target) < 0.003  # and it got there


def test_motor_noise_shifts_where_the_arm_goes_not_the_target_of_table_1(scene):
    scene.reset("red")
    noise = np.array([0.004, -0.003, 0.002])
    outcome = execute_action(scene, "PC", None, CFG, noise)
    np.testing.assert_allclose(outcome.target, action_target("PC", outcome.object_before.position))
    assert np.linalg.norm(scene.site_pose(CFG.point).position - (outcome.target + noise)) < 0.003


@pytest.fixture(scope="module")
def seen_scene():
    """The Fetch scene at 160x120 pixels: enough to place the object from the image."""
    s = FetchScene(FetchSceneConfig(image_width=160, image_height=120))
    yield s
    s.close()


@pytest.mark.parametrize("actions", [["AR", "ML"], ["AC", "ML"], ["AL", "MR"]])
def test_the_image_after_a_move_shows_the_object(seen_scene, actions):
    """At the end of the push the hand is in front of the object; the retreat clears the view."""
    from mindseye.config.collect import PCMapConfig, SortingConfig
    from mindseye.perception.fetch_object import locate_object, object_shape

    s, so = seen_scene, SortingConfig()

    def seen_after(cfg: ActionConfig) -> tuple[np.ndarray, object]:
        _, outcomes = _run(s, actions, cfg=cfg)
        assert abs(outcomes[-1].object_after.position[1] - outcomes[0].object_before.position[1]) > 0.2  # it was pushed
        found = locate_object(s.render(), s.camera_model(), object_shape(s.cfg), PCMapConfig(), so.min_object_pixels, 0.8)
        return s.object_pose().position, found

    where, found = seen_after(CFG)
    assert found is not None and np.linalg.norm(found.xy - where[:2]) < so.locate_tolerance
    assert found.visible > 0.8
    _, hidden = seen_after(ActionConfig(retreat=0.0))  # without the retreat the hand covers it
    assert hidden is None or hidden.visible < 0.3


@pytest.mark.parametrize(("actions", "direction"), [(["AR", "ML", "ML"], 1), (["AL", "MR", "MR"], -1)])
def test_a_move_after_a_move_starts_from_the_retreat_and_leaves_the_object(scene, actions, direction):
    """After ML/MR the hand backs off 15 cm; the next move sweeps forward and sideways from there to
    x and z of the previous target, past the object the first move left beyond that target."""
    start, outcomes = _run(scene, actions)
    first = outcomes[1].object_after.position - start
    assert direction * first[1] == pytest.approx(0.388, abs=0.02)
    np.testing.assert_allclose(outcomes[2].object_after.position, outcomes[1].object_after.position, atol=0.01)
    assert scene.object_on_table()


# -- the arm's QP against mink's -------------------------------------------------------------
MINK = ActionConfig(solver="mink")


@pytest.mark.parametrize("action", ACTIONS)
def test_the_arm_qp_solves_minks_problem(scene, action):
    """Our QP of the arm's joints alone is mink.solve_ik's problem with the other DOFs frozen: from
    Init and from a neighbouring solution, the same joints (1e-9 rad) after the same iterations."""
    scene.reset("red")
    obj = scene.object_pose().position
    previous = action_target("AR", obj)
    target = action_target(action, obj, previous)
    iterations = 0
    for qpos in (scene.data.qpos.copy(), _with_arm(scene, solve_ik(scene.model, scene.data.qpos, previous, MINK).q)):
        ours, theirs = solve_ik(scene.model, qpos, target, CFG), solve_ik(scene.model, qpos, target, MINK)
        assert ours.iterations == theirs.iterations
        iterations += ours.iterations
        assert ours.reached == theirs.reached
        np.testing.assert_allclose(ours.q, theirs.q, rtol=0, atol=1e-9)
    assert iterations > 0


def test_the_arm_qp_with_a_torso_joint_solves_minks_problem():
    """Joints that are not neighbours in the model's DOFs (the arm and a torso slide) and a joint at its limit."""
    model, qpos = _fetch_with_a_torso_joint()
    joints, posture = (*ARM_JOINTS, "torso"), (*READY_POSTURE, 0.0)
    target = np.array([0.6, 0.0, 1.45])
    ours = solve_ik(model, qpos, target, CFG, joints, posture)
    theirs = solve_ik(model, qpos, target, MINK, joints, posture)
    assert ours.reached and theirs.reached and ours.iterations == theirs.iterations
    np.testing.assert_allclose(ours.q, theirs.q, rtol=0, atol=1e-9)


def test_an_action_executed_with_either_solver_moves_the_same(scene):
    """A push streamed through ~150 waypoints: the arm and the pushed object end where mink's
    solves put them (1e-8), so the solver changes the cost of a path, not the path."""
    ends = []
    for cfg in (CFG, MINK):
        scene.reset("red")
        approach = execute_action(scene, "AR", None, cfg)
        push = execute_action(scene, "ML", approach.target, cfg)
        ends.append((scene.data.qpos.copy(), push.object_after.position))
    np.testing.assert_allclose(ends[0][0], ends[1][0], rtol=0, atol=1e-8)
    assert abs(ends[0][1][1] - ends[1][1][1]) < 1e-8 and ends[0][1][1] > scene.cfg.placement_center[1] + 0.2


def test_the_gripper_turns_as_minks_slerp():
    """The waypoints' rotations: r0 exp(f log(r0^T r1)), as mink's SO3.interpolate, near a half turn too."""
    import mink

    from mindseye.collect.control.ik import _slerp

    rng = np.random.default_rng(3)
    fractions = np.array([0.0, 0.1, 0.5, 0.9, 1.0])
    for angle in (0.3, 2.0, np.pi - 1e-7):
        q = rng.normal(size=4)
        r0 = mink.SO3(wxyz=q / np.linalg.norm(q)).as_matrix()
        axis = rng.normal(size=3)
        r1 = r0 @ mink.SO3.exp(angle * axis / np.linalg.norm(axis)).as_matrix()
        start, end = mink.SO3.from_matrix(r0), mink.SO3.from_matrix(r1)
        expected = np.stack([start.interpolate(end, f).as_matrix() for f in fractions])
        np.testing.assert_allclose(_slerp(r0, r1, fractions), expected, rtol=0, atol=1e-9)
