"""The HIP event detectors and the graded reward (sections 3.3, 4.4)."""

from __future__ import annotations

import numpy as np
import pytest

from mindseye.config.collect import EventConfig, ICubToolSceneConfig, PCMapConfig
from mindseye.events import Situation, TableArea, classify, icub_scene_info, observe, progress, toy_at_rest
from mindseye.perception.objects import ToyShape, locate_toy, toy_silhouette
from mindseye.perception.pc_map import color_masks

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
    cfg = EventConfig(max_reward=10.0)  # the graded part, below the cap
    assert progress("north", START, START + (t, 0), 0.0, True, AREA, cfg) == pytest.approx(1.0)
    assert progress("north", START, START + (t / 2, 0), 0.0, True, AREA, cfg) == pytest.approx(0.5)
    assert progress("west", START, START + (0, 2 * t), 0.0, True, AREA, cfg) == pytest.approx(2.0)
    assert progress("east", START, START + (0, 2 * t), 0.0, True, AREA, cfg) == pytest.approx(-2.0)
    assert progress("pull", START, np.array([0.33, -0.1]), 0.0, True, AREA, cfg) == pytest.approx(1.0)
    assert progress("pull", START, np.array([0.375, -0.1]), 0.0, True, AREA, cfg) == pytest.approx(0.5)
    # Inside the area the reward grows with the depth inside it, on every side: 3 cm past the reach
    # line in the middle is 1 + 3/9; the same pull dragged to 1 cm from the area's lateral edge is 1 + 1/9.
    reach_y = AREA.reach_y[0]
    assert progress("pull", START, np.array([0.30, -0.1]), 0.0, True, AREA, cfg) == pytest.approx(1 + 0.03 / 0.09)
    assert progress("pull", START, np.array([0.30, reach_y + 0.01]), 0.0, True, AREA, cfg) == pytest.approx(1 + 0.01 / 0.09)
    # touch: approaching helps, touching without moving is best, pushing away is worse
    far = progress("touch", START, START, 0.10, False, AREA, cfg)
    near = progress("touch", START, START, 0.01, False, AREA, cfg)
    still = progress("touch", START, START, 0.0, True, AREA, cfg)
    pushed = progress("touch", START, START + (0.03, 0), 0.0, True, AREA, cfg)
    assert far < near < 1.0 < still and pushed == pytest.approx(1.0) and still == pytest.approx(2.0)
    assert progress("north", START, None, 0.0, True, AREA, cfg) == cfg.lost_reward < -2.0  # worse than any push


def test_the_reward_of_a_throw_is_not_above_that_of_a_placement():
    """Past max_reward (1.2: 20 % of the way beyond the reach line, 1.8 cm here) a deeper pull earns
    nothing more: a toy flung to the robot's edge of the area ties with one placed just inside."""
    placed = progress("pull", START, np.array([0.33 - 0.018, -0.1]), 0.0, True, AREA, CFG)
    thrown = progress("pull", START, np.array([0.12, -0.1]), 0.0, True, AREA, CFG)
    assert placed == pytest.approx(CFG.max_reward) and thrown == pytest.approx(CFG.max_reward)
    assert progress("pull", START, np.array([0.32, -0.1]), 0.0, True, AREA, CFG) == pytest.approx(1 + 0.01 / 0.09)
    assert progress("west", START, START + (0, 0.3), 0.0, True, AREA, CFG) == CFG.max_reward  # every event


def test_a_rolling_toy_is_not_pulled_until_it_rests():
    rolling = Situation(START, np.array([0.30, -0.10]), True, at_rest=False)
    assert classify(rolling, AREA, CFG) == "south"  # it moved toward the robot, but is not anywhere yet
    assert classify(rolling._replace(at_rest=True), AREA, CFG) == "pull"


