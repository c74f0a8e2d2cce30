"""Fetch sensorimotor experience: action sequences from Init, one logged episode per action."""

from __future__ import annotations

import numpy as np
import pytest
from support import run_collect

from mindseye.dataset import Dataset
from mindseye.events import fetch_outcome as outcome_label
from mindseye.vocab import ACTIONS, BELIEFS, OUTCOMES


@pytest.mark.parametrize(
    ("after", "on_table", "label"),
    [
        ((0.8, 0.10), True, "moved_left"),
        ((0.8, -0.06), True, "moved_right"),
        ((0.9, 0.04), True, "pushed_forward"),  # 10 cm forward: no longer "not moved"
        ((0.7, -0.08), True, "pushed_back"),  # mostly back, though 8 cm to the right
        ((0.86, 0.06), True, "moved_left"),  # as far left as forward: sideways wins the tie
        ((0.84, -0.04), True, "not_moved"),  # below the threshold along both axes
        ((0.8, 0.3), False, "knocked_off"),
    ],
)
def test_outcome_labels(after, on_table, label):
    assert outcome_label(np.array([0.8, 0.0, 0.42]), np.array([*after, 0.42]), on_table, 0.05) == label


FETCH = ["collect.scenes=[fetch_sort]", "collect.workers=1", "collect.fetch_sort.test_positions=0"]


@pytest.fixture(scope="module")
def fetch_run(tmp_path_factory):
    (root,) = run_collect(
        tmp_path_factory.mktemp("fetch"),
        *FETCH,
        "collect.fetch_sort.scene.image_width=32",
        "collect.fetch_sort.scene.image_height=24",
        "collect.fetch_sort.random_sequences=1",
        "collect.fetch_sort.random_length=2",
        "collect.fetch_sort.exhaustive_depth=2",
    )
    return Dataset(root)


@pytest.mark.slow
def test_every_short_sequence_is_tried_once(fetch_run):
    rows = fetch_run.rows
    for color in ("red", "blue"):
        tree = [r for r in rows if r["color"] == color and r["phase"] == "exhaustive"]
        first = [r for r in tree if r["depth"] == 1]
        assert sorted(r["sequence"] for r in first) == sorted(ACTIONS) and all(r["belief"] == "Init" for r in first)
        second = [r for r in tree if r["depth"] == 2]
        assert len(second) == 8 * 8  # no object was knocked off by a single action here
        by_id = {r["episode_id"]: r for r in tree}
        for r in second:
            parent = by_id[r["parent_episode"]]
            assert r["sequence"] == f"{parent['sequence']}>{r['action']}"
            assert r["belief"] == parent["belief_after"] and r["belief"] in BELIEFS
    assert all(r["outcome"] in OUTCOMES for r in rows)
    assert {r["belief_after"] for r in rows if r["action"] in ("ML", "MR")} == {"N/A"}


@pytest.mark.slow
def test_both_sides_are_reached_for_both_colours(fetch_run):
    rows = fetch_run.rows
    for color, goal in (("red", "left"), ("blue", "right")):
        mine = [r for r in rows if r["color"] == color]
        assert {r["goal"] for r in mine} == {goal}
        assert "AR>ML" in {r["sequence"] for r in mine if r["outcome"] == "moved_left"}
        assert "AL>MR" in {r["sequence"] for r in mine if r["outcome"] == "moved_right"}
        assert all(r["goal_reached"] == (r["outcome"] == f"moved_{goal}") for r in mine)


@pytest.mark.slow
def test_steps_log_images_and_poses_before_and_after(fetch_run):
    row = next(r for r in fetch_run.rows if r["sequence"] == "AR>ML")
    ep = fetch_run.episode(row["episode_id"])
    assert ep.images.shape == (2, 24, 32, 3)
    assert set(ep.poses) == {"object", "gripper", "camera"} and ep.camera.width == 32
    moved = ep.poses["object"].position[1] - ep.poses["object"].position[0]
    assert moved[1] == pytest.approx(row["object_dy"]) and moved[1] > 0.05
    action = ep.records["action"][0]
    assert action["action"] == "ML" and action["belief_before"] == "AR" and action["reached"]


@pytest.mark.slow
def test_inspect_lists_the_sequences_per_colour_and_side(fetch_run):
    from mindseye.dataset.inspection import summarize

    text = summarize(fetch_run.root)
    lines = [line for line in text.splitlines() if line.startswith(("  red, centre", "  blue, centre"))]
    assert len(lines) == 2  # one per colour, whatever the placement noise of each trial
    red = next(line for line in lines if line.startswith("  red"))
    assert "left* <- " in red and "AR>ML" in red.split("left* <- ")[1].split(";")[0]
    assert "right <- " in red and "AL>MR" in red.split("right <- ")[1]


@pytest.mark.slow
def test_a_diverging_action_is_logged_as_failed(tmp_path, monkeypatch):
    from mindseye.collect.sim import fetch_sort as fetch_scene
    from mindseye.collect.sim.base import SimulationError

    def step(self, n=1):
        raise SimulationError("fetch_sort: non-finite state at t=0.000 s (the simulation diverged)")

    monkeypatch.setattr(fetch_scene.FetchScene, "step", step)
    (root,) = run_collect(
        tmp_path,
        *FETCH,
        "collect.fetch_sort.scene.image_width=16",
        "collect.fetch_sort.scene.image_height=16",
        "collect.fetch_sort.random_sequences=0",
        "collect.fetch_sort.exhaustive_depth=1",
    )
    rows = Dataset(root).rows
    assert len(rows) == 16 and all(r["failed"] and r["outcome"] == "failed" for r in rows)
    assert Dataset(root).episode(0).images.shape == (1, 16, 16, 3)  # the image before was kept


