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

import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mindseye.collect.sim.fetch_sort import FetchScene
from mindseye.collect.sim.icub_tool import ICubToolScene
from mindseye.config.learn import LearnConfig, variant_config
from mindseye.dataset.reader import Dataset
from mindseye.errors import DatasetError, SimulationError
from mindseye.evaluate.judge import fetch_sorted, toy_retrieved
from mindseye.evaluate.summary import age_of_events
from mindseye.evaluate.worlds import FetchWorld, ICubWorld
from mindseye.events import icub_scene_info
from mindseye.learn.convergence import greedy_policy, train_cycles
from mindseye.learn.goal import fetch_goal, icub_goal
from mindseye.learn.imagery import Imagery, RelativeImagery
from mindseye.learn.models import load_model, model_imagery, same_training
from mindseye.learn.qlearning import LinearQ
from mindseye.learn.scoring import goal_probability
from mindseye.learn.world import Layout, PlanningWorld, Step, trial
from mindseye.possible import retrievals, sorting_possible
from mindseye.vocab import ACTIONS, POSTURES, TOOL_BEHIND_TOY, TOOL_FAR_FROM_TOY

__all__ = [
    "SITUATIONS",
    "EvalTask",
    "Trace",
    "imagined_skill_goal",
    "logged_test_tasks",
    "plan_ceiling",
    "run_fetch",
    "run_icub",
]

# The test situations of section 4.6, by the name the results use, and the posture each starts from.
SITUATIONS: dict[str, str] = {"tool_behind_toy": TOOL_BEHIND_TOY, "tool_far_from_toy": TOOL_FAR_FROM_TOY}
_SITUATION_TABS = {"tool_behind_toy": "tool behind", "tool_far_from_toy": "tool far"}  # the recording's short names
_STRATEGY_CODE = {"reactive": 1, "planning": 2}
CHOICES = ("softmax", "greedy")  # the paper's test chooses by softmax; greedy is the learned policy itself
_TRAIN, _TEST, _REPLAY, _CURVE, _REPLAY_PLAN = 1, 2, 3, 4, 5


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
    curve: bool = False  # test at the learning curve's checkpoints (experiment 1: the curve_n_events infants)
    curve_n_events: int = 0  # experiment 1: the n_events group the learning curve is measured on
    reactive_converged: tuple[str, ...] = ()  # the variants whose reactive strategy trains to convergence ...
    reactive_converged_all: bool = False  # ... for every infant (else the curve's infants only)


@dataclass
class Trace:
    """One test, step by step, for the recording."""

    experiment: str
    individual: str
    test: str
    labels: list[str]
    q: np.ndarray  # the tested Q weights (n_neurons, inputs)
    steps: list[dict[str, Any]] = field(default_factory=list)
    group: str = ""  # the recording's tab of tests it goes in (experiment 1: the age; experiment 2: the robot)
    title: str = ""  # its own tab's name (what a researcher compares: situation, strategy, individual)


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

    def affordance(self, variant: str) -> np.ndarray:
        return self.arrays[f"affordance_{variant}"]

    def q(self, variant: str, key: str, cfg: LearnConfig, trained: bool = True) -> LinearQ:
        """A variant's planning Q (``key``: the cycles, or "converged"), or (``trained`` False) a fresh
        one of the same shape for the reactive strategy to train; ``cfg``: the variant's config."""
        w = self.arrays[f"q_{variant}_{key}"]
        return _linear_q(w, cfg) if trained else LinearQ(w.shape[0], w.shape[1], cfg.q)

    def runs(self, variant: str, cap: int) -> list[tuple[int, str, bool]]:
        """(cycles, array key, converged) of a variant's planning Q: the fixed counts, then the converged
        run (its cycles: where it converged, or the cap)."""
        run = self.card["variants"][variant]
        return [(c, str(c), False) for c in run["cycles"]] + [(run["converged"] or cap, "converged", True)]

    def settled(self, variant: str) -> bool:
        """Whether the variant's converged run settled before the cap."""
        return self.card["variants"][variant]["converged"] is not None

    def planning_cost(self, variant: str, key: str) -> dict[str, float]:
        return {"imagined": self.card["variants"][variant]["steps"][key], "cpu_s": self.card["planning_seconds"][variant][key]}


