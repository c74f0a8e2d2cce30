"""The collect stage end to end on tiny settings: real scene, real files, real reader."""

from __future__ import annotations

import numpy as np
import pytest

from collect.dataset import Dataset
from collect.run import collect, plan_episodes
from evaluate.config import load_pipeline

TINY = [
    "collect.icub_tool.image_width=32",
    "collect.icub_tool.image_height=24",
    "collect.babbling.rollouts_per_posture=1",
    "collect.babbling.duration=0.2",
    "collect.babbling.image_rate=20",
    "collect.shard_episodes=2",
]


def _run(write_config, tmp_path, *extra):
    loaded = load_pipeline(write_config({"data_dir": str(tmp_path / "data")}), overrides=[*TINY, *extra])
    cfg = loaded.config
    return collect(cfg.collect, seed=cfg.seed, data_dir=loaded.data_dir, resolved_config=loaded.to_yaml()), loaded


def test_collect_writes_a_readable_dataset(write_config, tmp_path):
    root, loaded = _run(write_config, tmp_path, "collect.workers=1")
    assert sorted(p.name for p in root.iterdir()) == ["config.yaml", "index.parquet", "shard-0000.mcap", "shard-0001.mcap"]
    assert not (root.parent / "icub_tool.partial").exists()
    assert (root / "config.yaml").read_text() == loaded.to_yaml()
    ds = Dataset(root)
    assert [r["posture"] for r in ds.rows] == list(loaded.config.collect.postures)
    for ep in ds.episodes():
        assert ep.images.shape == (5, 24, 32, 3)  # 0.2 s at 20 Hz, first and last frame included
        assert ep.joints["position"].shape == (11, 7)  # 0.2 s at 50 Hz control, both ends
        np.testing.assert_allclose(ep.joints["time"][-1], 0.2, atol=1e-9)
        assert set(ep.poses) == {"toy", "tool_tip"}
        assert ep.meta["outcome"] in {"still", "moved", "retrieved"} and not ep.meta["failed"]
        # The logged toy pose is the physics state: it starts where the config put it.
        np.testing.assert_allclose(ep.poses["toy"].position[0, :2], loaded.config.collect.icub_tool.toy_position, atol=1e-6)


def test_data_do_not_depend_on_the_number_of_workers(write_config, tmp_path):
    one, _ = _run(write_config, tmp_path / "a", "collect.workers=1")
    two, _ = _run(write_config, tmp_path / "b", "collect.workers=2")
    a, b = Dataset(one), Dataset(two)
    assert a.rows == b.rows
    for ea, eb in zip(a.episodes(), b.episodes()):
        np.testing.assert_array_equal(ea.joints["position"], eb.joints["position"])
        np.testing.assert_array_equal(ea.images, eb.images)


def test_rerun_replaces_the_dataset_only_when_finished(write_config, tmp_path):
    root, _ = _run(write_config, tmp_path, "collect.workers=1")
    before = Dataset(root).rows
    root2, _ = _run(write_config, tmp_path, "collect.workers=1", "seed=1")
    assert root2 == root and Dataset(root).rows != before


def test_episode_seeds_are_distinct_and_reproducible():
    from collect.config import CollectConfig

    plans = plan_episodes(CollectConfig(), seed=3)
    again = plan_episodes(CollectConfig(), seed=3)
    draws = [np.random.default_rng(p.seed).random() for p in plans]
    assert draws == [np.random.default_rng(p.seed).random() for p in again]
    assert len(set(draws)) == len(draws)


def test_a_diverging_rollout_is_logged_as_failed(write_config, tmp_path, monkeypatch):
    from collect import icub_scene

    real_step = icub_scene.ICubToolScene.step

    def step(self, n=1):
        if self.time > 0.1:
            raise icub_scene.SimulationError("icub_tool: non-finite state at t=0.100 s (the simulation diverged)")
        real_step(self, n)

    monkeypatch.setattr(icub_scene.ICubToolScene, "step", step)
    root, _ = _run(write_config, tmp_path, "collect.workers=1")
    rows = Dataset(root).rows
    assert len(rows) == 4 and all(r["failed"] and r["outcome"] == "failed" for r in rows)
    assert rows[0]["error"].startswith("icub_tool: non-finite state")
    ep = Dataset(root).episode(0)
    assert len(ep.joints["time"]) == 6  # the steps before the divergence were kept


@pytest.mark.parametrize("fmt", ["raw"])
def test_raw_images_also_work(write_config, tmp_path, fmt):
    root, _ = _run(write_config, tmp_path, "collect.workers=1", f"collect.image_format={fmt}", "collect.postures=[small_gap]")
    ep = next(Dataset(root).episodes())
    assert ep.images.shape == (5, 24, 32, 3) and ep.images.std() > 5
