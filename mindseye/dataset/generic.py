"""Generic datasets: before/after episodes brought from elsewhere, in this project's format.

A generic dataset is a dataset folder (:mod:`mindseye.dataset.format`) of kind ``generic``: each
episode has camera frames (at least a before and an after image), an action label, optionally a
task text and a split, and optionally one mask per map channel and frame. Its index has its own
columns (:data:`~mindseye.dataset.format.GENERIC_COLUMNS`), none of the two scenes'. Its
``info.json`` declares the map channels the learn stage builds its PC maps from
(``map_channels``), each either brought as masks (``/camera/mask``, frame_id the channel's name) or
defined by a colour band::

    from mindseye.dataset.generic import GenericWriter, MapChannel

    channels = (MapChannel("object", hue=(170, 10)), MapChannel("gripper", masks=True))
    with GenericWriter("data/pushes", channels) as w:
        w.add(before_rgb, after_rgb, "push left", masks={"gripper": (before_mask, after_mask)})

then ``mindseye learn --set learn.datasets=[pushes]`` trains and scores the imagery on it. No
``config.yaml`` is needed: nothing in a generic dataset was produced by a pipeline configuration.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, cast

import cv2
import numpy as np

from mindseye.dataset.format import EPISODE_SLOT_NS, GENERIC, INFO_PATH
from mindseye.dataset.tables import ImageFormat, write_index, write_info
from mindseye.dataset.writer import RotatingShardWriter
from mindseye.errors import DatasetError

__all__ = [
    "COVERAGE_LIMIT",
    "GenericWriter",
    "MapChannel",
    "channel_coverage",
    "channel_planes",
    "coverage_warnings",
    "map_channels",
]

# A map channel that fills more than this share of the map tracks the scene (a tablecloth, a wall),
# not an object: the imagery's scores on it say nothing about the objects.
COVERAGE_LIMIT = 0.5

SHARD_EPISODES = 500  # episodes per MCAP shard
MAX_EPISODES = 10**6
MAX_SECONDS = EPISODE_SLOT_NS / 1e9 - 1.0  # an episode's frames must fit its log-time slot


@dataclass(frozen=True)
class MapChannel:
    """One channel of the PC map: brought as masks, or the pixels inside an HSV band (OpenCV ranges,
    H 0-179; ``hue`` (low, high) with low > high wraps through 0, as red does)."""

    name: str
    masks: bool = False
    hue: tuple[int, int] | None = None
    min_saturation: int = 120
    min_value: int = 25

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not isinstance(self.masks, bool):
            raise ValueError(f"map channel {self.name!r}: a name (a string) and masks (true or false)")
        if self.hue is not None and not (len(self.hue) == 2 and all(type(h) is int for h in self.hue)):
            raise ValueError(f"map channel {self.name}: hue {list(self.hue)}: two integers")
        if not all(type(v) is int and 0 <= v <= 255 for v in (self.min_saturation, self.min_value)):
            raise ValueError(f"map channel {self.name}: min_saturation and min_value: integers 0-255")
        if not self.name or "/" in self.name:
            raise ValueError(f"map channel name {self.name!r}: a non-empty name without '/'")
        if self.masks == (self.hue is not None):
            raise ValueError(f"map channel {self.name}: either masks or a hue band, not {'both' if self.masks else 'neither'}")
        if self.hue is not None and not all(0 <= h <= 179 for h in self.hue):
            raise ValueError(f"map channel {self.name}: hue {list(self.hue)} outside OpenCV's 0-179")

    def mask(self, rgb: np.ndarray) -> np.ndarray:
        """The band's boolean mask of an RGB uint8 image."""
        if self.hue is None:
            raise ValueError(f"map channel {self.name} is brought as masks")
        hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
        lo, hi = self.hue
        s, v = self.min_saturation, self.min_value
        if lo <= hi:
            return cv2.inRange(hsv, (lo, s, v), (hi, 255, 255)).astype(bool)
        upper: np.ndarray = cv2.inRange(hsv, (lo, s, v), (179, 255, 255))  # uint8 (cv2's MatLike also allows floats)
        return (upper | cv2.inRange(hsv, (0, s, v), (hi, 255, 255))).astype(bool)


def map_channels(info: Mapping[str, Any], where: str = INFO_PATH) -> tuple[MapChannel, ...]:
    """The map channels a generic dataset's ``info.json`` declares."""
    try:
        out = tuple(
            MapChannel(**cast("dict[str, Any]", {k: tuple(v) if k == "hue" and v is not None else v for k, v in c.items()}))
            for c in info["map_channels"]
        )
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise DatasetError(f"{where}: no usable map_channels ({exc})") from None
    if not out:
        raise DatasetError(f"{where}: map_channels is empty")
    return out


def channel_planes(
    rgb: np.ndarray, channels: Sequence[MapChannel], masks: Mapping[str, np.ndarray], size: tuple[int, int]
) -> np.ndarray:
    """The PC map (C, height, width) of one frame: each channel's mask (brought, or of its band)
    area-averaged to ``size`` (width, height), so that a cell holds its filled fraction."""
    planes = []
    for c in channels:
        if c.masks:
            if c.name not in masks:
                raise DatasetError(f"map channel {c.name}: no mask for this frame")
            m = np.asarray(masks[c.name], bool)
        else:
            m = c.mask(rgb)
        planes.append(cv2.resize(m.astype(np.float32), size, interpolation=cv2.INTER_AREA))
    return np.clip(np.stack(planes), 0.0, 1.0)


