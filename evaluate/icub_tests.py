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
from typing import Any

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
from mindseye.evaluate.reactive import curve_checkpoints, train_reactive, train_reactive_converged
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
    actions, goal_seen, error = run_test(tester, mind, q, start, vc, rng, Observer(tester, mind, trace, q), variant, choice)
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
        "goal_imagined": imagined_plan_goal(mind, start, actions, tester.reward),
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
        return ICubWorld(scene, collect, thetas, mind.layout, reward, task_rng(task, *key) if task.motor_noise else None)

    try:
        if task.replays:
            full = max(infants, key=lambda r: (r["n_events"], len(r["neurons"])), default=None)
            owner = load_mind(task, f"infant-{full['infant']:03d}", ds) if full else None
            goal = icub_goal(collect, camera, owner.layout, lc.goal.fraction) if owner else None
            out["replays"] = replay_skills(task, ds, scene, thetas, events, owner, goal, lc.planning.max_steps >= 2)
        for inf in infants:
            mind = load_mind(task, f"infant-{inf['infant']:03d}", ds)
            reward = icub_goal(collect, camera, mind.layout, lc.goal.fraction)
            labels = [f"{n}:{events.get(n, '-')}" for n in range(len(mind.allowed))]
            w = possible.get(inf["infant"])
            head = {"experiment": "tool_use", "individual": task.individual, "infant": inf["infant"], "n_events": inf["n_events"]}

            def test(q: LinearQ, vc: LearnConfig, variant: str, choice: str, key: tuple[int, ...], traced: bool, name: str,
                     situation: str, posture: str, mind=mind, reward=reward, labels=labels, head=head, w=w, inf=inf):  # fmt: skip
                strategy = name.removesuffix(f"_{situation}")
                group = f"{age_of_events(inf['n_events'])} months ({inf['n_events']} events, {len(inf['neurons'])} skills)"
                title = f"{_SITUATION_TABS[situation]} · {strategy} · infant {inf['infant']}"
                result = icub_test(
                    world(mind, reward, *key, 0), mind, q, posture, vc, variant, choice, task_rng(task, *key, 1),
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
                        code = (inf["infant"], v, 0 if converged else c, STRATEGY_CODE[strategy])
                        cost = {"infant": inf["infant"], "n_events": inf["n_events"], "variant": variant}
                        cost.update(converged=converged, settled=converged and mind.settled(variant), strategy=strategy)
                        if strategy == "planning":
                            q = mind.q(variant, key, vc)
                            cost.update(cycles=c, physics_steps=0, actions=0, diverged=0, **mind.planning_cost(variant, key))
                        elif converged:
                            trainer = world(mind, reward, TRAIN, *code, 0)
                            reactive_run = train_reactive_converged(
                                trainer, mind, variant, vc, task_rng(task, TRAIN, *code, 1), curve_infant
                            )  # fmt: skip
                            q, c = reactive_run.q, reactive_run.converged or vc.planning.cycles_converged
                            spent = reactive_run.costs[c]  # it ran at least to c: to convergence, else the cap
                            cost.update(cycles=c, settled=reactive_run.converged is not None, imagined=0, **spent)
                            cost.update(diverged=reactive_run.diverged)
                        else:
                            t0, trainer = time.process_time(), world(mind, reward, TRAIN, *code, 0)
                            q, diverged = train_reactive(trainer, mind, variant, vc, c, task_rng(task, TRAIN, *code, 1))
                            cost.update(cycles=c, physics_steps=trainer.physics_steps, actions=trainer.actions, imagined=0)
                            cost.update(cpu_s=time.process_time() - t0, diverged=diverged)
                        out["costs"].append(cost)
                        for k, (situation, posture) in enumerate(SITUATIONS.items()):
                            for h, choice in enumerate(CHOICES):
                                traced = inf["infant"] in task.recorded and c == lc.planning.cycles and not converged
                                traced = traced and v == 0 and choice == "softmax"
                                row = test(q, vc, variant, choice, (TEST, *code, k, h), traced, f"{strategy}_{situation}",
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
                            row = test(q, vc, variant, "greedy", code, False, "", situation, posture)
                            out["curves"].append(row | {"cycles": c, "converged": False, "strategy": strategy, **spent[c]})
    finally:
        scene.close()
    return out
