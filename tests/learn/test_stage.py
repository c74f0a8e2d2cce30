"""mindseye learn on small real collections of both scenes: models written, read back, refused."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from support import small_pipeline

from mindseye.cli import main
from mindseye.dataset.format import FORMAT_VERSION
from mindseye.dataset.reader import Dataset
from mindseye.errors import DatasetError
from mindseye.learn.models import load_model

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def learned(tmp_path_factory):
    return small_pipeline(tmp_path_factory.mktemp("learn"), ["collect", "learn"], main)


def test_every_individual_gets_a_model_with_its_card(learned):
    data, _, _ = learned
    infants = Dataset(data / "icub_tool").table("infants")
    names = sorted(p.name for p in (data / "models" / "icub_tool").iterdir())
    assert names == [f"infant-{r['infant']:03d}" for r in sorted(infants, key=lambda r: r["infant"])]
    assert [p.name for p in (data / "models" / "fetch_sort").iterdir()] == ["robot-000"]
    from mindseye.learn.transitions import fetch_transitions, icub_transitions

    icub = Dataset(data / "icub_tool")
    for folder in [*(data / "models" / "icub_tool").iterdir(), data / "models" / "fetch_sort" / "robot-000"]:
        card = json.loads((folder / "card.json").read_text())
        assert card["format_version"] == FORMAT_VERSION
        assert set(card["config"]) >= {"hebbian", "imagery", "q", "planning"}
        # the card counts the transitions the dataset holds for this individual: trained on, held out
        if folder.parent.name == "icub_tool":
            tr = icub_transitions(icub, card["individual"], 32, 24)
            tr = tr.select(np.isin(tr.action, card["neurons"]))
        else:
            tr = fetch_transitions(Dataset(data / "fetch_sort"), 0, 32, 24)
        assert card["metrics"]["train_transitions"] == int((~tr.held_out).sum()) > 0
        assert card["metrics"]["imagery"]["transitions"] == int(tr.held_out.sum()) > 0


def test_a_model_read_back_is_identical_and_another_datasets_is_refused(learned):
    data, _, _ = learned
    folder = data / "models" / "fetch_sort" / "robot-000"
    ds = Dataset(data / "fetch_sort")
    card, arrays = load_model(folder, ds)
    with np.load(folder / "weights.npz", allow_pickle=False) as z:
        for k in z.files:
            np.testing.assert_array_equal(arrays[k], z[k])
    # the paper's input: map and units as they are; ours: the unit map block and the belief x colour
    # conjunction in place of the belief and colour blocks (learn.q.conjunction: only)
    assert arrays["q_paper_10"].shape == arrays["affordance_paper"].shape == (8, 24 * 32 + 10)
    assert arrays["q_ours_10"].shape == arrays["q_ours_converged"].shape == (8, 24 * 32 + 8 * 2)
    assert arrays["affordance_ours"].shape == (8, 24 * 32 + 8 * 2)
    assert {f"q_ours_curve_{c}" for c in (1, 2, 5, 10, 20, 50, 100)} <= set(arrays)
    assert set(card["variants"]) == {"paper", "ours"} and card["variants"]["ours"]["cycles"] == [10]
    # the imagery rebuilt from the file holds the training transitions, as logged
    from mindseye.config.learn import LearnConfig
    from mindseye.learn.models import model_imagery
    from mindseye.learn.transitions import fetch_transitions

    tr = fetch_transitions(ds, 0, 32, 24)
    imagery = model_imagery(arrays, card, LearnConfig())
    train = tr.select(~tr.held_out)
    assert imagery.kind == card["metrics"]["imagery"]["kind"] == "kernel"
    assert imagery.units == card["metrics"]["imagery"]["units"] == len(train)  # every training transition
    np.testing.assert_array_equal(imagery.before, train.before)
    np.testing.assert_array_equal(imagery.after, train.after)
    # its widths were validated on the training transitions alone: a fit on them finds the same
    # scores, and one that also sees the held-out transitions does not
    from mindseye.learn.imagery import KernelImagery

    fresh = KernelImagery(8, tr.layout, LearnConfig().imagery).fit(train.before, train.action, train.after)
    assert (fresh.bandwidth, fresh.reach, fresh.validation) == (imagery.bandwidth, imagery.reach, imagery.validation)
    leaky = KernelImagery(8, tr.layout, LearnConfig().imagery).fit(tr.before, tr.action, tr.after)
    assert leaky.validation != imagery.validation
    with pytest.raises(DatasetError, match="another dataset"):
        load_model(folder, Dataset(data / "icub_tool"))


def test_learning_again_gives_the_same_models(learned, tmp_path):
    data, path, sets = learned
    first = {p.name: (p / "weights.npz").read_bytes() for p in (data / "models" / "fetch_sort").iterdir()}
    shutil.rmtree(data / "models" / "fetch_sort")
    assert main(["learn", "--config", str(path), *sets, "--set", "learn.datasets=[fetch_sort]", "--set", "learn.workers=1"]) == 0
    again = {p.name: (p / "weights.npz").read_bytes() for p in (data / "models" / "fetch_sort").iterdir()}
    assert first == again


def test_models_are_kept_whatever_datasets_and_workers_a_run_names(learned, capsys):
    data, path, sets = learned
    weights = sorted((data / "models").glob("*/*/weights.npz"))
    before = [p.stat().st_mtime_ns for p in weights]
    run = ["--set", "learn.workers=1", "--set", "learn.datasets=[fetch_sort,icub_tool]"]
    assert main(["learn", "--config", str(path), *sets, *run]) == 0
    assert f"0 models learned, {len(weights)} up to date and kept" in capsys.readouterr().out
    assert [p.stat().st_mtime_ns for p in weights] == before


def test_the_fetch_learns_from_its_random_sequences_and_holds_out_every_other_one(learned):
    """The even-numbered random sequences train (the affordance reads the robot's own experience), the
    odd-numbered score the imagery, the exploration tree trains, the test tasks are never read."""
    from mindseye.learn.transitions import fetch_transitions

    data, _, _ = learned
    ds = Dataset(data / "fetch_sort")
    tr = fetch_transitions(ds, 0, 32, 24)
    rows = {r["episode_id"]: r for r in ds.rows if r["individual"] == 0}
    assert all(rows[int(e)]["split"] == "train" for e in tr.episode_id)
    random = {e for e, r in rows.items() if r["phase"] == "random" and r["split"] == "train"}

    def root(e):  # a random sequence is a chain of parent episodes from its first action
        while rows[e]["parent_episode"] in random:
            e = rows[e]["parent_episode"]
        return e

    roots = sorted({root(e) for e in random})
    sequence = {e: roots.index(root(e)) for e in random}
    assert len(roots) >= 2
    for e, held in zip(tr.episode_id, tr.held_out):
        assert held == (int(e) in sequence and sequence[int(e)] % 2 == 1)
    assert (~tr.held_out & np.isin(tr.episode_id, list(sequence))).any()  # some random episodes train