def test_toy_at_rest_is_its_mean_speed_over_the_window():
    cfg = EventConfig(rest_speed=1e-3, rest_window=0.1)
    t = np.arange(11) * 0.02  # 0.2 s of control steps
    still = np.tile([0.4, -0.1, 0.605], (11, 1))
    assert toy_at_rest(t, still, cfg)
    jitter = still + np.where(np.arange(11)[:, None] % 2, 2e-5, -2e-5)  # +-20 um at 50 Hz: 2 mm/s instantaneous
    assert toy_at_rest(t, jitter, cfg)
    creeping = still + np.outer(t, [0.0, 0.002, 0.0])  # 2 mm/s, steadily
    assert not toy_at_rest(t, creeping, cfg)
    stopped = creeping.copy()
    stopped[5:] = stopped[5]  # stopped at 0.1 s: the last 0.1 s is still
    assert toy_at_rest(t, stopped, cfg) and not toy_at_rest(t[:8], stopped[:8], cfg)
    assert not toy_at_rest(t[:3], still[:3], cfg)  # shorter than the window: not known to rest


# The scene's own reachable area: x < 0.33 m, |y| < 0.30 m, on the table x 0.12..0.72, y -0.48..0.32.
SCENE_AREA = icub_scene_info(ICubToolSceneConfig()).area


# Coordinates and the threshold are binary fractions (exact in floating point), so "exactly the
# threshold" and "|dx| = |dy|" hold exactly: T = 1/32 m = 3.125 cm.
T = 0.03125
EXACT = EventConfig(move_threshold=T)


@pytest.mark.parametrize(
    ("before", "after", "contact", "label"),
    [
        ((0.375, -0.125), (0.375 + T, -0.125), False, "north"),  # exactly the threshold is a move
        ((0.375, -0.125), (0.375 + T - 2**-20, -0.125), True, "touch"),  # just under it is not
        ((0.375, -0.125), (0.375 + T - 2**-20, -0.125), False, "none"),
        ((0.375, -0.125), (0.375 + T, -0.125 + T), False, "north"),  # |dx| = |dy|: the x axis wins
        ((0.375, -0.125), (0.375 - T, -0.125 - T), False, "south"),
        ((0.375, -0.125), (0.375 + T / 2, -0.125 - T), False, "east"),
        ((0.3125, -0.125), (0.25, -0.125), True, "south"),  # already in reach: moved nearer, no pull
        ((0.3125, -0.125), (0.3125, -0.125), True, "touch"),
        # Entering reach from the side: with any motion toward the robot it counts as a pull, however
        # small next to the sideways motion; with none it is the sideways move.
        ((0.3125, -0.375), (0.3046875, -0.25), True, "pull"),
        ((0.3125, -0.375), (0.3125, -0.25), True, "west"),
        ((0.34375, -0.125), (0.328125, -0.125), False, "pull"),  # into reach toward the robot: no threshold
        ((0.34375, -0.375), (0.3125, -0.25), True, "pull"),  # into reach toward the robot and sideways
        ((0.34375, -0.125), (0.33, -0.125), False, "none"),  # x < reach_x is strict
        ((0.375, -0.125), (0.375, 0.375), True, "lost"),  # off the table's far side
    ],
)
def test_classify_at_the_boundaries_of_the_scenes_area(before, after, contact, label):
    assert classify(Situation(np.array(before), np.array(after), contact), SCENE_AREA, EXACT) == label


def _shape(scene):
    return ToyShape(scene.cfg.toy_radius, scene.cfg.toy_half_height, scene.cfg.table_top)


@pytest.mark.slow
@pytest.mark.parametrize("xy", [(0.42, -0.10), (0.32, 0.0), (0.52, -0.25), (0.45, 0.10)])
def test_locate_an_unoccluded_toy_within_4_mm(full_scene, xy):
    full_scene.reset("larger_gap", toy_xy=xy)
    seen = locate_toy(full_scene.render(), full_scene.camera_model(), _shape(full_scene), PCMapConfig(), CFG)
    assert seen.visible > 0.9
    assert np.hypot(*(seen.xy - xy)) < 0.004


