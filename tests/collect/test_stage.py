"""The collect stage end to end on small settings: real scene, real files, real reader."""

from __future__ import annotations

import numpy as np
import pytest
from support import run_collect

from mindseye.collect.exploration.base import EPISODES_PER_TASK
from mindseye.collect.stage import collect
from mindseye.config.pipeline import load_pipeline
from mindseye.dataset import Dataset
from mindseye.errors import SimulationError
from mindseye.vocab import LABELS

pytestmark = pytest.mark.slow

SMALL = [
    "collect.scenes=[icub_tool]",
    "collect.icub_tool.image_width=96",
    "collect.icub_tool.image_height=72",
    "collect.infants.explored=1",
    "collect.infants.n_events=[2]",
    "collect.exploration.babbling_rollouts=60",
    "collect.pibb.n_samples=3",
    "collect.pibb.max_updates=1",
    "collect.exploration.experience_image_rate=4",
    "collect.shard_episodes=40",
]


def _run(write_config, tmp_path, *extra):
    loaded = load_pipeline(write_config({"data_dir": str(tmp_path / "data")}), overrides=[*SMALL, *extra])
    (root,) = collect(loaded)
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
    assert names[:2] == ["config.yaml", "index.parquet"] and names[-3:] == ["infants.parquet", "info.json", "skills.parquet"]
    assert all(n.startswith("infant-000-") and n.endswith(".mcap") for n in names[2:-3])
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
    assert set(ep.poses) == {"toy", "tool_tip", "camera"}
    assert ep.camera is not None and (ep.camera.width, ep.camera.height) == (96, 72)
    outcome = ep.records["outcome"][0]
    assert outcome["label"] == ep.meta["detected_event"] and outcome["true_event"] == ep.meta["true_event"]
    # The logged toy pose is the physics state: the episode starts where the config put the toy.
    np.testing.assert_allclose(ep.poses["toy"].position[0, :2], loaded.config.collect.icub_tool.toy_position, atol=1e-6)


def test_skills_are_bound_and_replayed(small_run):
    root, loaded = small_run
    skills = Dataset(root).table("skills")
    rows = Dataset(root).rows
    assert skills, "60 babbling rollouts should discover touch at least"
    assert [s["neuron"] for s in skills] == list(range(len(skills)))
    assert all(s["event"] in ("pull", "touch") and len(s["dmp_params"]) == 35 for s in skills)
    # Every skill seeded by a babbling rollout that caused its target event, then refined by PI^BB.
    pibb = [r for r in rows if r["phase"] == "pibb"]
    assert {r["pibb_sample"] for r in pibb} == {-1, 0, 1, 2}
    # Each PI^BB episode names its refinement (the babbling rollout it started from) and its neuron.
    bound = {s["babbling"]: s["neuron"] for s in skills}
    seeds = {r["babbling"] for r in rows if r["phase"] == "babbling"}
    assert {r["babbling"] for r in pibb} <= seeds and set(bound) <= {r["babbling"] for r in pibb}
    assert all(r["neuron"] == bound.get(r["babbling"], -1) for r in pibb)
    # The infants table: the one explored infant gives the one group (2 events), with all its skills.
    (infant,) = Dataset(root).table("infants")
    assert infant["individual"] == 0 and infant["n_events"] == 2 and infant["neurons"] == [s["neuron"] for s in skills]
    # Experience: every skill from every posture, then every skill after it (unless the toy was lost),
    # experience_repeats times.
    repeats = loaded.config.collect.exploration.experience_repeats
    first = [r for r in rows if r["phase"] == "experience" and r["chain_parent"] == -1]
    assert len(first) == 4 * len(skills) * repeats and {r["repeat"] for r in first} == set(range(repeats))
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
        "collect.infants.explored=2",
        "collect.infants.n_events=[2]",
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


