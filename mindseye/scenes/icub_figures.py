"""What an infant's skills make possible, read off its logged experience (no simulator).

The paper explains its results by the structure of the world (section 4.5, Fig. 6a): from "tool
behind toy" the pull skill retrieves the toy; from "tool far from toy" pulling alone cannot, but
another skill brings the tool behind the toy and pull then succeeds; an infant with more skills is
more likely to own such a skill. :func:`retrievals` tabulates, per infant and initial posture,
which single skills and which two-skill sequences retrieved the toy in the experience phase (each
skill from each posture, then each skill from where the first left the scene), and :func:`figures`
turns that into the world's preconditions A1-A3 per n_events group. The evaluate stage draws the
same table as "what was possible" beside the learned success, so there is one definition of it.

A sequence *retrieves* when the toy comes to rest in the reachable area in most (more than half) of
its experience repeats. Retrieval is judged on the physics (``toy_in_reach``) or, as the robot would
judge it, on the camera (the toy located in the episode's final frame, taken at rest, inside the
reachable area); a toy still rolling when the episode ended is retrieved by neither.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, cast

import numpy as np

from mindseye.events import TableArea
from mindseye.vocab import TOOL_BEHIND_TOY, TOOL_FAR_FROM_TOY

__all__ = [
    "GroupFigures",
    "InfantWorld",
    "WorldFigures",
    "figures",
    "format_figures",
    "infant_table",
    "retrievals",
]

Judge = Literal["physics", "camera"]


@dataclass
class InfantWorld:
    """What one infant's skills did in the experience phase."""

    infant: int
    individual: int  # the explored individual whose episodes these are
    events: tuple[str, ...]  # the events it can detect
    skills: dict[int, str]  # neuron -> the event it was bound to
    single: dict[str, set[int]] = field(default_factory=dict)  # posture -> neurons that retrieve alone
    pairs: dict[str, set[tuple[int, int]]] = field(default_factory=dict)  # posture -> (first, second) that retrieve

    @property
    def n_events(self) -> int:
        return len(self.events)

    def pulls(self) -> set[int]:
        return {n for n, e in self.skills.items() if e == "pull"}

    def owns_all_events(self) -> bool:
        return set(self.events) <= set(self.skills.values())

    def pull_retrieves(self, posture: str = TOOL_BEHIND_TOY) -> bool:
        """A1: one of its pull skills retrieves the toy from ``posture`` on its own."""
        return bool(self.pulls() & self.single.get(posture, set()))

    def single_retrieves(self, posture: str = TOOL_FAR_FROM_TOY) -> bool:
        """Some skill on its own retrieves the toy from ``posture`` (A2 asks that none does)."""
        return bool(self.single.get(posture))

    def then_pull_retrieves(self, posture: str = TOOL_FAR_FROM_TOY) -> bool:
        """A3: some skill X other than a pull, followed by one of its pull skills, retrieves the toy
        from ``posture`` (pull then pull is pulling alone, which A2 covers)."""
        pulls = self.pulls()
        return any(first not in pulls and second in pulls for first, second in self.pairs.get(posture, set()))

    def begins_with_retrieval(self, posture: str, skills: Sequence[int]) -> bool:
        """Whether a sequence of skills played from ``posture`` begins with a logged retrieval: its
        first skill retrieved the toy on its own, or its first two did together. A test whose
        actions do chose a plan the world allows, so its failure is mostly the world's noise (the
        second skill is chosen after the first one's real outcome, so noise can also show as a
        choice)."""
        skills = [int(n) for n in skills]
        return bool(skills and skills[0] in self.single.get(posture, set())) or (
            len(skills) >= 2 and (skills[0], skills[1]) in self.pairs.get(posture, set())
        )

    def possible(self, posture: str, max_steps: int) -> bool:
        """Whether any sequence of at most ``max_steps`` skills retrieved the toy from ``posture`` (the
        logged experience holds sequences of up to two skills; a longer budget is answered from those)."""
        if max_steps >= 1 and self.single.get(posture):
            return True
        return max_steps >= 2 and bool(self.pairs.get(posture))


def _reached(row: Mapping[str, Any], judge: Judge, area: TableArea | None) -> bool:
    if judge == "physics":
        return bool(row.get("toy_in_reach"))
    if area is None:
        raise ValueError("judge='camera' needs the scene's area (its reachable part)")
    if not row.get("toy_at_rest"):
        return False
    x, y = row.get("final_seen_x"), row.get("final_seen_y")
    if x is None or y is None or not np.isfinite(x) or not np.isfinite(y):
        return False
    return area.in_reach(np.array([x, y]))


