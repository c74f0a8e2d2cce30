"""``mindseye import lerobot``: a LeRobot v3 dataset written by hand (another robot, another image
size, text tasks, a test split; images in the data files, or a video) imported and learned."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from support import REPO

from mindseye.cli import main
from mindseye.dataset import Dataset
from mindseye.errors import DatasetError
from mindseye.interop.lerobot_import import import_lerobot, parse_channel

H, W = 96, 128
TASKS = ["push the cube left", "push the cube right", "leave the cube"]
STEP = {0: -16, 1: 16, 2: 0}


def _frame(col: int) -> np.ndarray:
    img = np.full((H, W, 3), (90, 80, 70), np.uint8)  # a brown table
    img[40:56, col : col + 16] = (30, 200, 40)  # a green cube
    return img


def _png(rgb: np.ndarray) -> bytes:
    return cv2.imencode(".png", rgb[:, :, ::-1])[1].tobytes()


def write_lerobot(
    root: Path, n: int = 30, frames: int = 4, video: bool = False, dt: float = 0.1, files: int = 1, per_video: int = 0
) -> Path:
    """A LeRobot v3.0 folder: ``n`` episodes of ``frames`` frames of a green cube pushed per task,
    ``dt`` s apart, the frames over ``files`` data files (in two chunks when more than one); with
    ``video``, ``per_video`` episodes to a video file (0: all in one)."""
    rng = np.random.default_rng(0)
    key = "observation.images.top"
    rows, episodes, index = [], [], 0
    clips = []
    for k in range(n):
        task, col = int(rng.integers(0, 3)), int(rng.choice([32, 48, 64]))
        images = [_frame(col + round(STEP[task] * f / (frames - 1))) for f in range(frames)]
        clips += images
        for f, img in enumerate(images):
            row = {"index": index, "episode_index": k, "frame_index": f, "timestamp": f * dt, "task_index": task}
            row["observation.state"] = [0.1 * f, 0.0]
            row["cube_col"] = col + round(STEP[task] * f / (frames - 1))  # where the cube's left edge is
            if not video:
                row[key] = {"bytes": _png(img), "path": None}
            rows.append(row)
            index += 1
        ep = {"episode_index": k, "tasks": [TASKS[task]], "length": frames, "dataset_from_index": index - frames}
        ep |= {"dataset_to_index": index, "data/chunk_index": 0, "data/file_index": 0}
        if video:
            file = k // per_video if per_video else 0
            start = (index - frames - (file * per_video * frames)) / 10  # from the start of its own file
            ep |= {f"videos/{key}/chunk_index": 0, f"videos/{key}/file_index": file}
            ep |= {f"videos/{key}/from_timestamp": start, f"videos/{key}/to_timestamp": start + frames / 10}
        episodes.append(ep)
    (root / "meta" / "episodes" / "chunk-000").mkdir(parents=True)
    camera = {"dtype": "video" if video else "image", "shape": [H, W, 3], "names": ["height", "width", "channel"]}
    info = {
        "codebase_version": "v3.0",
        "robot_type": "so100",
        "fps": 10,
        "total_episodes": n,
        "splits": {"train": f"0:{max(n - 6, 0)}", "test": f"{max(n - 6, 0)}:{n}"},
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4",
        "features": {key: camera, "observation.state": {"dtype": "float32", "shape": [2], "names": None}},
    }
    (root / "meta" / "info.json").write_text(json.dumps(info))
    pq.write_table(pa.table({"task_index": list(range(3)), "task": TASKS}), root / "meta" / "tasks.parquet")
    pq.write_table(pa.Table.from_pylist(episodes), root / "meta" / "episodes" / "chunk-000" / "file-000.parquet")
    for part in range(files):  # LeRobot rolls over to a new file (and chunk) as a file fills
        path = root / "data" / f"chunk-{part // 2:03d}" / f"file-{part % 2:03d}.parquet"
        path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.Table.from_pylist(rows[part::files]), path)
    if video:
        step = (per_video or n) * frames
        for file, at in enumerate(range(0, len(clips), step)):
            path = root / "videos" / key / "chunk-000" / f"file-{file:03d}.mp4"
            path.parent.mkdir(parents=True, exist_ok=True)
            out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 10, (W, H))
            if not out.isOpened():
                pytest.skip("this OpenCV build cannot write an mp4v video")
            for img in clips[at : at + step]:
                out.write(img[:, :, ::-1])
            out.release()
    return root


def _config(tmp_path: Path) -> str:
    path = tmp_path / "pipeline.yaml"
    path.write_text((REPO / "pipeline.yaml").read_text())
    return str(path)


def test_a_hand_written_lerobot_dataset_imports_and_learns_end_to_end(tmp_path, capsys):
    src = write_lerobot(tmp_path / "so100")
    cfg = _config(tmp_path)
    data = tmp_path / "data"
    sets = ["--set", f"data_dir={data}"]
    assert main(["import", "lerobot", str(src), "pushes", "--config", cfg, *sets, "--channel", "cube=40-85"]) == 0
    assert "import: 30 episodes written to" in capsys.readouterr().out
    ds = Dataset(data / "pushes")
    assert ds.scene == "generic" and ds.info["map_channels"][0]["name"] == "cube"
    first = ds.episode(ds.rows[0]["episode_id"])
    assert first.images.shape == (2, H, W, 3) and first.image_time.tolist() == [0.0, 0.3]
    assert sum(r["split"] == "test" for r in ds.rows) == 6 and {r["task"] for r in ds.rows} <= set(TASKS)
    assert main(["learn", "--config", cfg, *sets, "--set", "learn.datasets=[pushes]", "--set", "learn.workers=1"]) == 0
    out = capsys.readouterr().out
    assert "learn pushes: 1 models, imagery kernel" in out
    card = json.loads((data / "models" / "pushes" / "source-000" / "card.json").read_text())
    m = card["metrics"]["imagery"]
    assert card["metrics"]["train_transitions"] == 24 and m["transitions"] == 6
    assert m["moved"]["iou"] > m["moved"]["no_change_iou"] and m["all"]["iou"] > 0.9


def test_the_task_text_is_the_action_and_its_images_are_the_first_and_last_frames(tmp_path):
    src = write_lerobot(tmp_path / "so100", n=6)
    out, n, skipped, _ = import_lerobot(src, tmp_path / "pushes", channels=[parse_channel("cube=40-85")])
    assert (n, skipped) == (6, 0)
    ds = Dataset(out)
    episodes = pq.read_table(src / "meta" / "episodes" / "chunk-000" / "file-000.parquet").to_pylist()
    frames = pq.read_table(src / "data" / "chunk-000" / "file-000.parquet").to_pylist()
    for row, ep in zip(ds.rows, episodes):
        assert row["action"] == row["task"] == ep["tasks"][0] and row["source_episode"] == ep["episode_index"]
        mine = [f for f in frames if f["episode_index"] == ep["episode_index"]]
        got = ds.episode(row["episode_id"]).images
        for image, frame in zip(got, (mine[0], mine[-1])):
            np.testing.assert_array_equal(
                image, cv2.imdecode(np.frombuffer(frame["observation.images.top"]["bytes"], np.uint8), 1)[:, :, ::-1]
            )


def test_a_video_dataset_imports_its_first_and_last_frames(tmp_path):
    src = write_lerobot(tmp_path / "so100", n=4, video=True)
    out, n, _, _ = import_lerobot(src, tmp_path / "pushes", channels=[parse_channel("cube=40-85")])
    ds = Dataset(out)
    frames = pq.read_table(src / "data" / "chunk-000" / "file-000.parquet").to_pylist()
    for row in ds.rows:
        ep = ds.episode(row["episode_id"])
        mine = [f for f in frames if f["episode_index"] == row["source_episode"]]
        # the cube's left edge in the decoded frames (video is lossy: located, not compared pixel by pixel)
        for image, frame in zip(ep.images, (mine[0], mine[-1])):
            cols = np.flatnonzero((image[48, :, 1] > 150) & (image[48, :, 0] < 100))
            assert cols.size and abs(int(cols[0]) - frame["cube_col"]) <= 2


def test_frames_spread_over_files_and_chunks_and_long_episodes_import(tmp_path):
    # 40 s between frames: an episode of 120 s, longer than an episode's log-time slot
    src = write_lerobot(tmp_path / "so100", n=5, dt=40.0, files=3)
    assert len(list((src / "data").glob("chunk-*/file-*.parquet"))) == 3
    out, n, skipped, _ = import_lerobot(src, tmp_path / "long", channels=[parse_channel("cube=40-85")])
    ds = Dataset(out)
    assert (n, skipped) == (5, 0) and not (tmp_path / "long.partial").exists()
    assert ds.episode(ds.rows[0]["episode_id"]).image_time.tolist() == [0.0, 1.0]  # too long for the slot: 0 and 1 s


def test_a_failed_import_leaves_no_dataset(tmp_path):
    src = write_lerobot(tmp_path / "so100", n=3)
    path = src / "data" / "chunk-000" / "file-000.parquet"
    rows = pq.read_table(path).to_pylist()
    rows[-1]["observation.images.top"] = {"bytes": b"not a png", "path": None}
    pq.write_table(pa.Table.from_pylist(rows), path)
    with pytest.raises(DatasetError, match="undecodable image"):
        import_lerobot(src, tmp_path / "broken", strict=True)
    assert not (tmp_path / "broken").exists() and not (tmp_path / "broken.partial").exists()
    # without --strict the readable episodes are imported and the other one named
    out, n, short, failed = import_lerobot(src, tmp_path / "kept")
    assert (n, short) == (2, 0) and failed == [f"{src}: episode 2: undecodable image"]
    assert [r["source_episode"] for r in Dataset(out).rows] == [0, 1]


def test_import_refuses_what_it_cannot_read(tmp_path):
    src = write_lerobot(tmp_path / "so100", n=2)
    info = json.loads((src / "meta" / "info.json").read_text())
    with pytest.raises(DatasetError, match="no image or video feature 'cam'"):
        import_lerobot(src, tmp_path / "a", image="cam")
    (src / "meta" / "info.json").write_text(json.dumps(info | {"codebase_version": "v2.1"}))
    with pytest.raises(DatasetError, match="codebase_version 'v2.1'; mindseye imports v3.0"):
        import_lerobot(src, tmp_path / "b")
    with pytest.raises(ValueError, match="expected NAME=LOW-HIGH"):
        parse_channel("cube")


def _import(tmp_path, src, *extra, name="x"):
    cfg = _config(tmp_path)
    return subprocess.run(
        [sys.executable, "-m", "mindseye", "import", "lerobot", str(src), name, "--config", cfg,
         "--set", f"data_dir={tmp_path / 'data'}", "--channel", "cube=40-85", *extra],
        capture_output=True, text=True,
    )  # fmt: skip


@pytest.mark.parametrize(
    ("change", "line"),
    [
        ({"features": 3}, "features: expected a mapping of feature names to their description, got 3"),
        ({"fps": "ten"}, 'fps: expected a number above 0, got "ten"'),
        ({"splits": {"test": "5-8"}}, 'splits.test: expected episode ranges "a:b[,c:d]", got "5-8"'),
        ([1, 2], "(top level): expected a JSON object, got [1, 2]"),
    ],
)
def test_a_malformed_info_json_is_one_line_naming_file_and_key_and_writes_nothing(tmp_path, change, line):
    src = write_lerobot(tmp_path / "so100", n=3)
    info = json.loads((src / "meta" / "info.json").read_text())
    (src / "meta" / "info.json").write_text(json.dumps(info | change if isinstance(change, dict) else change))
    out = _import(tmp_path, src)
    assert (out.returncode, out.stderr) == (1, f"mindseye: {src / 'meta' / 'info.json'}: {line}\n")
    assert not (tmp_path / "data").exists()


def test_a_video_path_template_that_matches_no_file_is_named(tmp_path):
    src = write_lerobot(tmp_path / "so100", n=4, video=True)
    (src / "videos").rename(src / "video")  # the files lie elsewhere than info.json's template says
    out = _import(tmp_path, src)
    template = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
    assert (out.returncode, out.stderr) == (
        1,
        f"mindseye: {src / 'meta' / 'info.json'}: video_path {template!r} matches no file under {src}\n",
    )
    assert not (tmp_path / "data").exists()


def test_missing_video_files_leave_their_episodes_out_named_and_exit_1(tmp_path):
    src = write_lerobot(tmp_path / "so100", n=6, video=True, per_video=2)  # three video files
    missing = src / "videos" / "observation.images.top" / "chunk-000" / "file-001.mp4"
    missing.unlink()  # episodes 2 and 3
    out = _import(tmp_path, src)
    assert out.returncode == 1 and "import: 4 episodes written to" in out.stdout
    assert out.stderr.splitlines() == [
        f"mindseye: {src}: episode 2: video file {missing} missing",
        f"mindseye: {src}: episode 3: video file {missing} missing",
        "mindseye import: 2 episodes could not be read (above); the others were imported",
    ]
    assert [r["source_episode"] for r in Dataset(tmp_path / "data" / "x").rows] == [0, 1, 4, 5]
    strict = _import(tmp_path, src, "--strict", name="y")
    assert strict.returncode == 1 and strict.stderr == f"mindseye: {src}: episode 2: video file {missing} missing\n"
    assert not (tmp_path / "data" / "y").exists() and not (tmp_path / "data" / "y.partial").exists()


def test_an_import_source_that_is_not_a_folder_is_one_line(tmp_path):
    out = _import(tmp_path, tmp_path / "nowhere")
    assert (out.returncode, out.stderr) == (
        1,
        f"mindseye: {tmp_path / 'nowhere'}: no such folder (SRC is the LeRobot v3 dataset folder)\n",
    )
