"""The evaluate stage's outputs beside ``results.parquet``: the plots, ``report.md`` and the Rerun
recording (``recording.rrd``), all from the gathered rows, costs and traced tests."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mindseye.config.pipeline import PipelineConfig
from mindseye.evaluate import plots
from mindseye.evaluate.cell_figures import (
    PAPER,
    PAPER_PERFECT_ROBOTS,
    CeilingFigures,
    CellFigures,
    ConvergedFigures,
    RobotFigures,
    calibration,
    ceiling_figures,
    converged_figures,
    cost_figures,
    cost_to_level,
    curve_figures,
    judgement_agreement,
    replay_agreement,
    robot_figures,
    select,
    tool_use_figures,
)
from mindseye.evaluate.mind import Trace
from mindseye.evaluate.recording import RecordedTest, Recording, map_bounds, q_focus
from mindseye.evaluate.stats import Rate
from mindseye.learn.report import SCORES, imagery_summary
from mindseye.vocab import ACTIONS, SITUATIONS

__all__ = ["write_outputs"]

_SITUATION_NAMES = {"tool_behind_toy": "tool behind toy", "tool_far_from_toy": "tool far from toy"}
_HYPOTHESES = {
    "h1": ("Hypothesis 1: age = number of skills (10 training cycles)", "fig7_skills.png", "events"),
    "h2": ("Hypothesis 2: age = number of training cycles (all six skills)", "fig8_cycles.png", "cycles"),
}


def _pct(r: Rate | None) -> str:
    if r is None or r.n == 0:
        return "-"
    return f"{100 * r.rate:.0f} % [{100 * r.lo:.0f}, {100 * r.hi:.0f}] (n {r.n})"


def _share(v: float | None) -> str:
    """A fraction as a percentage; "-" for none (None: not known; nan: nothing to count)."""
    return "-" if v is None or not np.isfinite(v) else f"{100 * v:.0f} %"


def _paper(hyp: str, situation: str, index: int) -> str:
    v = PAPER[hyp][situation][index]
    return "-" if v is None else f"{v:.0f} %"


def _cell_table(cells: list[CellFigures], hyp: str) -> list[str]:
    mine = [c for c in cells if c.hypothesis == hyp]
    xs = sorted({c.x for c in mine})
    head = (
        "| age | " + _HYPOTHESES[hyp][2] + " | situation | reactive | planning | camera: reactive / planning | possible "
        "| ceiling | paper | planning - reactive [95 %] | McNemar p | identical (within margin) |"
    )
    lines = [head, "|" + " --- |" * 12]
    for c in sorted(mine, key=lambda c: (c.situation, c.x)):
        p = c.paired
        diff = "-" if p is None or p.n == 0 else f"{100 * p.difference:+.0f} [{100 * p.lo:+.0f}, {100 * p.hi:+.0f}]"
        cam = " / ".join(f"{100 * c.camera[s].rate:.0f} %" if s in c.camera else "-" for s in ("reactive", "planning"))
        lines.append(
            f"| {c.age} | {c.x} | {_SITUATION_NAMES[c.situation]} | {_pct(c.rates.get('reactive'))} | "
            f"{_pct(c.rates.get('planning'))} | {cam} | "
            f"{_share(c.possible)} | {_share(c.ceiling)} | {_paper(hyp, c.situation, xs.index(c.x))} | "
            f"{diff} | {'-' if p is None else f'{p.p_mcnemar:.3f}'} | {'-' if p is None else ('yes' if p.equivalent else 'no')} |"
        )
    return lines


def _compact_cells(cells: list[CellFigures], hyp: str) -> list[str]:
    """The cells' success by strategy beside possible, the ceiling and the paper's value, narrow
    enough for the recording's overview panel (the report's table has the comparison too)."""
    mine = sorted((c for c in cells if c.hypothesis == hyp), key=lambda c: (c.situation, c.x))
    xs = sorted({c.x for c in mine})
    lines = [f"| age | {_HYPOTHESES[hyp][2]} | situation | reactive | planning | possible | ceiling | paper |"]
    lines.append("|" + " --- |" * 8)
    for c in mine:
        reactive, planning = (c.rates.get(s) for s in ("reactive", "planning"))
        lines.append(
            f"| {c.age} | {c.x} | {_SITUATION_NAMES[c.situation]} | {_share(reactive and reactive.rate)} | "
            f"{_share(planning and planning.rate)} | {_share(c.possible)} | {_share(c.ceiling)} | "
            f"{_paper(hyp, c.situation, xs.index(c.x))} |"
        )
    return lines


def _development_plot(cells: list[CellFigures], hyp: str, folder: Path, variant: str) -> str:
    mine = [c for c in cells if c.hypothesis == hyp]
    if not mine:
        return ""
    title, png, _ = _HYPOTHESES[hyp]
    png, title = png.replace(".png", f"_{variant}.png"), f"{title}, variant {variant}"
    xs = sorted({c.x for c in mine})
    ages = [next(c.age for c in mine if c.x == x) for x in xs]
    rows = [
        {"strategy": s, "situation": c.situation, "x": c.age, "rate": r.rate, "lo": r.lo, "hi": r.hi, "possible": c.possible}
        for c in mine
        for s, r in c.rates.items()
    ]
    # the paper's values (%) as fractions, where our ages are the paper's five
    paper = {
        s: [None if v is None else v / 100 for v in PAPER[hyp][s]] if len(xs) == len(PAPER[hyp][s]) else [None] * len(xs)
        for s in PAPER[hyp]
    }
    labels = [f"{a}\n({x} {_HYPOTHESES[hyp][2]})" for a, x in zip(ages, xs)]
    plots.development(rows, paper, folder / png, title, "age (months)", ages, labels)
    return png


def _robot_table(figs: Sequence[RobotFigures]) -> list[str]:
    lines = [
        "| training cycles | robots | at 100 % [95 %] | paper | tests succeeded [95 %] | camera's judgement "
        "| possible: tasks (robots with every task possible) |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for f in figs:
        cam = float(np.mean(list(f.camera_rates.values()))) if f.camera_rates else float("nan")
        known = list(f.possible.values())
        possible = f"{100 * np.mean(known):.0f} % ({sum(v == 1.0 for v in known)} of {len(known)})" if known else "-"
        lines.append(
            f"| {f.cycles} | {len(f.rates)} | {_pct(f.perfect)} | about {100 * PAPER_PERFECT_ROBOTS:.0f} % | "
            f"{_pct(f.tests)} | {100 * cam:.0f} % | {possible} |"
        )
    return lines


def _robot_section(figs: list[RobotFigures], folder: Path, variant: str) -> tuple[list[str], list[str]]:
    if not figs:
        return [], []
    lines = _robot_table(figs)
    pngs = [f"robot_rates_{variant}.png"]
    plots.robot_rates({f"{f.cycles} cycles": list(f.rates.values()) for f in figs}, folder / pngs[0], PAPER_PERFECT_ROBOTS)
    f = figs[0]  # the paper's setting (10 cycles), Fig. 12
    bars = {}
    if f.proper is not None:
        bars[f"a) proper: robot {f.proper} ({100 * f.rates[f.proper]:.0f} %)"] = f.activation[f.proper]
    if f.improper is not None:
        bars[f"b) improper: robot {f.improper} ({100 * f.rates[f.improper]:.0f} %)"] = f.activation[f.improper]
    if bars and all(np.isfinite(v).all() for v in bars.values()):
        png = f"fig12_pmc_{variant}.png"
        plots.pmc_bars(bars, ACTIONS, folder / png, f"PMC at Init, first test task ({f.cycles} cycles, variant {variant})")
        pngs.append(png)
    return lines, pngs


# The report's plots each experiment's overview shows, in this order ({v}: every variant, in the config's order).
_OVERVIEW_FIGURES = {
    "tool_use": ("fig7_skills_{v}.png", "fig8_cycles_{v}.png", "learning_curves.png", "reliability.png", "imagery_examples.png"),
    "sorting": ("robot_rates_{v}.png", "fig12_pmc_{v}.png", "learning_curves.png", "reliability_sorting.png"),
}
_OVERVIEW_TITLES = {"tool_use": "Experiment 1: tool use (iCub)", "sorting": "Experiment 2: object classification (Fetch)"}


def _overview_figures(folder: Path, experiment: str, variant: str) -> dict[str, Path]:
    """The report's plots of ``experiment`` (those of one ``variant``) written in ``folder``: figure
    name -> its PNG."""
    out = {}
    for pattern in _OVERVIEW_FIGURES[experiment]:
        png = folder / pattern.format(v=variant)
        if png.is_file():
            out[png.stem] = png
    return out


def _overview_text(experiment: str, headline: Sequence[str], cells: Sequence[CellFigures], robots, variant: str) -> str:
    """The overview's summary: the success table of ``variant`` (the paper's form: softmax tests at
    fixed cycles), then the run's headline lines of the experiment."""
    mine = [h for h in headline if ("sorting" in h) == (experiment == "sorting")]
    md = [f"## {_OVERVIEW_TITLES[experiment]}, variant `{variant}`", ""]
    if experiment == "tool_use":
        for hyp in ("h1", "h2"):
            if any(c.hypothesis == hyp for c in cells):
                md += [f"### {_HYPOTHESES[hyp][0]}", "", *_compact_cells(list(cells), hyp), ""]
    elif robots:
        md += [*_robot_table(robots), ""]
    md += ["### The run's figures", "", *(f"- {h}" for h in mine), ""]
    md += ["The whole report, with every table: `report.md` beside this recording."]
    return "\n".join(md)


