"""One individual's connections from a dataset, per kind of dataset: an explored iCub infant (each
infant derived from it, restricted to its own skills), a Fetch robot, or a generic dataset's source
(its imagery only). Each runs in a worker process and writes its models (:mod:`mindseye.learn.models`).
Reads datasets only; imports no simulator.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np

from mindseye.config.learn import LearnConfig
from mindseye.dataset.format import GENERIC, PRODUCERS
from mindseye.dataset.generic import channel_coverage, coverage_warnings, map_channels
from mindseye.dataset.reader import Dataset
from mindseye.errors import DatasetError
from mindseye.learn.goal import fetch_goal, icub_goal
from mindseye.learn.imagery import make_imagery
from mindseye.learn.models import write_model
from mindseye.learn.scoring import goal_calibration, imagery_scores
from mindseye.learn.train import Model, greedy_success, train_model
from mindseye.learn.transitions import Transitions, fetch_transitions, generic_transitions, icub_transitions
from mindseye.perception.camera import CameraModel
from mindseye.runtime.seeds import learn_rng
from mindseye.vocab import ACTIONS, COLORS, EVENTS, POSTURES, TOOL_BEHIND_TOY, TOOL_FAR_FROM_TOY

__all__ = ["LEARNERS", "Task", "generic_learner", "register_learner", "run_task"]


@dataclass(frozen=True)
class Task:
    dataset: str
    scene: str
    index_sha256: str  # of the dataset's index, hashed once for all its models' cards
    root: Path
    individual: int
    out: Path
    seed: int
    cfg: LearnConfig


def _card_of(task: Task) -> dict[str, Any]:
    return {"dataset": task.dataset, "index_sha256": task.index_sha256, "cfg": task.cfg}


def _metrics(
    model: Model,
    train: Transitions,
    test: Transitions,
    channels: tuple[str, ...],
    starts: dict[str, np.ndarray],
    reward: Callable[[np.ndarray], float],
    cfg: LearnConfig,
) -> dict[str, Any]:
    return {
        "train_transitions": len(train),
        "imagery": imagery_scores(model.imagery, train, test, len(model.allowed), channels, cfg.imagery),
        "goal_calibration": goal_calibration(model.imagery, test, reward),
        "greedy_in_imagination": {
            v: {k: greedy_success(model, v, k, starts, reward, cfg) for k in (str(cfg.planning.cycles), "converged")}
            for v in cfg.variants
        },
    }


def _camera(ds: Dataset, individual: int):
    row = next((r for r in ds.rows if r["individual"] == individual), None)
    if row is None:
        raise DatasetError(f"{ds.root}: no episode of individual {individual}")
    camera = ds.episode(row["episode_id"]).camera
    if camera is None:
        raise DatasetError(f"{ds.root}: episode {row['episode_id']} has no camera calibration")
    return camera


def _starts(tr: Transitions, names: Sequence[str]) -> dict[str, np.ndarray]:
    """The first training situation of each named start (posture or colour)."""
    out = {}
    for name in names:
        rows = np.flatnonzero((tr.start == name) & ~tr.held_out)
        if rows.size:
            out[name] = tr.before[rows[0]]
    return out


def _restrict(tr: Transitions, neurons: set[int]) -> Transitions:
    """An infant's own transitions: its skills, and chains whose first skill is its too."""
    keep = np.isin(tr.action, list(neurons)) & ((tr.parent_action < 0) | np.isin(tr.parent_action, list(neurons)))
    return tr.select(keep)


# --- iCub ------------------------------------------------------------------------------------------
def _run_icub(task: Task) -> list[dict[str, Any]]:
    ds = Dataset(task.root)
    cfg = task.cfg
    n_neurons = ds.config.collect.exploration.n_neurons
    everything = icub_transitions(ds, task.individual, cfg.map_width, cfg.map_height)
    if everything.camera is None:  # an infant that found no skill has no experience: its camera from any episode
        everything.camera = _camera(ds, task.individual)
    reward = icub_goal(ds.config.collect, everything.camera, everything.layout, cfg.goal.fraction)
    infants = [r for r in ds.table("infants") if r["individual"] == task.individual] or [
        {
            "infant": task.individual,
            "individual": task.individual,
            "n_events": len(EVENTS),
            "neurons": sorted(set(everything.action)),
        }
    ]
    results = []
    for inf in infants:
        neurons = set(inf["neurons"])
        tr = _restrict(everything, neurons)
        train, test = tr.select(~tr.held_out), tr.select(tr.held_out)
        allowed = np.isin(np.arange(n_neurons), list(neurons))
        starts = {"tests": _starts(train, (TOOL_BEHIND_TOY, TOOL_FAR_FROM_TOY)), "all": _starts(train, POSTURES)}
        cycles = sorted({cfg.planning.cycles, *(cfg.planning.cycles_h2 if inf["n_events"] == len(EVENTS) else ())})

        def infant_rng(v: str, c: int | str, i: int = inf["infant"]) -> np.random.Generator:
            return learn_rng(task.seed, "icub_tool", i, v, c)

        model = train_model(
            train,
            n_neurons,
            allowed,
            starts,
            reward,
            cfg,
            infant_rng,
            cycles,
            train.layout.map_size,
            n_events=len(EVENTS),
        )
        model.metrics = _metrics(model, train, test, ("tool", "toy"), starts["tests"], reward, cfg)
        card = {
            "individual": task.individual,
            "infant": inf["infant"],
            "n_events": inf["n_events"],
            "neurons": sorted(neurons),
            "start_situations": list(starts["tests"]),
            "cycles": cycles,
        }
        results.append(write_model(task.out, f"infant-{inf['infant']:03d}", model, card, **_card_of(task)))
    return results


