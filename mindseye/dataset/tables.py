"""The files of a dataset beside its shards: the Parquet index, the side tables, ``config.yaml`` and
``info.json``, each written atomically (a sibling temporary file, flushed, renamed over the target).
Every column is the declared one (:mod:`mindseye.dataset.format`); an undeclared column is refused.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal

import pyarrow as pa
import pyarrow.parquet as pq

from mindseye.dataset.format import (
    CHANNELS,
    CONFIG_PATH,
    EPISODE_SLOT_NS,
    FORMAT_VERSION,
    INDEX_COLUMNS,
    INDEX_PATH,
    INFO_PATH,
    PRODUCERS,
    ROWS_SUFFIX,
    SCENE_CHANNELS,
    SIDE_TABLES,
    index_schema,
    side_schema,
)

__all__ = ["ImageFormat", "atomic_write", "gather_rows", "write_config", "write_index", "write_info", "write_table"]

ImageFormat = Literal["png", "raw"]


def gather_rows(root: Path) -> list[dict[str, Any]]:
    """The index rows that every producer saved in ``root`` (``*.rows.parquet``)."""
    rows: list[dict[str, Any]] = []
    for path in sorted(Path(root).glob(f"*{ROWS_SUFFIX}")):
        rows += pq.read_table(path).to_pylist()
    return rows


def atomic_write(path: Path, write: Callable[[Path], object]) -> None:
    """``write(tmp)`` a sibling temporary file, flush it to disk, then rename it over ``path``.

    What ``write`` returns (``Path.write_text``'s count of characters, say) is ignored."""
    tmp = path.with_name(path.name + ".tmp")
    write(tmp)
    with open(tmp, "rb+") as f:
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _table(rows: list[dict[str, Any]], schema: pa.Schema, what: str) -> pa.Table:
    unknown = sorted({k for r in rows for k in r} - set(schema.names))
    if unknown:
        raise ValueError(f"{what}: undeclared column {unknown[0]!r} (declare it in mindseye.dataset.format)")
    return pa.table({f.name: pa.array([r.get(f.name) for r in rows], type=f.type) for f in schema}, schema=schema)


def write_index(root: Path, rows: list[dict[str, Any]], scene: str, name: str = INDEX_PATH) -> Path:
    """Write the index ``name`` of a ``scene`` dataset (rows sorted by episode id) atomically.

    Every column is the declared one (:func:`~mindseye.dataset.format.index_schema`), in its declared
    order and type; a row with an undeclared column is refused, an absent value is null.
    """
    rows = sorted(rows, key=lambda r: r["episode_id"])
    table = _table(rows, index_schema(scene), f"{scene} index")
    path = Path(root) / name
    atomic_write(path, lambda p: pq.write_table(table, p))
    return path


def write_table(root: Path, name: str, rows: list[dict[str, Any]]) -> Path:
    """Write the side table ``name`` (:data:`~mindseye.dataset.format.SIDE_TABLES`) atomically."""
    path = Path(root) / SIDE_TABLES[name][0]
    table = _table(rows, side_schema(name), f"side table {name}")
    atomic_write(path, lambda p: pq.write_table(table, p))
    return path


def write_config(root: Path, text: str) -> Path:
    """Write the resolved configuration beside the data (``config.yaml``)."""
    path = Path(root) / CONFIG_PATH
    atomic_write(path, lambda p: p.write_text(text))
    return path


def write_info(
    root: Path,
    scene: str,
    image_format: ImageFormat,
    side_tables: tuple[str, ...] = (),
    channels: tuple[str, ...] | None = None,
    **extra: Any,
) -> Path:
    """Write ``info.json``: the format version and what the dataset holds (its own description).

    ``channels``: the channel kinds the dataset holds beside its images (default: its scene's);
    ``extra``: further JSON entries (a generic dataset's ``map_channels``)."""
    from mindseye import __version__

    kinds = ("image_png" if image_format == "png" else "image_raw", *(SCENE_CHANNELS[scene] if channels is None else channels))
    info = {
        "format_version": FORMAT_VERSION,
        "codebase_version": __version__,
        "scene": scene,
        "producer": PRODUCERS[scene],
        "image_format": image_format,
        "episode_slot_ns": EPISODE_SLOT_NS,
        "channels": {CHANNELS[k].topic: CHANNELS[k].schema_name for k in kinds},
        "index_columns": {c.name: str(c.type) for c in INDEX_COLUMNS[scene]},
        "side_tables": {name: SIDE_TABLES[name][0] for name in side_tables},
        **extra,
    }
    path = Path(root) / INFO_PATH
    atomic_write(path, lambda p: p.write_text(json.dumps(info, indent=2) + "\n"))
    return path
