"""The evaluate stage: both experiments in the simulator with the learn stage's models, then the
results table, the plots, the report and one Rerun recording, under ``data/results/<run>/``.

One task per explored iCub individual (it evaluates every infant derived from it) or per Fetch
robot, in worker processes, each with its own scene. The main process gathers the rows (one per
test), the training costs and the traced tests, and writes everything into a temporary folder that
is renamed when complete, so a results folder is never half written.
"""

from __future__ import annotations

import functools
import json
import logging
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import yaml

from mindseye.config.pipeline import LoadedConfig, PipelineConfig
from mindseye.dataset.reader import Dataset
from mindseye.dataset.tables import atomic_write
from mindseye.errors import ConfigError, MindseyeError
from mindseye.evaluate.fetch_tests import run_fetch
from mindseye.evaluate.icub_tests import run_icub
from mindseye.evaluate.mind import EvalTask, Trace
from mindseye.evaluate.report import write_outputs
from mindseye.learn.models import load_model, model_imagery
from mindseye.learn.transitions import fetch_transitions, icub_transitions
from mindseye.perception.camera import CameraModel
from mindseye.runtime.executor import run_tasks
from mindseye.vocab import ACTIONS

__all__ = ["RESULTS_DIR", "Evaluation", "evaluate"]

log = logging.getLogger("mindseye")

RESULTS_DIR = "results"
# scene -> the experiment its datasets are evaluated by: a worker function of one task (an explored
# individual, a robot, a source) returning its rows, costs, camera, traces, replays and curves
EXPERIMENTS: dict[str, Callable[[EvalTask], dict[str, Any]]] = {"icub_tool": run_icub, "fetch_sort": run_fetch}


def register_experiment(scene: str) -> Callable[[Callable[[EvalTask], dict[str, Any]]], Callable[[EvalTask], dict[str, Any]]]:
    """Register the experiment that evaluates ``scene``'s datasets (a decorator of its worker
    function, ``run(task: EvalTask) -> dict``; docs/operations.md, "A new experiment")."""

    def add(run: Callable[[EvalTask], dict[str, Any]]) -> Callable[[EvalTask], dict[str, Any]]:
        if scene in EXPERIMENTS:
            raise ValueError(f"scene {scene!r} has an experiment already")
        EXPERIMENTS[scene] = run
        return run

    return add


@dataclass(frozen=True)
class Evaluation:
    folder: Path  # data_dir/results/<run>
    report: Path
    recording: Path
    lines: list[str]  # the headline figures, as printed
    problems: list[str]  # the datasets or individuals that could not be evaluated (the outputs leave them out)


def _recorded(ds: Dataset, per_group: int) -> dict[int, frozenset[int]]:
    """Per task (explored individual / robot): the infants (robots) whose tests are traced, the first
    ``per_group`` of each n_events group (the first ``per_group`` robots)."""
    if ds.scene == "icub_tool":
        groups: dict[int, list[dict[str, Any]]] = {}
        for r in sorted(ds.table("infants"), key=lambda r: r["infant"]):
            groups.setdefault(r["n_events"], []).append(r)
        chosen = [r for g in groups.values() for r in g[:per_group]]
        out: dict[int, set[int]] = {}
        for r in chosen:
            out.setdefault(r["individual"], set()).add(r["infant"])
        return {k: frozenset(v) for k, v in out.items()}
    robots = sorted({r["individual"] for r in ds.rows})
    return {k: frozenset([k]) for k in robots[:per_group]}


def _tasks(cfg: PipelineConfig, data_dir: Path, name: str) -> list[EvalTask]:
    root = data_dir / name
    ds = Dataset(root)
    if ds.scene not in EXPERIMENTS:
        raise ConfigError("evaluate.datasets", f"{name} is a {ds.scene!r} dataset; evaluate runs {', '.join(EXPERIMENTS)}")
    # an explored infant is a task if it gave infants to evaluate; a robot, if it has episodes
    owners = ds.table("infants") if ds.scene == "icub_tool" else ds.rows
    individuals = sorted({r["individual"] for r in owners})
    recorded = _recorded(ds, cfg.evaluate.record_individuals)
    e = cfg.evaluate
    strategies = e.strategies if ds.scene == "icub_tool" else ("planning",)
    models = data_dir / cfg.learn.models / name
    replay_robots = set(individuals[: e.replay_robots])
    replays = {i: e.replays if ds.scene == "icub_tool" or i in replay_robots else 0 for i in individuals}
    if ds.scene == "icub_tool":  # the learning curve on the largest n_events group, every one of its infants
        curve_n_events = max((r["n_events"] for r in owners), default=0) if e.curves else 0
        curve = {i: e.curves for i in individuals}
    else:
        curve_n_events, curve = 0, {i: e.curves and k < e.curve_robots for k, i in enumerate(individuals)}
    return [
        EvalTask(
            name,
            ds.scene,
            root,
            models,
            i,
            cfg.seed,
            cfg.learn,
            strategies,
            e.motor_noise,
            recorded.get(i, frozenset()),
            replays[i],
            curve[i],
            curve_n_events,
            e.reactive_converged,
            e.reactive_converged_infants == "all",
            e.replay_tasks,
        )
        for i in individuals
    ]


