"""Scenes and experiments are registered by name; both scenes are built in the one shared arena."""

from __future__ import annotations

import pytest

from mindseye.collect.experiments import EXPERIMENTS
from mindseye.collect.sim import SCENES, make_scene
from mindseye.config.collect import CollectConfig
from mindseye.vocab import SCENES as SCENE_NAMES


def test_every_scene_has_a_scene_class_and_an_experiment():
    assert set(SCENES) == set(EXPERIMENTS) == set(SCENE_NAMES)
    assert EXPERIMENTS["icub_tool"].side_tables == ("skills", "infants") and EXPERIMENTS["fetch_sort"].side_tables == ()
    cfg = CollectConfig()
    assert [i.index for i in EXPERIMENTS["icub_tool"].plan(cfg, 0)] == [0, 1]
    assert [r.index for r in EXPERIMENTS["fetch_sort"].plan(cfg, 0)] == [0]


def test_an_unknown_scene_is_refused():
    with pytest.raises(KeyError, match=r"unknown scene 'kitchen' \(expected one of: fetch_sort, icub_tool\)"):
        make_scene("kitchen", None)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("name", "cfg"), [("icub_tool", CollectConfig().icub_tool), ("fetch_sort", CollectConfig().fetch_sort.scene)]
)
def test_both_scenes_share_the_arena(name, cfg):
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