def _linear_q(w: np.ndarray, cfg: LearnConfig) -> LinearQ:
    """A Q of weights ``w`` (n_actions, inputs) with ``cfg``'s Q settings."""
    q = LinearQ(w.shape[0], w.shape[1], cfg.q)
    q.w = np.array(w, float)
    return q


def _mind(task: EvalTask, name: str, ds: Dataset) -> Mind:
    folder = task.models / name
    if not folder.is_dir():
        raise DatasetError(f"{folder}: no model (run mindseye learn first)")
    card, arrays = load_model(folder, ds)
    if not same_training(card.get("config"), task.learn):
        raise DatasetError(f"{folder}: trained with another learn configuration than this one (run mindseye learn again)")
    lay = card["layout"]
    layout = Layout(lay["channels"], lay["height"], lay["width"], lay["extra"], tuple(lay.get("blocks", ())))
    return Mind(name, card, arrays, model_imagery(arrays, card, task.learn), layout)


class _Observer:
    """Keeps a test's first PMC activation and, for a traced test, every step."""

    def __init__(self, world: Any, mind: Mind, trace: Trace | None, q: LinearQ | None = None) -> None:
        self.world, self.mind, self.trace, self.q = world, mind, trace, q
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
                    "q_values": None if self.q is None else self.q.values(lay.q_input(st.situation, self.q.cfg)).copy(),
                    "goal_probability": goal_probability(self.mind.imagery, st.situation, st.action, self.world.reward),
                }
            )
        self._frame = self.world.frame


