"""Import a LeRobot v3 dataset folder as a generic dataset (:mod:`mindseye.dataset.generic`).

Each LeRobot episode becomes one generic episode: its first and its last frame of one camera (an
``image`` feature stored in the data files, or a ``video`` feature decoded with OpenCV), its task
text as the action label (or the first frame's value of a chosen discrete column), its
``episode_index`` as ``source_episode``, and the split ``test`` for the episodes a ``test`` range
of ``splits`` names, ``train`` for the others (with no ``test`` range the split is left empty, and
the learn stage holds out the last fifth of the episodes). The map channels are colour bands (default: :data:`DEFAULT_CHANNELS`).

The layout read is LeRobot's v3.0 (``meta/info.json``, ``meta/tasks.parquet``,
``meta/episodes/chunk-*/file-*.parquet``, ``data/chunk-*/file-*.parquet``, ``videos/...``), as
``mindseye export lerobot`` writes it; lerobot itself is not needed.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from mindseye.dataset.generic import MAX_SECONDS, GenericWriter, MapChannel
from mindseye.errors import DatasetError

__all__ = ["DEFAULT_CHANNELS", "import_lerobot", "parse_channel"]

# The bands of this project's scenes (mindseye.config.collect.PCMapConfig's defaults).
DEFAULT_CHANNELS = (MapChannel("red", hue=(172, 8)), MapChannel("green", hue=(40, 85)), MapChannel("blue", hue=(100, 130)))


def parse_channel(text: str) -> MapChannel:
    """``NAME=LOW-HIGH`` (an OpenCV hue band, H 0-179; LOW > HIGH wraps through red), optionally
    ``NAME=LOW-HIGH:SAT:VAL`` with the least saturation and value."""
    try:
        name, band = text.split("=", 1)
        hue, *rest = band.split(":")
        lo, hi = (int(v) for v in hue.split("-"))
        s, v = (int(x) for x in rest) if rest else (120, 25)
        return MapChannel(name, hue=(lo, hi), min_saturation=s, min_value=v)
    except ValueError as exc:
        raise ValueError(f"{text!r}: expected NAME=LOW-HIGH[:SAT:VAL] ({exc})") from None


def _read_json(path: Path) -> dict[str, Any]:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise DatasetError(f"{path}: unreadable ({exc})") from None


def _table(paths: Sequence[Path], columns: list[str] | None = None, where=None) -> pa.Table:
    parts = []
    for p in paths:
        try:
            t = pq.read_table(p, columns=columns)
        except Exception as exc:  # pyarrow raises several types for a damaged file
            raise DatasetError(f"{p}: unreadable Parquet file ({exc})") from None
        parts.append(t.filter(where(t)) if where is not None else t)
    return pa.concat_tables(parts) if parts else pa.table({})


def _tasks(src: Path) -> dict[int, str]:
    """task_index -> task text (the task is the pandas index of meta/tasks.parquet)."""
    path = src / "meta" / "tasks.parquet"
    if not path.is_file():
        return {}
    rows = _table([path]).to_pylist()
    out = {}
    for r in rows:
        text = next((v for k, v in r.items() if k != "task_index" and isinstance(v, str)), "")
        out[int(r["task_index"])] = text
    return out


def _image_key(info: dict[str, Any], wanted: str | None, src: Path) -> tuple[str, str]:
    cameras = {k: f["dtype"] for k, f in info.get("features", {}).items() if f.get("dtype") in ("image", "video")}
    if wanted is not None:
        if wanted not in cameras:
            raise DatasetError(f"{src}: no image or video feature {wanted!r} (it has: {', '.join(cameras) or 'none'})")
        return wanted, cameras[wanted]
    if not cameras:
        raise DatasetError(f"{src}: no image or video feature to import")
    key = sorted(cameras, key=lambda k: (not k.startswith("observation.images"), k))[0]
    return key, cameras[key]


def _decode(cell: Any, src: Path, where: str) -> np.ndarray:
    """An RGB uint8 image from a LeRobot image cell (the HF Image struct: PNG/JPEG bytes, or a path
    relative to the dataset folder)."""
    data = cell.get("bytes") if isinstance(cell, dict) else cell
    path = cell.get("path") if isinstance(cell, dict) else None
    if data is None and path:
        try:
            data = (src / path).read_bytes()
        except OSError as exc:
            raise DatasetError(f"{where}: image file {src / path} unreadable ({exc.strerror})") from None
    if not isinstance(data, (bytes, bytearray)):
        raise DatasetError(f"{where}: an image cell without bytes or a path")
    bgr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise DatasetError(f"{where}: undecodable image")
    return bgr[:, :, ::-1].copy()


def _video_frame(path: Path, t: float, fps: float) -> np.ndarray:
    """The frame shown at ``t`` s of a video: decoded by frame number (``round(t * fps)``), not by a
    time seek, which OpenCV may land a frame off (in a file of many episodes: another episode's)."""
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            raise DatasetError(f"{path}: OpenCV cannot open this video (its codec, e.g. AV1, may not be supported here)")
        index = round(t * fps)
        cap.set(cv2.CAP_PROP_POS_FRAMES, index)
        if int(cap.get(cv2.CAP_PROP_POS_FRAMES)) != index:
            raise DatasetError(f"{path}: cannot seek to frame {index} ({t:.3f} s)")
        ok, bgr = cap.read()
        if not ok:
            raise DatasetError(f"{path}: no frame {index} ({t:.3f} s; OpenCV could not decode it)")
        return bgr[:, :, ::-1].copy()
    finally:
        cap.release()


def _splits(info: dict[str, Any]) -> list[tuple[int, int]]:
    """The episode ranges of a ``test`` split (``"a:b"``), if the dataset declares one."""
    spec = info.get("splits", {}).get("test")
    if not spec:
        return []
    out = []
    for part in str(spec).split(","):
        a, b = (int(x) for x in part.split(":"))
        out.append((a, b))
    return out


def import_lerobot(
    src: Path,
    out: Path,
    *,
    image: str | None = None,
    action: str | None = None,
    channels: Sequence[MapChannel] = DEFAULT_CHANNELS,
) -> tuple[Path, int, int]:
    """Write the LeRobot v3 dataset ``src`` as a generic dataset ``out``; returns (out, episodes
    imported, episodes left out for having fewer than two frames)."""
    src, out = Path(src), Path(out)
    info = _read_json(src / "meta" / "info.json")
    version = str(info.get("codebase_version", ""))
    if not version.startswith("v3"):
        raise DatasetError(f"{src}: LeRobot codebase_version {version or '(none)'}; mindseye imports v3.0 datasets")
    key, dtype = _image_key(info, image, src)
    if action is not None and action not in info.get("features", {}):
        raise DatasetError(f"{src}: no feature {action!r} to take the action from")
    tasks = _tasks(src)
    episodes = _table(sorted((src / "meta" / "episodes").glob("chunk-*/file-*.parquet"))).to_pylist()
    if not episodes:
        raise DatasetError(f"{src}: no episodes in meta/episodes")
    data_files = sorted((src / "data").glob("chunk-*/file-*.parquet"))
    if not data_files:
        raise DatasetError(f"{src}: no data files (data/chunk-*/file-*.parquet)")
    # the first and the last frame of every episode, by their global index
    ends = {}
    for e in episodes:
        first, last = int(e["dataset_from_index"]), int(e["dataset_to_index"]) - 1
        ends[int(e["episode_index"])] = (first, last)
    wanted = pa.array(sorted({i for pair in ends.values() for i in pair}), pa.int64())
    columns = ["index", "episode_index", "frame_index", "timestamp", "task_index"]
    columns += [c for c in (key if dtype == "image" else None, action) if c and c not in columns]
    frames = {int(r["index"]): r for r in _table(data_files, columns, lambda t: pc.is_in(t["index"], wanted)).to_pylist()}
    test = _splits(info)
    fps = float(info.get("features", {}).get(key, {}).get("info", {}).get("video.fps") or info.get("fps") or 0)
    if dtype == "video" and fps <= 0:
        raise DatasetError(f"{src}: no fps for the video feature {key!r}")
    if out.exists():
        raise DatasetError(f"{out}: already exists")
    partial = out.with_name(out.name + ".partial")  # renamed when complete: a failed import leaves no dataset
    if partial.exists():
        shutil.rmtree(partial)

    def write(out: Path) -> int:
        """Write the generic dataset ``out``; returns how many episodes were left out."""
        left_out = 0
        with GenericWriter(out, channels) as w:
            for e in sorted(episodes, key=lambda e: int(e["episode_index"])):
                k = int(e["episode_index"])
                first, last = ends[k]
                if last <= first or first not in frames or last not in frames:
                    left_out += 1
                    continue
                f0, f1 = frames[first], frames[last]
                where = f"{src}: episode {k}"
                if dtype == "image":
                    before, after = _decode(f0[key], src, where), _decode(f1[key], src, where)
                else:
                    video = src / info["video_path"].format(
                        video_key=key, chunk_index=e[f"videos/{key}/chunk_index"], file_index=e[f"videos/{key}/file_index"]
                    )
                    offset = float(e.get(f"videos/{key}/from_timestamp", 0.0))
                    before = _video_frame(video, offset + float(f0["timestamp"]), fps)
                    after = _video_frame(video, offset + float(f1["timestamp"]), fps)
                task = tasks.get(int(f0["task_index"]), "")
                label = task if action is None else f0[action]
                if isinstance(label, (list, tuple, np.ndarray)):
                    if len(label) != 1:
                        raise DatasetError(f"{src}: feature {action!r} holds vectors; choose a discrete column for the action")
                    label = label[0]
                # the frames' times from the episode's start, where they fit its log-time slot
                span = float(f1["timestamp"]) - float(f0["timestamp"])
                w.add(
                    before,
                    after,
                    str(label),
                    task=task,
                    split=("test" if any(a <= k < b for a, b in test) else "train") if test else "",
                    source_episode=k,
                    times=(0.0, span) if 0.0 < span < MAX_SECONDS else (0.0, 1.0),
                )
        return left_out

    try:
        left_out = write(partial)
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise
    partial.rename(out)
    return out, len(episodes) - left_out, left_out
