"""The robot cameras skip the static geoms they can never see, and every image stays the same."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from mindseye.collect.sim.base import HIDDEN_GROUP, make_renderer


def _all_geoms(scene) -> np.ndarray:
    """The same camera's image with every geom drawn (the hidden group put back for this frame)."""
    renderer = make_renderer(scene.model, *scene._image_size)
    groups = scene.model.geom_group.copy()
    try:
        scene.model.geom_group[:] = 0
        renderer.update_scene(scene.data, camera=scene._camera)
        return renderer.render()
    finally:
        scene.model.geom_group[:] = groups
        renderer.close()


def _poses(scene, resets, rng, n=3):
    for name in resets:
        for k in range(n):
            scene.reset(name)
            if k:  # the arm somewhere else, which must not uncover a hidden geom
                scene.data.qpos[scene.arm_qpos_adr] += rng.normal(0, 0.4, scene.arm_qpos_adr.size)
                mujoco.mj_forward(scene.model, scene.data)
            yield


def test_icub_images_are_those_of_every_geom_drawn(full_scene):
    from mindseye.collect.sim.icub_tool import POSTURES

    s = full_scene
    s.render()
    hidden = np.array(s.hidden_geoms)
    static = s.model.body_weldid[s.model.geom_bodyid] == 0
    assert len(hidden) >= 20 and static[hidden].all()  # the torso, legs and head the eye cannot see
    faces = s.model.mesh_facenum[s.model.geom_dataid[hidden]].sum()
    assert faces > 0.5 * s.model.mesh_facenum.sum()
    assert (s.model.geom_group[hidden] == HIDDEN_GROUP).all()
    for _ in _poses(s, POSTURES, np.random.default_rng(0)):
        np.testing.assert_array_equal(s.render(), _all_geoms(s))


def test_fetch_images_are_those_of_every_geom_drawn():
    from mindseye.collect.sim.fetch_sort import FetchScene
    from mindseye.config.collect import FetchSceneConfig

    s = FetchScene(FetchSceneConfig(image_width=160, image_height=120))
    try:
        s.render()
        assert len(s.hidden_geoms) > 0
        for _ in _poses(s, ("red", "blue"), np.random.default_rng(1), n=2):
            np.testing.assert_array_equal(s.render(), _all_geoms(s))
    finally:
        s.close()


def test_nothing_is_hidden_when_the_group_is_taken(small_scene):
    from mindseye.collect.sim.base import hide_unseen_static

    s = small_scene
    s.render()
    model = s.model
    groups = model.geom_group.copy()
    renderer = make_renderer(model, 60, 80)
    try:
        option, hidden = hide_unseen_static(model, s.data, renderer, s._camera)  # group 5 in use now
        assert hidden == () and list(option.geomgroup) == list(mujoco.MjvOption().geomgroup)
    finally:
        model.geom_group[:] = groups
        renderer.close()


@pytest.mark.parametrize("scene_fixture", ["small_scene"])
def test_physics_does_not_depend_on_the_hidden_geoms(scene_fixture, request):
    s = request.getfixturevalue(scene_fixture)
    s.render()
    s.reset("tool_behind_toy")
    s.set_arm_target(s.arm_qpos() + 0.2)
    s.step(200)
    after = s.get_state()
    groups = s.model.geom_group.copy()
    try:
        s.model.geom_group[:] = 0
        s.reset("tool_behind_toy")
        s.set_arm_target(s.arm_qpos() + 0.2)
        s.step(200)
        np.testing.assert_array_equal(s.get_state(), after)
    finally:
        s.model.geom_group[:] = groups


def test_frames_are_not_multisampled(small_scene):
    """A robot camera's frame is not antialiased: MuJoCo's default of 4 samples doubled the cost of a
    frame on the software renderer (README, "Benchmarks")."""
    from mindseye.collect.sim.fetch_sort import FetchScene
    from mindseye.config.collect import FetchSceneConfig

    fetch = FetchScene(FetchSceneConfig(image_width=160, image_height=120))
    try:
        for model in (small_scene.model, fetch.model):
            assert model.vis.quality.offsamples == 0
    finally:
        fetch.close()
