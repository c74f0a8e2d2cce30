"""mindseye evaluate on small real collections of both scenes, after collect and learn."""

from __future__ import annotations

import json
import re
import subprocess

import numpy as np
import pyarrow.parquet as pq
import pytest
import rerun as rr
from support import blueprint_containers, blueprint_views, query_matches, small_pipeline

from mindseye.cli import main
from mindseye.collect.sim.fetch_sort import FetchScene
from mindseye.collect.sim.icub_tool import ICubToolScene
from mindseye.config.learn import ImageryConfig, LearnConfig
from mindseye.dataset.reader import Dataset
from mindseye.evaluate.fetch_replays import replay_actions
from mindseye.evaluate.fetch_tests import logged_test_tasks
from mindseye.evaluate.icub_replays import plan_ceiling, replay_skills
from mindseye.evaluate.mind import EvalTask, load_mind
from mindseye.evaluate.view import rerun_command
from mindseye.evaluate.worlds import FetchWorld, ICubWorld
from mindseye.learn.goal import fetch_goal
from mindseye.learn.imagery import make_imagery
from mindseye.learn.imagined_world import Layout, PlanningWorld
from mindseye.learn.transitions import icub_transitions
from mindseye.scenes.icub_figures import retrievals
from mindseye.vocab import ACTIONS, SITUATIONS

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def evaluated(tmp_path_factory):
    extra = {
        "collect.fetch_sort.test_positions": 2,
        "learn.planning.cycles_converged": 20,
        "evaluate.run": "small",
        "evaluate.replay_tasks": 1,  # the robot's first test task's actions replayed (72 starts and actions)
    }
    return small_pipeline(tmp_path_factory.mktemp("evaluate"), ["run"], main, extra)


def test_one_row_per_test_of_every_infant_strategy_situation_and_robot_task(evaluated):
    data, _, _ = evaluated
    rows = pq.read_table(data / "results" / "small" / "results.parquet").to_pylist()
    infants = Dataset(data / "icub_tool").table("infants")
    tool = [r for r in rows if r["experiment"] == "tool_use"]
    # per variant: 10 cycles (no 6-event infant: no hypothesis 2) with both strategies, and the planning
    # strategy trained to convergence (the reactive one too for `ours` on the infants of the largest
    # n_events group, evaluate.reactive_converged); each tested from both situations with both choices
    situations = ("tool_behind_toy", "tool_far_from_toy")
    top = max(i["n_events"] for i in infants)
    for inf in infants:
        runs = {"paper": [(False, "reactive"), (False, "planning"), (True, "planning")]}
        runs["ours"] = [*runs["paper"], *([(True, "reactive")] if inf["n_events"] == top else [])]
        expected = {(v, h, c, s, p) for v in runs for h in ("softmax", "greedy") for c, s in runs[v] for p in situations}
        mine = [r for r in tool if r["infant"] == inf["infant"]]
        assert len(mine) == len(expected)
        assert {(r["variant"], r["choice"], r["converged"], r["strategy"], r["situation"]) for r in mine} == expected
    assert {r["cycles"] for r in tool if not r["converged"]} == {10}
    assert all(1 <= r["cycles"] <= 20 for r in tool if r["converged"])  # where it settled, at most the cap
    for r in tool:  # a converged planning row's cycles are its own run's, whatever the reactive one took
        if r["converged"] and r["strategy"] == "planning":
            card = json.loads((data / "models" / "icub_tool" / f"infant-{r['infant']:03d}" / "card.json").read_text())
            assert r["cycles"] == (card["variants"][r["variant"]]["converged"] or 20)
    for r in tool:
        own = next(i for i in infants if i["infant"] == r["infant"])
        assert set(r["neurons"]) <= set(own["neurons"])  # only its own skills are ever played
        assert r["steps"] == len(r["actions"]) <= 3 and not r["failed"]
        assert r["possible"] in (True, False)
    # plan_possible: the test's played skills begin with what the log shows retrieving from its posture
    ds = Dataset(data / "icub_tool")
    worlds = {w.infant: w for w in retrievals(ds.rows, ds.table("skills"), infants)}
    for r in tool:
        assert r["plan_possible"] == worlds[r["infant"]].begins_with_retrieval(SITUATIONS[r["situation"]], r["neurons"])
    sorting = [r for r in rows if r["experiment"] == "sorting"]
    fixed = sorted((r["variant"], r["choice"], r["task"]) for r in sorting if not r["converged"])
    assert fixed == sorted((v, h, t) for v in ("paper", "ours") for h in ("softmax", "greedy") for t in (0, 1))
    assert {r["cycles"] for r in sorting if not r["converged"]} == {10}
    assert len([r for r in sorting if r["converged"]]) == 8
    assert all(len(r["activation_init"]) == 8 and np.isfinite(r["activation_init"]).all() for r in sorting)
    assert all(r["possible"] in (True, False) for r in sorting)  # from the task's logged X>M pairs


