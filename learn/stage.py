"""The learn stage: every individual's connections from a dataset, written as model files.

For each dataset of ``learn.datasets``, one task per explored iCub individual (which trains each
infant derived from it, restricted to that infant's skills) or per Fetch robot, run in worker
processes. Each model is written to ``data/models/<dataset>/<name>/`` as ``weights.npz`` (plain
arrays, read with ``allow_pickle=False``) and ``card.json`` (the configuration, the dataset's format
version and index hash, the package version and the metrics), into a temporary folder renamed when
complete. Reads datasets only; imports no simulator.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mindseye.config.collect import CollectConfig
from mindseye.config.learn import LearnConfig
from mindseye.config.params import to_mapping
from mindseye.dataset.format import FORMAT_VERSION, GENERIC, INDEX_PATH, PRODUCERS
from mindseye.dataset.generic import map_channels
from mindseye.dataset.reader import Dataset
from mindseye.errors import DatasetError, MindseyeError
from mindseye.executor import PROCESS, ExecutorConfig, run_tasks
from mindseye.learn.goal import goal_reward, region_mask
from mindseye.learn.imagery import Imagery, imagery_from_arrays, make_imagery
from mindseye.learn.scoring import imagery_scores
from mindseye.learn.train import Model, greedy_success, train_model
from mindseye.learn.transitions import Transitions, fetch_transitions, generic_transitions, icub_transitions
from mindseye.learn.world import Layout
from mindseye.perception.camera import CameraModel
from mindseye.perception.pc_map import OBJECT, TOY
from mindseye.vocab import ACTIONS, BELIEFS, COLORS, EVENTS, POSTURES, TOOL_BEHIND_TOY, TOOL_FAR_FROM_TOY

__all__ = ["MODELS_DIR", "LearnResult", "fetch_goal", "icub_goal", "index_hash", "learn", "load_model", "model_imagery"]

log = logging.getLogger("mindseye")

MODELS_DIR = "models"
_SCENE_CODE = {"icub_tool": 1, "fetch_sort": 2}


def index_hash(root: Path) -> str:
    """SHA-256 of the dataset's ``index.parquet``: a model card names the exact data it came from."""
    return hashlib.sha256((Path(root) / INDEX_PATH).read_bytes()).hexdigest()


_VARIANT_CODE = {"paper": 1, "ours": 2}


_AFFORDANCE_KEY = 1_000_000  # the affordance's order: apart from every number of cycles


def _rng(seed: int, scene: str, individual: int, variant: str, cycles: int | str) -> np.random.Generator:
    """The generator of one Q training: ``cycles`` an int, or ``"converged"`` for the converged run, or
    ``"affordance"`` for the order of the affordance's examples."""
    key = {"converged": 0, "affordance": _AFFORDANCE_KEY}.get(str(cycles)) if isinstance(cycles, str) else int(cycles)
    return np.random.default_rng(np.random.SeedSequence([seed, _SCENE_CODE[scene], individual, _VARIANT_CODE[variant], key]))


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
        "greedy_in_imagination": {
            v: {k: greedy_success(model, v, k, starts, reward, cfg) for k in (str(cfg.planning.cycles), "converged")}
            for v in cfg.variants
        },
    }


