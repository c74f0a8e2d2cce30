"""Configuration of the evaluate stage (the ``evaluate:`` section of pipeline.yaml).

The experiments of sections 4.6-4.7 (the iCub's tool use, both hypotheses, both strategies) and 5.5
(the Fetch's object classification), run with the learn stage's models in the collect stage's
scenes. What the individuals learn with (Q-learning, the choice, the goal, the number of training
cycles, ``max_steps``) is the learn stage's configuration, so that the reactive strategy trains with
exactly what the planning strategy trained with in imagination.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from mindseye.config.params import check_folder_names, param

__all__ = ["EvaluateConfig"]


@dataclass(frozen=True)
class EvaluateConfig:
    """The experiments, recordings, plots and report."""

    datasets: tuple[str, ...] = ("icub_tool", "fetch_sort")  # folders under data_dir, with their models from learn
    workers: int = param(2, ge=1, le=64)  # worker processes; one explored infant (its derived infants) or robot is a task
    run: str = ""  # results go to data_dir/results/<run>/ ("": the profile's name, or "default")
    strategies: tuple[str, ...] = ("reactive", "planning")  # experiment 1; experiment 2 is planning only (section 5.5)
    motor_noise: bool = True  # skills are executed with the experience phase's motor noise (the iCub) / the Fetch's
    record_individuals: int = param(2, ge=0)  # per n_events group (and Fetch robots): individuals whose tests go
    # to the Rerun recording with images and maps (every individual's success goes to the series)
    # experiment 1: every skill replayed this many times from every initial posture, to check that the
    # logged experience ("possible") and the simulator agree on what one skill does (0: skip); experiment
    # 2: every action replayed this many times from the start of each of the first `replay_tasks` test
    # tasks of the first `replay_robots` robots and from where each first action left it (72 starts and
    # actions, about 370 actions a test task), for the imagery's calibration
    replays: int = param(5, ge=0)
    replay_robots: int = param(5, ge=0)
    replay_tasks: int = param(2, ge=0)
    # The learning curves: success at every checkpoint of learn.planning.curve, greedy tests. Experiment 1
    # on the infants of the largest n_events group (planning from the learn stage's checkpoints, reactive
    # trained on to the last checkpoint); experiment 2 on the first `curve_robots` robots (each robot's
    # curve costs 10 simulated tests per checkpoint and variant).
    curves: bool = True
    curve_robots: int = param(10, ge=0)
    # The variants whose reactive strategy is also trained to convergence (every infant; learn.planning's
    # cap and patience). The paper variant's reactive strategy trains its fixed cycles, as in the paper:
    # training it to the cap in the simulator for every infant would be most of the evaluation's cost.
    reactive_converged: tuple[str, ...] = ("ours",)
    # ... on the learning curve's infants (the largest n_events group), or on every infant (all): a
    # converged reactive run costs about 20 CPU s per infant here (30-60 cycles in the simulator).
    reactive_converged_infants: Literal["curve", "all"] = "curve"
    curve_levels: tuple[float, ...] = param((0.5, 0.8), gt=0.0, le=1.0)  # success levels of the cost-to-level table
    margin: float = param(0.10, gt=0.0, le=1.0)  # "appear identical": the paired difference's interval within this
    level: float = param(0.95, gt=0.0, lt=1.0)  # confidence level of every interval

    def __post_init__(self) -> None:
        check_folder_names("datasets", self.datasets)
        if self.run:
            check_folder_names("run", self.run)
        unknown = sorted(set(self.strategies) - {"reactive", "planning"})
        if unknown or not self.strategies:
            raise ValueError(f"evaluate.strategies: {unknown or 'none'}; choose from reactive, planning")
        bad = [v for v in self.reactive_converged if v not in ("paper", "ours")]
        if bad:
            raise ValueError(f"evaluate.reactive_converged: {bad}; choose from paper, ours")
