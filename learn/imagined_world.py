"""Worlds the Q-learner acts in, and training by Q-learning trials (section 4.6), pure numpy.

A :class:`World` takes a situation and an action and answers with the next situation and the
reward. The planning world answers from the imagery connection and the goal alone, so trials in it
never touch the simulator; the reactive world (overt movements in MuJoCo) belongs to the evaluate
stage and runs the same :func:`trial`.

A situation is a flat vector: the PC map (channels, height, width), then ``extra`` units (the
Fetch's belief and object information, in blocks), as :class:`Layout` says.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple, Protocol, cast

import numpy as np

from mindseye.config.learn import ChoiceConfig, QConfig
from mindseye.learn.choice import choose
from mindseye.learn.hebbian import activate
from mindseye.learn.imagery import Imagery
from mindseye.learn.qlearning import LinearQ, features, input_size

__all__ = [
    "Layout",
    "Outcome",
    "PlanningWorld",
    "Step",
    "Trial",
    "World",
    "activation",
    "affordance_input",
    "greedy",
    "success_probability",
    "trial",
]


@dataclass(frozen=True)
class Layout:
    """How a situation vector is laid out: a (channels, height, width) map, then ``n_extra`` units."""

    channels: int
    height: int
    width: int
    n_extra: int = 0
    blocks: tuple[int, ...] = ()  # how the extra units group (the Fetch: beliefs, colours); (): one block

    def __post_init__(self) -> None:
        if self.blocks and sum(self.blocks) != self.n_extra:
            raise ValueError(f"extra blocks {self.blocks} do not add up to {self.n_extra} units")

    @property
    def map_size(self) -> int:
        return self.channels * self.height * self.width

    @property
    def dim(self) -> int:
        return self.map_size + self.n_extra

    def map(self, s: np.ndarray) -> np.ndarray:
        return np.asarray(s)[: self.map_size].reshape(self.channels, self.height, self.width)

    def extra(self, s: np.ndarray) -> np.ndarray:
        return np.asarray(s)[self.map_size :]

    def pack(self, pc: np.ndarray, extra: np.ndarray | None = None) -> np.ndarray:
        parts = [np.asarray(pc, float).ravel()] + ([] if extra is None else [np.asarray(extra, float)])
        out = np.concatenate(parts)
        if out.size != self.dim:
            raise ValueError(f"situation of {out.size} values, expected {self.dim}")
        return out

    def extra_blocks(self) -> tuple[int, ...]:
        return self.blocks or ((self.n_extra,) if self.n_extra else ())

    def q_input(self, s: np.ndarray, cfg: QConfig) -> np.ndarray:
        return features(self.map(s), cfg, self.extra(s) if self.n_extra else None, self.extra_blocks())

    def q_dim(self, cfg: QConfig) -> int:
        """The length of :meth:`q_input`."""
        return input_size(self.map_size, self.extra_blocks(), cfg)


class World(Protocol):
    def step(self, situation: np.ndarray, action: int) -> tuple[np.ndarray, float]:
        """The next situation and the reward of ``action`` in ``situation``."""
        ...


class Outcome(NamedTuple):
    """One possible next situation of an imagined step, with its probability and reward."""

    probability: float
    situation: np.ndarray
    reward: float


@dataclass
class PlanningWorld:
    """Mental imagery: the next situation from the imagery connection, the reward from the goal.
    With ``rng`` each step draws one of the imagery's possible next situations (``sample``), else
    it is the imagery's one image (``imagine``). With ``expected`` a trial learns from the whole
    imagined distribution (:meth:`outcomes`: Q's target is its expectation) and goes on from one
    outcome drawn with ``rng`` by its probability (without ``rng``: the most probable)."""

    imagery: Imagery
    reward: Callable[[np.ndarray], float]
    steps: int = 0  # imagined actions so far (the cost of training in imagination)
    rng: np.random.Generator | None = None
    expected: bool = False

    def step(self, situation: np.ndarray, action: int) -> tuple[np.ndarray, float]:
        self.steps += 1
        if self.rng is None:
            nxt = self.imagery.imagine(situation, action)
        else:
            nxt = self.imagery.sample(situation, action, self.rng)
        return nxt, self.reward(nxt)

    def outcomes(self, situation: np.ndarray, action: int) -> list[Outcome]:
        """Every imagined outcome of ``action`` in ``situation`` (one imagined action)."""
        self.steps += 1
        p, nexts = self.imagery.outcomes(situation, action)
        return [Outcome(float(pk), n, self.reward(n)) for pk, n in zip(p, nexts)]

    def draw(self, outcomes: Sequence[Outcome]) -> Outcome:
        """The outcome a trial goes on from: drawn with ``rng``, or the most probable (the first on a tie)."""
        if len(outcomes) == 1:
            return outcomes[0]
        p = np.array([o.probability for o in outcomes])
        k = int(self.rng.choice(len(p), p=p / p.sum())) if self.rng is not None else int(np.argmax(p))
        return outcomes[k]


class Trial(NamedTuple):
    success: bool  # the goal was reached (the world's reward reached 1)
    actions: tuple[int, ...]


class Step(NamedTuple):
    """One step of a trial, as :func:`trial` reports it to its ``observe`` callback."""

    number: int  # the step's place in the trial, from 0 (not ``index``: that is tuple.index)
    situation: np.ndarray
    activation: np.ndarray  # (n_neurons,) the PMC activation the choice was made from
    action: int
    next_situation: np.ndarray
    reward: float


def affordance_input(s: np.ndarray, layout: Layout, cfg: QConfig, n_inputs: int) -> np.ndarray:
    """What the affordance reads of a situation: the Q input itself when its blocks are of equal
    weight (C1 and C3 then weigh the same input the same), otherwise the first ``n_inputs`` values."""
    return layout.q_input(s, cfg) if cfg.input == "blocks" else np.asarray(s)[:n_inputs]


def activation(s: np.ndarray, layout: Layout, q: LinearQ, affordance: np.ndarray | None) -> np.ndarray:
    """The PMC activation in situation ``s``: the affordance's response (cosine, equation 1's
    weights) plus the Q values (section 4.5)."""
    x = layout.q_input(s, q.cfg)
    act = q.values(x)
    if affordance is not None:
        act = act + activate(affordance, x if q.cfg.input == "blocks" else s[: affordance.shape[1]])
    return act


def trial(
    world: World,
    q: LinearQ,
    start: np.ndarray,
    layout: Layout,
    allowed: np.ndarray,
    max_steps: int,
    choice: ChoiceConfig | None,
    rng: np.random.Generator | None = None,
    affordance: np.ndarray | None = None,
    update: bool = True,
    observe: Callable[[Step], None] | None = None,
) -> Trial:
    """One Q-learning trial (a training cycle from one start): choose by softmax over the PMC
    activation (affordance + Q), act in ``world``, update Q (equation 3), until the goal or
    ``max_steps`` actions. ``affordance`` (n_neurons, n_inputs) reads the first n_inputs values of
    the situation. With ``choice`` None the trial is the learned policy: the most active allowed
    neuron at every step (:func:`greedy`). Q is changed only when ``update`` and ``choice`` is given
    (a test chooses by softmax as in training but learns nothing). ``observe`` sees every step."""
    s, done_actions = np.asarray(start, float), []
    for k in range(max_steps):
        act = activation(s, layout, q, affordance)
        if choice is None:
            a = int(np.argmax(np.where(allowed, act, -np.inf)))
        else:
            # a trial with a choice is always given its generator (every caller passes one)
            a = choose(act, choice.temperature, cast(np.random.Generator, rng), allowed)
        outcomes = world.outcomes(s, a) if isinstance(world, PlanningWorld) and world.expected else None
        if outcomes is not None:
            _, s_next, r = cast(PlanningWorld, world).draw(outcomes)  # outcomes only come from a PlanningWorld
        else:
            s_next, r = world.step(s, a)
        done_actions.append(a)
        if observe is not None:
            observe(Step(k, s, act, a, s_next, r))
        goal = r >= 1.0
        if choice is not None and update and outcomes is not None:
            targets = [
                (o.probability, o.reward, None if o.reward >= 1.0 else layout.q_input(o.situation, q.cfg)) for o in outcomes
            ]
            q.update_expected(layout.q_input(s, q.cfg), a, targets, allowed)
        elif choice is not None and update:
            q.update(layout.q_input(s, q.cfg), a, r, None if goal else layout.q_input(s_next, q.cfg), allowed)
        if goal:
            return Trial(True, tuple(done_actions))
        s = s_next
    return Trial(False, tuple(done_actions))


def greedy(
    world: World,
    q: LinearQ,
    start: np.ndarray,
    layout: Layout,
    allowed: np.ndarray,
    max_steps: int,
    affordance: np.ndarray | None = None,
) -> Trial:
    """The learned policy without exploration or learning."""
    return trial(world, q, start, layout, allowed, max_steps, None, None, affordance)


def success_probability(
    world: PlanningWorld,
    q: LinearQ,
    start: np.ndarray,
    layout: Layout,
    allowed: np.ndarray,
    max_steps: int,
    affordance: np.ndarray | None = None,
    floor: float = 1e-4,
) -> float:
    """The probability that the learned (greedy) policy reaches the goal within ``max_steps`` in
    imagination, over the whole tree of imagined outcomes (branches less probable than ``floor`` are
    left out, counted as failures): ``P(s, k) = sum_j p_j (1 if r_j >= 1 else P(s_j, k + 1))``."""

    def below(s: np.ndarray, k: int, reach: float) -> float:
        if k == max_steps:
            return 0.0
        act = activation(s, layout, q, affordance)
        a = int(np.argmax(np.where(allowed, act, -np.inf)))
        total = 0.0
        for o in world.outcomes(s, a):
            if reach * o.probability < floor:
                continue
            total += o.probability * (1.0 if o.reward >= 1.0 else below(o.situation, k + 1, reach * o.probability))
        return total

    return below(np.asarray(start, float), 0, 1.0)