def _majority(outcomes: list[bool]) -> bool:
    return sum(outcomes) * 2 > len(outcomes)


def retrievals(
    rows: Iterable[Mapping[str, Any]],
    skills: Iterable[Mapping[str, Any]],
    infants: Iterable[Mapping[str, Any]],
    judge: Judge = "physics",
    area: TableArea | None = None,
) -> list[InfantWorld]:
    """Tabulate every infant's retrievals from an ``icub_tool`` dataset's tables.

    Args:
        rows: ``index.parquet`` rows (only ``experience`` rows are used).
        skills: the ``skills`` side table (neuron -> event per explored individual).
        infants: the ``infants`` side table (which of its individual's neurons each infant keeps).
        judge: ``physics`` (``toy_in_reach``) or ``camera`` (``final_seen_x/y`` in the reachable area).
        area: the scene's table and reachable area (:func:`mindseye.events.icub_scene_info`), for the
            camera's judgement.
    """
    event_of = {(s["individual"], int(s["neuron"])): s["event"] for s in skills}
    experience = [r for r in rows if r["phase"] == "experience" and not r["failed"]]
    by_id = {r["episode_id"]: r for r in experience}
    # Per explored individual: (posture, neuron) and (posture, first, second) -> outcome per repeat.
    single: dict[int, dict[tuple[str, int], list[bool]]] = defaultdict(lambda: defaultdict(list))
    pairs: dict[int, dict[tuple[str, int, int], list[bool]]] = defaultdict(lambda: defaultdict(list))
    for r in experience:
        i = r["individual"]
        if r["chain_parent"] == -1:
            single[i][(r["posture"], r["neuron"])].append(_reached(r, judge, area))
        elif (first := by_id.get(r["chain_parent"])) is not None:
            pairs[i][(first["posture"], first["neuron"], r["neuron"])].append(_reached(r, judge, area))
    worlds = []
    for inf in sorted(infants, key=lambda x: x["infant"]):
        i, mine = inf["individual"], [int(n) for n in inf["neurons"]]
        w = InfantWorld(inf["infant"], i, tuple(inf["infant_events"].split(",")), {n: event_of[(i, n)] for n in mine})
        for (posture, n), outcomes in single[i].items():
            if n in w.skills and _majority(outcomes):
                w.single.setdefault(posture, set()).add(n)
        for (posture, n1, n2), outcomes in pairs[i].items():
            if n1 not in w.skills or n2 not in w.skills:
                continue
            # A first skill that lost the toy has no second: a missing repeat counts as a failure.
            repeats = len(single[i][(posture, n1)])
            if _majority(outcomes + [False] * (repeats - len(outcomes))):
                w.pairs.setdefault(posture, set()).add((n1, n2))
        worlds.append(w)
    return worlds


@dataclass(frozen=True)
class GroupFigures:
    n_events: int
    infants: int
    a1: float  # fraction whose pull retrieves from tool behind toy
    a2: float  # fraction for whom no single skill retrieves from tool far from toy
    a3: float  # fraction for whom some X then pull retrieves from tool far from toy
    owns_all: float  # fraction owning a skill for every event it can detect


@dataclass(frozen=True)
class WorldFigures:
    groups: tuple[GroupFigures, ...]
    visibility: float  # experience episodes ending with the toy on the table whose final frame locates it
    visibility_n: int
    clipped: dict[str, float] = field(default_factory=dict)  # phase -> share of its rollouts with a joint clipped at a limit
    at_rest: float = float("nan")  # share of the experience episodes that ended with the toy at rest

    def targets(self) -> dict[str, bool]:
        """The preconditions the paper's findings need (docs/experiments.md): A1 >= 0.8 and A2 >= 0.9
        in every group; A3 <= 0.15 for the 2-event group, >= 0.5 for the 6-event group, no group 10
        points below the one before; 95 % own every event; 95 % visibility."""
        g = {x.n_events: x for x in self.groups}
        ordered = [g[n] for n in sorted(g)]
        return {
            "A1 >= 0.80 in every group": all(x.a1 >= 0.8 for x in ordered),
            "A2 >= 0.90 in every group": all(x.a2 >= 0.9 for x in ordered),
            "A3 <= 0.15 for 2 events": 2 not in g or g[2].a3 <= 0.15,
            "A3 >= 0.50 for 6 events": 6 not in g or g[6].a3 >= 0.5,
            "A3 never 10 points below the group before": all(b.a3 >= a.a3 - 0.10 for a, b in zip(ordered, ordered[1:])),
            "95 % own every event": sum(x.owns_all * x.infants for x in ordered) >= 0.95 * sum(x.infants for x in ordered),
            "95 % visibility": self.visibility >= 0.95,
            "babbling clipped in under 30 %": self.clipped.get("babbling", 0.0) < 0.30,
        }


