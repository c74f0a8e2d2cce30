"""A learned individual in a test: its connections as the learn stage wrote them (:class:`Mind`),
one test in a world (:func:`run_test`) and what it is traced with for the recording (:class:`Trace`).

Simulator-free: the world a test runs in is passed in (:mod:`mindseye.evaluate.worlds`). Every
random stream is keyed by what it is for (:func:`task_rng` with the purposes below), so a test
reproduces alone.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mindseye.config.learn import LearnConfig
from mindseye.dataset.reader import Dataset
from mindseye.errors import DatasetError, SimulationError
from mindseye.learn.imagery import Imagery
from mindseye.learn.imagined_world import Layout, PlanningWorld, Step, trial
from mindseye.learn.models import load_model, model_imagery, same_training
from mindseye.learn.qlearning import LinearQ
from mindseye.learn.scoring import goal_probability

__all__ = ["CHOICES", "STRATEGY_CODE", "EvalTask", "Mind", "Observer", "Trace", "imagined_plan_goal", "linear_q", "load_mind",
           "run_test", "task_rng"]  # fmt: skip

STRATEGY_CODE = {"reactive": 1, "planning": 2}
CHOICES = ("softmax", "greedy")  # the paper's test chooses by softmax; greedy is the learned policy itself
# The random streams' purposes (task_rng's first key after the scene)
TRAIN, TEST, REPLAY, CURVE, REPLAY_PLAN = 1, 2, 3, 4, 5


@dataclass(frozen=True)
class EvalTask:
    dataset: str
    scene: str
    root: Path  # the dataset's folder
    models: Path  # data_dir/models/<dataset>
    individual: int
    seed: int
    learn: LearnConfig
    strategies: tuple[str, ...]
    motor_noise: bool
    recorded: frozenset[int]  # infants (robots) whose tests are traced for the recording
    replays: int = 0  # replays of every skill from every initial posture (experiment 1), of every action (2; 0: none)
    curve: bool = False  # test at the learning curve's checkpoints (experiment 1: the curve_n_events infants)
    curve_n_events: int = 0  # experiment 1: the n_events group the learning curve is measured on
    reactive_converged: tuple[str, ...] = ()  # the variants whose reactive strategy trains to convergence ...
    reactive_converged_all: bool = False  # ... for every infant (else the curve's infants only)
    replay_tasks: int = 0  # experiment 2: the first test tasks whose actions are replayed


@dataclass
class Trace:
    """One test, step by step, for the recording."""

    experiment: str
    individual: str
    test: str
    labels: list[str]
    q: np.ndarray  # the tested Q weights (n_neurons, inputs)
    steps: list[dict[str, Any]] = field(default_factory=list)
    group: str = ""  # the recording's tab of tests it goes in (experiment 1: the age; experiment 2: the robot)
    title: str = ""  # its own tab's name (what a researcher compares: situation, strategy, individual)


def task_rng(task: EvalTask, *key: int) -> np.random.Generator:
    code = {"icub_tool": 1, "fetch_sort": 2}[task.scene]
    return np.random.default_rng(np.random.SeedSequence([task.seed, 3, code, *key]))


@dataclass
class Mind:
    """One individual's learned connections, as the learn stage wrote them."""

    name: str
    card: dict[str, Any]
    arrays: dict[str, np.ndarray]
    imagery: Imagery
    layout: Layout

    @property
    def allowed(self) -> np.ndarray:
        return self.arrays["allowed"].astype(bool)

    def affordance(self, variant: str) -> np.ndarray:
        return self.arrays[f"affordance_{variant}"]

    def q(self, variant: str, key: str, cfg: LearnConfig, trained: bool = True) -> LinearQ:
        """A variant's planning Q (``key``: the cycles, or "converged"), or (``trained`` False) a fresh
        one of the same shape for the reactive strategy to train; ``cfg``: the variant's config."""
        w = self.arrays[f"q_{variant}_{key}"]
        return linear_q(w, cfg) if trained else LinearQ(w.shape[0], w.shape[1], cfg.q)

    def runs(self, variant: str, cap: int) -> list[tuple[int, str, bool]]:
        """(cycles, array key, converged) of a variant's planning Q: the fixed counts, then the converged
        run (its cycles: where it converged, or the cap)."""
        run = self.card["variants"][variant]
        return [(c, str(c), False) for c in run["cycles"]] + [(run["converged"] or cap, "converged", True)]

    def settled(self, variant: str) -> bool:
        """Whether the variant's converged run settled before the cap."""
        return self.card["variants"][variant]["converged"] is not None

    def planning_cost(self, variant: str, key: str) -> dict[str, float]:
        return {"imagined": self.card["variants"][variant]["steps"][key], "cpu_s": self.card["planning_seconds"][variant][key]}


