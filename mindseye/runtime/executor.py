"""Where the stages' tasks run: a local process pool (the default) or a Ray cluster.

Every stage cuts its work into tasks, one per individual (an infant, a robot, one individual's
training, one test cell), and hands them to :func:`run_tasks` with a top-level function. Which
machinery runs them is configuration, :class:`ExecutorConfig`, not stage code:

* ``kind: process`` runs the tasks inline when ``workers`` is 1 or there is one task (tracebacks and
  debuggers stay in one process), else on a :class:`~concurrent.futures.ProcessPoolExecutor` of
  ``workers`` processes started with "spawn": each worker makes its own EGL/MuJoCo context, which must
  not be inherited through a fork.
* ``kind: ray`` submits every task at once as a Ray task asking for one CPU and lets Ray schedule
  them, so at most as many run as the cluster has CPUs. With ``address: ""`` a private local instance
  of ``workers`` CPUs is started (or the cluster named by ``RAY_ADDRESS`` joined, as ``ray job submit``
  sets it); ``"auto"`` joins the cluster started with ``ray start`` on this machine, and
  ``"ray://<head>:10001"`` a remote one through Ray Client. ``workers`` only sizes a local instance;
  on a cluster, the cluster's CPUs count. The instance is kept for the rest of the process (each
  stage calls :func:`run_tasks` once per scene or dataset), and Ray stops it at exit.

On a cluster every node needs the ``mindseye`` package installed (the functions are pickled by
reference, by module and name, and imported on the node) and the data on a shared path: the tasks
carry absolute paths (``data_dir`` is resolved against the config file) and read and write there.
A worker imports ``mindseye`` before any simulator module, so its ``MUJOCO_GL`` default (``egl``)
is in place before ``mujoco`` is first imported; a value set in the node's environment is kept.
Ray's workers are not connected to the driver's terminal (``log_to_driver=False``): what they log
stays in Ray's session logs (``/tmp/ray/session_latest/logs`` on each node); their errors come back
with the results.

Ray is an optional dependency (``pip install -e ".[ray]"``), imported only when ``kind`` is ray.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import threading
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any, Literal, TypeVar

from mindseye.errors import ConfigError
from mindseye.runtime.parent_death import die_with_parent
from mindseye.runtime.progress import EpisodeCounter, Tick, progress

__all__ = ["EXECUTORS", "PROCESS", "ExecutorConfig", "episode_counter", "run_tasks"]

T = TypeVar("T")
R = TypeVar("R")
log = logging.getLogger("mindseye")

EXECUTORS = ("process", "ray")
NOT_INSTALLED = 'ray is not installed (pip install -e ".[ray]")'

Outcome = tuple[int, Any, BaseException | None]  # (task index, result, error)


@dataclass(frozen=True)
class ExecutorConfig:
    """Which machinery runs a stage's tasks (the ``executor:`` section of a stage's config).

    ``kind`` is ``process`` (a local pool of spawned processes) or ``ray``; ``address`` is only for
    ray: ``""`` starts a local instance (or joins ``RAY_ADDRESS``), ``"auto"`` joins the cluster
    started on this machine, ``"ray://<head>:10001"`` a remote one.
    """

    kind: Literal["process", "ray"] = "process"
    address: str = ""

    def __post_init__(self) -> None:
        # Worded "field: problem" so that config loading reports the dotted key.
        if self.kind not in EXECUTORS:
            raise ValueError(f"kind: expected one of {', '.join(map(repr, EXECUTORS))}, got {self.kind!r}")
        if self.address and self.kind != "ray":
            raise ValueError(f"address: only used with kind 'ray', got {self.address!r} with kind {self.kind!r}")


PROCESS = ExecutorConfig()  # the default: a local process pool


def run_tasks(
    fn: Callable[[T], R],
    tasks: Sequence[T],
    workers: int,
    desc: str,
    executor: ExecutorConfig = PROCESS,
    on_error: Callable[[T, BaseException], None] | None = None,
) -> list[R]:
    """Run ``fn`` on every task and return the results in task order.

    Progress is shown (:func:`mindseye.runtime.progress.progress`) as tasks complete. A task that raises does
    not stop the others: every task runs to its end, then, in task order, each failure is handed to
    ``on_error(task, exc)`` and its result left out of the list, or, without ``on_error``, the first
    failure (in task order, so the same whatever the executor) is raised. An error raised in a Ray
    task arrives as the original exception (a :class:`~mindseye.errors.DatasetError` stays one, so
    its exit code survives) with Ray's report of the remote traceback as its ``__cause__``.

    Args:
        fn: an importable top-level function (or a :func:`functools.partial` of one): the process
            pool and Ray pickle it by reference.
        tasks: the tasks, each picklable.
        workers: processes of the pool, or CPUs of a local Ray instance.
        desc: the label of the progress bar or log lines.
        executor: where to run; the default is the process pool.
        on_error: called with each failed task and its exception instead of raising.

    Returns:
        The results of the tasks that succeeded, in task order.
    """
    tasks = list(tasks)
    if not tasks:
        return []
    if executor.kind == "ray":
        outcomes = _on_ray(fn, tasks, workers, executor)
    elif workers == 1 or len(tasks) == 1:
        outcomes = _inline(fn, tasks)
    else:
        outcomes = _on_pool(fn, tasks, workers)
    results: list[Any] = [None] * len(tasks)
    errors: dict[int, BaseException] = {}
    for i, result, error in progress(outcomes, len(tasks), desc):
        if error is None:
            results[i] = result
        else:
            errors[i] = error
    if on_error is not None:
        for i in sorted(errors):
            on_error(tasks[i], errors[i])
    elif errors:
        first = min(errors)
        if len(errors) > 1:
            log.error("%s: %d of %d tasks failed; raising the error of task %d", desc, len(errors), len(tasks), first)
        raise errors[first]
    return [r for i, r in enumerate(results) if i not in errors]


def episode_counter(desc: str, workers: int, executor: ExecutorConfig = PROCESS, every: int = 200) -> EpisodeCounter:
    """An :class:`~mindseye.runtime.progress.EpisodeCounter` whose ``tick`` works where ``executor`` runs.

    The process counter's tick is a proxy of a multiprocessing manager's queue: it authenticates with
    the key that spawned workers inherit, and reaches the manager over a local socket, so it cannot be
    unpickled in a Ray worker. On Ray the ticks go to a Ray queue actor instead. Enter it before
    :func:`run_tasks` with the same ``workers`` and ``executor``.
    """
    if executor.kind == "ray":
        return _RayEpisodeCounter(desc, every, workers, executor)
    return EpisodeCounter(desc, every)


def _inline(fn: Callable[[T], R], tasks: list[T]) -> Iterator[Outcome]:
    for i, task in enumerate(tasks):
        try:
            yield i, fn(task), None
        except Exception as exc:  # not KeyboardInterrupt: Ctrl-C stops at once
            yield i, None, exc


def _on_pool(fn: Callable[[T], R], tasks: list[T], workers: int) -> Iterator[Outcome]:
    # spawn, not fork: each worker makes its own EGL context, which must not be inherited. The workers
    # die with this process, so a killed stage leaves none writing into its folder.
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(workers, len(tasks)), mp_context=ctx, initializer=die_with_parent) as pool:
        futures: dict[Future, int] = {pool.submit(fn, task): i for i, task in enumerate(tasks)}
        try:
            for f in as_completed(futures):
                error = f.exception()
                yield futures[f], None if error is not None else f.result(), error
        except BaseException:  # Ctrl-C or the caller gave up: do not start the tasks still queued
            pool.shutdown(wait=False, cancel_futures=True)
            raise


def _import_ray() -> Any:
    try:
        import ray
    except ImportError as exc:
        if exc.name == "ray":
            raise ConfigError("executor", NOT_INSTALLED) from None
        raise ConfigError("executor", f"ray cannot be imported: {exc}") from exc
    return ray


def _connect(executor: ExecutorConfig, workers: int) -> Any:
    """Import Ray and connect to (or start) the instance ``executor`` names, unless already connected."""
    ray = _import_ray()
    if ray.is_initialized():
        return ray
    options: dict[str, Any] = {"ignore_reinit_error": True, "log_to_driver": False, "include_dashboard": False}
    try:
        if executor.address:
            ray.init(address=executor.address, **options)
        elif os.environ.get("RAY_ADDRESS"):
            ray.init(**options)  # inside `ray job submit`, or a user's choice: join that cluster
        else:
            # "local": a new instance, never one found on this machine, so that num_cpus holds.
            ray.init(address="local", num_cpus=workers, **options)
    except (ConnectionError, ValueError) as exc:  # no cluster there, a malformed address, ray[client] missing
        where = executor.address or os.environ.get("RAY_ADDRESS") or "a local instance"
        raise ConfigError("executor.address", f"cannot connect to Ray at {where}: {exc}") from exc
    return ray


def _call(fn: Callable[[T], R], task: T) -> R:
    """The Ray task: ``fn`` travels as an argument, so a :func:`functools.partial` works too."""
    return fn(task)


def _on_ray(fn: Callable[[T], R], tasks: list[T], workers: int, executor: ExecutorConfig) -> Iterator[Outcome]:
    ray = _connect(executor, workers)
    # max_retries=0: a crashed worker (a segfault, the OOM killer) fails its task once, as in the
    # process pool, instead of re-running a deterministic crash three times.
    remote = ray.remote(_call).options(num_cpus=1, max_retries=0)
    fn_ref = ray.put(fn)
    index = {remote.remote(fn_ref, task): i for i, task in enumerate(tasks)}
    pending = list(index)
    try:
        while pending:
            (ref,), pending = ray.wait(pending, num_returns=1)
            try:
                yield index[ref], ray.get(ref), None
            except ray.exceptions.RayTaskError as exc:
                yield index[ref], None, _cause(exc)
            except ray.exceptions.RayError as exc:  # a crashed worker or a lost node: no exception of ours
                yield index[ref], None, exc
    except BaseException:
        for ref in pending:
            ray.cancel(ref, force=True)
        raise


def _cause(exc: BaseException) -> BaseException:
    """The exception the task raised, with Ray's error (and the remote traceback) as its cause."""
    cause = getattr(exc, "cause", None)
    if not isinstance(cause, BaseException):
        return exc
    if cause.__cause__ is None:
        cause.__cause__ = exc
    return cause


class _RayEpisodeCounter(EpisodeCounter):
    """The episode counter over a Ray queue actor, whose handle any Ray worker can call."""

    def __init__(self, desc: str, every: int, workers: int, executor: ExecutorConfig) -> None:
        super().__init__(desc, every)
        self._workers, self._executor = workers, executor

    def __enter__(self) -> _RayEpisodeCounter:
        _connect(self._executor, self._workers)
        from ray.util.queue import Queue

        self._queue = Queue()  # an actor of no CPU, so it takes no task's place
        self.tick = Tick(self._queue)
        self._thread = threading.Thread(target=self._show, args=(self._queue,), daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._queue.put(None)
        self._thread.join(timeout=5)
        self._queue.shutdown()
