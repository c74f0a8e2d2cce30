"""Configuration of the learn stage (the ``learn:`` section of pipeline.yaml).

One frozen config per connection (sections 3.2, 4.3-4.5, 5.2): the Hebbian affordance (equation 1),
the supervised-Kohonen imagery (equation 2), Q-learning (equation 3), the softmax choice, the goal
(PFC.2) and the training of the planning strategy.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

from mindseye.config.params import check_folder_names, param

__all__ = [
    "VARIANTS",
    "ChoiceConfig",
    "GoalConfig",
    "HebbianConfig",
    "ImageryConfig",
    "LearnConfig",
    "PlanningConfig",
    "QConfig",
    "variant_config",
]


@dataclass(frozen=True)
class HebbianConfig:
    """Equation 1, ``dw_ij = eta a_i (a_j - w_ij)``: the weights of an active output unit i move
    toward the input pattern a_j."""

    eta: float = param(0.15, gt=0.0, le=1.0)
    # instar: gated by the output (PMC) unit, toward the input pattern (ours); printed: gated by the
    # input unit, toward the output pattern, as the paper prints equation 1 (mindseye.learn.hebbian)
    rule: Literal["instar", "printed"] = "instar"
    # The order the affordance's examples are presented in: equation 1's running average weighs the
    # later ones more, and a log's order is the exploration's (the Fetch's tree explores red, then blue).
    # shuffled: by the individual's own generator (ours); logged: as logged (the paper variant).
    order: Literal["shuffled", "logged"] = "shuffled"


@dataclass(frozen=True)
class ImageryConfig:
    """The imagery connection (equation 2) and how it is scored (:mod:`mindseye.learn.imagery`).

    ``kind``: ``relative`` (ours: the nearest transitions of the action, carried to where the
    objects are), ``situated`` (a supervised-Kohonen unit per situation prototype and action) or
    ``action`` (equation 2 as printed: a unit per action). The Kohonen kinds step ``eta *
    winner_activation`` toward the observed next map: at most 1 (the paper's eta = 2 with a_win = 1
    overshoots, w -> 2a - w, and oscillates).
    """

    kind: Literal["kernel", "relative", "situated", "action"] = "kernel"
    neighbours: int = param(1, ge=1)  # relative: the nearest transitions averaged (1, 3 and 5 measured: docs/imagery.md)
    # relative: how a neighbour's next map is carried to the situation. rigid: a channel the neighbour
    # only moved (its next map is its map shifted, IoU >= rigid_iou) moves the situation's own map by
    # that shift; any other is the neighbour's next map translated. after: always the latter.
    carry: Literal["rigid", "after"] = "rigid"
    rigid_iou: float = param(0.8, gt=0.0, le=1.0)  # 0.7, 0.8 and 0.9 give the same scores to 0.003 (docs/imagery.md)
    # relative, sampled planning: the repeats of a situation are the action's transitions whose own
    # situations lie within this neighbour distance (cells, summed over channels) of the nearest one's;
    # 1: at most a map cell apart, the same situation as the map resolves it (the repeats of one
    # skill from one posture start 0 apart).
    same_situation: float = param(1.0, ge=0.0)
    # relative, kernel: the spread in the neighbour distance. axes: each channel's column and row
    # standard deviations; tilt: those and the signed square root of their covariance, so that the
    # tool turned one way is not the tool turned the other (measured on the paper iCub: results.md)
    spread: Literal["axes", "tilt"] = "axes"
    # kernel: its leave-one-out validation chooses the bandwidth (a ratio to the nearest transition's
    # distance) and the reach (cells of neighbour distance) from these; its imagined distribution
    # holds at most ``outcomes`` of the action's nearest transitions
    bandwidths: tuple[float, ...] = param((0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0), gt=0.0)
    reaches: tuple[float, ...] = param((1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0, 256.0), gt=0.0)
    outcomes: int = param(8, ge=1, le=256)
    eta: float = param(2.0, gt=0.0)  # the paper's value
    winner_activation: float = param(0.25, gt=0.0, le=1.0)  # a_win: eta * a_win = 0.5, a running average
    new_situation: float = param(0.3, gt=0.0)  # situated: relative L1 distance beyond which a situation gets its own prototype
    max_prototypes: int = param(256, ge=1)  # situated
    # Scoring: a map cell is occupied when at least this part of it is the channel's colour (binary
    # IoU). 0.25: the Fetch's object, 1.5 cells of mass at 32x24, then covers about two cells; at 0.5
    # it is one cell, and an IoU of one cell says only whether it is the same cell.
    occupied: float = param(0.25, gt=0.0, lt=1.0)
    # A transition of a dataset without physics "moved" when a channel's centroid moved this many
    # map cells (the scenes use the logged physics displacement and their move thresholds instead).
    moved_cells: float = param(1.0, gt=0.0)

    def __post_init__(self) -> None:
        if not self.bandwidths or not self.reaches:
            raise ValueError("bandwidths, reaches: at least one value each for the kernel imagery's validation to choose from")
        if self.eta * self.winner_activation > 1.0:
            raise ValueError(
                f"eta * winner_activation = {self.eta * self.winner_activation:g}: above 1 the winner overshoots its target"
            )


@dataclass(frozen=True)
class QConfig:
    """Equation 3 with the standard target ``reward + gamma max Q(s')`` (the paper prints a minus).

    ``input`` and ``step`` choose the form (:mod:`mindseye.learn.qlearning`): ``paper`` / ``fixed``
    is the paper's eta on the map inputs, scaled by sqrt(reference_cells / map cells) so that the step
    on Q is the same at any PC resolution; ``blocks`` / ``normalised`` gives every input block unit
    norm and moves Q(s, a) the fraction ``alpha`` of the way to its target per update.
    """

    eta: float = param(1e-4, gt=0.0)
    gamma: float = param(0.8, ge=0.0, lt=1.0)
    reference_cells: int = param(320 * 240, ge=1)  # the paper's PC map: 320x240
    # The `ours` variant's form (the `paper` variant always uses paper / fixed).
    input: Literal["paper", "blocks"] = "blocks"
    # blocks, with two or more extra blocks (the Fetch's belief and colour): "only" their conjunction
    # instead of them (the default: it learnt fastest in imagination and passed the most simulator
    # tests), "with" it beside them, "none" the blocks alone (the ablation in docs/model-notes.md).
    conjunction: Literal["with", "none", "only"] = "only"
    step: Literal["fixed", "normalised"] = "normalised"
    # The normalised step's fraction: 0.5 makes each update a running average that weights its newest
    # target by half, as the imagery's eta * a_win = 0.5 does (1 would copy the last, noisy target).
    alpha: float = param(0.5, gt=0.0, lt=2.0)


@dataclass(frozen=True)
class ChoiceConfig:
    """The softmax over the PMC activation, the sum of the affordance and the Q inputs (section 4.5)."""

    temperature: float = param(0.1, gt=0.0)


@dataclass(frozen=True)
class GoalConfig:
    """PFC.2: a situation (seen or imagined) is the goal when at least ``fraction`` of the toy's
    (object's) channel lies inside the goal region of the map."""

    fraction: float = param(0.5, gt=0.0, le=1.0)
    side_offset: float = param(0.15, gt=0.0)  # m: the Fetch's sides begin this far left/right of the placement centre


@dataclass(frozen=True)
class PlanningConfig:
    """Training in imagination (section 4.6): a cycle is one Q-learning trial from each start
    situation, at most ``max_steps`` actions, ending at the goal."""

    max_steps: int = param(3, ge=1, le=20)  # a two-skill plan and one spare
    cycles: int = param(10, ge=1)  # hypothesis 1 and experiment 2: 10 training cycles
    cycles_h2: tuple[int, ...] = param((2, 4, 6, 8, 10), ge=1)  # hypothesis 2: the 6-event infants' ages
    cycles_converged: int = param(100, ge=1)  # the cap of the training to convergence, for both strategies
    # Converged: the greedy policy on the probe situations unchanged for this many cycles after the
    # first reward (mindseye.learn.convergence). 10: at 5 the run could stop before the reward's credit
    # had reached a start (Q there still 0, the affordance's policy unchanged for that trivial
    # reason); 5, 10 and 20 measured on both experiments in docs/model-notes.md.
    patience: int = param(10, ge=1)
    curve: tuple[int, ...] = param((1, 2, 5, 10, 20, 50, 100), ge=1)  # learning-curve checkpoints of the converged run
    # The `ours` variant's training starts: every initial posture of experiment 1 (our reading of Fig. 6)
    # or only the test situations (the `paper` variant always trains from the test situations).
    train_starts: Literal["all", "tests"] = "all"
    # What an imagined step answers while Q trains in imagination: `expected` (Q's target is the
    # expectation over the imagery's distribution of outcomes, the trial goes on from one drawn; with
    # a kind of one image it is `nearest`), `nearest` (the imagery's one image, or the mean of its
    # distribution) or `sampled` (one outcome drawn per step: the kernel imagery by its probability,
    # the relative imagery one of the logged repeats of the nearest situation).
    imagined: Literal["expected", "nearest", "sampled"] = "expected"
    # expected: the outcome a training trial goes on from, the `likeliest` (the first on a tie) or
    # one `drawn` by its probability with the training's generator; Q's target is the expectation
    # over every outcome either way. likeliest: the trials visit the situations the imagery most
    # expects, not its off-path outcomes, which the linear Q would share its map weights with
    # (docs/results.md measures both on the medium profile).
    successor: Literal["likeliest", "drawn"] = "likeliest"


@dataclass(frozen=True)
class LearnConfig:
    datasets: tuple[str, ...] = ("icub_tool", "fetch_sort")  # folders under data_dir, written by collect
    # The folder under data_dir the models go to (data_dir/<models>/<dataset>/), and evaluate reads
    # them from: another name keeps models of other settings (another imagery kind) side by side.
    models: str = "models"
    # The learners trained and evaluated side by side: `paper` (the paper's inputs, eta and starts) and
    # `ours` (q.input / q.step, planning.train_starts); see variant_config.
    variants: tuple[str, ...] = ("paper", "ours")
    workers: int = param(2, ge=1, le=64)  # worker processes; one individual is one task
    map_width: int = param(32, ge=1, le=4096)  # the PC map the connections learn on
    map_height: int = param(24, ge=1, le=4096)
    hebbian: HebbianConfig = field(default_factory=HebbianConfig)
    imagery: ImageryConfig = field(default_factory=ImageryConfig)
    q: QConfig = field(default_factory=QConfig)
    choice: ChoiceConfig = field(default_factory=ChoiceConfig)
    goal: GoalConfig = field(default_factory=GoalConfig)
    planning: PlanningConfig = field(default_factory=PlanningConfig)

    def __post_init__(self) -> None:
        check_folder_names("datasets", self.datasets)
        check_folder_names("models", self.models)
        unknown = [v for v in self.variants if v not in VARIANTS]
        if unknown or not self.variants or len(set(self.variants)) != len(self.variants):
            raise ValueError(f"variants: {list(self.variants)}; each of {list(VARIANTS)} at most once")


VARIANTS = ("paper", "ours")


def variant_config(cfg: LearnConfig, variant: str) -> LearnConfig:
    """The learn configuration one variant trains and is tested with: ``paper`` is the paper's form
    of equation 3 (its inputs, eta = 1e-4) trained from the test situations, its affordance from the
    examples in their logged order; ``ours`` is ``cfg`` as it is."""
    if variant == "paper":
        return replace(
            cfg,
            hebbian=replace(cfg.hebbian, order="logged"),
            q=replace(cfg.q, input="paper", step="fixed"),
            planning=replace(cfg.planning, train_starts="tests", imagined="nearest"),
        )
    if variant == "ours":
        return cfg
    raise ValueError(f"unknown variant {variant!r}; known: {', '.join(VARIANTS)}")
