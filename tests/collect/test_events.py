"""The HIP event detectors and the graded reward (sections 3.3, 4.4)."""

from __future__ import annotations

import numpy as np
import pytest

from collect.events import (
    EventConfig,
    Situation,
    TableArea,
    ToyShape,
    classify,
    locate_toy,
    observe,
    progress,
    toy_silhouette,
)
from collect.perception import PCMapConfig, color_masks

AREA = TableArea((0.1, 0.7), (-0.5, 0.3), 0.33, (-0.3, 0.1))
CFG = EventConfig()
START = np.array([0.42, -0.10])


@pytest.mark.parametrize(
    ("after", "contact", "label"),
    [
        ((0.30, -0.10), True, "pull"),  # into the reachable area, toward the robot
        ((0.46, -0.10), True, "north"),
        ((0.38, -0.11), True, "south"),  # toward the robot, still out of reach
        ((0.42, -0.05), True, "west"),
        ((0.43, -0.14), False, "east"),
        ((0.43, -0.11), True, "touch"),  # moved 1.4 cm < 3 cm
        ((0.43, -0.11), False, "none"),
        ((0.42, 0.5), True, "lost"),  # off the table
    ],
)
def test_classify(after, contact, label):
    assert classify(Situation(START, np.array(after), contact), AREA, CFG) == label


def test_unseen_toy_is_lost():
    assert classify(Situation(START, None, False), AREA, CFG) == "lost"
    assert classify(Situation(None, START, False), AREA, CFG) == "lost"


def test_progress_is_graded_and_one_at_the_threshold():
    t = CFG.move_threshold
    assert progress("north", START, START + (t, 0), 0.0, True, AREA, CFG) == pytest.approx(1.0)
    assert progress("north", START, START + (t / 2, 0), 0.0, True, AREA, CFG) == pytest.approx(0.5)
    assert progress("west", START, START + (0, 2 * t), 0.0, True, AREA, CFG) == pytest.approx(2.0)
    assert progress("east", START, START + (0, 2 * t), 0.0, True, AREA, CFG) == pytest.approx(-2.0)
    assert progress("pull", START, np.array([0.33, -0.1]), 0.0, True, AREA, CFG) == pytest.approx(1.0)
    assert progress("pull", START, np.array([0.375, -0.1]), 0.0, True, AREA, CFG) == pytest.approx(0.5)
    # touch: approaching helps, touching without moving is best, pushing away is worse
    far = progress("touch", START, START, 0.10, False, AREA, CFG)
    near = progress("touch", START, START, 0.01, False, AREA, CFG)
    still = progress("touch", START, START, 0.0, True, AREA, CFG)
    pushed = progress("touch", START, START + (0.03, 0), 0.0, True, AREA, CFG)
    assert far < near < 1.0 < still and pushed == pytest.approx(1.0) and still == pytest.approx(2.0)
    assert progress("north", START, None, 0.0, True, AREA, CFG) == CFG.lost_reward < -2.0  # worse than any push


def _shape(scene):
    return ToyShape(scene.cfg.toy_radius, scene.cfg.toy_half_height, scene.cfg.table_top)


@pytest.mark.parametrize("xy", [(0.42, -0.10), (0.32, 0.0), (0.52, -0.25), (0.45, 0.10)])
def test_locate_an_unoccluded_toy_within_4_mm(full_scene, xy):
    full_scene.reset("larger_gap", toy_xy=xy)
    seen = locate_toy(full_scene.render(), full_scene.camera_model(), _shape(full_scene), PCMapConfig(), CFG)
    assert seen.visible > 0.9
    assert np.hypot(*(seen.xy - xy)) < 0.004


def test_silhouette_matches_the_rendered_toy(full_scene):
    full_scene.reset("larger_gap")
    red = color_masks(full_scene.render(), PCMapConfig())[1]
    sil = toy_silhouette(full_scene.camera_model(), np.array(full_scene.cfg.toy_position), _shape(full_scene), red.shape)
    assert (red & sil).sum() / (red | sil).sum() > 0.85  # intersection over union


# Toy positions that the arm or the tool hides in part (found by scanning the table).
HIDDEN = [
    ("tool_behind_toy", 0.30, -0.20),
    ("tool_behind_toy", 0.36, -0.20),
    ("small_gap", 0.46, -0.20),
    ("small_gap", 0.46, -0.18),
    ("large_gap", 0.44, -0.28),
    ("larger_gap", 0.42, -0.34),
]


def test_locate_a_partly_hidden_toy(full_scene):
    """Toys behind the arm or the tool: the occlusion-aware fit stays near the truth."""
    s, pc = full_scene, PCMapConfig()
    errors = []
    for posture, x, y in HIDDEN:
        s.reset(posture, toy_xy=(x, y))
        image = s.render()
        red = color_masks(image, pc)[1]
        sil = toy_silhouette(s.camera_model(), np.array([x, y]), _shape(s), red.shape)
        assert CFG.min_visible < red.sum() / sil.sum() < CFG.occlusion_fraction  # really partly hidden
        seen = locate_toy(image, s.camera_model(), _shape(s), pc, CFG)
        errors.append(np.hypot(*(seen.xy - (x, y))))
    assert np.median(errors) < 0.005 and max(errors) < 0.01


def test_observe_uses_the_felt_distance_for_contact(full_scene):
    s = full_scene
    s.reset("larger_gap")
    frames = [s.render(), s.render()]
    cam, shape, pc = s.camera_model(), _shape(s), PCMapConfig()
    assert observe(frames, cam, shape, pc, CFG, felt_distance=0.0005).contact
    assert not observe(frames, cam, shape, pc, CFG, felt_distance=0.05).contact
    seen = observe(frames, cam, shape, pc, CFG)
    assert classify(seen, s.table_area(), CFG) == "none"


def test_a_toy_unseen_at_the_end_is_hidden_or_gone(full_scene):
    """No red left in the last frame: covered by the robot means hidden, bare table means gone."""
    s = full_scene
    s.reset("larger_gap")
    first = s.render()
    cam, shape, pc = s.camera_model(), _shape(s), PCMapConfig()
    red = color_masks(first, pc)[1]
    covered, bare = first.copy(), first.copy()
    covered[red] = (230, 230, 228)  # the robot's white over the toy
    bare[red] = first[~red & (np.arange(first.shape[0])[:, None] > 150)][0]  # a table pixel
    hidden = observe([first, covered], cam, shape, pc, CFG, felt_distance=0.05)
    assert hidden.after is not None and np.hypot(*(hidden.after - hidden.before)) < 1e-9
    assert classify(hidden, s.table_area(), CFG) == "none"
    gone = observe([first, bare], cam, shape, pc, CFG, felt_distance=0.05)
    assert gone.after is None and classify(gone, s.table_area(), CFG) == "lost"
