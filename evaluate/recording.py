"""One Rerun recording (``.rrd``) per evaluate run: what each recorded individual saw, imagined and chose.

A :class:`Recording` owns an explicit :class:`rerun.RecordingStream` saved to a file (never the
global stream, so nothing else in the process can log into it, and no viewer is spawned). It is a
thin layer: one method per thing logged, each validating its arguments and logging with an
explicit time. The entity paths read as a hierarchy (the parts sanitised by :func:`entity_part`)::

    <experiment>                          ViewCoordinates: right-handed, z up (MuJoCo's world), static
    <experiment>/camera                   Transform3D + Pinhole: the experiment's camera, static
    <experiment>/success/<series...>      Scalars [rate, lo, hi] on timeline 'age' (+ SeriesLines, static)
    <experiment>/curves/<series...>       Scalars [rate, lo, hi] on timeline 'cycles': the learning curves
    <experiment>/<individual>/q           Tensor (neuron, channel, height, width): Q's weights on the map, static
    <experiment>/<individual>/neurons     TextDocument: the PMC neurons' names (and Q's weights on the units), static
    <experiment>/<individual>/<test>/
        camera                            Transform3D + Pinhole: the experiment's camera again, static
        camera/image                      Image (H, W, 3): the robot's camera frame, what V1 holds
        pc_map                            Image: the PC map the model sees (tool green, toy red; grey)
        imagined                          Image: the imagery connection's prediction of the next map
        real_next                         Image: the map observed after the action
        pmc                               BarChart (n_neurons,): PMC's activation
        action                            TextLog: the chosen neuron and its name

Per-test data is on two timelines: ``test_step`` (sequence, the step within the test) and
``sim_time`` (duration [s], the simulator's clock when known). The success series are on their own
sequence timeline ``age`` (an age in months or a number of training cycles), the learning curves on
``cycles`` (the training cycles of a checkpoint; the converged points, a series of their own, at
the median cycles the runs took), so select that timeline in the viewer's time panel to see them.
``log_time`` is switched off: the wall clock of the logging says nothing about the experiment and
would only be one more timeline to pick from.

**Why the camera image lives under a per-test copy of the pinhole.** ``test_step`` starts again at
0 in every test, so one shared ``<experiment>/camera/image`` would hold the frames of every test at
the same step and the viewer would show whichever was logged last. Each test therefore gets its own
``<experiment>/<individual>/<test>/camera``, the experiment's pinhole and pose repeated (a few
static numbers), and its frames go under it: they are in 3D under a pinhole, and findable, like
everything else of the test, under ``<experiment>/<individual>/<test>/**``, stored once.

**The blueprint** is sent once, made active and default: at the start when the tests to be
recorded are given (``tests``; the evaluate stage writes its recording after the run, so it knows
them), else by :meth:`Recording.close`. In each experiment's tab, one tab per individual and test:
the camera in 3D with V1's image under the pinhole, the same image in 2D, the PC map, the imagined
and the real next map side by side, PMC's bar chart, the Q tensor (opened on the neuron and channel
``focus`` gives, (0, 0) by default; the evaluate stage gives :func:`q_focus`, the largest weights,
not a neuron the individual never trained) and the neurons' names, the actions; then the success
rates and the learning curves. (Sent twice, Rerun's web viewer 0.46 kept the first one it read.)

Rerun is switched off by ``RERUN=off`` in the environment: then nothing is written.
"""

from __future__ import annotations

import re
import uuid
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from mindseye.perception.camera import CameraModel
from mindseye.perception.pc_map import TOOL, TOY

__all__ = [
    "APPLICATION_ID",
    "TIMELINE_AGE",
    "TIMELINE_CYCLES",
    "TIMELINE_SIM",
    "TIMELINE_STEP",
    "Recording",
    "blueprint",
    "camera_archetypes",
    "entity_part",
    "map_image",
    "q_focus",
]

APPLICATION_ID = "mindseye"
TIMELINE_CYCLES = "cycles"  # sequence: the training cycles of a learning curve's point
TIMELINE_STEP = "test_step"  # sequence: the step within a test
TIMELINE_SIM = "sim_time"  # duration [s]: the simulator's clock
TIMELINE_AGE = "age"  # sequence: the x of the success series (age in months, or training cycles)

