"""The two MCAP back-ends a shard is written with, behind one small interface (``channel``,
``metadata``, ``finish``): the Rust ``foxglove-sdk`` writer (the default, about 1 µs per message) and
the pure-Python ``mcap`` writer (the reference). Both write the same channels, schemas, log times
and message bytes (``tests/collect/test_writers.py``).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Literal, NamedTuple

from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from mcap.writer import CompressionType, Writer
from mcap_protobuf.schema import build_file_descriptor_set

from mindseye.dataset.format import CHANNELS

__all__ = ["DEFAULT_ENCODING", "ChunkEncoding", "McapLibrary", "PyFile", "SdkFile", "open_mcap", "schema_of"]

McapLibrary = Literal["foxglove_sdk", "mcap"]
Compression = Literal["zstd", "lz4", "none"]


class ChunkEncoding(NamedTuple):
    """How a shard's chunks are compressed: ``zstd`` (the default, at the library's level 3 for
    ``level`` 0), ``lz4`` or ``none``; a reader decodes each (MCAP records it per chunk)."""

    compression: Compression = "zstd"
    level: int = 0  # zstd's level, 0 for the library's default (3); only the foxglove_sdk writer takes another


DEFAULT_ENCODING = ChunkEncoding()
_PROTO = {
    "foxglove.CompressedImage": CompressedImage,
    "foxglove.RawImage": RawImage,
    "foxglove.FrameTransforms": FrameTransforms,
    "foxglove.CameraCalibration": CameraCalibration,
}


class SdkFile:
    """An MCAP file written by the Rust ``foxglove-sdk`` writer (about 1 µs per message)."""

    def __init__(self, path: Path, chunk_size: int, encoding: ChunkEncoding = DEFAULT_ENCODING) -> None:
        import foxglove
        from foxglove.mcap import MCAPCompression, MCAPWriteOptions

        self._foxglove = foxglove
        self._context = foxglove.Context()
        compression = {"zstd": MCAPCompression.Zstd, "lz4": MCAPCompression.Lz4, "none": None}[encoding.compression]
        # compression_threads=0: chunks are compressed on this thread (collect keeps every core busy).
        options = MCAPWriteOptions(
            compression=compression,
            compression_level=encoding.level,
            chunk_size=chunk_size,
            profile="",
            compression_threads=0,
        )
        self._writer = foxglove.open_mcap(path, allow_overwrite=True, context=self._context, writer_options=options)
        self._channels: list[Any] = []

    def channel(self, topic: str, encoding: str, schema: tuple[str, str, bytes]) -> Callable[[int, bytes], None]:
        name, schema_encoding, data = schema
        fx = self._foxglove
        schema_ = fx.Schema(name=name, encoding=schema_encoding, data=data)
        channel = fx.Channel(topic, message_encoding=encoding, schema=schema_, context=self._context)
        self._channels.append(channel)
        log = channel.log
        return lambda log_time, payload: log(payload, log_time=log_time)

    def metadata(self, name: str, values: Mapping[str, str]) -> None:
        self._writer.write_metadata(name, dict(values))

    def finish(self) -> None:
        self._writer.close()
        for channel in self._channels:
            channel.close()


class PyFile:
    """An MCAP file written by the pure-Python ``mcap`` writer (the reference implementation)."""

    def __init__(self, path: Path, chunk_size: int, encoding: ChunkEncoding = DEFAULT_ENCODING) -> None:
        if encoding.level != 0:
            raise ValueError(f"the pure-Python mcap writer compresses at its own level only (got level {encoding.level})")
        types = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
        compression = types[encoding.compression]
        self._file = open(path, "wb")
        self._mcap = Writer(self._file, chunk_size=chunk_size, compression=compression)
        self._mcap.start(profile="", library="mindseye")
        self._schemas: dict[str, int] = {}

    def channel(self, topic: str, encoding: str, schema: tuple[str, str, bytes]) -> Callable[[int, bytes], None]:
        name, schema_encoding, data = schema
        if name not in self._schemas:
            self._schemas[name] = self._mcap.register_schema(name, schema_encoding, data)
        channel_id = self._mcap.register_channel(topic, encoding, self._schemas[name])
        add = self._mcap.add_message
        return lambda log_time, payload: add(channel_id, log_time=log_time, data=payload, publish_time=log_time)

    def metadata(self, name: str, values: Mapping[str, str]) -> None:
        self._mcap.add_metadata(name, dict(values))

    def finish(self) -> None:
        self._mcap.finish()
        self._file.close()


def open_mcap(library: McapLibrary, path: Path, chunk_size: int, encoding: ChunkEncoding = DEFAULT_ENCODING) -> SdkFile | PyFile:
    return (SdkFile if library == "foxglove_sdk" else PyFile)(path, chunk_size, encoding)


def schema_of(kind: str) -> tuple[str, str, bytes]:
    """(name, encoding, data) of the schema of channel ``kind``."""
    spec = CHANNELS[kind]
    if spec.encoding == "protobuf":
        return spec.schema_name, "protobuf", build_file_descriptor_set(_PROTO[spec.schema_name]).SerializeToString()
    return spec.schema_name, "jsonschema", json.dumps(spec.json_schema).encode()
