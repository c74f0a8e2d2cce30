"""Training one individual's connections from its transitions, and scoring them (no I/O).

* the Hebbian affordance: iCub C2 (PC -> PMC) and C1 (PC -> HIP) on the experience where a skill
  caused its event; Fetch C1 (PC + beliefs + object units -> PMC) on the centre episodes whose
  action had its effect (:mod:`mindseye.learn.transitions`);
* the imagery (supervised Kohonen) on every training transition;
* the planning strategy's Q: ``cycles`` training cycles in the planning world, each one trial from
  every start situation; trained again from zero for every number of cycles asked for.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from mindseye.config.learn import LearnConfig
from mindseye.learn.hebbian import train_hebbian
from mindseye.learn.imagery import Imagery
from mindseye.learn.qlearning import LinearQ
from mindseye.learn.transitions import Transitions, one_hot
from mindseye.learn.world import Layout, PlanningWorld, greedy, trial

__all__ = ["Model", "SCORE_SHAPE", "imagery_scores", "iou", "train_model"]

SCORE_SHAPE = (24, 32)  # the imagery is scored at this map size (height, width), whatever the configured one


@dataclass
class Model:
    """What the learn stage writes for one individual (the arrays go to ``weights.npz``)."""

    layout: Layout
    allowed: np.ndarray  # (n_neurons,) bool: neurons with a bound skill (the Fetch: all eight actions)
    affordance: np.ndarray  # (n_neurons, n_inputs)
    imagery: Imagery
    q: dict[int, np.ndarray]  # training cycles -> Q weights (n_neurons, q inputs)
    event: np.ndarray | None = None  # iCub C1: (n_events, map size)
    metrics: dict = field(default_factory=dict)
    planning_steps: dict[int, int] = field(default_factory=dict)  # cycles -> imagined actions used
    planning_seconds: dict[int, float] = field(default_factory=dict)  # cycles -> CPU time of the training in imagination

    def arrays(self) -> dict[str, np.ndarray]:
        out = {
            "allowed": self.allowed,
            "affordance": self.affordance,
            **{f"imagery_{k}": v for k, v in self.imagery.arrays().items()},
        }
        out.update({f"q_{c}": w for c, w in self.q.items()})
        if self.event is not None:
            out["event"] = self.event
        return out


def _score_maps(maps: np.ndarray, layout: Layout) -> np.ndarray:
    """(N, channels, 24, 32): each map channel area-averaged to the scoring size."""
    h, w = SCORE_SHAPE
    out = np.empty((len(maps), layout.channels, h, w))
    for i, s in enumerate(maps):
        for c, plane in enumerate(layout.map(s)):
            out[i, c] = cv2.resize(plane.astype(np.float32), (w, h), interpolation=cv2.INTER_AREA)
    return out


def iou(a: np.ndarray, b: np.ndarray) -> float | None:
    """Soft intersection over union of two non-negative maps: sum(min) / sum(max); None if both empty."""
    union = float(np.maximum(a, b).sum())
    if union <= 1e-9:
        return None
    return float(np.minimum(a, b).sum()) / union


def imagery_scores(imagery: Imagery, test: Transitions, channel_names: Sequence[str], moved_channel: int) -> dict:
    """IoU of imagined and real next maps at 24x32, per channel, beside the no-change baseline (the
    next map = the map before), over all held-out transitions and over those in which the toy
    (object) moved; transitions whose real next map is empty in a channel are left out, and counted."""
    layout = test.layout
    imagined = np.stack([imagery.imagine(s, int(a)) for s, a in zip(test.before, test.action)]) if len(test) else test.after
    real, pred, base = (_score_maps(x, layout) for x in (test.after, imagined, test.before))
    out: dict = {"transitions": len(test), "moved": int(test.moved.sum())}
    for subset, rows in (("all", np.arange(len(test))), ("moved", np.flatnonzero(test.moved))):
        for c, name in enumerate(channel_names):
            if subset == "moved" and c != moved_channel:
                continue
            # a transition whose real next map is empty in this channel is left out (and counted)
            kept = [i for i in rows if real[i, c].sum() > 1e-9]
            out[f"{subset}_{name}_iou"] = float(np.mean([iou(pred[i, c], real[i, c]) for i in kept])) if kept else None
            out[f"{subset}_{name}_no_change"] = float(np.mean([iou(base[i, c], real[i, c]) for i in kept])) if kept else None
            out[f"{subset}_{name}_empty_pairs"] = len(rows) - len(kept)
    return out


def train_model(
    train: Transitions,
    n_neurons: int,
    allowed: np.ndarray,
    starts: dict[str, np.ndarray],
    reward: Callable[[np.ndarray], float],
    cfg: LearnConfig,
    rng: Callable[[int], np.random.Generator],
    cycles: Sequence[int],
    affordance_inputs: int,
    n_events: int = 0,
) -> Model:
    """Train one individual: affordance, (event,) imagery, and Q for each number of ``cycles``.

    ``starts``: start situations by name; ``rng(c)``: the generator of the Q training with c cycles
    (so each count is reproducible on its own); ``affordance_inputs``: how many leading situation
    values the affordance reads (the iCub's map; the Fetch's map, beliefs and units).
    """
    layout = train.layout
    caused = train.select(train.effect)
    post = np.stack([one_hot(int(a), n_neurons) for a in caused.action]) if len(caused) else np.zeros((0, n_neurons))
    affordance = train_hebbian(caused.before[:, :affordance_inputs], post, n_neurons, cfg.hebbian)
    event = None
    if n_events:
        seen = train.select(train.event >= 0)
        hip = np.stack([one_hot(int(e), n_events) for e in seen.event]) if len(seen) else np.zeros((0, n_events))
        event = train_hebbian(seen.before[:, : layout.map_size], hip, n_events, cfg.hebbian)
    imagery = Imagery(n_neurons, layout.dim, cfg.imagery).fit(train.before, train.action, train.after)
    model = Model(layout, np.asarray(allowed, bool), affordance, imagery, {}, event)
    p = cfg.planning
    for c in cycles:
        t0 = time.process_time()
        world = PlanningWorld(imagery, reward)
        q = LinearQ(n_neurons, layout.q_dim(cfg.q), cfg.q)
        g = rng(c)
        for _ in range(c):
            for start in starts.values():
                trial(world, q, start, layout, model.allowed, p.max_steps, cfg.choice, g, affordance)
        model.q[c] = q.w
        model.planning_steps[c] = world.steps
        model.planning_seconds[c] = time.process_time() - t0
    return model


def greedy_success(
    model: Model, cycles: int, starts: dict[str, np.ndarray], reward: Callable[[np.ndarray], float], cfg: LearnConfig
) -> dict:
    """Whether the learned Q (with ``cycles`` training cycles) reaches the goal greedily in imagination."""
    q = LinearQ(*model.q[cycles].shape, cfg.q)
    q.w = model.q[cycles]
    out = {}
    for name, start in starts.items():
        t = greedy(
            PlanningWorld(model.imagery, reward), q, start, model.layout, model.allowed, cfg.planning.max_steps, model.affordance
        )
        out[name] = {"success": t.success, "actions": list(t.actions)}
    return out
