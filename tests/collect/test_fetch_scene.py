"""The Fetch scene: built from the gymnasium-robotics model, fixed base, stable, and seen by the head camera."""

from __future__ import annotations

import colorsys

import numpy as np
import pytest

from mindseye.collect.sim.fetch_sort import ARM_JOINTS, COLOR_RGBA, FINGER_JOINTS, INIT_POSTURE, FetchScene
from mindseye.config.collect import FetchSceneConfig, PCMapConfig
from mindseye.config.params import from_mapping
from mindseye.errors import ConfigError, SimulationError

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def scene():
    """The real Fetch scene at 64x48 pixels."""
    s = FetchScene(FetchSceneConfig(image_width=64, image_height=48))
    yield s
    s.close()


def test_only_the_arm_fingers_and_object_move(scene):
    m = scene.model
    assert [m.joint(i).name for i in range(m.njnt)] == [*ARM_JOINTS, *FINGER_JOINTS, "object"]
    assert [m.actuator(i).name for i in range(m.nu)] == [*ARM_JOINTS, *FINGER_JOINTS]
    assert m.nmocap == 0 and m.neq == 0  # the gymnasium envs' mocap weld is gone
    # Base, torso and head (now joint-less) are fused into the world.
    assert m.nbody == 11 and m.opt.timestep == pytest.approx(0.002)


def test_the_robot_frame_is_the_world_frame(scene):
    """The base link sits at the origin: the shoulder is where robot.xml puts it relative to the base."""
    scene.reset("red")
    shoulder = scene.data.xpos[scene.model.body("robot0:shoulder_pan_link").id]
    np.testing.assert_allclose(shoulder, [-0.0869 + 0.1195, 0.0, 0.3774 + 0.3486], atol=1e-9)


def test_only_the_contacts_that_matter(scene):
    m = scene.model
    assert (m.geom_contype == 0).all() and (m.geom_conaffinity == 0).all()
    pairs = {frozenset((m.geom(m.pair_geom1[i]).name, m.geom(m.pair_geom2[i]).name)) for i in range(m.npair)}
    r, left, grip = "robot0:r_gripper_finger_link", "robot0:l_gripper_finger_link", "robot0:gripper_link"
    expected = [(r, "object"), (left, "object"), (grip, "object"), ("object", "table_top"), (r, "table_top")]
    expected += [(left, "table_top"), ("object", "floor")]
    assert pairs == {frozenset(p) for p in expected}


def test_robot_colours_pass_no_colour_filter(scene):
    """The model's blue links and red e-stop are repainted grey: only the object may look red or blue."""
    m, cfg = scene.model, PCMapConfig()
    for g in range(m.ngeom):
        if m.geom(g).name in ("object", "table_top", "floor"):
            continue
        h, s, v = colorsys.rgb_to_hsv(*m.geom_rgba[g][:3])
        assert s * 255 < cfg.min_saturation, (m.geom(g).name, m.geom_rgba[g])


def test_reset_puts_one_object_of_the_colour_on_the_table(scene):
    scene.reset("blue", (0.75, 0.05))
    pose = scene.object_pose()
    np.testing.assert_allclose(pose.position, [0.75, 0.05, scene.cfg.table_top + scene.cfg.object_half_size])
    np.testing.assert_array_equal(pose.quaternion, [1, 0, 0, 0])
    np.testing.assert_allclose(scene.model.geom_rgba[scene.model.geom("object").id], COLOR_RGBA["blue"], rtol=1e-6)  # float32
    np.testing.assert_allclose(scene.arm_qpos(), INIT_POSTURE)
    assert scene.object_on_table()
    with pytest.raises(ValueError, match=r"^color: expected one of red, blue, got 'green'$"):
        scene.reset("green")


def test_sample_position_is_uniform_in_the_placement_area_and_injected(scene):
    np.testing.assert_array_equal(
        scene.sample_position(np.random.default_rng(7)), scene.sample_position(np.random.default_rng(7))
    )
    rng = np.random.default_rng(0)
    many = np.array([scene.sample_position(rng) for _ in range(2000)])
    c, h = np.array(scene.cfg.placement_center), np.array(scene.cfg.placement_half_extents)
    assert (np.abs(many - c) <= h).all()
    np.testing.assert_allclose(many.mean(axis=0), c, atol=0.01)
    np.testing.assert_allclose(many.std(axis=0), h / np.sqrt(3), rtol=0.05)  # uniform: std = half width / sqrt 3


def test_holding_init_neither_drifts_nor_moves_the_object(scene):
    scene.reset("red", (0.86, -0.1))
    scene.step(250)  # 0.5 s: the box settles into its contact with the table
    arm, obj, grip = scene.arm_qpos(), scene.object_pose().position, scene.gripper_pose().position
    np.testing.assert_allclose(arm, INIT_POSTURE, atol=1e-6)
    scene.step(2500)  # 5 s of holding
    assert np.abs(scene.arm_qpos() - arm).max() < 1e-6
    assert np.abs(scene.gripper_pose().position - grip).max() < 1e-6
    assert np.abs(scene.object_pose().position - obj).max() < 1e-6
    assert np.abs(scene.data.qvel).max() < 1e-4