@pytest.mark.slow
def test_silhouette_matches_the_rendered_toy(full_scene):
    full_scene.reset("larger_gap")
    red = color_masks(full_scene.render(), PCMapConfig())[1]
    sil = toy_silhouette(full_scene.camera_model(), np.array(full_scene.cfg.toy_position), _shape(full_scene), red.shape)
    assert (red & sil).sum() / (red | sil).sum() > 0.85  # intersection over union


# Toy positions that the arm or the tool hides in part (found by scanning the table).
HIDDEN = [
    ("tool_behind_toy", 0.54, -0.14),  # behind the blade, partly under it
    ("tool_behind_toy", 0.30, -0.20),  # under the forearm
    ("small_gap", 0.46, -0.02),  # beyond the blade
    ("small_gap", 0.46, 0.02),
    ("large_gap", 0.42, -0.32),
    ("larger_gap", 0.26, -0.28),  # under the forearm
    ("larger_gap", 0.56, -0.36),  # beyond the blade
]


@pytest.mark.slow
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


@pytest.mark.slow
def test_observe_uses_the_felt_distance_for_contact(full_scene):
    s = full_scene
    s.reset("larger_gap")
    frames = [s.render(), s.render()]
    cam, shape, pc = s.camera_model(), _shape(s), PCMapConfig()
    assert observe(frames, cam, shape, pc, CFG, felt_distance=0.0005).contact
    assert not observe(frames, cam, shape, pc, CFG, felt_distance=0.05).contact
    seen = observe(frames, cam, shape, pc, CFG)
    assert classify(seen, s.table_area(), CFG) == "none"


@pytest.mark.slow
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


def _record(toy_xy: np.ndarray, times: np.ndarray, camera, info, target: str = "pull"):
    """A hand-made rollout: the toy's path (T, 2) on the table, the tool far above it, two frames
    painted from the first and the last toy position (no simulator)."""
    from mindseye.events import ICubRecord

    z = info.toy.table_top + info.toy.half_height
    toy = np.column_stack([toy_xy, np.full(len(toy_xy), z)])

    def frame(xy):
        img = np.full((240, 320, 3), (150, 140, 120), np.uint8)
        img[toy_silhouette(camera, np.asarray(xy), info.toy, (240, 320))] = (220, 20, 20)
        return img

    n = len(times)
    tool = np.tile([0.2, -0.4, 1.2], (n, 1))  # held high and aside: no contact
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    return ICubRecord([frame(toy_xy[0]), frame(toy_xy[-1])], camera, tool, quat, toy, np.full(n, 0.2), target, False, times, 0.0)


def test_a_toy_still_rolling_at_the_end_is_not_in_reach_until_it_rests():
    """The same toy, 2 cm inside the reachable area at the end of a rollout: still rolling toward the
    robot at 0.1 m/s it is neither retrieved nor pulled, and the pull earns no success margin; at
    rest there it is both."""
    from mindseye.events import judge_icub
    from mindseye.perception.camera import CameraModel

    info = icub_scene_info(ICubToolSceneConfig())
    down = np.column_stack([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # looking straight down
    camera = CameraModel(320, 240, 60.0, np.array([0.36, -0.08, 0.605 + 0.9]), down)
    times = np.arange(101) * 0.02
    end = np.array([0.31, -0.10])
    rolling = np.column_stack([np.linspace(0.42, end[0], 101), np.full(101, -0.10)])  # arrives at 0.055 m/s ...
    rolling[-10:, 0] = end[0] - 0.1 * (times[-10:] - times[-1])  # ... the last 0.2 s at 0.1 m/s
    resting = rolling.copy()
    resting[-10:] = end  # the same end point, reached 0.2 s before the end and held
    moving, still = (judge_icub(_record(p, times, camera, info), info, CFG, PCMapConfig()) for p in (rolling, resting))
    assert not moving.at_rest and not moving.toy_in_reach and moving.true != "pull" and moving.detected != "pull"
    assert moving.reward <= 1.0 < CFG.max_reward
    assert still.at_rest and still.toy_in_reach and still.true == "pull" and still.detected == "pull"
    assert still.reward == pytest.approx(min(1 + 0.02 / 0.09, CFG.max_reward))
