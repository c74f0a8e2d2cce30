"""Export a dataset as a LeRobot v3.0 dataset, written with pyarrow alone (lerobot is not needed).

The layout is LeRobot's (``lerobot/datasets/utils.py``: ``INFO_PATH``, ``DEFAULT_DATA_PATH``,
``DEFAULT_EPISODES_PATH``, ``DEFAULT_TASKS_PATH``, ``STATS_PATH``; ``CODEBASE_VERSION = "v3.0"``)::

    OUT/
        meta/info.json                              codebase_version, fps, features {dtype, shape, names}, path templates,
                                                    splits (test: the learn stage's held-out episodes)
        meta/stats.json                             per feature: min, max, mean, std, count (images per channel, in [0, 1])
        meta/tasks.parquet                          task_index and task (the pandas index, as LeRobot reads it)
        meta/episodes/chunk-000/file-000.parquet    one row per episode: tasks, length, data file, rows, stats/<feature>/<stat>
        data/chunk-000/file-000.parquet             one row per frame; file-001 ... once a file holds data_files_size_in_mb

One LeRobot episode per dataset episode (an iCub DMP rollout, a Fetch IK action), one frame per camera
frame. Frame columns:

==========================  ==========================  =========================================================
column                      type                        content
==========================  ==========================  =========================================================
observation.images.camera   struct<bytes, path>         the camera frame as PNG (lossless; the HF ``Image`` struct)
observation.state           float32[n_joints]           arm joint positions [rad] of the joint state nearest the frame
action                      float32[n_joints]           the joint targets [rad] being executed at that joint state
observation.sim_time        float32[1]                  s from the episode start, when the frame was taken (simulation time)
timestamp                   float32                     frame_index / fps: the frame's place at the declared rate
frame_index, episode_index  int64                       the frame in its episode; the episode (0, 1, ... in export order)
index, task_index           int64                       the frame in the whole export; its task in meta/tasks.parquet
==========================  ==========================  =========================================================

Frames are not resampled: every logged frame is exported once, none is duplicated or invented, so
the frames are not evenly spaced in time (babbling and PI^BB rollouts keep only their first and last
frame, a Fetch action its frame before and after, an experience rollout its 10 Hz frames and the
one taken when the toy came to rest). LeRobot expects ``timestamp`` to step by exactly ``1 / fps``
(its loader checks it to 1e-4 s), so ``timestamp`` is ``frame_index / fps`` and each frame's own
simulation time is kept in ``observation.sim_time``. ``fps`` defaults to the dataset's own frame
rate where it has one (the iCub's experience frames, ``collect.exploration.experience_image_rate``)
and to 10 Hz otherwise. Tasks (:func:`episode_task`):
iCub ``babble from large_gap``, ``refine toward touch from tool_behind_toy``, ``play the touch skill
from small_gap`` (``... after another skill`` for a chained one); Fetch ``PL the red object``,
``ML the red object after AC`` (the belief it was taken in, unless Init).

LeRobot has no field for a failed episode, so failed episodes (and any without a frame) are left out;
``meta/episodes`` keeps each one's ``episode_id`` in our ``index.parquet`` as ``mindseye/episode_id``.
"""

from __future__ import annotations

import itertools
import json
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from mcap.reader import make_reader

from mindseye.dataset.format import CHANNELS
from mindseye.dataset.reader import Dataset, Episode
from mindseye.dataset.splits import held_out_episodes
from mindseye.errors import DatasetError
from mindseye.vocab import INIT, NOT_APPLICABLE

__all__ = ["CODEBASE_VERSION", "IMAGE_KEY", "episode_task", "export_lerobot"]