def test_an_object_off_the_table_falls_and_is_no_longer_on_it(scene):
    scene.reset("red", (0.3, 0.0))  # in front of the table's near edge, in the air
    assert not scene.object_on_table()
    scene.step(1000)
    assert scene.object_pose().position[2] == pytest.approx(scene.cfg.object_half_size, abs=2e-3)  # on the floor
    assert not scene.object_on_table()


def test_nan_raises_simulation_error(scene):
    scene.reset("red")
    scene.data.qvel[0] = np.nan
    with pytest.raises(SimulationError, match=r"^fetch_sort: non-finite state at t=0\.000 s \(the simulation diverged\)$"):
        scene.step(1)
    scene.reset("red")


def test_arm_targets_are_clipped_and_lead_by_the_damping(scene):
    scene.set_arm_target(np.full(7, 10.0))
    np.testing.assert_array_equal(scene.data.ctrl[scene.arm_actuators], scene.arm_range[:, 1])
    q, qd = np.zeros(7), np.full(7, 0.3)
    scene.set_arm_target(q, qd)
    # force = kp (ctrl - q) must balance the viscous damping c qd of a joint moving at qd
    kp = scene.model.actuator_gainprm[scene.arm_actuators, 0]
    np.testing.assert_allclose(kp * scene.data.ctrl[scene.arm_actuators], scene.model.dof_damping[scene.arm_dof_adr] * qd)


@pytest.mark.parametrize("color", ["red", "blue"])
def test_head_camera_sees_the_object_on_the_table(scene, color):
    scene.reset(color)
    img = scene.render()
    assert img.shape == (48, 64, 3) and img.dtype == np.uint8
    r, g, b = (img[..., k].astype(int) for k in range(3))
    own, other = (r, b) if color == "red" else (b, r)
    blob = (own > 100) & (own > 2 * other) & (own > 2 * g)
    rows, cols = np.nonzero(blob)
    assert 2 <= blob.sum() < 40  # a few pixels: a 4.5 cm box about 0.9 m away
    assert abs(cols.mean() - 32) < 4 and 8 < rows.mean() < 40  # straight ahead, on the table
    assert (img == scene.render()).all()  # rendering is deterministic


def test_config_rejects_a_placement_area_off_the_table():
    with pytest.raises(ConfigError, match=r"^fetch\.placement_center: the placement area is not on the table$"):
        from_mapping(FetchSceneConfig, {"placement_center": [1.25, 0.0]}, prefix="fetch")
    with pytest.raises(ConfigError, match=r"^fetch\.object_shape: expected one of 'box', 'cylinder', got 'ball'$"):
        from_mapping(FetchSceneConfig, {"object_shape": "ball"}, prefix="fetch")


def test_cylinder_object():
    s = FetchScene(FetchSceneConfig(image_width=16, image_height=16, object_shape="cylinder"))
    s.reset("red")
    s.step(500)
    assert s.object_on_table()
    np.testing.assert_allclose(s.object_pose().position[:2], s.cfg.placement_center, atol=1e-4)


# -- what the head camera shows: the object channel, colour detection, the object's place ---------


@pytest.fixture(scope="module")
def seen_scene():
    s = FetchScene(FetchSceneConfig(image_width=160, image_height=120))
    yield s
    s.close()


def test_the_object_channel_sees_a_red_and_a_blue_object_at_the_same_place_alike(seen_scene):
    from mindseye.perception.pc_map import OBJECT, TOY, centroid, object_map, pc_map

    cfg = PCMapConfig(map_width=40, map_height=30)
    maps = {}
    for color in ("red", "blue"):
        seen_scene.reset(color, (0.84, 0.06))
        maps[color] = object_map(seen_scene.render(), cfg)[OBJECT]
    assert maps["red"].sum() > 2.0  # a few cells' worth of object
    # The same cells, centred alike; the blue's rim, mixed with the brown table, is greyer than the
    # red's and passes the saturation filter less often, so it fills them a little less.
    np.testing.assert_array_equal(maps["red"] > 0.5, maps["blue"] > 0.5)
    np.testing.assert_allclose(centroid(maps["blue"]), centroid(maps["red"]), atol=0.2)
    assert 0.7 * maps["red"].sum() < maps["blue"].sum() <= maps["red"].sum()
    assert pc_map(seen_scene.render(), cfg)[TOY].sum() == 0.0  # the iCub's red channel misses the blue one


@pytest.mark.parametrize("color", ["red", "blue"])
def test_colour_detection_and_the_object_place_on_rendered_frames(seen_scene, color):
    from mindseye.config.collect import SortingConfig
    from mindseye.perception.fetch_object import locate_object, object_shape
    from mindseye.perception.pc_map import detect_color

    so, pc = SortingConfig(), PCMapConfig()
    rng = np.random.default_rng(5)
    camera, shape = seen_scene.camera_model(), object_shape(seen_scene.cfg)
    for _ in range(4):
        xy = seen_scene.sample_position(rng)
        seen_scene.reset(color, xy)
        image = seen_scene.render()
        assert detect_color(image, pc, so.min_object_pixels) == color
        found = locate_object(image, camera, shape, pc, so.min_object_pixels, so.occlusion_fraction)
        assert np.linalg.norm(found.xy - xy) < 0.01 and found.visible > 0.8
    seen_scene.reset(color, (0.3, 0.0))  # fallen in front of the table, under the camera's view
    assert detect_color(seen_scene.render(), pc, so.min_object_pixels) == ""
