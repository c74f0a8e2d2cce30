"""Training one individual's connections from its transitions, and scoring them (no I/O).

* the Hebbian affordance: iCub C2 (PC -> PMC) and C1 (PC -> HIP) on the experience where a skill
  caused its event; Fetch C1 (PC + beliefs + object units -> PMC) on the centre episodes whose
  action had its effect (:mod:`mindseye.learn.transitions`);
* the imagery (:mod:`mindseye.learn.imagery`, of the kind the config names) on every training transition;
* per variant (``paper``, ``ours``: :func:`mindseye.config.learn.variant_config`), the affordance on
  that variant's input, and the planning strategy's Q: ``cycles`` training cycles in the planning
  world, each one trial from every start situation, trained again from zero for every number of
  cycles asked for; and one run trained until its greedy policy settles
  (:mod:`mindseye.learn.convergence`), with the learning curve's checkpoints along it.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from mindseye.config.learn import LearnConfig, variant_config
from mindseye.learn.convergence import greedy_policy, train_cycles
from mindseye.learn.hebbian import train_hebbian
from mindseye.learn.imagery import Imagery, make_imagery
from mindseye.learn.imagined_world import Layout, PlanningWorld, affordance_input, greedy, success_probability, trial
from mindseye.learn.qlearning import LinearQ
from mindseye.learn.transitions import Transitions, one_hot

__all__ = ["Model", "Run", "greedy_success", "probe_situations", "train_model"]


@dataclass
class Run:
    """One variant's Q training for one individual (its figures go to the model card)."""

    cycles: list[int]  # the fixed numbers of cycles trained from zero (hypotheses 1 and 2, experiment 2)
    converged: int | None = None  # the cycle at which the converged run's policy settled (None: the cap)
    rewarded: int | None = None  # its first cycle with a trial at the goal
    steps: dict[str, int] = field(default_factory=dict)  # "10", "converged", "curve_5" -> imagined actions used
    seconds: dict[str, float] = field(default_factory=dict)  # the same keys -> CPU seconds of that training

    def card(self) -> dict:
        return {"cycles": self.cycles, "converged": self.converged, "rewarded": self.rewarded, "steps": self.steps}


@dataclass
class Model:
    """What the learn stage writes for one individual (the arrays go to ``weights.npz``)."""

    layout: Layout
    allowed: np.ndarray  # (n_neurons,) bool: neurons with a bound skill (the Fetch: all eight actions)
    imagery: Imagery
    probes: np.ndarray  # (P, D) the situations whose greedy choice decides convergence
    affordance: dict[str, np.ndarray] = field(default_factory=dict)  # variant -> (n_neurons, its inputs)
    q: dict[str, np.ndarray] = field(default_factory=dict)  # "<variant>_<10 | converged | curve_5>" -> Q weights
    runs: dict[str, Run] = field(default_factory=dict)  # variant -> its training
    event: np.ndarray | None = None  # iCub C1: (n_events, map size)
    metrics: dict = field(default_factory=dict)

    def arrays(self) -> dict[str, np.ndarray]:
        out = {
            "allowed": self.allowed,
            "probes": self.probes,
            "imagery_kind": np.array(self.imagery.kind),
            **{f"imagery_{k}": v for k, v in self.imagery.arrays().items()},
        }
        out.update({f"affordance_{v}": w for v, w in self.affordance.items()})
        out.update({f"q_{k}": w for k, w in self.q.items()})
        if self.event is not None:
            out["event"] = self.event
        return out


def probe_situations(train: Transitions, starts: dict[str, np.ndarray]) -> np.ndarray:
    """The convergence probes: the start situations and every situation one logged action after them
    (the training transitions from those starts), (P, D)."""
    after = train.after[np.isin(train.start, list(starts))]
    return np.concatenate([np.stack(list(starts.values())), after]) if starts else after


def _planning_world(
    imagery: Imagery, reward: Callable[[np.ndarray], float], vc: LearnConfig, g: np.random.Generator
) -> PlanningWorld:
    """The world a variant trains in: with ``planning.imagined: sampled`` its imagined steps draw
    from ``g`` (the training's own generator); with ``expected`` Q learns the expectation over the
    imagined outcomes and the trial goes on from the likeliest (``successor: likeliest``) or from
    one drawn from ``g``; else each step is the imagery's one image."""
    imagined, drawn = vc.planning.imagined, vc.planning.successor == "drawn"
    rng = g if imagined == "sampled" or (imagined == "expected" and drawn) else None
    return PlanningWorld(imagery, reward, rng=rng, expected=imagined == "expected")


def _cycle(world: PlanningWorld, q: LinearQ, starts: dict[str, np.ndarray], model: Model, affordance, cfg, g) -> bool:
    """One training cycle in imagination: a trial from every start; whether any reached the goal."""
    hit = False
    for start in starts.values():
        hit |= trial(world, q, start, model.layout, model.allowed, cfg.planning.max_steps, cfg.choice, g, affordance).success
    return hit


