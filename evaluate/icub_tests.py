"""Experiment 1's worker task (sections 4.6-4.7): one explored iCub individual, all its derived
infants, in its own scene, with the learn stage's models (:func:`run_icub`).

For each infant and each number of training cycles it is evaluated with (10 for hypothesis 1; the
6-event infants also 2, 4, 6, 8 for hypothesis 2):

* **planning**: the Q the learn stage trained in imagination (no simulator);
* **reactive**: Q trained from zero by the same trials executed overtly in the simulator
  (:mod:`mindseye.evaluate.reactive`);
* then each strategy is **tested** once from each situation: the infant chooses skills by softmax
  (and greedily) over its PMC activation (affordance + Q), learning nothing, for at most
  ``max_steps`` skills or until its camera tells it the toy is in reach; the end state is judged by
  the physics and by the camera (:mod:`mindseye.evaluate.judge`).

A task returns plain rows (one per test), its costs, the replays, the learning curve and, for the
infants the recording shows, the steps of their tests (:class:`~mindseye.evaluate.mind.Trace`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, Literal, cast

import numpy as np

from mindseye.collect.sim.icub_tool import ICubToolScene
from mindseye.config.learn import LearnConfig, variant_config
from mindseye.dataset.reader import Dataset
from mindseye.evaluate.cell_figures import age_of_events
from mindseye.evaluate.icub_replays import plan_ceiling, replay_skills
from mindseye.evaluate.judge import toy_retrieved
from mindseye.evaluate.mind import (
    CHOICES,
    CURVE,
    STRATEGY_CODE,
    TEST,
    TRAIN,
    EvalTask,
    Mind,
    Observer,
    Trace,
    imagined_plan_goal,
    linear_q,
    load_mind,
    run_test,
    task_rng,
)  # fmt: skip
from mindseye.evaluate.reactive import ReactiveRun, curve_checkpoints, train_reactive, train_reactive_converged
from mindseye.evaluate.worlds import ICubWorld
from mindseye.events import icub_scene_info
from mindseye.learn.goal import icub_goal
from mindseye.learn.qlearning import LinearQ
from mindseye.scenes.icub_figures import retrievals
from mindseye.vocab import SITUATIONS

__all__ = ["icub_test", "run_icub"]

_SITUATION_TABS = {"tool_behind_toy": "tool behind", "tool_far_from_toy": "tool far"}  # the recording's short names


def icub_test(
    tester: ICubWorld,
    mind: Mind,
    q: LinearQ,
    posture: str,
    vc: LearnConfig,
    variant: str,
    choice: str,
    rng: np.random.Generator,
    labels: list[str] | Literal[False],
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
    actions, goal_seen, error = run_test(tester, mind, q, start, vc, rng, Observer(tester, mind, trace, q), variant, choice)
    judged = None
    if not error:
        judged = toy_retrieved(
            # the frame the world saw last (reset and every step see one)
            scene.toy_pose().position, tester.at_rest, cast(np.ndarray, tester.frame), out["camera"],
            icub_scene_info(collect.icub_tool),
            collect.events, collect.pc_map,
        )  # fmt: skip
    return {
        "success": bool(judged and judged.physics),
        "success_camera": bool(judged and judged.camera),
        "goal_seen": bool(goal_seen),
        "goal_imagined": imagined_plan_goal(mind, start, actions, tester.reward),
        "steps": len(actions),
        "neurons": [int(a) for a in actions],
        "failed": bool(error),
        "error": error,
    }


def run_icub(task: EvalTask) -> dict[str, Any]:
    """Every test of one explored iCub's infants: rows, costs, replays, learning curves and traces."""
    run = _ICubRun(task)
    try:
        if task.replays:
            run.replay()
        for inf in run.infants:
            run.infant(inf)
    finally:
        run.scene.close()
    return run.out


