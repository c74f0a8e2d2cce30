"""The evaluate stage's PNG figures: Figs. 7 and 8 (experiment 1), the robots' success rates and Fig. 12 (experiment 2).

Every figure is a :class:`matplotlib.figure.Figure` drawn by its own ``FigureCanvasAgg``, never
through pyplot, so nothing here selects a global backend, needs a display or registers a figure
that would have to be closed. Each function writes one PNG at :data:`DPI` and returns the Figure,
so a caller (or a test) can read back the data it plots.

Artists that carry data have a ``gid`` naming what they show, e.g. ``planning/tool_far_from_toy/rate``
for a measured line, so they are found without relying on drawing order or legend text.
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.artist import Artist
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

__all__ = [
    "DPI",
    "SITUATIONS",
    "STRATEGIES",
    "development",
    "imagery_grid",
    "learning_curves",
    "pmc_bars",
    "reliability",
    "robot_rates",
]

DPI = 120
STRATEGIES: tuple[str, ...] = ("reactive", "planning")  # panel order of Figs. 7 and 8
# The two test situations of section 4.6: (legend name, colour), as the paper draws them.
SITUATIONS: dict[str, tuple[str, str]] = {
    "tool_behind_toy": ("tool behind toy", "tab:blue"),
    "tool_far_from_toy": ("tool far from toy", "tab:red"),
}
_PAPER_GREY = "0.45"
_PANEL_COLUMNS = 3  # pmc_bars wraps into rows beyond this many panels


def _new_figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)  # attaches itself as fig.canvas
    return fig


def _suptitle(fig: Figure, title: str) -> None:
    """The figure title, wrapped onto more lines until it fits the figure's width (a one-panel
    figure is narrower than a long title)."""
    text = fig.suptitle(title)
    # the figure's FigureCanvasAgg (_new_figure) has it; matplotlib's stubs declare only FigureCanvasBase
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    room, chars = 0.96 * fig.bbox.width, len(title)
    while text.get_window_extent(renderer).width > room and chars > 12:
        chars = int(chars * 0.85)
        text.set_text(textwrap.fill(title, chars))


def _save(fig: Figure, path: Path) -> Figure:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png", dpi=DPI)
    return fig


def _finite(value: float | None) -> bool:
    return value is not None and math.isfinite(value)


def development(
    rows: Sequence[Mapping],
    paper: Mapping[str, Sequence[float | None]] | None,
    path: Path,
    title: str,
    x_label: str,
    x_ticks: Sequence[int],
    x_tick_labels: Sequence[str] | None = None,
) -> Figure:
    """Success rate [%] against age (Figs. 7 and 8): one panel per strategy, one line per situation.

    Args:
        rows: One per (strategy, situation, x) with keys ``strategy`` (one of :data:`STRATEGIES`),
            ``situation`` (a key of :data:`SITUATIONS`), ``x`` (int, e.g. age in months), ``rate``,
            ``lo``, ``hi`` (in [0, 1]; ``lo``/``hi`` the 95 % Wilson interval) and ``possible``
            (in [0, 1] or None: the fraction of individuals for whom some sequence of their skills
            could retrieve the toy). A row with a NaN rate is an empty cell and is skipped.
        paper: ``paper[situation]`` aligned with ``x_ticks``, None where the paper gives no value;
            drawn in every panel as hollow markers on a grey dashed line. None draws no paper values.
        path: The PNG to write.
        title: The figure title.
        x_label: The x axis label.
        x_ticks: The x positions of the ticks (and of the paper's values).
        x_tick_labels: Their labels; ``str(x)`` by default.

    Returns:
        The Figure. Per panel: the measured line ``{strategy}/{situation}/rate`` (solid) with its error
        bars ``.../interval``, ``{strategy}/{situation}/possible`` (dotted) and ``.../paper`` (dashed).
    """
    if len(x_ticks) == 0:
        raise ValueError("x_ticks: expected at least one tick")
    if x_tick_labels is not None and len(x_tick_labels) != len(x_ticks):
        raise ValueError(f"x_tick_labels: expected {len(x_ticks)} labels (one per x tick), got {len(x_tick_labels)}")
    for situation, values in (paper or {}).items():
        if situation not in SITUATIONS:
            raise ValueError(f"paper: unknown situation {situation!r}, expected one of {', '.join(SITUATIONS)}")
        if len(values) != len(x_ticks):
            raise ValueError(f"paper[{situation!r}]: expected {len(x_ticks)} values (one per x tick), got {len(values)}")
    cells: dict[tuple[str, str], list[Mapping]] = {}
    for row in rows:
        if row["strategy"] not in STRATEGIES:
            raise ValueError(f"rows: unknown strategy {row['strategy']!r}, expected one of {', '.join(STRATEGIES)}")
        if row["situation"] not in SITUATIONS:
            raise ValueError(f"rows: unknown situation {row['situation']!r}, expected one of {', '.join(SITUATIONS)}")
        if not _finite(row["rate"]):
            continue  # an empty cell: no individual of that age was tested in that situation
        cells.setdefault((row["strategy"], row["situation"]), []).append(row)
    strategies = [s for s in STRATEGIES if any(key[0] == s for key in cells)]
    if not strategies:
        raise ValueError("rows: no row with a finite rate")

    fig = _new_figure(4.2 * len(strategies), 3.9)
    axes = fig.subplots(1, len(strategies), sharey=True, squeeze=False)[0]
    handles: dict[str, Artist] = {}
    pad = 0.5 * (max(x_ticks) - min(x_ticks)) / max(len(x_ticks) - 1, 1)
    for ax, strategy in zip(axes, strategies):
        for situation, (name, colour) in SITUATIONS.items():
            cell = sorted(cells.get((strategy, situation), []), key=lambda r: r["x"])
            gid = f"{strategy}/{situation}"
            if cell:
                x = np.array([r["x"] for r in cell], dtype=float)
                rate = 100.0 * np.array([r["rate"] for r in cell], dtype=float)
                lo = 100.0 * np.array([r["lo"] for r in cell], dtype=float)
                hi = 100.0 * np.array([r["hi"] for r in cell], dtype=float)
                # Clipped at zero: a Wilson bound equal to the rate may differ from it by rounding.
                yerr = np.clip(np.vstack([rate - lo, hi - rate]), 0.0, None)  # shape (2, n)
                bars = ax.errorbar(x, rate, yerr=yerr, color=colour, marker="o", ms=5, lw=1.8, capsize=3, label=name)
                bars.lines[0].set_gid(f"{gid}/rate")
                bars.lines[2][0].set_gid(f"{gid}/interval")  # the vertical bars, one segment (x, lo)-(x, hi) per point
                possible = [(r["x"], r["possible"]) for r in cell if _finite(r.get("possible"))]
                if possible:
                    px, py = np.array(possible, dtype=float).T
                    ax.plot(px, 100.0 * py, color=colour, ls=":", lw=1.5, label=f"{name} (possible)", gid=f"{gid}/possible")
            paper_values = (paper or {}).get(situation)
            known = [(t, v) for t, v in zip(x_ticks, paper_values or ()) if v is not None]
            if known:
                kx, ky = np.array(known, dtype=float).T
                ax.plot(
                    kx,
                    100.0 * ky,
                    color=_PAPER_GREY,
                    ls="--",
                    lw=1.0,
                    marker="s",
                    ms=6,
                    mfc="none",
                    mec=colour,
                    label=f"{name} (paper)",
                    gid=f"{gid}/paper",
                )
        ax.set_title(strategy)
        ax.set_xlabel(x_label)
        ax.set_xticks(list(x_ticks), labels=list(x_tick_labels) if x_tick_labels is not None else [str(t) for t in x_ticks])
        ax.set_xlim(min(x_ticks) - pad, max(x_ticks) + pad)
        ax.set_ylim(-4, 104)  # 0-100 %, with room for the markers at the ends
        ax.set_yticks(range(0, 101, 20))
        ax.grid(alpha=0.3)
        for handle, label in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(label, handle)
    axes[0].set_ylabel("success rate [%]")
    _suptitle(fig, title)
    # One legend row per situation: matplotlib fills a legend column by column, so the order is by kind first.
    kinds = [k for k in ("", " (possible)", " (paper)") if any(f"{name}{k}" in handles for name, _ in SITUATIONS.values())]
    order = [f"{name}{k}" for k in kinds for name, _ in SITUATIONS.values() if f"{name}{k}" in handles]
    fig.legend(
        [handles[label] for label in order], order, loc="outside lower center", ncol=len(kinds), fontsize="small", frameon=False
    )
    return _save(fig, path)


def robot_rates(rates: Mapping[str, Sequence[float]], path: Path, paper_fraction_perfect: float | None = 0.10) -> Figure:
    """Experiment 2: how the robots' success rates over their 10 tests are distributed, one panel per setting.

    Args:
        rates: Setting name (e.g. ``"10 cycles"``) -> one success rate in [0, 1] per robot.
        path: The PNG to write.
        paper_fraction_perfect: The paper's fraction of robots that succeed in all tests (about 10 %,
            section 5), drawn as a dashed mark over the 100 % bin at that fraction of the robots;
            None draws no paper value.

    Returns:
        The Figure: per setting one panel whose bars (each of ``gid`` ``{setting}/counts``) count the robots
        in the bins centred on 0, 0.1, ..., 1.0, and whose annotation gives the fraction at 100 %.
    """
    if not rates:
        raise ValueError("rates: no setting")
    if paper_fraction_perfect is not None and not 0.0 <= paper_fraction_perfect <= 1.0:
        raise ValueError(f"paper_fraction_perfect: expected a fraction in [0, 1], got {paper_fraction_perfect}")
    centres = np.round(np.arange(11) / 10, 1)  # shape (11,): the success rates of 0..10 tests of 10
    edges = np.concatenate([centres - 0.05, [1.05]])  # shape (12,)
    fig = _new_figure(min(3.6 * len(rates), 10.8), 3.4)
    axes = fig.subplots(1, len(rates), sharey=True, squeeze=False)[0]
    for ax, (setting, values) in zip(axes, rates.items()):
        v = np.asarray(values, dtype=float)
        if not np.all((v >= 0.0) & (v <= 1.0)):  # also rejects NaN
            raise ValueError(
                f"rates[{setting!r}]: expected success rates in [0, 1], got {v[~((v >= 0.0) & (v <= 1.0))].tolist()}"
            )
        counts, _ = np.histogram(v, bins=edges)
        ax.bar(centres, counts, width=0.08, color="tab:green", edgecolor="black", lw=0.6, gid=f"{setting}/counts")
        perfect = int(np.isclose(v, 1.0).sum())
        text = f"at 100 %: {perfect} of {v.size}" + (f" ({100.0 * perfect / v.size:.0f} %)" if v.size else "")
        if paper_fraction_perfect is not None:
            text += f"\npaper: about {100.0 * paper_fraction_perfect:.0f} % (dashed)"
            ax.hlines(
                paper_fraction_perfect * v.size, 0.95, 1.05, colors=_PAPER_GREY, linestyles="--", lw=2.0, gid=f"{setting}/paper"
            )
        ax.text(0.03, 0.97, text, transform=ax.transAxes, va="top", ha="left", fontsize="small", gid=f"{setting}/annotation")
        ax.set_title(setting)
        ax.set_xticks(centres[::2], labels=[f"{100 * c:.0f}" for c in centres[::2]])
        ax.set_xlim(-0.08, 1.08)
        ax.set_xlabel("success rate over 10 tests [%]")
        ax.grid(axis="y", alpha=0.3)
    top = max([max(p.get_height() for p in ax.patches) for ax in axes] + [1.0])
    axes[0].set_ylim(0, 1.35 * top)  # headroom for the annotation above the tallest bar (the axes share y)
    axes[0].set_ylabel("robots")
    axes[0].yaxis.get_major_locator().set_params(integer=True)
    return _save(fig, path)


def pmc_bars(
    activations: Mapping[str, np.ndarray], labels: Sequence[str], path: Path, title: str = "PMC activation at Init"
) -> Figure:
    """Fig. 12: the PMC neurons' activations at one situation, one bar-chart panel per robot or condition.

    Args:
        activations: Panel title (e.g. ``"a) proper: robot 7, red"``) -> activations, shape (len(labels),).
        labels: The action of each PMC neuron, in the order of the activations (e.g. AC, AL, ..., MR).
        path: The PNG to write.
        title: The figure title.

    Returns:
        The Figure: per panel one bar per label (each of ``gid`` the panel title), its height the activation.
    """
    if not activations:
        raise ValueError("activations: no panel")
    n = len(activations)
    columns = min(n, _PANEL_COLUMNS)
    rows = math.ceil(n / columns)
    fig = _new_figure(3.6 * columns, 2.9 * rows + 0.4)
    axes = fig.subplots(rows, columns, sharey=True, squeeze=False).ravel()
    for ax, (name, values) in zip(axes, activations.items()):
        a = np.asarray(values, dtype=float)
        if a.shape != (len(labels),):
            raise ValueError(f"activations[{name!r}]: expected shape ({len(labels)},) (one per label), got {a.shape}")
        ax.bar(np.arange(len(labels)), a, color="tab:purple", edgecolor="black", lw=0.6, gid=name)
        ax.axhline(0.0, color="black", lw=0.6)
        ax.set_xticks(np.arange(len(labels)), labels=list(labels))
        ax.set_title(name, fontsize="medium")
        ax.grid(axis="y", alpha=0.3)
    for ax in axes[n:]:
        ax.set_visible(False)  # the empty cells of the last row
    for ax in axes[::columns]:
        ax.set_ylabel("activation")
    _suptitle(fig, title)
    return _save(fig, path)


_CURVE_STYLES: dict[tuple[str, str], tuple[str, str]] = {  # (variant, strategy) -> (colour, line style)
    ("ours", "planning"): ("tab:green", "-"),
    ("ours", "reactive"): ("tab:purple", "-"),
    ("paper", "planning"): ("tab:green", ":"),
    ("paper", "reactive"): ("tab:purple", ":"),
}


def learning_curves(points: Sequence, path: Path, checkpoints: Sequence[int]) -> Figure:
    """Success against training cycles, one panel per experiment-1 situation and one for experiment 2.

    ``points`` are :class:`mindseye.evaluate.cell_figures.CurvePoint` (per situation); each curve is drawn
    over equally spaced ``checkpoints`` with its Wilson band, and its converged point (where each
    individual's run settled, the cycles' median in its label) one step to the right. Experiment 1's
    panels carry the share of tests that were possible as a dashed grey line.
    """
    panels = [("tool_use", s) for s in SITUATIONS] + [("sorting", "")]
    panels = [p for p in panels if any((q.experiment, q.situation) == p for q in points)]
    fig = _new_figure(4.2 * max(1, len(panels)), 3.8)
    axes = fig.subplots(1, max(1, len(panels)), sharey=True, squeeze=False)[0]
    x_of = {c: k for k, c in enumerate(checkpoints)}
    conv_x = len(checkpoints)
    handles: dict[str, Any] = {}
    for ax, (experiment, situation) in zip(axes, panels):
        mine = [q for q in points if (q.experiment, q.situation) == (experiment, situation)]
        keys = sorted({(q.variant, q.strategy) for q in mine})
        for n, key in enumerate(keys):
            dx = 0.08 * (n - (len(keys) - 1) / 2)  # side by side, so that equal rates stay visible
            curve = sorted((q for q in mine if (q.variant, q.strategy) == key and not q.converged and q.cycles in x_of),
                           key=lambda q: q.cycles)  # fmt: skip
            colour, style = _CURVE_STYLES.get(key, ("0.3", "--"))
            label, gid = f"{key[0]}, {key[1]}", f"{experiment}/{situation or 'all'}/{key[0]}/{key[1]}"
            if curve:
                x = np.array([x_of[q.cycles] for q in curve], float) + dx
                rate = np.array([100 * q.success.rate for q in curve])
                (line,) = ax.plot(x, rate, style, color=colour, marker="o", ms=3, label=label, gid=f"{gid}/rate")
                ax.fill_between(x, [100 * q.success.lo for q in curve], [100 * q.success.hi for q in curve],
                                color=colour, alpha=0.15, linewidth=0, gid=f"{gid}/band")  # fmt: skip
                handles.setdefault(label, line)
            for q in mine:
                if (q.variant, q.strategy) == key and q.converged:
                    lo, hi = 100 * (q.success.rate - q.success.lo), 100 * (q.success.hi - q.success.rate)
                    ax.errorbar([conv_x + dx], [100 * q.success.rate], yerr=[[max(lo, 0)], [max(hi, 0)]],
                                fmt="s" if key[0] == "ours" else "D", color=colour, ms=5, capsize=3,
                                gid=f"{gid}/converged")  # fmt: skip
        possible = [q.possible for q in mine if q.possible is not None]
        if possible:
            line = ax.axhline(
                100 * float(np.mean(possible)), color=_PAPER_GREY, ls="--", lw=1, gid=f"{experiment}/{situation}/possible"
            )
            handles.setdefault("possible", line)
        ax.set_title(SITUATIONS[situation][0] if situation else "sorting (experiment 2)")
        ax.set_xticks(list(range(len(checkpoints))) + [conv_x], labels=[str(c) for c in checkpoints] + ["conv."])
        ax.set_xlim(-0.4, conv_x + 0.4)
        ax.set_ylim(-4, 104)
        ax.set_yticks(range(0, 101, 20))
        ax.set_xlabel("training cycles (greedy tests)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("success rate [%]")
    _suptitle(fig, "Learning curves (95 % Wilson bands; conv.: each individual at convergence)")
    if handles:
        fig.legend(list(handles.values()), list(handles), loc="outside lower center", ncol=len(handles), fontsize="small",
                   frameon=False)  # fmt: skip
    return _save(fig, path)


def reliability(curves: Mapping[str, Sequence[tuple[float, float, int]]], path: Path, experiment: str = "tool use") -> Figure:
    """The reliability plot of imagined probabilities of the goal: per named imagery (``curves``:
    name -> bins of (mean imagined probability, the world's goal rate, replays)), the rate against the
    probability, each point's area by its replays; the diagonal is a perfectly calibrated imagery."""
    fig = _new_figure(4.6, 4.2)
    ax = fig.subplots()
    ax.plot([0, 100], [0, 100], color=_PAPER_GREY, ls="--", lw=1, gid="diagonal")
    total = max((n for bins in curves.values() for _, _, n in bins), default=1)
    for k, (name, bins) in enumerate(curves.items()):
        if not bins:
            continue
        x, y, n = (np.array(v, float) for v in zip(*bins))
        colour = ("tab:green", "tab:purple", "tab:orange")[k % 3]
        ax.plot(100 * x, 100 * y, "-", color=colour, lw=1, label=name, gid=f"{name}/rate")
        ax.scatter(100 * x, 100 * y, s=20 + 180 * n / total, color=colour, alpha=0.7, gid=f"{name}/bins")
    ax.set_xlim(-3, 103)
    ax.set_ylim(-3, 103)
    ax.set_xlabel("imagined probability of the goal [%]")
    ax.set_ylabel("goal reached in the replays [%]")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize="small", frameon=False)
    what = "one skill from each start posture" if experiment == "tool use" else "one action from each start"
    _suptitle(fig, f"Imagery calibration ({experiment}): {what}, against its replays")
    return _save(fig, path)


# The map channels' colours in a drawn PC map, in the order of the channels (the iCub: tool green,
# toy red, as the recording draws them; one channel: the Fetch's object, red).
_MAP_COLOURS: dict[int, tuple[tuple[float, float, float], ...]] = {
    1: ((1.0, 0.2, 0.2),),
    2: ((0.2, 1.0, 0.2), (1.0, 0.2, 0.2)),
}


def _map_rgb(planes: np.ndarray) -> np.ndarray:
    """A PC map (C, h, w) as an RGB image (h, w, 3) in [0, 1], each channel in its colour."""
    planes = np.clip(np.asarray(planes, float), 0.0, 1.0)
    colours = _MAP_COLOURS.get(len(planes)) or tuple(
        (0.3 + 0.7 * (c % 2), 0.3 + 0.7 * (c // 2 % 2), 0.3) for c in range(len(planes))
    )
    rgb = sum(p[..., None] * np.asarray(col) for p, col in zip(planes, colours))
    return np.clip(rgb, 0.0, 1.0)


def imagery_grid(examples: Mapping[str, Sequence[tuple[str, np.ndarray, np.ndarray, np.ndarray]]], path: Path) -> Figure:
    """Held-out transitions as the imagery saw them: per row a transition (``examples``: dataset ->
    (label, map before, the imagined next map (the distribution's mean), the real next map), each
    (C, h, w)), per column before / imagined after / real after."""
    rows = [(name, *ex) for name, exs in examples.items() for ex in exs]
    if not rows:
        raise ValueError("examples: no transition")
    fig = _new_figure(7.2, 1.7 * len(rows) + 0.5)
    axes = fig.subplots(len(rows), 3, squeeze=False)
    for r, (name, label, before, imagined, real) in enumerate(rows):
        for c, (title, planes) in enumerate((("before", before), ("imagined after", imagined), ("real after", real))):
            ax = axes[r, c]
            ax.imshow(_map_rgb(planes), interpolation="nearest", gid=f"{name}/{r}/{title}")
            ax.set_xticks([])
            ax.set_yticks([])
            if r == 0:
                ax.set_title(title, fontsize="medium")
            if c == 0:
                ax.set_ylabel(textwrap.fill(f"{name}: {label}", 22), fontsize="small")
    _suptitle(fig, "Held-out transitions: the map before, the imagined and the real map after")
    return _save(fig, path)
