"""One Rerun recording (``.rrd``) per evaluate run: each experiment's overview, then what each
recorded individual saw, imagined and chose.

A :class:`Recording` owns an explicit :class:`rerun.RecordingStream` saved to a file (never the
global stream, so nothing else in the process can log into it, and no viewer is spawned). It is a
thin layer: one method per thing logged, each validating its arguments and logging with an
explicit time. The entity paths read as a hierarchy (the parts sanitised by :func:`entity_part`)::

    <experiment>                          ViewCoordinates: right-handed, z up (MuJoCo's world), static
    <experiment>/camera                   Transform3D + Pinhole: the experiment's camera, static
    <experiment>/overview/summary         TextDocument: the run's figures for the experiment, static
    <experiment>/overview/<figure>        EncodedImage (PNG): one of the report's plots, static
    <experiment>/<individual>/q           Tensor (neuron, channel, height, width): Q's weights on the map, static
    <experiment>/<individual>/neurons     TextDocument: the PMC neurons' names (and Q's weights on the units), static
    <experiment>/<individual>/<test>/
        camera                            Transform3D + Pinhole: the experiment's camera again, static
        camera/image                      EncodedImage (PNG, lossless): the robot's camera frame, what V1 holds
        camera/imagined                   LineStrips2D: the outline of the imagined next map's objects, over the frame
        camera/real                       LineStrips2D: the outline of the real next map's objects, over the frame
        pc_map                            Image: the PC map the model sees (tool green, toy red; grey)
        imagined                          Image: the imagery connection's prediction of the next map
        real_next                         Image: the map observed after the action
        maps                              Image: the three side by side, cropped to where the objects are
        pmc                               BarChart (n_neurons,): PMC's activation
        choice                            TextDocument: the chosen neuron, its activation, every neuron's
                                          PMC activation and Q value, the imagined and the real outcome

Per-test data is on two timelines: ``test_step`` (sequence, the step within the test) and
``sim_time`` (duration [s], the simulator's clock when known). Everything of an overview is
static, so its views show their data whichever timeline the time panel is on. ``log_time`` is
switched off: the wall clock of the logging says nothing about the experiment and would only be
one more timeline to pick from.

**Why the camera image lives under a per-test copy of the pinhole.** ``test_step`` starts again at
0 in every test, so one shared ``<experiment>/camera/image`` would hold the frames of every test at
the same step and the viewer would show whichever was logged last. Each test therefore gets its own
``<experiment>/<individual>/<test>/camera``, the experiment's pinhole and pose repeated (a few
static numbers), and its frames go under it: they are in 3D under a pinhole, and findable, like
everything else of the test, under ``<experiment>/<individual>/<test>/**``, stored once.

**The blueprint** is sent once, made active and default: at the start when the tests to be
recorded are given (``tests``; the evaluate stage writes its recording after the run, so it knows
them), else by :meth:`Recording.close`. A tab per experiment; in it the overview first (the
summary and the report's plots), then a tab per group of tests (:class:`RecordedTest`: the evaluate
stage groups experiment 1's by age and the Fetch's by robot), in it a tab per test named by what a
researcher compares (situation, strategy, individual) and a tab per individual with its Q. A test's
tab: the camera frame with the imagined (yellow) and the real (cyan) next objects outlined over it,
the PC map, the imagined and the real next map as one image cropped to where the objects are
(:func:`map_bounds`, :func:`maps_strip`), and the choice as text. An individual's Q tab: the Q
tensor (opened on the neuron and channel ``focus`` gives, (0, 0) by default; the evaluate stage
gives :func:`q_focus`, the largest weights, not a neuron the individual never trained) beside the
neurons' names. The web viewer reads the whole blueprint before it shows anything, so a test's tab
has three views (measured in :func:`_test_layout`). PMC's bar chart is logged but not laid out: its
values are in the choice's text. (Sent twice, Rerun's web viewer 0.46 kept the first one it read.)

Rerun is switched off by ``RERUN=off`` in the environment: then nothing is written.
"""

from __future__ import annotations

import re
import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import cv2
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from mindseye.perception.camera import CameraModel
from mindseye.perception.pc_map import TOOL, TOY

__all__ = [
    "APPLICATION_ID",
    "OUTLINE_LEVEL",
    "TIMELINE_SIM",
    "TIMELINE_STEP",
    "Recording",
    "RecordedTest",
    "blueprint",
    "camera_archetypes",
    "choice_text",
    "entity_part",
    "map_bounds",
    "map_image",
    "maps_strip",
    "outline",
    "png_image",
    "q_focus",
]

