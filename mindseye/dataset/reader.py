"""Reading datasets: the index is loaded, episodes are streamed one at a time (no simulator).

::

    from mindseye.dataset import Dataset

    ds = Dataset("data/icub_tool")            # refuses another format version
    for ep in ds.episodes(where=lambda r: r["phase"] == "experience"):
        ep.images                              # (N, H, W, 3) uint8, bit-exact
        ep.camera                              # CameraModel from the logged calibration
        ep.poses["toy"].position               # (T, 3)
    ds.table("skills")                         # a side table, as rows
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from mcap.reader import make_reader

from mindseye.dataset.format import (
    CAMERA_FRAME,
    CHANNELS,
    CONFIG_PATH,
    FORMAT_VERSION,
    INDEX_COLUMNS,
    INDEX_PATH,
    INFO_PATH,
    SIDE_TABLES,
    index_schema,
)
from mindseye.errors import DatasetError, FormatVersionError
from mindseye.perception.camera import Calibration, CameraModel, from_calibration

__all__ = ["Dataset", "Episode", "PoseTrack", "read_info"]


class PoseTrack(NamedTuple):
    time: np.ndarray  # (N,) s from the episode start
    position: np.ndarray  # (N, 3) m
    quaternion: np.ndarray  # (N, 4) w, x, y, z


@dataclass
class Episode:
    """One episode read back as numpy arrays."""

    meta: dict[str, Any]  # its index row
    image_time: np.ndarray  # (N,) s
    images: np.ndarray  # (N, H, W, 3) uint8 RGB
    joints: dict[str, np.ndarray]  # time (T,), position / velocity / target (T, n_joints), name (n_joints,)
    poses: dict[str, PoseTrack]  # per frame; "camera" is the camera's optical frame (static)
    records: dict[str, list[dict[str, Any]]] = field(default_factory=dict)  # action, outcome, evidence (with "time")
    camera: CameraModel | None = None  # from /camera/calibration and the camera frame on /tf
    masks: dict[str, list[tuple[float, np.ndarray]]] = field(default_factory=dict)  # generic: channel -> (time, bool mask)

    def record(self, kind: str) -> dict[str, Any] | None:
        """The first ``action`` / ``outcome`` / ``evidence`` payload of the episode, if any."""
        found = self.records.get(kind)
        return found[0] if found else None


def read_info(root: Path) -> dict[str, Any]:
    """The dataset's ``info.json``, checked for its format version."""
    path = Path(root) / INFO_PATH
    if not path.is_file():
        raise FormatVersionError(
            f"{root}: dataset format 1 (written before the format was versioned, no {INFO_PATH}); "
            f"this mindseye reads format {FORMAT_VERSION}: collect it again"
        )
    try:
        info = json.loads(path.read_text())
        version = int(info["format_version"])
    except (ValueError, KeyError, TypeError) as exc:
        raise DatasetError(f"{path}: unreadable dataset info ({type(exc).__name__}: {exc})") from None
    if version != FORMAT_VERSION:
        raise FormatVersionError(f"{root}: dataset format {version}; this mindseye reads format {FORMAT_VERSION}")
    _check_info(info, path)
    return info


def _decode_image(schema_name: str, data: bytes) -> np.ndarray:
    if schema_name == "foxglove.CompressedImage":
        msg = CompressedImage.FromString(data)
        bgr = cv2.imdecode(np.frombuffer(msg.data, np.uint8), cv2.IMREAD_COLOR)
        if bgr is None or bgr.size == 0:
            raise DatasetError(f"undecodable {msg.format} image")
        return bgr[:, :, ::-1].copy()
    msg = RawImage.FromString(data)
    if msg.width * msg.height == 0 or len(msg.data) != 3 * msg.width * msg.height:
        raise DatasetError(f"a {msg.width}x{msg.height} raw image of {len(msg.data)} bytes")
    return np.frombuffer(msg.data, np.uint8).reshape(msg.height, msg.width, 3).copy()


# every episode has these, whatever its scene and phase
_REQUIRED = ("episode_id", "file", "start_ns", "end_ns", "scene", "individual", "failed")


def _check_info(info: Any, path: Path) -> None:
    """The keys of ``info.json`` the reader relies on, each of its type (one line naming the key)."""

    def bad(key: str, want: str) -> DatasetError:
        got = json.dumps(info.get(key) if isinstance(info, dict) else info)[:60]
        return DatasetError(f"{path}: {key}: expected {want}, got {got}")

    if not isinstance(info, dict):
        raise bad("(top level)", "a JSON object")
    if not isinstance(info.get("scene"), str) or info["scene"] not in INDEX_COLUMNS:
        raise bad("scene", f"one of {', '.join(INDEX_COLUMNS)}")
    if not isinstance(info.get("channels", {}), dict):
        raise bad("channels", "a mapping of topics to their schemas")
    side = info.get("side_tables", {})
    if not isinstance(side, dict) or any(k not in SIDE_TABLES or not isinstance(v, str) for k, v in side.items()):
        raise bad("side_tables", f"a mapping of side tables ({', '.join(SIDE_TABLES)}) to their files")


