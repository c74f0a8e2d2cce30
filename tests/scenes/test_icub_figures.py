"""The world figures of ``mindseye inspect`` (A1-A3, skills owned, visibility) on a hand-built index."""

from __future__ import annotations

import math

import pytest

from mindseye.events import TableArea
from mindseye.scenes.icub_figures import InfantWorld, figures, format_figures, infant_table, retrievals

FAR, BEHIND = "larger_gap", "tool_behind_toy"
AREA = TableArea((0.12, 0.72), (-0.48, 0.32), 0.33, (-0.3, 0.3))  # the default scene's table and reachable area


def _episode(rows, individual, posture, neuron, reached, parent=-1, seen=None, end=(0.3, -0.1), lost=False, rest=True, clipped=0):
    eid = len(rows)
    seen_xy = end if seen is None else seen
    rows.append(
        {
            "episode_id": eid,
            "individual": individual,
            "phase": "experience",
            "failed": False,
            "posture": posture if parent == -1 else f"after:{parent}",
            "neuron": neuron,
            "chain_parent": parent,
            "toy_in_reach": reached,
            "true_event": "lost" if lost else "none",
            "toy_end_x": end[0],
            "toy_end_y": end[1],
            "final_seen_x": seen_xy[0],
            "final_seen_y": seen_xy[1],
            "toy_at_rest": rest,
            "dmp_clipped": clipped,
        }
    )
    return eid


SKILLS = [
    {"individual": 0, "neuron": 0, "event": "pull"},
    {"individual": 0, "neuron": 1, "event": "touch"},
    {"individual": 0, "neuron": 2, "event": "west"},
    {"individual": 1, "neuron": 0, "event": "touch"},  # individual 1 never found pull
    {"individual": 1, "neuron": 1, "event": "north"},
]
INFANTS = [
    {"infant": 0, "individual": 0, "n_events": 2, "infant_events": "pull,touch", "neurons": [0, 1]},
    {"infant": 1, "individual": 0, "n_events": 3, "infant_events": "pull,touch,west", "neurons": [0, 1, 2]},
    {"infant": 2, "individual": 1, "n_events": 2, "infant_events": "pull,touch", "neurons": [0]},
    {"infant": 3, "individual": 1, "n_events": 3, "infant_events": "pull,touch,north", "neurons": [0, 1]},
]


def _index():
    rows: list[dict] = []
    # individual 0: pull retrieves from behind in 2 of 3 repeats (a majority), not from far.
    for reached in (True, True, False):
        _episode(rows, 0, BEHIND, 0, reached)
    far_west = []
    for _ in range(2):
        _episode(rows, 0, FAR, 0, False, end=(0.42, -0.1))
        _episode(rows, 0, FAR, 1, False, end=(0.42, -0.1))
        far_west.append(_episode(rows, 0, FAR, 2, False, end=(0.42, -0.05), seen=(math.nan, math.nan)))
    # west then pull from far: retrieves after the first repeat's west only; the second west has no
    # second skill logged (as when it loses the toy), which counts as a failure -> 1 of 2, no majority ...
    _episode(rows, 0, "", 0, True, parent=far_west[0])
    # ... so add a third repeat where it works: 2 of 3.
    far_west.append(_episode(rows, 0, FAR, 2, False, end=(0.42, -0.05)))
    _episode(rows, 0, "", 0, True, parent=far_west[2], seen=(0.45, -0.1))  # the camera puts it out of reach
    # individual 1: touch retrieves from far alone (a world where A2 fails); north then touch too.
    _episode(rows, 1, FAR, 0, True)
    north = _episode(rows, 1, FAR, 1, False, end=(0.5, -0.1))
    _episode(rows, 1, "", 0, True, parent=north)
    # a failed episode and a babbling one never count
    rows.append({**rows[0], "episode_id": len(rows), "failed": True})
    rows.append({**rows[1], "episode_id": len(rows), "phase": "babbling"})
    return rows


def test_retrievals_take_the_majority_of_repeats_and_keep_each_infants_skills():
    worlds = {w.infant: w for w in retrievals(_index(), SKILLS, INFANTS)}
    assert worlds[0].single == {BEHIND: {0}} and worlds[0].pairs == {}  # west is not one of its skills
    assert worlds[1].pairs == {FAR: {(2, 0)}}
    assert worlds[2].single == {FAR: {0}} and worlds[2].pairs == {}  # north is not one of its skills
    assert worlds[3].pairs == {FAR: {(1, 0)}}
    assert worlds[1].pull_retrieves() and not worlds[1].single_retrieves() and worlds[1].then_pull_retrieves()
    assert not worlds[3].then_pull_retrieves()  # north then touch: no pull
    assert worlds[1].possible(FAR, 2) and not worlds[1].possible(FAR, 1)
    assert worlds[0].owns_all_events() and not worlds[2].owns_all_events()


def test_group_figures():
    rows = _index()
    f = figures(retrievals(rows, SKILLS, INFANTS), rows)
    by_n = {g.n_events: g for g in f.groups}
    assert (by_n[2].infants, by_n[2].a1, by_n[2].a2, by_n[2].a3, by_n[2].owns_all) == (2, 0.5, 0.5, 0.0, 0.5)
    assert (by_n[3].a1, by_n[3].a2, by_n[3].a3, by_n[3].owns_all) == (0.5, 0.5, 0.5, 0.5)
    # visibility: 15 experience episodes (failed and babbling excluded), 2 without a final sighting
    # (the first two wests from far: NaN) and 1 seen 15 cm from where the toy is.
    assert f.visibility_n == 15 and f.visibility == pytest.approx(12 / 15)
    targets = f.targets()
    assert not targets["A1 >= 0.80 in every group"] and targets["A3 never 10 points below the group before"]
    text = "\n".join(format_figures(f) + infant_table(retrievals(rows, SKILLS, INFANTS)))
    assert "2 events, 2 infants: A1 0.50" in text and "NOT met: 95 % visibility" in text and "2:west>0:pull" in text