def test_every_skill_is_replayed_from_every_posture_beside_its_logged_repeats(evaluated):
    data, _, _ = evaluated
    replays = pq.read_table(data / "results" / "small" / "replays.parquet").to_pylist()
    replays = [r for r in replays if r["experiment"] == "tool_use"]
    ds = Dataset(data / "icub_tool")
    skills = {(s["individual"], s["neuron"]): s["event"] for s in ds.table("skills")}
    plans, replays = [r for r in replays if r["second"] >= 0], [r for r in replays if r["second"] == -1]
    assert sorted((r["individual"], r["neuron"], r["posture"]) for r in replays) == sorted(
        (i, n, p) for (i, n) in skills for p in ("tool_behind_toy", "small_gap", "large_gap", "larger_gap")
    )
    for r in replays:
        assert r["event"] == skills[(r["individual"], r["neuron"])] and r["replays"] == 5
        logged = [
            x
            for x in ds.rows
            if x["phase"] == "experience"
            and x["chain_parent"] == -1
            and (x["neuron"], x["posture"]) == (r["neuron"], r["posture"])
        ]
        assert r["logged_repeats"] == len(logged) == 2 and r["logged_retrieved"] == sum(x["toy_in_reach"] for x in logged)
        assert 0 <= r["replays_retrieved"] <= 5
        # the imagery of the infant that owns every skill, from that posture: a probability, and the
        # single-repeat recall's 0 or 1
        assert 0.0 <= r["imagined_goal"] <= 1.0 and r["recall_goal"] in (0.0, 1.0)
    # every two-skill plan that retrieved the toy in a logged repeat, from the test situations
    by_id = {x["episode_id"]: x for x in ds.rows if x["phase"] == "experience" and not x["failed"]}
    expected = {
        (first["individual"], first["neuron"], x["neuron"], first["posture"])
        for x in by_id.values()
        if (first := by_id.get(x["chain_parent"])) and x["toy_in_reach"] and first["posture"] in SITUATIONS.values()
    }
    assert {(r["individual"], r["neuron"], r["second"], r["posture"]) for r in plans} == expected
    assert len(plans) == len(expected) and all(r["replays"] == 5 and 0 <= r["replays_retrieved"] <= 5 for r in plans)
    # each tool-use test's ceiling: its infant's best logged plan's replay rate
    rows = pq.read_table(data / "results" / "small" / "results.parquet").to_pylist()
    infants = {i["infant"]: i for i in ds.table("infants")}
    for r in (r for r in rows if r["experiment"] == "tool_use"):
        own = infants[r["infant"]]
        mine = [x for x in replays + plans if x["individual"] == own["individual"]]
        assert r["ceiling"] == plan_ceiling(own["neurons"], SITUATIONS[r["situation"]], 3, mine)
        assert 0.0 <= r["ceiling"] <= 1.0
    report = (data / "results" / "small" / "report.md").read_text()
    assert "### Success against the noise-limited ceiling" in report
    assert "### What one skill does: the logged experience against the simulator" in report
    assert "### The imagery's calibration" in report and (data / "results" / "small" / "reliability.png").is_file()
    assert "### Imagined against real success" in report and "| ours | tool behind toy | 2 |" in report
    assert (
        "![imagery examples](imagery_examples.png)" in report and (data / "results" / "small" / "imagery_examples.png").is_file()
    )


