"""The Fetch world's figures from a hand-built index (mindseye.scenes.fetch_figures) and the judgement of an action."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mindseye.config.collect import SortingConfig
from mindseye.events import judge_fetch
from mindseye.scenes.fetch_figures import Rate, format_sorting_figures, locates, sorting_figures

NAN = float("nan")


def _row(
    action, color="red", detected="red", dy=0.0, outcome="not_moved", seen=(0.80, 0.0), true=(0.80, 0.0), failed=False, parent=-1
):
    return {
        "scene": "fetch_sort",
        "parent_episode": parent,
        "failed": failed,
        "action": action,
        "color": color,
        "detected_color": detected,
        "object_dy": dy,
        "outcome": outcome,
        "seen_after_x": seen[0],
        "seen_after_y": seen[1],
        "object_after_x": true[0],
        "object_after_y": true[1],
    }


ROWS = [
    # ML/MR: two seen where they went, one seen 3 cm off, one knocked off (not counted for visibility)
    _row("ML", dy=0.39, outcome="moved_left", seen=(0.80, 0.39), true=(0.805, 0.385)),
    _row("MR", color="blue", detected="blue", dy=-0.39, outcome="moved_right", seen=(0.80, -0.39), true=(0.80, -0.39)),
    _row("ML", dy=0.30, outcome="moved_left", seen=(0.80, 0.33), true=(0.80, 0.30)),
    _row("MR", dy=-0.7, outcome="knocked_off", seen=(NAN, NAN), true=(0.80, -0.8)),
    # the other actions: AC hides the object (no colour, no place), AL sweeps it 6 cm sideways,
    # PC is seen where it is, PR's detected colour is wrong
    _row("AC", detected="", seen=(NAN, NAN), parent=0),  # after episode 0, which saw red
    _row("AL", dy=-0.06, outcome="moved_right", seen=(0.80, -0.06), true=(0.80, -0.06)),
    _row("PC", color="blue", detected="blue"),
    _row("PR", detected="blue", dy=0.049),  # 4.9 cm: below the threshold
    # a failed episode counts nowhere
    _row("PL", failed=True, detected="", seen=(NAN, NAN), true=(None, None)),
]
for _i, _r in enumerate(ROWS):
    _r["episode_id"] = _i


def test_figures_of_a_hand_built_index():
    f = sorting_figures(ROWS, moved_threshold=0.05, locate_tolerance=0.02)
    assert f.color_agreement == Rate(6, 7) and f.color_unseen == 1  # 8 episodes, AC's shows no object; PR's is wrong
    assert f.units_agreement == Rate(7, 8)  # AC's units keep the red its parent saw
    assert f.nonmove_moved == Rate(1, 4)  # AL's outcome
    assert f.nonmove_sideways == Rate(1, 4)  # AL of AC, AL, PC, PR
    assert f.visible_moves == Rate(2, 3)  # the knocked-off MR is not on the table; one ML is seen 3 cm off
    assert f.visible_others == Rate(3, 4)  # all but AC
    assert f.visible_by_action["AC"] == Rate(0, 1) and f.visible_by_action["PL"] == Rate(0, 0)
    assert f.visible_by_action["ML"] == Rate(1, 2) and f.visible_by_action["MR"] == Rate(1, 1)
    assert f.nonmove_sideways.fraction == 0.25 and math.isnan(Rate(0, 0).fraction)


def test_figures_follow_the_thresholds():
    loose = sorting_figures(ROWS, moved_threshold=0.04, locate_tolerance=0.04)
    assert loose.nonmove_sideways == Rate(2, 4)  # PR's 4.9 cm now counts
    assert loose.visible_moves == Rate(3, 3)  # 3 cm off is now close enough
    assert locates(ROWS[0], 0.0071) and not locates(ROWS[0], 0.0070)  # 5 mm along x and y: 7.07 mm


def test_figure_lines_for_inspect():
    lines = format_sorting_figures(ROWS, SortingConfig())
    assert lines[0] == "Fetch world:"
    assert lines[1] == (
        "  colour detection agrees with the scene: 6/7 = 85.7 % of the before-images that show the object (1 show none); "
        "the object-information units (colour carried along the sequence) agree on 7/8 = 87.5 % of all actions"
    )
    assert lines[2] == (
        "  non-move actions that moved the object sideways >= 0.05 m: 1/4 = 25.0 %; "
        "that moved it at all (outcome other than not_moved): 1/4 = 25.0 %"
    )
    assert lines[3] == (
        "  after-images that locate the object within 0.02 m (object on the table): "
        "ML/MR 2/3 = 66.7 %; other actions 3/4 = 75.0 %"
    )
    assert lines[4] == "  per action: PC 100 %, PR 100 %, AC 0 %, AL 100 %, ML 50 %, MR 100 %"
    assert format_sorting_figures([{**ROWS[0], "scene": "icub_tool"}]) == []


@pytest.mark.parametrize(
    ("after", "goal", "label", "reached"),
    [
        ((0.80, 0.35, 0.4225), "left", "moved_left", True),
        ((0.80, 0.35, 0.4225), "right", "moved_left", False),
        ((0.80, -0.35, 0.4225), "right", "moved_right", True),
        ((0.95, 0.02, 0.4225), "left", "pushed_forward", False),
        ((0.72, 0.0, 0.4225), "left", "pushed_back", False),
        ((0.81, 0.01, 0.4225), "left", "not_moved", False),
        ((0.80, 0.80, 0.0225), "left", "knocked_off", False),  # on the floor beside the table
    ],
)
def test_judge_fetch_labels_what_happened_and_the_goal(after, goal, label, reached):
    j = judge_fetch(np.array([0.80, 0.0, 0.4225]), np.array(after), goal, SortingConfig())
    assert (j.label, j.goal_reached) == (label, reached)


def test_object_units_carry_the_last_detected_colour_along_the_sequence():
    rows = [
        {"episode_id": 0, "parent_episode": -1, "detected_color": "blue"},
        {"episode_id": 1, "parent_episode": 0, "detected_color": ""},  # AC: hidden
        {"episode_id": 2, "parent_episode": 1, "detected_color": ""},  # still hidden
        {"episode_id": 3, "parent_episode": 2, "detected_color": "red"},
        {"episode_id": 4, "parent_episode": -1, "detected_color": ""},  # hidden from the start
    ]
    from mindseye.scenes.fetch_figures import object_units

    assert object_units(rows) == {0: "blue", 1: "blue", 2: "blue", 3: "red", 4: ""}
    assert object_units(list(reversed(rows))) == object_units(rows)