def _test_views(traces: Sequence[Trace]) -> dict[str, list[RecordedTest]]:
    """The recorded tests' views per experiment, in their tabs' order: by group (experiment 1's ages in
    increasing order), then by title (situation, strategy, individual)."""

    def age(group: str) -> tuple[int, str]:
        head = group.split(" ", 1)[0]
        return (int(head), group) if head.isdigit() else (0, group)

    out: dict[str, list[RecordedTest]] = {}
    seen: set[tuple[str, str, str]] = set()
    ordered = sorted(traces, key=lambda t: (t.experiment, age(t.group or t.individual), t.title or t.test, t.individual))
    for t in ordered:
        if (t.experiment, t.individual, t.test) in seen:
            continue
        seen.add((t.experiment, t.individual, t.test))
        maps = [m for st in t.steps for m in (st["pc_map"], st["imagined"], st["real_next"]) if m is not None]
        out.setdefault(t.experiment, []).append(RecordedTest(t.individual, t.test, t.group, t.title, map_bounds(maps)))
    return out


def _record(
    path: Path,
    run: str,
    traces: Sequence[Trace],
    cameras: Mapping[str, Any],
    cells,
    robots,
    folder: Path | None = None,
    headline: Sequence[str] = (),
    variant: str = "",
) -> None:
    found = {t.experiment for t in traces} | ({"tool_use"} if cells else set()) | ({"sorting"} if robots else set())
    experiments = [e for e in ("tool_use", "sorting") if e in found]  # the paper's order: experiment 1 first
    scene_of = {"tool_use": "icub_tool", "sorting": "fetch_sort"}
    if not experiments:
        return  # nothing was evaluated: no recording
    views = _test_views(traces)  # the layout is known before anything is logged: the viewer opens on it
    figures = {e: _overview_figures(folder, e, variant) if folder is not None else {} for e in experiments}
    # Each individual's Q is logged from its first traced test with steps (the map's shape from its
    # first step), and its view opens on that Q's largest weights: a neuron it never trained shows none.
    q_of: dict[tuple[str, str], Trace] = {}
    for t in traces:
        if t.steps:
            q_of.setdefault((t.experiment, t.individual), t)
    focus = {key: q_focus(t.q, np.shape(t.steps[0]["pc_map"])) for key, t in q_of.items()}
    overviews: dict[str, list[str]] = {e: list(f) for e, f in figures.items()}
    with Recording(path, run, experiments, {e: views.get(e, []) for e in experiments}, overviews, focus) as rec:
        for e in experiments:
            if scene_of[e] in cameras:
                rec.camera(e, cameras[scene_of[e]])
            rec.overview(e, _overview_text(e, headline, cells, robots, variant), figures[e])
        for t in traces:
            if q_of.get((t.experiment, t.individual)) is t:
                rec.q_weights(t.experiment, t.individual, t.q, t.labels, np.shape(t.steps[0]["pc_map"]))
            for st in t.steps:
                rec.test_step(
                    t.experiment, t.individual, t.test, st["step"], st["sim_time"], st["image"], st["pc_map"], st["imagined"],
                    st["pmc"], st["chosen"], t.labels, st.get("q_values"), st.get("goal_probability"),
                )  # fmt: skip
                rec.real_next(t.experiment, t.individual, t.test, st["step"], st["sim_time"], st["real_next"], st.get("reward"))


