"""The recipes of docs/operations.md ("Extending"), each held by a toy one run through the stages.

A new imagery kind: a class registered with ``register_imagery``, chosen by ``learn.imagery.kind``,
trained and scored by the learn stage, written into the model and read back from it. A new
experiment: a worker function registered with ``register_experiment`` for the scene whose datasets
it evaluates, run by the evaluate stage on the learn stage's models, its rows in results.parquet.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import pytest
from support import in_code

from mindseye.config.learn import ImageryConfig, LearnConfig
from mindseye.dataset.generic import GenericWriter, MapChannel
from mindseye.dataset.reader import Dataset
from mindseye.learn.imagery import IMAGERY_KINDS, register_imagery
from mindseye.learn.imagined_world import Layout
from mindseye.learn.models import load_model, model_imagery
from mindseye.learn.stage import learn
from mindseye.learn.transitions import generic_transitions

STEP = {"left": -8, "right": 8}


@dataclass
class MeanStep:
    """A toy kind: the situation plus the mean change the action made over its training transitions."""

    n_actions: int
    layout: Layout
    cfg: ImageryConfig = field(default_factory=ImageryConfig)
    kind: str = field(default="mean_step", init=False)
    step: np.ndarray = field(init=False)  # (A, D)
    seen: np.ndarray = field(init=False)  # (A,) how many transitions of each action

    def __post_init__(self) -> None:
        self.step, self.seen = np.zeros((self.n_actions, self.layout.dim)), np.zeros(self.n_actions, np.int64)

    @property
    def units(self) -> int:
        return int((self.seen > 0).sum())

    def fit(self, before: np.ndarray, actions: np.ndarray, after: np.ndarray) -> MeanStep:
        for a in range(self.n_actions):
            mine = np.asarray(actions) == a
            self.seen[a] = int(mine.sum())
            if self.seen[a]:
                self.step[a] = (np.asarray(after)[mine] - np.asarray(before)[mine]).mean(axis=0)
        return self

    def imagine(self, situation: np.ndarray, action: int) -> np.ndarray:
        return np.clip(np.asarray(situation, float) + self.step[action], 0.0, 1.0)

    def sample(self, situation: np.ndarray, action: int, rng: np.random.Generator) -> np.ndarray:
        return self.imagine(situation, action)

    def outcomes(self, situation: np.ndarray, action: int) -> tuple[np.ndarray, np.ndarray]:
        return np.ones(1), self.imagine(situation, action)[None]

    def arrays(self) -> dict[str, np.ndarray]:
        return {"step": self.step, "seen": self.seen}

    def _load(self, arrays: dict[str, np.ndarray]) -> None:
        self.step, self.seen = arrays["step"].astype(float), arrays["seen"].astype(np.int64)


@pytest.fixture
def mean_step_kind():
    register_imagery("mean_step")(MeanStep)
    yield "mean_step"
    del IMAGERY_KINDS["mean_step"]


def _frame(col: int) -> np.ndarray:
    img = np.full((48, 64, 3), 200, np.uint8)
    img[20:28, col : col + 8] = (220, 20, 20)
    return img


def test_a_new_imagery_kind_is_trained_scored_written_and_read_back(mean_step_kind, tmp_path):
    rng = np.random.default_rng(4)
    with GenericWriter(tmp_path / "blobs", [MapChannel("blob", hue=(172, 8))]) as w:
        for k in range(40):
            col, action = int(rng.choice([16, 24, 32])), str(rng.choice(list(STEP)))
            w.add(_frame(col), _frame(col + STEP[action]), action, task=action, split="train" if k < 30 else "test")
    base = LearnConfig(datasets=("blobs",), workers=1)
    cfg = replace(base, imagery=replace(base.imagery, kind=mean_step_kind))
    (card,) = learn(in_code(cfg, tmp_path), strict=True).cards["blobs"]
    scores = card["metrics"]["imagery"]
    assert scores["kind"] == "mean_step" and scores["units"] == 2 and scores["transitions"] == 10
    assert set(scores["all"]) >= {"iou", "no_change_iou", "mean_shift_iou"}
    ds = Dataset(tmp_path / "blobs")
    card, arrays = load_model(tmp_path / "models" / "blobs" / "source-000", ds)
    imagery = model_imagery(arrays, card, cfg)
    assert isinstance(imagery, MeanStep)
    tr, _ = generic_transitions(ds, 0, cfg.map_width, cfg.map_height, cfg.imagery.moved_cells)
    train = tr.select(~tr.held_out)
    again = MeanStep(len(card["actions"]), train.layout, cfg.imagery).fit(train.before, train.action, train.after)
    np.testing.assert_array_equal(imagery.step, again.step)  # what was trained is what was written
    np.testing.assert_array_equal(imagery.seen, np.bincount(train.action, minlength=len(card["actions"])))


def test_a_kind_is_registered_once_and_an_unknown_one_is_named():
    from mindseye.learn.imagery import make_imagery

    with pytest.raises(ValueError, match="imagery kind 'kernel' is registered already"):
        register_imagery("kernel")(MeanStep)
    with pytest.raises(ValueError, match="learn.imagery.kind: 'nothing' is not a registered imagery kind"):
        make_imagery(2, Layout(1, 4, 4), replace(ImageryConfig(), kind="nothing"))  # type: ignore[arg-type]


# --- a new experiment ----------------------------------------------------------------------------
def _toy_experiment(task):
    """A toy experiment on a generic dataset: for every held-out episode of the source, whether the
    mind's imagery moves the blob's centroid the way the real episode moved it."""
    from mindseye.evaluate.mind import load_mind

    ds = Dataset(task.root)
    mind = load_mind(task, f"source-{task.individual:03d}", ds)
    tr, names = generic_transitions(ds, task.individual, task.learn.map_width, task.learn.map_height, 1.0)
    cols = np.arange(mind.layout.width)
    rows = []
    for i in np.flatnonzero(tr.held_out):
        before, after = mind.layout.map(tr.before[i])[0], mind.layout.map(tr.after[i])[0]
        imagined = mind.layout.map(mind.imagery.imagine(tr.before[i], int(tr.action[i])))[0]
        x0, x1, xi = ((m.sum(axis=0) * cols).sum() / max(m.sum(), 1e-9) for m in (before, after, imagined))
        rows.append({"experiment": "toy_direction", "individual": task.individual, "action": names[tr.action[i]],
                     "success": bool(np.sign(round(x1 - x0, 3)) == np.sign(round(xi - x0, 3)))})  # fmt: skip
    return {"rows": rows, "costs": [], "camera": None, "traces": [], "replays": [], "curves": []}


@pytest.fixture
def toy_experiment():
    from mindseye.evaluate.stage import EXPERIMENTS, register_experiment

    register_experiment("generic")(_toy_experiment)
    yield
    del EXPERIMENTS["generic"]


def test_a_new_experiment_is_registered_and_run_by_the_evaluate_stage(toy_experiment, tmp_path):
    import pyarrow.parquet as pq

    from mindseye.config.pipeline import LoadedConfig, PipelineConfig
    from mindseye.evaluate.stage import evaluate

    rng = np.random.default_rng(6)
    with GenericWriter(tmp_path / "blobs", [MapChannel("blob", hue=(172, 8))]) as w:
        for k in range(40):
            col, action = int(rng.choice([16, 24, 32])), str(rng.choice(list(STEP)))
            w.add(_frame(col), _frame(col + STEP[action]), action, task=action, split="train" if k < 30 else "test")
    cfg = PipelineConfig()
    cfg = replace(cfg, learn=replace(cfg.learn, datasets=("blobs",), workers=1))
    cfg = replace(cfg, evaluate=replace(cfg.evaluate, datasets=("blobs",), workers=1, run="toy"))
    loaded = LoadedConfig.in_code(cfg, tmp_path)
    learn(loaded, strict=True)
    result = evaluate(loaded, strict=True)
    rows = pq.read_table(result.folder / "results.parquet").to_pylist()
    assert len(rows) == 10 and {r["experiment"] for r in rows} == {"toy_direction"}
    assert sum(r["success"] for r in rows) == 10  # a blob that moves 4 cells per action is imagined moving that way
    assert result.report.is_file() and result.problems == []
