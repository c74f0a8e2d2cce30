"""Writing datasets: MCAP shards of episodes (the index, side tables and info file: :mod:`mindseye.dataset.tables`).

The writer API is LeRobot's in spirit: :meth:`ShardWriter.begin_episode` returns an
:class:`EpisodeRecorder`, which logs an episode's messages (times in seconds from its start) and
:meth:`EpisodeRecorder.end` closes it with its index row. :class:`RotatingShardWriter` spreads one
producer's episodes over numbered shards. Channels, columns and paths come from
:mod:`mindseye.dataset.format`; every index row is checked against its scene's declared columns, and
with ``validate=True`` every JSON message against its channel's JSON Schema.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np
import orjson
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from google.protobuf.timestamp_pb2 import Timestamp

from mindseye.dataset.format import (
    CAMERA_FRAME,
    CHANNELS,
    EPISODE_SLOT_NS,
    FORMAT_VERSION,
    PRODUCERS,
    ROWS_SUFFIX,
    shard_name,
)
from mindseye.dataset.mcap_files import DEFAULT_ENCODING, ChunkEncoding, McapLibrary, open_mcap, schema_of
from mindseye.dataset.protobuf_wire import frame_heads, pose_fields, raw_image, tf_message
from mindseye.dataset.tables import ImageFormat, write_index
from mindseye.perception.camera import CameraModel, calibration

__all__ = ["EpisodeRecorder", "RotatingShardWriter", "ShardWriter"]

_PNG_FAST = [cv2.IMWRITE_PNG_COMPRESSION, 1]  # lossless either way; level 1 is twice as fast as 3


def _json_bytes(payload: Mapping[str, Any]) -> bytes:
    # orjson writes numpy arrays directly and floats in their shortest exact form (bit-exact reads).
    try:
        return orjson.dumps(payload, option=orjson.OPT_SERIALIZE_NUMPY)
    except TypeError as exc:
        raise TypeError(f"cannot write to a JSON channel: {exc}") from None


def _json_rows(array: np.ndarray, n: int) -> list[bytes]:
    """orjson's text of each row of a float array (n, J), split from one call on the whole array."""
    a = np.asarray(array, dtype=np.float64).reshape(n, -1)
    text = orjson.dumps(np.ascontiguousarray(a), option=orjson.OPT_SERIALIZE_NUMPY)
    if a.shape[1] == 0:
        return [b"[]"] * n
    return [b"[" + row + b"]" for row in text[2:-2].split(b"],[")]


def _validator(kind: str):
    """A JSON Schema validator of channel ``kind`` (jsonschema is only needed when validating)."""
    import jsonschema

    schema = CHANNELS[kind].json_schema
    cls = jsonschema.validators.validator_for(schema)
    return cls(schema)