def test_the_cameras_judgement_reads_the_final_frame():
    rows = _index()
    worlds = {w.infant: w for w in retrievals(rows, SKILLS, INFANTS, judge="camera", area=AREA)}
    assert worlds[1].pairs == {}  # the camera saw the toy out of reach after the third west>pull
    assert worlds[0].single == {BEHIND: {0}}
    with pytest.raises(ValueError, match="reach"):
        retrievals(rows, SKILLS, INFANTS, judge="camera")
    # The same final frame, but the episode ended with the toy still moving: the camera does not judge it.
    rows[0]["toy_at_rest"] = rows[1]["toy_at_rest"] = False
    assert retrievals(rows, SKILLS, INFANTS, judge="camera", area=AREA)[0].single == {}


def test_clipped_and_at_rest_shares():
    rows = _index()
    rows[0]["dmp_clipped"] = 3  # one of the 15 experience episodes clipped, and one babbling rollout of one
    rows[-1]["dmp_clipped"] = 1
    rows[2]["toy_at_rest"] = False
    f = figures(retrievals(rows, SKILLS, INFANTS), rows)
    assert f.clipped == {"experience": pytest.approx(1 / 15), "babbling": 1.0}
    assert f.at_rest == pytest.approx(14 / 15)
    assert not f.targets()["babbling clipped in under 30 %"]
    assert "experience 6.7%" in "\n".join(format_figures(f))


def test_pull_then_pull_is_not_a_sequence_that_transforms_the_situation():
    w = InfantWorld(0, 0, ("pull", "touch"), {0: "pull", 1: "touch"}, pairs={FAR: {(0, 0)}})
    assert not w.then_pull_retrieves()
    w.pairs[FAR].add((1, 0))
    assert w.then_pull_retrieves()


def test_a_plan_begins_with_a_retrieval_when_its_first_skill_or_first_two_retrieved():
    w = InfantWorld(
        0, 0, ("pull", "touch", "west"), {0: "pull", 1: "touch", 2: "west"}, single={BEHIND: {0}}, pairs={FAR: {(2, 0)}}
    )
    assert w.begins_with_retrieval(BEHIND, [0]) and w.begins_with_retrieval(BEHIND, [0, 1, 2])
    assert not w.begins_with_retrieval(BEHIND, [1, 0])  # pull second: not the logged retrieval
    assert not w.begins_with_retrieval(BEHIND, [])  # no skill played
    assert w.begins_with_retrieval(FAR, [2, 0, 1]) and not w.begins_with_retrieval(FAR, [0, 2])
    assert not w.begins_with_retrieval(FAR, [0])  # pull alone did not retrieve from far


def _fetch_row(episode, task, depth, color, x0, y0, x1, y1, outcome="moved_left", failed=False, robot=0):
    return {
        "episode_id": episode, "individual": robot, "split": "test", "test_task": task, "depth": depth, "color": color,
        "object_x": x0, "object_y": y0, "object_after_x": x1, "object_after_y": y1, "outcome": outcome, "failed": failed,
    }  # fmt: skip


def test_sorting_is_possible_where_a_logged_sequence_moves_the_object_to_its_side_from_the_tasks_start():
    """Judged from the task's start (the first action's start), not from the second action's own start:
    AC moves red 4 cm left, ML 2 cm more: 6 cm from the start, past the 5 cm threshold."""
    from mindseye.scenes.fetch_figures import sorting_possible

    goals = {"red": "left", "blue": "right"}
    rows = [
        _fetch_row(1, 0, 1, "red", 0.6, 0.0, 0.6, 0.04, "not_moved"),  # AC: 4 cm, under the threshold
        _fetch_row(2, 0, 2, "red", 0.6, 0.04, 0.6, 0.06, "not_moved"),  # then ML: 2 cm on its own, 6 cm in all
        _fetch_row(3, 1, 1, "blue", 0.6, 0.0, 0.6, 0.10, "moved_left"),  # blue moved left: the wrong side
        _fetch_row(4, 1, 2, "blue", 0.6, 0.10, 0.6, -0.08, "moved_right"),  # back past its start: -8 cm, right
        _fetch_row(5, 2, 1, "red", 0.6, 0.0, 0.6, 0.2, "knocked_off"),  # off the table: never sorted
        _fetch_row(6, 2, 1, "red", 0.6, 0.0, 0.6, 0.0, "not_moved"),
        _fetch_row(7, 2, 3, "red", 0.6, 0.0, 0.6, 0.2, "moved_left"),  # a third action, over max_steps 2
        _fetch_row(8, 0, 1, "red", 0.3, 0.3, 0.3, 0.3, "not_moved", robot=1),  # another robot's task 0
    ]
    assert sorting_possible(rows, 0, goals, 0.05, 2) == {0: True, 1: True, 2: False}
    assert sorting_possible(rows, 0, goals, 0.05, 1) == {0: False, 1: False, 2: False}  # one action: none sorts
    assert sorting_possible(rows, 0, goals, 0.05, 3)[2] is True
    assert sorting_possible(rows, 1, goals, 0.05, 2) == {0: False}