def test_a_logged_two_skill_retrieval_is_replayed_as_one_plan(evaluated):
    """A chain the log shows retrieving from a test situation is replayed as its two skills in a row,
    the second from where the first left the arm and the toy: without motor noise every replay is
    the same, and it is what playing the two skills once in the simulator gives."""
    data, _, _ = evaluated
    ds = Dataset(data / "icub_tool")
    by_id = {x["episode_id"]: x for x in ds.rows}
    second = next(
        x for x in ds.rows
        if x["phase"] == "experience" and not x["failed"] and x["chain_parent"] in by_id
        and by_id[x["chain_parent"]]["posture"] == SITUATIONS["tool_far_from_toy"]
    )  # fmt: skip
    first = by_id[second["chain_parent"]]
    second["toy_in_reach"] = True  # the log now says this plan retrieved the toy once
    skills = [s for s in ds.table("skills") if s["individual"] == first["individual"]]
    thetas = {int(s["neuron"]): np.asarray(s["dmp_params"], float) for s in skills}
    events = {int(s["neuron"]): s["event"] for s in skills}
    task = EvalTask("icub_tool", "icub_tool", data / "icub_tool", data / "models", first["individual"], 0, LearnConfig(),
                    ("planning",), False, frozenset(), replays=2)  # fmt: skip
    collect = ds.config.collect
    scene = ICubToolScene(collect.icub_tool)
    try:
        rows = replay_skills(task, ds, scene, thetas, events, plans=True)
        plan = next(
            r for r in rows if (r["neuron"], r["second"], r["posture"]) == (first["neuron"], second["neuron"], first["posture"])
        )
        assert plan["logged_retrieved"] >= 1 and plan["replays"] == 2 and plan["replays_retrieved"] in (0, 2)
        assert not [r for r in rows if r["second"] >= 0 and r["logged_retrieved"] == 0]  # only logged retrievals
        world = ICubWorld(scene, collect, thetas, Layout(2, 4, 4), lambda _: 0.0)
        world.reset(first["posture"])
        once = world.play(thetas[first["neuron"]]) and world.play(thetas[second["neuron"]]) and scene.toy_in_reach()
        assert plan["replays_retrieved"] == 2 * bool(once)
    finally:
        scene.close()


def test_every_action_of_the_first_robots_is_replayed_from_its_test_starts(evaluated):
    """Experiment 2's calibration rows: from the first test task's start and from where each first
    action left the robot, every action replayed 5 times, beside the imagery's probability."""
    data, _, _ = evaluated
    rows = [r for r in pq.read_table(data / "results" / "small" / "replays.parquet").to_pylist() if r["experiment"] == "sorting"]
    first_task = logged_test_tasks(Dataset(data / "fetch_sort"), 0)[0]
    assert {(r["individual"], r["task"], r["color"]) for r in rows} == {(0, first_task["task"], first_task["color"])}
    assert sorted((r["first"], r["action"]) for r in rows) == [(f, a) for f in range(-1, 8) for a in range(8)]
    for r in rows:
        assert r["replays"] == 5 and 0 <= r["replays_retrieved"] <= 5
        assert 0.0 <= r["imagined_goal"] <= 1.0 and r["recall_goal"] in (0.0, 1.0)
    assert any(r["replays_retrieved"] for r in rows)  # some actions do sort the object
    report = (data / "results" / "small" / "report.md").read_text()
    assert "### The imagery's calibration: sorting" in report and "(72 pairs, 360 replays)" in report
    assert (data / "results" / "small" / "reliability_sorting.png").is_file()