def _imagery_metrics(models: Path) -> list[dict[str, Any]]:
    """The imagery scores of the learn stage's model cards under ``models`` (none if it has none),
    each with the card's greedy successes in imagination under ``greedy``."""
    out = []
    for card in sorted(models.glob("*/card.json")) if models.is_dir() else ():
        try:
            everything = json.loads(card.read_text())["metrics"]
            metrics = everything["imagery"]
        except (OSError, ValueError, KeyError, TypeError):
            continue  # a damaged card is reported by the task that loads its model
        if isinstance(metrics, dict) and {"all", "moved", "kind", "repeat_agreement"} <= set(metrics):
            # (a card of an older mindseye is refused by the task that loads it)
            out.append(metrics | {"greedy": everything.get("greedy_in_imagination", {})})
    return out


def _imagery_examples(data_dir: Path, cfg: PipelineConfig, name: str, n: int = 4) -> list[tuple[str, Any, Any, Any]]:
    """Up to ``n`` held-out transitions of the first explored individual's (robot's) largest model
    of dataset ``name``, as (label, map before, imagined map after, real map after), those in which
    the object moved first; none where there is no model to read (the tasks report why)."""
    models = data_dir / cfg.learn.models / name
    try:
        ds = Dataset(data_dir / name)
        cards = [json.loads(p.read_text()) for p in sorted(models.glob("*/card.json"))]
        cards = [c for c in cards if c.get("individual") == min(c.get("individual", 0) for c in cards)]
        if not cards or ds.scene not in EXPERIMENTS:
            return []
        card = max(cards, key=lambda c: (len(c.get("neurons", ())), c["name"]))
        card, arrays = load_model(models / card["name"], ds)
        imagery = model_imagery(arrays, card, cfg.learn)
        w, h = cfg.learn.map_width, cfg.learn.map_height
        if ds.scene == "icub_tool":
            tr = icub_transitions(ds, card["individual"], w, h)
            tr = tr.select(tr.held_out & np.isin(tr.action, card["neurons"]))
            labels = {int(s["neuron"]): s["event"] for s in ds.table("skills") if s["individual"] == card["individual"]}
        else:
            tr = fetch_transitions(ds, card["individual"], w, h)
            tr = tr.select(tr.held_out)
            labels = dict(enumerate(ACTIONS))
    except (MindseyeError, OSError, ValueError, KeyError):
        return []
    order = [*np.flatnonzero(tr.moved), *np.flatnonzero(~tr.moved)]
    picks = [order[i] for i in np.linspace(0, len(order) - 1, min(n, len(order))).astype(int)] if order else []
    lay = tr.layout
    return [
        (
            f"{card['name']}, {labels.get(int(tr.action[i]), tr.action[i])}" + (" (moved)" if tr.moved[i] else ""),
            lay.map(tr.before[i]),
            lay.map(imagery.imagine(tr.before[i], int(tr.action[i]))),
            lay.map(tr.after[i]),
        )
        for i in picks
    ]


def _run(task: EvalTask) -> dict[str, Any]:
    return EXPERIMENTS[task.scene](task)


# --- one task's outcome on disk: a killed evaluation, started again, keeps the tasks it finished ---
_TRACE_ARRAYS = ("image", "pc_map", "imagined", "real_next", "pmc", "q_values")


def _task_stem(task: EvalTask) -> str:
    return f"{task.dataset}-{task.individual:03d}"


