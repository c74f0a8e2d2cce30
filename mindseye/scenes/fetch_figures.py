"""Figures of the Fetch world (experiment 2) from the index rows of a ``fetch_sort`` dataset.

What the learn and evaluate stages rely on the collected world to give (no simulator, no files):

* **colour detection** (section 5.2, the object-information units): of the images before an action
  that show the object, the fraction whose detected colour (``detected_color``) is the scene's
  (``color``); the images that show no object (the hand covers it after AC) are counted apart. The
  units keep the colour last detected along the sequence (:func:`object_units`), and their agreement
  over every action is reported too;
* **only ML and MR move the object sideways** (section 5.3: they "are the only actions that can lead
  the model to achieve the users' goals"): the fraction of the other actions that moved it at least
  ``moved_threshold`` along y (``object_dy``), knocked off or not, and the fraction whose outcome is
  anything but ``not_moved``;
* **the image after an action shows the object**: of the actions that leave it on the table, the
  fraction whose after-image locates it (``seen_after_x, seen_after_y`` within ``locate_tolerance``
  of ``object_after_x, object_after_y``), for ML and MR and for the other actions, and per action.

Failed episodes are left out of every figure.

:func:`sorting_possible` reads a robot's test-task episodes (every action from the
task's start, then the actions of ``fetch_sort.test_then`` after each) and says per task whether
some logged sequence of at most ``max_steps`` actions put the object on its colour's side, judged
as the evaluate stage judges a test: from the task's start to the sequence's end.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any, NamedTuple

import numpy as np

from mindseye.config.collect import SortingConfig
from mindseye.events import fetch_outcome
from mindseye.vocab import ACTIONS, MOVE_ACTIONS

__all__ = ["Rate", "SortingFigures", "format_sorting_figures", "locates", "object_units", "sorting_figures", "sorting_possible"]

Row = Mapping[str, Any]


class Rate(NamedTuple):
    count: int  # type: ignore[assignment]  # shadows tuple.count; tests read rate.count
    total: int

    @property
    def fraction(self) -> float:
        return self.count / self.total if self.total else math.nan

    def __str__(self) -> str:
        return f"{self.count}/{self.total} = {100 * self.fraction:.1f} %" if self.total else "0/0"


class SortingFigures(NamedTuple):
    color_agreement: Rate  # before-images showing the object whose detected colour is the scene's
    color_unseen: int  # before-images showing no object
    units_agreement: Rate  # every action: the object-information units (colour carried along) agree
    nonmove_sideways: Rate  # non-move actions that moved the object sideways past the threshold
    nonmove_moved: Rate  # non-move actions whose outcome is not not_moved (pushed, knocked off)
    visible_moves: Rate  # ML and MR leaving the object on the table whose after-image locates it
    visible_others: Rate  # the same for the other actions
    visible_by_action: dict[str, Rate]  # the same per action, in ACTIONS order


def _rate(flags: Iterable[bool]) -> Rate:
    flags = list(flags)
    return Rate(sum(flags), len(flags))


def _number(value: Any) -> float:
    return math.nan if value is None else float(value)


def locates(row: Row, tolerance: float) -> bool:
    """Whether the episode's after-image places the object within ``tolerance`` (m) of where it is."""
    dx = _number(row["seen_after_x"]) - _number(row["object_after_x"])
    dy = _number(row["seen_after_y"]) - _number(row["object_after_y"])
    return bool(math.hypot(dx, dy) <= tolerance)  # NaN (not seen) compares False


def object_units(rows: Iterable[Row]) -> dict[int, str]:
    """The colour in the object-information units before each action (episode id -> colour, "" if
    none yet): the colour detected in the episode's before-image, or, where the hand hides the object,
    the one detected last along its sequence (the ``parent_episode`` chain)."""
    units: dict[int, str] = {}
    # A step is logged after the step before it, so its parent has the smaller id: in id order every
    # parent's units are known before its children's.
    for r in sorted(rows, key=lambda r: r["episode_id"]):
        units[r["episode_id"]] = r["detected_color"] or units.get(r["parent_episode"], "")
    return units


