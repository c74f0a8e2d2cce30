"""The two experiments' worker tasks: one explored iCub individual (all its derived infants) or one
Fetch robot, in its own scene, with the learn stage's models.

Experiment 1 (sections 4.6-4.7), for each infant and each number of training cycles it is evaluated
with (10 for hypothesis 1; the 6-event infants also 2, 4, 6, 8 for hypothesis 2):

* **planning**: the Q the learn stage trained in imagination (no simulator);
* **reactive**: Q trained from zero by the same trials (:func:`mindseye.learn.world.trial`, the same
  number of cycles, the same start situations) executed overtly in the simulator
  (:class:`~mindseye.evaluate.worlds.ICubWorld`);
* then each strategy is **tested** once from each situation: the infant chooses skills by softmax
  over its PMC activation (affordance + Q), learning nothing, for at most ``max_steps`` skills or
  until its camera tells it the toy is in reach; the end state is judged by the physics and by the
  camera (:mod:`mindseye.evaluate.judge`).

Experiment 2 (section 5.5): each robot's planning Q (``cycles`` and ``cycles_converged``) is tested
on its 10 test tasks, read from the dataset's test episodes (the positions and colours the collect
stage drew for that robot), in the simulator.

Every random stream (motor noise, choices) is keyed by what it is for, so a test reproduces alone.
A task returns plain rows (one per test), its costs, and, for the individuals the recording shows,
the steps of their tests (:class:`Trace`).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mindseye.collect.sim.fetch_sort import FetchScene
from mindseye.collect.sim.icub_tool import ICubToolScene
from mindseye.config.learn import LearnConfig
from mindseye.config.params import to_mapping
from mindseye.dataset.reader import Dataset
from mindseye.errors import DatasetError, SimulationError
from mindseye.evaluate.judge import fetch_sorted, toy_retrieved
from mindseye.evaluate.worlds import FetchWorld, ICubWorld
from mindseye.events import icub_scene_info
from mindseye.learn.imagery import Imagery
from mindseye.learn.qlearning import LinearQ
from mindseye.learn.stage import fetch_goal, icub_goal, imagery_from_arrays, load_model
from mindseye.learn.world import Layout, PlanningWorld, Step, trial
from mindseye.possible import retrievals
from mindseye.vocab import ACTIONS, POSTURES, TOOL_BEHIND_TOY, TOOL_FAR_FROM_TOY

__all__ = ["SITUATIONS", "EvalTask", "Trace", "logged_test_tasks", "run_fetch", "run_icub"]

# The test situations of section 4.6, by the name the results use, and the posture each starts from.
SITUATIONS: dict[str, str] = {"tool_behind_toy": TOOL_BEHIND_TOY, "tool_far_from_toy": TOOL_FAR_FROM_TOY}
_STRATEGY_CODE = {"reactive": 1, "planning": 2}
_TRAIN, _TEST, _REPLAY = 1, 2, 3


@dataclass(frozen=True)
class EvalTask:
    dataset: str
    scene: str
    root: Path  # the dataset's folder
    models: Path  # data_dir/models/<dataset>
    individual: int
    seed: int
    learn: LearnConfig
    strategies: tuple[str, ...]
    motor_noise: bool
    recorded: frozenset[int]  # infants (robots) whose tests are traced for the recording
    replays: int = 0  # experiment 1: replays of every skill from every initial posture (0: none)


@dataclass
class Trace:
    """One test, step by step, for the recording."""

    experiment: str
    individual: str
    test: str
    labels: list[str]
    q: np.ndarray  # the tested Q weights (n_neurons, inputs)
    steps: list[dict[str, Any]] = field(default_factory=list)


def _rng(task: EvalTask, *key: int) -> np.random.Generator:
    code = {"icub_tool": 1, "fetch_sort": 2}[task.scene]
    return np.random.default_rng(np.random.SeedSequence([task.seed, 3, code, *key]))


@dataclass
class Mind:
    """One individual's learned connections, as the learn stage wrote them."""

    name: str
    card: dict[str, Any]
    arrays: dict[str, np.ndarray]
    imagery: Imagery
    layout: Layout

    @property
    def allowed(self) -> np.ndarray:
        return self.arrays["allowed"].astype(bool)

    @property
    def affordance(self) -> np.ndarray:
        return self.arrays["affordance"]

    def q(self, cycles: int, cfg: LearnConfig, trained: bool = True) -> LinearQ:
        """The planning strategy's Q after ``cycles`` cycles in imagination, or (``trained`` False) a
        fresh one of the same shape for the reactive strategy to train."""
        w = self.arrays[f"q_{cycles}"]
        q = LinearQ(w.shape[0], w.shape[1], cfg.q)
        if trained:
            q.w = np.array(w, float)
        return q