def _save_task(folder: Path, task: EvalTask, result: dict[str, Any]) -> None:
    """Rows, costs, camera and traces as JSON plus one ``.npz`` of the traces' arrays, written
    atomically (the JSON last: it marks the task done)."""
    arrays: dict[str, np.ndarray] = {}
    traces = []
    for i, t in enumerate(result["traces"]):
        arrays[f"{i}/q"] = t.q
        steps = []
        for j, st in enumerate(t.steps):
            for k in _TRACE_ARRAYS:
                if st.get(k) is not None:  # (a test without a camera frame, Q values not known)
                    arrays[f"{i}/{j}/{k}"] = np.asarray(st[k])
            steps.append({k: v for k, v in st.items() if k not in _TRACE_ARRAYS})
        traces.append(
            {
                "experiment": t.experiment,
                "individual": t.individual,
                "test": t.test,
                "labels": t.labels,
                "steps": steps,
                "group": t.group,
                "title": t.title,
            }  # fmt: skip
        )
    cam = result["camera"]
    meta = {
        "rows": result["rows"],
        "costs": result["costs"],
        "replays": result.get("replays", []),
        "curves": result.get("curves", []),
        "traces": traces,
        "camera": None
        if cam is None  # an experiment without a camera (one that runs in imagination only)
        else {
            "width": cam.width,
            "height": cam.height,
            "fovy": cam.fovy,
            "position": list(cam.position),
            "rotation": cam.rotation.tolist(),
        },
    }
    stem = folder / _task_stem(task)

    def savez(path: Path) -> None:
        with open(path, "wb") as f:  # a file, not a name: np.savez would append ".npz" to the temporary name
            np.savez(f, **arrays)  # type: ignore[arg-type]  # numpy's stubs match **arrays against allow_pickle: bool

    atomic_write(stem.with_suffix(".npz"), savez)
    atomic_write(stem.with_suffix(".json"), lambda p: p.write_text(json.dumps(meta, default=float)))


def _load_task(folder: Path, task: EvalTask) -> dict[str, Any] | None:
    stem = folder / _task_stem(task)
    try:
        meta = json.loads(stem.with_suffix(".json").read_text())
        with np.load(stem.with_suffix(".npz"), allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, KeyError):
        return None
    traces = []
    for i, t in enumerate(meta["traces"]):
        steps = [{**st, **{k: arrays.get(f"{i}/{j}/{k}") for k in _TRACE_ARRAYS}} for j, st in enumerate(t["steps"])]
        traces.append(
            Trace(
                t["experiment"],
                t["individual"],
                t["test"],
                t["labels"],
                arrays[f"{i}/q"],
                steps,
                t.get("group", ""),
                t.get("title", ""),
            )  # fmt: skip
        )
    c = meta["camera"]
    camera = (
        None if c is None else CameraModel(c["width"], c["height"], c["fovy"], np.array(c["position"]), np.array(c["rotation"]))
    )
    out = {"rows": meta["rows"], "costs": meta["costs"], "replays": meta["replays"], "curves": meta["curves"]}
    return out | {"traces": traces, "camera": camera}


def _run_saving(folder: Path, task: EvalTask) -> dict[str, Any]:
    result = _run(task)
    _save_task(folder, task, result)
    return result


def _table(rows: list[dict[str, Any]]) -> pa.Table:
    """Rows of both experiments as one table: every column, null where a row has none."""
    keys: dict[str, None] = {}
    for r in rows:
        keys.update(dict.fromkeys(r))
    return pa.Table.from_pylist([{k: r.get(k) for k in keys} for r in rows])


def _same_run(old: str, new: str) -> bool:
    """Whether a partial run's configuration gives the same results as this one (the workers and the
    executor aside)."""
    try:
        a, b = (yaml.safe_load(t) or {} for t in (old, new))
    except yaml.YAMLError:
        return False
    for tree in (a, b):
        tree.pop("executor", None)
        tree.get("evaluate", {}).pop("workers", None)
        tree.get("learn", {}).pop("workers", None)
        tree.get("collect", {}).pop("workers", None)
    return a == b