def test_a_diverging_rollout_is_logged_as_failed(write_config, tmp_path, monkeypatch):
    from mindseye.collect.sim import icub_tool as icub_scene

    real_step = icub_scene.ICubToolScene.step

    def step(self, n=1):
        if self.time > 0.1:
            raise SimulationError("icub_tool: non-finite state at t=0.100 s (the simulation diverged)")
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
        "collect.infants.explored=2",
        "collect.infants.n_events=[2]",
    ]
    root, _ = _run(write_config, tmp_path, *extra)
    before = Dataset(root).rows
    # A second run dies in its second infant, after some of its shards were closed.
    from mindseye.collect.exploration import icub_tool as skills

    real = skills.explore_infant

    def dies(ctx, pibb):
        if ctx.infant.index == 1:
            raise KeyboardInterrupt
        return real(ctx, pibb)

    monkeypatch.setattr(skills, "explore_infant", dies)
    with pytest.raises(KeyboardInterrupt):
        _run(write_config, tmp_path, *extra, "seed=1")
    after = Dataset(root).rows  # the finished dataset is untouched
    assert len(after) == len(before) and all(_same(a, b) for a, b in zip(after, before))
    partial = Dataset(root.with_name("icub_tool.partial"))  # the interrupted one has an index of its shards
    assert {r["individual"] for r in partial.rows} == {0} and len(partial.rows) >= 6
    assert sorted({r["file"] for r in partial.rows}) == sorted(p.name for p in partial.root.glob("*.mcap"))
    # what a resume needs stays: the finished task's marker, the rows of the closed shards
    assert [p.name for p in partial.root.glob("*.done.json")] == ["infant-000.done.json"]
    assert [p.name for p in partial.root.glob("*.rows.parquet")] == ["infant-000.rows.parquet"]
    kept = {p.name: p.stat().st_mtime_ns for p in partial.root.glob("infant-000-*.mcap")}
    monkeypatch.undo()
    root2, _ = _run(write_config, tmp_path, *extra, "seed=1")  # resumes: only infant 1 is collected
    assert {p.name: p.stat().st_mtime_ns for p in root.glob("infant-000-*.mcap")} == kept
    assert not list(root.glob("*.done.json")) and not list(root.glob("*.rows.parquet"))
    again = Dataset(root).rows
    assert root2 == root and (len(again) != len(before) or not all(_same(a, b) for a, b in zip(again, before)))
    assert not root.with_name("icub_tool.partial").exists() and not root.with_name("icub_tool.old").exists()


def test_every_json_message_validates_and_the_camera_is_logged(small_run):
    from mindseye.dataset.validate import check_json

    root, _ = small_run
    ds = Dataset(root)
    checked, problems = check_json(ds)
    assert problems == []
    n = len(ds)
    assert checked["/episode"] == 2 * n and checked["/action"] == n and checked["/evidence"] == n
    assert checked["/outcome"] == sum(not r["failed"] for r in ds.rows)
    assert checked["/joint_states"] == sum(r["n_joint_states"] for r in ds.rows)
    for name in ds.files:
        channels = ds.summary(name)["channels"]
        assert channels["/camera/calibration"] == ("foxglove.CameraCalibration", sum(r["file"] == name for r in ds.rows))


RELABEL = """
import json, sys
from mindseye.config.collect import EventConfig
from mindseye.dataset import Dataset
from mindseye.events import relabel
ds = Dataset(sys.argv[1])
same = relabel(ds)
wider = relabel(ds, events=EventConfig(move_threshold=0.10, felt_contact_margin=0.0))
print(json.dumps({"same": same, "wider": wider, "sim": [m for m in ("mujoco", "mink") if m in sys.modules]}))
"""


