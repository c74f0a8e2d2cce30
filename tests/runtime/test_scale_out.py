"""The same tiny collection and learn on the process pool and on a local Ray instance: the same
index, tables, shards and weights. Another seed gives other individuals."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest
from support import small_pipeline

from mindseye.cli import main
from mindseye.dataset.reader import Dataset

pytestmark = pytest.mark.slow
ray = pytest.importorskip("ray", reason='Ray is not installed (pip install -e ".[ray]")')

TINY = {
    "collect.infants.explored": 2,
    "collect.infants.n_events": [2],
    "collect.fetch_sort.robots": 2,
    "collect.fetch_sort.test_positions": 2,  # the test tasks' X>M pairs cost most of a robot: two tasks, depth 1
    "collect.fetch_sort.test_depth": 1,
    "learn.planning.cycles_converged": 10,
}


def _files(data: Path) -> dict[str, str]:
    """Every shard, table and weights file, by path, with its digest."""
    out = {}
    for p in sorted(data.rglob("*")):
        if p.suffix in (".mcap", ".parquet") or p.name == "weights.npz":
            out[str(p.relative_to(data))] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


@pytest.fixture(scope="module")
def pool(tmp_path_factory):
    data, _, _ = small_pipeline(tmp_path_factory.mktemp("pool"), ["collect", "learn"], main, TINY)
    return data


def test_ray_gives_the_process_pools_index_shards_and_weights(pool, tmp_path):
    on_ray = {**TINY, "executor.kind": "ray"}
    try:
        data, _, _ = small_pipeline(tmp_path, ["collect", "learn"], main, on_ray)
    finally:
        ray.shutdown()
    files = _files(data)
    assert files == _files(pool)
    assert sum(k.endswith("weights.npz") for k in files) == 4 and sum(k.endswith(".mcap") for k in files) >= 4
    for card in (data / "models").rglob("card.json"):  # the cards too, but for the measured time
        a, b = json.loads(card.read_text()), json.loads((pool / card.relative_to(data)).read_text())
        a.pop("planning_seconds"), b.pop("planning_seconds")
        assert a == b


def test_another_seed_gives_other_individuals(pool, tmp_path):
    # Three babbling rollouts per infant are enough to tell them apart (and cost a few seconds).
    other = {**TINY, "seed": 1, "collect.scenes": ["icub_tool"], "collect.exploration.babbling_rollouts": 3}
    data, _, _ = small_pipeline(tmp_path, ["collect"], main, other)

    def first_babbling(root: Path) -> dict[int, list[float]]:
        rows = sorted((r for r in Dataset(root / "icub_tool").rows if r["phase"] == "babbling"), key=lambda r: r["episode_id"])
        return {i: next(r["dmp_params"] for r in rows if r["individual"] == i) for i in (0, 1)}

    mine, theirs = first_babbling(data), first_babbling(pool)
    assert mine[0] != theirs[0] and mine[1] != theirs[1] and mine[0] != mine[1]
