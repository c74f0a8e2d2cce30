"""The iCub tool-use scene: built from the official model, stable, and shaped as section 4.2 says."""

from __future__ import annotations

import colorsys

import cv2
import mujoco
import numpy as np
import pytest

from mindseye.collect.control.dmp import integrate
from mindseye.collect.sim.icub_postures import TIP_TARGETS, joint_margins, solve_posture
from mindseye.collect.sim.icub_tool import ARM_JOINTS, POSTURES, ICubToolScene
from mindseye.config.collect import DMPConfig, EventConfig, ICubToolSceneConfig, PCMapConfig
from mindseye.errors import SimulationError
from mindseye.perception.pc_map import color_masks
from mindseye.vocab import POSTURES as POSTURE_NAMES

pytestmark = pytest.mark.slow


def test_only_the_right_arm_moves(small_scene):
    m = small_scene.model
    names = [m.joint(i).name for i in range(m.njnt)]
    assert names == [*ARM_JOINTS, "toy"]
    assert m.nu == 7 and [m.actuator(i).name for i in range(m.nu)] == list(ARM_JOINTS)
    assert m.nbody <= 12  # the static bodies of the 32-joint URDF are fused into the world
    assert m.opt.timestep == pytest.approx(0.002)


def test_only_tool_toy_table_contacts(small_scene):
    m = small_scene.model
    assert (m.geom_contype == 0).all() and (m.geom_conaffinity == 0).all()
    pairs = {frozenset((m.geom(m.pair_geom1[i]).name, m.geom(m.pair_geom2[i]).name)) for i in range(m.npair)}
    assert pairs == {
        frozenset(p)
        for p in [
            ("tool_tip", "toy"),
            ("tool_handle", "toy"),
            ("toy", "table_top"),
            ("tool_tip", "table_top"),
            ("tool_handle", "table_top"),
            ("toy", "floor"),
        ]
    }


def test_robot_colours_are_neither_red_nor_green(small_scene):
    """The robot's materials must not pass the PC map's colour filter (section 3.1)."""
    m, cfg = small_scene.model, PCMapConfig()
    scene_geoms = {"toy", "tool_handle", "tool_tip", "table_top", "floor"}
    for g in range(m.ngeom):
        if m.geom(g).name in scene_geoms:
            continue
        h, s, v = colorsys.rgb_to_hsv(*m.geom_rgba[g][:3])
        assert s * 255 < cfg.min_saturation, (m.geom(g).name, m.geom_rgba[g])


@pytest.mark.parametrize("posture", list(POSTURES))
def test_holding_a_posture_neither_drifts_nor_moves_the_toy(small_scene, posture):
    s = small_scene
    s.reset(posture)
    s.step(1000)  # 2 s to settle onto the targets
    arm, toy = s.arm_qpos(), s.toy_pose().position
    np.testing.assert_allclose(arm, POSTURES[posture], atol=0.03)
    s.step(2500)  # 5 s more of holding
    assert np.abs(s.arm_qpos() - arm).max() < 2e-3
    assert np.abs(s.toy_pose().position - toy).max() < 1e-4
    # The tool tip rests on (not in, not far above) the table.
    tip_z = s.tool_tip_pose().position[2] - s.cfg.table_top
    assert 0.0 < tip_z < 0.05


def test_postures_order_the_tip_to_toy_gap(small_scene):
    """Section 4.2: the tip behind the toy, then a small gap, then two larger gaps."""
    gaps = []
    for posture in POSTURES:
        small_scene.reset(posture)
        small_scene.step(500)
        gaps.append(small_scene.tip_to_toy_distance())
    assert tuple(POSTURES) == POSTURE_NAMES == ("tool_behind_toy", "small_gap", "large_gap", "larger_gap")
    assert gaps == sorted(gaps) and gaps[1] - gaps[0] > 0.01 and gaps[3] - gaps[2] > 0.03
    small_scene.reset("tool_behind_toy")
    tip, toy = small_scene.tool_tip_pose().position, small_scene.toy_pose().position
    assert tip[0] > toy[0] + small_scene.cfg.toy_radius  # the tip is beyond the toy, as seen from the robot


# Where collect/sim/icub_tool.py says each posture puts the blade's centre (x, y), m.
TIPS = {
    "tool_behind_toy": (0.486, -0.148),
    "small_gap": (0.406, -0.003),
    "large_gap": (0.398, -0.270),
    "larger_gap": (0.497, -0.354),
}


