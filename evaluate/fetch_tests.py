"""Experiment 2's worker task (section 5.5): one Fetch robot's planning Q (``cycles`` and
``cycles_converged``) tested on its 10 test tasks, read from the dataset's test episodes (the
positions and colours the collect stage drew for that robot), in the simulator (:func:`run_fetch`)."""

from __future__ import annotations

from typing import Any, cast

import numpy as np

from mindseye.collect.sim.fetch_sort import FetchScene
from mindseye.config.learn import LearnConfig, variant_config
from mindseye.dataset.reader import Dataset
from mindseye.errors import DatasetError
from mindseye.evaluate.fetch_replays import replay_actions
from mindseye.evaluate.judge import fetch_sorted
from mindseye.evaluate.mind import (
    CHOICES,
    CURVE,
    TEST,
    EvalTask,
    Mind,
    Observer,
    Trace,
    imagined_plan_goal,
    load_mind,
    run_test,
    task_rng,
)  # fmt: skip
from mindseye.evaluate.reactive import curve_checkpoints
from mindseye.evaluate.worlds import FetchWorld
from mindseye.learn.goal import fetch_goal
from mindseye.learn.qlearning import LinearQ
from mindseye.scenes.fetch_figures import sorting_possible
from mindseye.vocab import ACTIONS

__all__ = ["fetch_test", "logged_test_tasks", "run_fetch"]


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


def fetch_test(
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
    observer = Observer(tester, mind, trace, q)
    actions, goal_seen, error = run_test(tester, mind, q, start, vc, rng, observer, variant, choice)
    p1 = scene.object_pose().position
    judged = None
    if not error:
        frame = cast(np.ndarray, tester.frame)  # the frame the world saw last (reset and every step see one)
        judged = fetch_sorted(p0, p1, frame, out["camera"], t["color"], f, tester.cfg.pc_map, side_offset)
    first = observer.first if observer.first is not None else np.full(len(ACTIONS), np.nan)
    return {
        "task": t["task"],
        "color": t["color"],
        "object_x": t["x"],
        "object_y": t["y"],
        "success": bool(judged and judged.physics),
        "success_camera": bool(judged and judged.camera),
        "goal_seen": bool(goal_seen),
        "goal_imagined": imagined_plan_goal(mind, start, actions, tester.reward),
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
    mind = load_mind(task, f"robot-{task.individual:03d}", ds)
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
        noise = task_rng(task, *key, 0) if task.motor_noise else None
        row = fetch_test(
            FetchWorld(scene, collect, mind.layout, reward, noise), mind, q, t, vc, variant, choice,
            task_rng(task, *key, 1), traced, out, lc.goal.side_offset,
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
                        row = test(q, vc, variant, choice, (TEST, *k), traced, t)
                        head = {"variant": variant, "choice": choice, "converged": converged, "cycles": c}
                        out["rows"].append(row | head)
                        if task.curve and converged and choice == "greedy":
                            spent = mind.planning_cost(variant, key) | {"physics_steps": 0}
                            out["curves"].append(row | head | {"strategy": "planning", **spent})
            if not task.curve:
                continue
            for c in curve_checkpoints(vc):  # the learning curve: greedy tests at every checkpoint
                q, spent = mind.q(variant, f"curve_{c}", vc), mind.planning_cost(variant, f"curve_{c}") | {"physics_steps": 0}
                for t in tasks:
                    row = test(q, vc, variant, "greedy", (CURVE, task.individual, v, c, t["task"]), False, t)
                    head = {"variant": variant, "choice": "greedy", "converged": False, "cycles": c}
                    out["curves"].append(row | head | {"strategy": "planning", **spent})
        if task.replays and task.replay_tasks:  # the imagery's calibration against the simulator
            out["replays"] = replay_actions(
                task, lambda rng: FetchWorld(scene, collect, mind.layout, reward, rng), mind, tasks[: task.replay_tasks], reward
            )
    finally:
        scene.close()
    return out
