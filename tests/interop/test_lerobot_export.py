"""The LeRobot v3.0 export read back by rerun's LeRobot reader and by plain pyarrow, and a collected
shard converted by ``rerun mcap convert`` (the raw logs open in Rerun without our code)."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from support import REPO, in_code, run_collect

from mindseye.dataset import Dataset
from mindseye.dataset.splits import held_out_episodes
from mindseye.errors import DatasetError
from mindseye.interop.lerobot_export import (
    IMAGE_KEY,
    SIM_TIME_KEY,
    _aggregate,
    _image_stats,
    _stats,
    episode_task,
    export_lerobot,
)

RERUN = Path(sys.executable).parent / "rerun"
FETCH = (
    "collect.scenes=[fetch_sort]",
    "collect.workers=1",
    "collect.fetch_sort.scene.image_width=80",
    "collect.fetch_sort.scene.image_height=60",
    "collect.fetch_sort.exhaustive_depth=1",
    "collect.fetch_sort.random_sequences=0",
    "collect.fetch_sort.test_positions=1",
    "collect.fetch_sort.test_depth=1",
)


@pytest.fixture(scope="module")
def fetch_root(tmp_path_factory) -> Path:
    """A real Fetch dataset: 8 actions x 2 colours at the centre and 8 at one test position, 80x60."""
    (root,) = run_collect(tmp_path_factory.mktemp("collect"), *FETCH)
    return root


@pytest.fixture(scope="module")
def exported(fetch_root, tmp_path_factory) -> Path:
    return export_lerobot(fetch_root, tmp_path_factory.mktemp("lerobot") / "fetch")


def _lerobot_episodes(out: Path) -> list[dict]:
    return pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet").to_pylist()


def _nearest_joint(ep) -> np.ndarray:
    """Our joint states are logged at the frames' own times, so each frame has an exact one."""
    k = np.searchsorted(ep.joints["time"], ep.image_time)
    assert np.array_equal(ep.joints["time"][k], ep.image_time)
    return k


# --- pure parts --------------------------------------------------------------------------------
def test_aggregated_statistics_equal_those_of_all_frames():
    rng = np.random.default_rng(0)
    parts = [rng.normal(i, 1 + i, (n, 3)) for i, n in enumerate((1, 4, 9))]
    agg, whole = _aggregate([_stats(p) for p in parts]), _stats(np.concatenate(parts))
    for key in ("min", "max", "mean", "std"):
        np.testing.assert_allclose(agg[key], whole[key], rtol=1e-12)
    assert agg["count"].tolist() == [14]


def test_image_statistics_are_per_channel_in_0_1():
    images = np.random.default_rng(1).integers(3, 250, (5, 6, 7, 3), dtype=np.uint8)
    got, want = _image_stats(images), _stats(images.reshape(-1, 3) / 255.0)
    for key in ("min", "max", "mean", "std"):
        assert got[key].shape == (3, 1, 1)
        np.testing.assert_allclose(got[key].ravel(), want[key], rtol=1e-12)
    assert got["count"].tolist() == [5]  # frames, as LeRobot counts images


def test_episode_tasks():
    icub = {"scene": "icub_tool", "target_event": "", "skill_event": None}
    assert episode_task({**icub, "phase": "babbling", "posture": "large_gap"}) == "babble from large_gap"
    assert episode_task({**icub, "phase": "pibb", "posture": "small_gap", "target_event": "pull"}) == (
        "refine toward pull from small_gap"
    )
    assert episode_task({**icub, "phase": "experience", "posture": "after:12", "skill_event": "touch"}) == (
        "play the touch skill after another skill"
    )
    fetch = {"scene": "fetch_sort", "action": "ML", "color": "blue"}
    assert episode_task({**fetch, "belief": "Init"}) == "ML the blue object"
    assert episode_task({**fetch, "belief": "AC"}) == "ML the blue object after AC"
    assert episode_task({**fetch, "belief": "N/A"}) == "ML the blue object after a move"