def test_relabelling_is_one_call_and_needs_no_simulator(small_run):
    import json
    import subprocess
    import sys

    root, _ = small_run
    result = subprocess.run([sys.executable, "-c", RELABEL, str(root)], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    assert out["sim"] == []
    rows = {r["episode_id"]: r for r in Dataset(root).rows}
    # The collection's own thresholds give back what was logged: the labels exactly, the numbers to
    # the last bits (numpy's reductions may round differently on differently aligned image arrays).
    for r in out["same"]:
        logged = rows[r["episode_id"]]
        for k, v in r.items():
            if isinstance(v, float):
                np.testing.assert_allclose(v, logged[k], rtol=1e-12, atol=1e-15, err_msg=k)
            else:
                assert v == logged[k], (r["episode_id"], k)
    # A 10 cm move threshold and no felt contact turn every small move into touch or none.
    moves = ("north", "south", "east", "west")
    for r in out["wider"]:
        logged = rows[r["episode_id"]]
        if (
            logged["detected_event"] in moves
            and np.hypot(logged["seen_after_x"] - logged["seen_before_x"], logged["seen_after_y"] - logged["seen_before_y"])
            < 0.10
        ):
            assert r["detected_event"] in ("touch", "none")
    assert any(r["detected_event"] != rows[r["episode_id"]]["detected_event"] for r in out["wider"])


def test_the_compiled_felt_distance_is_the_reference_to_the_bit_on_logged_tracks(small_run):
    """The felt distance's numba path against its numpy reference on every logged track of a real
    collection, at the logged cap and uncapped."""
    from mindseye.events.icub import FELT_DISTANCE_CAP, icub_record, icub_scene_info
    from mindseye.perception.objects import locate_toy
    from mindseye.scenes import geometry

    root, loaded = small_run
    ds = Dataset(root)
    c = loaded.config.collect
    scene = icub_scene_info(c.icub_tool)
    toy = scene.toy
    compared = near = 0
    for ep in ds.episodes():
        rec = icub_record(ep)
        seen = None if rec.failed else locate_toy(rec.frames[0], rec.camera, toy, c.pc_map, c.events)
        if seen is None or seen.visible < c.events.min_visible:
            continue
        belief = geometry.Cylinder(np.asarray(seen.xy, float), toy.radius, toy.table_top, toy.table_top + 2 * toy.half_height)
        p, q = rec.tool_position.astype(float), rec.tool_quaternion.astype(float)
        for cap in (FELT_DISTANCE_CAP, np.inf):
            ref = geometry.closest_approach_reference(p, q, scene.tool, belief, cap)
            got = geometry._closest_approach_native(p, q, scene.tool, belief, cap)
            assert np.float64(got).tobytes() == np.float64(ref).tobytes(), (ep.meta["episode_id"], cap, ref, got)
        compared += 1
        near += ref < 0.05
    assert compared >= 50 and near >= 10, (compared, near)  # most episodes, many near the toy (the exact solves)


@pytest.mark.slow
@pytest.mark.parametrize("compression", ["lz4", "none"])
def test_another_chunk_encoding_logs_the_same_decoded_content(small_run, tmp_path, compression):
    """The same collection with another chunk compression: other bytes, the same messages (topic, log
    time, payload) in every shard, and the same index and side tables."""
    import pyarrow.parquet as pq
    from mcap.reader import make_reader

    root, _ = small_run
    (other,) = run_collect(tmp_path, *SMALL, "collect.workers=1", f"collect.chunk_compression={compression}")
    shards = sorted(p.name for p in root.glob("*.mcap"))
    assert shards == sorted(p.name for p in other.glob("*.mcap")) and shards

    def messages(path):
        with open(path, "rb") as f:
            reader = make_reader(f)
            chunks = {c.compression for c in reader.get_summary().chunk_indexes}
            return chunks, [(c.topic, m.log_time, m.data) for _, c, m in reader.iter_messages(log_time_order=False)]

    for name in shards:
        (zstd, ours), (theirs_chunks, theirs) = messages(root / name), messages(other / name)
        assert zstd == {"zstd"} and theirs_chunks == {"" if compression == "none" else compression}
        assert ours == theirs, name
        assert (root / name).read_bytes() != (other / name).read_bytes()
    for table in sorted(p.name for p in root.glob("*.parquet")):  # NaN where NaN (pandas' equality)
        assert pq.read_table(root / table).to_pandas().equals(pq.read_table(other / table).to_pandas()), table


@pytest.mark.slow
def test_the_numpy_references_write_the_same_bytes(small_run, tmp_path, monkeypatch):
    """The collection with the compiled felt distance and DMP (small_run) and with their numpy
    references (MINDSEYE_NATIVE=0, inherited by the worker): every shard and table byte-identical."""
    from mindseye.scenes import geometry

    if not geometry._use_native():
        pytest.skip("the compiled felt distance is not used on this machine: both collections would run numpy's")
    root, _ = small_run
    monkeypatch.setenv("MINDSEYE_NATIVE", "0")  # read at each call, here and in a worker alike
    (reference,) = run_collect(tmp_path, *SMALL, "collect.workers=1")
    names = sorted(p.name for p in root.iterdir() if p.suffix in (".mcap", ".parquet"))
    assert names == sorted(p.name for p in reference.iterdir() if p.suffix in (".mcap", ".parquet"))
    for name in names:
        assert (root / name).read_bytes() == (reference / name).read_bytes(), name
