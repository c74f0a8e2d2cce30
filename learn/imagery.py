"""The imagery connection (equation 2, supervised Kohonen), pure numpy: the mental image in PFC.1.

Three kinds, chosen by ``learn.imagery.kind`` (docs/imagery.md measures them side by side):

* ``action`` -- equation 2 as printed: one unit per PMC neuron (action); only the winner (the
  action's unit) moves toward the observed next situation s', ``w[a] += eta a_win (s' - w[a])``. The
  image depends on the action alone: a running average of everything that action led to.
* ``situated`` -- a unit per pair (situation prototype k, action a). The situation's winner is its
  nearest prototype (relative L1 distance); a situation farther than ``new_situation`` from every
  prototype gets a prototype of its own (up to ``max_prototypes``), otherwise the winning prototype
  moves toward it by the same rule; then only the winning unit (k, a) moves toward s'. A lookup: a
  situation unlike any prototype's recalls what happened elsewhere, or nothing.
* ``relative`` (the default) -- what an action does, carried to where the objects are. Every
  training transition is kept; for a situation and an action, the ``neighbours`` transitions of that
  action whose situations are nearest by where each channel's object is and how it is spread
  (centroid and standard deviations in map cells, a channel present in one and absent in the other
  counting as the whole map's diagonal). Each channel of a neighbour is carried to the situation in
  one of two ways (``carry: rigid``, the default): where the neighbour's next map of that channel
  is its own map moved (the IoU of the two, after shifting by the centroid's displacement, at least
  ``rigid_iou``: an object that stayed or slid), the situation's own map is moved by that
  displacement, so its shape and place are kept; otherwise (the arm moved the tool and turned it,
  the hand hid the object) the neighbour's next map is translated by the offset between the
  situation's centroid and the neighbour's. ``carry: after`` always does the latter. The neighbours'
  images are averaged; the extra units (the Fetch's belief and object information) are the
  neighbours' next units, averaged. A pull learned with the toy at one place imagines the toy pulled
  from another.

In every kind an action never experienced imagines no change: nothing is imagined for what was never
done. With ``eta * a_win = 1`` a Kohonen unit holds the last next situation seen, below 1 a running
average; above 1 it overshoots (w -> 2 s' - w for eta = 2, a_win = 1, the paper's values) and never
settles, which the config refuses. A Kohonen unit starts holding the first next situation it sees
(so that a unit seen once is not a blend of a zero map and the truth).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, Protocol, cast

import cv2
import numpy as np

from mindseye.config.learn import ImageryConfig

if TYPE_CHECKING:
    from mindseye.learn.imagined_world import Layout

__all__ = [
    "IMAGERY_KINDS",
    "ActionImagery",
    "Imagery",
    "KernelImagery",
    "RelativeImagery",
    "SituatedImagery",
    "imagery_from_arrays",
    "kohonen_step",
    "make_imagery",
    "register_imagery",
    "map_moments",
    "relative_distance",
    "translate",
    "tricube",
]


class Imagery(Protocol):
    """What the planning world and the scores need of an imagery connection."""

    kind: str

    def fit(self, before: np.ndarray, actions: np.ndarray, after: np.ndarray) -> Imagery: ...

    def imagine(self, situation: np.ndarray, action: int) -> np.ndarray: ...

    def sample(self, situation: np.ndarray, action: int, rng: np.random.Generator) -> np.ndarray:
        """One possible next situation, drawn with ``rng`` (a kind with one image per action returns it)."""
        ...

    def outcomes(self, situation: np.ndarray, action: int) -> tuple[np.ndarray, np.ndarray]:
        """The imagined outcome as a distribution: probabilities (K,) summing to 1 and the next
        situations (K, D) they belong to (a kind with one image: that image, probability 1)."""
        ...

    def arrays(self) -> dict[str, np.ndarray]: ...

    @property
    def units(self) -> int:
        """How many trained units (or kept transitions) the connection holds."""
        ...


def kohonen_step(w: np.ndarray, target: np.ndarray, eta: float, a_win: float) -> np.ndarray:
    """Equation 2 for the winner: ``w + eta * a_win * (target - w)``."""
    return w + eta * a_win * (target - w)


def relative_distance(prototypes: np.ndarray, x: np.ndarray) -> np.ndarray:
    """L1 distance of x (D,) to each prototype (K, D), relative to the larger of their masses."""
    mass = np.maximum(np.abs(prototypes).sum(axis=1), np.abs(x).sum())
    return np.abs(prototypes - x).sum(axis=1) / np.maximum(mass, 1e-12)


def map_moments(planes: np.ndarray) -> np.ndarray:
    """Per channel of a (..., C, h, w) map: (present, column, row, column std, row std, tilt) in
    cells, activation-weighted, where the tilt is the column-row covariance's signed square root (0
    for a blob symmetric about either axis; + and - for a bar turned one way or the other); an
    empty channel is all zeros. Shape (..., C, 6)."""
    planes = np.asarray(planes, float)
    h, w = planes.shape[-2:]
    rows, cols = np.indices((h, w), dtype=float)
    mass = planes.sum(axis=(-2, -1))
    safe = np.where(mass > 1e-9, mass, 1.0)
    cx = (planes * cols).sum(axis=(-2, -1)) / safe
    cy = (planes * rows).sum(axis=(-2, -1)) / safe
    vx = (planes * cols**2).sum(axis=(-2, -1)) / safe - cx**2
    vy = (planes * rows**2).sum(axis=(-2, -1)) / safe - cy**2
    cxy = (planes * (cols * rows)).sum(axis=(-2, -1)) / safe - cx * cy
    present = mass > 1e-9
    spread = [np.sqrt(np.maximum(vx, 0)), np.sqrt(np.maximum(vy, 0)), np.sign(cxy) * np.sqrt(np.abs(cxy))]
    out = np.stack([present, cx, cy, *spread], axis=-1)
    return np.where(present[..., None], out, 0.0)


def translate(plane: np.ndarray, dx: float, dy: float) -> np.ndarray:
    """One (h, w) plane moved by (dx, dy) cells (bilinear; what leaves the map is lost)."""
    if abs(dx) < 1e-9 and abs(dy) < 1e-9:
        return np.asarray(plane, float).copy()
    h, w = plane.shape
    m = np.array([[1.0, 0.0, dx], [0.0, 1.0, dy]])
    moved = cv2.warpAffine(np.asarray(plane, np.float32), m, (w, h), flags=cv2.INTER_LINEAR, borderValue=0.0)
    return moved.astype(float)


@dataclass
class ActionImagery:
    """Equation 2 as printed: a unit per action, the action's unit always the winner."""

    n_actions: int
    layout: Layout
    cfg: ImageryConfig = field(default_factory=ImageryConfig)
    kind: str = field(default="action", init=False)
    images: np.ndarray = field(init=False)  # (A, D)
    trained: np.ndarray = field(init=False)  # (A,) bool

    def __post_init__(self) -> None:
        self.images = np.zeros((self.n_actions, self.layout.dim))
        self.trained = np.zeros(self.n_actions, bool)

    @property
    def units(self) -> int:
        return int(self.trained.sum())

    def update(self, s: np.ndarray, action: int, s_next: np.ndarray) -> None:
        s_next = np.asarray(s_next, float)
        if not self.trained[action]:
            self.images[action], self.trained[action] = s_next, True
        else:
            self.images[action] = kohonen_step(self.images[action], s_next, self.cfg.eta, self.cfg.winner_activation)

    def fit(self, before: np.ndarray, actions: np.ndarray, after: np.ndarray) -> ActionImagery:
        for s, a, s_next in zip(before, actions, after):
            self.update(s, int(a), s_next)
        return self

    def imagine(self, situation: np.ndarray, action: int) -> np.ndarray:
        if not self.trained[action]:
            return np.asarray(situation, float).copy()
        return self.images[action].copy()

    def sample(self, situation: np.ndarray, action: int, rng: np.random.Generator) -> np.ndarray:
        return self.imagine(situation, action)  # one unit per action: one image

    def outcomes(self, situation: np.ndarray, action: int) -> tuple[np.ndarray, np.ndarray]:
        return np.ones(1), self.imagine(situation, action)[None]

    def arrays(self) -> dict[str, np.ndarray]:
        return {"images": self.images, "trained": self.trained}

    def _load(self, arrays: dict[str, np.ndarray]) -> None:
        self.images, self.trained = arrays["images"].astype(float), arrays["trained"].astype(bool)