@pytest.mark.slow
def test_every_json_message_validates(fetch_run):
    from mindseye.dataset.validate import check_json

    checked, problems = check_json(fetch_run)
    assert problems == [] and checked["/outcome"] == len(fetch_run) and checked["/action"] == len(fetch_run)


# -- robots, test tasks and what the robot sees -----------------------------------------------


@pytest.fixture(scope="module")
def robots_run(tmp_path_factory):
    """Two robots, one action from Init per trial, two test tasks each, images large enough to see."""
    (root,) = run_collect(
        tmp_path_factory.mktemp("robots"),
        "collect.scenes=[fetch_sort]",
        "collect.workers=1",
        "collect.fetch_sort.robots=2",
        "collect.fetch_sort.exhaustive_depth=1",
        "collect.fetch_sort.random_sequences=1",
        "collect.fetch_sort.random_length=2",
        "collect.fetch_sort.test_positions=2",
        "collect.fetch_sort.scene.image_width=160",
        "collect.fetch_sort.scene.image_height=120",
    )
    return Dataset(root)


@pytest.mark.slow
def test_training_is_at_the_centre_and_tests_are_drawn_per_robot(robots_run):
    rows = robots_run.rows
    cfg = robots_run.config.collect.fetch_sort
    centre, half = np.array(cfg.scene.placement_center), np.array(cfg.scene.placement_half_extents)
    train = [r for r in rows if r["split"] == "train"]
    test = [r for r in rows if r["split"] == "test"]
    assert {r["test_task"] for r in train} == {-1} and len(train) == 2 * 2 * (8 + 2)  # robots x colours x (tree + random)
    placed = np.array([[r["object_x"], r["object_y"]] for r in train])
    assert np.abs(placed - centre).max() < 4 * cfg.placement_noise  # around the centre ...
    assert len({(r["individual"], r["object_x"]) for r in train}) == 2 * 2 * 2  # ... placed afresh for every trial
    assert {r["phase"] for r in test} == {"exhaustive"}
    # at each test task: every action from its start, then ML and MR after each that left the object on
    # the table (the X>M pairs: what was possible there)
    by_id = {r["episode_id"]: r for r in test}
    for i in (0, 1):
        for k in (0, 1):
            mine = [r for r in test if (r["individual"], r["test_task"]) == (i, k)]
            first = [r for r in mine if r["depth"] == 1]
            assert sorted(r["action"] for r in first) == sorted(ACTIONS)
            kept = {r["episode_id"] for r in first if not r["failed"] and r["outcome"] != "knocked_off"}
            second = [r for r in mine if r["depth"] == 2]
            assert sorted((r["parent_episode"], r["action"]) for r in second) == sorted(
                (e, m) for e in kept for m in ("ML", "MR")
            )
            assert all(r["sequence"] == f"{by_id[r['parent_episode']]['action']}>{r['action']}" for r in second)
    tasks = {(r["individual"], r["test_task"]): (r["color"], r["object_x"], r["object_y"]) for r in test}
    assert [tasks[(i, k)][0] for i in (0, 1) for k in (0, 1)] == ["red", "blue", "red", "blue"]  # colours alternate
    places = np.array([t[1:] for t in tasks.values()])
    assert (np.abs(places - centre) <= half).all()
    assert tasks[(0, 0)][1:] != tasks[(1, 0)][1:]  # each robot draws its own


@pytest.mark.slow
def test_robots_differ_by_experience(robots_run):
    """Same action from Init, two robots: different placements and motor noise, different targets sent."""
    first = {}
    for r in robots_run.rows:
        if r["split"] == "train" and r["phase"] == "exhaustive" and r["sequence"] == "AR" and r["color"] == "red":
            first[r["individual"]] = robots_run.episode(r["episode_id"]).record("action")["target"]
    assert set(first) == {0, 1}
    sent = np.array([first[0], first[1]])
    assert 1e-4 < np.linalg.norm(sent[0] - sent[1]) < 0.05


@pytest.mark.slow
def test_colour_and_place_are_perceived_and_can_be_perceived_again(robots_run):
    from mindseye.events import perceive_fetch
    from mindseye.scenes.fetch_figures import sorting_figures

    cfg = robots_run.config.collect
    rows = robots_run.rows
    assert all(r["detected_color"] == r["color"] for r in rows if r["depth"] == 1)  # Init shows the object
    figures = sorting_figures(rows, cfg.fetch_sort.moved_threshold, cfg.fetch_sort.locate_tolerance)
    assert figures.color_agreement.fraction == 1.0 and figures.nonmove_sideways.count == 0
    assert figures.visible_by_action["PC"].fraction == 1.0 and figures.visible_by_action["AC"].count == 0  # the hand covers it
    for row in rows[:6]:
        ep = robots_run.episode(row["episode_id"])
        again = perceive_fetch(ep.images[0], ep.images[-1], ep.camera, cfg.fetch_sort, cfg.pc_map)
        assert again.color == row["detected_color"]
        if again.after is None:
            assert np.isnan(row["seen_after_x"])
        else:
            np.testing.assert_allclose(again.after.xy, [row["seen_after_x"], row["seen_after_y"]])