def evaluate(loaded: LoadedConfig, *, strict: bool = False) -> Evaluation:
    """Run the configured experiments of ``loaded`` (:func:`~mindseye.config.pipeline.load_pipeline`)
    and write ``data_dir/results/<run>/`` (``evaluate.run``, else the profile's name, else "default").

    Each finished task's outcome is kept in ``results/<run>.partial/tasks/``; started again with the
    same configuration, the evaluation reuses them and runs only the rest. A dataset or individual
    that cannot be evaluated (an unreadable file, a missing or foreign model) is reported in
    :attr:`Evaluation.problems` and the others go on; with ``strict`` the first problem is raised.
    """
    cfg, data_dir, resolved_config = loaded.config, loaded.data_dir, loaded.to_yaml()
    run = cfg.evaluate.run or loaded.profile or "default"
    folder = data_dir / RESULTS_DIR / run
    partial = folder.with_name(folder.name + ".partial")
    saved = partial / "tasks"
    config = partial / "config.yaml"
    if partial.exists() and not (config.is_file() and _same_run(config.read_text(), resolved_config)):
        shutil.rmtree(partial)
    saved.mkdir(parents=True, exist_ok=True)
    config.write_text(resolved_config)
    problems: list[str] = []

    def problem(what: str, exc: BaseException) -> None:
        if strict or not isinstance(exc, MindseyeError):
            raise exc
        problems.append(f"{what}: {exc}")  # printed once, by the caller

    rows: list[dict[str, Any]] = []
    costs: list[dict[str, Any]] = []
    replays: list[dict[str, Any]] = []
    curves: list[dict[str, Any]] = []
    traces: list[Trace] = []
    cameras: dict[str, Any] = {}
    # Every dataset's tasks share one pool, in the configured order: a worker that the last tasks of
    # one dataset leave idle starts on the next dataset's instead of waiting for them.
    plan: list[tuple[list[EvalTask], list[dict[str, Any] | None]]] = []
    for name in cfg.evaluate.datasets:
        try:
            tasks = _tasks(cfg, data_dir, name)
        except MindseyeError as exc:
            problem(f"dataset {name}", exc)
            continue
        saved_before = [_load_task(saved, t) for t in tasks]  # a task saved before (None: not, or unreadable)
        n_todo = sum(r is None for r in saved_before)
        log.info("evaluate %s: %d tasks on %d workers (%d done before)", name, n_todo, cfg.evaluate.workers, len(tasks) - n_todo)
        plan.append((tasks, saved_before))
    todo = [t for tasks, saved_before in plan for t, r in zip(tasks, saved_before) if r is None]
    failed: set[str] = set()

    def on_error(task: EvalTask, exc: BaseException) -> None:
        failed.add(_task_stem(task))
        problem(f"{task.dataset} individual {task.individual}", exc)

    names = ", ".join(dict.fromkeys(t.dataset for t in todo))
    job = functools.partial(_run_saving, saved)
    ran = iter(run_tasks(job, todo, cfg.evaluate.workers, f"evaluate {names}", cfg.executor, None if strict else on_error))
    for tasks, saved_before in plan:  # each dataset's results: those saved before, then those run now, in task order
        results = [r for r in saved_before if r is not None]
        results += [next(ran) for t, r in zip(tasks, saved_before) if r is None and _task_stem(t) not in failed]
        for result in results:
            rows += result["rows"]
            costs += result["costs"]
            replays += result.get("replays", [])
            curves += result.get("curves", [])
            traces += result["traces"]
            cameras[tasks[0].scene] = result["camera"]
    if not rows:  # nothing was evaluated: no report, no recording, no partial folder
        shutil.rmtree(partial, ignore_errors=True)
        return Evaluation(partial, partial / "report.md", partial / "recording.rrd", [], problems or ["nothing to evaluate"])
    key = ("experiment", "individual", "infant", "robot", "cycles", "strategy", "situation", "task")
    rows.sort(key=lambda r: tuple(str(r.get(k, "")).zfill(8) for k in key))
    traces.sort(key=lambda t: (t.experiment, t.individual, t.test))
    pq.write_table(_table(rows), partial / "results.parquet")
    pq.write_table(_table(costs), partial / "costs.parquet")
    if replays:
        pq.write_table(_table(replays), partial / "replays.parquet")
    if curves:
        curves.sort(key=lambda r: tuple(str(r.get(k, "")).zfill(8) for k in (*key, "variant", "converged")))
        pq.write_table(_table(curves), partial / "curves.parquet")
    imagery = {name: _imagery_metrics(data_dir / cfg.learn.models / name) for name in cfg.evaluate.datasets}
    examples = {name: _imagery_examples(data_dir, cfg, name) for name in cfg.evaluate.datasets}
    lines = write_outputs(
        partial,
        run,
        cfg,
        rows,
        costs,
        traces,
        cameras,
        resolved_config,
        replays,
        curves,
        {k: v for k, v in imagery.items() if v},
        {k: v for k, v in examples.items() if v},
    )
    for path in partial.rglob("*"):
        if path.is_file():
            with open(path, "rb") as f:
                os.fsync(f.fileno())
    if problems:  # the outputs of what was done are written; the partial folder stays for a rerun
        return Evaluation(partial, partial / "report.md", partial / "recording.rrd", lines, problems)
    shutil.rmtree(saved)
    if folder.exists():
        shutil.rmtree(folder)
    partial.rename(folder)
    return Evaluation(folder, folder / "report.md", folder / "recording.rrd", lines, problems)
