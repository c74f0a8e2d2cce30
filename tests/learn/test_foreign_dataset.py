"""The imagery trainer on a dataset that is neither scene: synthetic images of a red blob that moves
per action, written with the writer API, trained and scored on held-out episodes."""

from __future__ import annotations

import numpy as np

from mindseye.config.learn import ImageryConfig
from mindseye.dataset.reader import Dataset
from mindseye.dataset.writer import ShardWriter, write_config, write_index, write_info
from mindseye.learn.imagery import Imagery
from mindseye.learn.train import imagery_scores
from mindseye.learn.transitions import dataset_transitions

STEP = {"left": -8, "right": 8, "stay": 0}


def _frame(col: int) -> np.ndarray:
    img = np.full((48, 64, 3), 200, np.uint8)  # grey: neither red nor green
    img[20:28, col : col + 8] = (220, 20, 20)
    return img


def _write(root, rng) -> None:
    root.mkdir()
    shard = ShardWriter(root / "robot-000-0000.mcap", "raw")
    for k in range(60):
        col = int(rng.choice([8, 16, 24, 32, 40]))
        action = str(rng.choice(list(STEP)))
        rec = shard.begin_episode(
            k, scene="fetch_sort", individual=0, phase="random", action=action, split="train" if k < 45 else "test"
        )
        rec.image(0.0, _frame(col))
        rec.image(1.0, _frame(col + STEP[action]))
        rec.end("none")
    rows = shard.close()
    write_info(root, "fetch_sort", "raw")
    write_config(root, "")
    write_index(root, rows, "fetch_sort")


def test_imagery_learns_a_foreign_dataset_and_predicts_held_out_maps(tmp_path):
    _write(tmp_path / "blobs", np.random.default_rng(0))
    tr, names = dataset_transitions(Dataset(tmp_path / "blobs"), "action", 16, 12, held_out=lambda r: r["split"] == "test")
    assert names == ("left", "right", "stay") and len(tr) == 60 and tr.held_out.sum() == 15
    train, test = tr.select(~tr.held_out), tr.select(tr.held_out)
    imagery = Imagery(len(names), tr.layout.dim, ImageryConfig(eta=1.0, winner_activation=1.0)).fit(
        train.before, train.action, train.after
    )
    scores = imagery_scores(imagery, test, ("tool", "toy"), 1)
    assert scores["all_toy_iou"] > 0.95  # the blob is imagined where it goes
    assert scores["moved_toy_iou"] > 0.95 and scores["moved_toy_no_change"] < 0.5
    assert scores["all_tool_empty_pairs"] == 15  # no green anywhere: every pair is left out, and counted
