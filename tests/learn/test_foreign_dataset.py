"""A generic dataset (mindseye.dataset.generic): written with its writer, read back with its own
index columns, learned by the learn stage, with masks used as given."""

from __future__ import annotations

import json

import numpy as np
import pytest
from support import in_code

from mindseye.config.learn import LearnConfig
from mindseye.dataset.format import FETCH_COLUMNS, ICUB_COLUMNS, INDEX_COLUMNS
from mindseye.dataset.generic import GenericWriter, MapChannel
from mindseye.dataset.reader import Dataset
from mindseye.errors import DatasetError
from mindseye.learn.stage import learn
from mindseye.learn.transitions import generic_transitions

STEP = {"left": -8, "right": 8, "stay": 0}


def _frame(col: int) -> np.ndarray:
    img = np.full((48, 64, 3), 200, np.uint8)  # grey: no colour band's
    img[20:28, col : col + 8] = (220, 20, 20)
    return img


def _blobs(root, rng, n=60, masks=False):
    """A red blob that moves per action; with ``masks`` also a "left half" channel brought as masks
    that no colour could give (a mask of the blob's columns left of the image's middle)."""
    channels = [MapChannel("blob", hue=(172, 8))] + ([MapChannel("left", masks=True)] if masks else [])
    with GenericWriter(root, channels) as w:
        for k in range(n):
            col = int(rng.choice([8, 16, 24, 32, 40]))
            action = str(rng.choice(list(STEP)))
            extra = {}
            if masks:
                m0, m1 = np.zeros((48, 64), bool), np.zeros((48, 64), bool)
                m0[:, :32], m1[:, :32] = _frame(col)[:, :32, 1] < 100, _frame(col + STEP[action])[:, :32, 1] < 100
                extra = {"masks": {"left": (m0, m1)}}
            w.add(
                _frame(col),
                _frame(col + STEP[action]),
                action,
                task=f"move {action}",
                split="train" if k < 45 else "test",
                **extra,
            )


def test_a_generic_dataset_is_written_with_exactly_its_own_columns_and_read_back(tmp_path):
    import pyarrow.parquet as pq

    rng = np.random.default_rng(5)
    _blobs(tmp_path / "blobs", rng, n=6, masks=True)
    table = pq.read_table(tmp_path / "blobs" / "index.parquet")
    generic = [c.name for c in INDEX_COLUMNS["generic"]]
    assert table.column_names == generic  # the declared columns, in order: none of a scene's own
    assert not set(table.column_names) & {c.name for c in (*ICUB_COLUMNS, *FETCH_COLUMNS)} - {"split", "action"}
    rows = Dataset(tmp_path / "blobs").rows
    again = np.random.default_rng(5)  # the same draws as _blobs: each row holds what was added
    for k, row in enumerate(rows):
        int(again.choice([8, 16, 24, 32, 40]))
        action = str(again.choice(list(STEP)))
        assert (row["episode_id"], row["scene"], row["action"], row["task"]) == (k, "generic", action, f"move {action}")
        assert (row["split"], row["n_images"], row["n_masks"], row["source_episode"]) == ("train", 2, 2, -1)
    assert not (tmp_path / "blobs" / "config.yaml").exists()


def test_the_learn_stage_learns_a_generic_dataset_and_scores_it_against_the_baselines(tmp_path):
    _blobs(tmp_path / "blobs", np.random.default_rng(0))
    ds = Dataset(tmp_path / "blobs")
    assert ds.scene == "generic" and not (tmp_path / "blobs" / "config.yaml").exists()
    assert set(ds.info["channels"]) == {"/episode", "/camera/image"}  # what it holds, nothing else
    cfg = LearnConfig(datasets=("blobs",), workers=1)
    result = learn(in_code(cfg, tmp_path), strict=True)
    (card,) = result.cards["blobs"]
    m = card["metrics"]["imagery"]
    assert card["name"] == "source-000" and card["actions"] == ["left", "right", "stay"] and card["map_channels"] == ["blob"]
    assert card["metrics"]["train_transitions"] == 45 and m["transitions"] == 15 and m["kind"] == "kernel"
    assert m["all"]["iou"] > 0.95  # the blob is imagined where it goes
    # "moved": the blob's centroid moved a cell or more (every left and right, no stay)
    tr, names = generic_transitions(ds, 0, 32, 24, 1.0)
    held = tr.select(tr.held_out)
    assert m["moved"]["transitions"] == int((held.action != names.index("stay")).sum()) > 0
    assert m["moved"]["iou"] > 0.95 and m["moved"]["no_change_iou"] < 0.5
    assert (tmp_path / "models" / "blobs" / "source-000" / "weights.npz").is_file()