@dataclass
class SituatedImagery:
    """Prototypes of situations and, per (prototype, action), the imagined next situation."""

    n_actions: int
    layout: Layout
    cfg: ImageryConfig = field(default_factory=ImageryConfig)
    kind: str = field(default="situated", init=False)
    prototypes: np.ndarray = field(init=False)  # (K, D)
    images: np.ndarray = field(init=False)  # (K, A, D) imagined next situations
    trained: np.ndarray = field(init=False)  # (K, A) bool: the unit has seen a transition

    def __post_init__(self) -> None:
        dim = self.layout.dim
        self.prototypes = np.zeros((0, dim))
        self.images = np.zeros((0, self.n_actions, dim))
        self.trained = np.zeros((0, self.n_actions), bool)

    @property
    def units(self) -> int:
        return int(self.trained.sum())

    def winner(self, situation: np.ndarray) -> int:
        """The nearest prototype's index (-1 when there is none)."""
        if not len(self.prototypes):
            return -1
        return int(np.argmin(relative_distance(self.prototypes, situation)))

    def _learn_situation(self, s: np.ndarray) -> int:
        c = self.cfg
        if len(self.prototypes):
            d = relative_distance(self.prototypes, s)
            k = int(np.argmin(d))
            if d[k] <= c.new_situation or len(self.prototypes) >= c.max_prototypes:
                self.prototypes[k] = kohonen_step(self.prototypes[k], s, c.eta, c.winner_activation)
                return k
        self.prototypes = np.vstack([self.prototypes, s])
        self.images = np.concatenate([self.images, np.zeros((1, self.n_actions, self.layout.dim))])
        self.trained = np.vstack([self.trained, np.zeros(self.n_actions, bool)])
        return len(self.prototypes) - 1

    def update(self, s: np.ndarray, action: int, s_next: np.ndarray) -> None:
        """Learn one transition (situation, action index, next situation)."""
        s, s_next = np.asarray(s, float), np.asarray(s_next, float)
        k = self._learn_situation(s)
        c = self.cfg
        if not self.trained[k, action]:
            self.images[k, action] = s_next  # a unit starts holding the first next situation it sees
            self.trained[k, action] = True
        else:
            self.images[k, action] = kohonen_step(self.images[k, action], s_next, c.eta, c.winner_activation)

    def fit(self, before: np.ndarray, actions: np.ndarray, after: np.ndarray) -> SituatedImagery:
        for s, a, s_next in zip(before, actions, after):
            self.update(s, int(a), s_next)
        return self

    def imagine(self, situation: np.ndarray, action: int) -> np.ndarray:
        """The winning unit's image (nearest prototype, this action); the situation unchanged if that
        unit never saw a transition."""
        k = self.winner(situation)
        if k < 0 or not self.trained[k, action]:
            return np.asarray(situation, float).copy()
        return self.images[k, action].copy()

    def sample(self, situation: np.ndarray, action: int, rng: np.random.Generator) -> np.ndarray:
        return self.imagine(situation, action)  # one unit per (prototype, action): one image

    def outcomes(self, situation: np.ndarray, action: int) -> tuple[np.ndarray, np.ndarray]:
        return np.ones(1), self.imagine(situation, action)[None]

    def arrays(self) -> dict[str, np.ndarray]:
        return {"prototypes": self.prototypes, "images": self.images, "trained": self.trained}

    def _load(self, arrays: dict[str, np.ndarray]) -> None:
        self.prototypes = arrays["prototypes"].astype(float)
        self.images = arrays["images"].astype(float)
        self.trained = arrays["trained"].astype(bool)