def _check_index(table: pa.Table, scene: str, path: Path) -> None:
    """The index holds the scene's declared columns of their declared types, the columns every
    episode has without a null, and shard names that stay inside the dataset folder."""
    declared = index_schema(scene)
    for f in declared:
        if f.name not in table.column_names:
            raise DatasetError(f"{path}: no column {f.name} (a {scene} index declares it)")
        if not table.schema.field(f.name).type.equals(f.type):
            raise DatasetError(f"{path}: {f.name}: a column of {table.schema.field(f.name).type}, declared {f.type}")
    for name in _REQUIRED:
        if table[name].null_count:
            raise DatasetError(f"{path}: {name}: {table[name].null_count} rows without a value")
    for name in set(table["file"].to_pylist()):
        if not name or "/" in name or "\\" in name or name.startswith(".") or not name.endswith(".mcap"):
            raise DatasetError(f"{path}: file: {name!r} is not a shard name in the dataset folder")


class Dataset:
    """Lazy reader of a dataset folder: the index is loaded, episodes are streamed one at a time."""

    def __init__(self, root: str | os.PathLike[str]) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise DatasetError(f"{self.root}: no such dataset folder")
        index = self.root / INDEX_PATH
        if not index.is_file():
            raise DatasetError(f"{self.root}: no {INDEX_PATH} (not a dataset, or its collection did not finish)")
        self.info = read_info(self.root)
        self.scene: str = self.info["scene"]
        try:
            self.index: pa.Table = pq.read_table(index)
        except Exception as exc:  # pyarrow raises several types for a damaged file
            raise DatasetError(f"{index}: unreadable Parquet index ({exc})") from None
        _check_index(self.index, self.scene, index)
        self.rows: list[dict[str, Any]] = self.index.to_pylist()

    def __len__(self) -> int:
        return len(self.rows)

    @property
    def files(self) -> list[str]:
        return sorted({r["file"] for r in self.rows})

    @property
    def config_text(self) -> str:
        """The resolved configuration that produced the dataset (``config.yaml``)."""
        path = self.root / CONFIG_PATH
        if not path.is_file():
            raise DatasetError(f"{path}: missing (every dataset carries the configuration that produced it)")
        return path.read_text()

    @property
    def config(self):
        """That configuration as a :class:`~mindseye.config.PipelineConfig`."""
        from mindseye.config.pipeline import parse_resolved

        return parse_resolved(self.config_text, str(self.root / CONFIG_PATH))

    def table(self, name: str) -> list[dict[str, Any]]:
        """The rows of side table ``name`` (e.g. ``skills``); empty if the dataset has none."""
        if name not in SIDE_TABLES:
            raise KeyError(f"unknown side table {name!r} (expected one of: {', '.join(SIDE_TABLES)})")
        path = self.root / SIDE_TABLES[name][0]
        if name not in self.info.get("side_tables", {}):
            return []
        if not path.is_file():
            raise DatasetError(f"{path}: side table listed in {INFO_PATH} is missing")
        try:
            return pq.read_table(path).to_pylist()
        except Exception as exc:
            raise DatasetError(f"{path}: unreadable Parquet table ({exc})") from None

    def _reader(self, name: str):
        path = self.root / name
        if not path.is_file():
            raise DatasetError(f"{path}: MCAP file listed in the index is missing")
        f = open(path, "rb")
        try:
            reader = make_reader(f, validate_crcs=True)  # damaged chunks fail here, not as bad pixels
            if reader.get_summary() is None:
                raise DatasetError(f"{path}: truncated MCAP file (no summary section)")
        except DatasetError:
            f.close()
            raise
        except Exception as exc:
            f.close()
            raise DatasetError(f"{path}: corrupt or truncated MCAP file ({type(exc).__name__}: {exc})") from None
        return f, reader

    def summary(self, name: str) -> dict[str, Any]:
        """Channels, message counts and log-time span of one shard, from its MCAP summary."""
        f, reader = self._reader(name)
        with f:
            s = reader.get_summary()
            stats = s.statistics
            for cid, c in s.channels.items():  # a damaged summary section (it has no CRC of its own)
                if c.schema_id and c.schema_id not in s.schemas:
                    raise DatasetError(f"{self.root / name}: corrupt MCAP summary (channel {cid} names a schema it lacks)")
            channels = {
                c.topic: (
                    s.schemas[c.schema_id].name if c.schema_id else "",
                    stats.channel_message_counts.get(cid, 0) if stats else 0,
                )
                for cid, c in s.channels.items()
            }
            return {
                "channels": channels,
                "messages": stats.message_count if stats else 0,
                "start_ns": stats.message_start_time if stats else 0,
                "end_ns": stats.message_end_time if stats else 0,
            }

    def episodes(self, where: Callable[[dict[str, Any]], bool] | None = None) -> Iterator[Episode]:
        """Stream the episodes (optionally those whose index row passes ``where``), in index order."""
        by_file: dict[str, list[dict[str, Any]]] = {}
        for r in self.rows:  # one pass, in index order within each file
            if where is None or where(r):
                by_file.setdefault(r["file"], []).append(r)
        for name in sorted(by_file):
            rows = by_file[name]
            f, reader = self._reader(name)
            with f:
                for row in rows:
                    yield self._read(reader, row)

    def episode(self, episode_id: int) -> Episode:
        row = next((r for r in self.rows if r["episode_id"] == episode_id), None)
        if row is None:
            raise KeyError(f"{self.root}: no episode {episode_id}")
        f, reader = self._reader(row["file"])
        with f:
            return self._read(reader, row)

    def _read(self, reader: Any, row: dict[str, Any]) -> Episode:
        start = row["start_ns"]
        image_t: list[float] = []
        images: list[np.ndarray] = []
        joints: list[dict[str, Any]] = []
        poses: dict[str, list[tuple[float, list[float]]]] = {}
        records: dict[str, list[dict[str, Any]]] = {}
        masks: dict[str, list[tuple[float, np.ndarray]]] = {}
        calib: CameraCalibration | None = None
        try:
            for schema, channel, message in reader.iter_messages(starting_at=start, ending_at=row["end_ns"]):
                t = (message.log_time - start) / 1e9
                name = schema.name if schema else ""
                if channel.topic == CHANNELS["image_png"].topic:
                    image_t.append(t)
                    images.append(_decode_image(name, message.data))
                elif channel.topic == CHANNELS["mask"].topic:
                    m = CompressedImage.FromString(message.data)
                    mask = cv2.imdecode(np.frombuffer(m.data, np.uint8), cv2.IMREAD_GRAYSCALE)
                    if mask is None:
                        raise ValueError("undecodable mask PNG")
                    masks.setdefault(m.frame_id, []).append((t, mask > 127))
                elif name == "foxglove.FrameTransforms":
                    for m in FrameTransforms.FromString(message.data).transforms:
                        tr, q = m.translation, m.rotation
                        poses.setdefault(m.child_frame_id, []).append((t, [tr.x, tr.y, tr.z, q.w, q.x, q.y, q.z]))
                elif name == "foxglove.CameraCalibration":
                    calib = CameraCalibration.FromString(message.data)
                elif channel.topic == CHANNELS["joint_states"].topic:
                    joints.append({"time": t, **json.loads(message.data)})
                elif channel.topic != CHANNELS["episode"].topic:
                    records.setdefault(channel.topic.lstrip("/"), []).append({"time": t, **json.loads(message.data)})
        except Exception as exc:
            raise DatasetError(
                f"{self.root / row['file']}: corrupt MCAP data in episode {row['episode_id']} ({type(exc).__name__}: {exc})"
            ) from None
        joint_arrays = (
            {k: np.asarray([j[k] for j in joints], dtype=float) for k in ("time", "position", "velocity", "target")}
            | {"name": np.asarray(joints[0]["name"], dtype=str)}
            if joints
            else {}
        )
        tracks = {}
        for frame, samples in poses.items():
            arr = np.asarray([s[1] for s in samples], dtype=float)
            tracks[frame] = PoseTrack(np.asarray([s[0] for s in samples]), arr[:, :3], arr[:, 3:])
        camera = None
        if calib is not None and CAMERA_FRAME in tracks:
            pose = tracks[CAMERA_FRAME]
            logged = Calibration(
                calib.width, calib.height, np.asarray(calib.K), np.asarray(calib.P), pose.position[0], pose.quaternion[0]
            )
            try:
                camera = from_calibration(logged)
            except ValueError as exc:
                raise DatasetError(
                    f"{self.root / row['file']}: episode {row['episode_id']}: unusable camera calibration ({exc})"
                ) from None
        where = f"{self.root / row['file']}: episode {row['episode_id']}"
        if row.get("n_images") is not None and len(images) != row["n_images"]:
            raise DatasetError(f"{where}: {len(images)} images read where the index says {row['n_images']} (a damaged shard?)")
        if images and any(img.shape != images[0].shape for img in images):
            raise DatasetError(f"{where}: images of different sizes")
        stacked = np.stack(images) if images else np.zeros((0, 0, 0, 3), np.uint8)
        return Episode(dict(row), np.asarray(image_t), stacked, joint_arrays, tracks, records, camera, masks)