CODEBASE_VERSION = "v3.0"
INFO_PATH = "meta/info.json"
STATS_PATH = "meta/stats.json"
TASKS_PATH = "meta/tasks.parquet"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
CHUNKS_SIZE = 1000  # files per chunk folder
DATA_FILES_SIZE_IN_MB = 100
VIDEO_FILES_SIZE_IN_MB = 200  # declared as LeRobot does; no video is written
IMAGE_KEY = "observation.images.camera"
SIM_TIME_KEY = "observation.sim_time"  # each frame's own simulation time (timestamp steps by 1 / fps)
DEFAULT_FPS = 10.0  # the declared rate of a dataset with no frame rate of its own (the Fetch: frames before and after)
ROBOT_TYPES = {"icub_tool": "icub", "fetch_sort": "fetch"}

_ARROW = {"float32": pa.float32(), "int64": pa.int64()}
_IMAGE = pa.struct([("bytes", pa.binary()), ("path", pa.string())])  # datasets.Image's storage
Stats = dict[str, np.ndarray]  # min, max, mean, std, count


def episode_task(row: dict[str, Any]) -> str:
    """The task string of an episode, from its index row. A Fetch action names the belief it was
    taken in (Table 2: the action before it) unless that is Init: "ML the red object" moves the
    object only after an approach, so a task text without it would give one label to a push and
    to a sweep through air."""
    if row["scene"] == "fetch_sort":
        text = f"{row['action']} the {row['color']} object"
        belief = row.get("belief") or INIT
        if belief == INIT:
            return text
        return f"{text} after a move" if belief == NOT_APPLICABLE else f"{text} after {belief}"
    posture = row["posture"]
    start = "after another skill" if posture.startswith("after:") else f"from {posture}"
    if row["phase"] == "babbling":
        return f"babble {start}"
    if row["phase"] == "pibb":
        return f"refine toward {row['target_event']} {start}"
    return f"play the {row['skill_event']} skill {start}"


def _features(height: int, width: int, joints: list[str]) -> dict[str, dict[str, Any]]:
    """The feature table of info.json; LeRobot's five default features come last, as it orders them."""
    scalar = {"shape": [1], "names": None}
    return {
        IMAGE_KEY: {"dtype": "image", "shape": [height, width, 3], "names": ["height", "width", "channels"]},
        "observation.state": {"dtype": "float32", "shape": [len(joints)], "names": joints},
        "action": {"dtype": "float32", "shape": [len(joints)], "names": joints},
        SIM_TIME_KEY: {"dtype": "float32", **scalar},
        "timestamp": {"dtype": "float32", **scalar},
        "frame_index": {"dtype": "int64", **scalar},
        "episode_index": {"dtype": "int64", **scalar},
        "index": {"dtype": "int64", **scalar},
        "task_index": {"dtype": "int64", **scalar},
    }


def _schema(features: dict[str, dict[str, Any]]) -> pa.Schema:
    """The data files' Arrow schema, with the Hugging Face ``datasets`` features in its metadata
    (``Sequence`` with a length reads as a fixed-size list in every datasets version)."""
    fields: list[pa.Field] = []
    hf: dict[str, dict[str, Any]] = {}  # the Hugging Face feature of each key
    for key, ft in features.items():
        if ft["dtype"] == "image":
            fields.append(pa.field(key, _IMAGE))
            hf[key] = {"_type": "Image"}
        elif ft["shape"] == [1]:
            fields.append(pa.field(key, _ARROW[ft["dtype"]]))
            hf[key] = {"dtype": ft["dtype"], "_type": "Value"}
        else:
            fields.append(pa.field(key, pa.list_(_ARROW[ft["dtype"]], ft["shape"][0])))
            hf[key] = {"feature": {"dtype": ft["dtype"], "_type": "Value"}, "length": ft["shape"][0], "_type": "Sequence"}
    return pa.schema(fields, metadata={"huggingface": json.dumps({"info": {"features": hf}})})


def _png(rgb: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(rgb[:, :, ::-1]))  # OpenCV writes BGR
    if not ok:
        raise DatasetError("PNG encoding failed")
    return buf.tobytes()


