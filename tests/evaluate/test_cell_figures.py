"""The experiments' figures from hand-made per-test rows: cells, pairing, ages, costs, robots."""

from __future__ import annotations

import numpy as np
import pytest

from mindseye.evaluate.cell_figures import (
    age_of_cycles,
    age_of_events,
    converged_figures,
    cost_figures,
    judgement_agreement,
    replay_agreement,
    robot_figures,
    tool_use_figures,
)

H2 = (2, 4, 6, 8, 10)


def _row(infant, n_events, cycles, strategy, situation, success, possible=True, camera=None):
    return {
        "experiment": "tool_use",
        "infant": infant,
        "n_events": n_events,
        "cycles": cycles,
        "strategy": strategy,
        "situation": situation,
        "success": success,
        "success_camera": success if camera is None else camera,
        "possible": possible,
    }


def test_ages_follow_section_4_6():
    assert [age_of_events(n) for n in (2, 3, 4, 5, 6)] == [14, 16, 18, 20, 22]
    assert [age_of_cycles(c, H2) for c in H2] == [14, 16, 18, 20, 22]


def test_cells_pair_the_strategies_by_infant_and_split_the_hypotheses():
    rows = []
    # four 2-event infants: planning succeeds for 0, 1, 2; reactive for 0, 3
    for i, (p, r) in enumerate([(True, True), (True, False), (True, False), (False, True)]):
        rows += [_row(i, 2, 10, s, "tool_far_from_toy", ok, possible=i < 3) for s, ok in (("planning", p), ("reactive", r))]
    # a 6-event infant at 10 and 2 cycles: its 10-cycle rows count for both hypotheses
    rows += [_row(9, 6, 10, "planning", "tool_far_from_toy", True), _row(9, 6, 10, "reactive", "tool_far_from_toy", False)]
    rows += [_row(9, 6, 2, "planning", "tool_far_from_toy", False), _row(9, 6, 2, "reactive", "tool_far_from_toy", False)]
    rows.append({"experiment": "sorting", "robot": 0, "cycles": 10, "success": True})  # ignored
    cells = {(c.hypothesis, c.x): c for c in tool_use_figures(rows, 10, H2)}
    assert set(cells) == {("h1", 2), ("h1", 6), ("h2", 2), ("h2", 10)}
    c = cells[("h1", 2)]
    assert (c.rates["planning"].successes, c.rates["planning"].n) == (3, 4)
    assert (c.rates["reactive"].successes, c.rates["reactive"].n) == (2, 4)
    p = c.paired
    assert (p.both, p.only_a, p.only_b, p.neither) == (1, 2, 1, 0)  # a = planning, b = reactive
    assert p.difference == pytest.approx(0.25)
    assert c.possible == pytest.approx(0.75)  # infants 0-2 of 4


def test_converged_tests_split_the_choice_from_the_worlds_noise():
    # 5 converged greedy tests from behind: 4 chose a plan the log says retrieves, 3 of those succeeded;
    # the fifth chose another and failed. Infant 0 settled before the cap, infant 1 did not.
    plans = [(True, True), (True, True), (True, False), (True, True), (False, False)]
    rows = [
        _row(i % 2, 6, 12 + i, "planning", "tool_behind_toy", ok)
        | {"converged": True, "variant": "ours", "choice": "greedy", "plan_possible": chose}
        for i, (chose, ok) in enumerate(plans)
    ]
    rows.append(_row(0, 6, 10, "planning", "tool_behind_toy", True) | {"converged": False})  # not a converged test
    costs = [{"converged": True, "infant": i, "variant": "ours", "strategy": "planning", "settled": i == 0} for i in (0, 1)]
    (f,) = converged_figures(rows, costs)
    assert (f.success.successes, f.success.n) == (3, 5)
    assert f.planned == pytest.approx(0.8)
    assert (f.planned_success.successes, f.planned_success.n) == (3, 4)
    assert f.cycles == (12, 14, 16) and f.converged == pytest.approx(0.5)
    # rows without the column (a dataset evaluated before it existed, or the Fetch) say nothing
    (g,) = converged_figures([{k: v for k, v in r.items() if k != "plan_possible"} for r in rows], costs)
    assert g.planned is None and g.planned_success is None


def test_possible_is_counted_once_per_infant():
    rows = [_row(i, 3, 10, s, "tool_behind_toy", True, possible=(i == 0)) for i in range(4) for s in ("planning", "reactive")]
    (c,) = tool_use_figures(rows, 10, H2)
    assert c.possible == pytest.approx(0.25)
    assert c.age == 16 and c.camera["planning"].rate == 1.0