def _mind(task: EvalTask, name: str, ds: Dataset) -> Mind:
    folder = task.models / name
    if not folder.is_dir():
        raise DatasetError(f"{folder}: no model (run mindseye learn first)")
    card, arrays = load_model(folder, ds)
    if json.dumps(card["config"], sort_keys=True) != json.dumps(to_mapping(task.learn), sort_keys=True):
        raise DatasetError(f"{folder}: trained with another learn configuration than this one (run mindseye learn again)")
    lay = card["layout"]
    layout = Layout(lay["channels"], lay["height"], lay["width"], lay["extra"], tuple(lay.get("blocks", ())))
    return Mind(name, card, arrays, imagery_from_arrays(arrays, task.learn), layout)


class _Observer:
    """Keeps a test's first PMC activation and, for a traced test, every step."""

    def __init__(self, world: Any, mind: Mind, trace: Trace | None) -> None:
        self.world, self.mind, self.trace = world, mind, trace
        self.first: np.ndarray | None = None
        self._frame = world.frame  # the image of the situation the next step starts from

    def __call__(self, st: Step) -> None:
        if st.index == 0:
            self.first = np.asarray(st.activation, float).copy()
        if self.trace is not None:
            lay = self.mind.layout
            self.trace.steps.append(
                {
                    "step": st.index,
                    "sim_time": float(self.world.scene.time),
                    "image": self._frame,
                    "pc_map": lay.map(st.situation).copy(),
                    "imagined": lay.map(self.mind.imagery.imagine(st.situation, st.action)).copy(),
                    "real_next": lay.map(st.next_situation).copy(),
                    "pmc": np.asarray(st.activation, float).copy(),
                    "chosen": int(st.action),
                    "reward": float(st.reward),
                }
            )
        self._frame = self.world.frame


def _test(world: Any, mind: Mind, q: LinearQ, start: np.ndarray, cfg: LearnConfig, rng: np.random.Generator, observer: _Observer):
    """One test: softmax choices over the PMC activation, no learning; returns (actions, whether
    the individual saw its goal, the error if the physics diverged)."""
    try:
        t = trial(
            world, q, start, mind.layout, mind.allowed, cfg.planning.max_steps, cfg.choice, rng, mind.affordance,
            update=False, observe=observer,
        )  # fmt: skip
    except SimulationError as exc:
        return (), False, str(exc)
    return t.actions, t.success, ""


def _imagined_goal(mind: Mind, start: np.ndarray, actions: tuple[int, ...], reward: Callable[[np.ndarray], float]) -> bool:
    """Whether the imagery, given the test's start and the actions chosen in the simulator, imagines
    the goal at the step where the test ended (the imagined and the real outcome of the same plan)."""
    if not actions:
        return False
    world, s = PlanningWorld(mind.imagery, reward), start
    for a in actions:
        s, r = world.step(s, a)
    return r >= 1.0


# --- experiment 1 ---------------------------------------------------------------------------------
def _train_reactive(task: EvalTask, world: ICubWorld, mind: Mind, cycles: int, rng: np.random.Generator) -> tuple[LinearQ, int]:
    """The reactive strategy: ``cycles`` Q-learning cycles executed overtly, one trial from each test
    situation per cycle (as the planning strategy trains in imagination); returns Q and the number of
    trials the physics ended by diverging."""
    lc, q, diverged = task.learn, mind.q(cycles, task.learn, trained=False), 0
    for _ in range(cycles):
        for posture in SITUATIONS.values():
            try:
                trial(
                    world,
                    q,
                    world.reset(posture),
                    mind.layout,
                    mind.allowed,
                    lc.planning.max_steps,
                    lc.choice,
                    rng,
                    mind.affordance,
                )
            except SimulationError:
                diverged += 1  # the trial ends there; Q keeps the updates made before
    return q, diverged