@dataclass
class RelativeImagery:
    """Every training transition, and for a new situation its nearest ones carried to it."""

    n_actions: int
    layout: Layout
    cfg: ImageryConfig = field(default_factory=ImageryConfig)
    kind: str = field(default="relative", init=False)
    before: np.ndarray = field(init=False)  # (N, D)
    action: np.ndarray = field(init=False)  # (N,)
    after: np.ndarray = field(init=False)  # (N, D)
    _moments: np.ndarray = field(init=False, repr=False)  # (N, C, 6) of ``before``
    _shift: np.ndarray = field(init=False, repr=False)  # (N, C, 2): each channel's centroid displacement (cells)
    _rigid: np.ndarray = field(init=False, repr=False)  # (N, C): the next map is the map moved by ``_shift``

    def __post_init__(self) -> None:
        self._set(np.zeros((0, self.layout.dim)), np.zeros(0, np.int64), np.zeros((0, self.layout.dim)))

    def _set(self, before: np.ndarray, action: np.ndarray, after: np.ndarray) -> None:
        lay = self.layout
        self.before, self.after = np.asarray(before, float), np.asarray(after, float)
        self.action = np.asarray(action, np.int64)
        shape = (-1, lay.channels, lay.height, lay.width)
        maps, nexts = self.before[:, : lay.map_size].reshape(shape), self.after[:, : lay.map_size].reshape(shape)
        self._moments = map_moments(maps)
        following = map_moments(nexts)
        both = (self._moments[..., 0] > 0) & (following[..., 0] > 0)
        self._shift = np.where(both[..., None], following[..., 1:3] - self._moments[..., 1:3], 0.0)
        self._rigid = np.zeros(both.shape, bool)
        for j, c in zip(*np.nonzero(both)):
            moved = translate(maps[j, c], *self._shift[j, c]) >= self.cfg.occupied
            real = nexts[j, c] >= self.cfg.occupied
            union = (moved | real).sum()
            self._rigid[j, c] = union > 0 and (moved & real).sum() / union >= self.cfg.rigid_iou

    @property
    def units(self) -> int:
        return len(self.action)

    @property
    def absent_cost(self) -> float:
        """A channel present in one situation and absent in the other: the map's diagonal, in cells."""
        return float(np.hypot(self.layout.height, self.layout.width))

    def distances(self, situation: np.ndarray, rows: np.ndarray, moments: np.ndarray | None = None) -> np.ndarray:
        """Distance of ``situation`` to the kept transitions ``rows``: per channel, the centroid's and
        the spread's Euclidean distances (cells) where both have the channel, ``absent_cost`` where one
        has it; plus ``absent_cost`` per unit of the extra units' L1 distance over 2 (a different
        belief or colour counts as an absent channel). The spread is the two standard deviations
        (``spread: axes``), or those and the tilt (``spread: tilt``: a bar turned one way is then
        not a bar turned the other). ``moments``: the situation's map_moments, if known."""
        lay = self.layout
        q = map_moments(lay.map(situation)) if moments is None else moments  # (C, 6)
        m = self._moments[rows]  # (n, C, 6)
        both = (m[..., 0] > 0) & (q[:, 0] > 0)
        one = (m[..., 0] > 0) != (q[:, 0] > 0)
        end = 6 if self.cfg.spread == "tilt" else 5
        geometric = np.linalg.norm(m[..., 1:3] - q[:, 1:3], axis=-1) + np.linalg.norm(m[..., 3:end] - q[:, 3:end], axis=-1)
        d = np.where(both, geometric, 0.0).sum(axis=1) + self.absent_cost * one.sum(axis=1)
        if lay.n_extra:
            d = d + self.absent_cost * np.abs(self.before[rows, lay.map_size :] - lay.extra(situation)).sum(axis=1) / 2
        return d

    def fit(self, before: np.ndarray, actions: np.ndarray, after: np.ndarray) -> RelativeImagery:
        self._set(
            np.concatenate([self.before, np.asarray(before, float).reshape(-1, self.layout.dim)]),
            np.concatenate([self.action, np.asarray(actions, np.int64)]),
            np.concatenate([self.after, np.asarray(after, float).reshape(-1, self.layout.dim)]),
        )
        return self

    def neighbours(self, situation: np.ndarray, action: int, moments: np.ndarray | None = None) -> np.ndarray:
        """The kept transitions of ``action`` nearest to ``situation``, nearest first (ties by order)."""
        rows = np.flatnonzero(self.action == action)
        if not rows.size:
            return rows
        d = self.distances(situation, rows, moments)
        return rows[np.argsort(d, kind="stable")[: self.cfg.neighbours]]

    def repeats(self, situation: np.ndarray, action: int, moments: np.ndarray | None = None) -> np.ndarray:
        """The kept transitions of ``action`` whose situations lie within ``same_situation`` of the
        nearest one's situation (in order): the logged repeats of the nearest situation, whose
        outcomes differ by the world's noise. Measured from that situation, not from ``situation``:
        two transitions equally far from a new situation are not repeats of each other."""
        rows = np.flatnonzero(self.action == action)
        if not rows.size:
            return rows
        nearest = rows[np.argmin(self.distances(situation, rows, moments))]
        return rows[self.distances(self.before[nearest], rows, self._moments[nearest]) <= self.cfg.same_situation]

    def recall(self) -> RelativeImagery:
        """The single-repeat recall of these transitions: a ``relative`` imagery of one neighbour
        holding the same transitions (what the default imagery was before the ``kernel`` one)."""
        out = RelativeImagery(self.n_actions, self.layout, replace(self.cfg, kind="relative", neighbours=1))
        out._set(self.before, self.action, self.after)
        return out

    def imagine(self, situation: np.ndarray, action: int) -> np.ndarray:
        situation = np.asarray(situation, float)
        q = map_moments(self.layout.map(situation))  # once: the distances and the offsets both need it
        return self._carry(situation, q, self.neighbours(situation, action, q))

    def sample(self, situation: np.ndarray, action: int, rng: np.random.Generator) -> np.ndarray:
        """One of the repeats of the nearest situation (:meth:`repeats`), drawn uniformly with ``rng``
        and carried to ``situation`` as :meth:`imagine` carries its nearest: over many draws, what the
        action did there as often as it did it. One repeat per draw, whatever ``neighbours`` is."""
        situation = np.asarray(situation, float)
        q = map_moments(self.layout.map(situation))
        rows = self.repeats(situation, action, q)
        return self._carry(situation, q, rows[rng.integers(len(rows))][None] if rows.size else rows)

    def outcomes(self, situation: np.ndarray, action: int) -> tuple[np.ndarray, np.ndarray]:
        return np.ones(1), self.imagine(situation, action)[None]  # the neighbours' average: one image

    def _carry(self, situation: np.ndarray, q: np.ndarray, near: np.ndarray) -> np.ndarray:
        """The transitions ``near``, each channel carried to ``situation`` (moments ``q``), averaged."""
        lay = self.layout
        if not near.size:
            return situation.copy()
        own = lay.map(situation)
        rigid = self.cfg.carry == "rigid"
        planes = np.zeros((lay.channels, lay.height, lay.width))
        for j in near:
            nxt, m = lay.map(self.after[j]), self._moments[j]
            for c in range(lay.channels):
                if q[c, 0] > 0 and m[c, 0] > 0 and rigid and self._rigid[j, c]:  # this object, moved as that one
                    planes[c] += translate(own[c], *self._shift[j, c])
                elif q[c, 0] > 0 and m[c, 0] > 0:  # that next map, carried to where this situation's object is
                    planes[c] += translate(nxt[c], q[c, 1] - m[c, 1], q[c, 2] - m[c, 2])
                else:
                    planes[c] += nxt[c]
        planes /= len(near)
        extra = self.after[near, lay.map_size :].mean(axis=0) if lay.n_extra else None
        return lay.pack(np.clip(planes, 0.0, 1.0), extra)

    def arrays(self) -> dict[str, np.ndarray]:
        # single precision is exact: the maps are float32 cell fractions, the extra units 0 or 1
        return {"before": self.before.astype(np.float32), "action": self.action, "after": self.after.astype(np.float32)}

    def _load(self, arrays: dict[str, np.ndarray]) -> None:
        self._set(arrays["before"], arrays["action"], arrays["after"])