def _train_converged(
    model: Model, variant: str, vc: LearnConfig, starts: dict[str, np.ndarray], world: PlanningWorld, g: np.random.Generator
) -> None:
    """A variant's Q trained in imagination until its greedy policy settles, with the curve's checkpoints."""
    run, p, affordance = model.runs[variant], vc.planning, model.affordance[variant]
    q, t0 = LinearQ(len(model.allowed), model.layout.q_dim(vc.q), vc.q), time.process_time()

    def cycle(c: int) -> bool:
        hit = _cycle(world, q, starts, model, affordance, vc, g)
        if c in p.curve:
            run.steps[f"curve_{c}"], run.seconds[f"curve_{c}"] = world.steps, time.process_time() - t0
        return hit

    def policy() -> tuple[int, ...]:
        return greedy_policy(q, model.layout, model.probes, model.allowed, affordance)

    curve = train_cycles(cycle, q, policy, p.curve, p.patience, p.cycles_converged)
    run.converged, run.rewarded = curve.converged, curve.rewarded
    model.q[f"{variant}_converged"] = curve.weights
    model.q.update({f"{variant}_curve_{c}": w for c, w in curve.checkpoints.items()})
    run.steps["converged"], run.seconds["converged"] = world.steps, time.process_time() - t0


def train_model(
    train: Transitions,
    n_neurons: int,
    allowed: np.ndarray,
    starts: dict[str, dict[str, np.ndarray]],
    reward: Callable[[np.ndarray], float],
    cfg: LearnConfig,
    rng: Callable[[str, int | str], np.random.Generator],
    cycles: Sequence[int],
    affordance_inputs: int,
    n_events: int = 0,
) -> Model:
    """Train one individual: (event,) imagery, and for every variant its affordance, its Q for each
    number of ``cycles`` (each from zero) and its Q trained to convergence with the learning curve's
    checkpoints.

    ``starts``: ``"tests"`` and ``"all"`` -> start situations by name (a variant trains from the ones its
    ``planning.train_starts`` names; the probes come from all); ``rng(variant, c)``: the generator of a
    variant's training with c cycles (``"converged"`` for the converged run, ``"affordance"`` for the
    order of the affordance's examples when ``hebbian.order`` is ``shuffled``), so each is reproducible
    on its own; ``affordance_inputs``: how many leading situation values the paper's affordance
    reads (the iCub's map; the Fetch's map, beliefs and units).
    """
    layout = train.layout
    caused = train.select(train.effect)
    post = np.stack([one_hot(int(a), n_neurons) for a in caused.action]) if len(caused) else np.zeros((0, n_neurons))
    event = None
    if n_events:
        seen = train.select(train.event >= 0)
        hip = np.stack([one_hot(int(e), n_events) for e in seen.event]) if len(seen) else np.zeros((0, n_events))
        event = train_hebbian(seen.before[:, : layout.map_size], hip, n_events, cfg.hebbian)
    imagery = make_imagery(n_neurons, layout, cfg.imagery).fit(train.before, train.action, train.after)
    model = Model(layout, np.asarray(allowed, bool), imagery, probe_situations(train, starts["all"]), event=event)
    for variant in cfg.variants:
        vc = variant_config(cfg, variant)
        pre = [affordance_input(s, layout, vc.q, affordance_inputs) for s in caused.before]
        width = layout.q_dim(vc.q) if vc.q.input == "blocks" else affordance_inputs
        order = np.arange(len(pre))
        if vc.hebbian.order == "shuffled":
            order = rng(variant, "affordance").permutation(len(pre))
        pre_x = np.stack(pre)[order] if pre else np.zeros((0, width))
        affordance = train_hebbian(pre_x, post[order], n_neurons, vc.hebbian)
        model.affordance[variant] = affordance
        mine = starts[vc.planning.train_starts]
        run = model.runs[variant] = Run(sorted(cycles))
        for c in run.cycles:
            q, g = LinearQ(n_neurons, layout.q_dim(vc.q), vc.q), rng(variant, c)
            t0, world = time.process_time(), _planning_world(imagery, reward, vc, g)
            for _ in range(c):
                _cycle(world, q, mine, model, affordance, vc, g)
            model.q[f"{variant}_{c}"] = q.w
            run.steps[str(c)], run.seconds[str(c)] = world.steps, time.process_time() - t0
        g = rng(variant, "converged")
        _train_converged(model, variant, vc, mine, _planning_world(imagery, reward, vc, g), g)
    return model


def greedy_success(
    model: Model, variant: str, key: str, starts: dict[str, np.ndarray], reward: Callable[[np.ndarray], float], cfg: LearnConfig
) -> dict:
    """Whether a variant's learned Q (``key``: "10", "converged", ...) reaches the goal greedily in
    imagination (in the variant's planning world, following the most probable outcome), and the
    probability that it does over every imagined outcome (:func:`success_probability`)."""
    vc = variant_config(cfg, variant)
    w = model.q[f"{variant}_{key}"]
    n_actions, dim = w.shape
    q = LinearQ(n_actions, dim, vc.q)
    q.w = w
    expected = vc.planning.imagined == "expected"
    out = {}
    for name, start in starts.items():
        world = PlanningWorld(model.imagery, reward, expected=expected)
        t = greedy(world, q, start, model.layout, model.allowed, vc.planning.max_steps, model.affordance[variant])
        p = success_probability(
            PlanningWorld(model.imagery, reward, expected=True), q, start, model.layout, model.allowed,
            vc.planning.max_steps, model.affordance[variant],
        )  # fmt: skip
        out[name] = {"success": t.success, "actions": list(t.actions), "probability": p}
    return out