def _replays(
    task: EvalTask, ds: Dataset, scene: ICubToolScene, thetas: dict[int, np.ndarray], events: dict[int, str]
) -> list[dict[str, Any]]:
    """Every skill of the explored individual played ``task.replays`` times from every initial posture
    in the evaluate world (with the test's motor noise), judged at rest by the physics, beside what its
    logged experience repeats did there: whether "possible" (read off the log) and the physics of a
    test (the simulator now) agree on what one skill does."""
    logged: dict[tuple[str, int], list[bool]] = {}
    for r in ds.rows:
        if r["individual"] == task.individual and r["phase"] == "experience" and not r["failed"] and r["chain_parent"] == -1:
            logged.setdefault((r["posture"], int(r["neuron"])), []).append(bool(r["toy_in_reach"]))
    out = []
    collect, lc = ds.config.collect, task.learn
    layout = Layout(2, lc.map_height, lc.map_width)  # the world's camera is not read here
    for p, posture in enumerate(POSTURES):
        for neuron in sorted(events):
            rng = _rng(task, _REPLAY, neuron, p) if task.motor_noise else None
            player = ICubWorld(scene, collect, thetas, layout, lambda _: 0.0, rng)
            retrieved = []
            for _ in range(task.replays):
                player.reset(posture)
                try:
                    at_rest = player.play(player.noisy(np.asarray(player.skills[neuron], float)))
                except SimulationError:
                    at_rest = False
                retrieved.append(bool(at_rest and player.scene.toy_in_reach()))
            repeats = logged.get((posture, neuron), [])
            out.append(
                {
                    "individual": task.individual,
                    "neuron": neuron,
                    "event": events[neuron],
                    "posture": posture,
                    "logged_repeats": len(repeats),
                    "logged_retrieved": sum(repeats),
                    "replays": len(retrieved),
                    "replays_retrieved": sum(retrieved),
                }
            )
    return out


def run_icub(task: EvalTask) -> dict[str, Any]:
    ds = Dataset(task.root)
    collect, lc = ds.config.collect, task.learn
    skills = [s for s in ds.table("skills") if s["individual"] == task.individual]
    infants = [r for r in ds.table("infants") if r["individual"] == task.individual]
    possible = {w.infant: w for w in retrievals(ds.rows, skills, infants)}
    thetas = {int(s["neuron"]): np.asarray(s["dmp_params"], float) for s in skills}
    events = {int(s["neuron"]): s["event"] for s in skills}
    info = icub_scene_info(collect.icub_tool)
    scene = ICubToolScene(collect.icub_tool)
    camera = scene.camera_model()
    out: dict[str, Any] = {"rows": [], "traces": [], "costs": [], "camera": camera, "replays": []}

    def world(mind: Mind, reward: Callable[[np.ndarray], float], *key: int) -> ICubWorld:
        return ICubWorld(scene, collect, thetas, mind.layout, reward, _rng(task, *key) if task.motor_noise else None)

    try:
        if task.replays:
            out["replays"] = _replays(task, ds, scene, thetas, events)
        for inf in infants:
            mind = _mind(task, f"infant-{inf['infant']:03d}", ds)
            reward = icub_goal(collect, camera, mind.layout, lc.goal.fraction)
            labels = [f"{n}:{events.get(n, '-')}" for n in range(len(mind.allowed))]
            for c in mind.card["cycles"]:
                for strategy in task.strategies:
                    code = (inf["infant"], c, _STRATEGY_CODE[strategy])
                    cost = {"infant": inf["infant"], "n_events": inf["n_events"], "cycles": c, "strategy": strategy}
                    if strategy == "planning":
                        q = mind.q(c, lc)
                        steps, seconds = mind.card["planning_steps"][str(c)], mind.card["planning_seconds"][str(c)]
                        cost.update(physics_steps=0, actions=0, imagined=steps, cpu_s=seconds, diverged=0)
                    else:
                        t0, trainer = time.process_time(), world(mind, reward, _TRAIN, *code, 0)
                        q, diverged = _train_reactive(task, trainer, mind, c, _rng(task, _TRAIN, *code, 1))
                        cost.update(physics_steps=trainer.physics_steps, actions=trainer.actions, imagined=0)
                        cost.update(cpu_s=time.process_time() - t0, diverged=diverged)
                    out["costs"].append(cost)
                    for k, (situation, posture) in enumerate(SITUATIONS.items()):
                        tester = world(mind, reward, _TEST, *code, k, 0)
                        start = tester.reset(posture)
                        trace = None
                        if inf["infant"] in task.recorded and c == lc.planning.cycles:
                            trace = Trace("tool_use", mind.name, f"{strategy}_{situation}", labels, q.w.copy())
                            out["traces"].append(trace)
                        actions, goal_seen, error = _test(
                            tester, mind, q, start, lc, _rng(task, _TEST, *code, k, 1), _Observer(tester, mind, trace)
                        )
                        judged = (
                            None
                            if error
                            else toy_retrieved(
                                scene.toy_pose().position,
                                tester.at_rest,
                                tester.frame,
                                camera,
                                info,
                                collect.events,
                                collect.pc_map,
                            )
                        )
                        w = possible.get(inf["infant"])
                        out["rows"].append(
                            {
                                "experiment": "tool_use",
                                "individual": task.individual,
                                "infant": inf["infant"],
                                "n_events": inf["n_events"],
                                "cycles": c,
                                "strategy": strategy,
                                "situation": situation,
                                "success": bool(judged and judged.physics),
                                "success_camera": bool(judged and judged.camera),
                                "goal_seen": bool(goal_seen),
                                "goal_imagined": _imagined_goal(mind, start, actions, reward),
                                "steps": len(actions),
                                "actions": [events.get(int(a), "") for a in actions],  # the skills' events
                                "neurons": [int(a) for a in actions],
                                "possible": None if w is None else bool(w.possible(posture, lc.planning.max_steps)),
                                "failed": bool(error),
                                "error": error,
                            }
                        )
    finally:
        scene.close()
    return out