def test_a_fetch_action_replayed_from_a_snapshot_is_the_same_play(evaluated):
    """Without noise, an action played again from a restored snapshot gives the same situation to the
    bit, and :func:`replay_actions` then counts all replays or none."""
    from mindseye.config.pipeline import load_pipeline

    data, path, sets = evaluated
    learn = load_pipeline(path, overrides=sets[1::2]).config.learn  # the models' own learn configuration
    ds = Dataset(data / "fetch_sort")
    collect = ds.config.collect
    t = logged_test_tasks(ds, 0)[0]
    task = EvalTask("fetch_sort", "fetch_sort", data / "fetch_sort", data / "models" / "fetch_sort", 0, 0, learn,
                    ("planning",), False, frozenset(), replays=2)  # fmt: skip
    mind = load_mind(task, "robot-000", ds)
    scene = FetchScene(collect.fetch_sort.scene)
    try:
        reward = fetch_goal(collect, scene.camera_model(), mind.layout, 0.5, 0.15)
        world = FetchWorld(scene, collect, mind.layout, reward)
        start = world.reset(t["color"], np.array([t["x"], t["y"]]))
        snap = world.snapshot()
        after_first, _ = world.step(start, ACTIONS.index("AC"))
        again = world.snapshot()
        plays = []
        for _ in range(2):
            world.restore(again)
            plays.append(world.step(after_first, ACTIONS.index("PL")))
        assert plays[0][0].tobytes() == plays[1][0].tobytes() and plays[0][1] == plays[1][1]
        world.restore(snap)
        assert world.step(start, ACTIONS.index("AC"))[0].tobytes() == after_first.tobytes()
        rows = replay_actions(task, lambda rng: FetchWorld(scene, collect, mind.layout, reward, rng), mind, [t], reward)
        assert len(rows) == 72 and all(r["replays_retrieved"] in (0, 2) for r in rows)
    finally:
        scene.close()


def test_learning_curves_test_every_checkpoint_within_the_cap(evaluated):
    """Greedy tests at the checkpoints 1, 2, 5, 10, 20 (the test's cap is 20) and at convergence:
    experiment 1's largest n_events group, planning for both variants and reactive for `ours`, with the
    training's cost so far (reactive: simulator steps that grow along the curve); experiment 2's robots."""
    data, _, _ = evaluated
    curves = pq.read_table(data / "results" / "small" / "curves.parquet").to_pylist()
    infants = Dataset(data / "icub_tool").table("infants")
    top = max(i["n_events"] for i in infants)
    oldest = {i["infant"] for i in infants if i["n_events"] == top}
    tool = [r for r in curves if r["experiment"] == "tool_use"]
    assert {r["infant"] for r in tool} == oldest and {r["choice"] for r in curves} == {"greedy"}
    lines = {("paper", "planning"), ("ours", "planning"), ("ours", "reactive")}
    assert {(r["variant"], r["strategy"]) for r in tool} == lines
    for variant, strategy in lines:
        mine = [r for r in tool if (r["variant"], r["strategy"]) == (variant, strategy)]
        fixed = sorted({r["cycles"] for r in mine if not r["converged"]})
        assert fixed == [1, 2, 5, 10, 20] and len(mine) == len(oldest) * 2 * 6  # two situations, five points + converged
        if strategy == "reactive":
            for i in oldest:
                steps = [next(r["physics_steps"] for r in mine if r["infant"] == i and r["cycles"] == c) for c in fixed]
                assert all(a < b for a, b in zip(steps, steps[1:]))  # the cost of each checkpoint is cumulative
        else:
            assert all(r["physics_steps"] == 0 and r["imagined"] > 0 for r in mine)
    sorting = [r for r in curves if r["experiment"] == "sorting"]
    robots = {r["individual"] for r in Dataset(data / "fetch_sort").rows}
    assert {r["robot"] for r in sorting} == robots  # fewer than evaluate.curve_robots
    assert sorted({r["cycles"] for r in sorting if not r["converged"]}) == [1, 2, 5, 10, 20]


def test_reactive_training_costs_simulator_steps_and_planning_none(evaluated):
    data, _, _ = evaluated
    costs = pq.read_table(data / "results" / "small" / "costs.parquet").to_pylist()
    reactive = [c for c in costs if c["strategy"] == "reactive"]
    planning = [c for c in costs if c["strategy"] == "planning"]
    assert reactive and all(c["physics_steps"] > 0 and c["actions"] >= 20 and c["imagined"] == 0 for c in reactive)
    assert planning and all(c["physics_steps"] == 0 and c["imagined"] >= 20 for c in planning)  # 10 cycles x 2 starts