# --- Fetch ---------------------------------------------------------------------------------------
def _run_fetch(task: Task) -> list[dict[str, Any]]:
    ds = Dataset(task.root)
    cfg = task.cfg
    tr = fetch_transitions(ds, task.individual, cfg.map_width, cfg.map_height)
    if not len(tr):
        raise DatasetError(f"{task.root}: robot {task.individual} has no training episodes to learn from")
    camera = cast(CameraModel, tr.camera)  # a Fetch dataset's episodes carry the head camera
    reward = fetch_goal(ds.config.collect, camera, tr.layout, cfg.goal.fraction, cfg.goal.side_offset)
    train, test = tr.select(~tr.held_out), tr.select(tr.held_out)
    starts = _starts(train, COLORS)
    cycles = [cfg.planning.cycles]
    model = train_model(
        train,
        len(ACTIONS),
        np.ones(len(ACTIONS), bool),
        {"tests": starts, "all": starts},
        reward,
        cfg,
        lambda v, c: learn_rng(task.seed, "fetch_sort", task.individual, v, c),
        cycles,
        train.layout.dim,
    )
    model.metrics = _metrics(model, train, test, ("object",), starts, reward, cfg)
    # the imagery at the test tasks' positions, where the robot never trained (read only to score it)
    elsewhere = fetch_transitions(ds, task.individual, cfg.map_width, cfg.map_height, split="test")
    if len(elsewhere):
        model.metrics["imagery_test_positions"] = imagery_scores(
            model.imagery, train, elsewhere, len(ACTIONS), ("object",), cfg.imagery
        )
        # its probability of the goal after one action there, against what the logged action did
        model.metrics["goal_calibration_test_positions"] = goal_calibration(model.imagery, elsewhere, reward)
    card = {"individual": task.individual, "start_situations": list(starts), "cycles": cycles}
    return [write_model(task.out, f"robot-{task.individual:03d}", model, card, **_card_of(task))]


# --- generic datasets ------------------------------------------------------------------------------
def _run_generic(task: Task) -> list[dict[str, Any]]:
    """A generic dataset's source: its imagery, scored on the held-out episodes (no goal, no Q)."""
    ds = Dataset(task.root)
    cfg = task.cfg
    tr, names = generic_transitions(ds, task.individual, cfg.map_width, cfg.map_height, cfg.imagery.moved_cells)
    train, test = tr.select(~tr.held_out), tr.select(tr.held_out)
    if not len(train):
        raise DatasetError(f"{task.root}: source {task.individual} has no training episodes (every one is held out)")
    imagery = make_imagery(len(names), tr.layout, cfg.imagery).fit(train.before, train.action, train.after)
    model = Model(tr.layout, np.ones(len(names), bool), imagery, np.zeros((0, tr.layout.dim)))
    channels = tuple(c.name for c in map_channels(ds.info))
    lay = tr.layout
    maps = tr.before[:, : lay.map_size].reshape(-1, lay.channels, lay.height, lay.width)
    coverage = channel_coverage(maps, cfg.imagery.occupied)
    model.metrics = {
        "train_transitions": len(train),
        "imagery": imagery_scores(imagery, train, test, len(names), channels, cfg.imagery),
        "greedy_in_imagination": {},
        "channel_coverage": dict(zip(channels, coverage.tolist())),
        "warnings": coverage_warnings(channels, coverage),
    }
    card = {"individual": task.individual, "actions": list(names), "map_channels": list(channels)}
    return [write_model(task.out, f"{PRODUCERS[GENERIC]}-{task.individual:03d}", model, card, **_card_of(task))]


# scene -> how one task of its datasets is learned (an explored iCub, a robot, a generic source)
LEARNERS: dict[str, Callable[[Task], list[dict[str, Any]]]] = {
    "icub_tool": _run_icub,
    "fetch_sort": _run_fetch,
    GENERIC: _run_generic,
}


def register_learner(scene: str, learner: Callable[[Task], list[dict[str, Any]]]) -> None:
    """Learn ``scene``'s datasets with ``learner`` (one task: its model cards, written with
    :func:`~mindseye.learn.models.write_model`); a scene whose datasets are before/after episodes
    with map channels may take :data:`generic_learner` (docs/operations.md, "A new scene")."""
    if scene in LEARNERS:
        raise ValueError(f"scene {scene!r} has a learner already")
    LEARNERS[scene] = learner


generic_learner = _run_generic


def run_task(task: Task) -> list[dict[str, Any]]:
    """Train and write the task's models; their cards."""
    return LEARNERS[task.scene](task)