def _nearest(times: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Index into ``times`` (T,) of the sample nearest each of ``at`` (N,)."""
    return np.abs(times[None, :] - at[:, None]).argmin(axis=1)


def _stats(x: np.ndarray) -> Stats:
    """LeRobot's per-feature statistics of ``x`` (N, d): each (d,), count (1,)."""
    return {"min": x.min(0), "max": x.max(0), "mean": x.mean(0), "std": x.std(0), "count": np.array([len(x)])}


def _image_stats(images: np.ndarray) -> Stats:
    """Per channel over every pixel of (N, H, W, 3) uint8, scaled to [0, 1] and shaped (3, 1, 1) as LeRobot
    keeps them; count is the number of frames. Computed from each channel's 256-bin histogram: exact,
    and much cheaper than reducing the float pixels."""
    values = np.arange(256) / 255.0
    hist = np.stack([np.bincount(images[..., c].ravel(), minlength=256) for c in range(3)])  # (3, 256)
    n = hist.sum(1)
    mean = hist @ values / n
    std = np.sqrt((hist * (values - mean[:, None]) ** 2).sum(1) / n)
    seen = hist > 0
    low, high = values[seen.argmax(1)], values[255 - seen[:, ::-1].argmax(1)]
    out = {"min": low, "max": high, "mean": mean, "std": std}
    return {k: v.reshape(3, 1, 1) for k, v in out.items()} | {"count": np.array([len(images)])}


def _aggregate(parts: list[Stats]) -> Stats:
    """Dataset statistics from per-episode ones, weighted by count (exact for mean and std, as
    LeRobot's ``aggregate_feature_stats`` combines them)."""
    counts = np.array([p["count"][0] for p in parts], dtype=float)
    means = np.stack([p["mean"] for p in parts])
    w = counts.reshape(-1, *([1] * (means.ndim - 1)))
    mean = (w * means).sum(0) / counts.sum()
    var = (w * (np.stack([p["std"] for p in parts]) ** 2 + (means - mean) ** 2)).sum(0) / counts.sum()
    return {
        "min": np.min(np.stack([p["min"] for p in parts]), 0),
        "max": np.max(np.stack([p["max"] for p in parts]), 0),
        "mean": mean,
        "std": np.sqrt(var),
        "count": np.array([int(counts.sum())]),
    }


@dataclass
class _DataFiles:
    """The data Parquet files, one writer open at a time: a new file once one holds ``limit`` bytes."""

    root: Path
    schema: pa.Schema
    limit: int
    chunk: int = 0
    file: int = 0
    size: int = 0
    writer: pq.ParquetWriter | None = field(default=None, repr=False)

    def write(self, table: pa.Table) -> tuple[int, int]:
        """Append one episode (one row group); returns the (chunk, file) index holding it."""
        if self.writer is not None and self.size + table.nbytes > self.limit:
            self.close()
            self.chunk, self.file = (self.chunk + 1, 0) if self.file == CHUNKS_SIZE - 1 else (self.chunk, self.file + 1)
        if self.writer is None:
            path = self.root / DATA_PATH.format(chunk_index=self.chunk, file_index=self.file)
            path.parent.mkdir(parents=True, exist_ok=True)
            self.writer, self.size = pq.ParquetWriter(path, self.schema), 0
        self.writer.write_table(table)
        self.size += table.nbytes
        return self.chunk, self.file

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None


def _joint_names(ds: Dataset, row: dict[str, Any]) -> list[str]:
    """The arm's joint names, from the first ``/joint_states`` message of an episode (the reader keeps
    only the arrays)."""
    with open(ds.root / row["file"], "rb") as f:
        topic = CHANNELS["joint_states"].topic
        for _, _, message in make_reader(f).iter_messages(topics=[topic], starting_at=row["start_ns"], ending_at=row["end_ns"]):
            return [str(n) for n in json.loads(message.data)["name"]]
    raise DatasetError(f"{ds.root / row['file']}: episode {row['episode_id']} has no {topic} message")


def _vectors(x: np.ndarray, type_: pa.DataType) -> pa.Array:
    """(N, d) as a fixed-size list array of ``type_``."""
    return pa.FixedSizeListArray.from_arrays(pa.array(x.ravel(), type_.value_type), x.shape[1])


def _frames(ep: Episode, schema: pa.Schema, episode: int, first: int, task: int, fps: float) -> tuple[pa.Table, dict[str, Stats]]:
    """One episode's frames as a table of the data schema, and their statistics per feature."""
    n = len(ep.images)
    if not ep.joints:
        raise DatasetError(f"episode {ep.meta['episode_id']}: no joint states")
    k = _nearest(ep.joints["time"], ep.image_time)
    columns: dict[str, np.ndarray] = {
        "observation.state": ep.joints["position"][k].astype(np.float32),  # (N, n_joints)
        "action": ep.joints["target"][k].astype(np.float32),
        SIM_TIME_KEY: ep.image_time.astype(np.float32),  # (N,) when each frame was taken
        "timestamp": (np.arange(n) / fps).astype(np.float32),  # its place at the declared rate
        "frame_index": np.arange(n),
        "episode_index": np.full(n, episode),
        "index": np.arange(first, first + n),
        "task_index": np.full(n, task),
    }
    arrays = {IMAGE_KEY: pa.array([{"bytes": _png(im), "path": None} for im in ep.images], _IMAGE)}
    for key, x in columns.items():
        type_ = schema.field(key).type
        arrays[key] = _vectors(x, type_) if x.ndim == 2 else pa.array(x, type_)
    stats = {IMAGE_KEY: _image_stats(ep.images)}
    stats |= {key: _stats(x.reshape(n, -1).astype(np.float64)) for key, x in columns.items()}
    return pa.table(arrays, schema=schema), stats


def _write_tasks(path: Path, tasks: list[str]) -> None:
    """LeRobot keeps its tasks as a pandas frame indexed by the task text; the pandas metadata below
    makes ``pd.read_parquet`` restore that index, as LeRobot's ``load_tasks`` expects."""
    columns = [
        {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64", "metadata": None},
        {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": None},
    ]
    pandas = {"index_columns": ["task"], "column_indexes": [], "columns": columns, "pandas_version": "2.2.0"}
    table = pa.table(
        {"task_index": pa.array(range(len(tasks)), pa.int64()), "task": pa.array(tasks, pa.string())},
    ).replace_schema_metadata({"pandas": json.dumps(pandas)})
    pq.write_table(table, path)


def _own_rate(ds: Dataset) -> float:
    """The dataset's own frame rate [Hz]: the iCub's experience frames, else DEFAULT_FPS."""
    rate = ds.config.collect.exploration.experience_image_rate if ds.scene == "icub_tool" else 0.0
    return float(rate) if rate > 0 else DEFAULT_FPS


def _split_ranges(test: list[bool]) -> dict[str, str]:
    """LeRobot's ``splits``: the episode ranges of ``train`` and of ``test``, each only when it has an
    episode. A split that is not one block is several ranges, ``"a:b,c:d"`` (b exclusive), as
    :mod:`mindseye.interop.lerobot_import` reads them; LeRobot itself writes a single ``"a:b"``."""
    runs: dict[bool, list[str]] = {False: [], True: []}
    start = 0
    for held, run in itertools.groupby(test):
        end = start + len(list(run))
        runs[held].append(f"{start}:{end}")
        start = end
    return {name: ",".join(runs[held]) for name, held in (("train", False), ("test", True)) if runs[held]}


def export_lerobot(
    root: Path, out: Path, fps: float | None = None, *, data_files_size_in_mb: float = DATA_FILES_SIZE_IN_MB
) -> Path:
    """Write the dataset at ``root`` as a LeRobot v3.0 dataset in ``out`` (the layout in the module
    docstring), one episode at a time.

    Args:
        root: a dataset folder (``data/<scene>``).
        out: the folder to create; it must not exist or be empty. Written as ``<out>.partial`` and
            renamed when complete.
        fps: the frame rate info.json declares [Hz], and the step of ``timestamp``; default: the
            iCub's experience frame rate, or 10 Hz for a dataset without one.
        data_files_size_in_mb: a data file past this size is closed and the next one started.

    Returns:
        ``out``.

    Raises:
        DatasetError: ``out`` is not empty, the dataset is unreadable, or it has no episode to export.
    """
    ds, out = Dataset(root), Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise DatasetError(f"{out}: exists and is not empty")
    rows = [r for r in ds.rows if not r["failed"] and r["n_images"] > 0]
    if not rows:
        raise DatasetError(f"{ds.root}: no episode to export (LeRobot has no failed episodes, and each needs a frame)")
    partial = out.with_name(out.name + ".partial")
    shutil.rmtree(partial, ignore_errors=True)
    joints = _joint_names(ds, rows[0])
    rate = float(fps) if fps is not None else _own_rate(ds)
    if not rate > 0:
        raise DatasetError(f"fps {fps}: must be above 0")
    keep = {r["episode_id"] for r in rows}
    held = held_out_episodes(ds.scene, ds.rows)

    tasks: dict[str, int] = {}
    episodes: list[dict[str, Any]] = []
    episode_stats: list[dict[str, Stats]] = []
    features: dict[str, dict[str, Any]] = {}
    files: _DataFiles | None = None
    frames = 0
    try:
        for ep in ds.episodes(where=lambda r: r["episode_id"] in keep):
            if files is None:
                features = _features(ep.images.shape[1], ep.images.shape[2], joints)
                files = _DataFiles(partial, _schema(features), int(data_files_size_in_mb * 1e6))
            if list(ep.images.shape[1:]) != features[IMAGE_KEY]["shape"]:
                shape = features[IMAGE_KEY]["shape"]
                raise DatasetError(f"{ds.root}: episode {ep.meta['episode_id']}: images {ep.images.shape[1:]}, not {shape}")
            text = episode_task(ep.meta)
            task = tasks.setdefault(text, len(tasks))
            table, stats = _frames(ep, files.schema, len(episodes), frames, task, rate)
            chunk, file = files.write(table)
            episodes.append(
                {
                    "episode_index": len(episodes),
                    "tasks": [text],
                    "length": len(table),
                    "data/chunk_index": chunk,
                    "data/file_index": file,
                    "dataset_from_index": frames,
                    "dataset_to_index": frames + len(table),
                    "meta/episodes/chunk_index": 0,
                    "meta/episodes/file_index": 0,
                    "mindseye/episode_id": ep.meta["episode_id"],
                    **{f"stats/{key}/{name}": v.tolist() for key, s in stats.items() for name, v in s.items()},
                }
            )
            episode_stats.append(stats)
            frames += len(table)
    finally:
        if files is not None:
            files.close()

    path = partial / EPISODES_PATH.format(chunk_index=0, file_index=0)
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.Table.from_pylist(episodes), path)
    _write_tasks(partial / TASKS_PATH, list(tasks))
    stats = {key: {k: v.tolist() for k, v in _aggregate([s[key] for s in episode_stats]).items()} for key in features}
    (partial / STATS_PATH).write_text(json.dumps(stats, indent=2))
    info = {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": ROBOT_TYPES.get(ds.scene, ds.scene),
        "total_episodes": len(episodes),
        "total_frames": frames,
        "total_tasks": len(tasks),
        "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": data_files_size_in_mb,
        "video_files_size_in_mb": VIDEO_FILES_SIZE_IN_MB,
        "fps": int(rate) if rate == int(rate) else rate,
        # the learn stage's own held-out episodes as the test split (mindseye.dataset.splits)
        "splits": _split_ranges([e["mindseye/episode_id"] in held for e in episodes]),
        "data_path": DATA_PATH,
        "video_path": None,
        "features": features,
    }
    (partial / INFO_PATH).write_text(json.dumps(info, indent=4))
    if out.exists():
        out.rmdir()
    partial.rename(out)
    return out