@pytest.mark.parametrize("posture", list(POSTURES))
def test_every_joint_of_a_posture_keeps_a_tenth_of_its_range_from_its_limits(small_scene, posture):
    """A skill started from a posture can move every joint both ways (the DMP's path and its motor
    noise are not clipped at a limit), also once the arm holds the posture under gravity."""
    small_scene.reset(posture)
    small_scene.step(500)
    for q in (np.array(POSTURES[posture]), small_scene.arm_qpos()):
        assert joint_margins(q, small_scene.arm_range).min() >= 0.10


@pytest.mark.parametrize("posture", list(POSTURES))
def test_the_posture_solver_reproduces_the_postures(small_scene, posture):
    """The stored numbers are solve_posture's answer for TIP_TARGETS: solving again from them as the only
    start gives the same tip placement (within 1 mm) and the same margins."""
    s = small_scene
    target = TIP_TARGETS[posture]
    q = np.array(POSTURES[posture])
    sol = solve_posture(s.model, s.arm_qpos_adr, s.arm_range, "tool_tip", target, 0.11, np.random.default_rng(0), 1, initial=q)
    assert joint_margins(sol.q, s.arm_range).min() >= 0.11 - 1e-9
    s.reset(sol.q)
    solved = s.tool_tip_pose().position
    s.reset(posture)
    assert np.linalg.norm(s.tool_tip_pose().position - solved) < 0.002
    assert sol.position_error < 0.008  # the large gap gives 5 mm to keep the handle within 31 degrees


@pytest.mark.parametrize("posture", list(POSTURES))
def test_each_posture_puts_the_blade_where_documented(small_scene, posture):
    small_scene.reset(posture)
    small_scene.step(500)
    np.testing.assert_allclose(small_scene.tool_tip_pose().position[:2], TIPS[posture], atol=0.01)
    assert small_scene.tool_toy_distance() > 0.005  # the tool clears the toy at rest (small gap: 0.6 cm)


def test_tool_far_from_toy_has_the_blade_level_with_the_toys_back_beside_it(small_scene):
    small_scene.reset("larger_gap")
    small_scene.step(500)
    tip, toy = small_scene.tool_tip_pose().position, small_scene.toy_pose().position
    blade_front = tip[0] - small_scene.cfg.tool_tip_size[0]
    assert blade_front >= toy[0] + small_scene.cfg.toy_radius - 0.005  # no straight pull catches the toy ...
    assert toy[1] - tip[1] - small_scene.cfg.tool_tip_size[1] - small_scene.cfg.toy_radius > 0.15  # ... 15 cm beside it


def test_toy_starts_out_of_reach_and_counts_as_retrieved_near_the_robot(small_scene):
    s = small_scene
    s.reset("tool_behind_toy")
    assert not s.toy_in_reach()
    s.reset("tool_behind_toy", toy_xy=(0.22, -0.10))
    assert s.toy_in_reach()


def test_long_random_rollouts_stay_finite(small_scene):
    """Twenty vigorous random DMPs in a row from each posture (40 s of motion): finite and in limits."""
    s, cfg = small_scene, DMPConfig()
    rng = np.random.default_rng(0)
    for posture in POSTURES:
        s.reset(posture)
        for _ in range(20):
            theta = np.r_[rng.uniform(s.arm_range[:, 0], s.arm_range[:, 1]), rng.normal(0.0, 300.0, 28)]
            for q in integrate(theta, s.arm_qpos(), 0.02, cfg, s.arm_range).position[1:]:
                s.set_arm_target(q)
                s.step(10)
        assert np.isfinite(s.data.qpos).all() and np.isfinite(s.data.qvel).all()
        lo, hi = s.arm_range[:, 0] - 0.05, s.arm_range[:, 1] + 0.05
        assert ((s.arm_qpos() >= lo) & (s.arm_qpos() <= hi)).all()


def test_branching_restores_the_full_state(small_scene):
    s = small_scene
    s.reset("small_gap")
    s.set_arm_target(np.array(POSTURES["large_gap"]))
    s.step(50)
    state = s.get_state()
    s.step(200)
    after = s.data.qpos.copy()
    s.set_state(state)
    s.step(200)
    np.testing.assert_array_equal(s.data.qpos, after)  # same state, same future