# --- experiment 2 ---------------------------------------------------------------------------------
def logged_test_tasks(ds: Dataset, robot: int) -> list[dict[str, Any]]:
    """A robot's test tasks as the collect stage logged them: index, colour, position (from the
    first test episode of each task)."""
    first: dict[int, dict[str, Any]] = {}
    for r in ds.rows:
        if r["individual"] == robot and r.get("split") == "test" and r["depth"] == 1:
            k = int(r["test_task"])
            if k not in first or r["episode_id"] < first[k]["episode_id"]:
                first[k] = r
    return [
        {"task": k, "color": r["color"], "x": float(r["object_x"]), "y": float(r["object_y"])} for k, r in sorted(first.items())
    ]


def run_fetch(task: EvalTask) -> dict[str, Any]:
    ds = Dataset(task.root)
    collect, lc = ds.config.collect, task.learn
    f = collect.fetch_sort
    tasks = logged_test_tasks(ds, task.individual)
    if not tasks:
        raise DatasetError(f"{task.root}: robot {task.individual} has no test episodes")
    mind = _mind(task, f"robot-{task.individual:03d}", ds)
    scene = FetchScene(f.scene)
    camera = scene.camera_model()
    reward = fetch_goal(collect, camera, mind.layout, lc.goal.fraction, lc.goal.side_offset)
    out: dict[str, Any] = {"rows": [], "traces": [], "costs": [], "camera": camera}
    try:
        for c in mind.card["cycles"]:
            q = mind.q(c, lc)
            steps, seconds = mind.card["planning_steps"][str(c)], mind.card["planning_seconds"][str(c)]
            out["costs"].append(
                {"robot": task.individual, "cycles": c, "strategy": "planning", "physics_steps": 0, "actions": 0}
                | {"imagined": steps, "cpu_s": seconds, "diverged": 0}
            )
            for t in tasks:
                key = (task.individual, c, t["task"])
                tester = FetchWorld(scene, collect, mind.layout, reward, _rng(task, _TEST, *key, 0) if task.motor_noise else None)
                start = tester.reset(t["color"], np.array([t["x"], t["y"]]))
                p0 = scene.object_pose().position
                trace = None
                if task.individual in task.recorded and c == lc.planning.cycles:
                    trace = Trace("sorting", mind.name, f"task-{t['task']:02d}-{t['color']}", list(ACTIONS), q.w.copy())
                    out["traces"].append(trace)
                observer = _Observer(tester, mind, trace)
                actions, goal_seen, error = _test(tester, mind, q, start, lc, _rng(task, _TEST, *key, 1), observer)
                p1 = scene.object_pose().position
                judged = (
                    None
                    if error
                    else fetch_sorted(p0, p1, tester.frame, camera, t["color"], f, collect.pc_map, lc.goal.side_offset)
                )
                first = observer.first if observer.first is not None else np.full(len(ACTIONS), np.nan)
                out["rows"].append(
                    {
                        "experiment": "sorting",
                        "individual": task.individual,
                        "robot": task.individual,
                        "cycles": c,
                        "strategy": "planning",
                        "task": t["task"],
                        "color": t["color"],
                        "object_x": t["x"],
                        "object_y": t["y"],
                        "success": bool(judged and judged.physics),
                        "success_camera": bool(judged and judged.camera),
                        "goal_seen": bool(goal_seen),
                        "goal_imagined": _imagined_goal(mind, start, actions, reward),
                        "steps": len(actions),
                        "actions": [ACTIONS[a] for a in actions],
                        "activation_init": [float(v) for v in first],
                        "failed": bool(error),
                        "error": error,
                    }
                )
    finally:
        scene.close()
    return out
