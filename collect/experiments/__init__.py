"""What each scene explores, registered by scene name: ``EXPERIMENTS["icub_tool"]``."""

from mindseye.collect.experiments import fetch_sort, icub_tool  # noqa: F401  (registers the experiments)
from mindseye.collect.experiments.base import EPISODES_PER_TASK, EXPERIMENTS, Experiment

__all__ = ["EPISODES_PER_TASK", "EXPERIMENTS", "Experiment"]