# Characters an entity path part may hold unescaped; anything else becomes "_" so that paths stay
# readable and need no escaping in blueprint queries or on the `rerun` command line.
_UNSAFE = re.compile(r"[^A-Za-z0-9_.-]")
# Names the layout uses itself, one level below an experiment and below an individual.
_RESERVED_INDIVIDUALS = frozenset({"camera", "success", "curves"})
_RESERVED_TESTS = frozenset({"q", "neurons"})
_TOL = 1e-9  # rounding allowed in a success interval's order
# Success series colours (Tableau 10), one per series in the order they appear in an experiment.
_PALETTE = np.array(
    [
        (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
        (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207),
    ],
    dtype=np.uint8,
)  # fmt: skip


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


def blueprint(
    experiments: Sequence[str],
    tests: dict[str, list[tuple[str, str]]] | None = None,
    curves: Sequence[str] = (),
    focus: Mapping[tuple[str, str], tuple[int, int]] | None = None,
) -> rrb.Blueprint:
    """The viewer's layout: a tab per experiment, in it a tab per (individual, test), the success
    rates and (for the experiments in ``curves``) the learning curves.

    Args:
        experiments: the experiments' entity path parts.
        tests: per experiment, the (individual, test) entity path parts recorded, in order.
        curves: the experiments with learning curves.
        focus: (experiment, individual) parts -> the (neuron, channel) the Q tensor's view opens on
            (default (0, 0)).
    """
    tabs, focus = [], focus or {}
    for e in experiments:
        views = [_test_layout(e, ind, test, focus.get((e, ind), (0, 0))) for ind, test in (tests or {}).get(e, [])]
        if not views:  # no test recorded: the experiment's camera alone
            views = [rrb.Spatial3DView(origin=e, contents="$origin/camera/**", name="camera")]
        views.append(
            rrb.TimeSeriesView(
                origin=f"{e}/success", name="success rate (timeline 'age')", axis_y=rrb.ScalarAxis(range=(0.0, 1.0))
            )
        )
        if e in curves:
            views.append(
                rrb.TimeSeriesView(
                    origin=f"{e}/curves", name="learning curves (timeline 'cycles')", axis_y=rrb.ScalarAxis(range=(0.0, 1.0))
                )
            )
        tabs.append(rrb.Tabs(*views, name=e))
    return rrb.Blueprint(rrb.Tabs(*tabs), rrb.TimePanel(timeline=TIMELINE_STEP))


def _test_layout(e: str, ind: str, test: str, focus: tuple[int, int]) -> rrb.Container:
    t = f"{e}/{ind}/{test}"
    return rrb.Horizontal(
        # Origin at the experiment, so that the world's z-up holds; only this test's camera.
        rrb.Spatial3DView(origin=e, contents=f"$origin/{ind}/{test}/camera/**", name="camera (V1 under the pinhole)"),
        rrb.Vertical(
            rrb.Spatial2DView(origin=f"{t}/camera", name="V1 (the camera image)"),
            rrb.Spatial2DView(origin=f"{t}/pc_map", name="PC map"),
            rrb.Horizontal(
                rrb.Spatial2DView(origin=f"{t}/imagined", name="imagined next map"),
                rrb.Spatial2DView(origin=f"{t}/real_next", name="real next map"),
            ),
        ),
        rrb.Vertical(
            rrb.BarChartView(origin=f"{t}/pmc", name="PMC"),
            rrb.Tabs(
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
            ),
            rrb.TextLogView(origin=f"{t}/action", name="actions"),
        ),
        column_shares=[2, 2, 1],
        name=f"{ind}/{test}",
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
    experiment before the first camera image of its tests. Use it as a context manager, or call
    :meth:`close`: the file's footer is written then.

    Args:
        path: the .rrd file to write (its folder is created).
        run: the run's name, the recording's name in the viewer.
        experiments: the experiments this run records; any other is refused.
        tests: per experiment, the (individual, test) names to be recorded: the blueprint is then sent
            at once (else by :meth:`close`).
        curves: the experiments with learning curves.
        focus: (experiment, individual) names -> the (neuron, channel) their Q tensor's view opens
            on (:func:`q_focus`; default (0, 0)).
    """

    def __init__(
        self,
        path: Path,
        run: str,
        experiments: Sequence[str],
        tests: dict[str, Sequence[tuple[str, str]]] | None = None,
        curves: Sequence[str] = (),
        focus: Mapping[tuple[str, str], tuple[int, int]] | None = None,
    ) -> None:
        self.path = Path(path)
        self._names: dict[str, str] = {}  # entity path part -> the name it came from
        self._experiments = {name: self._part(name) for name in experiments}
        if not self._experiments:
            raise ValueError("a recording needs at least one experiment")
        self._cameras: dict[str, CameraModel] = {}  # experiment part -> its camera
        self._tests: dict[str, list[tuple[str, str]]] = {e: [] for e in self._experiments.values()}
        self._neurons: dict[tuple[str, str], tuple[str, ...]] = {}  # (experiment, individual) parts -> names
        self._series: dict[str, int] = {}  # success entity path -> its number in its experiment
        self._closed = False

        self.path.parent.mkdir(parents=True, exist_ok=True)
        # A fresh id per file: two files of the same run opened together must not merge.
        self._stream = rr.RecordingStream(APPLICATION_ID, recording_id=uuid.uuid4())
        self._stream.save(self.path)  # before anything is logged
        self._stream.set_log_time_enabled(False)
        self._stream.send_recording_name(run)
        self._curves = [self._experiment(e) for e in curves]
        self._focus = {(self._experiment(e), self._individual(i)): nc for (e, i), nc in (focus or {}).items()}
        self._sent = False
        if tests is not None:  # the layout known up front: sent first, so the viewer has it on open
            parts = {self._experiment(e): [(self._individual(i), self._part(t)) for i, t in pairs] for e, pairs in tests.items()}
            self._send_blueprint(parts)
        for e in self._experiments.values():
            self._log(e, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)

    # -- logging -------------------------------------------------------------------------------

    def camera(self, experiment: str, camera: CameraModel) -> None:
        """The experiment's camera, static at ``<experiment>/camera``: its pinhole and its pose in the world."""
        e = self._experiment(experiment)
        self._cameras[e] = camera
        self._log_camera(f"{e}/camera", camera)
        for ind, test in self._tests[e]:  # tests recorded before the camera was known
            self._log_camera(f"{e}/{ind}/{test}/camera", camera)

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
    ) -> None:
        """One step of a test: what the individual saw, imagined and chose.

        Args:
            step: the step within the test (timeline ``test_step``).
            sim_time: the simulator's time [s] (timeline ``sim_time``), None if unknown.
            image: (H, W, 3) uint8, the robot's camera frame (V1), None if not rendered; logged at
                ``<experiment>/<individual>/<test>/camera/image``, under the test's copy of the
                experiment's pinhole (see the module docstring for why), so :meth:`camera` must come first.
            pc_map: (C, h, w) in [0, 1], the PC map the model sees (see :func:`map_image`).
            imagined: (C, h, w), the imagery connection's prediction of the next map for the chosen
                action, None for a strategy that does not imagine.
            pmc: (n_neurons,), PMC's activation.
            chosen: the chosen PMC neuron.
            labels: (n_neurons,) the neurons' names, fixed per individual.
        """
        pmc = np.asarray(pmc, dtype=float)
        if pmc.ndim != 1 or len(labels) != len(pmc):
            raise ValueError(f"pmc has shape (n_neurons,) and one label per neuron, got {pmc.shape} and {len(labels)} labels")
        if not 0 <= chosen < len(pmc):
            raise ValueError(f"chosen neuron {chosen} is not one of the {len(pmc)} PMC neurons")
        pc = map_image(pc_map)
        if imagined is not None and np.shape(imagined) != np.shape(pc_map):
            raise ValueError(f"the imagined map has shape {np.shape(imagined)}, the PC map {np.shape(pc_map)}")
        if image is not None:
            image = self._check_image(self._experiment(experiment), image)
        e, ind, t = self._test(experiment, individual, test)
        self._log_neurons(e, ind, labels)

        self._at(step, sim_time)
        if image is not None:
            self._log(f"{t}/camera/image", rr.Image(image))
        self._log(f"{t}/pc_map", rr.Image(pc))
        if imagined is not None:
            self._log(f"{t}/imagined", rr.Image(map_image(imagined)))
        self._log(f"{t}/pmc", rr.BarChart(pmc))
        self._log(f"{t}/action", rr.TextLog(f"step {step}: {labels[chosen]} (neuron {chosen}, activation {pmc[chosen]:.3g})"))

    def real_next(
        self, experiment: str, individual: str, test: str, step: int, sim_time: float | None, pc_map: np.ndarray
    ) -> None:
        """The real next map, observed after the action chosen at ``step``, beside the imagined one.

        Args:
            step: the step whose action led to this map, i.e. that of the imagined map it is
                compared with (so both show at the same ``test_step``).
            sim_time: when it was observed [s], None if unknown.
            pc_map: (C, h, w) in [0, 1].
        """
        _, _, t = self._test(experiment, individual, test)
        image = map_image(pc_map)
        self._at(step, sim_time)
        self._log(f"{t}/real_next", rr.Image(image))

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

    def curve(self, experiment: str, series: str, cycles: int, rate: float, lo: float, hi: float) -> None:
        """A point of a learning curve: [rate, lo, hi] at ``cycles`` (timeline ``cycles``), logged at
        ``<experiment>/curves/<series>``; the arguments as :meth:`success` takes them."""
        self._series_point(experiment, "curves", TIMELINE_CYCLES, series, cycles, rate, lo, hi)

    def success(self, experiment: str, series: str, x: int, rate: float, lo: float, hi: float) -> None:
        """A point of a success-rate series with its interval: [rate, lo, hi] at ``age`` = x.

        Args:
            series: "/"-separated, e.g. ``"h1/planning/tool_far_from_toy"``; logged at
                ``<experiment>/success/h1/planning/tool_far_from_toy``.
            x: the age in months, or the number of training cycles (timeline ``age``).
            rate, lo, hi: the success rate and its interval, 0 <= lo <= rate <= hi <= 1 up to rounding
                (a Wilson bound computes 0 as 7e-18), or all three nan (no trials: a gap in the plot).
        """
        self._series_point(experiment, "success", TIMELINE_AGE, series, x, rate, lo, hi)

    def _series_point(
        self, experiment: str, kind: str, timeline: str, series: str, x: int, rate: float, lo: float, hi: float
    ) -> None:
        e = self._experiment(experiment)
        values = np.array([rate, lo, hi], dtype=float)
        ordered = -_TOL <= lo <= rate + _TOL and rate - _TOL <= hi <= 1.0 + _TOL  # False if any is nan
        if not (ordered or np.isnan(values).all()):
            raise ValueError(f"{kind} {series!r} at {x}: need 0 <= lo <= rate <= hi <= 1, got {lo}, {rate}, {hi}")
        path = "/".join([e, kind, *(self._part(p) for p in series.split("/"))])
        if path not in self._series:
            self._series[path] = sum(p.startswith(f"{e}/{kind}/") for p in self._series)
            colour = _PALETTE[self._series[path] % len(_PALETTE)]
            faint = np.append(colour, 96).astype(np.uint8)
            self._log(
                path,
                rr.SeriesLines(
                    names=[series, f"{series} lo", f"{series} hi"], colors=[colour, faint, faint], widths=[2.0, 1.0, 1.0]
                ),
                static=True,
            )
        self._stream.reset_time()
        self._stream.set_time(timeline, sequence=int(x))
        self._log(path, rr.Scalars(values))

    def close(self) -> None:
        """Send the final blueprint, flush, and close the file (its footer is written). Idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            if not self._sent:
                self._send_blueprint(self._tests)
            self._stream.flush()
        finally:
            self._stream.disconnect()  # finalises the file sink: its footer is written

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        self.close()

    # -- helpers -------------------------------------------------------------------------------

    def _send_blueprint(self, tests: dict[str, list[tuple[str, str]]]) -> None:
        self._stream.send_blueprint(
            blueprint(list(self._experiments.values()), tests, self._curves, self._focus), make_active=True, make_default=True
        )
        self._sent = True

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
        e, ind, name = self._experiment(experiment), self._individual(individual), self._part(test)
        if name in _RESERVED_TESTS:
            raise ValueError(f"a test cannot be named {test!r} (the layout uses <experiment>/<individual>/{name})")
        if (ind, name) not in self._tests[e]:
            self._tests[e].append((ind, name))
            if e in self._cameras:
                self._log_camera(f"{e}/{ind}/{name}/camera", self._cameras[e])
        return e, ind, f"{e}/{ind}/{name}"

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
