"""Transitions made from logged episodes, through the core's reader and perception only.

A transition is the situation before an action (the PC map of the episode's first frame, and for the
Fetch its belief and object-information units), the action (the skill's PMC neuron, or the Fetch
action), and the situation after it (the last frame's map, the belief after, the units after).
Chained experience episodes give transitions from situations reached by a first skill.

Which transitions are held out for scoring the imagery: whole repeats, never random episodes, so that
near-identical repeats do not leak (the iCub: the last experience repeat; the Fetch: its odd-numbered
random sequences; a generic dataset: its test split, or its last fifth). The Fetch's test-position
episodes are read only to score the imagery where the robot never trained.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from mindseye.config.collect import PCMapConfig
from mindseye.dataset.generic import channel_planes, map_channels
from mindseye.dataset.reader import Dataset
from mindseye.dataset.splits import held_out_episodes
from mindseye.errors import DatasetError
from mindseye.learn.imagined_world import Layout
from mindseye.perception.camera import CameraModel
from mindseye.perception.pc_map import centroid, detect_color, object_map, pc_map
from mindseye.scenes.fetch_figures import object_units
from mindseye.vocab import ACTIONS, BELIEFS, COLORS, EVENTS, belief_after

__all__ = ["Transitions", "fetch_transitions", "generic_transitions", "icub_transitions", "learn_map_config", "one_hot"]


@dataclass
class Transitions:
    """Parallel arrays, one entry per transition."""

    layout: Layout
    episode_id: np.ndarray  # (N,)
    action: np.ndarray  # (N,) PMC neuron (iCub) or action index (Fetch)
    before: np.ndarray  # (N, D) situations
    after: np.ndarray  # (N, D)
    held_out: np.ndarray  # (N,) bool
    moved: np.ndarray  # (N,) bool: the toy (object) moved at least the move threshold (physics)
    effect: np.ndarray  # (N,) bool: the action had its effect (iCub: caused its skill's event)
    event: np.ndarray  # (N,) index into EVENTS of the detected event, -1 for none / lost
    start: np.ndarray  # (N,) str: the posture (iCub, "" for a chained episode) or colour (Fetch) at Init
    parent_action: np.ndarray  # (N,) the first skill's neuron of a chained episode, -1 otherwise
    group: np.ndarray  # (N,) str: transitions of one non-empty group repeat each other (same start, action)
    camera: CameraModel | None

    def select(self, mask: np.ndarray) -> Transitions:
        fields = {k: getattr(self, k)[mask] for k in self.__dataclass_fields__ if isinstance(getattr(self, k), np.ndarray)}
        return replace(self, **fields)

    def __len__(self) -> int:
        return len(self.action)


def one_hot(index: int, n: int) -> np.ndarray:
    out = np.zeros(n)
    if index >= 0:
        out[index] = 1.0
    return out


def learn_map_config(pc: PCMapConfig, width: int, height: int) -> PCMapConfig:
    """The dataset's colour bands at the learn stage's map resolution."""
    return replace(pc, map_width=width, map_height=height)


def _arrays(layout: Layout, rows: list[dict[str, Any]], camera: CameraModel | None) -> Transitions:
    def col(k: str, dtype: Any) -> np.ndarray:
        return np.array([r[k] for r in rows], dtype=dtype)

    def maps(k: str) -> np.ndarray:
        return np.stack([r[k] for r in rows]) if rows else np.zeros((0, layout.dim))

    return Transitions(
        layout,
        col("episode_id", np.int64),
        col("action", np.int64),
        maps("before"),
        maps("after"),
        col("held_out", bool),
        col("moved", bool),
        col("effect", bool),
        col("event", np.int64),
        col("start", object),
        col("parent_action", np.int64),
        col("group", object),
        camera,
    )


def icub_transitions(ds: Dataset, individual: int, width: int, height: int) -> Transitions:
    """The experience transitions of one explored iCub individual (every one of its skills)."""
    cfg = ds.config.collect
    pc = learn_map_config(cfg.pc_map, width, height)
    layout = Layout(2, height, width)
    rows = [r for r in ds.rows if r["individual"] == individual and r["phase"] == "experience" and not r["failed"]]
    held = held_out_episodes(ds.scene, rows)  # the last repeat (mindseye.dataset.splits)
    neuron_of = {r["episode_id"]: r["neuron"] for r in rows}
    posture_of = {r["episode_id"]: r["posture"] for r in rows}
    wanted = {r["episode_id"] for r in rows}
    out, camera = [], None
    for ep in ds.episodes(lambda r: r["episode_id"] in wanted):
        m = ep.meta
        camera = camera or ep.camera
        shift = float(np.hypot(m["toy_dx"], m["toy_dy"]))
        detected = m["detected_event"]
        out.append(
            {
                "episode_id": m["episode_id"],
                "action": m["neuron"],
                "before": layout.pack(pc_map(ep.images[0], pc)),
                "after": layout.pack(pc_map(ep.images[-1], pc)),
                # with one repeat there is no repeat to hold out: everything trains, nothing is scored
                "held_out": m["episode_id"] in held,
                "moved": shift >= cfg.events.move_threshold,
                "effect": detected == m["skill_event"],
                "event": EVENTS.index(detected) if detected in EVENTS else -1,
                "start": "" if m["chain_parent"] >= 0 else m["posture"],
                "parent_action": neuron_of.get(m["chain_parent"], -1) if m["chain_parent"] >= 0 else -1,
                # the repeats of a skill from a posture (and of a chain: its first skill, then this one)
                "group": f"{posture_of.get(m['chain_parent'], m['posture'])}/{neuron_of.get(m['chain_parent'], '')}/"
                f"{m['neuron']}",
            }
        )
    out.sort(key=lambda r: r["episode_id"])
    return _arrays(layout, out, camera)


def fetch_units(color: str) -> np.ndarray:
    return one_hot(COLORS.index(color) if color in COLORS else -1, len(COLORS))


def fetch_transitions(ds: Dataset, individual: int, width: int, height: int, split: str = "train") -> Transitions:
    """The transitions of one Fetch robot: its exploration tree and its random sequences (the odd-
    numbered sequences held out to score the imagery). The test tasks are not learned from: with
    ``split="test"`` their episodes are read, every one held out, to score how the imagery carries
    over to positions it never trained on.

    The situation is the object map, then the belief (Table 2) and the object-information units. An
    action had its effect (the affordance's evidence, section 5.2) when ML or MR moved the object
    sideways the way it pushes, or another action reached its target; the N/A belief trains nothing.
    """
    cfg = ds.config.collect
    pc = learn_map_config(cfg.pc_map, width, height)
    layout = Layout(1, height, width, len(BELIEFS) + len(COLORS), (len(BELIEFS), len(COLORS)))
    rows = [r for r in ds.rows if r["individual"] == individual and r["split"] == split and not r["failed"]]
    units = object_units(rows)
    # The random sequences: the even-numbered train (the affordance, the imagery and Q learn from the
    # robot's own experience), the odd-numbered are held out to score the imagery; the test tasks'
    # episodes all are (mindseye.dataset.splits).
    held = held_out_episodes(ds.scene, rows)
    wanted = {r["episode_id"] for r in rows}
    threshold = cfg.fetch_sort.moved_threshold
    min_pixels = cfg.fetch_sort.min_object_pixels
    out, camera = [], None
    for ep in ds.episodes(lambda r: r["episode_id"] in wanted):
        m = ep.meta
        camera = camera or ep.camera
        before_units = units[m["episode_id"]]
        after_units = detect_color(ep.images[-1], pc, min_pixels) or before_units
        action = m["action"]
        pushes = {"ML": "moved_left", "MR": "moved_right"}
        effect = (m["outcome"] == pushes[action]) if action in pushes else bool(m["reached"])
        out.append(
            {
                "episode_id": m["episode_id"],
                "action": ACTIONS.index(action),
                "before": layout.pack(
                    object_map(ep.images[0], pc),
                    np.r_[one_hot(BELIEFS.index(m["belief"]), len(BELIEFS)), fetch_units(before_units)],
                ),
                "after": layout.pack(
                    object_map(ep.images[-1], pc),
                    np.r_[one_hot(BELIEFS.index(belief_after(action)), len(BELIEFS)), fetch_units(after_units)],
                ),
                "held_out": m["episode_id"] in held,
                "moved": float(np.hypot(m["object_dx"], m["object_dy"])) >= threshold,
                "effect": effect and m["belief"] != "N/A",
                "event": -1,
                "start": m["color"] if m["belief"] == "Init" else "",
                "parent_action": -1,
                # the tree's first actions and the random sequences' repeat each other at Init
                "group": f"{m['test_task']}/{m['color']}/{action}" if m["belief"] == "Init" else "",
            }
        )
    out.sort(key=lambda r: r["episode_id"])
    return _arrays(layout, out, camera)


def generic_transitions(
    ds: Dataset, individual: int, width: int, height: int, moved_cells: float
) -> tuple[Transitions, tuple[str, ...]]:
    """The transitions of one source of a generic dataset (:mod:`mindseye.dataset.generic`): the PC
    map of its declared map channels in the first and the last frame, the action as an index into the
    dataset's sorted distinct action labels (also returned). Held out: the ``test`` split, or, where
    the dataset gives no split, its last fifth (the last fifth of the source's episodes by id, a
    block, so that a held-out episode's near-copies recorded beside it are held out with it). Without
    physics, a transition moved when a channel's centroid moved at least ``moved_cells`` cells."""
    channels = map_channels(ds.info, str(ds.root / "info.json"))
    rows = [r for r in ds.rows if not r["failed"] and r["n_images"] >= 2]
    names = tuple(sorted({str(r["action"]) for r in rows}))
    split = any(r["split"] for r in rows)
    mine = {r["episode_id"] for r in rows if r["individual"] == individual}
    last_fifth = set(sorted(mine)[len(mine) - len(mine) // 5 :]) if len(mine) >= 5 else set()
    layout = Layout(len(channels), height, width)
    size = (width, height)
    out = []
    for ep in ds.episodes(lambda r: r["episode_id"] in mine):
        m = ep.meta
        first = {name: found[0][1] for name, found in ep.masks.items() if found}
        last = {name: found[-1][1] for name, found in ep.masks.items() if found}
        try:
            before = channel_planes(ep.images[0], channels, first, size)
            after = channel_planes(ep.images[-1], channels, last, size)
        except DatasetError as exc:
            raise DatasetError(f"{ds.root}: episode {m['episode_id']}: {exc}") from None
        out.append(
            {
                "episode_id": m["episode_id"],
                "action": names.index(str(m["action"])),
                "before": layout.pack(before),
                "after": layout.pack(after),
                "held_out": m["split"] == "test" if split else m["episode_id"] in last_fifth,
                "moved": _centroid_moved(before, after, moved_cells),
                "effect": True,
                "event": -1,
                "start": "",
                "parent_action": -1,
                "group": "",
            }
        )
    out.sort(key=lambda r: r["episode_id"])
    return _arrays(layout, out, None), names


def _centroid_moved(before: np.ndarray, after: np.ndarray, cells: float) -> bool:
    """Whether a channel present before and after has its centroid moved at least ``cells`` cells."""
    for b, a in zip(before, after):
        cb, ca = centroid(b), centroid(a)
        if cb is not None and ca is not None and float(np.hypot(*(ca - cb))) >= cells:
            return True
    return False
