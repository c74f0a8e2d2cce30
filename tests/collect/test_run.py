"""The collect stage end to end on small settings: real scene, real files, real reader."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest

from collect.dataset import Dataset
from collect.events import EVENTS, LABELS
from collect.run import EPISODES_PER_TASK, collect, plan_infants
from evaluate.config import load_pipeline
from tests.conftest import run_collect

SMALL = [
    "collect.scenes=[icub_tool]",
    "collect.icub_tool.image_width=96",
    "collect.icub_tool.image_height=72",
    "collect.infants.n_events=[2]",
    "collect.exploration.babbling_rollouts=60",
    "collect.pibb.n_samples=3",
    "collect.pibb.max_updates=1",
    "collect.exploration.experience_image_rate=4",
    "collect.shard_episodes=40",
]


def _run(write_config, tmp_path, *extra):
    loaded = load_pipeline(write_config({"data_dir": str(tmp_path / "data")}), overrides=[*SMALL, *extra])
    cfg = loaded.config
    (root,) = collect(cfg.collect, seed=cfg.seed, data_dir=loaded.data_dir, resolved_config=loaded.to_yaml())
    return root, loaded


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    """One infant (pull and touch) collected with one worker; shared by the read-only tests."""
    tmp = tmp_path_factory.mktemp("run")
    (root,) = run_collect(tmp, *SMALL, "collect.workers=1")
    return root, load_pipeline(tmp / "pipeline.yaml", overrides=[*SMALL, "collect.workers=1", f"data_dir={tmp / 'data'}"])


def test_collect_writes_a_readable_dataset(small_run):
    root, loaded = small_run
    names = sorted(p.name for p in root.iterdir())
    assert names[:2] == ["config.yaml", "index.parquet"] and names[-1] == "skills.parquet"
    assert all(n.startswith("infant-000-") and n.endswith(".mcap") for n in names[2:-1])
    assert not (root.parent / "icub_tool.partial").exists()
    assert (root / "config.yaml").read_text() == loaded.to_yaml()
    ds = Dataset(root)
    rows = ds.rows
    assert {r["phase"] for r in rows} == {"babbling", "pibb", "experience"}
    assert all(r["detected_event"] in LABELS and r["true_event"] in LABELS for r in rows)
    assert all(len(r["dmp_params"]) == 35 for r in rows)
    assert [r["episode_id"] for r in rows] == list(range(len(rows)))
    ep = next(ds.episodes(where=lambda r: r["phase"] == "experience"))
    assert ep.images.shape[1:] == (72, 96, 3) and len(ep.images) >= 2
    assert ep.joints["position"].shape == (101, 7)  # (1.5 s + 0.5 s) at 50 Hz, both ends
    assert set(ep.poses) == {"toy", "tool_tip"}
    outcome = ep.records["outcome"][0]
    assert outcome["label"] == ep.meta["detected_event"] and outcome["true_event"] == ep.meta["true_event"]
    # The logged toy pose is the physics state: the episode starts where the config put the toy.
    np.testing.assert_allclose(ep.poses["toy"].position[0, :2], loaded.config.collect.icub_tool.toy_position, atol=1e-6)


def test_skills_are_bound_and_replayed(small_run):
    root, loaded = small_run
    skills = pq.read_table(root / "skills.parquet").to_pylist()
    rows = Dataset(root).rows
    assert skills, "60 babbling rollouts should discover touch at least"
    assert [s["neuron"] for s in skills] == list(range(len(skills)))
    assert all(s["event"] in ("pull", "touch") and len(s["dmp_params"]) == 35 for s in skills)
    # Every skill seeded by a babbling rollout that caused its target event, then refined by PI^BB.
    pibb = [r for r in rows if r["phase"] == "pibb"]
    assert {r["pibb_sample"] for r in pibb} == {-1, 0, 1, 2}
    # Experience: every skill from every posture, then every skill after it (unless the toy was lost).
    first = [r for r in rows if r["phase"] == "experience" and r["chain_parent"] == -1]
    assert len(first) == 4 * len(skills)
    for parent in first:
        children = [r for r in rows if r["chain_parent"] == parent["episode_id"]]
        assert len(children) in (0, len(skills))
        assert all(c["posture"] == f"after:{parent['episode_id']}" for c in children)


def _same(a: dict, b: dict) -> bool:
    """Index rows equal, NaN equal to NaN."""
    return a.keys() == b.keys() and all(
        a[k] == b[k] or (isinstance(a[k], float) and np.isnan(a[k]) and np.isnan(b[k])) for k in a
    )


def test_data_do_not_depend_on_the_number_of_workers(write_config, tmp_path):
    extra = [
        "collect.infants.n_events=[2, 2]",
        "collect.exploration.babbling_rollouts=25",
        "collect.exploration.experience_depth=1",
    ]
    one, _ = _run(write_config, tmp_path / "a", "collect.workers=1", *extra)
    two, _ = _run(write_config, tmp_path / "b", "collect.workers=2", *extra)
    a, b = Dataset(one), Dataset(two)
    assert len(a.rows) == len(b.rows) and all(_same(x, y) for x, y in zip(a.rows, b.rows))
    assert {r["phase"] for r in a.rows} == {"babbling", "pibb", "experience"}  # every phase is compared
    assert {r["individual"] for r in a.rows} == {0, 1}
    assert min(r["episode_id"] for r in a.rows if r["individual"] == 1) == EPISODES_PER_TASK
    for ea, eb in zip(a.episodes(), b.episodes()):
        np.testing.assert_array_equal(ea.joints["position"], eb.joints["position"])
        np.testing.assert_array_equal(ea.images, eb.images)


def test_infants_always_detect_pull_and_touch():
    from collect.config import CollectConfig, InfantsConfig

    infants = plan_infants(CollectConfig(infants=InfantsConfig(n_events=(2, 3, 4, 5, 6, 6))), seed=0)
    for infant, n in zip(infants, (2, 3, 4, 5, 6, 6)):
        assert len(infant.events) == n and infant.events[:2] == ("pull", "touch")
        assert set(infant.events) <= set(EVENTS)
    assert infants[4].events == infants[5].events  # all six either way
    again = plan_infants(CollectConfig(infants=InfantsConfig(n_events=(2, 3, 4, 5, 6, 6))), seed=0)
    assert [i.events for i in again] == [i.events for i in infants]


def test_a_diverging_rollout_is_logged_as_failed(write_config, tmp_path, monkeypatch):
    from collect import icub_scene

    real_step = icub_scene.ICubToolScene.step

    def step(self, n=1):
        if self.time > 0.1:
            raise icub_scene.SimulationError("icub_tool: non-finite state at t=0.100 s (the simulation diverged)")
        real_step(self, n)

    monkeypatch.setattr(icub_scene.ICubToolScene, "step", step)
    root, _ = _run(write_config, tmp_path, "collect.workers=1", "collect.exploration.babbling_rollouts=3")
    rows = Dataset(root).rows
    assert len(rows) == 3 and all(r["failed"] and r["outcome"] == "failed" for r in rows)
    assert rows[0]["error"].startswith("icub_tool: non-finite state")
    ep = Dataset(root).episode(0)
    assert len(ep.joints["time"]) == 6  # the steps before the divergence were kept


def test_rerun_replaces_the_dataset_only_when_finished(write_config, tmp_path, monkeypatch):
    extra = [
        "collect.workers=1",
        "collect.exploration.babbling_rollouts=6",
        "collect.shard_episodes=2",
        "collect.infants.n_events=[2, 2]",
    ]
    root, _ = _run(write_config, tmp_path, *extra)
    before = Dataset(root).rows
    # A second run dies in its second infant, after some of its shards were closed.
    from collect import skills

    real = skills.explore_infant

    def dies(ctx, pibb):
        if ctx.infant.index == 1:
            raise KeyboardInterrupt
        return real(ctx, pibb)

    monkeypatch.setattr(skills, "explore_infant", dies)
    with pytest.raises(KeyboardInterrupt):
        _run(write_config, tmp_path, *extra, "seed=1")
    assert Dataset(root).rows == before  # the finished dataset is untouched
    partial = Dataset(root.with_name("icub_tool.partial"))  # the interrupted one has an index of its shards
    assert {r["individual"] for r in partial.rows} == {0} and len(partial.rows) >= 6
    assert sorted({r["file"] for r in partial.rows}) == sorted(p.name for p in partial.root.glob("*.mcap"))
    assert not list(partial.root.glob("*.rows.parquet"))
    monkeypatch.undo()
    root2, _ = _run(write_config, tmp_path, *extra, "seed=1")
    assert root2 == root and Dataset(root).rows != before
    assert not root.with_name("icub_tool.partial").exists() and not root.with_name("icub_tool.old").exists()
