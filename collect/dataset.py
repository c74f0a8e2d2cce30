"""The episode dataset: MCAP shards plus a Parquet index, written by ``collect``, read by ``learn``.

On disk a dataset is one folder::

    data/<name>/
        config.yaml          the resolved pipeline configuration that produced it (written first)
        infant-000-0000.mcap episodes, zstd-compressed chunks; written as *.mcap.tmp, then renamed
        infant-000-0001.mcap (one series of shards per producer: infant-NNN-*, robot-NNN-*)
        ...
        skills.parquet       side tables of a scene (icub_tool: the discovered skills)
        index.parquet        one row per episode (written last, atomically)

Inside a shard every episode owns a disjoint log-time span, opened and closed by a message on the
``/episode`` channel; ``index.parquet`` stores each episode's file and span, so a reader seeks
straight to one episode through the MCAP chunk index and streams it alone. The channels are
declared once, in :data:`CHANNELS`, and both :class:`ShardWriter` and :class:`Dataset` use them:

============== ====================== =========================================================
topic          schema                 content
============== ====================== =========================================================
/episode       mindseye.Episode       begin / end marker with the episode id (JSON)
/camera/image  foxglove.CompressedImage (PNG) or foxglove.RawImage (rgb8), per the dataset
/tf            foxglove.FrameTransforms world -> each tracked frame (toy, tool_tip, ...)
/joint_states  mindseye.JointState    arm joint positions, velocities, targets (JSON)
/action        mindseye.Action        the command being executed (JSON)
/outcome       mindseye.Outcome       what the episode caused (JSON)
============== ====================== =========================================================
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, NamedTuple

import cv2
import numpy as np
import orjson
import pyarrow as pa
import pyarrow.parquet as pq
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.timestamp_pb2 import Timestamp
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from mcap_protobuf.schema import register_schema

__all__ = [
    "CHANNELS",
    "INDEX_COLUMNS",
    "Channel",
    "Dataset",
    "DatasetError",
    "Episode",
    "EpisodeRecorder",
    "PoseTrack",
    "RotatingShardWriter",
    "ShardWriter",
    "gather_rows",
    "write_config",
    "write_index",
    "write_table",
]

ImageFormat = Literal["png", "raw"]
_PNG_FAST = [cv2.IMWRITE_PNG_COMPRESSION, 1]  # lossless either way; level 1 is twice as fast as 3
EPISODE_SLOT_NS = 10**11  # each episode id owns 100 s of log time: episode k starts at (k + 1) slots
WORLD_FRAME = "world"


class DatasetError(RuntimeError):
    """A dataset folder or file is missing, truncated or corrupt."""


def _object_schema(title: str, properties: dict[str, Any], required: list[str] | None = None) -> dict[str, Any]:
    schema = {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "type": "object",
        "properties": properties,
    }
    return schema | ({"required": required} if required else {})


_NUMBERS = {"type": "array", "items": {"type": "number"}}


@dataclass(frozen=True)
class Channel:
    """One channel kind: its topic and its schema."""

    topic: str
    schema_name: str
    encoding: Literal["protobuf", "json"]
    json_schema: Mapping[str, Any] | None = None


CHANNELS: dict[str, Channel] = {
    "episode": Channel(
        "/episode",
        "mindseye.Episode",
        "json",
        _object_schema("mindseye.Episode", {"episode_id": {"type": "integer"}, "marker": {"enum": ["begin", "end"]}}),
    ),
    "image_png": Channel("/camera/image", "foxglove.CompressedImage", "protobuf"),
    "image_raw": Channel("/camera/image", "foxglove.RawImage", "protobuf"),
    "tf": Channel("/tf", "foxglove.FrameTransforms", "protobuf"),
    "joint_states": Channel(
        "/joint_states",
        "mindseye.JointState",
        "json",
        _object_schema(
            "mindseye.JointState",
            {
                "name": {"type": "array", "items": {"type": "string"}},
                "position": _NUMBERS,
                "velocity": _NUMBERS,
                "target": _NUMBERS,
            },
        ),
    ),
    # One schema per record for both scenes: "kind" says which fields an action has.
    "action": Channel(
        "/action",
        "mindseye.Action",
        "json",
        _object_schema(
            "mindseye.Action",
            {
                "kind": {"enum": ["dmp", "ik"]},
                "theta": {**_NUMBERS, "description": "dmp: 7 goals then 7 x 4 shape weights (rad)"},
                "y0": {**_NUMBERS, "description": "dmp: start joint positions (rad)"},
                "duration": {"type": "number", "description": "dmp: tau (s)"},
                "action": {"enum": ["PC", "PL", "PR", "AC", "AL", "AR", "ML", "MR"], "description": "ik: Table 1"},
                "target": {**_NUMBERS, "description": "ik: gripper-point target in the robot frame (m)"},
                "reached": {"type": "boolean"},
                "position_error": {"type": "number"},
                "q": {**_NUMBERS, "description": "ik: the arm joints solved for the target (rad)"},
                "belief_before": {"type": "string"},
                "belief_after": {"type": "string"},
            },
            required=["kind"],
        ),
    ),
    "outcome": Channel(
        "/outcome",
        "mindseye.Outcome",
        "json",
        _object_schema(
            "mindseye.Outcome",
            {
                "label": {"type": "string", "description": "the detected event (icub) or the outcome (fetch)"},
                "true_event": {"type": "string"},
                "reward": {"type": "number"},
                "toy_displacement": _NUMBERS,
                "min_tool_toy_distance": {"type": "number"},
                "contact": {"type": "boolean"},
                "object_displacement": _NUMBERS,
                "goal": {"type": "string"},
                "goal_reached": {"type": "boolean"},
            },
            required=["label"],
        ),
    ),
}
_PROTO = {"foxglove.CompressedImage": CompressedImage, "foxglove.RawImage": RawImage, "foxglove.FrameTransforms": FrameTransforms}

# Columns every index has, in order; scenes add their own after these.
INDEX_COLUMNS: dict[str, pa.DataType] = {
    "episode_id": pa.int64(),
    "file": pa.string(),
    "start_ns": pa.int64(),
    "end_ns": pa.int64(),
    "scene": pa.string(),
    "individual": pa.int64(),
    "phase": pa.string(),
    "skill": pa.string(),
    "outcome": pa.string(),
    "failed": pa.bool_(),
    "error": pa.string(),
    "n_images": pa.int64(),
    "n_joint_states": pa.int64(),
}


def _json_bytes(payload: Mapping[str, Any]) -> bytes:
    # orjson writes numpy arrays directly and floats in their shortest exact form (bit-exact reads).
    try:
        return orjson.dumps(payload, option=orjson.OPT_SERIALIZE_NUMPY)
    except TypeError as exc:
        raise TypeError(f"cannot write to a JSON channel: {exc}") from None


class ShardWriter:
    """Writes episodes to one MCAP shard under a temporary name; :meth:`close` renames it."""

    def __init__(
        self,
        path: Path,
        image_format: ImageFormat = "png",
        chunk_size: int = 4 * 1024 * 1024,
        on_episode: Callable[[], None] | None = None,
    ) -> None:
        self.path = Path(path)
        self.on_episode = on_episode  # called after each episode is ended (progress reporting)
        self.image_format = image_format
        self._tmp = self.path.with_name(self.path.name + ".tmp")
        self._file = open(self._tmp, "wb")
        self._mcap = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._mcap.start(profile="", library="mindseye")
        self._schemas: dict[str, int] = {}
        self._channel_ids: dict[str, int] = {}  # kind -> channel id
        self._rows: list[dict[str, Any]] = []
        self._open: EpisodeRecorder | None = None

    def _channel(self, kind: str) -> int:
        if kind not in self._channel_ids:
            spec = CHANNELS[kind]
            if spec.schema_name not in self._schemas:
                if spec.encoding == "protobuf":
                    self._schemas[spec.schema_name] = register_schema(self._mcap, _PROTO[spec.schema_name])
                else:
                    self._schemas[spec.schema_name] = self._mcap.register_schema(
                        spec.schema_name, "jsonschema", json.dumps(spec.json_schema).encode()
                    )
            self._channel_ids[kind] = self._mcap.register_channel(spec.topic, spec.encoding, self._schemas[spec.schema_name])
        return self._channel_ids[kind]

    def write_message(self, kind: str, log_time: int, data: bytes) -> None:
        """Write one serialized message on the channel of ``kind`` (:data:`CHANNELS`); episodes use
        :class:`EpisodeRecorder`, which serializes for you."""
        self._mcap.add_message(self._channel(kind), log_time=log_time, data=data, publish_time=log_time)

    def begin_episode(self, episode_id: int, **meta: Any) -> EpisodeRecorder:
        """Start episode ``episode_id``; ``meta`` becomes index columns (scalars only)."""
        if self._open is not None:
            raise RuntimeError(f"episode {self._open.episode_id} is still open")
        self._open = EpisodeRecorder(self, episode_id, dict(meta))
        return self._open

    def _finish(self, row: dict[str, Any]) -> None:
        self._rows.append(row)
        self._open = None
        if self.on_episode is not None:
            self.on_episode()

    def close(self) -> list[dict[str, Any]]:
        """Finish the file, rename it to its final name and return the index rows of its episodes."""
        if self._open is not None:  # an exception escaped a rollout: keep what it logged, marked failed
            self._open.end("failed", failed=True, error="episode not ended")
        self._mcap.finish()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()
        os.replace(self._tmp, self.path)
        return self._rows


@dataclass
class EpisodeRecorder:
    """Logs one episode's messages; times are seconds from the episode's start."""

    shard: ShardWriter
    episode_id: int
    meta: dict[str, Any]
    n_images: int = 0
    n_joint_states: int = 0
    last_ns: int = 0

    def __post_init__(self) -> None:
        self.base_ns = (self.episode_id + 1) * EPISODE_SLOT_NS
        self.last_ns = self.base_ns
        self.shard.write_message("episode", self.base_ns, _json_bytes({"episode_id": self.episode_id, "marker": "begin"}))

    def _ns(self, t: float) -> int:
        ns = self.base_ns + int(round(t * 1e9))
        if not 0 <= ns - self.base_ns < EPISODE_SLOT_NS - 1:
            raise ValueError(f"episode {self.episode_id}: time {t} s is outside its log-time slot")
        self.last_ns = max(self.last_ns, ns)
        return ns

    def image(self, t: float, rgb: np.ndarray) -> None:
        ns = self._ns(t)
        if self.shard.image_format == "png":
            ok, png = cv2.imencode(".png", np.ascontiguousarray(rgb[:, :, ::-1]), _PNG_FAST)
            if not ok:
                raise RuntimeError("PNG encoding failed")
            msg = CompressedImage(frame_id="camera", data=png.tobytes(), format="png")
            kind = "image_png"
        else:
            h, w, _ = rgb.shape
            msg = RawImage(
                frame_id="camera",
                width=w,
                height=h,
                encoding="rgb8",
                step=3 * w,
                data=np.ascontiguousarray(rgb, dtype=np.uint8).tobytes(),
            )
            kind = "image_raw"
        msg.timestamp.FromNanoseconds(ns)
        self.shard.write_message(kind, ns, msg.SerializeToString())
        self.n_images += 1

    def poses(self, t: float, frames: Mapping[str, tuple[np.ndarray, np.ndarray]]) -> None:
        """World poses of named frames at ``t``: {name: (position (3,), quaternion w, x, y, z (4,))},
        as one ``foxglove.FrameTransforms`` message."""
        ns = self._ns(t)
        stamp = Timestamp(seconds=ns // 10**9, nanos=ns % 10**9)
        transforms = []
        for name, (position, quaternion_wxyz) in frames.items():
            px, py, pz = position.tolist()
            w, x, y, z = quaternion_wxyz.tolist()
            transforms.append(
                FrameTransform(
                    timestamp=stamp,
                    parent_frame_id=WORLD_FRAME,
                    child_frame_id=name,
                    translation=Vector3(x=px, y=py, z=pz),
                    rotation=Quaternion(x=x, y=y, z=z, w=w),
                )
            )
        self.shard.write_message("tf", ns, FrameTransforms(transforms=transforms).SerializeToString())

    def joint_state(
        self, t: float, names: tuple[str, ...], position: np.ndarray, velocity: np.ndarray, target: np.ndarray
    ) -> None:
        self.shard.write_message(
            "joint_states",
            self._ns(t),
            _json_bytes({"name": list(names), "position": position, "velocity": velocity, "target": target}),
        )
        self.n_joint_states += 1

    def record(self, kind: Literal["action", "outcome"], t: float, payload: Mapping[str, Any]) -> None:
        self.shard.write_message(kind, self._ns(t), _json_bytes(payload))

    def end(self, outcome: str, *, failed: bool = False, error: str = "", **meta: Any) -> dict[str, Any]:
        """Close the episode with its outcome label; returns its index row."""
        end_ns = self.last_ns + 1
        self.shard.write_message("episode", end_ns, _json_bytes({"episode_id": self.episode_id, "marker": "end"}))
        row = {
            "episode_id": self.episode_id,
            "file": self.shard.path.name,
            "start_ns": self.base_ns,
            "end_ns": end_ns,
            "outcome": outcome,
            "failed": failed,
            "error": error,
            "n_images": self.n_images,
            "n_joint_states": self.n_joint_states,
        }
        row.update(self.meta)
        row.update(meta)
        self.shard._finish(row)
        return row


class RotatingShardWriter:
    """Episodes of one producer (e.g. one infant) over numbered shards of at most ``shard_episodes``.

    Shards are named ``{prefix}-0000.mcap``, ``{prefix}-0001.mcap``, ...; episode ids count up from
    ``first_id`` and may not reach ``first_id + max_episodes`` (the next producer's first id);
    ``common`` metadata goes into every episode's index row. Each time a shard is closed, the index
    rows of all closed shards are saved as ``{prefix}.rows.parquet``, so a producer that dies later
    still leaves an index of what it finished (:func:`gather_rows`).
    """

    def __init__(
        self,
        folder: Path,
        prefix: str,
        image_format: ImageFormat,
        shard_episodes: int,
        first_id: int,
        max_episodes: int,
        on_episode: Callable[[], None] | None = None,
        **common: Any,
    ) -> None:
        self.folder, self.prefix, self.image_format = Path(folder), prefix, image_format
        self.shard_episodes, self.next_id, self.common = shard_episodes, first_id, common
        self.end_id, self.max_episodes = first_id + max_episodes, max_episodes
        self.on_episode = on_episode
        self._shard: ShardWriter | None = None
        self._in_shard = 0
        self._n_shards = 0
        self.rows: list[dict[str, Any]] = []

    def _close_shard(self) -> None:
        if self._shard is not None:
            self.rows += self._shard.close()
            self._shard = None
            write_index(self.folder, self.rows, name=f"{self.prefix}{ROWS_SUFFIX}")

    def begin_episode(self, **meta: Any) -> EpisodeRecorder:
        if self.next_id >= self.end_id:
            raise RuntimeError(f"{self.prefix}: more than {self.max_episodes} episodes, the id range of one producer")
        if self._in_shard >= self.shard_episodes:
            self._close_shard()
        if self._shard is None:
            path = self.folder / f"{self.prefix}-{self._n_shards:04d}.mcap"
            self._shard = ShardWriter(path, self.image_format, on_episode=self.on_episode)
            self._n_shards += 1
            self._in_shard = 0
        self._in_shard += 1
        self.next_id += 1
        return self._shard.begin_episode(self.next_id - 1, **self.common, **meta)

    def close(self) -> list[dict[str, Any]]:
        self._close_shard()
        return self.rows


ROWS_SUFFIX = ".rows.parquet"


def gather_rows(root: Path) -> list[dict[str, Any]]:
    """The index rows that every producer saved in ``root`` (``*.rows.parquet``)."""
    rows: list[dict[str, Any]] = []
    for path in sorted(Path(root).glob(f"*{ROWS_SUFFIX}")):
        rows += [{k: v for k, v in r.items() if v is not None} for r in pq.read_table(path).to_pylist()]
    return rows


def _atomic_write(path: Path, write: Callable[[Path], None]) -> None:
    tmp = path.with_name(path.name + ".tmp")
    write(tmp)
    with open(tmp, "rb+") as f:
        os.fsync(f.fileno())
    os.replace(tmp, path)


def write_index(root: Path, rows: list[dict[str, Any]], name: str = "index.parquet") -> Path:
    """Write the index ``name`` (rows sorted by episode id) atomically; returns its path."""
    rows = sorted(rows, key=lambda r: r["episode_id"])
    keys = list(INDEX_COLUMNS) + sorted({k for r in rows for k in r} - set(INDEX_COLUMNS))
    table = pa.table({k: pa.array([r.get(k) for r in rows], type=INDEX_COLUMNS.get(k)) for k in keys})
    path = Path(root) / name
    _atomic_write(path, lambda p: pq.write_table(table, p))
    return path


def write_table(root: Path, name: str, rows: list[dict[str, Any]]) -> Path:
    """Write a side table (e.g. ``skills.parquet``) atomically; returns its path."""
    path = Path(root) / name
    _atomic_write(path, lambda p: pq.write_table(pa.Table.from_pylist(rows), p))
    return path


def write_config(root: Path, text: str) -> Path:
    """Write the resolved configuration beside the data (``config.yaml``)."""
    path = Path(root) / "config.yaml"
    _atomic_write(path, lambda p: p.write_text(text))
    return path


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
    joints: dict[str, np.ndarray]  # time (T,), position / velocity / target (T, n_joints)
    poses: dict[str, PoseTrack]
    records: dict[str, list[dict[str, Any]]] = field(default_factory=dict)  # action, outcome: JSON payloads with "time"


def _decode_image(schema_name: str, data: bytes) -> np.ndarray:
    if schema_name == "foxglove.CompressedImage":
        msg = CompressedImage.FromString(data)
        bgr = cv2.imdecode(np.frombuffer(msg.data, np.uint8), cv2.IMREAD_COLOR)
        if bgr is None:
            raise DatasetError(f"undecodable {msg.format} image")
        return bgr[:, :, ::-1].copy()
    msg = RawImage.FromString(data)
    return np.frombuffer(msg.data, np.uint8).reshape(msg.height, msg.width, 3).copy()


class Dataset:
    """Lazy reader of a dataset folder: the index is loaded, episodes are streamed one at a time."""

    def __init__(self, root: str | os.PathLike[str]) -> None:
        self.root = Path(root)
        index = self.root / "index.parquet"
        if not self.root.is_dir():
            raise DatasetError(f"{self.root}: no such dataset folder")
        if not index.is_file():
            raise DatasetError(f"{self.root}: no index.parquet (not a dataset, or its collection did not finish)")
        try:
            self.index: pa.Table = pq.read_table(index)
        except Exception as exc:  # pyarrow raises several types for a damaged file
            raise DatasetError(f"{index}: unreadable Parquet index ({exc})") from None
        self.rows: list[dict[str, Any]] = self.index.to_pylist()

    def __len__(self) -> int:
        return len(self.rows)

    @property
    def files(self) -> list[str]:
        return sorted({r["file"] for r in self.rows})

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
        for name in self.files:
            rows = [r for r in self.rows if r["file"] == name and (where is None or where(r))]
            if not rows:
                continue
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
        try:
            for schema, channel, message in reader.iter_messages(starting_at=start, ending_at=row["end_ns"]):
                t = (message.log_time - start) / 1e9
                name = schema.name if schema else ""
                if channel.topic == CHANNELS["image_png"].topic:
                    image_t.append(t)
                    images.append(_decode_image(name, message.data))
                elif name == "foxglove.FrameTransforms":
                    for m in FrameTransforms.FromString(message.data).transforms:
                        tr, q = m.translation, m.rotation
                        poses.setdefault(m.child_frame_id, []).append((t, [tr.x, tr.y, tr.z, q.w, q.x, q.y, q.z]))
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
            if joints
            else {}
        )
        tracks = {}
        for frame, samples in poses.items():
            arr = np.asarray([s[1] for s in samples], dtype=float)
            tracks[frame] = PoseTrack(np.asarray([s[0] for s in samples]), arr[:, :3], arr[:, 3:])
        stacked = np.stack(images) if images else np.zeros((0, 0, 0, 3), np.uint8)
        return Episode(dict(row), np.asarray(image_t), stacked, joint_arrays, tracks, records)
