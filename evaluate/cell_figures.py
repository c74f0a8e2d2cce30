"""The experiments' figures from the per-test rows (pure: no simulator, no I/O).

* Experiment 1, per hypothesis, strategy, situation and age: the success rate with its Wilson
  interval (the physics' judgement, and the camera's), the fraction of individuals for whom some
  sequence of their skills could retrieve the toy ("what was possible", :mod:`mindseye.scenes.icub_figures`),
  and per hypothesis, situation and age the paired planning-minus-reactive comparison
  (:func:`mindseye.evaluate.stats.paired`).
* The cost of training per individual, planning against reactive.
* Experiment 2, per number of training cycles: each robot's success rate over its tests, the
  fraction of robots at 100 %, and a proper and an improper robot's PMC activation at Init.
* Trained to convergence, per variant and choice: experiment 1's success per situation pooled over
  the ages beside "possible" and the share of its tests that chose a plan the world allows (with
  their success: what is left is the world's noise), experiment 2's robots at 100 % and tests,
  with the cycles it took.

Every figure but the converged ones is of one variant's softmax tests at fixed cycles
(:func:`select`), as the paper reports them.

Ages follow section 4.6: hypothesis 1, 2-6 events = 14-22 months; hypothesis 2, the configured
training cycles in increasing order (2, 4, 6, 8, 10) = 14-22 months.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mindseye.evaluate.stats import Paired, Rate, paired, wilson
from mindseye.vocab import EVENTS

__all__ = [
    "PAPER",
    "Calibration",
    "calibration",
    "ceiling_figures",
    "CeilingFigures",
    "CellFigures",
    "ConvergedFigures",
    "CurvePoint",
    "converged_figures",
    "cost_to_level",
    "curve_figures",
    "select",
    "RobotFigures",
    "age_of_cycles",
    "age_of_events",
    "cost_figures",
    "judgement_agreement",
    "replay_agreement",
    "robot_figures",
    "tool_use_figures",
]

# The paper's reported success (section 4.7, read off Figs. 7 and 8; None where it gives no value), %.
PAPER: dict[str, dict[str, list[float | None]]] = {
    "h1": {"tool_behind_toy": [100, 90, 90, 90, 90], "tool_far_from_toy": [0, 10, 40, 45, 60]},
    "h2": {"tool_behind_toy": [60, None, None, None, None], "tool_far_from_toy": [20, None, None, None, None]},
}
PAPER_PERFECT_ROBOTS = 0.10  # section 5.5: about 10 % of the robots complete all 10 tests


def select(rows: Iterable[Mapping[str, Any]], variant: str, choice: str = "softmax", converged: bool = False) -> list:
    """The rows (or costs) of one variant's tests with one choice, at fixed cycles or converged
    (rows written before the variants existed count as the paper's softmax tests)."""
    return [
        r
        for r in rows
        if r.get("variant", "paper") == variant
        and r.get("choice", "softmax") == choice
        and bool(r.get("converged", False)) == converged
    ]


def age_of_events(n_events: int) -> int:
    """Hypothesis 1: 2, 3, 4, 5, 6 events = 14, 16, 18, 20, 22 months."""
    return 14 + 2 * (n_events - 2)


def age_of_cycles(cycles: int, cycles_h2: Sequence[int]) -> int:
    """Hypothesis 2: the i-th configured number of training cycles = 14 + 2 i months."""
    return 14 + 2 * sorted(cycles_h2).index(cycles)


@dataclass(frozen=True)
class CellFigures:
    hypothesis: str  # "h1" | "h2"
    x: int  # n_events (h1) or training cycles (h2)
    age: int  # months
    situation: str
    rates: dict[str, Rate]  # strategy -> physics-judged success
    camera: dict[str, Rate]  # strategy -> camera-judged success
    possible: float | None  # fraction of the cell's individuals for whom some sequence could retrieve the toy
    paired: Paired | None  # planning minus reactive, paired by individual (None unless both strategies ran)
    ceiling: float | None = None  # mean over the cell's infants of the best logged plan's replay success (plan_ceiling)


def tool_use_figures(
    rows: Iterable[Mapping[str, Any]], cycles: int, cycles_h2: Sequence[int], level: float = 0.95, margin: float = 0.10
) -> list[CellFigures]:
    """Both hypotheses' cells from experiment 1's rows (``rows`` may hold other experiments' rows)."""
    rows = [r for r in rows if r["experiment"] == "tool_use"]
    most = len(EVENTS)  # hypothesis 2's infants own all six skills (the learn stage trains their other cycles)
    cells: dict[tuple[str, int, str], list[Mapping[str, Any]]] = defaultdict(list)
    for r in rows:
        if r["cycles"] == cycles:
            cells[("h1", r["n_events"], r["situation"])].append(r)
        if r["n_events"] == most and r["cycles"] in cycles_h2:
            cells[("h2", r["cycles"], r["situation"])].append(r)
    out = []
    for (hyp, x, situation), mine in sorted(cells.items()):
        by: defaultdict[str, dict[int, Mapping[str, Any]]] = defaultdict(dict)  # strategy -> infant -> row
        for r in mine:
            by[r["strategy"]][r["infant"]] = r
        rates = {s: wilson(sum(r["success"] for r in v.values()), len(v), level) for s, v in by.items()}
        camera = {s: wilson(sum(r["success_camera"] for r in v.values()), len(v), level) for s, v in by.items()}
        comparison = None
        if "planning" in by and "reactive" in by:
            both = sorted(set(by["planning"]) & set(by["reactive"]))
            comparison = paired(
                [by["planning"][i]["success"] for i in both], [by["reactive"][i]["success"] for i in both], level, margin
            )
        individuals = {r["infant"]: r["possible"] for r in mine if r["possible"] is not None}
        possible = float(np.mean(list(individuals.values()))) if individuals else None
        ceilings = {r["infant"]: r["ceiling"] for r in mine if r.get("ceiling") is not None}
        ceiling = float(np.mean(list(ceilings.values()))) if ceilings else None
        age = age_of_events(x) if hyp == "h1" else age_of_cycles(x, cycles_h2)
        out.append(CellFigures(hyp, x, age, situation, rates, camera, possible, comparison, ceiling))
    return out


def cost_figures(costs: Iterable[Mapping[str, Any]], cycles: int) -> dict[str, dict[str, float]]:
    """Mean training cost per individual at ``cycles`` cycles, per strategy: simulator steps, skills
    executed, imagined actions, CPU seconds."""
    by = defaultdict(list)
    for c in costs:
        if c["cycles"] == cycles:
            by[c["strategy"]].append(c)
    keys = ("physics_steps", "actions", "imagined", "cpu_s")
    return {s: {k: float(np.mean([c[k] for c in v])) for k in keys} | {"individuals": len(v)} for s, v in by.items()}


def judgement_agreement(rows: Iterable[Mapping[str, Any]], experiment: str) -> dict[str, float]:
    """How often the imagined outcome of a test's actions, the individual's own camera goal and the
    camera's judgement agree with the physics' judgement (fractions of the experiment's tests)."""
    mine = [r for r in rows if r["experiment"] == experiment and not r["failed"]]
    if not mine:
        return {}
    ok = np.array([r["success"] for r in mine])
    return {
        "tests": len(mine),
        "success": float(ok.mean()),
        **{
            f"{k}_agrees": float(np.mean(np.array([r[k] for r in mine]) == ok))
            for k in ("goal_imagined", "goal_seen", "success_camera")
        },
    }


@dataclass(frozen=True)
class Calibration:
    """How well an imagined probability of the goal matches the rate at which the world reaches it:
    over (skill, start) pairs with ``n`` replays each, the Brier score of the probability against every
    replay's outcome, ``sum_i (p - y_i)^2 / n = (p - rate)^2 + rate (1 - rate)`` per pair, weighted by
    its replays; and the reliability table: per bin of the probability, the replays' mean probability
    and their rate of the goal."""

    pairs: int
    replays: int
    brier: float
    bins: tuple[tuple[float, float, int], ...]  # (mean imagined probability, replays' goal rate, replays) per non-empty bin


def calibration(replays: Iterable[Mapping[str, Any]], key: str = "imagined_goal", n_bins: int = 5) -> Calibration | None:
    """:class:`Calibration` of the replay rows' ``key`` (a probability of the goal per skill and start)
    against their ``replays_retrieved`` of ``replays``; None where no row holds both."""
    rows = [r for r in replays if r.get(key) is not None and r.get("replays")]
    if not rows:
        return None
    p = np.array([float(r[key]) for r in rows])
    n = np.array([int(r["replays"]) for r in rows], float)
    rate = np.array([r["replays_retrieved"] for r in rows], float) / n
    brier = float(np.sum(n * ((p - rate) ** 2 + rate * (1 - rate))) / n.sum())
    edges = np.minimum((p * n_bins).astype(int), n_bins - 1)
    bins = tuple(
        (float(np.average(p[edges == b], weights=n[edges == b])), float(np.average(rate[edges == b], weights=n[edges == b])),
         int(n[edges == b].sum()))
        for b in range(n_bins) if (edges == b).any()
    )  # fmt: skip
    return Calibration(len(rows), int(n.sum()), brier, bins)


def replay_agreement(replays: Iterable[Mapping[str, Any]]) -> dict[str, float]:
    """Whether the logged experience and the simulator agree on what one skill does from a posture:
    over the (skill, posture) pairs whose logged repeats retrieved the toy in their majority, the
    fraction that retrieve it in the majority of their replays (``retrieving``), the same for the
    pairs that did not (``failing``: the fraction that do not retrieve in their replays either), and
    both pooled (``all``); with the number of pairs of each kind."""
    logged, replayed = [], []
    for r in replays:
        if r["logged_repeats"] and r["replays"] and r.get("second", -1) == -1:  # one skill alone
            logged.append(2 * r["logged_retrieved"] > r["logged_repeats"])
            replayed.append(2 * r["replays_retrieved"] > r["replays"])
    if not logged:
        return {}
    a, b = np.array(logged), np.array(replayed)
    out: dict[str, float] = {"pairs": len(a), "retrieving_pairs": int(a.sum()), "all": float(np.mean(a == b))}
    out["retrieving"] = float(b[a].mean()) if a.any() else float("nan")
    out["failing"] = float((~b[~a]).mean()) if (~a).any() else float("nan")
    return out


@dataclass(frozen=True)
class RobotFigures:
    cycles: int
    rates: dict[int, float]  # robot -> fraction of its tests that succeeded (physics)
    camera_rates: dict[int, float]
    perfect: Rate  # robots at 100 %
    tests: Rate  # all tests pooled
    proper: int | None  # a robot at 100 % (the one with the lowest id), for Fig. 12a
    improper: int | None  # the robot with the lowest rate (lowest id among ties), for Fig. 12b
    activation: dict[int, np.ndarray]  # robot -> PMC activation at Init of its first test task
    possible: dict[int, float] = field(default_factory=dict)  # robot -> share of its test tasks some logged sequence sorts


def robot_figures(rows: Iterable[Mapping[str, Any]], level: float = 0.95) -> list[RobotFigures]:
    """Experiment 2's figures per number of training cycles."""
    by: dict[int, dict[int, list[Mapping[str, Any]]]] = defaultdict(lambda: defaultdict(list))
    for r in rows:
        if r["experiment"] == "sorting":
            by[r["cycles"]][r["robot"]].append(r)
    out = []
    for c, robots in sorted(by.items()):
        rates = {k: float(np.mean([t["success"] for t in v])) for k, v in sorted(robots.items())}
        camera = {k: float(np.mean([t["success_camera"] for t in v])) for k, v in sorted(robots.items())}
        perfect = [k for k, v in rates.items() if v == 1.0]
        n_tests = sum(len(v) for v in robots.values())
        worst = min(rates, key=lambda k: (rates[k], k)) if rates else None
        first = {k: np.asarray(min(v, key=lambda t: t["task"])["activation_init"], float) for k, v in robots.items()}
        out.append(
            RobotFigures(
                c,
                rates,
                camera,
                wilson(len(perfect), len(rates), level),
                wilson(sum(t["success"] for v in robots.values() for t in v), n_tests, level),
                perfect[0] if perfect else None,
                worst if worst is not None and rates[worst] < 1.0 else None,
                first,
                {
                    k: float(np.mean([t["possible"] for t in v]))
                    for k, v in sorted(robots.items())
                    if all(t.get("possible") is not None for t in v)
                },
            )
        )
    return out


@dataclass(frozen=True)
class ConvergedFigures:
    experiment: str  # "tool_use" | "sorting"
    variant: str
    strategy: str  # "planning" | "reactive" (experiment 1, the variants of evaluate.reactive_converged)
    choice: str
    situation: str  # experiment 1's test situation; "" for experiment 2
    success: Rate  # experiment 1: the tests; experiment 2: all tests pooled
    perfect: Rate | None  # experiment 2: robots at 100 % of their tests
    possible: float | None  # experiment 1: the fraction of the tests whose infant could have retrieved the toy
    cycles: tuple[float, float, float]  # min, median, max training cycles (where converged, or the cap)
    converged: float  # fraction of the individuals whose policy settled before the cap
    # Experiment 1, the choice and the world told apart: the share of the tests whose first skills
    # were a logged retrieval (``plan_possible``), and the success of those tests (None: not known).
    planned: float | None = None
    planned_success: Rate | None = None
    ceiling: float | None = None  # experiment 1: the mean noise-limited ceiling of the tests (plan_ceiling)


def converged_figures(
    rows: Iterable[Mapping[str, Any]], costs: Iterable[Mapping[str, Any]], level: float = 0.95
) -> list[ConvergedFigures]:
    """Each strategy trained to convergence, per experiment, variant, strategy, choice (and situation),
    pooled over ages; ``costs`` say whether each individual's run settled before the cap."""
    settled: dict[tuple[str, str, str, int], bool] = {}
    for c in costs:
        if c.get("converged"):
            experiment, who = ("tool_use", c["infant"]) if c.get("infant") is not None else ("sorting", c["robot"])
            settled[(experiment, c["variant"], c["strategy"], who)] = bool(c.get("settled"))
    groups: dict[tuple[str, str, str, str, str], list[Mapping[str, Any]]] = defaultdict(list)
    for r in rows:
        if r.get("converged"):
            situation = r["situation"] if r["experiment"] == "tool_use" else ""
            groups[(r["experiment"], r["variant"], r["strategy"], r["choice"], situation)].append(r)
    out = []
    for (experiment, variant, strategy, choice, situation), mine in sorted(groups.items()):
        who = "infant" if experiment == "tool_use" else "robot"
        cycles = np.array([r["cycles"] for r in mine], float)
        ids = sorted({r[who] for r in mine})
        perfect = None
        if experiment == "sorting":
            per = defaultdict(list)
            for r in mine:
                per[r["robot"]].append(r["success"])
            perfect = wilson(sum(all(v) for v in per.values()), len(per), level)
        known = [r["possible"] for r in mine if r.get("possible") is not None]
        plans = [r for r in mine if r.get("plan_possible") is not None]
        chosen = [r for r in plans if r["plan_possible"]]
        out.append(
            ConvergedFigures(
                experiment,
                variant,
                strategy,
                choice,
                situation,
                wilson(sum(r["success"] for r in mine), len(mine), level),
                perfect,
                float(np.mean(known)) if known else None,
                (float(cycles.min()), float(np.median(cycles)), float(cycles.max())),
                float(np.mean([settled.get((experiment, variant, strategy, i), False) for i in ids])) if ids else 0.0,
                len(chosen) / len(plans) if plans else None,
                wilson(sum(r["success"] for r in chosen), len(chosen), level) if plans else None,
                _mean_ceiling(mine),
            )
        )
    return out


def _mean_ceiling(rows: Sequence[Mapping[str, Any]]) -> float | None:
    known = [float(r["ceiling"]) for r in rows if r.get("ceiling") is not None]
    return float(np.mean(known)) if len(known) == len(rows) and known else None


@dataclass(frozen=True)
class CeilingFigures:
    """Experiment 1's converged greedy tests of one variant and strategy, in one situation and with one
    number of events (0: all pooled), against their noise-limited ceiling: each test's ceiling is the
    best replay success rate of its infant's logged retrieving plans (0 where it has none), so the
    ceiling is the success a choice that always took the best logged plan would expect."""

    variant: str
    strategy: str
    situation: str
    n_events: int
    tests: int
    success: float
    ceiling: float

    @property
    def ratio(self) -> float:
        return self.success / self.ceiling if self.ceiling > 0 else float("nan")


def ceiling_figures(rows: Iterable[Mapping[str, Any]], choice: str = "greedy") -> list[CeilingFigures]:
    """:class:`CeilingFigures` per variant, strategy, situation and number of events, and pooled over
    the events (``n_events`` 0), of the converged ``choice`` tests whose every row has a ceiling."""
    groups: dict[tuple[str, str, str, int], list[Mapping[str, Any]]] = defaultdict(list)
    for r in rows:
        if r.get("experiment") == "tool_use" and r.get("converged") and r.get("choice") == choice:
            for n in (0, int(r["n_events"])):
                groups[(r["variant"], r["strategy"], r["situation"], n)].append(r)
    out = []
    for (variant, strategy, situation, n), mine in sorted(groups.items()):
        ceiling = _mean_ceiling(mine)
        if ceiling is not None:
            success = float(np.mean([bool(r["success"]) for r in mine]))
            out.append(CeilingFigures(variant, strategy, situation, n, len(mine), success, ceiling))
    return out


@dataclass(frozen=True)
class CurvePoint:
    """One point of a learning curve: greedy tests of Q trained for ``cycles`` (a checkpoint of the
    converged run; ``converged``: where each individual's run settled, ``cycles`` then the median)."""

    experiment: str
    variant: str
    strategy: str
    situation: str  # experiment 1's test situation, "" pooled (and for experiment 2)
    cycles: float
    converged: bool
    success: Rate
    possible: float | None  # experiment 1: the share of these tests whose infant could have retrieved the toy
    physics_steps: float  # mean per individual: the simulator steps its training took to get here
    imagined: float  # mean per individual: the imagined actions
    cpu_s: float  # mean per individual: the CPU seconds of training


def curve_figures(curves: Iterable[Mapping[str, Any]], level: float = 0.95, pooled: bool = False) -> list[CurvePoint]:
    """The learning curves from ``curves.parquet``'s rows, per experiment, variant, strategy, situation
    (experiment 1's situations pooled when ``pooled``) and checkpoint, the converged point last."""
    groups: dict[tuple[str, str, str, str, bool, int], list[Mapping[str, Any]]] = defaultdict(list)
    for r in curves:
        situation = "" if pooled or r["experiment"] != "tool_use" else r["situation"]
        converged = bool(r["converged"])
        groups[(r["experiment"], r["variant"], r["strategy"], situation, converged, 0 if converged else int(r["cycles"]))].append(
            r
        )
    out = []
    for (experiment, variant, strategy, situation, converged, cycles), mine in sorted(groups.items()):
        who = "infant" if experiment == "tool_use" else "robot"
        per: dict[Any, Mapping[str, Any]] = {r[who]: r for r in mine}  # the training cost: one per individual
        known = [r["possible"] for r in mine if r.get("possible") is not None]
        out.append(
            CurvePoint(
                experiment,
                variant,
                strategy,
                situation,
                float(np.median([r["cycles"] for r in per.values()])) if converged else float(cycles),
                converged,
                wilson(sum(bool(r["success"]) for r in mine), len(mine), level),
                float(np.mean(known)) if known else None,
                *(float(np.mean([float(r.get(k) or 0.0) for r in per.values()])) for k in ("physics_steps", "imagined", "cpu_s")),
            )
        )
    return out


def cost_to_level(points: Iterable[CurvePoint], levels: Sequence[float]) -> list[tuple[CurvePoint | None, str, str, str, float]]:
    """For each curve (experiment, variant, strategy, situation) and success level: the first checkpoint
    whose success rate reaches the level (None: none of them does). Returns (point, experiment,
    variant, strategy, level) rows."""
    curves: dict[tuple[str, str, str, str], list[CurvePoint]] = defaultdict(list)
    for p in points:
        if not p.converged:
            curves[(p.experiment, p.variant, p.strategy, p.situation)].append(p)
    out = []
    for (experiment, variant, strategy, _), mine in sorted(curves.items()):
        mine.sort(key=lambda p: p.cycles)
        for lv in levels:
            out.append((next((p for p in mine if p.success.rate >= lv), None), experiment, variant, strategy, lv))
    return out