# --- the export -----------------------------------------------------------------------------------
@pytest.mark.slow
def test_rerun_lerobot_reader_finds_the_episodes_images_and_actions(fetch_root, exported):
    from rerun.experimental import LeRobotReader

    ds = Dataset(fetch_root)
    reader = LeRobotReader(exported)
    assert reader.version == "v3"
    assert reader.episodes() == list(range(sum(not r["failed"] for r in ds.rows)))
    ids = [e["mindseye/episode_id"] for e in _lerobot_episodes(exported)]
    assert sorted(ids) == sorted(r["episode_id"] for r in ds.rows if not r["failed"])
    for index in reader.episodes():
        ep = ds.episode(ids[index])
        got: dict[str, list] = {}
        for chunk in reader.stream(index).to_chunks():
            if not chunk.is_static:
                batch = chunk.to_record_batch()
                assert batch.column("frame_index").to_pylist() == list(range(len(ep.images)))
                column = next(n for n in batch.schema.names if ":" in n and not n.startswith("rerun."))
                values = batch.column(column).to_pylist()  # per frame: the 7 scalars, or a list of one blob / text
                got[str(chunk.entity_path)] = values if column == "Scalars:scalars" else [v[0] for v in values]
        images = [cv2.imdecode(np.frombuffer(bytes(b), np.uint8), cv2.IMREAD_COLOR)[:, :, ::-1] for b in got[f"/{IMAGE_KEY}"]]
        assert np.array_equal(np.stack(images), ep.images)  # PNG is lossless
        k = _nearest_joint(ep)
        assert np.array_equal(np.asarray(got["/action"]), ep.joints["target"][k].astype(np.float32))
        assert np.array_equal(np.asarray(got["/observation.state"]), ep.joints["position"][k].astype(np.float32))
        assert got["/task"] == [f"{ep.meta['action']} the {ep.meta['color']} object"] * len(ep.images)


@pytest.mark.slow
def test_info_stats_and_tables_read_with_plain_pyarrow(fetch_root, exported):
    ds = Dataset(fetch_root)
    rows = [r for r in ds.rows if not r["failed"]]
    info = json.loads((exported / "meta/info.json").read_text())
    n_frames = sum(r["n_images"] for r in rows)
    assert (info["codebase_version"], info["robot_type"], info["total_episodes"], info["total_frames"]) == (
        "v3.0",
        "fetch",
        len(rows),
        n_frames,
    )
    assert info["fps"] == 10  # the Fetch has no frame rate of its own: a frame before and one after each action
    # the test split: the episodes the learn stage holds out of the dataset itself (here the 8 of the test position)
    held = held_out_episodes("fetch_sort", ds.rows)
    test = {e["episode_index"] for e in _lerobot_episodes(exported) if e["mindseye/episode_id"] in held}

    def indexes(spec: str) -> set[int]:
        return {i for part in spec.split(",") for i in range(*map(int, part.split(":")))}

    assert len(test) == 8 and indexes(info["splits"]["test"]) == test
    assert indexes(info["splits"]["train"]) == set(range(len(rows))) - test
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    assert info["features"][IMAGE_KEY] == {"dtype": "image", "shape": [60, 80, 3], "names": ["height", "width", "channels"]}
    assert len(info["features"]["action"]["names"]) == 7

    data = pq.read_table(exported / "data/chunk-000/file-000.parquet")
    assert data.num_rows == n_frames
    assert data.column("index").to_pylist() == list(range(n_frames))
    episodes = _lerobot_episodes(exported)
    for e in episodes:
        part = data.slice(e["dataset_from_index"], e["length"])
        assert set(part.column("episode_index").to_pylist()) == {e["episode_index"]}
        assert part.column("frame_index").to_pylist() == list(range(e["length"]))
    for e in episodes:  # LeRobot's loader: timestamps 1 / fps apart to 1e-4 s; the true times kept beside
        part = data.slice(e["dataset_from_index"], e["length"])
        stamps = np.asarray(part.column("timestamp").to_pylist(), np.float64)
        np.testing.assert_allclose(np.diff(stamps), 1 / info["fps"], atol=1e-4)
        assert stamps[0] == 0.0
        source = ds.episode(e["mindseye/episode_id"])
        np.testing.assert_array_equal(part.column(SIM_TIME_KEY).to_numpy(), source.image_time.astype(np.float32))
    tasks = pq.read_table(exported / "meta/tasks.parquet").to_pylist()
    assert [t["task_index"] for t in tasks] == list(range(info["total_tasks"]))
    assert {t["task"] for t in tasks} == {episode_task(r) for r in rows}
    assert {t["task"] for t in tasks} >= {f"{r['action']} the {r['color']} object" for r in rows if r["belief"] == "Init"}

    stats = json.loads((exported / "meta/stats.json").read_text())
    state = np.stack(data.column("observation.state").to_pylist())
    for name, value in _stats(state).items():
        np.testing.assert_allclose(stats["observation.state"][name], value, rtol=1e-9, atol=1e-12)
    pixels = np.stack(
        [cv2.imdecode(np.frombuffer(im["bytes"], np.uint8), cv2.IMREAD_COLOR) for im in data.column(IMAGE_KEY).to_pylist()]
    )
    rgb = pixels[..., ::-1].reshape(-1, 3) / 255.0
    np.testing.assert_allclose(np.asarray(stats[IMAGE_KEY]["mean"]).ravel(), rgb.mean(0), rtol=1e-9)
    np.testing.assert_allclose(np.asarray(stats[IMAGE_KEY]["std"]).ravel(), rgb.std(0), rtol=1e-9)
    assert stats[IMAGE_KEY]["count"] == [n_frames]


