"""The executor: results in task order, inline / process pool / Ray alike, failures that do not stop
the other tasks and arrive as the exception the task raised."""

from __future__ import annotations

import logging
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mindseye.config.params import from_mapping
from mindseye.errors import ConfigError, DatasetError, SimulationError
from mindseye.runtime.executor import PROCESS, ExecutorConfig, episode_counter, run_tasks
from mindseye.runtime.progress import EpisodeCounter

RAY = ExecutorConfig(kind="ray")
REPO = Path(__file__).resolve().parents[2]  # not from support: workers import this module without tests/ on their path


# The tasks: top-level functions, which the process pool and Ray pickle by reference.
def _draw(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    a = rng.standard_normal((32, 32))  # shape (32, 32)
    return a @ a.T + np.cumsum(rng.random(100))[-1]


def _pid(_: int) -> int:
    return os.getpid()


def _slow_square(x: int) -> int:
    time.sleep(0.3 if x == 0 else 0.0)  # the first task finishes last
    return x * x


def _touch(task: tuple[Path, int]) -> int:
    """Mark the task done in its folder; tasks 1 and 3 fail after marking, task 1 the slowest."""
    folder, x = task
    time.sleep(0.3 if x == 1 else 0.0)
    (folder / f"{x}.done").touch()
    if x == 1:
        raise DatasetError(f"task {x}: truncated shard")
    if x == 3:
        raise SimulationError(f"task {x}: NaN in qpos")
    return x


def _gl_backend(_: int) -> str | None:
    import mujoco  # noqa: F401  (after mindseye, which this module imported)

    return os.environ.get("MUJOCO_GL")


def _ticks(task: tuple[object, int]) -> int:
    tick, n = task
    for _ in range(n):
        tick()
    return n


@pytest.fixture(scope="module", autouse=True)
def importable():
    """Spawned workers get this process's sys.path and Ray workers the environment's PYTHONPATH; with
    the repository root on both, they can import this module (``tests.core.test_executor``)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(sys, "path", [*sys.path, str(REPO)])
        mp.setenv("PYTHONPATH", os.pathsep.join(filter(None, [os.environ.get("PYTHONPATH"), str(REPO)])))
        yield


def test_config_defaults_to_the_process_pool():
    assert PROCESS == ExecutorConfig() == ExecutorConfig(kind="process", address="")
    assert from_mapping(ExecutorConfig, {"kind": "ray", "address": "auto"}) == ExecutorConfig("ray", "auto")


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"kind": "dask"}, "executor.kind: expected one of 'process', 'ray', got 'dask'"),
        ({"address": "auto"}, "executor.address: only used with kind 'ray', got 'auto' with kind 'process'"),
    ],
)
def test_config_rejects(data, message):
    with pytest.raises(ConfigError) as err:
        from_mapping(ExecutorConfig, data, prefix="executor")
    assert str(err.value) == message


def test_no_tasks_no_work():
    assert run_tasks(_pid, [], 4, "none", RAY) == []  # Ray is not even imported


@pytest.mark.parametrize("workers", [1, 4])
def test_inline_with_one_worker_or_one_task(workers):
    tasks = [0, 1, 2] if workers == 1 else [0]
    assert run_tasks(_pid, tasks, workers, "inline") == [os.getpid()] * len(tasks)


def test_pool_returns_results_in_task_order():
    assert run_tasks(_slow_square, [0, 1, 2, 3], 2, "pool") == [0, 1, 4, 9]
    assert os.getpid() not in run_tasks(_pid, [0, 1], 2, "pool")


@pytest.mark.parametrize("workers", [1, 2])
def test_a_failure_does_not_stop_the_others_and_the_first_is_raised(tmp_path, workers):
    with pytest.raises(DatasetError) as err:
        run_tasks(_touch, [(tmp_path, x) for x in range(5)], workers, "fail")
    assert str(err.value) == "task 1: truncated shard"  # task 1, though task 3 failed first
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"{x}.done" for x in range(5)]


@pytest.mark.parametrize("workers", [1, 2])
def test_on_error_gets_each_failure_and_the_results_leave_it_out(tmp_path, workers):
    failed = []
    results = run_tasks(_touch, [(tmp_path, x) for x in range(5)], workers, "fail", on_error=lambda t, e: failed.append((t, e)))
    assert results == [0, 2, 4]
    assert [(t[1], type(e), str(e)) for t, e in failed] == [
        (1, DatasetError, "task 1: truncated shard"),
        (3, SimulationError, "task 3: NaN in qpos"),
    ]


def test_missing_ray_is_a_config_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ModuleNotFoundError
    with pytest.raises(ConfigError) as err:
        run_tasks(_pid, [0, 1], 2, "ray", RAY)
    assert str(err.value) == 'executor: ray is not installed (pip install -e ".[ray]")'
    assert err.value.exit_code == 2


def test_process_episode_counter_is_the_manager_one():
    assert type(episode_counter("episodes", 2)) is EpisodeCounter


@pytest.fixture(scope="module")
def ray_local(importable):
    """A clean slate for a local Ray instance, which run_tasks starts; MUJOCO_GL is unset for it so
    that its workers have only their own import of mindseye to set it."""
    ray = pytest.importorskip("ray", reason='ray is not installed (pip install -e ".[ray]")')
    if ray.is_initialized():
        ray.shutdown()
    with pytest.MonkeyPatch.context() as mp:
        mp.delenv("MUJOCO_GL", raising=False)
        mp.delenv("RAY_ADDRESS", raising=False)
        yield ray
    ray.shutdown()


@pytest.mark.slow  # starting a local Ray instance takes seconds
def test_ray_gives_the_pool_results(ray_local):
    seeds = [3, 1, 4, 1, 5]
    on_ray = run_tasks(_draw, seeds, 2, "ray", RAY)
    assert ray_local.cluster_resources()["CPU"] == 2  # a local instance of `workers` CPUs
    for a, b, c in zip(on_ray, run_tasks(_draw, seeds, 2, "pool"), run_tasks(_draw, seeds, 1, "inline")):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(a, c)
    assert os.getpid() not in run_tasks(_pid, [0, 1], 2, "ray", RAY)


@pytest.mark.slow
def test_ray_failures_arrive_as_the_raised_exception(ray_local, tmp_path):
    tasks = [(tmp_path, x) for x in range(5)]
    with pytest.raises(DatasetError) as err:
        run_tasks(_touch, tasks, 2, "ray", RAY)
    assert type(err.value) is DatasetError and err.value.exit_code == 1
    assert str(err.value) == "task 1: truncated shard"
    assert isinstance(err.value.__cause__, ray_local.exceptions.RayTaskError)  # with the remote traceback
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"{x}.done" for x in range(5)]
    failed = []
    assert run_tasks(_touch, tasks, 2, "ray", RAY, on_error=lambda t, e: failed.append((t[1], type(e)))) == [0, 2, 4]
    assert failed == [(1, DatasetError), (3, SimulationError)]


@pytest.mark.slow
def test_ray_workers_import_mindseye_before_mujoco(ray_local):
    assert "MUJOCO_GL" not in os.environ
    assert run_tasks(_gl_backend, [0, 1], 2, "ray", RAY) == ["egl", "egl"]


@pytest.mark.slow
def test_ray_episode_counter_counts_ticks_from_ray_workers(ray_local, caplog):
    caplog.set_level(logging.INFO, logger="mindseye")
    with episode_counter("ray episodes", 2, RAY, every=1) as counter:
        assert run_tasks(_ticks, [(counter.tick, 2), (counter.tick, 3)], 2, "ray", RAY) == [2, 3]
    assert "ray episodes: 5 episodes" in caplog.messages


def test_ray_is_imported_only_when_asked_for():
    code = "import sys, mindseye.runtime.executor; sys.exit('ray' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


@pytest.mark.slow
def test_no_cluster_at_the_address_is_a_config_error(ray_local):
    ray_local.shutdown()  # run_tasks connects only when not connected
    with pytest.raises(ConfigError) as err:
        run_tasks(_pid, [0, 1], 2, "ray", ExecutorConfig("ray", "auto"))
    assert str(err.value).startswith("executor.address: cannot connect to Ray at auto: Could not find any running Ray instance")