APPLICATION_ID = "mindseye"
TIMELINE_STEP = "test_step"  # sequence: the step within a test
TIMELINE_SIM = "sim_time"  # duration [s]: the simulator's clock
# A map cell at or above this value is outlined over the camera frame: for the real map a quarter of
# the cell filled, for the imagined one (an expected occupancy) a quarter of the probability.
OUTLINE_LEVEL = 0.25
_IMAGINED_COLOUR, _REAL_COLOUR = (255, 215, 0), (0, 230, 255)  # yellow, cyan: both read on the scenes' colours
_IMAGINED_WIDTH, _REAL_WIDTH = 5.0, 2.0  # the toy's outline [px]: the real one drawn thin over the imagined one
_BOUNDS_MARGIN = 3  # map cells around the objects a zoomed map view keeps

# Characters an entity path part may hold unescaped; anything else becomes "_" so that paths stay
# readable and need no escaping in blueprint queries or on the `rerun` command line.
_UNSAFE = re.compile(r"[^A-Za-z0-9_.-]")
# Names the layout uses itself, one level below an experiment and below an individual.
_RESERVED_INDIVIDUALS = frozenset({"camera", "overview"})
_RESERVED_TESTS = frozenset({"q", "neurons"})


@dataclass(frozen=True)
class RecordedTest:
    """One recorded test as the blueprint shows it: in the tab ``group`` (default: its individual),
    named ``title`` (default: ``individual/test``), its map views zoomed on ``bounds`` (map cells
    ``(x0, x1, y0, y1)``, :func:`map_bounds`; None: the whole map)."""

    individual: str
    test: str
    group: str = ""
    title: str = ""
    bounds: tuple[float, float, float, float] | None = None


def entity_part(name: str) -> str:
    """One entity path part for ``name``: characters other than ``A-Za-z0-9_.-`` become ``_``.

    Raises:
        ValueError: if the result is empty, only dots, or starts with ``__`` (Rerun reserves those).
    """
    part = _UNSAFE.sub("_", str(name))
    if not part.strip(".") or part.startswith("__"):
        raise ValueError(f"{name!r} cannot name an entity path part")
    return part


def map_image(pc_map: np.ndarray) -> np.ndarray:
    """A PC map (C, h, w) in [0, 1] as an image: C = 2 -> (h, w, 3) RGB, tool green and toy red; C = 1 -> (h, w) grey.

    Values are clipped to [0, 1] and rounded to uint8 (a cell's fraction in 1/255 steps).
    """
    m = np.asarray(pc_map, dtype=float)
    if m.ndim != 3 or m.shape[0] not in (1, 2):
        raise ValueError(f"a PC map has shape (C, h, w) with C = 1 or 2, got {m.shape}")
    levels = np.round(np.clip(m, 0.0, 1.0) * 255).astype(np.uint8)  # (C, h, w)
    if m.shape[0] == 1:
        return levels[0]
    rgb = np.zeros(m.shape[1:] + (3,), dtype=np.uint8)
    rgb[..., 1] = levels[TOOL]
    rgb[..., 0] = levels[TOY]
    return rgb


def q_focus(w: np.ndarray, map_shape: tuple[int, int, int]) -> tuple[int, int]:
    """The (neuron, channel) whose Q weights on the map (the first C x H x W of ``w``'s (n_neurons,
    n_inputs) inputs) have the largest norm: where the Q tensor's view opens (the first on a tie;
    (0, 0) when all are zero)."""
    c, h, wd = (int(v) for v in map_shape)
    m = np.asarray(w, float)[:, : c * h * wd].reshape(len(w), c, h * wd)
    n, ch = np.unravel_index(int(np.argmax(np.einsum("ncx,ncx->nc", m, m))), (len(w), c))
    return int(n), int(ch)


def maps_strip(maps: Sequence[np.ndarray], bounds: tuple[float, float, float, float] | None = None) -> np.ndarray:
    """Maps (each (C, h, w)) side by side as one image (:func:`map_image` of each), cropped to
    ``bounds`` (map cells ``(x0, x1, y0, y1)``, :func:`map_bounds`) and parted by a grey column."""
    images = [map_image(m) for m in maps]
    if bounds is not None:
        x0, x1, y0, y1 = (int(round(v)) for v in bounds)
        images = [im[y0:y1, x0:x1] for im in images]
    gap = np.full(images[0].shape[:1] + (1,) + images[0].shape[2:], 96, np.uint8)
    return np.concatenate([x for im in images for x in (im, gap)][:-1], axis=1)