def _variant_sections(
    variant: str,
    rows: list[dict[str, Any]],
    costs: list[dict[str, Any]],
    cfg: PipelineConfig,
    folder: Path,
    headline: list[str],
) -> tuple[list[str], list[CellFigures], list[RobotFigures]]:
    """Both experiments' sections for one variant's softmax tests at fixed cycles (the paper's form)."""
    p, e = cfg.learn.planning, cfg.evaluate
    cells = tool_use_figures(rows, p.cycles, p.cycles_h2, e.level, e.margin)
    robots = robot_figures(rows, e.level)
    md: list[str] = []
    if cells:
        md += [
            f"## Experiment 1: tool use (iCub, sections 4.6-4.7), variant `{variant}`",
            "",
            f"Each infant is tested once per situation and strategy (at most {p.max_steps} skills, softmax choice, "
            "no learning during the test). Success is judged by the physics (the toy at rest in the reachable area); "
            "the camera's judgement is beside it. *possible*: the fraction of the cell's infants for whom some "
            f"sequence of at most {p.max_steps} of their skills retrieved the toy in the logged experience (the same "
            "function as `mindseye inspect`'s world figures). The interval of the paired difference decides "
            f"*identical*: it must lie within ±{100 * e.margin:.0f} points.",
            "",
        ]
        for hyp in ("h1", "h2"):
            if any(c.hypothesis == hyp for c in cells):
                png = _development_plot(cells, hyp, folder, variant)
                md += [f"### {_HYPOTHESES[hyp][0]}", "", *_cell_table(cells, hyp), "", f"![{hyp}]({png})", ""]
        for c in (c for c in cells if c.hypothesis == "h1" and c.situation == "tool_far_from_toy"):
            headline.append(
                f"{variant}: tool use, h1, {c.x} events, tool far from toy: planning {_pct(c.rates.get('planning'))}, "
                f"reactive {_pct(c.rates.get('reactive'))}, possible {'-' if c.possible is None else f'{100 * c.possible:.0f} %'}"
            )
        cost = cost_figures([c for c in costs if "infant" in c], p.cycles)
        if cost:
            md += [
                f"### Training cost per infant ({p.cycles} cycles)",
                "",
                "| strategy | infants | simulator steps | skills executed | imagined actions | CPU s |",
                "| --- | --- | --- | --- | --- | --- |",
            ]
            for s, v in cost.items():
                md.append(
                    f"| {s} | {v['individuals']:.0f} | {v['physics_steps']:.0f} | {v['actions']:.1f} | "
                    f"{v['imagined']:.1f} | {v['cpu_s']:.3f} |"
                )
            if "reactive" in cost and "planning" in cost and cost["planning"]["cpu_s"] > 0:
                ratio = cost["reactive"]["cpu_s"] / cost["planning"]["cpu_s"]
                md += ["", f"Reactive training costs {ratio:.0f}x the CPU time of planning, and all of its simulator steps."]
                headline.append(f"{variant}: training cost: reactive / planning CPU time = {ratio:.0f}x")
            md.append("")
    table, pngs = _robot_section(robots, folder, variant)
    if table:
        md += [
            f"## Experiment 2: object classification (Fetch, section 5.5), variant `{variant}`",
            "",
            "Each robot is trained at the centre in imagination and tested on its 10 logged test tasks in the simulator.",
            "",
            *table,
            "",
            *[f"![{png}]({png})" for png in pngs],
            "",
        ]
        for f in robots:
            headline.append(f"{variant}: sorting, {f.cycles} cycles: robots at 100 % {_pct(f.perfect)}, tests {_pct(f.tests)}")
    return md, cells, robots