def figures(worlds: list[InfantWorld], rows: Iterable[Mapping[str, Any]], located_within: float = 0.02) -> WorldFigures:
    """A1-A3 and skills owned per n_events group, and the visibility of the toy at the end of the
    experience episodes that leave it on the table (the final frame locates it within ``located_within``),
    the share of each phase's rollouts clipped at a joint limit, and of experience episodes ending at rest."""
    rows = list(rows)
    groups = []
    for n in sorted({w.n_events for w in worlds}):
        mine = [w for w in worlds if w.n_events == n]
        groups.append(
            GroupFigures(
                n,
                len(mine),
                float(np.mean([w.pull_retrieves() for w in mine])),
                float(np.mean([not w.single_retrieves() for w in mine])),
                float(np.mean([w.then_pull_retrieves() for w in mine])),
                float(np.mean([w.owns_all_events() for w in mine])),
            )
        )
    seen = []
    for r in rows:
        if r["phase"] != "experience" or r["failed"] or r.get("true_event") == "lost":
            continue
        x, y = r.get("final_seen_x"), r.get("final_seen_y")
        true_x, true_y = r.get("toy_end_x"), r.get("toy_end_y")
        ok = (
            x is not None
            and np.isfinite(x)
            and true_x is not None
            and np.hypot(x - true_x, cast(float, y) - cast(float, true_y)) <= located_within  # y is recorded whenever x is
        )
        seen.append(bool(ok))
    clipped: dict[str, list[bool]] = defaultdict(list)
    rest = []
    for r in rows:
        if not r["failed"] and r.get("dmp_clipped") is not None:
            clipped[r["phase"]].append(r["dmp_clipped"] > 0)
        if r["phase"] == "experience" and not r["failed"]:
            rest.append(bool(r.get("toy_at_rest")))
    return WorldFigures(
        tuple(groups),
        float(np.mean(seen)) if seen else float("nan"),
        len(seen),
        {phase: float(np.mean(v)) for phase, v in clipped.items()},
        float(np.mean(rest)) if rest else float("nan"),
    )


def format_figures(f: WorldFigures, camera: WorldFigures | None = None) -> list[str]:
    """Lines for ``mindseye inspect``; ``camera`` is the same computed with the camera's judgement."""
    lines = ["world (from the experience; retrieval judged by the physics, the camera's judgement in brackets):"]
    cam = {g.n_events: g for g in camera.groups} if camera else {}
    for g in f.groups:
        c = cam.get(g.n_events)
        a1, a2, a3 = (None, None, None) if c is None else (c.a1, c.a2, c.a3)  # the camera's, if computed

        def both(value: float, other: float | None) -> str:
            return f"{value:.2f}" + (f" [{other:.2f}]" if other is not None else "")

        lines.append(
            f"  {g.n_events} events, {g.infants} infants: A1 {both(g.a1, a1)}, A2 {both(g.a2, a2)}, "
            f"A3 {both(g.a3, a3)}, own every event {g.owns_all:.2f}"
        )
    lines.append(f"  visibility: {f.visibility:.1%} of {f.visibility_n} experience episodes ending with the toy on the table")
    lines.append(f"  toy at rest at the end: {f.at_rest:.1%} of the experience episodes")
    clipped = ", ".join(f"{phase} {share:.1%}" for phase, share in sorted(f.clipped.items()))
    lines.append(f"  rollouts with a joint clipped at its limit: {clipped or 'none'}")
    for name, ok in f.targets().items():
        lines.append(f"  {'met' if ok else 'NOT met'}: {name}")
    return lines


def infant_table(worlds: list[InfantWorld]) -> list[str]:
    """Per infant: which skills retrieve the toy from which posture, alone and after which first skill."""

    def name(w: InfantWorld, n: int) -> str:
        return f"{n}:{w.skills[n]}"

    lines = ["retrievals per infant (neuron:event; 'X>Y' = Y after X; physics):"]
    for w in worlds:
        parts = []
        for posture in sorted(set(w.single) | set(w.pairs)):
            alone = [name(w, n) for n in sorted(w.single.get(posture, ()))]
            chained = [f"{name(w, a)}>{name(w, b)}" for a, b in sorted(w.pairs.get(posture, ()))]
            parts.append(f"{posture}: {', '.join(alone + chained)}")
        skills = ", ".join(name(w, n) for n in sorted(w.skills)) or "none"
        head = f"  infant {w.infant} (individual {w.individual}, {w.n_events} events; skills {skills}): "
        lines.append(head + ("; ".join(parts) or "none"))
    return lines