class ShardWriter:
    """Writes episodes to one MCAP shard under a temporary name; :meth:`close` renames it.

    Args:
        path: the shard's final path (``*.mcap``); it is written as ``*.mcap.tmp`` until closed.
        image_format: ``png`` (``foxglove.CompressedImage``) or ``raw`` (``foxglove.RawImage``).
        on_episode: called after each episode is ended (progress reporting).
        camera: the robot camera; every episode then starts with its calibration and its pose.
        metadata: extra MCAP metadata (strings) written into the shard beside the format version.
        validate: check every JSON message against its channel's schema (debugging and tests).
        library: ``foxglove_sdk`` (the Rust writer, the default) or ``mcap`` (the pure-Python one);
            both write the same channels, schemas, log times and messages.
        encoding: the chunks' compression (:class:`~mindseye.dataset.mcap_files.ChunkEncoding`).
    """

    def __init__(
        self,
        path: Path,
        image_format: ImageFormat = "png",
        chunk_size: int = 4 * 1024 * 1024,
        on_episode: Callable[[], None] | None = None,
        camera: CameraModel | None = None,
        metadata: Mapping[str, str] | None = None,
        validate: bool = False,
        library: McapLibrary = "foxglove_sdk",
        encoding: ChunkEncoding = DEFAULT_ENCODING,
    ) -> None:
        self.path = Path(path)
        self.on_episode = on_episode
        self.image_format = image_format
        self.camera = camera
        self._validators: dict[str, Any] | None = {} if validate else None
        self._tmp = self.path.with_name(self.path.name + ".tmp")
        if library not in ("foxglove_sdk", "mcap"):
            raise ValueError(f"unknown MCAP library {library!r} (expected foxglove_sdk or mcap)")
        self._mcap = open_mcap(library, self._tmp, chunk_size, encoding)
        self._mcap.metadata("mindseye", {"format_version": str(FORMAT_VERSION), **(metadata or {})})
        self._log: dict[str, Callable[[int, bytes], None]] = {}  # kind -> write(log_time, payload)
        self._rows: list[dict[str, Any]] = []
        self._open: EpisodeRecorder | None = None

    def write_message(self, kind: str, log_time: int, data: bytes) -> None:
        """Write one serialized message on the channel of ``kind`` (:data:`CHANNELS`); episodes use
        :class:`EpisodeRecorder`, which serializes for you."""
        self.log_of(kind)(log_time, data)

    def log_of(self, kind: str) -> Callable[[int, bytes], None]:
        """The ``write(log_time, data)`` of the channel of ``kind`` (opened on first use)."""
        log = self._log.get(kind)
        if log is None:
            log = self._log[kind] = self._mcap.channel(CHANNELS[kind].topic, CHANNELS[kind].encoding, schema_of(kind))
        return log

    def write_json(self, kind: str, log_time: int, payload: Mapping[str, Any]) -> None:
        data = _json_bytes(payload)
        if self._validators is not None:
            if kind not in self._validators:
                self._validators[kind] = _validator(kind)
            self._validators[kind].validate(json.loads(data))
        self.write_message(kind, log_time, data)

    def begin_episode(self, episode_id: int, **meta: Any) -> EpisodeRecorder:
        """Start episode ``episode_id``; ``meta`` becomes index columns (scalars or lists)."""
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
        with open(self._tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(self._tmp, self.path)
        return self._rows


def _stamp(ns: int) -> Timestamp:
    return Timestamp(seconds=ns // 10**9, nanos=ns % 10**9)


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
        self.shard.write_json("episode", self.base_ns, {"episode_id": self.episode_id, "marker": "begin"})
        if self.shard.camera is not None:
            self._camera(self.shard.camera)

    def _ns(self, t: float) -> int:
        ns = self.base_ns + int(round(t * 1e9))
        if not 0 <= ns - self.base_ns < EPISODE_SLOT_NS - 1:
            raise ValueError(f"episode {self.episode_id}: time {t} s is outside its log-time slot")
        self.last_ns = max(self.last_ns, ns)
        return ns

    def _camera(self, camera: CameraModel) -> None:
        """The camera's calibration and the pose of its optical frame, at the episode's start."""
        cal = calibration(camera)
        ns = self._ns(0.0)
        msg = CameraCalibration(
            timestamp=_stamp(ns),
            frame_id=CAMERA_FRAME,
            width=cal.width,
            height=cal.height,
            distortion_model="plumb_bob",
            D=[0.0] * 5,
            K=cal.K.tolist(),
            R=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            P=cal.P.tolist(),
        )
        self.shard.write_message("calibration", ns, msg.SerializeToString())
        self.poses(0.0, {CAMERA_FRAME: (cal.position, cal.quaternion)})

    def image(self, t: float, rgb: np.ndarray) -> None:
        ns = self._ns(t)
        if self.shard.image_format == "png":
            ok, png = cv2.imencode(".png", np.ascontiguousarray(rgb[:, :, ::-1]), _PNG_FAST)
            if not ok:
                raise RuntimeError("PNG encoding failed")
            msg = CompressedImage(frame_id=CAMERA_FRAME, data=png.tobytes(), format="png")
            msg.timestamp.FromNanoseconds(ns)
            self.shard.write_message("image_png", ns, msg.SerializeToString())
        else:
            self.shard.write_message("image_raw", ns, raw_image(ns, CAMERA_FRAME, rgb))
        self.n_images += 1

    def mask(self, t: float, channel: str, mask: np.ndarray) -> None:
        """A map channel's boolean mask (H, W) for the camera frame at ``t`` (generic datasets), PNG."""
        ns = self._ns(t)
        ok, png = cv2.imencode(".png", np.asarray(mask, bool).astype(np.uint8) * 255, _PNG_FAST)
        if not ok:
            raise RuntimeError("PNG encoding failed")
        msg = CompressedImage(frame_id=channel, data=png.tobytes(), format="png")
        msg.timestamp.FromNanoseconds(ns)
        self.shard.write_message("mask", ns, msg.SerializeToString())

    def poses(self, t: float, frames: Mapping[str, tuple[np.ndarray, np.ndarray]]) -> None:
        """World poses of named frames at ``t``: {name: (position (3,), quaternion w, x, y, z (4,))},
        as one ``foxglove.FrameTransforms`` message."""
        ns = self._ns(t)
        poses = [pose_fields(p, q)[0] for p, q in frames.values()]
        self.shard.write_message("tf", ns, tf_message(ns, frame_heads(tuple(frames)), poses))

    def joint_state(
        self, t: float, names: tuple[str, ...], position: np.ndarray, velocity: np.ndarray, target: np.ndarray
    ) -> None:
        self.shard.write_json(
            "joint_states", self._ns(t), {"name": list(names), "position": position, "velocity": velocity, "target": target}
        )
        self.n_joint_states += 1

    def steps(
        self,
        times: np.ndarray,
        names: tuple[str, ...],
        position: np.ndarray,
        velocity: np.ndarray,
        target: np.ndarray,
        poses: Mapping[str, tuple[np.ndarray, np.ndarray]],
        images: Mapping[int, np.ndarray] | None = None,
    ) -> None:
        """A rollout's per-control-step messages, kept as arrays while it ran and written in one pass:
        the same messages, bytes and order as a :meth:`joint_state`, a :meth:`poses` and, at the steps
        in ``images``, an :meth:`image` call per step would write, with the rollout off the encoder.

        Args:
            times: (T,) s from the episode's start, one per control step.
            position, velocity, target: (T, J) float64 joint positions, velocities and targets.
            poses: {frame name: (positions (T, 3), quaternions w, x, y, z (T, 4))}.
            images: {step index: RGB image (H, W, 3)}, written after that step's poses.
        """
        times = np.asarray(times, float)
        n = len(times)
        if n == 0:
            return
        ns = self.base_ns + np.rint(times * 1e9).astype(np.int64)
        bad = (ns - self.base_ns < 0) | (ns - self.base_ns >= EPISODE_SLOT_NS - 1)
        if bad.any():
            raise ValueError(f"episode {self.episode_id}: time {times[bad.argmax()]} s is outside its log-time slot")
        # One orjson call per array: its rows are exactly what orjson writes for each (J,) row alone.
        head = b'{"name":' + orjson.dumps(list(names)) + b',"position":'
        rows = [_json_rows(a, n) for a in (position, velocity, target)]
        validators = self.shard._validators
        write_joints = self.shard.log_of("joint_states")  # the loop's first message
        write_tf = None  # opened after it, as one step at a time would (a channel's record goes where it opens)
        heads, tracks = frame_heads(tuple(poses)), [pose_fields(p, q) for p, q in poses.values()]
        images = images or {}
        for k in range(n):
            t_ns = int(ns[k])
            data = b"".join((head, rows[0][k], b',"velocity":', rows[1][k], b',"target":', rows[2][k], b"}"))
            if validators is not None:
                self.shard.write_json("joint_states", t_ns, orjson.loads(data))
            else:
                write_joints(t_ns, data)
            if write_tf is None:
                write_tf = self.shard.log_of("tf")
            write_tf(t_ns, tf_message(t_ns, heads, [track[k] for track in tracks]))
            if k in images:
                self.image(float(times[k]), images[k])
        self.last_ns = max(self.last_ns, int(ns.max()))
        self.n_joint_states += n

    def record(self, kind: Literal["action", "outcome", "evidence"], t: float, payload: Mapping[str, Any]) -> None:
        self.shard.write_json(kind, self._ns(t), payload)

    def end(self, outcome: str, *, failed: bool = False, error: str = "", **meta: Any) -> dict[str, Any]:
        """Close the episode with its outcome label; returns its index row."""
        end_ns = self.last_ns + 1
        self.shard.write_json("episode", end_ns, {"episode_id": self.episode_id, "marker": "end"})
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
    """Episodes of one producer (one infant or robot) over numbered shards of ``shard_episodes``.

    Shards are named :func:`~mindseye.dataset.format.shard_name` (``infant-003-0000.mcap``, ...),
    episode ids run from ``first_id`` for at most ``max_episodes``, and ``common`` is added to every
    episode's index row. Each time a shard is closed, the index rows of all closed shards are saved
    as ``{producer}-{individual:03d}.rows.parquet``, so a producer that dies later still leaves an
    index of what it finished (:func:`gather_rows`).
    """

    def __init__(
        self,
        folder: Path,
        scene: str,
        individual: int,
        image_format: ImageFormat,
        shard_episodes: int,
        first_id: int,
        max_episodes: int,
        on_episode: Callable[[], None] | None = None,
        camera: CameraModel | None = None,
        validate: bool = False,
        library: McapLibrary = "foxglove_sdk",
        encoding: ChunkEncoding = DEFAULT_ENCODING,
        **common: Any,
    ) -> None:
        self.folder, self.scene, self.individual, self.image_format = Path(folder), scene, individual, image_format
        self.encoding = encoding
        self.producer = PRODUCERS[scene]
        self.shard_episodes, self.next_id, self.common = shard_episodes, first_id, common
        self.end_id, self.max_episodes = first_id + max_episodes, max_episodes
        self.on_episode, self.camera, self.validate, self.library = on_episode, camera, validate, library
        self._shard: ShardWriter | None = None
        self._in_shard = 0
        self._n_shards = 0
        self.rows: list[dict[str, Any]] = []

    @property
    def rows_name(self) -> str:
        return f"{self.producer}-{self.individual:03d}{ROWS_SUFFIX}"

    def _close_shard(self) -> None:
        if self._shard is not None:
            self.rows += self._shard.close()
            self._shard = None
            write_index(self.folder, self.rows, self.scene, name=self.rows_name)

    def begin_episode(self, **meta: Any) -> EpisodeRecorder:
        if self.next_id >= self.end_id:
            raise RuntimeError(
                f"{self.producer} {self.individual}: more than {self.max_episodes} episodes, the id range of one producer"
            )
        if self._in_shard >= self.shard_episodes:
            self._close_shard()
        if self._shard is None:
            path = self.folder / shard_name(self.producer, self.individual, self._n_shards)
            self._shard = ShardWriter(
                path,
                self.image_format,
                on_episode=self.on_episode,
                camera=self.camera,
                metadata={"scene": self.scene, "individual": str(self.individual)},
                validate=self.validate,
                library=self.library,
                encoding=self.encoding,
            )
            self._n_shards += 1
            self._in_shard = 0
        self._in_shard += 1
        self.next_id += 1
        return self._shard.begin_episode(self.next_id - 1, scene=self.scene, individual=self.individual, **self.common, **meta)

    def close(self) -> list[dict[str, Any]]:
        self._close_shard()
        return self.rows
