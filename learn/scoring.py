"""How well the imagery imagines, against two baselines, and how much the world itself repeats (no I/O).

Every score is a binary intersection over union at the map's own resolution: a cell is occupied in a
channel when at least ``occupied`` of it is that channel's colour; a transition's IoU pools the cells
of all channels (and each channel is also scored alone). A prediction of nothing where the real next
map holds nothing scores 1, so that every prediction is scored over the same transitions (``empty``
counts those whose real next map is empty). Two baselines stand beside the imagery:

* no change: the next map is the map before;
* mean shift: each channel's map before, translated by the mean displacement of that channel's
  centroid over the action's training transitions (no displacement for an action never trained).

A transition "moved" when its object moved: the logged physics displacement against the scene's
threshold (the iCub's toy, the Fetch's object), or for a dataset without physics a channel's centroid
moving at least ``moved_cells`` map cells (:mod:`mindseye.learn.transitions`).

The repeat agreement is the IoU of two logged repeats of the same transition with each other (same
start, same action): what a perfect imagery could reach through the world's own noise.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Sequence
from itertools import combinations
from typing import Any

import numpy as np

from mindseye.config.learn import ImageryConfig
from mindseye.learn.imagery import Imagery, KernelImagery, RelativeImagery, map_moments, translate
from mindseye.learn.imagined_world import Layout
from mindseye.learn.transitions import Transitions

__all__ = [
    "binary_iou",
    "centroid_shifts",
    "goal_calibration",
    "goal_probability",
    "imagery_scores",
    "mean_shift",
    "mean_shift_predict",
    "repeat_agreement",
]


def binary_iou(pred: np.ndarray, real: np.ndarray) -> float | None:
    """|pred & real| / |pred | real| of two boolean arrays; None when both are empty."""
    union = int(np.count_nonzero(pred | real))
    return None if union == 0 else int(np.count_nonzero(pred & real)) / union


def centroid_shifts(before: np.ndarray, after: np.ndarray, layout: Layout) -> np.ndarray:
    """(N, C, 2) displacement (columns, rows) of each channel's centroid; NaN where a channel is
    empty before or after."""
    shape = (-1, layout.channels, layout.height, layout.width)
    mb = map_moments(np.asarray(before)[:, : layout.map_size].reshape(shape))
    ma = map_moments(np.asarray(after)[:, : layout.map_size].reshape(shape))
    out = ma[..., 1:3] - mb[..., 1:3]
    out[(mb[..., 0] == 0) | (ma[..., 0] == 0)] = np.nan
    return out


def mean_shift(train: Transitions, n_actions: int) -> np.ndarray:
    """(A, C, 2): per action and channel the mean centroid displacement over its training transitions
    (0 where the action, or the channel in it, was never seen moving)."""
    shifts = centroid_shifts(train.before, train.after, train.layout)
    out = np.zeros((n_actions, train.layout.channels, 2))
    for a in range(n_actions):
        rows = shifts[train.action == a]
        if len(rows):
            seen = ~np.isnan(rows[..., 0])
            for c in range(train.layout.channels):
                if seen[:, c].any():
                    out[a, c] = rows[seen[:, c], c].mean(axis=0)
    return out


def mean_shift_predict(before: np.ndarray, action: int, shifts: np.ndarray, layout: Layout) -> np.ndarray:
    """The mean-shift baseline's next situation: each channel of ``before`` translated by the action's
    mean displacement (extra units unchanged)."""
    planes = layout.map(before)
    a = int(action)
    moved = np.stack([translate(planes[c], *shifts[a, c]) if a < len(shifts) else planes[c] for c in range(layout.channels)])
    return layout.pack(moved, layout.extra(before) if layout.n_extra else None)


def _scores(
    preds: dict[str, np.ndarray], probs: dict[str, np.ndarray], real: np.ndarray, rows: np.ndarray, channel_names: Sequence[str]
) -> dict[str, Any]:
    """Mean IoUs over ``rows`` of each prediction (boolean (N, C, h, w)), all channels pooled and per
    channel: every prediction over the same transitions, nothing imagined where nothing is scoring 1;
    and each prediction's per-cell Brier score (``probs``: the probability of each cell being occupied,
    the name's ``_iou`` read as ``_brier``), the mean over the rows of the mean over the cells."""

    def mean(pred: np.ndarray, channels: slice | int) -> float | None:
        values = [binary_iou(pred[i, channels], real[i, channels]) for i in rows]
        return float(np.mean([1.0 if v is None else v for v in values])) if values else None

    def brier(prob: np.ndarray, channels: slice | int) -> float | None:
        if not len(rows):
            return None
        return float(np.mean([np.mean((prob[i, channels] - real[i, channels]) ** 2) for i in rows]))

    out: dict[str, Any] = {"transitions": int(len(rows)), "empty": int(sum(not real[i].any() for i in rows))}
    out |= {name: mean(pred, slice(None)) for name, pred in preds.items()}
    out |= {_brier_name(name): brier(prob, slice(None)) for name, prob in probs.items()}
    out["channels"] = {
        ch: {name: mean(pred, c) for name, pred in preds.items()} | {_brier_name(n): brier(p, c) for n, p in probs.items()}
        for c, ch in enumerate(channel_names)
    }
    return out