@pytest.mark.slow
def test_lerobot_reads_the_tasks_as_its_pandas_index(exported):
    pd = pytest.importorskip("pandas")
    tasks = pd.read_parquet(exported / "meta/tasks.parquet")
    assert tasks.index.name == "task"
    assert tasks.loc["PL the red object"].task_index == 1


@pytest.mark.slow
def test_failed_episodes_are_left_out_and_data_files_roll_over(fetch_root, tmp_path):
    from rerun.experimental import LeRobotReader

    root = shutil.copytree(fetch_root, tmp_path / "fetch_sort")
    index = pq.read_table(root / "index.parquet")
    failed = np.isin(index.column("episode_id").to_numpy(), [3, 10])
    index = index.set_column(index.schema.get_field_index("failed"), "failed", pa.array(failed))
    pq.write_table(index, root / "index.parquet")

    out = export_lerobot(root, tmp_path / "lerobot", data_files_size_in_mb=0.05)
    files = sorted((out / "data/chunk-000").glob("file-*.parquet"))
    assert len(files) > 2
    episodes = _lerobot_episodes(out)
    assert [e["mindseye/episode_id"] for e in episodes] == [i for i in range(len(failed)) if i not in (3, 10)]
    assert {e["data/file_index"] for e in episodes} == set(range(len(files)))
    reader = LeRobotReader(out)
    assert reader.episodes() == list(range(len(failed) - 2))
    ds = Dataset(root)
    for e in episodes:  # each episode's row span found in its own file, after the first one too
        ep = ds.episode(e["mindseye/episode_id"])
        (actions,) = [
            c for c in reader.stream(e["episode_index"]).to_chunks() if str(c.entity_path) == "/action" and not c.is_static
        ]
        values = actions.to_record_batch().column("Scalars:scalars").to_pylist()
        assert np.array_equal(np.asarray(values), ep.joints["target"][_nearest_joint(ep)].astype(np.float32))


@pytest.mark.slow
def test_export_refuses_a_folder_that_is_not_empty(fetch_root, tmp_path):
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "x").write_text("")
    with pytest.raises(DatasetError) as raised:
        export_lerobot(fetch_root, tmp_path / "out")
    assert str(raised.value) == f"{tmp_path / 'out'}: exists and is not empty"
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "mindseye",
            "export",
            "lerobot",
            fetch_root.name,
            str(tmp_path / "new"),
            "--fps",
            "0",
            "--set",
            f"data_dir={fetch_root.parent}",
        ],  # fmt: skip
        capture_output=True,
        text=True,
    )
    assert (out.returncode, out.stderr) == (1, "mindseye: fps 0.0: must be above 0\n") and not (tmp_path / "new").exists()


# --- the raw logs in Rerun ----------------------------------------------------------------------
def _timed(chunks, entity: str) -> pa.Table:
    """The temporal rows of ``entity`` in a converted recording, with their log time [ns]."""
    tables = [pa.Table.from_batches([c.to_record_batch()]) for c in chunks if str(c.entity_path) == entity and not c.is_static]
    table = pa.concat_tables(tables, promote_options="default")
    return table.append_column("log_ns", table.column("message_log_time").cast(pa.int64()))