def linear_q(w: np.ndarray, cfg: LearnConfig) -> LinearQ:
    """A Q of weights ``w`` (n_actions, inputs) with ``cfg``'s Q settings."""
    q = LinearQ(w.shape[0], w.shape[1], cfg.q)
    q.w = np.array(w, float)
    return q


def load_mind(task: EvalTask, name: str, ds: Dataset) -> Mind:
    folder = task.models / name
    if not folder.is_dir():
        raise DatasetError(f"{folder}: no model (run mindseye learn first)")
    card, arrays = load_model(folder, ds)
    if not same_training(card.get("config"), task.learn):
        raise DatasetError(f"{folder}: trained with another learn configuration than this one (run mindseye learn again)")
    lay = card["layout"]
    layout = Layout(lay["channels"], lay["height"], lay["width"], lay["extra"], tuple(lay.get("blocks", ())))
    return Mind(name, card, arrays, model_imagery(arrays, card, task.learn), layout)


class Observer:
    """Keeps a test's first PMC activation and, for a traced test, every step."""

    def __init__(self, world: Any, mind: Mind, trace: Trace | None, q: LinearQ | None = None) -> None:
        self.world, self.mind, self.trace, self.q = world, mind, trace, q
        self.first: np.ndarray | None = None
        self._frame = world.frame  # the image of the situation the next step starts from

    def __call__(self, st: Step) -> None:
        if st.number == 0:
            self.first = np.asarray(st.activation, float).copy()
        if self.trace is not None:
            lay = self.mind.layout
            self.trace.steps.append(
                {
                    "step": st.number,
                    "sim_time": float(self.world.scene.time),
                    "image": self._frame,
                    "pc_map": lay.map(st.situation).copy(),
                    "imagined": lay.map(self.mind.imagery.imagine(st.situation, st.action)).copy(),
                    "real_next": lay.map(st.next_situation).copy(),
                    "pmc": np.asarray(st.activation, float).copy(),
                    "chosen": int(st.action),
                    "reward": float(st.reward),
                    "q_values": None if self.q is None else self.q.values(lay.q_input(st.situation, self.q.cfg)).copy(),
                    "goal_probability": goal_probability(self.mind.imagery, st.situation, st.action, self.world.reward),
                }
            )
        self._frame = self.world.frame


def run_test(
    world: Any,
    mind: Mind,
    q: LinearQ,
    start: np.ndarray,
    cfg: LearnConfig,
    rng: np.random.Generator,
    observer: Observer,
    variant: str,
    choice: str,
):
    """One test: ``softmax`` (the paper's) or ``greedy`` choices over the PMC activation, no learning;
    returns (actions, whether the individual saw its goal, the error if the physics diverged)."""
    try:
        t = trial(
            world, q, start, mind.layout, mind.allowed, cfg.planning.max_steps,
            cfg.choice if choice == "softmax" else None, rng, mind.affordance(variant), update=False, observe=observer,
        )  # fmt: skip
    except SimulationError as exc:
        return (), False, str(exc)
    return t.actions, t.success, ""


def imagined_plan_goal(mind: Mind, start: np.ndarray, actions: tuple[int, ...], reward: Callable[[np.ndarray], float]) -> bool:
    """Whether the imagery, given the test's start and the actions chosen in the simulator, imagines
    the goal at the step where the test ended (the imagined and the real outcome of the same plan)."""
    if not actions:
        return False
    world, s = PlanningWorld(mind.imagery, reward), start
    for a in actions:
        s, r = world.step(s, a)
    return r >= 1.0