def test_masks_are_used_as_given(tmp_path):
    _blobs(tmp_path / "masked", np.random.default_rng(1), n=10, masks=True)
    ds = Dataset(tmp_path / "masked")
    assert ds.info["map_channels"][1] == {"name": "left", "masks": True, "hue": None, "min_saturation": 120, "min_value": 25}
    tr, _ = generic_transitions(ds, 0, 64, 48, 1.0)  # one cell per pixel
    for ep, before in zip(ds.episodes(), tr.before):
        given = ep.masks["left"][0][1]
        planes = tr.layout.map(before)
        np.testing.assert_array_equal(planes[1] > 0, given)  # the brought mask, as given
        assert planes[1][:, 32:].sum() == 0 and (planes[0] > 0).sum() == 64  # the band's blob: 8 x 8


def test_a_generic_writer_refuses_what_the_dataset_cannot_hold(tmp_path):
    with pytest.raises(ValueError, match="either masks or a hue band"):
        MapChannel("x")
    with GenericWriter(tmp_path / "d", [MapChannel("blob", hue=(172, 8))]) as w:
        with pytest.raises(ValueError, match="masked channels"):
            w.add(_frame(8), _frame(16), "right", masks={"blob": (np.zeros((48, 64), bool),) * 2})
    with pytest.raises(DatasetError, match="already holds a dataset"):
        GenericWriter(tmp_path / "d", [MapChannel("blob", hue=(172, 8))])
    info = json.loads((tmp_path / "d" / "info.json").read_text())
    assert info["scene"] == "generic" and info["map_channels"][0]["hue"] == [172, 8]


def test_models_of_two_imagery_kinds_are_kept_side_by_side_and_a_channel_covering_the_map_is_named(tmp_path):
    from dataclasses import replace

    from mindseye.learn.report import format_learn

    _blobs(tmp_path / "blobs", np.random.default_rng(0))
    base = LearnConfig(datasets=("blobs",), workers=1)
    kinds = {}
    for kind in ("kernel", "relative"):
        cfg = replace(base, models=f"models-{kind}", imagery=replace(base.imagery, kind=kind))
        (card,) = learn(in_code(cfg, tmp_path), strict=True).cards["blobs"]
        kinds[kind] = json.loads((tmp_path / f"models-{kind}" / "blobs" / "source-000" / "card.json").read_text())
        assert kinds[kind]["metrics"]["imagery"]["kind"] == kind == card["metrics"]["imagery"]["kind"]
        assert card["metrics"]["warnings"] == []  # the blob covers 8 x 8 of 64 x 48 pixels
    assert not (tmp_path / "models").exists()
    # a grey channel: the whole grey background, above half of the map
    with GenericWriter(tmp_path / "grey", [MapChannel("floor", hue=(0, 179), min_saturation=0, min_value=100)]) as w:
        for k in range(10):
            w.add(_frame(8), _frame(16), "right", split="test" if k >= 8 else "train")
    (card,) = learn(in_code(replace(base, datasets=("grey",)), tmp_path), strict=True).cards["grey"]
    assert card["metrics"]["channel_coverage"]["floor"] == 1.0
    (warning,) = card["metrics"]["warnings"]
    assert warning.startswith("map channel floor covers 100 % of the map (above 50 %)")
    assert f"warning: grey source-000: {warning}" in format_learn({"grey": [card]})