def _converged_section(figs: list[ConvergedFigures], headline: list[str]) -> list[str]:
    """Each strategy trained until its greedy policy settled, every variant and choice."""
    if not figs:
        return []
    md = [
        "## Trained to convergence",
        "",
        "Each individual's Q trained (planning: in imagination; reactive: in the simulator, for the variants of "
        "`evaluate.reactive_converged`) until its greedy policy on the probe situations stayed the same for the configured "
        "number of cycles after the first reward (or the cap), then tested with each choice. Experiment 1 pools the "
        "ages; *possible* is the share of those tests whose infant could have retrieved the toy. *Chose a possible "
        "plan*: the share of the tests whose first skill, or first two, retrieved the toy in the infant's logged "
        "experience, and the success of those tests: the shortfall of the first below *possible* is mostly the "
        "choice's, that of the second below 100 % the world's motor noise (a second skill is chosen after the "
        "first one's real outcome, so noise in the first can also show as a choice).",
        "",
        "| experiment | variant | strategy | choice | situation | success [95 %] | robots at 100 % | possible | ceiling "
        "| chose a possible plan | its success [95 %] | cycles (min / median / max) | settled before the cap |",
        "|" + " --- |" * 13,
    ]
    for f in figs:
        lo, mid, hi = f.cycles
        md.append(
            f"| {f.experiment} | {f.variant} | {f.strategy} | {f.choice} | {_SITUATION_NAMES.get(f.situation, '-')} | "
            f"{_pct(f.success)} | {_pct(f.perfect)} | {_share(f.possible)} | {_share(f.ceiling)} | "
            f"{_share(f.planned)} | {_pct(f.planned_success)} | "
            f"{lo:.0f} / {mid:.0f} / {hi:.0f} | {100 * f.converged:.0f} % |"
        )
        if f.choice == "greedy":
            what = f.situation.replace("_", " ") if f.situation else f"robots at 100 % {_pct(f.perfect)}, tests"
            headline.append(f"{f.variant}: converged, {f.strategy}, greedy, {f.experiment}, {what} {_pct(f.success)}")
    return [*md, ""]


