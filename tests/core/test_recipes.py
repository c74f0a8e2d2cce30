"""The recipes of docs/operations.md ("Extending"), each held by a toy one run through the stages.

A new imagery kind: a class registered with ``register_imagery``, chosen by ``learn.imagery.kind``,
trained and scored by the learn stage, written into the model and read back from it. A new
experiment: a worker function registered with ``register_experiment`` for the scene whose datasets
it evaluates, run by the evaluate stage on the learn stage's models, its rows in results.parquet. A
new scene: a MuJoCo scene in the shared arena, its exploration, dataset declarations and learner
registered, collected, learned and evaluated through the three stages.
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


def _blobs(root, seed: int) -> None:
    """A generic dataset of 40 episodes: a red blob moved 8 px left or right, the last 10 held out."""
    rng = np.random.default_rng(seed)
    with GenericWriter(root, [MapChannel("blob", hue=(172, 8))]) as w:
        for k in range(40):
            col, action = int(rng.choice([16, 24, 32])), str(rng.choice(list(STEP)))
            w.add(_frame(col), _frame(col + STEP[action]), action, task=action, split="train" if k < 30 else "test")


def test_a_new_imagery_kind_is_trained_scored_written_and_read_back(mean_step_kind, tmp_path):
    _blobs(tmp_path / "blobs", seed=4)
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

    _blobs(tmp_path / "blobs", seed=6)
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


# --- a new scene -----------------------------------------------------------------------------------
TOY = "toy_slide"


def _toy_scene_class():
    """A toy scene in the shared arena: a red puck on the table, slid left or right, seen from above."""
    import mujoco

    from mindseye.collect.sim.arena import Table, add_arena, add_pairs, start_spec
    from mindseye.collect.sim.base import ArmScene

    class ToySlide(ArmScene):
        name = TOY

        def __init__(self, cfg: object = None) -> None:
            spec = mujoco.MjSpec()
            start_spec(spec, TOY, 0.005, 64, 48)
            add_arena(spec, Table((0.0, 0.0), (0.4, 0.3), 0.4), (0.0, 0.0, 2.0), 3.0, ambient=(0.4, 0.4, 0.4))
            puck = spec.worldbody.add_body(name="puck_body", pos=[0.0, 0.0, 0.42])
            puck.add_freejoint(name="puck")
            puck.add_geom(name="puck", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.04, 0.04, 0.02], rgba=[0.9, 0.1, 0.1, 1],
                          contype=0, conaffinity=0, mass=0.1)  # fmt: skip
            spec.worldbody.add_camera(name="top", pos=[0.0, 0.0, 1.4], xyaxes=[1, 0, 0, 0, 1, 0], fovy=45)
            add_pairs(spec, [("puck", "table_top", 0.6)], "puck", 0.6)
            self._compile(spec, ("puck",), "top", 64, 48)

        def slide(self, x0: float, speed: float) -> None:
            """The puck at ``x0`` given a push of ``speed`` m/s along x, then left to rest."""
            mujoco.mj_resetData(self.model, self.data)
            self.data.qpos[:3] = [x0, 0.0, 0.42]
            mujoco.mj_forward(self.model, self.data)
            self.step(40)  # settle onto the table
            self.data.qvel[0] = speed
            self.step(300)

    return ToySlide


def _toy_exploration():
    from typing import NamedTuple

    from mindseye.collect.exploration.base import Exploration, shard_writer
    from mindseye.collect.sim.base import make_scene

    class Item(NamedTuple):
        index: int
        seed: int

    def plan(cfg, seed):
        return [Item(0, seed)]

    def run(cfg, item, folder, tick):
        scene = make_scene(TOY, None)
        rng = np.random.default_rng(item.seed)
        writer = shard_writer(cfg, folder, TOY, item.index, tick, scene.camera_model())
        try:
            for k in range(24):
                action = str(rng.choice(["left", "right"]))
                scene.slide(float(rng.uniform(-0.1, 0.1)), 0.0)
                before = scene.render()
                scene.slide(float(scene.data.qpos[0]), {"left": -1.5, "right": 1.5}[action])
                rec = writer.begin_episode()
                rec.image(0.0, before)
                rec.image(1.0, scene.render())
                rec.end("", action=action, task=action, split="train" if k < 18 else "test", source_episode=-1, n_masks=0)
        finally:
            writer.close()
            scene.close()
        return {}

    info = {"map_channels": [{"name": "puck", "masks": False, "hue": [172, 8], "min_saturation": 120, "min_value": 25}]}
    return Exploration(TOY, "sources", plan, run, info=info)


@pytest.fixture
def toy_scene():
    from mindseye.collect.exploration.base import EXPLORATIONS, register_exploration
    from mindseye.collect.sim.base import SCENE_CLASSES, register_scene
    from mindseye.dataset import format as fmt
    from mindseye.evaluate.stage import EXPERIMENTS, register_experiment
    from mindseye.learn.individuals import LEARNERS, generic_learner, register_learner

    register_scene(TOY)(_toy_scene_class())
    register_exploration(_toy_exploration())
    fmt.INDEX_COLUMNS[TOY], fmt.PRODUCERS[TOY], fmt.SCENE_CHANNELS[TOY] = fmt.INDEX_COLUMNS["generic"], "source", ()
    register_learner(TOY, generic_learner)
    register_experiment(TOY)(_toy_experiment)
    yield TOY
    for table in (SCENE_CLASSES, EXPLORATIONS, fmt.INDEX_COLUMNS, fmt.PRODUCERS, fmt.SCENE_CHANNELS, LEARNERS, EXPERIMENTS):
        del table[TOY]


@pytest.mark.slow
def test_a_new_scene_is_collected_learned_and_evaluated_through_the_stages(toy_scene, tmp_path):
    import pyarrow.parquet as pq

    from mindseye.collect.stage import collect
    from mindseye.config.pipeline import LoadedConfig, PipelineConfig
    from mindseye.evaluate.stage import evaluate

    cfg = PipelineConfig()
    cfg = replace(cfg, collect=replace(cfg.collect, scenes=(toy_scene,), workers=1))  # type: ignore[arg-type]
    cfg = replace(cfg, learn=replace(cfg.learn, datasets=(toy_scene,), workers=1))
    cfg = replace(cfg, evaluate=replace(cfg.evaluate, datasets=(toy_scene,), workers=1, run="toy"))
    loaded = LoadedConfig.in_code(cfg, tmp_path)
    (root,) = collect(loaded)
    ds = Dataset(root)
    assert ds.scene == toy_scene and len(ds) == 24 and {r["action"] for r in ds.rows} == {"left", "right"}
    (card,) = learn(loaded, strict=True).cards[toy_scene]
    m = card["metrics"]["imagery"]
    assert m["transitions"] == 6 and m["all"]["iou"] > m["all"]["no_change_iou"]  # the slide is imagined
    result = evaluate(loaded, strict=True)
    rows = pq.read_table(result.folder / "results.parquet").to_pylist()
    assert len(rows) == 6 and {r["experiment"] for r in rows} == {"toy_direction"}
    assert sum(r["success"] for r in rows) >= 5  # imagined moving the way it moved
