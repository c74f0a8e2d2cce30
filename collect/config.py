"""Configuration of the collect stage (the ``collect:`` section of pipeline.yaml)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from collect.dmp import DMPConfig
from collect.events import EventConfig
from collect.icub_scene import ICubToolSceneConfig
from collect.params import param
from collect.perception import PCMapConfig
from collect.pibb import PIBBConfig
from collect.skills import ExplorationConfig
from collect.sorting import SortingConfig

__all__ = ["CollectConfig", "InfantsConfig"]


@dataclass(frozen=True)
class InfantsConfig:
    """The simulated infants: one per entry of ``n_events``, the number of events it can detect."""

    n_events: tuple[int, ...] = param((2, 6), ge=2, le=6)

    def __post_init__(self) -> None:
        if not self.n_events:
            raise ValueError("n_events: at least one infant is needed")


@dataclass(frozen=True)
class CollectConfig:
    """Which scenes to explore and how. The iCub's settings are at the top level of the section
    (experiment 1), the Fetch's under ``fetch_sort`` (experiment 2)."""

    scenes: tuple[Literal["icub_tool", "fetch_sort"], ...] = ("icub_tool", "fetch_sort")  # each to data_dir/<scene>
    workers: int = param(2, ge=1, le=64)  # worker processes; one infant or robot is one task
    shard_episodes: int = param(200, ge=1)  # episodes per MCAP shard
    image_format: Literal["png", "raw"] = "png"
    icub_tool: ICubToolSceneConfig = field(default_factory=ICubToolSceneConfig)
    infants: InfantsConfig = field(default_factory=InfantsConfig)
    dmp: DMPConfig = field(default_factory=DMPConfig)
    pibb: PIBBConfig = field(default_factory=PIBBConfig)
    exploration: ExplorationConfig = field(default_factory=ExplorationConfig)
    events: EventConfig = field(default_factory=EventConfig)
    pc_map: PCMapConfig = field(default_factory=PCMapConfig)
    fetch_sort: SortingConfig = field(default_factory=SortingConfig)

    def __post_init__(self) -> None:
        if not self.scenes or len(set(self.scenes)) != len(self.scenes):
            raise ValueError(f"scenes: expected distinct scene names, got {list(self.scenes)}")
        # A control period is a whole number of physics steps (the rollouts step n at a time).
        for key, dt, step in (
            ("exploration.control_dt", self.exploration.control_dt, self.icub_tool.timestep),
            ("fetch_sort.actions.control_dt", self.fetch_sort.actions.control_dt, self.fetch_sort.scene.timestep),
        ):
            if abs(dt / step - round(dt / step)) > 1e-6:
                raise ValueError(f"{key}: {dt} s is not a whole number of physics steps of {step} s")