def test_costs_are_means_per_individual_at_the_asked_cycles():
    costs = [
        {"cycles": 10, "strategy": "reactive", "physics_steps": 100, "actions": 4, "imagined": 0, "cpu_s": 2.0},
        {"cycles": 10, "strategy": "reactive", "physics_steps": 300, "actions": 6, "imagined": 0, "cpu_s": 4.0},
        {"cycles": 10, "strategy": "planning", "physics_steps": 0, "actions": 0, "imagined": 50, "cpu_s": 0.01},
        {"cycles": 2, "strategy": "reactive", "physics_steps": 9, "actions": 1, "imagined": 0, "cpu_s": 1.0},
    ]
    out = cost_figures(costs, 10)
    assert out["reactive"] == {"physics_steps": 200.0, "actions": 5.0, "imagined": 0.0, "cpu_s": 3.0, "individuals": 2}
    assert out["planning"]["imagined"] == 50.0


def test_robot_figures_find_the_perfect_and_the_worst_robot():
    rows = []
    outcomes = {0: [True, False], 1: [True, True], 2: [False, False], 3: [True, True]}
    for robot, results in outcomes.items():
        for task, ok in enumerate(results):
            act = [float(robot), 0.0] if task == 0 else [9.0, 9.0]
            rows.append(
                {
                    "experiment": "sorting",
                    "robot": robot,
                    "cycles": 10,
                    "task": task,
                    "success": ok,
                    "success_camera": ok,
                    "activation_init": act,
                }
            )
    (f,) = robot_figures(rows)
    assert f.rates == {0: 0.5, 1: 1.0, 2: 0.0, 3: 1.0}
    assert (f.perfect.successes, f.perfect.n) == (2, 4)
    assert (f.tests.successes, f.tests.n) == (5, 8)
    assert f.proper == 1 and f.improper == 2
    np.testing.assert_array_equal(f.activation[3], [3.0, 0.0])  # from the first task


def test_judgement_agreement_counts_each_judge_against_the_physics():
    rows = [
        {
            "experiment": "sorting",
            "failed": False,
            "success": True,
            "goal_imagined": True,
            "goal_seen": True,
            "success_camera": True,
        },
        {
            "experiment": "sorting",
            "failed": False,
            "success": False,
            "goal_imagined": True,
            "goal_seen": False,
            "success_camera": False,
        },
        {
            "experiment": "sorting",
            "failed": False,
            "success": False,
            "goal_imagined": True,
            "goal_seen": True,
            "success_camera": False,
        },
        {
            "experiment": "sorting",
            "failed": True,
            "success": False,
            "goal_imagined": True,
            "goal_seen": True,
            "success_camera": True,
        },
        {
            "experiment": "tool_use",
            "failed": False,
            "success": True,
            "goal_imagined": False,
            "goal_seen": False,
            "success_camera": False,
        },
    ]
    a = judgement_agreement(rows, "sorting")
    assert a["tests"] == 3 and a["success"] == pytest.approx(1 / 3)
    assert a["goal_imagined_agrees"] == pytest.approx(1 / 3)
    assert a["goal_seen_agrees"] == pytest.approx(2 / 3)
    assert a["success_camera_agrees"] == 1.0
    assert judgement_agreement(rows, "nothing") == {}


def test_replay_agreement_compares_the_majority_of_logged_repeats_and_of_replays():
    def pair(logged, replayed):
        return {"logged_repeats": 3, "logged_retrieved": logged, "replays": 5, "replays_retrieved": replayed}

    replays = [pair(3, 5), pair(2, 3), pair(2, 2), pair(0, 0), pair(1, 3), {**pair(0, 0), "logged_repeats": 0}]
    a = replay_agreement(replays)  # the last pair was never logged: not compared
    assert a["pairs"] == 5 and a["retrieving_pairs"] == 3
    assert a["retrieving"] == pytest.approx(2 / 3) and a["failing"] == pytest.approx(1 / 2) and a["all"] == pytest.approx(3 / 5)
    assert replay_agreement([]) == {}


