"""Configuration of the learn stage (the ``learn:`` section of pipeline.yaml).

The affordance (Hebbian), imagery (supervised Kohonen) and Q-learning connections are built by a
later issue; until then the section only names the dataset the stage will read.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["LearnConfig"]


@dataclass(frozen=True)
class LearnConfig:
    dataset: str = "icub_tool"  # folder under data_dir, written by collect
