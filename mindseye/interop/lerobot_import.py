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
from typing import Any, NamedTuple

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from mindseye.dataset.generic import MAX_SECONDS, GenericWriter, MapChannel
from mindseye.errors import DatasetError

__all__ = ["DEFAULT_CHANNELS", "ImportResult", "import_lerobot", "parse_channel"]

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


class ImportResult(NamedTuple):
    path: Path  # the generic dataset written
    imported: int  # episodes written
    short: int  # episodes left out for having fewer than two frames
    failed: list[str]  # one line per episode that could not be read (left out), naming it and why


def _read_json(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise DatasetError(f"{path}: missing (not a LeRobot v3 dataset folder?)")
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise DatasetError(f"{path}: unreadable ({exc})") from None


def _check_info(info: Any, path: Path) -> dict[str, Any]:
    """``meta/info.json``'s keys this importer reads, each of the type it needs: one line naming the
    file and the key otherwise."""

    def bad(key: str, want: str, got: Any) -> DatasetError:
        return DatasetError(f"{path}: {key}: expected {want}, got {json.dumps(got)[:60]}")

    def rate(key: str, value: Any) -> None:
        if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0):
            raise bad(key, "a number above 0", value)

    if not isinstance(info, dict):
        raise bad("(top level)", "a JSON object", info)
    if not isinstance(info.get("codebase_version", ""), str):
        raise bad("codebase_version", "a string", info["codebase_version"])
    features = info.get("features", {})
    if not isinstance(features, dict):
        raise bad("features", "a mapping of feature names to their description", features)
    for name, feature in features.items():
        if not isinstance(feature, dict):
            raise bad(f"features.{name}", "a mapping (dtype, shape, ...)", feature)
        if not isinstance(feature.get("dtype", ""), str):
            raise bad(f"features.{name}.dtype", "a string", feature["dtype"])
        extra = feature.get("info") or {}
        if not isinstance(extra, dict):
            raise bad(f"features.{name}.info", "a mapping", extra)
        rate(f"features.{name}.info.video.fps", extra.get("video.fps"))
    rate("fps", info.get("fps"))
    for key in ("video_path", "data_path"):
        if info.get(key) is not None and not isinstance(info[key], str):  # null where there are no videos
            raise bad(key, "a path template (a string)", info[key])
    splits = info.get("splits", {})
    if not isinstance(splits, dict) or not all(isinstance(v, str) for v in splits.values()):
        raise bad("splits", 'a mapping of split names to episode ranges ("a:b")', splits)
    for part in str(splits.get("test", "")).split(","):
        if part and not (len(part.split(":")) == 2 and all(x.strip().isdigit() for x in part.split(":"))):
            raise bad("splits.test", 'episode ranges "a:b[,c:d]"', splits["test"])
    return info


def _table(paths: Sequence[Path], columns: list[str] | None = None, where=None) -> pa.Table:
    parts = []
    for p in paths:
        try:
            t = pq.read_table(p, columns=columns)
        except Exception as exc:  # pyarrow raises several types for a damaged file
            raise DatasetError(f"{p}: unreadable Parquet file ({exc})") from None
        try:
            parts.append(t.filter(where(t)) if where is not None else t)
        except (pa.ArrowException, TypeError, ValueError) as exc:
            raise DatasetError(f"{p}: a column of an unexpected type ({exc})") from None
    try:
        return pa.concat_tables(parts) if parts else pa.table({})
    except pa.ArrowException as exc:
        raise DatasetError(f"{paths[0].parent}: tables whose columns do not match ({exc})") from None


def _tasks(src: Path) -> dict[int, str]:
    """task_index -> task text (the task is the pandas index of meta/tasks.parquet)."""
    path = src / "meta" / "tasks.parquet"
    if not path.is_file():
        return {}
    table = _table([path])
    _integer_columns(table.schema, ["task_index"], path)
    out = {}
    for r in table.to_pylist():
        text = next((v for k, v in r.items() if k != "task_index" and isinstance(v, str)), "")
        if r["task_index"] is None:
            raise DatasetError(f"{path}: task_index: a row without one")
        out[int(r["task_index"])] = text
    return out


