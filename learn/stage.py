"""The learn stage: every individual's connections from every dataset of ``learn.datasets``.

One task per explored iCub individual, Fetch robot or generic source (:mod:`mindseye.learn.individuals`),
run in worker processes; an individual whose models are up to date is kept
(:mod:`mindseye.learn.models`). Reads datasets only; imports no simulator.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

from mindseye.config.pipeline import LoadedConfig
from mindseye.dataset.reader import Dataset
from mindseye.errors import MindseyeError
from mindseye.learn.individuals import Task, run_task
from mindseye.learn.models import index_hash, model_names, up_to_date
from mindseye.runtime.executor import run_tasks

__all__ = ["LearnResult", "learn"]

log = logging.getLogger("mindseye")


@dataclass
class LearnResult:
    cards: dict[str, list[dict[str, Any]]]  # per dataset, every model's card (learned now or before)
    learned: int  # models trained in this run
    kept: int  # models already up to date, kept
    problems: list[str]  # one line per dataset or individual that could not be learned


def learn(loaded: LoadedConfig, *, strict: bool = False) -> LearnResult:
    """Train every individual of every configured dataset of ``loaded``
    (:func:`~mindseye.config.pipeline.load_pipeline`), under its ``data_dir``.

    An individual whose models are already written from this dataset's index with this configuration
    is kept (a killed run, started again, goes on where it stopped: every model folder is written
    atomically). A dataset or an individual that cannot be read (a missing, truncated or corrupt
    file) is reported and the others go on; with ``strict`` the first problem is raised.
    """
    cfg, seed, data_dir, executor = loaded.config.learn, loaded.config.seed, loaded.data_dir, loaded.config.executor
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
            target = Path(data_dir) / cfg.models / name
            kept: list[dict[str, Any]] = []
            tasks = []
            for i, names in model_names(ds, individuals).items():
                cards = [up_to_date(target / n, digest, cfg) for n in names]
                if all(c is not None for c in cards):
                    kept += cast("list[dict[str, Any]]", cards)  # none of them None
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
        learned = [c for cards in run_tasks(run_task, tasks, cfg.workers, f"learn {name}", executor, on_error) for c in cards]
        result.learned += len(learned)
        result.kept += len(kept)
        result.cards[name] = sorted(learned + kept, key=lambda c: c["name"])
    return result
