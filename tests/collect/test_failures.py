"""Failures the index must survive: a task failing inside a worker process, a stray temporary
shard, and one failing action among its siblings in a Fetch sequence tree."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest
from support import REPO, run_collect

from mindseye.dataset.reader import Dataset
from mindseye.errors import SimulationError

pytestmark = pytest.mark.slow

# Loaded at start-up by every process of the run (the CLI's and its spawned workers'): infant 1
# fails with a divergence outside a rollout after its 12th rollout, when shards have been closed.
SITECUSTOMIZE = textwrap.dedent(
    """
    import os
    if os.environ.get("MINDSEYE_TEST_FAIL_INFANT"):
        from mindseye.collect.exploration import icub_tool as _m
        from mindseye.errors import SimulationError
        _real, _count = _m.rollout, [0]

        def _rollout(ctx, *args, **kwargs):
            if ctx.infant.index == int(os.environ["MINDSEYE_TEST_FAIL_INFANT"]):
                _count[0] += 1
                if _count[0] > 12:
                    raise SimulationError("injected: the scene diverged")
            return _real(ctx, *args, **kwargs)

        _m.rollout = _rollout
    """
)

SETS = [
    "collect.scenes=[icub_tool]",
    "collect.workers=2",
    "collect.icub_tool.image_width=80",
    "collect.icub_tool.image_height=60",
    "collect.infants.explored=2",
    "collect.infants.n_events=[2]",
    "collect.exploration.babbling_rollouts=30",
    "collect.exploration.experience_repeats=1",
    "collect.pibb.max_updates=1",
    "collect.shard_episodes=5",
]


def _collect(root, env=None):
    cmd = [sys.executable, "-m", "mindseye", "collect", "--config", str(REPO / "pipeline.yaml"), "--set", f"data_dir={root}"]
    for s in SETS:
        cmd += ["--set", s]
    return subprocess.run(cmd, capture_output=True, text=True, env=env)


def test_a_task_failing_in_a_worker_leaves_an_index_that_matches_the_files(tmp_path):
    hook = tmp_path / "hook"
    hook.mkdir()
    (hook / "sitecustomize.py").write_text(SITECUSTOMIZE)
    env = {**os.environ, "PYTHONPATH": str(hook), "MINDSEYE_TEST_FAIL_INFANT": "1"}
    out = _collect(tmp_path / "data", env)
    assert out.returncode == 4 and "injected: the scene diverged" in out.stderr
    partial = tmp_path / "data" / "icub_tool.partial"
    ds = Dataset(partial)
    assert sorted({r["file"] for r in ds.rows}) == sorted(p.name for p in partial.glob("*.mcap"))
    assert sum(r["individual"] == 1 for r in ds.rows) == 12  # every episode it finished is indexed
    assert [p.name for p in partial.glob("*.done.json")] == ["infant-000.done.json"]
    # a stray temporary shard (a writer killed mid-file) stays out of the index, also after the resume
    (partial / "infant-007-0000.mcap.tmp").write_bytes(b"\x89MCAP0\r\n")
    assert _collect(tmp_path / "data").returncode == 0
    final = Dataset(tmp_path / "data" / "icub_tool")
    assert sorted({r["file"] for r in final.rows}) == sorted(p.name for p in final.root.glob("*.mcap"))
    assert {r["individual"] for r in final.rows} == {0, 1}


FETCH = [
    "collect.scenes=[fetch_sort]",
    "collect.workers=1",
    "collect.fetch_sort.scene.image_width=80",
    "collect.fetch_sort.scene.image_height=60",
    "collect.fetch_sort.exhaustive_depth=2",
    "collect.fetch_sort.random_sequences=0",
    "collect.fetch_sort.test_positions=0",
]


def test_one_failing_sibling_at_depth_2_leaves_its_siblings_as_they_were(tmp_path, monkeypatch):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    (reference,) = run_collect(tmp_path / "a", *FETCH)
    from mindseye.collect.exploration import fetch_sort as explore

    real, calls = explore.execute_action, [0]

    def fails_once(scene, action, *args, **kwargs):
        calls[0] += 1
        if calls[0] == 11:  # depth 2: the third action after the first action from Init
            raise SimulationError("injected: the arm diverged")
        return real(scene, action, *args, **kwargs)

    monkeypatch.setattr(explore, "execute_action", fails_once)
    (damaged,) = run_collect(tmp_path / "b", *FETCH)
    ref, got = Dataset(reference).rows, Dataset(damaged).rows
    (failed,) = [r for r in got if r["failed"]]
    assert failed["depth"] == 2 and failed["error"] == "injected: the arm diverged"
    siblings = [r for r in got if r["parent_episode"] == failed["parent_episode"] and not r["failed"]]
    assert len(siblings) == 7
    same = {r["episode_id"]: r for r in ref}
    keys = ("sequence", "outcome", "object_after_x", "object_after_y", "belief_after", "reached")
    for r in got:  # every other action, its siblings included, did what it did without the failure
        if not r["failed"]:
            assert all(r[k] == same[r["episode_id"]][k] for k in keys), r["sequence"]