@pytest.mark.slow
def test_rerun_mcap_convert_gives_a_recording_with_the_images_and_transforms(fetch_root, tmp_path):
    import rerun as rr

    ds = Dataset(fetch_root)
    shard = ds.files[0]
    rrd = tmp_path / "shard.rrd"
    subprocess.run([RERUN, "mcap", "convert", fetch_root / shard, "-o", rrd], check=True, capture_output=True)
    subprocess.run([RERUN, "rrd", "verify", rrd], check=True, capture_output=True)

    chunks = list(rr.chunk.RrdReader(rrd).stream())
    assert {"/camera/image", "/camera/calibration", "/tf", "/joint_states", "/episode"} <= {str(c.entity_path) for c in chunks}
    images, tf = _timed(chunks, "/camera/image"), _timed(chunks, "/tf")
    by_time = dict(zip(images.column("log_ns").to_pylist(), images.column("Image:buffer").to_pylist()))
    formats = images.column("Image:format").to_pylist()
    assert {(f[0]["width"], f[0]["height"]) for f in formats} == {(80, 60)}
    episodes = [r for r in ds.rows if r["file"] == shard]
    assert len(by_time) == sum(r["n_images"] for r in episodes)
    names = ("log_ns", "Transform3D:child_frame", "Transform3D:translation", "Transform3D:quaternion")
    gripper = {t: (p[0], q[0]) for t, c, p, q in zip(*(tf.column(n).to_pylist() for n in names)) if c == ["gripper"]}
    for row in episodes:
        ep = ds.episode(row["episode_id"])
        for t, image in zip(ep.image_time, ep.images):
            (buffer,) = by_time[row["start_ns"] + round(t * 1e9)]
            assert np.array_equal(np.asarray(buffer, np.uint8).reshape(image.shape), image)
        track = ep.poses["gripper"]
        for t, position, wxyz in zip(track.time, track.position, track.quaternion):
            p, xyzw = gripper[row["start_ns"] + round(t * 1e9)]
            np.testing.assert_allclose(p, position, atol=1e-6)
            np.testing.assert_allclose(xyzw, np.r_[wxyz[1:], wxyz[0]], atol=1e-6)  # Rerun stores x, y, z, w


def test_the_readme_reads_a_dataset_with_plain_mcap_and_pyarrow(fetch_root):
    """docs/datasets.md's example, run as written on a collected dataset, in a process that cannot import
    mindseye or mujoco."""
    text = (REPO / "docs" / "datasets.md").read_text()
    start = text.index("**Without our package.**")
    (code,) = re.findall(r"```python\n(.*?)\n```", text[start : start + 3000], re.S)[:1]
    code = code.replace('root = "data/fetch_sort"', f"root = {str(fetch_root)!r}")
    guard = "import sys\nfor m in ('mindseye', 'mujoco'):\n    sys.modules[m] = None  # importing them now fails\n"
    out = subprocess.run([sys.executable, "-c", guard + code], capture_output=True, text=True, cwd=fetch_root)
    assert out.returncode == 0, out.stderr
    ds = Dataset(fetch_root)
    first = next(r for r in ds.rows if not r["failed"])
    images = ds.episode(first["episode_id"]).images
    lines = out.stdout.strip().splitlines()
    assert len(lines) == len(images) and all(f"foxglove.RawImage {images.shape[1:]}" in line for line in lines)


def test_an_export_imports_back_as_a_generic_dataset_and_learns(fetch_root, exported, tmp_path):
    from mindseye.config.learn import LearnConfig
    from mindseye.interop.lerobot_import import import_lerobot
    from mindseye.learn.stage import learn

    out, n, skipped, _ = import_lerobot(exported, tmp_path / "back")
    original = {r["episode_id"]: r for r in Dataset(fetch_root).rows}
    meta = {e["episode_index"]: e["mindseye/episode_id"] for e in _lerobot_episodes(exported)}
    back = Dataset(out)
    assert n == len(back) == len(meta) and skipped == 0
    for row in back.rows[:4]:  # PNG both ways: the frames come back exactly, the task as the action
        source = Dataset(fetch_root).episode(meta[row["source_episode"]])
        np.testing.assert_array_equal(back.episode(row["episode_id"]).images, source.images[[0, -1]])
        assert row["action"] == episode_task(original[source.meta["episode_id"]])
    # the export's test split came back: the learn stage holds out of the import what it held out of the source
    held = held_out_episodes("fetch_sort", Dataset(fetch_root).rows)
    assert {r["source_episode"] for r in back.rows if r["split"] == "test"} == {i for i, e in meta.items() if e in held}
    result = learn(in_code(LearnConfig(datasets=("back",), workers=1), tmp_path), strict=True)
    (card,) = result.cards["back"]
    assert card["map_channels"] == ["red", "green", "blue"] and card["metrics"]["imagery"]["transitions"] > 0