def _test(
    world: Any,
    mind: Mind,
    q: LinearQ,
    start: np.ndarray,
    cfg: LearnConfig,
    rng: np.random.Generator,
    observer: _Observer,
    variant: str,
    choice: str,
):
    """One test: ``softmax`` (the paper's) or ``greedy`` choices over the PMC activation, no learning;
    returns (actions, whether the individual saw its goal, the error if the physics diverged)."""
    try:
        t = trial(
            world, q, start, mind.layout, mind.allowed, cfg.planning.max_steps,
            cfg.choice if choice == "softmax" else None, rng, mind.affordance(variant), update=False, observe=observer,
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
def _checkpoints(vc: LearnConfig) -> list[int]:
    """The learning curve's checkpoints a converged run reaches (those within its cap)."""
    return [c for c in vc.planning.curve if c <= vc.planning.cycles_converged]


def _reactive_cycle(
    world: ICubWorld, q: LinearQ, mind: Mind, variant: str, vc: LearnConfig, rng: np.random.Generator
) -> tuple[bool, int]:
    """One reactive training cycle, executed overtly: a trial from each start the variant trains from
    (as its planning strategy does in imagination); whether any reached the goal, and how many trials
    the physics ended by diverging (the trial ends there; Q keeps the updates made before)."""
    hit, diverged = False, 0
    for posture in POSTURES if vc.planning.train_starts == "all" else tuple(SITUATIONS.values()):
        try:
            t = trial(
                world, q, world.reset(posture), mind.layout, mind.allowed, vc.planning.max_steps, vc.choice, rng,
                mind.affordance(variant),
            )  # fmt: skip
            hit |= t.success
        except SimulationError:
            diverged += 1
    return hit, diverged


def _train_reactive(
    world: ICubWorld, mind: Mind, variant: str, vc: LearnConfig, cycles: int, rng: np.random.Generator
) -> tuple[LinearQ, int]:
    """The reactive strategy: ``cycles`` Q-learning cycles from zero; returns Q and the diverged trials."""
    q, diverged = mind.q(variant, str(cycles), vc, trained=False), 0
    for _ in range(cycles):
        diverged += _reactive_cycle(world, q, mind, variant, vc, rng)[1]
    return q, diverged


@dataclass
class ReactiveRun:
    """The reactive strategy trained to convergence (:func:`mindseye.learn.convergence.train_cycles`,
    the planning run's criterion, probes and cap), with its cost at every cycle it ran."""

    q: LinearQ  # at convergence (at the cap when it did not converge)
    converged: int | None
    checkpoints: dict[int, np.ndarray]  # the learning curve's checkpoints reached -> Q weights
    costs: dict[int, dict[str, float]]  # cycle -> physics_steps, actions, cpu_s so far
    diverged: int


def _train_reactive_converged(
    world: ICubWorld, mind: Mind, variant: str, vc: LearnConfig, rng: np.random.Generator, curve: bool
) -> ReactiveRun:
    """Train reactively until the greedy policy on the learn stage's probes settles; on to the last
    checkpoint of the learning curve when ``curve``, else stopping at convergence (or the cap)."""
    p, q, t0 = vc.planning, mind.q(variant, "converged", vc, trained=False), time.process_time()
    costs: dict[int, dict[str, float]] = {}
    diverged = 0

    def cycle(c: int) -> bool:
        nonlocal diverged
        hit, d = _reactive_cycle(world, q, mind, variant, vc, rng)
        diverged += d
        costs[c] = {"physics_steps": world.physics_steps, "actions": world.actions, "cpu_s": time.process_time() - t0}
        return hit

    def policy() -> tuple[int, ...]:
        return greedy_policy(q, mind.layout, mind.arrays["probes"], mind.allowed, mind.affordance(variant))

    checkpoints = _checkpoints(vc) if curve else []
    run = train_cycles(cycle, q, policy, checkpoints, p.patience, p.cycles_converged, max(checkpoints, default=0))
    return ReactiveRun(_linear_q(run.weights, vc), run.converged, run.checkpoints, costs, diverged)


def imagined_skill_goal(
    mind: Mind, recall: RelativeImagery | None, start: np.ndarray, action: int, reward: Callable[[np.ndarray], float]
) -> dict[str, float]:
    """What the mind imagines one action does from ``start``: the probability of the goal over its
    imagery's imagined outcomes (``imagined_goal``), and whether the single-repeat ``recall`` of the
    same transitions (:meth:`RelativeImagery.recall`) shows the goal (``recall_goal``, 0 or 1; absent
    without one)."""
    out = {"imagined_goal": goal_probability(mind.imagery, start, action, reward)}
    if recall is not None:
        out["recall_goal"] = goal_probability(recall, start, action, reward)
    return out


def _replays(
    task: EvalTask,
    ds: Dataset,
    scene: ICubToolScene,
    thetas: dict[int, np.ndarray],
    events: dict[int, str],
    mind: Mind | None = None,
    reward: Callable[[np.ndarray], float] | None = None,
    plans: bool = False,
) -> list[dict[str, Any]]:
    """Every skill of the explored individual played ``task.replays`` times from every initial posture
    in the evaluate world (with the test's motor noise), judged at rest by the physics, beside what its
    logged experience repeats did there: whether "possible" (read off the log) and the physics of a
    test (the simulator now) agree on what one skill does. With a ``mind`` (the infant that owns every
    skill) each row also holds what its imagery imagines the skill does from that posture's start
    (:func:`imagined_skill_goal`), so that the imagined probability of the goal can be held against the
    replays' rate (its calibration).

    With ``plans``, every two-skill plan that retrieved the toy in one of its logged repeats at least
    is replayed too, from the test situations only (rows with ``second`` >= 0; a first skill that
    leaves the toy rolling fails the plan): with the single skills' rows they give each infant's
    noise-limited ceiling (:func:`plan_ceiling`)."""
    logged: dict[tuple[str, int, int], list[bool]] = {}
    mine = {r["episode_id"]: r for r in ds.rows if r["individual"] == task.individual and r["phase"] == "experience"}
    mine = {k: r for k, r in mine.items() if not r["failed"]}
    for r in mine.values():
        if r["chain_parent"] == -1:
            logged.setdefault((r["posture"], int(r["neuron"]), -1), []).append(bool(r["toy_in_reach"]))
        elif (first := mine.get(r["chain_parent"])) is not None:
            logged.setdefault((first["posture"], int(first["neuron"]), int(r["neuron"])), []).append(bool(r["toy_in_reach"]))
    out = []
    collect, lc = ds.config.collect, task.learn
    layout = Layout(2, lc.map_height, lc.map_width)  # the world's camera is not read here
    viewer = ICubWorld(scene, collect, thetas, mind.layout, reward) if mind is not None and reward is not None else None
    recall = mind.imagery.recall() if mind is not None and isinstance(mind.imagery, RelativeImagery) else None
    for p, posture in enumerate(POSTURES):
        start = viewer.reset(posture) if viewer is not None else None  # the start as the mind sees it; moves nothing
        for neuron in sorted(events):
            rng = _rng(task, _REPLAY, neuron, p) if task.motor_noise else None
            retrieved = _replay(ICubWorld(scene, collect, thetas, layout, lambda _: 0.0, rng), posture, (neuron,), task.replays)
            repeats = logged.get((posture, neuron, -1), [])
            out.append(
                {
                    "individual": task.individual,
                    "neuron": neuron,
                    "second": -1,
                    "event": events[neuron],
                    "posture": posture,
                    "logged_repeats": len(repeats),
                    "logged_retrieved": sum(repeats),
                    "replays": len(retrieved),
                    "replays_retrieved": sum(retrieved),
                }
            )
            if viewer is not None and reward is not None and mind is not None and mind.allowed[neuron]:
                out[-1] |= imagined_skill_goal(mind, recall, start, neuron, reward)
    retrieving = sorted(k for k, v in logged.items() if plans and k[2] >= 0 and k[0] in SITUATIONS.values() and any(v))
    for posture, first, second in retrieving:
        p = POSTURES.index(posture)
        rng = _rng(task, _REPLAY_PLAN, first, second, p) if task.motor_noise else None
        player = ICubWorld(scene, collect, thetas, layout, lambda _: 0.0, rng)
        retrieved = _replay(player, posture, (first, second), task.replays)
        repeats = logged.get((posture, first, -1), [])  # a first skill that lost the toy had no second: a failure
        out.append(
            {
                "individual": task.individual,
                "neuron": first,
                "second": second,
                "event": f"{events[first]}>{events[second]}",
                "posture": posture,
                "logged_repeats": len(repeats),
                "logged_retrieved": sum(logged.get((posture, first, second), [])),
                "replays": len(retrieved),
                "replays_retrieved": sum(retrieved),
            }
        )
    return out


def _replay(player: ICubWorld, posture: str, skills: Sequence[int], n: int) -> list[bool]:
    """``n`` plays of ``skills`` in a row from ``posture``, each with the player's motor noise: whether
    each left the toy in reach, at rest (a skill that leaves it rolling ends the plan, failed, as a
    physics that diverges does)."""
    out = []
    for _ in range(n):
        player.reset(posture)
        try:
            at_rest = all(player.play(player.noisy(np.asarray(player.skills[k], float))) for k in skills)
        except SimulationError:
            at_rest = False
        out.append(bool(at_rest and player.scene.toy_in_reach()))
    return out


def plan_ceiling(skills: Iterable[int], posture: str, max_steps: int, replays: Iterable[Mapping[str, Any]]) -> float | None:
    """The noise-limited ceiling of a test from ``posture`` of an infant that owns ``skills`` (neurons):
    the best replay success rate (:func:`_replays`' rows) of its plans of at most ``max_steps`` skills,
    one or two, that retrieved the toy in one of their logged repeats at least; 0 where it has none,
    None where the posture was not replayed."""
    mine = set(int(n) for n in skills)
    rows = [r for r in replays if r["posture"] == posture and r["replays"]]
    if not rows:
        return None
    return max(
        (
            r["replays_retrieved"] / r["replays"]
            for r in rows
            if r["logged_retrieved"] > 0
            and int(r["neuron"]) in mine
            and ((second := int(r.get("second", -1))) == -1 or (max_steps >= 2 and second in mine))
        ),
        default=0.0,
    )


def _icub_test(
    tester: ICubWorld,
    mind: Mind,
    q: LinearQ,
    posture: str,
    vc: LearnConfig,
    variant: str,
    choice: str,
    rng: np.random.Generator,
    labels: list[str] | bool,
    out: dict[str, Any],
    test: str,
    group: str = "",
    title: str = "",
) -> dict[str, Any]:
    """One experiment-1 test from ``posture``, judged at rest by the physics and the camera; traced
    for the recording when ``labels`` are given (in its tab ``group``, named ``title``)."""
    scene, collect = tester.scene, tester.cfg
    start = tester.reset(posture)
    trace = None
    if labels:
        trace = Trace("tool_use", mind.name, test, list(labels), q.w.copy(), group=group, title=title)
        out["traces"].append(trace)
    actions, goal_seen, error = _test(tester, mind, q, start, vc, rng, _Observer(tester, mind, trace, q), variant, choice)
    judged = None
    if not error:
        judged = toy_retrieved(
            scene.toy_pose().position, tester.at_rest, tester.frame, out["camera"], icub_scene_info(collect.icub_tool),
            collect.events, collect.pc_map,
        )  # fmt: skip
    return {
        "success": bool(judged and judged.physics),
        "success_camera": bool(judged and judged.camera),
        "goal_seen": bool(goal_seen),
        "goal_imagined": _imagined_goal(mind, start, actions, tester.reward),
        "steps": len(actions),
        "neurons": [int(a) for a in actions],
        "failed": bool(error),
        "error": error,
    }


def run_icub(task: EvalTask) -> dict[str, Any]:
    ds = Dataset(task.root)
    collect, lc = ds.config.collect, task.learn
    skills = [s for s in ds.table("skills") if s["individual"] == task.individual]
    infants = [r for r in ds.table("infants") if r["individual"] == task.individual]
    possible = {w.infant: w for w in retrievals(ds.rows, skills, infants)}
    thetas = {int(s["neuron"]): np.asarray(s["dmp_params"], float) for s in skills}
    events = {int(s["neuron"]): s["event"] for s in skills}
    scene = ICubToolScene(collect.icub_tool)
    camera = scene.camera_model()
    out: dict[str, Any] = {"rows": [], "traces": [], "costs": [], "camera": camera, "replays": [], "curves": []}

    def world(mind: Mind, reward: Callable[[np.ndarray], float], *key: int) -> ICubWorld:
        return ICubWorld(scene, collect, thetas, mind.layout, reward, _rng(task, *key) if task.motor_noise else None)

    try:
        if task.replays:
            full = max(infants, key=lambda r: (r["n_events"], len(r["neurons"])), default=None)
            owner = _mind(task, f"infant-{full['infant']:03d}", ds) if full else None
            goal = icub_goal(collect, camera, owner.layout, lc.goal.fraction) if owner else None
            out["replays"] = _replays(task, ds, scene, thetas, events, owner, goal, lc.planning.max_steps >= 2)
        for inf in infants:
            mind = _mind(task, f"infant-{inf['infant']:03d}", ds)
            reward = icub_goal(collect, camera, mind.layout, lc.goal.fraction)
            labels = [f"{n}:{events.get(n, '-')}" for n in range(len(mind.allowed))]
            w = possible.get(inf["infant"])
            head = {"experiment": "tool_use", "individual": task.individual, "infant": inf["infant"], "n_events": inf["n_events"]}

            def test(q: LinearQ, vc: LearnConfig, variant: str, choice: str, key: tuple[int, ...], traced: bool, name: str,
                     situation: str, posture: str, mind=mind, reward=reward, labels=labels, head=head, w=w, inf=inf):  # fmt: skip
                strategy = name.removesuffix(f"_{situation}")
                group = f"{age_of_events(inf['n_events'])} months ({inf['n_events']} events, {len(inf['neurons'])} skills)"
                title = f"{_SITUATION_TABS[situation]} · {strategy} · infant {inf['infant']}"
                result = _icub_test(
                    world(mind, reward, *key, 0), mind, q, posture, vc, variant, choice, _rng(task, *key, 1),
                    traced and labels, out, name, group, title,
                )  # fmt: skip
                return {
                    **head, "variant": variant, "choice": choice, "situation": situation, **result,
                    "actions": [events.get(int(a), "") for a in result["neurons"]],
                    "possible": None if w is None else bool(w.possible(posture, lc.planning.max_steps)),
                    # a plan the world allows was chosen: its failure is then mostly the world's noise
                    "plan_possible": None if w is None else w.begins_with_retrieval(posture, result["neurons"]),
                    "ceiling": plan_ceiling(inf["neurons"], posture, lc.planning.max_steps, out["replays"]),
                }  # fmt: skip

            curve_infant = task.curve and task.curve_n_events > 0 and inf["n_events"] == task.curve_n_events
            for v, (variant, vc) in enumerate((name, variant_config(lc, name)) for name in lc.variants):
                reactive_run = None
                for run_cycles, key, converged in mind.runs(variant, vc.planning.cycles_converged):
                    for strategy in task.strategies:
                        if strategy == "reactive" and converged and not (variant in task.reactive_converged and (
                                curve_infant or task.reactive_converged_all)):  # fmt: skip
                            continue  # this variant's (infant's) reactive strategy trains the fixed numbers of cycles only
                        c = run_cycles  # a converged reactive run replaces it by its own
                        code = (inf["infant"], v, 0 if converged else c, _STRATEGY_CODE[strategy])
                        cost = {"infant": inf["infant"], "n_events": inf["n_events"], "variant": variant}
                        cost.update(converged=converged, settled=converged and mind.settled(variant), strategy=strategy)
                        if strategy == "planning":
                            q = mind.q(variant, key, vc)
                            cost.update(cycles=c, physics_steps=0, actions=0, diverged=0, **mind.planning_cost(variant, key))
                        elif converged:
                            trainer = world(mind, reward, _TRAIN, *code, 0)
                            reactive_run = _train_reactive_converged(
                                trainer, mind, variant, vc, _rng(task, _TRAIN, *code, 1), curve_infant
                            )  # fmt: skip
                            q, c = reactive_run.q, reactive_run.converged or vc.planning.cycles_converged
                            spent = reactive_run.costs[c]  # it ran at least to c: to convergence, else the cap
                            cost.update(cycles=c, settled=reactive_run.converged is not None, imagined=0, **spent)
                            cost.update(diverged=reactive_run.diverged)
                        else:
                            t0, trainer = time.process_time(), world(mind, reward, _TRAIN, *code, 0)
                            q, diverged = _train_reactive(trainer, mind, variant, vc, c, _rng(task, _TRAIN, *code, 1))
                            cost.update(cycles=c, physics_steps=trainer.physics_steps, actions=trainer.actions, imagined=0)
                            cost.update(cpu_s=time.process_time() - t0, diverged=diverged)
                        out["costs"].append(cost)
                        for k, (situation, posture) in enumerate(SITUATIONS.items()):
                            for h, choice in enumerate(CHOICES):
                                traced = inf["infant"] in task.recorded and c == lc.planning.cycles and not converged
                                traced = traced and v == 0 and choice == "softmax"
                                row = test(q, vc, variant, choice, (_TEST, *code, k, h), traced, f"{strategy}_{situation}",
                                           situation, posture)  # fmt: skip
                                out["rows"].append(row | {"converged": converged, "cycles": c, "strategy": strategy})
                                if curve_infant and converged and choice == "greedy":
                                    spent = {k: cost.get(k, 0) for k in ("physics_steps", "imagined", "cpu_s")}
                                    out["curves"].append(row | {"cycles": c, "converged": True, "strategy": strategy, **spent})
                if not curve_infant:
                    continue
                # The learning curve: greedy tests at every checkpoint of the converged runs.
                for strategy in task.strategies:
                    if strategy == "planning":
                        points = {c: mind.q(variant, f"curve_{c}", vc) for c in _checkpoints(vc)}
                        spent = {c: mind.planning_cost(variant, f"curve_{c}") | {"physics_steps": 0} for c in points}
                    elif reactive_run is not None:
                        points = {c: _linear_q(wc, vc) for c, wc in reactive_run.checkpoints.items()}
                        spent = {c: {"physics_steps": reactive_run.costs[c]["physics_steps"], "imagined": 0,
                                     "cpu_s": reactive_run.costs[c]["cpu_s"]} for c in points}  # fmt: skip
                    else:
                        continue
                    for c, q in points.items():
                        for k, (situation, posture) in enumerate(SITUATIONS.items()):
                            code = (_CURVE, inf["infant"], v, c, _STRATEGY_CODE[strategy], k)
                            row = test(q, vc, variant, "greedy", code, False, "", situation, posture)
                            out["curves"].append(row | {"cycles": c, "converged": False, "strategy": strategy, **spent[c]})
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


def _fetch_test(
    tester: FetchWorld,
    mind: Mind,
    q: LinearQ,
    t: dict[str, Any],
    vc: LearnConfig,
    variant: str,
    choice: str,
    rng: np.random.Generator,
    traced: bool,
    out: dict[str, Any],
    side_offset: float,
) -> dict[str, Any]:
    """One experiment-2 test task ``t``, judged by the physics and the camera."""
    scene, f = tester.scene, tester.cfg.fetch_sort
    start = tester.reset(t["color"], np.array([t["x"], t["y"]]))
    p0 = scene.object_pose().position
    trace = None
    if traced:
        title = f"task {t['task']} · {t['color']} at ({t['x']:.2f}, {t['y']:.2f}) · {mind.name}"
        trace = Trace("sorting", mind.name, f"task-{t['task']:02d}-{t['color']}", list(ACTIONS), q.w.copy(), [],
                      mind.name, title)  # fmt: skip
        out["traces"].append(trace)
    observer = _Observer(tester, mind, trace, q)
    actions, goal_seen, error = _test(tester, mind, q, start, vc, rng, observer, variant, choice)
    p1 = scene.object_pose().position
    judged = None
    if not error:
        judged = fetch_sorted(p0, p1, tester.frame, out["camera"], t["color"], f, tester.cfg.pc_map, side_offset)
    first = observer.first if observer.first is not None else np.full(len(ACTIONS), np.nan)
    return {
        "task": t["task"],
        "color": t["color"],
        "object_x": t["x"],
        "object_y": t["y"],
        "success": bool(judged and judged.physics),
        "success_camera": bool(judged and judged.camera),
        "goal_seen": bool(goal_seen),
        "goal_imagined": _imagined_goal(mind, start, actions, tester.reward),
        "steps": len(actions),
        "actions": [ACTIONS[a] for a in actions],
        "activation_init": [float(v) for v in first],
        "failed": bool(error),
        "error": error,
    }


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
    out: dict[str, Any] = {"rows": [], "traces": [], "costs": [], "camera": camera, "curves": []}
    # What was possible at each test task, from its logged sequences (none logged past the first action
    # in a dataset collected with test_depth 1: then unknown).
    possible: dict[int, bool] = {}
    if f.test_depth >= min(2, lc.planning.max_steps):
        possible = sorting_possible(ds.rows, task.individual, f.goals, f.moved_threshold, lc.planning.max_steps)

    def test(q: LinearQ, vc: LearnConfig, variant: str, choice: str, key: tuple[int, ...], traced: bool, t: dict[str, Any]):
        noise = _rng(task, *key, 0) if task.motor_noise else None
        row = _fetch_test(
            FetchWorld(scene, collect, mind.layout, reward, noise), mind, q, t, vc, variant, choice,
            _rng(task, *key, 1), traced, out, lc.goal.side_offset,
        )  # fmt: skip
        head = {"experiment": "sorting", "individual": task.individual, "robot": task.individual, "strategy": "planning"}
        return head | row | {"possible": possible.get(t["task"])}

    try:
        for v, (variant, vc) in enumerate((name, variant_config(lc, name)) for name in lc.variants):
            for c, key, converged in mind.runs(variant, vc.planning.cycles_converged):
                q = mind.q(variant, key, vc)
                out["costs"].append(
                    {"robot": task.individual, "variant": variant, "cycles": c, "converged": converged, "strategy": "planning"}
                    | {"settled": converged and mind.settled(variant), "physics_steps": 0, "actions": 0, "diverged": 0}
                    | mind.planning_cost(variant, key)
                )
                for t in tasks:
                    for h, choice in enumerate(CHOICES):
                        k = (task.individual, v, 0 if converged else c, t["task"], h)
                        traced = task.individual in task.recorded and c == lc.planning.cycles and not converged
                        traced = traced and v == 0 and choice == "softmax"
                        row = test(q, vc, variant, choice, (_TEST, *k), traced, t)
                        head = {"variant": variant, "choice": choice, "converged": converged, "cycles": c}
                        out["rows"].append(row | head)
                        if task.curve and converged and choice == "greedy":
                            spent = mind.planning_cost(variant, key) | {"physics_steps": 0}
                            out["curves"].append(row | head | {"strategy": "planning", **spent})
            if not task.curve:
                continue
            for c in _checkpoints(vc):  # the learning curve: greedy tests at every checkpoint
                q, spent = mind.q(variant, f"curve_{c}", vc), mind.planning_cost(variant, f"curve_{c}") | {"physics_steps": 0}
                for t in tasks:
                    row = test(q, vc, variant, "greedy", (_CURVE, task.individual, v, c, t["task"]), False, t)
                    head = {"variant": variant, "choice": "greedy", "converged": False, "cycles": c}
                    out["curves"].append(row | head | {"strategy": "planning", **spent})
    finally:
        scene.close()
    return out