def _integer_columns(schema: pa.Schema, columns: Sequence[str], path: Path, numbers: Sequence[str] = ()) -> None:
    """``columns`` present and of an integer type (``numbers``: of any numeric type) in ``schema``."""
    for name in [*columns, *numbers]:
        if name not in schema.names:
            raise DatasetError(f"{path}: no column {name}")
        kind = schema.field(name).type
        ok = pa.types.is_integer(kind) if name in columns else pa.types.is_integer(kind) or pa.types.is_floating(kind)
        if not ok:
            raise DatasetError(f"{path}: {name}: a column of {kind}, expected {'integers' if name in columns else 'numbers'}")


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
    strict: bool = False,
) -> ImportResult:
    """Write the LeRobot v3 dataset ``src`` as a generic dataset ``out``.

    ``meta/info.json``, the episodes table and the data files' columns are checked first (one line
    naming the file and key that is wrong). An episode that cannot be read (a missing video file, an
    undecodable frame, frames of another size) is left out and named in :attr:`ImportResult.failed`;
    with ``strict`` the first one is raised and nothing is written."""
    src, out = Path(src), Path(out)
    info = _check_info(_read_json(src / "meta" / "info.json"), src / "meta" / "info.json")
    version = str(info.get("codebase_version", ""))
    if not version.startswith("v3"):
        raise DatasetError(f"{src}: LeRobot codebase_version {version!r}; mindseye imports v3.0 datasets")
    key, dtype = _image_key(info, image, src)
    if action is not None and action not in info.get("features", {}):
        raise DatasetError(f"{src}: no feature {action!r} to take the action from")
    tasks = _tasks(src)
    episode_files = sorted((src / "meta" / "episodes").glob("chunk-*/file-*.parquet"))
    if not episode_files:
        raise DatasetError(f"{src / 'meta' / 'episodes'}: no episode tables (chunk-*/file-*.parquet)")
    episodes = _table(episode_files).to_pylist()
    if not episodes:
        raise DatasetError(f"{src}: no episodes in meta/episodes")
    need = ["episode_index", "dataset_from_index", "dataset_to_index"]
    if dtype == "video":
        need += [f"videos/{key}/chunk_index", f"videos/{key}/file_index"]
    for e in episodes:
        for column in need:
            value = e.get(column)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                where = f"{src / 'meta' / 'episodes'}: episode {e.get('episode_index')}"
                raise DatasetError(f"{where}: {column}: expected an integer >= 0, got {value!r}")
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
    for path in data_files:
        try:
            schema = pq.read_schema(path)
        except Exception as exc:  # pyarrow raises several types for a damaged file
            raise DatasetError(f"{path}: unreadable Parquet file ({exc})") from None
        if missing := [c for c in columns if c not in schema.names]:
            raise DatasetError(f"{path}: no column {', '.join(missing)}")
        _integer_columns(schema, ["index", "episode_index", "frame_index", "task_index"], path, ["timestamp"])
    frames = {int(r["index"]): r for r in _table(data_files, columns, lambda t: pc.is_in(t["index"], wanted)).to_pylist()}
    if dtype == "video":
        template = info.get("video_path")
        if not template:
            raise DatasetError(f"{src / 'meta' / 'info.json'}: video_path: missing (the video feature {key!r} needs it)")
        try:
            videos = {
                int(e["episode_index"]): src
                / template.format(
                    video_key=key, chunk_index=e[f"videos/{key}/chunk_index"], file_index=e[f"videos/{key}/file_index"]
                )
                for e in episodes
            }
        except (KeyError, IndexError, ValueError) as exc:
            what = "not a template of video_key, chunk_index, file_index"
            raise DatasetError(f"{src / 'meta' / 'info.json'}: video_path {template!r}: {what} ({exc})") from None
        if not any(v.is_file() for v in videos.values()):
            raise DatasetError(f"{src / 'meta' / 'info.json'}: video_path {template!r} matches no file under {src}")
    test = _splits(info)
    fps = float((info.get("features", {})[key].get("info") or {}).get("video.fps") or info.get("fps") or 0)
    if dtype == "video" and fps <= 0:
        raise DatasetError(f"{src}: no fps for the video feature {key!r}")
    if out.exists():
        raise DatasetError(f"{out}: already exists")
    partial = out.with_name(out.name + ".partial")  # renamed when complete: a failed import leaves no dataset
    if partial.exists():
        shutil.rmtree(partial)

    failed: list[str] = []
    shape: tuple[int, ...] | None = None  # the first imported episode's frame shape: every one must match

    def frames_of(e: dict[str, Any], f0: dict[str, Any], f1: dict[str, Any], where: str) -> tuple[np.ndarray, np.ndarray]:
        nonlocal shape
        if dtype == "image":
            before, after = _decode(f0[key], src, where), _decode(f1[key], src, where)
        else:
            video = videos[int(e["episode_index"])]
            if not video.is_file():
                raise DatasetError(f"{where}: video file {video} missing")
            offset = float(e.get(f"videos/{key}/from_timestamp", 0.0) or 0.0)
            before = _video_frame(video, offset + float(f0["timestamp"]), fps)
            after = _video_frame(video, offset + float(f1["timestamp"]), fps)
        for img in (before, after):
            if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
                raise DatasetError(f"{where}: a frame of shape {img.shape} and dtype {img.dtype}, not (H, W, 3) uint8")
            if shape is not None and img.shape != shape:
                raise DatasetError(f"{where}: a frame of {img.shape[1]}x{img.shape[0]}, the others' {shape[1]}x{shape[0]}")
        shape = shape or before.shape
        return before, after

    def labels_of(f0: dict[str, Any], f1: dict[str, Any], where: str) -> tuple[str, str, float]:
        """The episode's task text, its action label and the time from its first to its last frame."""
        try:
            task = tasks.get(int(f0["task_index"]), "")
            span = float(f1["timestamp"]) - float(f0["timestamp"])
        except (TypeError, ValueError) as exc:
            raise DatasetError(f"{where}: task_index or timestamp unreadable ({exc})") from None
        label = task if action is None else f0[action]
        if isinstance(label, (list, tuple, np.ndarray)):
            if len(label) != 1:
                raise DatasetError(f"{src}: feature {action!r} holds vectors; choose a discrete column for the action")
            label = label[0]
        return task, str(label), span if np.isfinite(span) else 0.0

    def write(out: Path) -> int:
        """Write the generic dataset ``out``; returns how many episodes were left out for being short."""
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
                try:
                    before, after = frames_of(e, f0, f1, where)
                    task, label, span = labels_of(f0, f1, where)
                except DatasetError as exc:
                    if strict:
                        raise
                    failed.append(str(exc))
                    continue
                # the frames' times from the episode's start, where they fit its log-time slot
                w.add(
                    before,
                    after,
                    label,
                    task=task,
                    split=("test" if any(a <= k < b for a, b in test) else "train") if test else "",
                    source_episode=k,
                    times=(0.0, span) if 0.0 < span < MAX_SECONDS else (0.0, 1.0),
                )
        return left_out

    try:
        left_out = write(partial)
        if failed and len(failed) + left_out == len(episodes):
            raise DatasetError(f"{failed[0]} (and every other episode could not be read either: nothing imported)")
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise
    partial.rename(out)
    return ImportResult(out, len(episodes) - left_out - len(failed), left_out, failed)
