"""Configuration of the collect stage (the ``collect:`` section of pipeline.yaml)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from collect.babbling import BabblingConfig
from collect.icub_scene import POSTURES, ICubToolSceneConfig
from collect.params import param
from collect.perception import PCMapConfig

__all__ = ["CollectConfig"]


@dataclass(frozen=True)
class CollectConfig:
    """Which scene to explore, how, and where the episodes go."""

    scene: Literal["icub_tool"] = "icub_tool"
    dataset: str = "icub_tool"  # folder name under data_dir
    workers: int = param(2, ge=1, le=64)
    shard_episodes: int = param(4, ge=1)  # episodes per MCAP shard (one shard is one worker task)
    image_format: Literal["png", "raw"] = "png"
    postures: tuple[str, ...] = tuple(POSTURES)
    moved_threshold: float = param(0.01, gt=0.0)  # m: a toy displaced less than this did not move
    icub_tool: ICubToolSceneConfig = field(default_factory=ICubToolSceneConfig)
    babbling: BabblingConfig = field(default_factory=BabblingConfig)
    pc_map: PCMapConfig = field(default_factory=PCMapConfig)

    def __post_init__(self) -> None:
        unknown = [p for p in self.postures if p not in POSTURES]
        if unknown:
            raise ValueError(f"postures: unknown posture {unknown[0]!r} (expected some of: {', '.join(POSTURES)})")
        if not self.postures:
            raise ValueError("postures: at least one posture is needed")
        if "/" in self.dataset or self.dataset in ("", ".", ".."):
            raise ValueError(f"dataset: expected a plain folder name, got {self.dataset!r}")
