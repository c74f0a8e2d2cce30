"""Experiment 1's reactive strategy: Q trained from zero by trials executed overtly in the simulator
(:class:`~mindseye.evaluate.worlds.ICubWorld`), the same trials (:func:`mindseye.learn.imagined_world.trial`),
cycles and start situations as the planning strategy's in imagination."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from mindseye.config.learn import LearnConfig
from mindseye.errors import SimulationError
from mindseye.evaluate.mind import Mind, linear_q
from mindseye.evaluate.worlds import ICubWorld
from mindseye.learn.convergence import greedy_policy, train_cycles
from mindseye.learn.imagined_world import trial
from mindseye.learn.qlearning import LinearQ
from mindseye.vocab import POSTURES, SITUATIONS

__all__ = ["ReactiveRun", "curve_checkpoints", "train_reactive", "train_reactive_converged"]


def curve_checkpoints(vc: LearnConfig) -> list[int]:
    """The learning curve's checkpoints a converged run reaches (those within its cap)."""
    return [c for c in vc.planning.curve if c <= vc.planning.cycles_converged]


def _reactive_cycle(
    world: ICubWorld, q: LinearQ, mind: Mind, variant: str, vc: LearnConfig, rng: np.random.Generator
) -> tuple[bool, int]:
    """One reactive training cycle, executed overtly: a trial from each start the variant trains from
    (as its planning strategy does in imagination); whether any reached the goal, and how many trials
    the physics ended by diverging (the trial ends there; Q keeps the updates made before)."""
    hit, diverged = False, 0
    for posture in POSTURES if vc.planning.train_starts == "all" else tuple(SITUATIONS.values()):
        try:
            t = trial(
                world, q, world.reset(posture), mind.layout, mind.allowed, vc.planning.max_steps, vc.choice, rng,
                mind.affordance(variant),
            )  # fmt: skip
            hit |= t.success
        except SimulationError:
            diverged += 1
    return hit, diverged


def train_reactive(
    world: ICubWorld, mind: Mind, variant: str, vc: LearnConfig, cycles: int, rng: np.random.Generator
) -> tuple[LinearQ, int]:
    """The reactive strategy: ``cycles`` Q-learning cycles from zero; returns Q and the diverged trials."""
    q, diverged = mind.q(variant, str(cycles), vc, trained=False), 0
    for _ in range(cycles):
        diverged += _reactive_cycle(world, q, mind, variant, vc, rng)[1]
    return q, diverged


@dataclass
class ReactiveRun:
    """The reactive strategy trained to convergence (:func:`mindseye.learn.convergence.train_cycles`,
    the planning run's criterion, probes and cap), with its cost at every cycle it ran."""

    q: LinearQ  # at convergence (at the cap when it did not converge)
    converged: int | None
    checkpoints: dict[int, np.ndarray]  # the learning curve's checkpoints reached -> Q weights
    costs: dict[int, dict[str, float]]  # cycle -> physics_steps, actions, cpu_s so far
    diverged: int


def train_reactive_converged(
    world: ICubWorld, mind: Mind, variant: str, vc: LearnConfig, rng: np.random.Generator, curve: bool
) -> ReactiveRun:
    """Train reactively until the greedy policy on the learn stage's probes settles; on to the last
    checkpoint of the learning curve when ``curve``, else stopping at convergence (or the cap)."""
    p, q, t0 = vc.planning, mind.q(variant, "converged", vc, trained=False), time.process_time()
    costs: dict[int, dict[str, float]] = {}
    diverged = 0

    def cycle(c: int) -> bool:
        nonlocal diverged
        hit, d = _reactive_cycle(world, q, mind, variant, vc, rng)
        diverged += d
        costs[c] = {"physics_steps": world.physics_steps, "actions": world.actions, "cpu_s": time.process_time() - t0}
        return hit

    def policy() -> tuple[int, ...]:
        return greedy_policy(q, mind.layout, mind.arrays["probes"], mind.allowed, mind.affordance(variant))

    checkpoints = curve_checkpoints(vc) if curve else []
    run = train_cycles(cycle, q, policy, checkpoints, p.patience, p.cycles_converged, max(checkpoints, default=0))
    return ReactiveRun(linear_q(run.weights, vc), run.converged, run.checkpoints, costs, diverged)