class _ICubRun:
    """One task's dataset, scene and gathered output; a method per part of the evaluation."""

    def __init__(self, task: EvalTask) -> None:
        self.task, self.ds = task, Dataset(task.root)
        self.collect, self.lc = self.ds.config.collect, task.learn
        skills = [s for s in self.ds.table("skills") if s["individual"] == task.individual]
        self.infants = [r for r in self.ds.table("infants") if r["individual"] == task.individual]
        self.possible = {w.infant: w for w in retrievals(self.ds.rows, skills, self.infants)}
        self.thetas = {int(s["neuron"]): np.asarray(s["dmp_params"], float) for s in skills}
        self.events = {int(s["neuron"]): s["event"] for s in skills}
        self.scene = ICubToolScene(self.collect.icub_tool)
        self.camera = self.scene.camera_model()
        self.out: dict[str, Any] = {"rows": [], "traces": [], "costs": [], "camera": self.camera, "replays": [], "curves": []}

    def world(self, mind: Mind, reward: Callable[[np.ndarray], float], *key: int) -> ICubWorld:
        noise = task_rng(self.task, *key) if self.task.motor_noise else None
        return ICubWorld(self.scene, self.collect, self.thetas, mind.layout, reward, noise)

    def replay(self) -> None:
        """Every skill replayed from every posture, with what the most skilled infant imagines of it."""
        full = max(self.infants, key=lambda r: (r["n_events"], len(r["neurons"])), default=None)
        owner = load_mind(self.task, f"infant-{full['infant']:03d}", self.ds) if full else None
        goal = icub_goal(self.collect, self.camera, owner.layout, self.lc.goal.fraction) if owner else None
        plans = self.lc.planning.max_steps >= 2
        self.out["replays"] = replay_skills(self.task, self.ds, self.scene, self.thetas, self.events, owner, goal, plans)

    def test(
        self, inf: dict[str, Any], mind: Mind, reward: Callable[[np.ndarray], float], q: LinearQ, vc: LearnConfig,
        variant: str, choice: str, key: tuple[int, ...], traced: bool, name: str, situation: str, posture: str,
    ) -> dict[str, Any]:  # fmt: skip
        """One test of infant ``inf`` from ``posture``, as a results row."""
        lc, events = self.lc, self.events
        labels = [f"{n}:{events.get(n, '-')}" for n in range(len(mind.allowed))]
        w = self.possible.get(inf["infant"])
        strategy = name.removesuffix(f"_{situation}")
        group = f"{age_of_events(inf['n_events'])} months ({inf['n_events']} events, {len(inf['neurons'])} skills)"
        title = f"{_SITUATION_TABS[situation]} · {strategy} · infant {inf['infant']}"
        result = icub_test(
            self.world(mind, reward, *key, 0), mind, q, posture, vc, variant, choice, task_rng(self.task, *key, 1),
            traced and labels, self.out, name, group, title,
        )  # fmt: skip
        head = {
            "experiment": "tool_use",
            "individual": self.task.individual,
            "infant": inf["infant"],
            "n_events": inf["n_events"],
        }
        return {
            **head, "variant": variant, "choice": choice, "situation": situation, **result,
            "actions": [events.get(int(a), "") for a in result["neurons"]],
            "possible": None if w is None else bool(w.possible(posture, lc.planning.max_steps)),
            # a plan the world allows was chosen: its failure is then mostly the world's noise
            "plan_possible": None if w is None else w.begins_with_retrieval(posture, result["neurons"]),
            "ceiling": plan_ceiling(inf["neurons"], posture, lc.planning.max_steps, self.out["replays"]),
        }  # fmt: skip

    def strategy_q(
        self, inf: dict[str, Any], mind: Mind, reward: Callable[[np.ndarray], float], variant: str, vc: LearnConfig,
        strategy: str, key: str, run_cycles: int, converged: bool, code: tuple[int, ...], curve_infant: bool,
    ) -> tuple[LinearQ, int, dict[str, Any], ReactiveRun | None]:  # fmt: skip
        """The Q a strategy is tested with, its cycles, its cost row and (a converged reactive run) the run."""
        cost: dict[str, Any] = {"infant": inf["infant"], "n_events": inf["n_events"], "variant": variant}
        cost.update(converged=converged, settled=converged and mind.settled(variant), strategy=strategy)
        c, reactive_run = run_cycles, None
        if strategy == "planning":
            q = mind.q(variant, key, vc)
            cost.update(cycles=c, physics_steps=0, actions=0, diverged=0, **mind.planning_cost(variant, key))
        elif converged:  # a converged reactive run replaces the cycles by its own
            trainer = self.world(mind, reward, TRAIN, *code, 0)
            reactive_run = train_reactive_converged(
                trainer, mind, variant, vc, task_rng(self.task, TRAIN, *code, 1), curve_infant
            )
            q, c = reactive_run.q, reactive_run.converged or vc.planning.cycles_converged
            spent = reactive_run.costs[c]  # it ran at least to c: to convergence, else the cap
            cost.update(cycles=c, settled=reactive_run.converged is not None, imagined=0, **spent)
            cost.update(diverged=reactive_run.diverged)
        else:
            t0, trainer = time.process_time(), self.world(mind, reward, TRAIN, *code, 0)
            q, diverged = train_reactive(trainer, mind, variant, vc, c, task_rng(self.task, TRAIN, *code, 1))
            cost.update(cycles=c, physics_steps=trainer.physics_steps, actions=trainer.actions, imagined=0)
            cost.update(cpu_s=time.process_time() - t0, diverged=diverged)
        return q, c, cost, reactive_run

    def infant(self, inf: dict[str, Any]) -> None:
        """Every variant, run and strategy of one infant, tested from both situations by both choices."""
        task, lc = self.task, self.lc
        mind = load_mind(task, f"infant-{inf['infant']:03d}", self.ds)
        reward = icub_goal(self.collect, self.camera, mind.layout, lc.goal.fraction)
        curve_infant = task.curve and task.curve_n_events > 0 and inf["n_events"] == task.curve_n_events
        for v, (variant, vc) in enumerate((name, variant_config(lc, name)) for name in lc.variants):
            reactive_run = None
            for run_cycles, key, converged in mind.runs(variant, vc.planning.cycles_converged):
                for strategy in task.strategies:
                    reactive_converged = variant in task.reactive_converged and (curve_infant or task.reactive_converged_all)
                    if strategy == "reactive" and converged and not reactive_converged:
                        continue  # this variant's (infant's) reactive strategy trains the fixed numbers of cycles only
                    code = (inf["infant"], v, 0 if converged else run_cycles, STRATEGY_CODE[strategy])
                    q, c, cost, run = self.strategy_q(
                        inf, mind, reward, variant, vc, strategy, key, run_cycles, converged, code, curve_infant
                    )  # fmt: skip
                    reactive_run = run or reactive_run
                    self.out["costs"].append(cost)
                    for k, (situation, posture) in enumerate(SITUATIONS.items()):
                        for h, choice in enumerate(CHOICES):
                            traced = inf["infant"] in task.recorded and c == lc.planning.cycles and not converged
                            traced = traced and v == 0 and choice == "softmax"
                            row = self.test(inf, mind, reward, q, vc, variant, choice, (TEST, *code, k, h), traced,
                                            f"{strategy}_{situation}", situation, posture)  # fmt: skip
                            self.out["rows"].append(row | {"converged": converged, "cycles": c, "strategy": strategy})
                            if curve_infant and converged and choice == "greedy":
                                spent = {k: cost.get(k, 0) for k in ("physics_steps", "imagined", "cpu_s")}
                                self.out["curves"].append(row | {"cycles": c, "converged": True, "strategy": strategy, **spent})
            if curve_infant:
                self.curve(inf, mind, reward, v, variant, vc, reactive_run)

    def curve(
        self, inf: dict[str, Any], mind: Mind, reward: Callable[[np.ndarray], float], v: int, variant: str, vc: LearnConfig,
        reactive_run: ReactiveRun | None,
    ) -> None:  # fmt: skip
        """The learning curve: greedy tests at every checkpoint of the converged runs."""
        for strategy in self.task.strategies:
            if strategy == "planning":
                points = {c: mind.q(variant, f"curve_{c}", vc) for c in curve_checkpoints(vc)}
                spent = {c: mind.planning_cost(variant, f"curve_{c}") | {"physics_steps": 0} for c in points}
            elif reactive_run is not None:
                points = {c: linear_q(wc, vc) for c, wc in reactive_run.checkpoints.items()}
                spent = {c: {"physics_steps": reactive_run.costs[c]["physics_steps"], "imagined": 0,
                             "cpu_s": reactive_run.costs[c]["cpu_s"]} for c in points}  # fmt: skip
            else:
                continue
            for c, q in points.items():
                for k, (situation, posture) in enumerate(SITUATIONS.items()):
                    code = (CURVE, inf["infant"], v, c, STRATEGY_CODE[strategy], k)
                    row = self.test(inf, mind, reward, q, vc, variant, "greedy", code, False, "", situation, posture)
                    self.out["curves"].append(row | {"cycles": c, "converged": False, "strategy": strategy, **spent[c]})
