"""What the experiments share: their registry and the shard writer of one individual.

An experiment says what is explored in its scene: ``plan(cfg, seed)`` lists the individuals (one
worker task each, with its own seed sequence spawned from the run's seed, so the data do not depend
on the number of workers) and ``run(cfg, individual, folder, tick)`` explores one of them in a
worker process and returns its side-table rows. ``mindseye.collect.stage`` looks experiments up by
scene name.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

from mindseye.config.collect import CollectConfig
from mindseye.dataset.mcap_files import ChunkEncoding
from mindseye.dataset.writer import RotatingShardWriter
from mindseye.perception.camera import CameraModel

__all__ = ["EPISODES_PER_TASK", "EXPLORATIONS", "Exploration", "register_exploration", "shard_writer"]

EPISODES_PER_TASK = 100_000  # individual i's episode ids start at i * EPISODES_PER_TASK


class Exploration(NamedTuple):
    scene: str  # also the dataset's folder name under data_dir
    individuals: str  # what one task explores, for messages ("infants", "robots")
    plan: Callable[[CollectConfig, int], Sequence[Any]]
    run: Callable[[CollectConfig, Any, Path, Callable[[], None] | None], dict[str, list[dict[str, Any]]]]
    side_tables: tuple[str, ...] = ()
    annotate: Callable[[list[dict[str, Any]], dict[str, list[dict[str, Any]]]], None] | None = None  # (index rows, side rows)
    info: Mapping[str, Any] | None = None  # further info.json entries the dataset declares (e.g. map_channels)


EXPLORATIONS: dict[str, Exploration] = {}


def register_exploration(exploration: Exploration) -> Exploration:
    EXPLORATIONS[exploration.scene] = exploration
    return exploration


def shard_writer(
    cfg: CollectConfig,
    folder: Path,
    scene: str,
    individual: int,
    tick: Callable[[], None] | None,
    camera: CameraModel,
    **common: Any,
) -> RotatingShardWriter:
    """The shards of one individual, ids from ``individual * EPISODES_PER_TASK``; ``common`` goes into
    every index row."""
    return RotatingShardWriter(
        folder,
        scene,
        individual,
        cfg.image_format,
        cfg.shard_episodes,
        individual * EPISODES_PER_TASK,
        EPISODES_PER_TASK,
        tick,
        camera=camera,
        validate=cfg.validate_messages,
        library=cfg.mcap_library,
        encoding=ChunkEncoding(cfg.chunk_compression, cfg.chunk_level),
        **common,
    )