def sorting_figures(rows: Iterable[Row], moved_threshold: float = 0.05, locate_tolerance: float = 0.02) -> SortingFigures:
    """The figures of a ``fetch_sort`` index (rows as :attr:`mindseye.dataset.Dataset.rows` gives them)."""
    rows = list(rows)
    units = object_units(rows)
    done = [r for r in rows if not r["failed"]]
    seen = [r for r in done if r["detected_color"]]
    others = [r for r in done if r["action"] not in MOVE_ACTIONS]
    on_table = [r for r in done if r["outcome"] != "knocked_off"]
    by_action = {a: _rate(locates(r, locate_tolerance) for r in on_table if r["action"] == a) for a in ACTIONS}
    return SortingFigures(
        color_agreement=_rate(r["detected_color"] == r["color"] for r in seen),
        color_unseen=len(done) - len(seen),
        units_agreement=_rate(units[r["episode_id"]] == r["color"] for r in done),
        nonmove_sideways=_rate(abs(r["object_dy"]) >= moved_threshold for r in others),
        nonmove_moved=_rate(r["outcome"] != "not_moved" for r in others),
        visible_moves=_rate(locates(r, locate_tolerance) for r in on_table if r["action"] in MOVE_ACTIONS),
        visible_others=_rate(locates(r, locate_tolerance) for r in on_table if r["action"] not in MOVE_ACTIONS),
        visible_by_action=by_action,
    )


def format_sorting_figures(rows: Iterable[Row], cfg: SortingConfig | None = None) -> list[str]:
    """The figures as lines for ``mindseye inspect``; ``cfg`` is the dataset's (its thresholds),
    the defaults without it. No lines for rows of another scene."""
    rows = [r for r in rows if r.get("scene") == "fetch_sort"]
    if not rows:
        return []
    cfg = cfg or SortingConfig()
    f = sorting_figures(rows, cfg.moved_threshold, cfg.locate_tolerance)
    per_action = ", ".join(f"{a} {100 * r.fraction:.0f} %" for a, r in f.visible_by_action.items() if r.total)
    return [
        "Fetch world:",
        f"  colour detection agrees with the scene: {f.color_agreement} of the before-images that show the object "
        f"({f.color_unseen} show none); the object-information units (colour carried along the sequence) "
        f"agree on {f.units_agreement} of all actions",
        f"  non-move actions that moved the object sideways >= {cfg.moved_threshold:g} m: {f.nonmove_sideways}; "
        f"that moved it at all (outcome other than not_moved): {f.nonmove_moved}",
        f"  after-images that locate the object within {cfg.locate_tolerance:g} m (object on the table): "
        f"ML/MR {f.visible_moves}; other actions {f.visible_others}",
        f"  per action: {per_action}",
    ]


def sorting_possible(
    rows: Iterable[Mapping[str, Any]], robot: int, goals: Mapping[str, str], threshold: float, max_steps: int
) -> dict[int, bool]:
    """Per test task of ``robot``: whether some logged sequence of at most ``max_steps`` actions from
    the task's start moved the object to its colour's side (``goals``: colour -> "left" / "right";
    ``threshold``: ``fetch_sort.moved_threshold``). A task with no test episodes is left out; the
    logged sequences are the depth-1 and depth-2 ones, so a longer budget can only be undercounted."""
    mine = [r for r in rows if r["individual"] == robot and r.get("split") == "test" and not r["failed"]]
    start: dict[int, tuple[float, float]] = {}
    for r in sorted(mine, key=lambda r: r["episode_id"]):
        if r["depth"] == 1:
            start.setdefault(int(r["test_task"]), (float(r["object_x"]), float(r["object_y"])))
    out = {k: False for k in start}
    for r in mine:
        k = int(r["test_task"])
        if k not in start or r["depth"] > max_steps or r["outcome"] == "knocked_off":
            continue
        x0, y0 = start[k]
        label = fetch_outcome(np.array([x0, y0, 0.0]), np.array([r["object_after_x"], r["object_after_y"], 0.0]), True, threshold)
        out[k] |= label == f"moved_{goals[r['color']]}"
    return out