def test_play_holds_the_arm_until_the_toy_rests(small_scene):
    s = small_scene
    cfg = EventConfig()
    s.reset("larger_gap")
    hold = np.tile(np.array(POSTURES["larger_gap"]), (10, 1))  # 0.18 s: longer than the rest window
    steps = [k for k, _ in s.play(hold, 10, 100, cfg)]
    assert steps == list(range(10)) and s.at_rest  # at rest when the movement ends: no settle step
    s.reset("larger_gap")
    adr = s.model.jnt_dofadr[s.model.joint("toy").id]
    s.data.qvel[adr : adr + 2] = [1.5, 0.0]  # the toy slides away (for about 0.2 s)
    played = list(s.play(hold, 10, 100, cfg))
    assert 10 < len(played) < 100 and s.at_rest  # it waited, and stopped once the toy rested
    np.testing.assert_array_equal(played[-1][1], played[10][1])  # holding where the arm was when the movement ended
    s.reset("larger_gap")
    s.data.qvel[adr : adr + 2] = [1.5, 0.0]
    assert len(list(s.play(hold, 10, 5, cfg))) == 15 and not s.at_rest  # the settle time ran out


def test_every_divergence_is_caught_also_after_branching(small_scene):
    """MuJoCo resets a diverged state itself; a branch restored later must not hide the next one."""
    s = small_scene
    s.reset("small_gap")
    state = s.get_state()
    for _ in range(3):
        s.set_state(state)
        s.data.qvel[0] = np.nan
        with pytest.raises(SimulationError, match="the simulation diverged"):
            s.step(5)
    s.set_state(state)
    s.step(5)  # a healthy branch steps on


def test_nan_raises_simulation_error(small_scene):
    s = small_scene
    s.reset("small_gap")
    s.data.qvel[0] = np.nan
    with pytest.raises(SimulationError, match=r"^icub_tool: non-finite state at t=0\.000 s \(the simulation diverged\)$"):
        s.step(1)
    s.reset("small_gap")


def test_targets_are_clipped_to_the_joint_limits(small_scene):
    s = small_scene
    s.set_arm_target(np.full(7, 10.0))
    np.testing.assert_array_equal(s.data.ctrl, s.arm_range[:, 1])


def test_camera_sees_tool_toy_and_table(small_scene):
    s = small_scene
    s.reset("small_gap")
    img = s.render()
    assert img.shape == (60, 80, 3) and img.dtype == np.uint8
    tool, toy = color_masks(img, PCMapConfig())
    assert tool.sum() > 10 and toy.sum() > 10  # the green rake and the red toy are in view
    hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)
    table = (hsv[..., 0] >= 10) & (hsv[..., 0] <= 20) & (hsv[..., 1] > 100)
    robot = hsv[..., 1] < 60  # white and grey
    assert table.mean() > 0.3 and robot.sum() > 20  # mostly table, and the arm
    assert (img == s.render()).all()  # rendering is deterministic


@pytest.mark.parametrize("rolling", [0.0, 0.003])
def test_a_toppled_toy_stops_rolling_with_rolling_friction(rolling):
    """The toy on its side, rolling at 0.15 m/s: 3 mm of rolling friction stops it within 0.5 s and
    2 cm; without (the default), MuJoCo's cylinder rolls on."""
    s = ICubToolScene(ICubToolSceneConfig(image_width=32, image_height=24, rolling_friction=rolling))
    s.reset("larger_gap")
    side = np.zeros(4)
    mujoco.mju_axisAngle2Quat(side, np.array([1.0, 0.0, 0.0]), np.pi / 2)
    adr, dof = s.toy_qpos_adr, s.model.jnt_dofadr[s.model.joint("toy").id]
    s.data.qpos[adr : adr + 7] = [0.42, -0.10, s.cfg.table_top + s.cfg.toy_radius, *side]
    s.data.qvel[dof : dof + 6] = [0.15, 0.0, 0.0, 0.0, 0.15 / s.cfg.toy_radius, 0.0]
    mujoco.mj_forward(s.model, s.data)
    s.step(250)  # 0.5 s
    speed, travelled = np.linalg.norm(s.data.qvel[dof : dof + 3]), abs(s.toy_pose().position[0] - 0.42)
    s.close()
    if rolling:
        assert speed < 2e-3 and travelled < 0.02
    else:
        assert speed > 0.08 and travelled > 0.05  # still rolling, 5 cm on
