"""The iCub's interesting events and rewards as pure functions of what a rollout recorded (sections 3.3, 4.4).

A rollout records evidence (dmpbbo's ``perform_rollout -> cost_vars``); this module judges it
(``evaluate_rollout``), on the record held in memory during collection or on a logged episode read
back, with the same code and no simulator. So a dataset can be labelled again with other
thresholds by one call, :func:`relabel`.

**iCub (experiment 1).** An event is read off a rollout's before/after situation:

* ``pull``  -- the toy was brought toward the robot into the reachable area;
* ``north`` / ``south`` / ``east`` / ``west`` -- the toy moved at least ``move_threshold`` away
  from / toward the robot / to the robot's right / to its left (whichever axis moved most), and
  was not pulled into reach;
* ``touch`` -- the tool contacted the toy and the toy barely moved (less than ``move_threshold``).

Two non-events complete the labels: ``none`` (nothing of the above) and ``lost`` (the toy left the
table or the view). The same :func:`classify` labels two kinds of evidence of an
:class:`ICubRecord`:

* what the robot *perceives* (:func:`observe`): the toy's position on the table estimated from
  its camera frames (:func:`mindseye.perception.objects.locate_toy`), and contact *felt* when the
  tool, where the arm's joints put it (the ``tool_tip`` poses), came within ``felt_contact_margin``
  of the toy where the first frame showed it (:mod:`mindseye.scenes.geometry`); vision alone decides
  when the toy was hidden in that frame;
* the physics ground truth logged beside it: the toy's simulated poses and the simulated tool-toy
  distance at every control step (``/evidence``).

The reward that drives PI^BB (:func:`progress`) is graded: 1 means the target event's threshold
was just reached, more is better, and it grows with how far toward the target the toy moved.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple, cast

import numpy as np

from mindseye.config.collect import EventConfig, ICubToolSceneConfig, PCMapConfig
from mindseye.errors import DatasetError
from mindseye.perception.camera import CameraModel
from mindseye.perception.objects import Sighting, ToyShape, hidden_at, locate_toy
from mindseye.perception.pc_map import color_masks, masks_touch
from mindseye.scenes.geometry import Cylinder, ToolShape, closest_approach

__all__ = [
    "FELT_DISTANCE_CAP",
    "ICubJudgement",
    "ICubRecord",
    "ICubSceneInfo",
    "Situation",
    "TableArea",
    "classify",
    "icub_record",
    "icub_scene_info",
    "judge_icub",
    "judgement_columns",
    "observe",
    "progress",
    "relabel",
    "toy_at_rest",
    "toy_in_reach",
]

FELT_DISTANCE_CAP = 0.2  # m: distances are measured up to this (farther is "far")


class TableArea(NamedTuple):
    """The table top and the reachable area on it, in world x, y (m)."""

    x_range: tuple[float, float]
    y_range: tuple[float, float]
    reach_x: float  # reachable: x < reach_x ...
    reach_y: tuple[float, float]  # ... and y inside this range

    def on_table(self, xy: np.ndarray) -> bool:
        return bool(self.x_range[0] <= xy[0] <= self.x_range[1] and self.y_range[0] <= xy[1] <= self.y_range[1])

    def in_reach(self, xy: np.ndarray) -> bool:
        return bool(xy[0] < self.reach_x and self.reach_y[0] < xy[1] < self.reach_y[1])


class Situation(NamedTuple):
    """Evidence about one rollout: toy position before and after (None if unseen/off), contact, and
    whether the toy was at rest at the end (a toy still rolling is not yet anywhere)."""

    before: np.ndarray | None  # (2,) x, y
    after: np.ndarray | None  # (2,) x, y
    contact: bool
    at_rest: bool = True


def classify(s: Situation, area: TableArea, cfg: EventConfig) -> str:
    """The label of a rollout (one of :data:`LABELS`)."""
    if s.before is None or s.after is None or not area.on_table(s.before) or not area.on_table(s.after):
        return "lost"
    d = s.after - s.before
    if s.at_rest and area.in_reach(s.after) and not area.in_reach(s.before) and d[0] < 0:
        return "pull"
    if np.hypot(*d) >= cfg.move_threshold:
        if abs(d[0]) >= abs(d[1]):
            return "north" if d[0] > 0 else "south"
        return "west" if d[1] > 0 else "east"
    return "touch" if s.contact else "none"


def observe(
    frames: Sequence[np.ndarray],
    camera: CameraModel,
    toy: ToyShape,
    pc: PCMapConfig,
    cfg: EventConfig,
    felt_distance: float | None = None,
    sightings: dict[int, Sighting | None] | None = None,
) -> Situation:
    """What the robot perceives of a rollout from its camera frames (and its arm's joints).

    The toy's position before (after) is read from the first (last) frame in which enough of it is
    visible (``min_visible``); a frame where the arm hides almost all of it tells nothing. When no
    red at all is left in the last frame, the toy is gone (off the table or out of view) unless the
    robot or the tool covers the place where it was last seen. Contact
    is perceived when the tool, where the arm's joints put it, came within ``felt_contact_margin``
    of the toy where the first frame showed it (``felt_distance``, the closest approach). Without
    that distance (the toy was hidden at the start), vision alone decides: the toy was visibly
    nudged, or the tool's and the toy's masks touch in a frame where the toy is mostly visible
    (when the tool hides the toy their masks touch at the occlusion boundary, which is no evidence).
    """
    sightings = {} if sightings is None else sightings  # frame index -> where the toy was seen (a cache)

    def sighting(k: int) -> Sighting | None:
        if k not in sightings:
            sightings[k] = locate_toy(frames[k], camera, toy, pc, cfg)
        return sightings[k]

    def first_good(order: Sequence[int]) -> np.ndarray | None:
        """The first frame in ``order`` where the toy is visible enough, else the most visible one."""
        seen = []
        for k in order:
            s = sighting(k)
            if s is not None and s.visible >= cfg.min_visible:
                return s.xy
            if s is not None:
                seen.append(s)
        return max(seen, key=lambda s: s.visible).xy if seen else None

    n = len(frames)
    before = first_good(range(n))  # at the start a hidden toy is just hidden
    after = first_good(range(n - 1, -1, -1))
    if after is not None and sighting(n - 1) is None and not hidden_at(frames[-1], after, camera, toy, pc, cfg):
        after = None  # no red at the end, and nothing in front of where it was: the toy is gone
    if felt_distance is not None:
        return Situation(before, after, felt_distance <= cfg.felt_contact_margin)
    contact = before is not None and after is not None and np.hypot(*(after - before)) >= cfg.nudge_threshold
    if not contact:
        for k, rgb in enumerate(frames):
            tool, red = color_masks(rgb, pc)
            if masks_touch(red, tool, cfg.contact_gap_px):
                s = sighting(k)
                if s is not None and s.visible >= cfg.contact_visible:
                    contact = True
                    break
    return Situation(before, after, contact)


def progress(
    target: str,
    before: np.ndarray,
    after: np.ndarray | None,
    min_distance: float,
    contact: bool,
    area: TableArea,
    cfg: EventConfig,
) -> float:
    """Graded reward toward ``target``: >= 1 once its threshold is reached, larger the further, up
    to ``cfg.max_reward``: past that margin the event is caused and more is no better (a pull that
    throws the toy deep into the reachable area earns what a placement just inside the margin earns).

    ``min_distance`` is the closest the tool came to the toy during the rollout (m); ``after`` is
    where the toy came to rest (None: lost).
    """
    if after is None:
        return cfg.lost_reward
    return min(_progress(target, before, after, min_distance, contact, area, cfg), cfg.max_reward)


def _progress(
    target: str, before: np.ndarray, after: np.ndarray, min_distance: float, contact: bool, area: TableArea, cfg: EventConfig
) -> float:
    d = after - before
    moved = float(np.hypot(*d))
    if target == "touch":
        if not contact:
            return float(np.exp(-max(min_distance, 0.0) / cfg.touch_reward_scale))
        # In contact: best when the toy stays put, below 1 once it is moved rather than touched.
        return 2.0 - moved / cfg.move_threshold
    if target == "pull":
        # How far inside the reachable area the toy ended (negative: outside), in units of the
        # distance it had to go: 0 where it started, 1 on the area's edge, more the deeper inside
        # (up to the cap), on every side of the area (a toy dragged to its lateral edge is barely retrieved).
        to_go = max(before[0] - area.reach_x, 1e-6)
        inside = min(area.reach_x - after[0], after[1] - area.reach_y[0], area.reach_y[1] - after[1])
        return float(1.0 + inside / to_go)
    axis, sign = {"north": (0, 1.0), "south": (0, -1.0), "west": (1, 1.0), "east": (1, -1.0)}[target]
    return float(sign * d[axis] / cfg.move_threshold)


# --- the iCub's record and its judgement ---------------------------------------------------------
class ICubSceneInfo(NamedTuple):
    """What the judgement knows of the tool-use scene (all from its configuration)."""

    area: TableArea
    toy: ToyShape
    tool: ToolShape


def icub_scene_info(cfg: ICubToolSceneConfig) -> ICubSceneInfo:
    (tx, ty), (sx, sy) = cfg.table_center, cfg.table_size
    w = cfg.reach_half_width
    area = TableArea((tx - sx, tx + sx), (ty - sy, ty + sy), cfg.reach_x, (-w, w))
    return ICubSceneInfo(
        area,
        ToyShape(cfg.toy_radius, cfg.toy_half_height, cfg.table_top),
        # tuple() keeps a list given for the three half extents a tuple
        ToolShape(cfg.tool_handle_length, cfg.tool_handle_radius, cast("tuple[float, float, float]", tuple(cfg.tool_tip_size))),
    )


class ICubRecord(NamedTuple):
    """What one DMP rollout recorded: what was seen, felt and simulated (no labels).

    The pose and distance arrays have one entry per control step (T = steps + 1, the start included).
    """

    frames: Sequence[np.ndarray]  # (H, W, 3) uint8 RGB camera frames, the first at the start, the last at the end
    camera: CameraModel
    tool_position: np.ndarray  # (T, 3) the tool_tip frame from the arm's joints [m]
    tool_quaternion: np.ndarray  # (T, 4) w, x, y, z
    toy_position: np.ndarray  # (T, 3) physics [m]
    tool_toy_distance: np.ndarray  # (T,) physics, capped at FELT_DISTANCE_CAP [m]
    target: str  # the event PI^BB refines toward, "" for none
    failed: bool  # the rollout raised (the physics diverged): nothing after it is evidence
    step_time: np.ndarray  # (T,) s from the rollout's start, one per control step
    settle_time: float  # s the rollout held the movement's last target, waiting for the toy to rest


class ICubJudgement(NamedTuple):
    detected: str  # the HIP units' label (one of LABELS)
    true: str  # the same classifier on the physics
    reward: float  # PI^BB progress toward the target (0 without one)
    seen: Situation  # what was perceived
    felt_distance: float | None  # closest approach to the toy where the first frame showed it (None: not seen there)
    contact: bool  # physics: within contact_distance during the movement
    min_distance: float  # physics: closest tool-toy distance during the movement [m]
    toy_in_reach: bool  # physics: the toy came to rest on the table in the reachable area
    at_rest: bool  # physics: the toy's speed was below rest_speed at the end (it came to rest)
    final: Sighting | None  # the toy as the final frame alone shows it (None: not enough of it visible to place it)


def felt_distance(rec: ICubRecord, scene: ICubSceneInfo, sighting: Sighting | None, cfg: EventConfig) -> float | None:
    """Closest approach of the tool (where the arm's joints put it) to the toy where the first frame
    showed it (``sighting``); None when that frame does not show enough of the toy to place it."""
    if sighting is None or sighting.visible < cfg.min_visible:
        return None
    t = scene.toy
    belief = Cylinder(np.asarray(sighting.xy, float), t.radius, t.table_top, t.table_top + 2 * t.half_height)
    return closest_approach(rec.tool_position, rec.tool_quaternion, scene.tool, belief, cap=FELT_DISTANCE_CAP)


def toy_at_rest(times: np.ndarray, positions: np.ndarray, cfg: EventConfig) -> bool:
    """Whether the toy is at rest at the last of ``times`` (T,) [s], given its ``positions`` (T, 3)
    [m]: its mean speed over the last ``rest_window`` s is below ``rest_speed``. The rollouts end
    their settle phase by this test (:meth:`mindseye.collect.sim.icub_tool.ICubToolScene.play`)."""
    times = np.asarray(times, float)
    if len(times) < 2 or times[-1] - times[0] < cfg.rest_window - 1e-9:
        return False
    j = int(np.searchsorted(times, times[-1] - cfg.rest_window + 1e-9, side="right")) - 1
    distance = float(np.linalg.norm(np.asarray(positions[-1], float) - np.asarray(positions[j], float)))
    return bool(distance < cfg.rest_speed * (times[-1] - times[j]))


def toy_in_reach(position: np.ndarray, scene: ICubSceneInfo) -> bool:
    """Retrieval success (section 4.2): the toy (its centre, (3,)) is on the table in the reachable area."""
    xy = position[:2]
    return bool(position[2] > scene.toy.table_top and scene.area.on_table(xy) and scene.area.in_reach(xy))


def judge_icub(rec: ICubRecord, scene: ICubSceneInfo, cfg: EventConfig, pc: PCMapConfig) -> ICubJudgement:
    """Label and reward one rollout from its record (the judgement collection logs, and relabels)."""
    if rec.failed:
        reward = cfg.lost_reward if rec.target else 0.0
        return ICubJudgement("lost", "lost", reward, Situation(None, None, False), None, False, float("nan"), False, False, None)
    area = scene.area
    toy0, toy1 = rec.toy_position[0], rec.toy_position[-1]
    on_table = toy1[2] > scene.toy.table_top
    at_rest = toy_at_rest(rec.step_time, rec.toy_position, cfg)
    # The movement's distances: after each control step (the start posture is no approach).
    moving = np.asarray(rec.tool_toy_distance[1:], float)
    min_distance = float(moving.min()) if moving.size else FELT_DISTANCE_CAP
    contact = bool((moving <= cfg.contact_distance).any())
    before = toy0[:2]
    truth = Situation(before, toy1[:2] if on_table else None, contact, at_rest)
    sightings = {0: locate_toy(rec.frames[0], rec.camera, scene.toy, pc, cfg)}
    felt = felt_distance(rec, scene, sightings[0], cfg)
    # The robot waits for the toy to rest before it judges (the rollout's settle phase ends then).
    seen = observe(rec.frames, rec.camera, scene.toy, pc, cfg, felt, sightings)._replace(at_rest=at_rest)
    reward = progress(rec.target, before, truth.after, min_distance, contact, area, cfg) if rec.target else 0.0
    if not at_rest and rec.target == "pull":
        reward = min(reward, 1.0)  # a toy still rolling is not retrieved (yet): below any success margin
    last = len(rec.frames) - 1
    final = sightings[last] if last in sightings else locate_toy(rec.frames[last], rec.camera, scene.toy, pc, cfg)
    return ICubJudgement(
        classify(seen, area, cfg),
        classify(truth, area, cfg),
        reward,
        seen,
        felt,
        contact,
        min_distance,
        bool(at_rest and toy_in_reach(toy1, scene)),
        at_rest,
        final if final is not None and final.visible >= cfg.min_visible else None,
    )


def judgement_columns(j: ICubJudgement, rec: ICubRecord) -> dict[str, Any]:
    """The index columns of a judgement (see ``mindseye.dataset.format.ICUB_COLUMNS``)."""
    if rec.failed:
        return {"detected_event": j.detected, "true_event": j.true, "reward": j.reward, "settle_time": rec.settle_time}
    d = rec.toy_position[-1] - rec.toy_position[0]

    def coord(xy: np.ndarray | None, i: int) -> float:
        return float("nan") if xy is None else float(xy[i])

    return {
        "detected_event": j.detected,
        "true_event": j.true,
        "reward": float(j.reward),
        "toy_dx": float(d[0]),
        "toy_dy": float(d[1]),
        "toy_end_x": float(rec.toy_position[-1][0]),
        "toy_end_y": float(rec.toy_position[-1][1]),
        "toy_end_z": float(rec.toy_position[-1][2]),
        "contact": j.contact,
        "min_tool_toy_distance": j.min_distance,
        "toy_in_reach": j.toy_in_reach,
        "toy_at_rest": j.at_rest,
        "settle_time": float(rec.settle_time),
        "felt_tool_toy_distance": float("nan") if j.felt_distance is None else j.felt_distance,
        "seen_before_x": coord(j.seen.before, 0),
        "seen_before_y": coord(j.seen.before, 1),
        "seen_after_x": coord(j.seen.after, 0),
        "seen_after_y": coord(j.seen.after, 1),
        "seen_contact": bool(j.seen.contact),
        "final_seen_x": coord(None if j.final is None else j.final.xy, 0),
        "final_seen_y": coord(None if j.final is None else j.final.xy, 1),
    }


def icub_record(episode: Any) -> ICubRecord:
    """The record of a logged iCub episode (a :class:`~mindseye.dataset.reader.Episode`)."""
    meta = episode.meta
    failed = bool(meta["failed"])
    tool, toy = episode.poses.get("tool_tip"), episode.poses.get("toy")
    evidence = episode.record("evidence") or {}
    if not failed and (tool is None or toy is None or not evidence or episode.camera is None or not len(episode.images)):
        raise DatasetError(
            f"{meta['file']}: episode {meta['episode_id']}: incomplete record (poses, evidence, camera or frames missing)"
        )
    empty = np.zeros((0, 3))
    return ICubRecord(
        frames=list(episode.images),
        camera=episode.camera,
        tool_position=tool.position if tool is not None else empty,
        tool_quaternion=tool.quaternion if tool is not None else np.zeros((0, 4)),
        toy_position=toy.position if toy is not None else empty,
        tool_toy_distance=np.asarray(evidence.get("tool_toy_distance", []), float),
        target=meta.get("target_event") or "",
        failed=failed,
        step_time=np.asarray(evidence.get("step_time", []), float),
        settle_time=float(evidence.get("settle_time", 0.0)),
    )


def relabel(dataset: Any, events: EventConfig | None = None, pc: PCMapConfig | None = None, where=None) -> list[dict[str, Any]]:
    """Judge every episode of an iCub ``dataset`` again, with other thresholds if given.

    Returns one row per episode (``episode_id`` and the judgement columns), in index order. The
    defaults are the thresholds the dataset was collected with (its ``config.yaml``). No simulator.
    """
    cfg = dataset.config.collect
    events = events or cfg.events
    pc = pc or cfg.pc_map
    scene = icub_scene_info(cfg.icub_tool)
    rows = []
    for ep in dataset.episodes(where=where):
        rec = icub_record(ep)
        rows.append({"episode_id": ep.meta["episode_id"], **judgement_columns(judge_icub(rec, scene, events, pc), rec)})
    return rows