def test_the_calibration_is_the_brier_score_over_every_replay_and_its_reliability_bins():
    from mindseye.evaluate.cell_figures import calibration

    rows = [
        {"imagined_goal": 1.0, "replays": 5, "replays_retrieved": 5},  # sure and right: 0
        {"imagined_goal": 0.5, "replays": 4, "replays_retrieved": 1},  # 1 of 4: (1/4)^2 + 3/16 per replay
        {"imagined_goal": 0.0, "replays": 1, "replays_retrieved": 1},  # sure and wrong: 1
        {"imagined_goal": None, "replays": 5, "replays_retrieved": 0},  # not imagined: left out
    ]
    c = calibration(rows)
    assert (c.pairs, c.replays) == (3, 10)
    assert c.brier == pytest.approx((0 + 4 * (1 / 16 + 3 / 16) + 1) / 10)
    # bins of a fifth: 0.0 in the first, 0.5 in the third, 1.0 in the last
    assert c.bins == ((0.0, 1.0, 1), (0.5, 0.25, 4), (1.0, 1.0, 5))
    assert calibration(rows, "recall_goal") is None


def test_replay_agreement_compares_single_skills_only():
    one = {"logged_repeats": 3, "logged_retrieved": 3, "replays": 5, "replays_retrieved": 5, "second": -1}
    plan = {**one, "second": 2, "replays_retrieved": 0}  # a two-skill plan: not a skill's agreement
    a = replay_agreement([one, plan])
    assert (a["pairs"], a["retrieving_pairs"], a["retrieving"], a["all"]) == (1, 1, 1.0, 1.0)


def test_the_ceiling_is_the_best_replay_rate_of_the_logged_retrieving_plans():
    from mindseye.evaluate.icub_replays import plan_ceiling

    def replay(neuron, second, posture, logged, retrieved, n=5):
        return {"neuron": neuron, "second": second, "posture": posture, "logged_retrieved": logged, "replays": n,
                "replays_retrieved": retrieved}  # fmt: skip

    replays = [
        replay(1, -1, "tool_behind_toy", 1, 3),  # retrieved in one logged repeat: 3 of 5 replays
        replay(2, -1, "tool_behind_toy", 0, 5),  # retrieves in the replays, never in the log: not a logged plan
        replay(3, -1, "tool_behind_toy", 2, 5),  # a skill this infant does not own
        replay(2, 1, "larger_gap", 2, 4),  # a logged two-skill retrieval: 4 of 5
        replay(2, 3, "larger_gap", 2, 5),  # its second skill is not the infant's
    ]
    assert plan_ceiling([1, 2], "tool_behind_toy", 3, replays) == pytest.approx(0.6)
    assert plan_ceiling([1, 2, 3], "tool_behind_toy", 3, replays) == 1.0  # the best of two
    assert plan_ceiling([1, 2], "larger_gap", 3, replays) == pytest.approx(0.8)
    assert plan_ceiling([1, 2], "larger_gap", 1, replays) == 0.0  # one step allows no two-skill plan
    assert plan_ceiling([4], "larger_gap", 3, replays) == 0.0  # no plan of its own: 0
    assert plan_ceiling([1, 2], "small_gap", 3, replays) is None  # not replayed: not known


def test_ceiling_figures_pool_the_events_and_leave_out_groups_without_a_ceiling():
    from mindseye.evaluate.cell_figures import ceiling_figures

    def test(n_events, success, ceiling, situation="tool_far_from_toy"):
        return {
            "experiment": "tool_use", "converged": True, "choice": "greedy", "variant": "ours", "strategy": "planning",
            "situation": situation, "n_events": n_events, "success": success, "ceiling": ceiling,
        }  # fmt: skip

    rows = [
        test(2, True, 0.8),
        test(2, False, 0.4),
        test(3, True, 1.0),
        test(3, True, 0.0),
        test(3, False, None, "tool_behind_toy"),
    ]
    rows.append({**test(2, True, 0.8), "choice": "softmax"})  # another choice: not counted
    figs = {(f.situation, f.n_events): f for f in ceiling_figures(rows)}
    assert set(figs) == {("tool_far_from_toy", 0), ("tool_far_from_toy", 2), ("tool_far_from_toy", 3)}
    assert (figs[("tool_far_from_toy", 2)].success, figs[("tool_far_from_toy", 2)].ceiling) == (0.5, pytest.approx(0.6))
    pooled = figs[("tool_far_from_toy", 0)]
    assert pooled.tests == 4 and pooled.success == 0.75 and pooled.ceiling == pytest.approx(0.55)
    assert pooled.ratio == pytest.approx(0.75 / 0.55)