def png_image(rgb: np.ndarray) -> rr.EncodedImage:
    """An (H, W, 3) uint8 RGB frame as a lossless PNG for Rerun: the pixels decode as they were, in
    a fraction of the raw bytes for a rendered scene."""
    ok, png = cv2.imencode(".png", np.ascontiguousarray(np.asarray(rgb)[..., ::-1]))
    if not ok:
        raise ValueError(f"an image of shape {np.shape(rgb)} cannot be encoded as PNG")
    return rr.EncodedImage(contents=png.tobytes(), media_type="image/png")


def map_bounds(maps: Sequence[np.ndarray], level: float = OUTLINE_LEVEL) -> tuple[float, float, float, float] | None:
    """Where the objects are in a test's maps (each (C, h, w)): the box ``(x0, x1, y0, y1)`` in map
    cells around every cell at or above ``level`` in any of them, :data:`_BOUNDS_MARGIN` cells wider on
    each side and at least a quarter of the map wide and high (so that a one-cell object is seen
    with its surroundings), within the map; None where no cell is that full."""
    if not maps:
        return None
    h, w = np.shape(maps[0])[1:]
    full = np.zeros((h, w), bool)
    for m in maps:
        full |= (np.asarray(m, float) >= level).any(axis=0)
    rows, cols = np.nonzero(full)
    if not rows.size:
        return None

    def span(lo: int, hi: int, size: int) -> tuple[float, float]:
        lo, hi = lo - _BOUNDS_MARGIN, hi + 1 + _BOUNDS_MARGIN
        short = max(0, -(-size // 4) - (hi - lo))  # at least a quarter of the map
        lo, hi = lo - short // 2, hi + short - short // 2
        shift = max(0, -lo) - max(0, hi - size)  # within the map
        return float(max(0, lo + shift)), float(min(size, hi + shift))

    return (*span(int(cols.min()), int(cols.max()), w), *span(int(rows.min()), int(rows.max()), h))


def outline(plane: np.ndarray, width: int, height: int, level: float = OUTLINE_LEVEL) -> np.ndarray:
    """The outline of the cells of one map channel (h, w) at or above ``level``, in the pixels of a
    ``width`` x ``height`` camera frame the map was made from (the map is the whole frame resized, so
    cell (r, c) covers x in [c w', (c + 1) w'), y in [r h', (r + 1) h')): one segment per cell edge
    between a full cell and an empty one (or the map's border), as an (n, 2, 2) array of strips."""
    full = np.pad(np.asarray(plane, float) >= level, 1)
    inner = full[1:-1, 1:-1]
    segments = []
    for (dr, dc), (a, b) in {
        (-1, 0): ((0, 0), (1, 0)),  # the edge above the cell: from its top-left to its top-right corner
        (1, 0): ((0, 1), (1, 1)),
        (0, -1): ((0, 0), (0, 1)),
        (0, 1): ((1, 0), (1, 1)),
    }.items():
        r, c = np.nonzero(inner & ~full[1 + dr : full.shape[0] - 1 + dr, 1 + dc : full.shape[1] - 1 + dc])
        segments.append(np.stack([np.c_[c + a[0], r + a[1]], np.c_[c + b[0], r + b[1]]], axis=1))
    h, w = inner.shape
    return np.concatenate(segments).astype(float) * np.array([width / w, height / h])


def choice_text(
    step: int,
    labels: Sequence[str],
    pmc: np.ndarray,
    chosen: int,
    q_values: np.ndarray | None = None,
    goal_probability: float | None = None,
    reward: float | None = None,
) -> str:
    """One step's choice as Markdown that a normal-sized panel shows: the chosen neuron and its
    activation, what the imagery expected (the probability of the goal) and what happened (the
    reward), then every neuron's PMC activation (as a bar), its Q value, and the chosen one marked."""
    pmc = np.asarray(pmc, float)
    lines = [f"### step {step}: {labels[chosen]}", ""]
    detail = f"neuron {chosen}, PMC activation {pmc[chosen]:.3f}"
    if q_values is not None:
        q = float(np.asarray(q_values, float)[chosen])
        detail += f" = affordance {pmc[chosen] - q:.3f} + Q {q:.3f}"
    lines.append(detail)
    if goal_probability is not None:
        lines += ["", f"imagined: the goal with probability {goal_probability:.2f}"]
    if reward is not None:
        lines += ["", f"real: {'the goal reached' if reward >= 1.0 else 'no goal'} (reward {reward:g})"]
    finite = pmc[np.isfinite(pmc)]
    top = float(np.abs(finite).max()) if finite.size else 0.0
    lines += ["", "| | neuron | PMC | Q | |", "| --- | --- | ---: | ---: | --- |"]
    for k, name in enumerate(labels):
        bar = "\u2588" * int(round(10 * max(pmc[k], 0.0) / top)) if top > 0 and np.isfinite(pmc[k]) else ""
        q_text = "-" if q_values is None else f"{float(q_values[k]):.3f}"
        mark = "\u25b6" if k == chosen else ""
        lines.append(f"| {mark} | {name} | {pmc[k]:.3f} | {q_text} | {bar} |")
    return "\n".join(lines)


def blueprint(
    experiments: Sequence[str],
    tests: Mapping[str, Sequence[RecordedTest]] | None = None,
    overviews: Mapping[str, Sequence[str]] | None = None,
    focus: Mapping[tuple[str, str], tuple[int, int]] | None = None,
) -> rrb.Blueprint:
    """The viewer's layout: a tab per experiment, in it its overview first, then a tab per group of
    tests, in it a tab per test (:class:`RecordedTest`).

    Args:
        experiments: the experiments' entity path parts.
        tests: per experiment, its recorded tests' views (parts), in the order their tabs go.
        overviews: per experiment, the entity path parts of its overview's figures (under
            ``<experiment>/overview``); an overview tab is there for every experiment that has a
            summary or a figure.
        focus: (experiment, individual) parts -> the (neuron, channel) the Q tensor's view opens on
            (default (0, 0)).
    """
    tabs, focus, overviews = [], focus or {}, overviews or {}
    for e in experiments:
        summary = rrb.TextDocumentView(origin=f"{e}/overview/summary", name="summary")
        figures = [rrb.Spatial2DView(origin=f"{e}/overview/{f}", name=f.replace("_", " ")) for f in overviews.get(e, ())]
        overview: rrb.Container | rrb.View = summary
        if figures:
            grid = rrb.Grid(*figures, grid_columns=min(2, len(figures)))
            overview = rrb.Horizontal(summary, grid, column_shares=[2, 3], name="overview")
        views: list[rrb.Container | rrb.View] = [overview]
        groups: dict[str, list[rrb.Container]] = {}
        individuals: dict[str, list[str]] = {}  # group -> its individuals, in order
        for t in (tests or {}).get(e, ()):
            groups.setdefault(t.group or t.individual, []).append(_test_layout(e, t))
            mine = individuals.setdefault(t.group or t.individual, [])
            if t.individual not in mine:
                mine.append(t.individual)
        for group, layouts in groups.items():
            qs = [_q_layout(e, ind, focus.get((e, ind), (0, 0))) for ind in individuals[group]]
            views.append(rrb.Tabs(*layouts, *qs, name=group))
        if not groups:  # no test recorded: the experiment's camera too
            views.append(rrb.Spatial3DView(origin=e, contents="$origin/camera/**", name="camera"))
        tabs.append(rrb.Tabs(*views, name=e, active_tab=0))
    # The blueprint and selection panels folded away: the views get the width of a 1400-pixel screen.
    return rrb.Blueprint(
        rrb.Tabs(*tabs, active_tab=0),
        rrb.TimePanel(timeline=TIMELINE_STEP, state="collapsed"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )


def _test_layout(e: str, view: RecordedTest) -> rrb.Container:
    """One test's tab, in three views: the blueprint holds every view of every test and the viewer
    reads all of it before it shows anything (at 50 tests, a layout of 11 views each took 55 s of
    the web viewer's load here, 6 views 45 s). PMC's bars and the neurons' names are in the choice's
    text; the three maps are one image (:meth:`Recording.real_next`); Q is a tab per individual."""
    t = f"{e}/{view.individual}/{view.test}"
    return rrb.Horizontal(
        rrb.Vertical(
            rrb.Spatial2DView(origin=f"{t}/camera", name="camera: imagined (yellow) and real (cyan) next objects"),
            rrb.Spatial2DView(origin=f"{t}/maps", name="PC map | imagined next | real next"),
            row_shares=[3, 2],
        ),
        rrb.TextDocumentView(origin=f"{t}/choice", name="the choice"),
        column_shares=[3, 2],
        name=view.title or f"{view.individual}/{view.test}",
    )


def _q_layout(e: str, ind: str, focus: tuple[int, int]) -> rrb.Container:
    """An individual's Q weights on the map (the view opens on ``focus``: neuron, channel) beside the
    neurons' names and their weights on the inputs after the map."""
    return rrb.Horizontal(
        rrb.TensorView(
            origin=f"{e}/{ind}/q",
            name="Q weights on the map",
            # one neuron's (and channel's) weights as an image of the map; the sliders pick them
            slice_selection=rrb.TensorSliceSelection(
                width=3,
                height=2,
                indices=[rr.TensorDimensionIndexSelection(0, focus[0]), rr.TensorDimensionIndexSelection(1, focus[1])],
            ),
        ),
        rrb.TextDocumentView(origin=f"{e}/{ind}/neurons", name="neurons"),
        name=f"{ind}: Q weights",
    )


def camera_archetypes(camera: CameraModel) -> tuple[rr.Transform3D, rr.Pinhole]:
    """The camera's pose in the world and its pinhole, as Rerun archetypes for one entity."""
    # CameraModel is MuJoCo's camera, x right, y up, looking along -z: Rerun's RUB. Its rotation
    # (camera axes as columns, in the world) and position are then the pinhole's parent-from-camera
    # transform as they are, with no conversion to the optical frame.
    return (
        rr.Transform3D(translation=np.asarray(camera.position, float), mat3x3=np.asarray(camera.rotation, float)),
        rr.Pinhole(
            resolution=[camera.width, camera.height],
            # A Python float: Rerun 0.41 takes any other scalar type (numpy's float64 too) for a pair,
            # fails to index it, and logs the pinhole empty with only a warning.
            focal_length=float(camera.focal),
            # Rerun's image plane runs from 0 to W as CameraModel's does (pixel (i, j) covers
            # [i, i + 1)), so the centre is W / 2, not the (W - 1) / 2 of the ROS calibration.
            principal_point=[camera.width / 2, camera.height / 2],
            camera_xyz=rr.ViewCoordinates.RUB,
        ),
    )


class Recording:
    """One .rrd file; entity paths <experiment>/<individual>/<test>/...; timelines test_step (sequence), sim_time (duration, s).

    The layout is drawn in the module docstring. Every method sets the time it logs at itself
    (Rerun's time is per thread and per stream), so calls need no order beyond: :meth:`camera` of an
    experiment before the first camera image of its tests, and a step's :meth:`test_step` before its
    :meth:`real_next`. Use it as a context manager, or call :meth:`close`: the file's footer is
    written then.

    Args:
        path: the .rrd file to write (its folder is created).
        run: the run's name, the recording's name in the viewer.
        experiments: the experiments this run records; any other is refused.
        tests: per experiment, the tests to be recorded (:class:`RecordedTest`, or (individual, test)
            names): the blueprint is then sent at once (else by :meth:`close`).
        overviews: per experiment, the names of the figures its :meth:`overview` will log (needed
            with ``tests``, as the blueprint goes first).
        focus: (experiment, individual) names -> the (neuron, channel) their Q tensor's view opens
            on (:func:`q_focus`; default (0, 0)).
    """

    def __init__(
        self,
        path: Path,
        run: str,
        experiments: Sequence[str],
        tests: Mapping[str, Sequence[RecordedTest | tuple[str, str]]] | None = None,
        overviews: Mapping[str, Sequence[str]] | None = None,
        focus: Mapping[tuple[str, str], tuple[int, int]] | None = None,
    ) -> None:
        self.path = Path(path)
        self._names: dict[str, str] = {}  # entity path part -> the name it came from
        self._experiments = {name: self._part(name) for name in experiments}
        if not self._experiments:
            raise ValueError("a recording needs at least one experiment")
        self._cameras: dict[str, CameraModel] = {}  # experiment part -> its camera
        self._tests: dict[str, list[RecordedTest]] = {e: [] for e in self._experiments.values()}
        self._neurons: dict[tuple[str, str], tuple[str, ...]] = {}  # (experiment, individual) parts -> names
        # test path -> its last step, choice_text's arguments, its PC map and imagined map
        self._choices: dict[str, tuple[int, dict, np.ndarray, np.ndarray]] = {}
        self._closed = False

        self.path.parent.mkdir(parents=True, exist_ok=True)
        # A fresh id per file: two files of the same run opened together must not merge.
        self._stream = rr.RecordingStream(APPLICATION_ID, recording_id=uuid.uuid4())
        self._stream.save(self.path)  # before anything is logged
        self._stream.set_log_time_enabled(False)
        self._stream.send_recording_name(run)
        self._figures = {self._experiment(e): [self._part(f) for f in names] for e, names in (overviews or {}).items()}
        self._focus = {(self._experiment(e), self._individual(i)): nc for (e, i), nc in (focus or {}).items()}
        self._sent = False
        if tests is not None:  # the layout known up front: sent first, so the viewer has it on open
            for e, views in tests.items():
                for v in views:
                    self._view(e, v if isinstance(v, RecordedTest) else RecordedTest(*v))
            self._send_blueprint()
        for e in self._experiments.values():
            self._log(e, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)

    # -- logging -------------------------------------------------------------------------------

    def camera(self, experiment: str, camera: CameraModel) -> None:
        """The experiment's camera, static at ``<experiment>/camera``: its pinhole and its pose in the world."""
        e = self._experiment(experiment)
        self._cameras[e] = camera
        self._log_camera(f"{e}/camera", camera)
        for v in self._tests[e]:  # tests recorded before the camera was known
            self._log_camera(f"{e}/{v.individual}/{v.test}/camera", camera)

    def overview(self, experiment: str, summary: str, figures: Mapping[str, Path] | None = None) -> None:
        """The experiment's overview, static: ``summary`` (Markdown) and the ``figures`` (name -> a PNG
        file, e.g. the report's plots), each its own view of the overview tab."""
        e = self._experiment(experiment)
        self._log(f"{e}/overview/summary", rr.TextDocument(summary, media_type=rr.MediaType.MARKDOWN), static=True)
        declared = self._figures.setdefault(e, [])
        for name, png in (figures or {}).items():
            part = self._part(name)
            if part not in declared:
                if self._sent:
                    raise ValueError(f"{experiment}: the figure {name!r} was not declared in overviews (the layout is sent)")
                declared.append(part)
            self._log(f"{e}/overview/{part}", rr.EncodedImage(path=Path(png)), static=True)

    def test_step(
        self,
        experiment: str,
        individual: str,
        test: str,
        step: int,
        sim_time: float | None,
        image: np.ndarray | None,
        pc_map: np.ndarray,
        imagined: np.ndarray | None,
        pmc: np.ndarray,
        chosen: int,
        labels: Sequence[str],
        q_values: np.ndarray | None = None,
        goal_probability: float | None = None,
    ) -> None:
        """One step of a test: what the individual saw, imagined and chose.

        Args:
            step: the step within the test (timeline ``test_step``).
            sim_time: the simulator's time [s] (timeline ``sim_time``), None if unknown.
            image: (H, W, 3) uint8, the robot's camera frame (V1), None if not rendered; logged at
                ``<experiment>/<individual>/<test>/camera/image``, under the test's copy of the
                experiment's pinhole (see the module docstring for why), so :meth:`camera` must
                come first; the imagined map's objects are outlined over it (:func:`outline`).
            pc_map: (C, h, w) in [0, 1], the PC map the model sees (see :func:`map_image`).
            imagined: (C, h, w), the imagery connection's prediction of the next map for the chosen
                action, None for a strategy that does not imagine.
            pmc: (n_neurons,), PMC's activation.
            chosen: the chosen PMC neuron.
            labels: (n_neurons,) the neurons' names, fixed per individual.
            q_values: (n_neurons,) Q's values of the situation (the activation's part that is not the
                affordance), None if not known.
            goal_probability: the imagery's probability that the chosen action reaches the goal.
        """
        pmc = np.asarray(pmc, dtype=float)
        if pmc.ndim != 1 or len(labels) != len(pmc):
            raise ValueError(f"pmc has shape (n_neurons,) and one label per neuron, got {pmc.shape} and {len(labels)} labels")
        if not 0 <= chosen < len(pmc):
            raise ValueError(f"chosen neuron {chosen} is not one of the {len(pmc)} PMC neurons")
        if q_values is not None and np.shape(q_values) != pmc.shape:
            raise ValueError(f"q_values has shape {np.shape(q_values)}, pmc {pmc.shape}")
        pc = map_image(pc_map)
        if imagined is not None and np.shape(imagined) != np.shape(pc_map):
            raise ValueError(f"the imagined map has shape {np.shape(imagined)}, the PC map {np.shape(pc_map)}")
        if image is not None:
            image = self._check_image(self._experiment(experiment), image)
        e, ind, t = self._test(experiment, individual, test)
        self._log_neurons(e, ind, labels)

        self._at(step, sim_time)
        if image is not None:
            self._log(f"{t}/camera/image", png_image(image))
        self._log(f"{t}/pc_map", rr.Image(pc))
        if imagined is not None:
            self._log(f"{t}/imagined", rr.Image(map_image(imagined)))
            self._log_outline(f"{t}/camera/imagined", e, imagined, _IMAGINED_COLOUR, _IMAGINED_WIDTH)
        self._log(f"{t}/pmc", rr.BarChart(pmc))
        args: dict[str, Any] = {"labels": tuple(labels), "pmc": pmc, "chosen": int(chosen), "q_values": q_values}
        args["goal_probability"] = goal_probability
        shown = np.zeros_like(np.asarray(pc_map, float)) if imagined is None else np.asarray(imagined, float)
        self._choices[t] = (int(step), args, np.asarray(pc_map, float), shown)
        self._log(f"{t}/choice", rr.TextDocument(choice_text(step, **args), media_type=rr.MediaType.MARKDOWN))

    def real_next(
        self,
        experiment: str,
        individual: str,
        test: str,
        step: int,
        sim_time: float | None,
        pc_map: np.ndarray,
        reward: float | None = None,
    ) -> None:
        """The real next map, observed after the action chosen at ``step``, beside the imagined one,
        its objects outlined over the camera frame; with ``reward`` the step's choice text gains
        what happened.

        Args:
            step: the step whose action led to this map, i.e. that of the imagined map it is
                compared with (so both show at the same ``test_step``).
            sim_time: when it was observed [s], None if unknown.
            pc_map: (C, h, w) in [0, 1].
            reward: the reward the individual's goal gave the real next map.
        """
        e, ind, t = self._test(experiment, individual, test)
        image = map_image(pc_map)
        self._at(step, sim_time)
        self._log(f"{t}/real_next", rr.Image(image))
        self._log_outline(f"{t}/camera/real", e, pc_map, _REAL_COLOUR, _REAL_WIDTH)
        last = self._choices.get(t)
        if last is not None and last[0] == int(step):
            if reward is not None:
                text = choice_text(step, **last[1], reward=float(reward))
                self._log(f"{t}/choice", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN))
            bounds = next(v.bounds for v in self._tests[e] if (v.individual, v.test) == (ind, t.rsplit("/", 1)[1]))
            self._log(f"{t}/maps", rr.Image(maps_strip([last[2], last[3], np.asarray(pc_map, float)], bounds)))

    def q_weights(
        self, experiment: str, individual: str, w: np.ndarray, labels: Sequence[str], map_shape: tuple[int, int, int]
    ) -> None:
        """The individual's Q weights (n_neurons, n_inputs), whose first inputs are the PC map of
        ``map_shape`` (channels, height, width): the map's weights as a Tensor (neuron, channel, height,
        width), static at ``<experiment>/<individual>/q``, so that the view shows one neuron's weights
        as an image of the map; the weights of the inputs after the map (the Fetch's belief and colour
        units in the ``paper`` variant's input, their conjunction in ``ours``) as a table beside the
        neurons' names."""
        e, ind = self._experiment(experiment), self._individual(individual)
        w = np.asarray(w)
        if w.ndim != 2 or w.shape[0] != len(labels):
            raise ValueError(
                f"Q weights have shape (n_neurons, n_inputs), one label per neuron, got {w.shape} and {len(labels)} labels"
            )
        c, h, wd = (int(v) for v in map_shape)
        cells = c * h * wd
        if w.shape[1] < cells:
            raise ValueError(f"Q weights of {w.shape[1]} inputs cannot begin with a {c}x{h}x{wd} map ({cells} inputs)")
        self._log_neurons(e, ind, labels, w[:, cells:], first=cells)
        names = ["neuron", "channel", "height", "width"]
        self._log(f"{e}/{ind}/q", rr.Tensor(w[:, :cells].reshape(len(labels), c, h, wd), dim_names=names), static=True)

    def close(self) -> None:
        """Send the final blueprint, flush, and close the file (its footer is written). Idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            if not self._sent:
                self._send_blueprint()
            self._stream.flush()
        finally:
            self._stream.disconnect()  # finalises the file sink: its footer is written

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        self.close()

    # -- helpers -------------------------------------------------------------------------------

    def _send_blueprint(self) -> None:
        self._stream.send_blueprint(
            blueprint(list(self._experiments.values()), self._tests, self._figures, self._focus),
            make_active=True,
            make_default=True,
        )
        self._sent = True

    def _view(self, experiment: str, view: RecordedTest) -> RecordedTest:
        """Register a test's view (names as given, made parts); the same test twice keeps the first."""
        e = self._experiment(experiment)
        part = RecordedTest(self._individual(view.individual), self._test_part(view.test), view.group, view.title, view.bounds)
        known = next((v for v in self._tests[e] if (v.individual, v.test) == (part.individual, part.test)), None)
        if known is not None:
            return known
        if self._sent:
            raise ValueError(
                f"{experiment}: the test {view.individual}/{view.test} was not given to the recording (its layout is sent)"
            )
        self._tests[e].append(part)
        if e in self._cameras:
            self._log_camera(f"{e}/{part.individual}/{part.test}/camera", self._cameras[e])
        return part

    def _test_part(self, test: str) -> str:
        name = self._part(test)
        if name in _RESERVED_TESTS:
            raise ValueError(f"a test cannot be named {test!r} (the layout uses <experiment>/<individual>/{name})")
        return name

    def _log_outline(self, path: str, e: str, pc_map: np.ndarray, colour: tuple[int, int, int], width: float) -> None:
        """The objects of a map outlined over the experiment's camera frame (nothing without a camera),
        ``width`` pixels wide for the toy (the last channel), half that for the tool."""
        camera = self._cameras.get(e)
        if camera is None:
            return
        planes = np.asarray(pc_map, float)
        strips = [outline(p, camera.width, camera.height) for p in planes]
        radii = np.concatenate([np.full(len(s), width / 2 if k == len(planes) - 1 else width / 4) for k, s in enumerate(strips)])
        segments: np.ndarray = np.concatenate(strips) if strips else np.zeros((0, 2, 2))
        self._log(path, rr.LineStrips2D(segments, colors=colour, radii=radii, draw_order=10.0))

    def _part(self, name: str) -> str:
        part = entity_part(name)
        if self._names.setdefault(part, name) != name:
            raise ValueError(f"{name!r} and {self._names[part]!r} both become the entity path part {part!r}")
        return part

    def _experiment(self, name: str) -> str:
        if self._closed:
            raise ValueError(f"the recording {self.path} is closed")
        if name not in self._experiments:
            raise ValueError(f"experiment {name!r} is not one of this recording's: {', '.join(self._experiments)}")
        return self._experiments[name]

    def _individual(self, name: str) -> str:
        part = self._part(name)
        if part in _RESERVED_INDIVIDUALS:
            raise ValueError(f"an individual cannot be named {name!r} (the layout uses <experiment>/{part})")
        return part

    def _test(self, experiment: str, individual: str, test: str) -> tuple[str, str, str]:
        """The parts of experiment and individual, and the test's entity path; a new test gets its camera."""
        e = self._experiment(experiment)
        v = self._view(experiment, RecordedTest(individual, test))
        return e, v.individual, f"{e}/{v.individual}/{v.test}"

    def _check_image(self, e: str, image: np.ndarray) -> np.ndarray:
        image = np.asarray(image)
        if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
            raise ValueError(f"a camera image is (H, W, 3) uint8, got {image.shape} {image.dtype}")
        if e not in self._cameras:
            raise ValueError(f"Recording.camera({e!r}, ...) must come before the experiment's first camera image")
        camera = self._cameras[e]
        if image.shape[:2] != (camera.height, camera.width):
            raise ValueError(f"the camera image is {image.shape[1]}x{image.shape[0]}, the camera {camera.width}x{camera.height}")
        return image

    def _log_camera(self, path: str, camera: CameraModel) -> None:
        self._log(path, *camera_archetypes(camera), static=True)

    def _log_neurons(self, e: str, ind: str, labels: Sequence[str], units: np.ndarray | None = None, first: int = 0) -> None:
        """The neurons' names (once), and with ``units`` (n_neurons, k) their Q weights on the inputs
        ``first``, ``first`` + 1, ... after the map as more columns (the document logged again: a
        static log replaces the last)."""
        names = tuple(str(label) for label in labels)
        if (e, ind) in self._neurons:
            if self._neurons[e, ind] != names:
                raise ValueError(f"{e}/{ind}: the PMC neurons were {list(self._neurons[e, ind])}, now {list(names)}")
            if units is None or not units.size:
                return
        self._neurons[e, ind] = names
        units = np.zeros((len(names), 0)) if units is None else units
        head = ["neuron", "name", *(f"Q input {first + j}" for j in range(units.shape[1]))]
        rows = [[str(i), n, *(f"{v:.3f}" for v in units[i])] for i, n in enumerate(names)]
        lines = ["| " + " | ".join(head) + " |", "| ---: | --- |" + " ---: |" * units.shape[1]]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        self._log(f"{e}/{ind}/neurons", rr.TextDocument("\n".join(lines), media_type=rr.MediaType.MARKDOWN), static=True)

    def _log(self, path: str, *archetypes: rr.AsComponents, static: bool = False) -> None:
        # strict: a value Rerun cannot log raises here instead of becoming a warning and a gap in the file.
        self._stream.log(path, *archetypes, static=static, strict=True)

    def _at(self, step: int, sim_time: float | None) -> None:
        self._stream.reset_time()
        self._stream.set_time(TIMELINE_STEP, sequence=int(step))
        if sim_time is not None:
            self._stream.set_time(TIMELINE_SIM, duration=float(sim_time))
