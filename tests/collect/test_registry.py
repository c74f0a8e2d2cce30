"""Scenes and explorations are registered by name; every registered scene is built in the one shared arena."""

from __future__ import annotations

import pytest

from mindseye.collect.exploration import EXPLORATIONS
from mindseye.collect.sim import SCENE_CLASSES, make_scene
from mindseye.config.collect import CollectConfig
from mindseye.vocab import SCENES as SCENE_NAMES

SCENE_CONFIGS = {"icub_tool": CollectConfig().icub_tool, "fetch_sort": CollectConfig().fetch_sort.scene}


def test_every_scene_has_a_scene_class_and_an_exploration():
    assert set(SCENE_CLASSES) == set(EXPLORATIONS) == set(SCENE_NAMES)
    assert EXPLORATIONS["icub_tool"].side_tables == ("skills", "infants") and EXPLORATIONS["fetch_sort"].side_tables == ()
    cfg = CollectConfig()
    assert [i.index for i in EXPLORATIONS["icub_tool"].plan(cfg, 0)] == [0, 1]
    assert [r.index for r in EXPLORATIONS["fetch_sort"].plan(cfg, 0)] == [0]


def test_an_unknown_scene_is_refused():
    with pytest.raises(KeyError, match=r"unknown scene 'kitchen' \(expected one of: fetch_sort, icub_tool\)"):
        make_scene("kitchen", None)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(SCENE_CLASSES))
def test_every_registered_scene_shares_the_arena(name):
    cfg = SCENE_CONFIGS[name]  # a scene registered without its entry here fails: add its config
    scene = make_scene(name, cfg)
    m = scene.model
    try:
        for geom in ("floor", "table_top"):
            assert m.geom(geom).contype == 0 and m.geom(geom).conaffinity == 0
        assert m.opt.integrator == 3 and m.opt.timestep == cfg.timestep  # implicitfast
        assert m.vis.quality.shadowsize == 0 and m.light("sun").castshadow == 0
        assert all(m.geom_contype == 0) and all(m.geom_conaffinity == 0)  # only declared pairs collide
        floor_pairs = [m.pair(i).name for i in range(m.npair) if m.pair(i).name.endswith("-floor")]
        assert len(floor_pairs) == 1
    finally:
        scene.close()