def test_report_plots_and_a_recording_rerun_accepts(evaluated):
    data, _, _ = evaluated
    out = data / "results" / "small"
    report = (out / "report.md").read_text()
    for variant in ("paper", "ours"):  # both variants' sections, in the configured order
        assert f"## Experiment 1: tool use (iCub, sections 4.6-4.7), variant `{variant}`" in report
        assert f"## Experiment 2: object classification (Fetch, section 5.5), variant `{variant}`" in report
        for png in ("fig7_skills", "robot_rates", "fig12_pmc"):
            assert f"]({png}_{variant}.png)" in report and (out / f"{png}_{variant}.png").stat().st_size > 1000
    assert report.index("variant `paper`") < report.index("variant `ours`")
    assert "## Trained to convergence" in report and "| tool_use | ours | reactive | greedy |" in report
    assert "## Learning curves" in report and (out / "learning_curves.png").stat().st_size > 1000
    assert "| 14 | 2 | tool behind toy |" in report and "## Resolved configuration" in report
    done = subprocess.run([rerun_command(), "rrd", "verify", str(out / "recording.rrd")], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    entities = {chunk.entity_path for chunk in rr.chunk.RrdReader(out / "recording.rrd").stream()}
    parts = ("camera/image", "camera/imagined", "camera/real", "pc_map", "imagined", "real_next", "pmc", "choice")
    for strategy in ("reactive", "planning"):
        for situation in ("tool_behind_toy", "tool_far_from_toy"):
            test = f"/tool_use/infant-000/{strategy}_{situation}"
            assert {f"{test}/{part}" for part in parts} <= entities
    assert {"/sorting/robot-000/task-00-red/camera/image", "/sorting/robot-000/q"} <= entities
    for figure in ("fig7_skills_ours", "learning_curves", "reliability", "imagery_examples"):  # ours: the project's model
        assert f"/tool_use/overview/{figure}" in entities
    assert {"/tool_use/overview/summary", "/sorting/overview/summary", "/sorting/overview/robot_rates_ours"} <= entities
    assert "| chose a possible plan | its success [95 %] |" in report


def test_the_recording_opens_on_overviews_with_their_data_and_names_the_tests_tabs(evaluated):
    """Every overview view shows static data (so whatever timeline is active), every other view data
    on the timeline the blueprint opens on; the tests' tabs are grouped by age (experiment 1) and
    robot (experiment 2) and named by situation, strategy and individual."""
    data, _, _ = evaluated
    path = data / "results" / "small" / "recording.rrd"
    (store,) = rr.chunk.RrdReader(path).blueprints()
    rows: dict[str, list[dict]] = {}
    for chunk in rr.chunk.RrdReader(path).stream():
        rows.setdefault(chunk.entity_path.lstrip("/"), []).extend(chunk.to_record_batch().to_pylist())
    views = blueprint_views(path, store)
    overview = [v for v in views if "/overview/" in v[1]]
    assert {o for _, o, _ in overview} >= {"tool_use/overview/summary", "sorting/overview/summary"}
    for kind, origin, queries in views:
        shown = [e for e in rows if any(query_matches(q, e) for q in queries)]
        assert shown, f"the {kind} view at {origin} shows nothing"
        static = any("test_step" not in r and "sim_time" not in r for e in shown for r in rows[e])
        on_step = any("test_step" in r for e in shown for r in rows[e])
        assert static if "/overview/" in origin else (static or on_step), f"the {kind} view at {origin} opens empty"
    containers = {c["entity"].lstrip("/"): c for c in blueprint_containers(path, store)}
    names = [c["display_name"][0] for c in containers.values() if c.get("display_name")]
    for experiment in ("tool_use", "sorting"):  # its tab opens on its overview, the first of its tabs
        (tab,) = [c for c in containers.values() if c.get("display_name") == [experiment]]
        first = containers[tab["contents"][0]]
        assert first["display_name"] == ["overview"] and tab["active_tab"] == tab["contents"][:1]
    tests = [n for n in names if "infant" in n and "·" in n]
    assert tests and all(any(s in n for s in ("tool behind", "tool far")) for n in tests)
    assert all(any(s in n for s in ("planning", "reactive")) for n in tests)
    assert any(re.fullmatch(r"\d+ months \(\d events, \d+ skills\)", n) for n in names)  # the age groups
    assert any(n.startswith("robot-") for n in names) and any(n.startswith("task ") for n in names)


def test_the_same_config_gives_the_same_results_on_one_worker_without_replays_or_curves(evaluated):
    # (the models were learned on two workers: a learn setting that names no model property, such
    # as its workers, does not make them another configuration's)
    # Every purpose draws from its own stream (mindseye.runtime.seeds), so the tests' rows depend neither on
    # the workers nor on whether the replays and learning curves ran beside them; only the reactive
    # strategy's converged training, which runs on the curve's infants, goes with the curves.
    data, path, sets = evaluated
    first = pq.read_table(data / "results" / "small" / "results.parquet").to_pylist()
    lighter = ["--set", "evaluate.workers=1", "--set", "learn.workers=1", "--set", "evaluate.replays=0"]
    lighter += ["--set", "evaluate.curves=false"]
    assert main(["evaluate", "--config", str(path), *sets, *lighter, "--set", "evaluate.run=again"]) == 0
    assert not (data / "results" / "again" / "replays.parquet").exists()
    with_curves = [r for r in first if r["experiment"] == "tool_use" and r["strategy"] == "reactive" and r["converged"]]
    assert with_curves
    again = pq.read_table(data / "results" / "again" / "results.parquet").to_pylist()
    assert all(r["ceiling"] is None for r in again if r["experiment"] == "tool_use")  # no replays: no ceiling
    unreplayed = [r | {"ceiling": None} if r["experiment"] == "tool_use" else r for r in first if r not in with_curves]
    assert again == unreplayed


def test_models_of_another_learn_config_are_refused(evaluated, capsys):
    data, path, sets = evaluated
    assert main(["evaluate", "--config", str(path), *sets, "--set", "learn.q.gamma=0.5", "--set", "evaluate.run=other"]) == 1
    assert "trained with another learn configuration" in capsys.readouterr().err
    assert not (data / "results" / "other").exists()


def test_reactive_and_planning_worlds_agree_where_the_imagery_is_exact(evaluated):
    """A logged experience transition replayed in the simulator (its logged, noisy DMP parameters,
    no new noise) gives the logged next situation, which is what an imagery holding exactly that
    transition imagines."""
    data, _, _ = evaluated
    ds = Dataset(data / "icub_tool")
    collect = ds.config.collect
    row = next(r for r in ds.rows if r["phase"] == "experience" and r["chain_parent"] == -1 and r["detected_event"] != "none")
    ep = ds.episode(row["episode_id"])
    theta = np.asarray(ep.record("action")["theta"], float)
    tr = icub_transitions(ds, row["individual"], 32, 24)
    k = int(np.flatnonzero(tr.episode_id == row["episode_id"])[0])
    before, after, neuron = tr.before[k], tr.after[k], int(tr.action[k])
    # carry "after": the one transition's next map carried by a zero shift is that map exactly (the
    # default rigid carry would shift the situation's own map, exact only to the map's cells)
    exact = ImageryConfig(carry="after")
    imagery = make_imagery(collect.exploration.n_neurons, tr.layout, exact).fit(before[None], [neuron], after[None])
    imagined, _ = PlanningWorld(imagery, lambda s: 0.0).step(before, neuron)
    scene = ICubToolScene(collect.icub_tool)
    try:
        world = ICubWorld(scene, collect, {neuron: theta}, tr.layout, lambda s: 0.0, rng=None)
        start = world.reset(row["posture"])
        real, _ = world.step(start, neuron)
    finally:
        scene.close()
    np.testing.assert_array_equal(start, before)
    np.testing.assert_array_equal(real, after)
    np.testing.assert_array_equal(imagined, real)
    assert after.sum() > 0


def test_view_without_a_display_prints_the_command(evaluated, monkeypatch, capsys):
    data, path, _ = evaluated
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["view", "--config", str(path)]) == 0
    out = capsys.readouterr().out
    assert "no display here" in out and str(data / "results") in out and out.strip().endswith("recording.rrd")


def test_view_names_a_missing_recording(evaluated, tmp_path, capsys):
    _, path, _ = evaluated
    assert main(["view", str(tmp_path / "none.rrd"), "--config", str(path)]) == 1
    assert f"{tmp_path / 'none.rrd'}: no such recording" in capsys.readouterr().err


def test_evaluate_leaves_no_partial_folder(evaluated):
    data, _, _ = evaluated
    finished = sorted(p.name for p in (data / "results").iterdir())
    assert finished and not [name for name in finished if name.endswith(".partial")]  # renamed when complete
    assert all((data / "results" / name / "report.md").is_file() for name in finished)