def tricube(u: np.ndarray) -> np.ndarray:
    """The tricube kernel ``(1 - |u|^3)^3`` for ``|u| < 1``, else 0: compact, so a transition farther
    than the bandwidth has no weight at all."""
    u = np.abs(np.asarray(u, float))
    return np.where(u < 1.0, (1.0 - np.minimum(u, 1.0) ** 3) ** 3, 0.0)


@dataclass
class KernelImagery(RelativeImagery):
    """What an action does as a distribution over the outcomes seen near the situation, shrunk
    towards the action's mean shift where nothing near was seen; its two widths chosen by validation.

    For a situation s and an action a, with the action's ``outcomes`` nearest training transitions
    j = 1..K at neighbour distances d_1 <= ... <= d_K (:meth:`RelativeImagery.distances`, in cells),
    the bandwidth ratio h and the reach r:

        w_j = tricube((d_j - d_1) / (h d_1))  (w_j = 1 where d_j = d_1),     alpha = tricube(d_1 / r),
        P(outcome j) = alpha w_j / sum_k w_k,     P(prior) = 1 - alpha,

    where outcome j is transition j carried to s as :class:`RelativeImagery` carries it, and the
    prior is the action's mean shift (every channel of s translated by the mean displacement of that
    channel's centroid over the action's training transitions: the baseline of
    :mod:`mindseye.learn.scoring`), with the nearest transition's extra units. The bandwidth grows
    with the nearest distance (a balloon estimator): transitions less than h d_1 farther than the
    nearest share its probability, so a query at a logged situation (d_1 = 0) draws on that
    situation's repeats alone, and one between logged situations on those about as near. The reach
    says how far the nearest may be before the imagery trusts the mean shift instead.
    The two limits are exact: a query at a training situation that has one repeat and no other
    transition within h of it recalls that repeat (alpha = 1, one weight); a query at least r from
    every transition of the action imagines the mean shift (alpha = 0). The repeats of one situation
    (distance 0 from each other) share its probability equally: a skill that retrieved in 1 of 3
    repeats is imagined retrieving with probability 1/3.

    Both are chosen by leave-one-out validation on the training transitions only, h among
    ``bandwidths`` and r among ``reaches``: every transition is imagined from the others (its own displacement left out of
    the mean shift too) and scored by the per-cell Brier score of its occupancy (the probability that
    a cell holds at least ``occupied`` of its channel, against whether the real next map does); the
    lowest mean wins (on a tie the smaller bandwidth, then the smaller reach). ``imagine`` returns the
    distribution's mean situation.
    """

    kind: str = field(default="kernel", init=False)
    bandwidth: float = field(default=1.0, init=False)  # h (a ratio), set by fit's validation
    reach: float = field(default=1.0, init=False)  # r [cells], set by fit's validation
    validation: dict[tuple[float, float], float] = field(default_factory=dict, init=False)  # (h, r) -> leave-one-out Brier
    _seen: np.ndarray = field(init=False, repr=False)  # (N, C) the channel is present before and after
    _shift_sum: np.ndarray = field(init=False, repr=False)  # (A, C, 2) sum of the seen displacements
    _shift_n: np.ndarray = field(init=False, repr=False)  # (A, C) how many were seen

    def _set(self, before: np.ndarray, action: np.ndarray, after: np.ndarray) -> None:
        super()._set(before, action, after)
        lay = self.layout
        following = map_moments(self.after[:, : lay.map_size].reshape(-1, lay.channels, lay.height, lay.width))
        self._seen = (self._moments[..., 0] > 0) & (following[..., 0] > 0)
        self._shift_sum = np.zeros((self.n_actions, lay.channels, 2))
        self._shift_n = np.zeros((self.n_actions, lay.channels))
        np.add.at(self._shift_sum, self.action, np.where(self._seen[..., None], self._shift, 0.0))
        np.add.at(self._shift_n, self.action, self._seen.astype(float))

    def fit(self, before: np.ndarray, actions: np.ndarray, after: np.ndarray) -> KernelImagery:
        super().fit(before, actions, after)
        (self.bandwidth, self.reach), self.validation = self._validate()
        return self

    def mean_shift(self, action: int, leave_out: int | None = None) -> np.ndarray:
        """(C, 2) the action's mean centroid displacement per channel (0 where never seen), without
        the training transition ``leave_out``."""
        total, n = self._shift_sum[action].copy(), self._shift_n[action].copy()
        if leave_out is not None and self._seen[leave_out].any():
            total -= np.where(self._seen[leave_out][:, None], self._shift[leave_out], 0.0)
            n -= self._seen[leave_out]
        return np.where(n[:, None] > 0, total / np.maximum(n, 1.0)[:, None], 0.0)

    def _prior(self, situation: np.ndarray, action: int, nearest: int | None, leave_out: int | None = None) -> np.ndarray:
        """The mean-shift outcome: every channel of ``situation`` translated by the action's mean
        displacement; the extra units those after the ``nearest`` transition (else unchanged)."""
        lay = self.layout
        shift = self.mean_shift(action, leave_out)
        own = lay.map(situation)
        planes = np.stack([translate(own[c], *shift[c]) for c in range(lay.channels)])
        extra = None
        if lay.n_extra:
            extra = self.after[nearest, lay.map_size :] if nearest is not None else lay.extra(situation)
        return lay.pack(planes, extra)

    def _nearest(
        self, situation: np.ndarray, action: int, q: np.ndarray, leave_out: int | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """The action's ``outcomes`` nearest training transitions (nearest first, ties by order) and
        their distances, without ``leave_out``."""
        rows = np.flatnonzero(self.action == action)
        if leave_out is not None:
            rows = rows[rows != leave_out]
        if not rows.size:
            return rows, np.zeros(0)
        d = self.distances(situation, rows, q)
        order = np.argsort(d, kind="stable")[: self.cfg.outcomes]
        return rows[order], d[order]

    @staticmethod
    def _weights(d: np.ndarray, h: float, r: float) -> tuple[np.ndarray, float]:
        """Each neighbour's probability (K,) and the prior's, for distances ``d`` (nearest first)."""
        if not d.size:
            return np.zeros(0), 1.0
        if d[0] > 0:
            w = tricube((d - d[0]) / (h * d[0]))
        else:
            w = (d == d[0]).astype(float)  # at a logged situation: its repeats alone
        alpha = float(tricube(d[0] / r))
        return (alpha * w / w.sum() if alpha > 0 else np.zeros_like(w)), 1.0 - alpha

    def outcomes(self, situation: np.ndarray, action: int) -> tuple[np.ndarray, np.ndarray]:
        situation = np.asarray(situation, float)
        if not np.any(self.action == action):
            return np.ones(1), situation.copy()[None]  # an action never done: no change
        q = map_moments(self.layout.map(situation))
        near, d = self._nearest(situation, action, q)
        p, prior = self._weights(d, self.bandwidth, self.reach)
        keep = p > 0
        probs = list(p[keep])
        nexts = [self._carry(situation, q, np.array([j])) for j in near[keep]]
        if prior > 0:
            probs.append(prior)
            nexts.append(self._prior(situation, action, int(near[0])))
        return np.asarray(probs), np.stack(nexts)

    def imagine(self, situation: np.ndarray, action: int) -> np.ndarray:
        p, nexts = self.outcomes(situation, action)
        return p @ nexts

    def sample(self, situation: np.ndarray, action: int, rng: np.random.Generator) -> np.ndarray:
        """One outcome drawn with ``rng`` by its probability."""
        p, nexts = self.outcomes(situation, action)
        return nexts[rng.choice(len(p), p=p)].copy() if len(p) > 1 else nexts[0].copy()

    def _validate(self) -> tuple[tuple[float, float], dict[tuple[float, float], float]]:
        """Leave-one-out over the training transitions: the mean per-cell Brier score of the
        occupancy for every (bandwidth, reach) of ``bandwidths`` x ``reaches``; the best pair and
        every pair's score."""
        grid = [(float(h), float(r)) for h in self.cfg.bandwidths for r in self.cfg.reaches]
        lay, occ = self.layout, self.cfg.occupied
        total = np.zeros(len(grid))
        for i in range(len(self.action)):
            s, a, q = self.before[i], int(self.action[i]), self._moments[i]
            real = self.after[i, : lay.map_size] >= occ
            near, d = self._nearest(s, a, q, leave_out=i)
            prior = self._prior(s, a, None, leave_out=i)[: lay.map_size] >= occ
            carried = [self._carry(s, q, np.array([j]))[: lay.map_size] >= occ for j in near]
            cells = np.stack(carried).astype(float) if carried else np.zeros((0, lay.map_size))
            for g, (h, r) in enumerate(grid):
                p, p_prior = self._weights(d, h, r)
                prob = p @ cells + p_prior * prior
                total[g] += float(np.mean((prob - real) ** 2))
        scores = total / max(len(self.action), 1)
        best = min(range(len(grid)), key=lambda g: (scores[g], grid[g]))
        return grid[best], dict(zip(grid, (float(v) for v in scores)))

    def arrays(self) -> dict[str, np.ndarray]:
        out = super().arrays()
        out["bandwidth"], out["reach"] = np.array(self.bandwidth), np.array(self.reach)
        out["validation"] = np.array([(h, r, v) for (h, r), v in self.validation.items()]).reshape(-1, 3)
        return out

    def _load(self, arrays: dict[str, np.ndarray]) -> None:
        super()._load(arrays)
        self.bandwidth, self.reach = float(arrays["bandwidth"]), float(arrays["reach"])
        self.validation = {(h, r): v for h, r, v in np.asarray(arrays["validation"], float).reshape(-1, 3).tolist()}


IMAGERY_KINDS: dict[str, Callable[[int, Layout, ImageryConfig], Any]] = {
    "action": ActionImagery,
    "situated": SituatedImagery,
    "relative": RelativeImagery,
    "kernel": KernelImagery,
}  # name -> the class (n_actions, layout, cfg) of that kind: ``learn.imagery.kind`` picks one


def register_imagery(name: str) -> Callable[[type], type]:
    """Register an imagery class under ``name`` (a class decorator, dm_control's ``@SUITE.add``):
    :func:`make_imagery` builds it for ``learn.imagery.kind: name`` and :func:`imagery_from_arrays`
    reads it back from a model. The class takes ``(n_actions, layout, cfg)``, sets ``kind = name``,
    follows :class:`Imagery`, and restores itself from its :meth:`arrays` in ``_load(arrays)``.
    docs/operations.md ("A new imagery kind") has the recipe."""

    def add(cls: type) -> type:
        if name in IMAGERY_KINDS:
            raise ValueError(f"imagery kind {name!r} is registered already")
        IMAGERY_KINDS[name] = cls
        return cls

    return add


def make_imagery(n_actions: int, layout: Layout, cfg: ImageryConfig) -> Imagery:
    """An untrained imagery of the kind ``cfg.kind``."""
    if cfg.kind not in IMAGERY_KINDS:
        raise ValueError(f"learn.imagery.kind: {cfg.kind!r} is not a registered imagery kind ({', '.join(IMAGERY_KINDS)})")
    return cast(Imagery, IMAGERY_KINDS[cfg.kind](n_actions, layout, cfg))


def imagery_from_arrays(arrays: dict[str, np.ndarray], n_actions: int, layout: Layout, cfg: ImageryConfig) -> Imagery:
    """The imagery a model's arrays hold (``kind`` among them), with ``cfg``'s other settings."""
    kind = str(arrays["kind"]) if "kind" in arrays else ""
    if kind not in IMAGERY_KINDS:
        raise ValueError(f"model arrays hold no imagery kind of {sorted(IMAGERY_KINDS)} (got {kind!r}): learn again")
    out = IMAGERY_KINDS[kind](n_actions, layout, cfg)
    out._load(arrays)
    return out
