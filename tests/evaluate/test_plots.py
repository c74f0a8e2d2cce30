"""The evaluate stage's figures: each PNG is written and decodes at its size, and each plots exactly its data."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from matplotlib.colors import same_color
from matplotlib.image import imread

from mindseye.evaluate import plots

AGES = [14, 16, 18, 20, 22]
PMC_LABELS = ["AC", "AL", "AR", "PC", "PL", "PR", "ML", "MR"]


def _by_gid(fig, gid):
    found = fig.findobj(match=lambda artist: artist.get_gid() == gid)
    assert found, f"no artist with gid {gid!r}"
    return found


def _line(fig, gid):
    (line,) = _by_gid(fig, gid)
    return line


def _png_shape(path, fig):
    assert path.is_file()
    image = imread(path)  # raises on a file that is not a PNG
    width, height = fig.get_size_inches() * plots.DPI
    assert image.shape == (round(height), round(width), 4)
    return image


def _cells(seed=0):
    """Rows for both strategies and situations, in shuffled order, with (planning, far, 18) empty."""
    rng = np.random.default_rng(seed)
    table = {}
    for strategy in ("planning", "reactive"):  # not the panel order, which the plot must impose
        for situation in plots.SITUATIONS:
            for age in AGES:
                rate = float(rng.integers(0, 11)) / 10
                lo, hi = max(rate - 0.2, 0.0), min(rate + 0.15, 1.0)
                possible = None if age == 16 else float(rng.integers(int(rate * 10), 11)) / 10
                table[strategy, situation, age] = dict(
                    strategy=strategy, situation=situation, x=age, rate=rate, lo=lo, hi=hi, possible=possible
                )
    table["planning", "tool_far_from_toy", 18].update(rate=math.nan, lo=math.nan, hi=math.nan, possible=0.9)
    rows = list(table.values())
    rng.shuffle(rows)
    return table, rows


PAPER = {"tool_behind_toy": [0.1, 0.3, None, 0.6, 0.9], "tool_far_from_toy": [None, 0.0, 0.2, None, 0.5]}


@pytest.fixture
def development_figure(tmp_path):
    table, rows = _cells()
    path = tmp_path / "fig7.png"
    fig = plots.development(rows, PAPER, path, "Fig. 7", "age [months]", AGES, [f"{a} m" for a in AGES])
    return fig, table, path


def test_development_writes_one_panel_per_strategy_in_paper_order(development_figure):
    fig, _, path = development_figure
    assert [ax.get_title() for ax in fig.axes] == ["reactive", "planning"]
    _png_shape(path, fig)
    assert fig.get_size_inches() * plots.DPI == pytest.approx([1008, 468])
    for ax in fig.axes:
        assert ax.get_ylim()[0] <= 0 and ax.get_ylim()[1] >= 100
        assert [t.get_text() for t in ax.get_xticklabels()] == [f"{a} m" for a in AGES]
        assert list(ax.get_xticks()) == AGES
    assert fig.axes[0].get_ylabel() == "success rate [%]"


@pytest.mark.parametrize("strategy", ["reactive", "planning"])
@pytest.mark.parametrize("situation", ["tool_behind_toy", "tool_far_from_toy"])
def test_development_lines_are_the_rates_intervals_and_possible_fractions_in_x_order(development_figure, strategy, situation):
    fig, table, _ = development_figure
    cells = [table[strategy, situation, a] for a in AGES if not math.isnan(table[strategy, situation, a]["rate"])]
    colour = {"tool_behind_toy": "tab:blue", "tool_far_from_toy": "tab:red"}[situation]

    rate = _line(fig, f"{strategy}/{situation}/rate")
    np.testing.assert_array_equal(rate.get_xdata(), [c["x"] for c in cells])
    np.testing.assert_allclose(rate.get_ydata(), [100 * c["rate"] for c in cells])
    assert rate.get_linestyle() == "-" and same_color(rate.get_color(), colour)

    (interval,) = _by_gid(fig, f"{strategy}/{situation}/interval")
    segments = np.array(interval.get_segments())  # shape (n, 2, 2): (x, lo), (x, hi)
    np.testing.assert_allclose(segments[:, 0], [(c["x"], 100 * c["lo"]) for c in cells])
    np.testing.assert_allclose(segments[:, 1], [(c["x"], 100 * c["hi"]) for c in cells])

    possible = _line(fig, f"{strategy}/{situation}/possible")
    known = [c for c in cells if c["possible"] is not None]
    assert len(known) < len(cells)  # age 16 has none, so leaving it out is tested
    np.testing.assert_array_equal(possible.get_xdata(), [c["x"] for c in known])
    np.testing.assert_allclose(possible.get_ydata(), [100 * c["possible"] for c in known])
    assert possible.get_linestyle() == ":" and same_color(possible.get_color(), colour)


def test_development_skips_the_empty_cell_with_its_possible_fraction(development_figure):
    fig, _, _ = development_figure
    assert 18 not in _line(fig, "planning/tool_far_from_toy/rate").get_xdata()
    assert 18 not in _line(fig, "planning/tool_far_from_toy/possible").get_xdata()
    assert 18 in _line(fig, "reactive/tool_far_from_toy/rate").get_xdata()


@pytest.mark.parametrize("strategy", ["reactive", "planning"])
@pytest.mark.parametrize("situation", ["tool_behind_toy", "tool_far_from_toy"])
def test_development_paper_values_leave_out_none(development_figure, strategy, situation):
    fig, _, _ = development_figure
    line = _line(fig, f"{strategy}/{situation}/paper")
    known = [(a, v) for a, v in zip(AGES, PAPER[situation]) if v is not None]
    np.testing.assert_array_equal(line.get_xdata(), [a for a, _ in known])
    np.testing.assert_allclose(line.get_ydata(), [100 * v for _, v in known])
    assert line.get_linestyle() == "--" and line.get_markerfacecolor() == "none"


def test_development_legend_names_every_line(development_figure):
    fig, _, _ = development_figure
    (legend,) = fig.legends
    # Filled column by column (three columns), so one row per situation.
    assert [t.get_text() for t in legend.get_texts()] == [
        "tool behind toy",
        "tool far from toy",
        "tool behind toy (possible)",
        "tool far from toy (possible)",
        "tool behind toy (paper)",
        "tool far from toy (paper)",
    ]
    handles = dict(zip([t.get_text() for t in legend.get_texts()], legend.legend_handles))
    assert handles["tool far from toy (possible)"].get_linestyle() == ":"
    assert same_color(handles["tool behind toy"].get_color(), "tab:blue")


def test_development_draws_only_the_strategies_present_and_no_paper_when_none(tmp_path):
    table, _ = _cells()
    rows = [r for r in table.values() if r["strategy"] == "planning"]
    fig = plots.development(rows, None, tmp_path / "fig8.png", "Fig. 8", "age [months]", AGES)
    assert [ax.get_title() for ax in fig.axes] == ["planning"]
    assert [t.get_text() for t in fig.axes[0].get_xticklabels()] == [str(a) for a in AGES]
    assert not fig.findobj(match=lambda a: str(a.get_gid()).endswith("/paper"))
    _png_shape(tmp_path / "fig8.png", fig)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"rows": [{"strategy": "greedy", "situation": "tool_behind_toy", "x": 14, "rate": 0.5}]},
         "rows: unknown strategy 'greedy', expected one of reactive, planning"),
        ({"rows": [{"strategy": "planning", "situation": "larger_gap", "x": 14, "rate": 0.5}]},
         "rows: unknown situation 'larger_gap', expected one of tool_behind_toy, tool_far_from_toy"),
        ({"rows": [{"strategy": "planning", "situation": "tool_behind_toy", "x": 14, "rate": math.nan}]},
         "rows: no row with a finite rate"),
        ({"paper": {"tool_behind_toy": [0.1, 0.2]}}, "paper['tool_behind_toy']: expected 5 values (one per x tick), got 2"),
    ],
)  # fmt: skip
def test_development_rejects_bad_input(tmp_path, change, message):
    args = {"rows": _cells()[1], "paper": PAPER} | change
    with pytest.raises(ValueError) as error:
        plots.development(args["rows"], args["paper"], tmp_path / "x.png", "t", "age", AGES)
    assert str(error.value) == message
    assert not (tmp_path / "x.png").exists()


def test_robot_rates_histograms_count_the_robots_per_bin(tmp_path):
    rng = np.random.default_rng(1)
    successes = {"10 cycles": rng.integers(0, 11, size=40), "100 cycles": rng.integers(4, 11, size=25)}
    successes["100 cycles"][:3] = 10  # at least some perfect robots
    rates = {name: (k / 10).tolist() for name, k in successes.items()}
    fig = plots.robot_rates(rates, tmp_path / "rates.png")
    _png_shape(tmp_path / "rates.png", fig)
    assert [ax.get_title() for ax in fig.axes] == ["10 cycles", "100 cycles"]
    for name, k in successes.items():
        bars = _by_gid(fig, f"{name}/counts")
        np.testing.assert_array_equal([b.get_height() for b in bars], np.bincount(k, minlength=11))
        np.testing.assert_allclose([b.get_x() + b.get_width() / 2 for b in bars], np.arange(11) / 10)
        perfect = int((k == 10).sum())
        (text,) = _by_gid(fig, f"{name}/annotation")
        assert text.get_text() == f"at 100 %: {perfect} of {k.size} ({100 * perfect / k.size:.0f} %)\npaper: about 10 % (dashed)"
        (paper,) = _by_gid(fig, f"{name}/paper")
        np.testing.assert_allclose(paper.get_segments()[0], [[0.95, 0.1 * k.size], [1.05, 0.1 * k.size]])


def test_robot_rates_without_paper_and_rejects_rates_out_of_range(tmp_path):
    fig = plots.robot_rates({"10 cycles": [1.0, 0.5]}, tmp_path / "r.png", paper_fraction_perfect=None)
    assert _by_gid(fig, "10 cycles/annotation")[0].get_text() == "at 100 %: 1 of 2 (50 %)"
    assert not fig.findobj(match=lambda a: a.get_gid() == "10 cycles/paper")
    with pytest.raises(ValueError) as error:
        plots.robot_rates({"10 cycles": [0.5, 1.2, math.nan]}, tmp_path / "bad.png")
    assert str(error.value) == "rates['10 cycles']: expected success rates in [0, 1], got [1.2, nan]"


def test_pmc_bars_heights_are_the_activations(tmp_path):
    rng = np.random.default_rng(2)
    activations = {"a) proper: robot 7, red": rng.random(8), "b) improper: robot 3, red": rng.random(8) - 0.3}
    fig = plots.pmc_bars(activations, PMC_LABELS, tmp_path / "fig12.png")
    _png_shape(tmp_path / "fig12.png", fig)
    assert fig.get_suptitle() == "PMC activation at Init"
    assert [ax.get_title() for ax in fig.axes] == list(activations)
    for ax, (name, a) in zip(fig.axes, activations.items()):
        bars = _by_gid(fig, name)
        np.testing.assert_allclose([b.get_height() for b in bars], a)
        assert [t.get_text() for t in ax.get_xticklabels()] == PMC_LABELS


def test_pmc_bars_wraps_panels_and_checks_shapes(tmp_path):
    activations = {f"robot {i}": np.full(8, i / 10) for i in range(4)}
    fig = plots.pmc_bars(activations, PMC_LABELS, tmp_path / "four.png", title="PMC at Init")
    assert [ax.get_title() for ax in fig.axes if ax.get_visible()] == list(activations)
    assert len(fig.axes) == 6  # 3 columns, 2 rows, the last two hidden
    with pytest.raises(ValueError) as error:
        plots.pmc_bars({"robot 1": np.zeros(7)}, PMC_LABELS, tmp_path / "bad.png")
    assert str(error.value) == "activations['robot 1']: expected shape (8,) (one per label), got (7,)"


def test_a_title_longer_than_a_one_panel_figure_is_wrapped_inside_it(tmp_path):
    title = "PMC at Init, first test task (10 cycles, variant ours)"  # the report's, with one panel
    fig = plots.pmc_bars({"b) improper: robot 2 (20 %)": np.ones(8)}, PMC_LABELS, tmp_path / "one.png", title)
    text = fig._suptitle
    box = text.get_window_extent(fig.canvas.get_renderer())
    assert "\n" in text.get_text() and text.get_text().replace("\n", " ") == title
    assert 0 <= box.x0 and box.x1 <= fig.bbox.width and box.y1 <= fig.bbox.height


_CHILD = """
import sys
from pathlib import Path
import numpy as np
from mindseye.evaluate import plots
plots.pmc_bars({"robot": np.ones(2)}, ["AC", "AL"], Path(sys.argv[1]))
print("matplotlib.pyplot" in sys.modules)
"""


def test_plotting_never_imports_pyplot(tmp_path):
    out = subprocess.run([sys.executable, "-c", _CHILD, str(tmp_path / "p.png")], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
    assert (tmp_path / "p.png").is_file()


def _find(fig, gid):
    return [
        a for ax in fig.axes for a in [*ax.lines, *ax.collections, *ax.containers] if getattr(a, "get_gid", lambda: None)() == gid
    ]


def test_learning_curves_draw_each_curve_its_band_and_converged_point(tmp_path):
    """One panel per experiment-1 situation and one for experiment 2; each line's y values are its
    rates in checkpoint order, its band spans the Wilson interval, and a possible share is drawn."""
    from mindseye.evaluate.cell_figures import CurvePoint
    from mindseye.evaluate.stats import wilson

    def point(exp, sit, variant, strategy, cycles, k, n, conv=False, possible=None):
        return CurvePoint(exp, variant, strategy, sit, cycles, conv, wilson(k, n), possible, 0.0, 0.0, 0.0)

    pts = [point("tool_use", "tool_behind_toy", "ours", "planning", c, k, 10, possible=0.9) for c, k in ((1, 2), (2, 5), (5, 9))]
    pts += [point("tool_use", "tool_behind_toy", "ours", "planning", 4, 8, 10, conv=True)]
    pts += [point("sorting", "", "paper", "planning", c, k, 20) for c, k in ((1, 1), (5, 3), (2, 2))]  # out of order
    fig = plots.learning_curves(pts, tmp_path / "curves.png", (1, 2, 5))
    assert [ax.get_title() for ax in fig.axes] == ["tool behind toy", "sorting (experiment 2)"]
    (line,) = _find(fig, "tool_use/tool_behind_toy/ours/planning/rate")
    np.testing.assert_allclose(line.get_ydata(), [20, 50, 90])
    (sorting,) = _find(fig, "sorting/all/paper/planning/rate")
    np.testing.assert_allclose(sorting.get_ydata(), [5, 10, 15])  # in checkpoint order
    (band,) = _find(fig, "tool_use/tool_behind_toy/ours/planning/band")
    ys = band.get_paths()[0].vertices[:, 1]
    assert math.isclose(ys.min(), 100 * wilson(2, 10).lo, abs_tol=1e-9) and math.isclose(
        ys.max(), 100 * wilson(9, 10).hi, abs_tol=1e-9
    )
    assert _find(fig, "tool_use/tool_behind_toy/ours/planning/converged")
    (possible,) = _find(fig, "tool_use/tool_behind_toy/possible")
    assert possible.get_ydata()[0] == pytest.approx(90)
    assert imread(tmp_path / "curves.png").shape[0] > 100


def test_the_imagery_grid_draws_each_transition_before_imagined_and_real(tmp_path):
    before, after = np.zeros((2, 4, 6)), np.zeros((2, 4, 6))
    before[1, 1, 1], after[1, 1, 3] = 1.0, 1.0  # the toy (channel 1, drawn red) moved two cells
    imagined = 0.5 * before + 0.5 * after  # hedged between staying and moving
    fig = plots.imagery_grid({"icub": [("infant-000, pull (moved)", before, imagined, after)]}, tmp_path / "g.png")
    images = {a.get_gid(): a.get_array() for ax in fig.axes for a in ax.get_images()}
    assert set(images) == {"icub/0/before", "icub/0/imagined after", "icub/0/real after"}
    np.testing.assert_allclose(images["icub/0/before"][1, 1], [1.0, 0.2, 0.2])
    np.testing.assert_allclose(images["icub/0/imagined after"][1, 3], [0.5, 0.1, 0.1])  # half as bright
    np.testing.assert_allclose(images["icub/0/real after"][1, 1], [0.0, 0.0, 0.0])
    assert (tmp_path / "g.png").stat().st_size > 0
    with pytest.raises(ValueError, match="no transition"):
        plots.imagery_grid({}, tmp_path / "h.png")


def test_the_reliability_plot_draws_each_imagerys_bins_against_the_diagonal(tmp_path):
    fig = plots.reliability({"imagery": ((0.1, 0.2, 5), (0.9, 0.8, 15)), "recall": ((0.0, 0.3, 10),)}, tmp_path / "r.png")
    lines = {ln.get_gid(): ln.get_xydata() for ax in fig.axes for ln in ax.get_lines()}
    np.testing.assert_allclose(lines["imagery/rate"], [[10.0, 20.0], [90.0, 80.0]])
    np.testing.assert_allclose(lines["diagonal"], [[0, 0], [100, 100]])