def _ceiling_section(figs: list[CeilingFigures], headline: list[str]) -> list[str]:
    """Experiment 1's converged greedy tests against their noise-limited ceiling, per number of events."""
    if not figs:
        return []
    md = [
        "### Success against the noise-limited ceiling",
        "",
        "Experiment 1, converged, greedy. A test's *ceiling* is the best replay success rate (`replays.parquet`: the "
        "plan played `evaluate.replays` times with the tests' motor noise) of the plans of its infant that retrieved "
        "the toy in at least one of their logged repeats, one skill or two, 0 where it has none: what a choice that "
        "always took the best logged plan would expect. *Ratio*: success / ceiling; events 'all' pools the ages.",
        "",
        "| variant | strategy | situation | events | tests | success | ceiling | ratio |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for f in figs:
        md.append(
            f"| {f.variant} | {f.strategy} | {_SITUATION_NAMES[f.situation]} | {f.n_events or 'all'} | {f.tests} | "
            f"{100 * f.success:.0f} % | {100 * f.ceiling:.0f} % | {_ratio(f.ratio)} |"
        )
        if f.n_events == 0 and f.strategy == "planning":
            headline.append(
                f"{f.variant}: converged, greedy, {_SITUATION_NAMES[f.situation]}: success {100 * f.success:.0f} % "
                f"of a ceiling of {100 * f.ceiling:.0f} % (ratio {_ratio(f.ratio)})"
            )
    return [*md, ""]


def _ratio(v: float) -> str:
    return "-" if not np.isfinite(v) else f"{v:.2f}"


def _curves_section(curves: Sequence[Mapping[str, Any]], cfg: PipelineConfig, folder: Path, headline: list[str]) -> list[str]:
    """Learning curves: success against training cycles (a plot), and the cost of reaching a success level."""
    if not curves:
        return []
    e, p = cfg.evaluate, cfg.learn.planning
    checkpoints = [c for c in p.curve if c <= p.cycles_converged]
    plots.learning_curves(curve_figures(curves, e.level), folder / "learning_curves.png", checkpoints)
    pooled = curve_figures(curves, e.level, pooled=True)
    md = [
        "## Learning curves",
        "",
        "Greedy tests of Q trained for each checkpoint of the converged run (planning: the learn stage's checkpoints in "
        "imagination; reactive: trained on in the simulator) and at convergence. Experiment 1: the infants of its largest "
        f"n_events group, both test situations; experiment 2: the first {e.curve_robots} robots, their 10 test tasks. "
        "Bands: 95 % Wilson intervals; the dashed line is the share of the tests that were possible.",
        "",
        "![learning curves](learning_curves.png)",
        "",
        "| experiment | variant | strategy | " + " | ".join(str(c) for c in checkpoints) + " | converged (median cycles) |",
        "|" + " --- |" * (4 + len(checkpoints)),
    ]
    for key in sorted({(q.experiment, q.variant, q.strategy) for q in pooled}):
        mine = [q for q in pooled if (q.experiment, q.variant, q.strategy) == key]
        at = {q.cycles: q for q in mine if not q.converged}
        conv = next((q for q in mine if q.converged), None)
        cells = [f"{100 * at[c].success.rate:.0f} %" if c in at else "-" for c in checkpoints]
        last = f"{100 * conv.success.rate:.0f} % ({conv.cycles:.0f})" if conv else "-"
        md.append(f"| {key[0]} | {key[1]} | {key[2]} | " + " | ".join(cells) + f" | {last} |")
    md += [
        "",
        "**The cost of reaching a success level** (the first checkpoint whose pooled success reaches it; per individual, "
        "the mean of its training: simulator steps and CPU seconds for reactive training, imagined actions and CPU "
        "seconds for planning):",
        "",
        "| experiment | variant | strategy | level | cycles | simulator steps | imagined actions | CPU s |",
        "|" + " --- |" * 8,
    ]
    for point, experiment, variant, strategy, lv in cost_to_level(pooled, e.curve_levels):
        if point is None:
            md.append(f"| {experiment} | {variant} | {strategy} | {100 * lv:.0f} % | not reached | - | - | - |")
            continue
        md.append(
            f"| {experiment} | {variant} | {strategy} | {100 * lv:.0f} % | {point.cycles:.0f} | {point.physics_steps:,.0f} | "
            f"{point.imagined:,.0f} | {point.cpu_s:.2f} |"
        )
        headline.append(f"{variant}: {experiment} {strategy} reaches {100 * lv:.0f} % after {point.cycles:.0f} cycles")
    return [*md, ""]


def _imagery_section(imagery: Mapping[str, list[dict[str, Any]]], headline: list[str]) -> list[str]:
    """The learn stage's imagery scores per dataset, beside the no-change and mean-shift baselines."""
    if not imagery:
        return []
    md = [
        "## Imagery",
        "",
        "The imagery connection's next maps for the held-out transitions, as the learn stage scored them: binary IoU at the "
        "map's resolution (channels pooled; mean over models), beside no change and the per-action mean shift; the "
        "per-cell Brier score of the imagined occupancy (lower is better; a baseline's cells are 0 or 1); *moved*: "
        "the transitions in which the object moved; *repeats*: two logged repeats of one transition against each other.",
        "",
        "| dataset | imagery | models | held out | IoU | no change | mean shift | Brier | mean shift | moved | IoU "
        "| no change | mean shift | repeats |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]

    def f(v: float | None, digits: int = 3) -> str:
        return "-" if v is None else f"{v:.{digits}f}"

    for name, metrics in imagery.items():
        s = imagery_summary(metrics)
        kind = ", ".join(s["kind"])
        cols = [f"{s[k]['transitions']} | " + " | ".join(f(s[k][score]) for score in SCORES) for k in ("all", "moved")]
        brier = f"{f(s['all']['brier'], 4)} | {f(s['all']['mean_shift_brier'], 4)}"
        md.append(f"| {name} | {kind} | {len(metrics)} | {cols[0]} | {brier} | {cols[1]} | {f(s['repeat_agreement'])} |")
        a, m = s["all"], s["moved"]
        headline.append(
            f"imagery ({kind}) on {name}: IoU {f(a['iou'])} (no change {f(a['no_change_iou'])}, mean shift "
            f"{f(a['mean_shift_iou'])}); moved {f(m['iou'])} (no change {f(m['no_change_iou'])}, "
            f"mean shift {f(m['mean_shift_iou'])})"
        )
    return [*md, ""]


def _imagined_section(
    imagery: Mapping[str, list[dict[str, Any]]], rows: Sequence[Mapping[str, Any]], headline: list[str]
) -> list[str]:
    """Experiment 1's success as imagined (the mean over infants of the greedy plan's probability of
    the goal over the imagined outcomes, from the learn stage's cards) against its success in the
    simulator (the same converged Q, greedy, planning), per variant and test situation."""
    cards = imagery.get("icub_tool", [])
    md = []
    for variant in sorted({v for c in cards for v in c.get("greedy", {})}):
        for situation, posture in SITUATIONS.items():
            probs = [
                g["probability"]
                for c in cards
                if (g := c.get("greedy", {}).get(variant, {}).get("converged", {}).get(posture)) and "probability" in g
            ]
            real = [
                bool(r["success"])
                for r in rows
                if r.get("experiment") == "tool_use" and r.get("variant") == variant and r.get("strategy") == "planning"
                and r.get("converged") and r.get("choice") == "greedy" and r.get("situation") == situation
            ]  # fmt: skip
            if probs and real:
                imagined, world = float(np.mean(probs)), float(np.mean(real))
                md.append(
                    f"| {variant} | {_SITUATION_NAMES[situation]} | {len(probs)} | {100 * imagined:.0f} % | "
                    f"{100 * world:.0f} % | {100 * (imagined - world):+.0f} |"
                )
                headline.append(
                    f"{variant}: converged, greedy, {_SITUATION_NAMES[situation]}: imagined {100 * imagined:.0f} %, "
                    f"in the world {100 * world:.0f} %"
                )
    if not md:
        return []
    return [
        "### Imagined against real success",
        "",
        "Experiment 1, each infant's Q trained to convergence in imagination, greedy: the probability that its plan "
        "reaches the goal over the imagery's imagined outcomes (the learn stage's cards; a single-image imagery gives 0 or "
        "1), the mean over infants, beside the success of the same Q's test in the simulator.",
        "",
        "| variant | situation | infants | imagined | in the world | difference [points] |",
        "| --- | --- | --- | --- | --- | --- |",
        *md,
        "",
    ]


_CALIBRATION = {
    "tool_use": (
        "tool use",
        "For every skill of the infant that owns all of an explored individual's skills, from each initial posture",
        "the skill retrieves the toy",
        "reliability.png",
    ),
    "sorting": (
        "sorting",
        "For every action of the first robots (`evaluate.replay_robots`), from the start of each of their first "
        "`evaluate.replay_tasks` test tasks and from where one play of each first action left the robot (the replays "
        "start from that same simulator state)",
        "the action puts the object on its colour's side, as the robot's camera and goal judge it",
        "reliability_sorting.png",
    ),
}


def _calibration_section(replays: Sequence[Mapping[str, Any]], folder: Path, headline: list[str]) -> list[str]:
    """Per experiment, the imagined probability of the goal of one skill (action) from each start
    against the rate at which its replays reach it: Brier scores and the reliability plot."""
    md: list[str] = []
    for experiment, (name, pairs, goal, plot) in _CALIBRATION.items():
        rows = [r for r in replays if r.get("experiment", "tool_use") == experiment]
        ours, recall = calibration(rows, "imagined_goal"), calibration(rows, "recall_goal")
        if ours is None:
            continue
        md += [
            "### The imagery's calibration" + ("" if experiment == "tool_use" else f": {name}"),
            "",
            f"{pairs} ({ours.pairs} pairs, {ours.replays} replays): the imagery's imagined probability that {goal}, "
            "against the rate at which its replays did. The Brier score is over every replay (0 is a sure and right "
            "imagery; a sure guess of the majority outcome scores that outcome's minority rate). *recall*: the nearest "
            "logged transition alone, carried to the start (the `relative` imagery's single-repeat recall, from the same "
            "transitions), a probability of 0 or 1.",
            "",
            "| imagined by | pairs | replays | Brier |",
            "| --- | --- | --- | --- |",
            f"| imagery | {ours.pairs} | {ours.replays} | {ours.brier:.4f} |",
        ]
        curves = {"imagery": ours.bins}
        if recall is not None:
            md.append(f"| recall | {recall.pairs} | {recall.replays} | {recall.brier:.4f} |")
            curves["recall"] = recall.bins
        plots.reliability(curves, folder / plot, name)
        md += ["", f"![reliability]({plot})", ""]
        headline.append(
            f"{name}, imagined goal against replays: Brier {ours.brier:.3f}"
            + (f" (single-repeat recall {recall.brier:.3f})" if recall is not None else "")
        )
    return md


def write_outputs(
    folder: Path,
    run: str,
    cfg: PipelineConfig,
    rows: list[dict[str, Any]],
    costs: list[dict[str, Any]],
    traces: list[Trace],
    cameras: Mapping[str, Any],
    resolved_config: str,
    replays: Sequence[Mapping[str, Any]] = (),
    curves: Sequence[Mapping[str, Any]] = (),
    imagery: Mapping[str, list[dict[str, Any]]] | None = None,
    examples: Mapping[str, Sequence[tuple[str, Any, Any, Any]]] | None = None,
) -> list[str]:
    """Write the plots, ``report.md`` and ``recording.rrd`` into ``folder``; returns the headline lines.
    ``imagery``: per dataset its models' imagery metrics (with their greedy results in imagination);
    ``examples``: per dataset held-out transitions to draw (label, map before, imagined, real)."""
    e = cfg.evaluate
    md = [f"# mindseye evaluation: {run}", ""]
    headline: list[str] = []
    recorded: dict[str, tuple[list[CellFigures], list[RobotFigures]]] = {}
    for variant in cfg.learn.variants:
        lines, cells, robots = _variant_sections(variant, select(rows, variant), select(costs, variant), cfg, folder, headline)
        md += lines
        recorded[variant] = (cells, robots)
    md += _converged_section(converged_figures(rows, costs, e.level), headline)
    md += _ceiling_section(ceiling_figures(rows), headline)
    md += _curves_section(curves, cfg, folder, headline)
    skills = [r for r in replays if r.get("experiment", "tool_use") == "tool_use"]
    agree = replay_agreement(skills)
    if agree:
        n = int(skills[0]["replays"])
        md += [
            "### What one skill does: the logged experience against the simulator",
            "",
            f"Every skill of every explored infant was replayed {n} times from each initial posture, with the tests' motor "
            "noise, and judged at rest by the physics; *possible* reads the same pairs off the logged experience repeats. "
            f"Of the {agree['retrieving_pairs']} (skill, posture) pairs that retrieved the toy in most of their logged repeats, "
            f"{_share(agree['retrieving'])} retrieve it in most of their replays; of the other "
            f"{agree['pairs'] - agree['retrieving_pairs']}, {_share(agree['failing'])} fail in most of their replays too "
            f"({100 * agree['all']:.0f} % of all {agree['pairs']} pairs agree; `replays.parquet` has them all).",
            "",
        ]
        headline.append(
            f"tool use, skills replayed: {_share(agree['retrieving'])} of the {agree['retrieving_pairs']} logged retrievals "
            f"retrieve in most of {n} replays"
        )
    md += _imagery_section(imagery or {}, headline)
    if examples:
        plots.imagery_grid(examples, folder / "imagery_examples.png")
        md += [
            "Held-out transitions of each dataset's first individual, those in which the object moved first: the map "
            "before, the imagined map after (the mean of the imagined distribution: a hedged cell is dim) and the real one.",
            "",
            "![imagery examples](imagery_examples.png)",
            "",
        ]
    md += _imagined_section(imagery or {}, rows, headline)
    md += _calibration_section(replays, folder, headline)
    for experiment in ("tool_use", "sorting"):
        a = judgement_agreement(rows, experiment)
        if a:
            md += [
                f"**{experiment}: judgements of the {a['tests']} tests** (agreement with the physics' judgement, "
                f"which says success in {100 * a['success']:.0f} %): the imagined outcome of the chosen actions "
                f"{100 * a['goal_imagined_agrees']:.0f} %, the individual's own camera goal {100 * a['goal_seen_agrees']:.0f} %, "
                f"the camera's judgement {100 * a['success_camera_agrees']:.0f} %.",
                "",
            ]
    md += ["## Resolved configuration", "", "```yaml", resolved_config.rstrip(), "```", ""]
    (folder / "report.md").write_text("\n".join(md))
    # The overviews show one variant's figures: ours (the project's model) where it ran, else the first.
    shown = "ours" if "ours" in cfg.learn.variants else (cfg.learn.variants[0] if cfg.learn.variants else "")
    first = recorded.get(shown, ([], []))
    _record(folder / "recording.rrd", run, traces, cameras, *first, folder, headline, shown)
    return headline
