"""Every random stream of a run, keyed in one place.

A run has one root ``seed``; every ``numpy.random.Generator`` a stage uses is derived from it by a
key that says what the stream is for, never by how many draws came before. So a stage that skips
an individual (a resumed collection, a model that is up to date) or an infant that detects fewer
events draws the same numbers for the same steps, and a new stream never shifts an old one. The
numbers below are part of the datasets' and results' identity: changing one changes the files a
seed gives.

- collect: an iCub infant's streams are spawned from ``SeedSequence(seed)`` (one child per explored
  infant, then events / exploration / derivation), and each step of its exploration is keyed off
  its exploration seed by :data:`ICUB_STEP` and the step's own numbers (:func:`keyed_rng`); a Fetch
  robot's from ``SeedSequence([seed, FETCH_ROBOTS])``, keyed by :data:`FETCH_SPLIT`.
- learn: one Q training per (scene, individual, variant, cycles) (:func:`learn_rng`).
- evaluate: one stream per (scene, purpose, ...) (:func:`evaluate_rng`), the purposes in
  :data:`EVALUATE_PURPOSE`.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "EVALUATE_PURPOSE",
    "FETCH_SPLIT",
    "ICUB_STEP",
    "SCENE",
    "STRATEGY",
    "VARIANT",
    "evaluate_rng",
    "fetch_robot_seeds",
    "infant_seeds",
    "keyed_rng",
    "learn_rng",
]

SCENE = {"icub_tool": 1, "fetch_sort": 2}  # learn and evaluate
VARIANT = {"paper": 1, "ours": 2}  # learn: the two learners
STRATEGY = {"reactive": 1, "planning": 2}  # evaluate
ICUB_STEP = {"babble": 0, "refine": 1, "experience": 2, "refine_noise": 3}  # collect: an infant's steps
FETCH_ROBOTS = 1  # collect: the Fetch robots' root, [seed, FETCH_ROBOTS]
FETCH_SPLIT = {"train": 0, "test": 1}  # collect: a robot's training and test tasks
EVALUATE = 3  # evaluate: its root, [seed, EVALUATE, scene, ...]
EVALUATE_PURPOSE = {"train": 1, "test": 2, "replay": 3, "curve": 4}
_LEARN_AFFORDANCE = 1_000_000  # learn: the affordance's example order, apart from every number of cycles
_LEARN_CONVERGED = 0  # learn: the run trained to convergence (no fixed run has 0 cycles)


def keyed_rng(seed: np.random.SeedSequence, *key: int) -> np.random.Generator:
    """The random stream of one step of an individual's exploration, keyed by what the step is (not by
    how many draws came before it): an infant detecting fewer events, or a robot with fewer tasks,
    draws the same numbers for the same steps."""
    return np.random.default_rng(np.random.SeedSequence(seed.entropy, spawn_key=(*seed.spawn_key, *key)))


def infant_seeds(seed: int, explored: int) -> list[tuple[np.random.SeedSequence, ...]]:
    """Per explored infant: the seeds of its events, its exploration and its derived infants."""
    return [tuple(s.spawn(3)) for s in np.random.SeedSequence(seed).spawn(explored)]


def fetch_robot_seeds(seed: int, robots: int) -> list[np.random.SeedSequence]:
    return np.random.SeedSequence([seed, FETCH_ROBOTS]).spawn(robots)


def learn_rng(seed: int, scene: str, individual: int, variant: str, cycles: int | str) -> np.random.Generator:
    """The generator of one Q training: ``cycles`` an int, or ``"converged"`` for the converged run, or
    ``"affordance"`` for the order of the affordance's examples."""
    if isinstance(cycles, str):
        key = {"converged": _LEARN_CONVERGED, "affordance": _LEARN_AFFORDANCE}[cycles]
    else:
        key = int(cycles)
    return np.random.default_rng(np.random.SeedSequence([seed, SCENE[scene], individual, VARIANT[variant], key]))


def evaluate_rng(seed: int, scene: str, *key: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([seed, EVALUATE, SCENE[scene], *key]))