# --- iCub ------------------------------------------------------------------------------------------
def icub_goal(cfg: CollectConfig, camera: CameraModel, layout: Layout, fraction: float) -> Callable[[np.ndarray], float]:
    """PFC.2 of the tool-use task: reward 1 when the toy's channel of a situation's map lies in the
    reachable area as ``camera`` sees it (the planning world's reward, and the reactive world's)."""
    scene = cfg.icub_tool
    region = region_mask(
        camera,
        (layout.height, layout.width),
        scene.table_top + scene.toy_half_height,
        lambda x, y: (x < scene.reach_x) & (np.abs(y) < scene.reach_half_width),
    )
    return lambda s: goal_reward(layout.map(s)[TOY], region, fraction)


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
        model = train_model(
            train,
            n_neurons,
            allowed,
            starts,
            reward,
            cfg,
            lambda v, c, i=inf["infant"]: _rng(task.seed, "icub_tool", i, v, c),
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
        results.append(_write(task, f"infant-{inf['infant']:03d}", model, card))
    return results


# --- Fetch ---------------------------------------------------------------------------------------
def fetch_goal(
    cfg: CollectConfig, camera: CameraModel, layout: Layout, fraction: float, side_offset: float
) -> Callable[[np.ndarray], float]:
    """PFC.2 of the sorting task: reward 1 when the object's channel lies on the side the users want
    for the colour the object-information units hold (no colour known: no goal)."""
    f = cfg.fetch_sort
    cy = f.scene.placement_center[1]
    z = f.scene.table_top + f.scene.object_half_size
    shape = (layout.height, layout.width)
    regions = {
        "left": region_mask(camera, shape, z, lambda x, y: y > cy + side_offset),
        "right": region_mask(camera, shape, z, lambda x, y: y < cy - side_offset),
    }

    def reward(s: np.ndarray) -> float:
        units = layout.extra(s)[len(BELIEFS) :]
        if units.max() <= 0:
            return 0.0  # no colour known: no goal
        side = f.goals.get(COLORS[int(np.argmax(units))])
        return goal_reward(layout.map(s)[OBJECT], regions[side], fraction) if side else 0.0

    return reward


def _run_fetch(task: Task) -> list[dict[str, Any]]:
    ds = Dataset(task.root)
    cfg = task.cfg
    tr = fetch_transitions(ds, task.individual, cfg.map_width, cfg.map_height)
    if not len(tr):
        raise DatasetError(f"{task.root}: robot {task.individual} has no training episodes to learn from")
    reward = fetch_goal(ds.config.collect, tr.camera, tr.layout, cfg.goal.fraction, cfg.goal.side_offset)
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
        lambda v, c: _rng(task.seed, "fetch_sort", task.individual, v, c),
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
    card = {"individual": task.individual, "start_situations": list(starts), "cycles": cycles}
    return [_write(task, f"robot-{task.individual:03d}", model, card)]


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
    model.metrics = {
        "train_transitions": len(train),
        "imagery": imagery_scores(imagery, train, test, len(names), channels, cfg.imagery),
        "greedy_in_imagination": {},
    }
    card = {"individual": task.individual, "actions": list(names), "map_channels": list(channels)}
    return [_write(task, f"{PRODUCERS[GENERIC]}-{task.individual:03d}", model, card)]


# --- files ---------------------------------------------------------------------------------------
def _write(task: Task, name: str, model: Model, card: dict[str, Any]) -> dict[str, Any]:
    from mindseye import __version__

    folder = task.out / name
    tmp = folder.with_name(folder.name + ".tmp")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    np.savez_compressed(tmp / "weights.npz", **model.arrays())
    full = {
        "name": name,
        "dataset": task.dataset,
        "format_version": FORMAT_VERSION,
        "index_sha256": task.index_sha256,
        "package_version": __version__,
        "layout": {
            "channels": model.layout.channels,
            "height": model.layout.height,
            "width": model.layout.width,
            "extra": model.layout.n_extra,
            "blocks": list(model.layout.blocks),
        },
        "variants": {v: run.card() for v, run in model.runs.items()},
        "planning_seconds": {v: run.seconds for v, run in model.runs.items()},
        "config": to_mapping(task.cfg),
        **card,
        "metrics": model.metrics,
    }
    (tmp / "card.json").write_text(json.dumps(full, indent=2) + "\n")
    for path in tmp.iterdir():
        with open(path, "rb") as f:
            os.fsync(f.fileno())
    if folder.exists():
        shutil.rmtree(folder)
    tmp.rename(folder)
    return full


def load_model(folder: Path, dataset: Dataset) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """A model's card and arrays, refused (:class:`DatasetError`) if its card names another dataset,
    format version or index than ``dataset``."""
    folder = Path(folder)
    try:
        card = json.loads((folder / "card.json").read_text())
    except (OSError, ValueError) as exc:
        raise DatasetError(f"{folder}: unreadable model card ({exc})") from None
    if card.get("format_version") != FORMAT_VERSION:
        raise DatasetError(
            f"{folder}: model of dataset format {card.get('format_version')}; this mindseye reads {FORMAT_VERSION}"
        )
    if card.get("dataset") != dataset.scene or card.get("index_sha256") != index_hash(dataset.root):
        raise DatasetError(f"{folder}: the model card names another dataset than {dataset.root} (its index differs)")
    with np.load(folder / "weights.npz", allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    return card, arrays


def model_imagery(arrays: dict[str, np.ndarray], card: dict[str, Any], cfg: LearnConfig) -> Imagery:
    """The imagery of a model's arrays and card (its kind is the one it was trained with)."""
    lay = card["layout"]
    layout = Layout(lay["channels"], lay["height"], lay["width"], lay["extra"], tuple(lay["blocks"]))
    return imagery_from_arrays(
        {k[len("imagery_") :]: v for k, v in arrays.items() if k.startswith("imagery_")},
        len(arrays["allowed"]),
        layout,
        cfg.imagery,
    )


# --- the stage -----------------------------------------------------------------------------------
_RUNNERS = {"icub_tool": _run_icub, "fetch_sort": _run_fetch, GENERIC: _run_generic}


def _run(task: Task) -> list[dict[str, Any]]:
    return _RUNNERS[task.scene](task)


def _model_names(ds: Dataset, individuals: list[int]) -> dict[int, list[str]]:
    """The models each task writes: an explored infant's derived infants, or a robot (the infants
    table is read once)."""
    if ds.scene != "icub_tool":
        return {i: [f"{PRODUCERS[ds.scene]}-{i:03d}"] for i in individuals}
    derived: dict[int, list[int]] = {}
    for r in ds.table("infants"):
        derived.setdefault(r["individual"], []).append(r["infant"])
    return {i: [f"infant-{k:03d}" for k in derived.get(i, [i])] for i in individuals}


def _up_to_date(folder: Path, digest: str, cfg: LearnConfig) -> dict[str, Any] | None:
    """A model's card if it was written, complete, from this dataset's index with this config."""
    try:
        card = json.loads((folder / "card.json").read_text())
    except (OSError, ValueError):
        return None
    same = json.dumps(card.get("config"), sort_keys=True) == json.dumps(to_mapping(cfg), sort_keys=True)
    fresh = card.get("index_sha256") == digest and card.get("format_version") == FORMAT_VERSION
    return card if same and fresh and (folder / "weights.npz").is_file() else None


@dataclass
class LearnResult:
    cards: dict[str, list[dict[str, Any]]]  # per dataset, every model's card (learned now or before)
    learned: int  # models trained in this run
    kept: int  # models already up to date, kept
    problems: list[str]  # one line per dataset or individual that could not be learned


def learn(
    cfg: LearnConfig, *, seed: int, data_dir: Path, executor: ExecutorConfig = PROCESS, strict: bool = False
) -> LearnResult:
    """Train every individual of every configured dataset.

    An individual whose models are already written from this dataset's index with this configuration
    is kept (a killed run, started again, goes on where it stopped: every model folder is written
    atomically). A dataset or an individual that cannot be read (a missing, truncated or corrupt
    file) is reported and the others go on; with ``strict`` the first problem is raised.
    """
    result = LearnResult({}, 0, 0, [])

    def problem(what: str, exc: BaseException) -> None:
        if strict or not isinstance(exc, MindseyeError):
            raise exc
        result.problems.append(f"{what}: {exc}")  # printed once, by the caller

    for name in cfg.datasets:
        root = Path(data_dir) / name
        try:
            ds = Dataset(root)
            individuals = sorted({r["individual"] for r in ds.rows})
            digest = index_hash(root)
            target = Path(data_dir) / MODELS_DIR / name
            kept: list[dict[str, Any]] = []
            tasks = []
            for i, names in _model_names(ds, individuals).items():
                cards = [_up_to_date(target / n, digest, cfg) for n in names]
                if all(c is not None for c in cards):
                    kept += cards
                else:
                    tasks.append(Task(name, ds.scene, digest, root, i, target, seed, cfg))
        except MindseyeError as exc:
            problem(f"dataset {name}", exc)
            continue
        log.info(
            "learn %s: %d individuals on %d workers -> %s (%d up to date)",
            name,
            len(tasks),
            cfg.workers,
            target,
            len(individuals) - len(tasks),
        )
        on_error = None if strict else (lambda task, exc: problem(f"{task.dataset} individual {task.individual}", exc))
        learned = [c for cards in run_tasks(_run, tasks, cfg.workers, f"learn {name}", executor, on_error) for c in cards]
        result.learned += len(learned)
        result.kept += len(kept)
        result.cards[name] = sorted(learned + kept, key=lambda c: c["name"])
    return result