def _brier_name(iou_name: str) -> str:
    return iou_name.removesuffix("iou") + "brier"


def imagery_scores(
    imagery: Imagery, train: Transitions, test: Transitions, n_actions: int, channel_names: Sequence[str], cfg: ImageryConfig
) -> dict[str, Any]:
    """The imagery's binary IoU and per-cell Brier score on the held-out transitions ``test``, beside
    the no-change and the mean-shift baselines (fitted on ``train``), over ``all`` of them, those that
    ``moved`` and those whose real next map is not empty (``seen``). The imagery's IoU reads the mean
    of its imagined distribution; its Brier score the probability of each cell's occupancy over the
    distribution's outcomes (a baseline's is 0 or 1)."""
    lay = test.layout
    shape = (len(test), lay.channels, lay.height, lay.width)

    def occupied(situations: np.ndarray) -> np.ndarray:
        return np.asarray(situations)[:, : lay.map_size].reshape(shape) >= cfg.occupied

    shifts = mean_shift(train, n_actions)
    imagined, probability = [], []
    for s, a in zip(test.before, test.action):
        p, nexts = imagery.outcomes(s, int(a))
        imagined.append(p @ nexts)
        probability.append(p @ (nexts[:, : lay.map_size] >= cfg.occupied))
    shifted = [mean_shift_predict(s, int(a), shifts, lay) for s, a in zip(test.before, test.action)]
    empty = np.zeros((0, lay.dim))
    preds = {
        "iou": occupied(np.stack(imagined) if imagined else empty),
        "no_change_iou": occupied(test.before),
        "mean_shift_iou": occupied(np.stack(shifted) if shifted else empty),
    }
    probs = {name: pred.astype(float) for name, pred in preds.items()}
    probs["iou"] = np.stack(probability).reshape(shape) if probability else np.zeros(shape)
    real = occupied(test.after)
    seen = np.flatnonzero(real.any(axis=(1, 2, 3)))
    out = {
        "kind": imagery.kind,
        "units": imagery.units,
        "occupied": cfg.occupied,
        "transitions": len(test),
        "all": _scores(preds, probs, real, np.arange(len(test)), channel_names),
        "moved": _scores(preds, probs, real, np.flatnonzero(test.moved), channel_names),
        "seen": _scores(preds, probs, real, seen, channel_names),
        "repeat_agreement": repeat_agreement(
            np.concatenate([train.group, test.group]), np.concatenate([train.after, test.after]), lay, cfg.occupied
        ),
    }
    if isinstance(imagery, KernelImagery):
        out["bandwidth"], out["reach"] = imagery.bandwidth, imagery.reach
        out["validation_brier"] = {f"{h:g} {r:g}": v for (h, r), v in imagery.validation.items()}
    return out


def goal_probability(imagery: Imagery, situation: np.ndarray, action: int, reward: Callable[[np.ndarray], float]) -> float:
    """The probability over the imagery's imagined outcomes of ``action`` in ``situation`` that the
    next situation is the goal (``reward`` >= 1)."""
    p, nexts = imagery.outcomes(situation, action)
    return float(sum(pk for pk, n in zip(p, nexts) if reward(n) >= 1.0))


def goal_calibration(imagery: Imagery, test: Transitions, reward: Callable[[np.ndarray], float]) -> dict[str, Any]:
    """How well the imagery's probability of the goal after one action matches what the logged
    transitions ``test`` did: per transition, :func:`goal_probability` against whether its real next
    situation is the goal (``reward`` >= 1). The Brier score of those probabilities, and that of the
    single-repeat recall (:meth:`RelativeImagery.recall`, for an imagery that keeps its
    transitions), with the share of transitions that reached the goal."""
    out: dict[str, Any] = {"transitions": len(test), "goal_rate": None, "brier": None}
    if not len(test):
        return out
    real = np.array([reward(s) >= 1.0 for s in test.after], float)
    probs = np.array([goal_probability(imagery, s, int(a), reward) for s, a in zip(test.before, test.action)])
    out["goal_rate"], out["brier"] = float(real.mean()), float(np.mean((probs - real) ** 2))
    if isinstance(imagery, RelativeImagery):
        recall = imagery.recall()
        hits = np.array([goal_probability(recall, s, int(a), reward) for s, a in zip(test.before, test.action)])
        out["recall_brier"] = float(np.mean((hits - real) ** 2))
    return out


def repeat_agreement(group: np.ndarray, after: np.ndarray, lay: Layout, occupied: float) -> dict[str, Any]:
    """Mean binary IoU of the next maps of every pair of transitions in the same repeat group (a
    non-empty ``group``), all channels pooled (two empty maps agree: 1); None without a pair."""
    members: dict[str, list[int]] = defaultdict(list)
    for i, g in enumerate(group):
        if g:
            members[str(g)].append(i)
    maps = np.asarray(after)[:, : lay.map_size] >= occupied
    values = [binary_iou(maps[i], maps[j]) for rows in members.values() for i, j in combinations(rows, 2)]
    return {"pairs": len(values), "iou": float(np.mean([1.0 if v is None else v for v in values])) if values else None}
