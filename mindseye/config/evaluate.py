"""Configuration of the evaluate stage (the ``evaluate:`` section of pipeline.yaml): built by a later issue."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["EvaluateConfig"]


@dataclass(frozen=True)
class EvaluateConfig:
    """The experiments, recordings and plots (empty until the stage is built)."""