class GenericWriter:
    """Writes a generic dataset folder: :meth:`add` one episode at a time, then :meth:`close` (or
    leave the ``with`` block) writes ``index.parquet``. The folder must not hold a dataset yet."""

    def __init__(self, root: str | Path, channels: Sequence[MapChannel], image_format: ImageFormat = "png") -> None:
        self.root = Path(root)
        self.channels = tuple(channels)
        if not self.channels:
            raise ValueError("a generic dataset needs at least one map channel")
        if len({c.name for c in self.channels}) != len(self.channels):
            raise ValueError(f"map channels {[c.name for c in self.channels]}: names must differ")
        if (self.root / INFO_PATH).exists():
            raise DatasetError(f"{self.root}: already holds a dataset")
        self.root.mkdir(parents=True, exist_ok=True)
        self.image_format = image_format
        self._shards = RotatingShardWriter(self.root, GENERIC, 0, image_format, SHARD_EPISODES, 0, MAX_EPISODES)
        has_masks = any(c.masks for c in self.channels)
        write_info(
            self.root,
            GENERIC,
            image_format,
            channels=("episode", "mask") if has_masks else ("episode",),
            map_channels=[{k: list(v) if isinstance(v, tuple) else v for k, v in asdict(c).items()} for c in self.channels],
        )
        self._closed = False

    def add(
        self,
        before: np.ndarray,
        after: np.ndarray,
        action: str,
        *,
        task: str = "",
        split: str = "",
        source_episode: int = -1,
        masks: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None,
        times: tuple[float, float] = (0.0, 1.0),
        frames: Sequence[tuple[float, np.ndarray]] = (),
    ) -> int:
        """One episode: the ``before`` and ``after`` RGB uint8 frames at ``times`` (s), with any
        ``frames`` (time, RGB) between them; ``masks``: per masked channel its (before, after)
        boolean masks. Returns the episode id."""
        if split not in ("", "train", "test"):
            raise ValueError(f"split {split!r}: train, test or empty")
        masks = dict(masks or {})
        wanted = {c.name for c in self.channels if c.masks}
        if set(masks) != wanted:
            raise ValueError(f"episode masks for {sorted(masks)}; the dataset's masked channels are {sorted(wanted)}")
        if not 0.0 <= times[0] < times[1] < MAX_SECONDS:
            raise ValueError(f"times {list(times)}: 0 <= before < after < {MAX_SECONDS:g} s (an episode's log-time slot)")
        if any(not times[0] < t < times[1] for t, _ in frames):
            raise ValueError(f"frames between the before and the after image must lie strictly inside {list(times)}")
        rec = self._shards.begin_episode(action=str(action), task=task, split=split, source_episode=int(source_episode))
        rec.image(times[0], np.ascontiguousarray(before, np.uint8))
        for t, rgb in frames:
            rec.image(t, np.ascontiguousarray(rgb, np.uint8))
        rec.image(times[1], np.ascontiguousarray(after, np.uint8))
        for name, (m0, m1) in masks.items():
            rec.mask(times[0], name, m0)
            rec.mask(times[1], name, m1)
        return int(rec.end("", n_masks=2 * len(masks))["episode_id"])

    def close(self) -> Path:
        """Finish the shards and write the index; returns the dataset folder."""
        if not self._closed:
            write_index(self.root, self._shards.close(), GENERIC)
            for rows in self.root.glob("*.rows.parquet"):
                rows.unlink()
            self._closed = True
        return self.root

    def __enter__(self) -> GenericWriter:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        if kind is None:
            self.close()
        else:  # keep what was written: the closed shards' episodes, indexed
            try:
                self.close()
            except Exception:
                pass


def channel_coverage(planes: np.ndarray, occupied: float) -> np.ndarray:
    """(C,) the mean share of a map's cells that each channel occupies (at least ``occupied`` of the
    cell filled), over maps ``planes`` of shape (N, C, h, w); zeros without maps."""
    planes = np.asarray(planes, float)
    if not len(planes):
        return np.zeros(planes.shape[1] if planes.ndim == 4 else 0)
    return (planes >= occupied).mean(axis=(0, 2, 3))


def coverage_warnings(names: Sequence[str], coverage: Sequence[float] | np.ndarray, limit: float = COVERAGE_LIMIT) -> list[str]:
    """One line per channel covering more than ``limit`` of the map, naming it and its coverage."""
    return [
        f"map channel {name} covers {100 * c:.0f} % of the map (above {100 * limit:.0f} %): it tracks the scene, not an "
        "object; give it a narrower band (--channel) or masks"
        for name, c in zip(names, coverage)
        if c > limit
    ]


def describe(root: Path) -> str:
    """One line on a generic dataset's map channels (for ``mindseye inspect``)."""
    info = json.loads((Path(root) / INFO_PATH).read_text())
    return ", ".join(f"{c.name} ({_source(c)})" for c in map_channels(info))


def _source(c: MapChannel) -> str:
    """Masks, or the channel's hue band (a channel has one whenever it has no masks: ``__post_init__``)."""
    if c.masks:
        return "masks"
    hue = cast("tuple[int, int]", c.hue)
    return f"hue {hue[0]}-{hue[1]}"
