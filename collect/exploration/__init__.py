"""What each scene explores, registered by scene name: ``EXPLORATIONS["icub_tool"]``."""

from mindseye.collect.exploration import fetch_sort, icub_tool  # noqa: F401  (registers the experiments)
from mindseye.collect.exploration.base import EPISODES_PER_TASK, EXPLORATIONS, Exploration

__all__ = ["EPISODES_PER_TASK", "EXPLORATIONS", "Exploration"]
