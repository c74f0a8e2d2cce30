"""mindseye inspect --check on a small dataset written with the writer API, then damaged on purpose."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pyarrow.parquet as pq
import pytest

from mindseye.cli import main
from mindseye.dataset.check import check_dataset
from mindseye.dataset.tables import write_config, write_index, write_info
from mindseye.dataset.writer import ShardWriter


def _write(root) -> None:
    root.mkdir()
    rows = []
    for s in range(2):
        shard = ShardWriter(root / f"robot-000-{s:04d}.mcap", "raw")
        for k in range(5):
            rec = shard.begin_episode(10 * s + k, scene="fetch_sort", individual=0, phase="random", action="PC")
            for t in range(3):
                rec.image(float(t), np.full((12, 16, 3), 40 * t + k, np.uint8))
            rec.joint_state(0.0, ("a", "b"), np.zeros(2), np.zeros(2), np.zeros(2))
            rec.end("not_moved")
        rows += shard.close()
    write_info(root, "fetch_sort", "raw")
    write_config(root, "seed: 0\n")
    write_index(root, rows, "fetch_sort")


@pytest.fixture
def dataset(tmp_path):
    root = tmp_path / "ds"
    _write(root)
    return root


def test_an_intact_dataset_has_no_problem(dataset, capsys):
    assert check_dataset(dataset) == []
    assert main(["inspect", "--check", str(dataset)]) == 0
    assert "no problem" in capsys.readouterr().out


def test_a_truncated_shard_is_named(dataset):
    path = dataset / "robot-000-0001.mcap"
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    (problem,) = check_dataset(dataset)
    assert problem.startswith(f"{path}: corrupt or truncated MCAP file")


def test_flipped_bytes_fail_the_chunk_crc(dataset):
    path = dataset / "robot-000-0000.mcap"
    data = bytearray(path.read_bytes())
    middle = len(data) // 3
    data[middle : middle + 16] = bytes(b ^ 0xFF for b in data[middle : middle + 16])
    path.write_bytes(bytes(data))
    (problem,) = check_dataset(dataset)
    assert problem.startswith(f"{path}: corrupt or truncated MCAP file")


def test_a_removed_shard_an_unindexed_shard_and_an_unindexed_episode_are_each_named(dataset, capsys):
    (dataset / "robot-000-0001.mcap").unlink()
    shutil.copy(dataset / "robot-000-0000.mcap", dataset / "robot-000-0009.mcap")
    index = pq.read_table(dataset / "index.parquet")
    pq.write_table(index.filter(index["episode_id"].to_numpy() != 3), dataset / "index.parquet")
    problems = check_dataset(dataset)
    assert problems == [
        f"{dataset / 'robot-000-0000.mcap'}: episode 3 is in the file but missing from the index",
        f"{dataset / 'robot-000-0001.mcap'}: MCAP file listed in the index is missing (5 episodes)",
        f"{dataset / 'robot-000-0009.mcap'}: MCAP file not in the index",
    ]
    assert main(["inspect", "--check", str(dataset)]) == 1
    err = capsys.readouterr().err.splitlines()
    assert err == [f"mindseye: {p}" for p in problems]


def test_an_index_that_disagrees_with_the_file_is_named(dataset):
    index = pq.read_table(dataset / "index.parquet").to_pylist()
    index[1]["n_images"] = 7
    index[2]["end_ns"] += 1
    write_index(dataset, index, "fetch_sort")
    path = dataset / "robot-000-0000.mcap"
    assert check_dataset(dataset) == [
        f"{path}: episode 1 has 3 /camera/image messages, the index says 7",
        f"{path}: episode 2 is incomplete (its begin or end marker is missing or moved)",
    ]


def test_another_format_version_is_named(dataset):
    info = json.loads((dataset / "info.json").read_text())
    info["format_version"] = 99
    (dataset / "info.json").write_text(json.dumps(info))
    (problem,) = check_dataset(dataset)
    assert "99" in problem and str(dataset) in problem
