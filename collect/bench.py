"""``mindseye bench``: our code next to the bare baseline it wraps, measured side by side.

These machines are shared and noisy, so every figure is a ratio of two measurements taken
alternately in the same run (A, B, A, B, ...), and the reported ratio is the median over repeats.
Rates are per second of *CPU time* of the whole process (all its threads, ``time.process_time``), so
moving work onto another thread or core is no gain: collection already keeps every core busy.

* physics: :meth:`ICubToolScene.step` driven at the control rate (targets set every substep block,
  NaN check included) versus a bare ``mujoco.mj_step`` loop on the same compiled model;
* render: :meth:`ICubToolScene.render` versus a bare ``mujoco.Renderer`` on the same model, camera
  and visualisation option (both skip the geoms the camera never sees);
* babbling and experience rollouts: :func:`rollout` as collect runs it (DMP, physics, renders,
  logging every joint state, pose and image, event detection) versus a bare loop of the same physics
  steps and renders, with first and last frame (babbling) and at the experience image rate;
* Fetch actions: :func:`execute_action` with our QP of the arm's joints versus the same actions
  solved iteration by iteration by ``mink.solve_ik`` (the ``fetch_action`` row);
* bytes per image: the shard bytes of an experience rollout's frames over their raw RGB bytes;
* worker memory: the peak resident memory of a worker process collecting one infant, at 1x and 4x
  the babbling budget.
"""

from __future__ import annotations

import contextlib
import os
import statistics
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import mujoco
import numpy as np

from mindseye.collect.sim.base import make_renderer
from mindseye.collect.sim.icub_tool import POSTURES, ICubToolScene
from mindseye.config.collect import control_substeps
from mindseye.config.pipeline import BenchConfig, PipelineConfig
from mindseye.dataset.writer import ShardWriter
from mindseye.runtime.native import SWITCH

if TYPE_CHECKING:  # the Fetch's modules load only when its rows run
    from mindseye.collect.sim.fetch_sort import FetchScene
    from mindseye.config.collect import ActionConfig

__all__ = [
    "CEILING_VARIANTS",
    "ENCODINGS",
    "BenchReport",
    "BenchRow",
    "bench_ceiling",
    "bench_encoding",
    "format_ceiling",
    "format_encoding",
    "format_rows",
    "run_bench",
]


@dataclass(frozen=True)
class BenchRow:
    name: str
    unit: str
    ours: float  # rate of our code path (median)
    bare: float  # rate of the bare baseline (median)

    @property
    def ratio(self) -> float:
        return self.ours / self.bare


def _rate(fn: Callable[[], int]) -> float:
    """Work done per second of the process's CPU time (every thread)."""
    t = time.process_time()
    n = fn()
    return n / (time.process_time() - t)


def _side_by_side(name: str, unit: str, ours: Callable[[], int], bare: Callable[[], int], repeats: int) -> BenchRow:
    ours(), bare()  # warm-up: caches, lazy renderer contexts
    a, b = [], []
    for _ in range(repeats):
        a.append(_rate(ours))
        b.append(_rate(bare))
    return BenchRow(name, unit, statistics.median(a), statistics.median(b))


def bench_icub(cfg: PipelineConfig, b: BenchConfig) -> list[BenchRow]:
    scene = ICubToolScene(cfg.collect.icub_tool)
    posture = next(iter(POSTURES))
    substeps = control_substeps(cfg.collect.exploration.control_dt, scene.model.opt.timestep)
    q0 = np.asarray(POSTURES[posture])
    blocks = max(1, b.physics_steps // substeps)
    rng = np.random.default_rng(0)
    targets = q0 + rng.uniform(-0.1, 0.1, (blocks, q0.size))

    def ours_physics() -> int:
        scene.reset(posture)
        for k in range(blocks):
            scene.set_arm_target(targets[k])
            scene.step(substeps)
        return blocks * substeps

    bare_data = mujoco.MjData(scene.model)

    def bare_physics() -> int:
        mujoco.mj_resetData(scene.model, bare_data)
        bare_data.qpos[scene.arm_qpos_adr] = q0
        for k in range(blocks):
            bare_data.ctrl[:] = targets[k]
            mujoco.mj_step(scene.model, bare_data, nstep=substeps)
        return blocks * substeps

    renderer = make_renderer(scene.model, cfg.collect.icub_tool.image_height, cfg.collect.icub_tool.image_width)
    cam = scene.model.camera("right_eye").id

    def ours_render() -> int:
        for _ in range(b.renders):
            scene.render()
        return b.renders

    option = scene.render_option

    def bare_render() -> int:
        for _ in range(b.renders):
            renderer.update_scene(scene.data, camera=cam, scene_option=option)
            renderer.render()
        return b.renders

    scene.reset(posture)
    rows = [
        _side_by_side("icub_tool physics", "steps/s", ours_physics, bare_physics, b.repeats),
        _side_by_side(
            "icub_tool render 320x240" if cfg.collect.icub_tool.image_width == 320 else "icub_tool render",
            "frames/s",
            ours_render,
            bare_render,
            b.repeats,
        ),
    ]
    renderer.close()

    scene.close()
    return rows


def _bench_settle(
    scene: ICubToolScene, posture: str, trajectories: list, substeps: int, settle_steps: int, events, repeats: int
) -> BenchRow:
    """The settle phase as :meth:`ICubToolScene.play` runs it after each movement (the arm held, the
    toy's pose read and the at-rest test applied every control step, until the toy rests or the
    settle time is spent) next to ``mj_step`` for the same control steps from the same states."""
    starts = []
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    for traj in trajectories:  # the state at each movement's end
        scene.reset(posture)
        for k in range(1, len(traj.position)):
            scene.set_arm_target(traj.position[k])
            scene.step(substeps)
        state = np.zeros(mujoco.mj_stateSize(scene.model, spec))
        mujoco.mj_getState(scene.model, scene.data, state, spec)
        starts.append((state, scene.arm_qpos()))
    data = mujoco.MjData(scene.model)

    def hold(state: np.ndarray) -> int:
        mujoco.mj_setState(scene.model, scene.data, state, spec)
        mujoco.mj_forward(scene.model, scene.data)
        n = 0
        for n, _ in scene.play(scene.arm_qpos()[None], substeps, settle_steps, events):  # noqa: B007 (the last count)
            pass
        return n

    counts = [hold(state) for state, _ in starts]

    def ours() -> int:
        return sum(hold(state) for state, _ in starts)

    def bare() -> int:
        for (state, q), n in zip(starts, counts):
            mujoco.mj_setState(scene.model, data, state, spec)
            data.ctrl[:] = q
            mujoco.mj_step(scene.model, data, nstep=substeps * n)
        return sum(counts)

    return _side_by_side(f"settle ({statistics.median(counts):g} control steps)", "steps/s", ours, bare, repeats)


class _Rollouts:
    """Babbling rollouts from one posture as collect runs them (:func:`rollout`: DMP, physics,
    renders, logging, judgement) and a bare loop of the same physics steps and renders, at a phase's
    image rate; the writer is open until :meth:`close`."""

    def __init__(self, cfg: PipelineConfig, b: BenchConfig, tmp: Path) -> None:
        from mindseye.collect.control.dmp import integrate
        from mindseye.collect.exploration.icub_tool import Infant, RolloutContext, babbling_theta, rollout
        from mindseye.dataset.writer import RotatingShardWriter

        c = cfg.collect
        self.c, self.rollout = c, rollout
        self.scene = scene = ICubToolScene(c.icub_tool)
        rng = np.random.default_rng(0)
        self.posture = posture = "tool_behind_toy"
        scene.reset(posture)
        self.y0 = scene.arm_qpos()
        self.thetas = [babbling_theta(self.y0, scene.arm_range, c.exploration, c.dmp, rng) for _ in range(b.rollouts)]
        self.substeps = control_substeps(c.exploration.control_dt, scene.model.opt.timestep)
        self.renderer = make_renderer(scene.model, c.icub_tool.image_height, c.icub_tool.image_width)
        self.data = mujoco.MjData(scene.model)
        self.trajectories = [integrate(t, self.y0, c.exploration.control_dt, c.dmp, scene.arm_range) for t in self.thetas]
        self.writer = RotatingShardWriter(
            tmp, "icub_tool", 0, c.image_format, 10**6, 0, 10**6, camera=scene.camera_model(), library=c.mcap_library
        )
        infant = Infant(0, ("pull", "touch"), np.random.SeedSequence(0))
        self.ctx = RolloutContext(scene, c.dmp, c.exploration, c.events, c.pc_map, self.writer.begin_episode, infant)
        # Each rollout's control steps, its settle phase included (the toy comes to rest at a
        # different step after each movement): the bare loops run exactly as many.
        self.steps = []
        for theta in self.thetas:
            scene.reset(posture)
            rollout(self.ctx, theta, 0.0, None, {"phase": "babbling", "posture": posture})
            self.steps.append(round(scene.time / (self.substeps * scene.model.opt.timestep)) + 1)

    def rates(self) -> tuple[tuple[str, float], ...]:
        ex = self.c.exploration
        return (("babbling", ex.search_image_rate), ("experience", ex.experience_image_rate))

    def takes(self, rate: float) -> list[np.ndarray]:
        from mindseye.collect.exploration.icub_tool import frame_schedule

        return [frame_schedule(np.arange(n) * self.c.exploration.control_dt, rate) for n in self.steps]

    def ours(self, phase: str, rate: float) -> Callable[[], int]:
        def run() -> int:
            for theta in self.thetas:
                self.scene.reset(self.posture)
                self.rollout(self.ctx, theta, rate, None, {"phase": phase, "posture": self.posture})
            return len(self.thetas)

        return run

    def bare(self, rate: float) -> Callable[[], int]:
        scene, data, renderer = self.scene, self.data, self.renderer
        cam, option, takes = scene.model.camera("right_eye").id, scene.render_option, self.takes(rate)

        def run() -> int:
            for traj, take in zip(self.trajectories, takes):
                mujoco.mj_resetData(scene.model, data)
                data.qpos[scene.arm_qpos_adr] = self.y0
                data.ctrl[:] = self.y0
                mujoco.mj_forward(scene.model, data)
                last = len(take) - 1
                for k in range(last + 1):
                    if take[k]:
                        renderer.update_scene(data, camera=cam, scene_option=option)
                        renderer.render()
                    if k < last:
                        data.ctrl[:] = traj.position[min(k + 1, len(traj.position) - 1)]  # then held
                        mujoco.mj_step(scene.model, data, nstep=self.substeps)
            return len(self.trajectories)

        return run

    def name(self, phase: str, rate: float) -> str:
        median_frames = statistics.median(int(t.sum()) for t in self.takes(rate))
        return f"{phase} rollouts ({median_frames:g} frames, settle included)"

    def close(self) -> None:
        self.writer.close()
        self.renderer.close()


def bench_rollouts(cfg: PipelineConfig, b: BenchConfig) -> tuple[list[BenchRow], dict[str, float]]:
    """Babbling and experience rollouts as collect runs them (DMP, physics, renders, logging, event
    detection) versus a bare loop of the same physics steps and renders; and the bytes per image.

    Returns the two rows and ``{image_format: shard bytes per image / raw RGB bytes}`` for the frames
    of one experience rollout.
    """
    from mindseye.collect.exploration.icub_tool import frame_schedule

    c = cfg.collect
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        r = _Rollouts(cfg, b, Path(tmp))
        for phase, rate in r.rates():
            rows.append(_side_by_side(r.name(phase, rate), "rollouts/s", r.ours(phase, rate), r.bare(rate), b.repeats))
        settle = c.exploration.settle_steps
        rows.append(_bench_settle(r.scene, r.posture, r.trajectories, r.substeps, settle, c.events, b.repeats))
        r.close()
    scene, traj, substeps = r.scene, r.trajectories[0], r.substeps
    # Bytes per image: one experience rollout's frames, written in each format.
    frames: list[np.ndarray] = []
    scene.reset(r.posture)
    take = frame_schedule(traj.time, c.exploration.experience_image_rate)
    for k in range(len(traj.position)):
        if take[k]:
            frames.append(scene.render())
        if k < len(traj.position) - 1:
            scene.set_arm_target(traj.position[k + 1])
            scene.step(substeps)
    scene.close()
    return rows, {fmt: _bytes_per_image(frames, fmt, c.mcap_library) for fmt in ("raw", "png")}


# --- bench --ceiling: what our rollout costs beyond the bare loop, part by part ------------------
CEILING_VARIANTS: tuple[tuple[str, frozenset[str]], ...] = (
    ("everything, as collect runs it", frozenset()),
    ("the felt distance and the DMP in numpy (MINDSEYE_NATIVE=0)", frozenset({"numpy"})),
    ("the images not written", frozenset({"images"})),
    ("no judgement (each rollout's first judgement reused)", frozenset({"judgement"})),
    ("no judgement and no message written", frozenset({"judgement", "messages"})),
    ("that, and no per-step trace or tool-toy distance", frozenset({"judgement", "messages", "trace"})),
)


@contextlib.contextmanager
def _switched_off(parts: frozenset[str], scene: ICubToolScene, memo: dict[Any, Any]) -> Iterator[None]:
    """Our rollout with ``parts`` switched off, for as long as the context lasts: "numpy" (the
    compiled felt distance and DMP off: their numpy references), "images" (not written),
    "judgement" (each rollout's first judgement reused: ``memo`` maps a record, by its frame count
    and its tool track, to it), "messages" (no per-step, evidence or outcome message), "trace" (no
    per-step state copy or tool-toy distance)."""
    import mindseye.collect.exploration.icub_tool as exploration
    from mindseye.dataset.writer import EpisodeRecorder

    saved: list[tuple[Any, str, Any]] = []
    native = os.environ.get(SWITCH)

    def patch(owner: Any, name: str, value: Any) -> None:
        saved.append((owner, name, getattr(owner, name)))
        setattr(owner, name, value)

    def judgement_reused() -> Callable[..., Any]:
        judge = exploration.judge_icub

        def reused(rec: Any, *args: Any) -> Any:
            key = (len(rec.frames), rec.tool_position.tobytes())  # this rollout, in this phase
            if key not in memo:
                memo[key] = judge(rec, *args)
            return memo[key]

        return reused

    try:  # every part patched so far is switched back on, whatever happens
        if "numpy" in parts:
            os.environ[SWITCH] = "0"  # read at each call by the felt distance and the DMP
        if "images" in parts:
            patch(EpisodeRecorder, "image", lambda self, t, rgb: None)
        if "judgement" in parts:
            patch(exploration, "judge_icub", judgement_reused())
        if "messages" in parts:
            patch(EpisodeRecorder, "steps", lambda self, *args, **kwargs: None)
            patch(EpisodeRecorder, "record", lambda self, *args, **kwargs: None)
        if "trace" in parts:
            patch(scene, "trace", lambda out, k, target: None)
            patch(scene, "tool_toy_distance", lambda distmax=0.2: 0.0)
        yield
    finally:
        if native is None:
            os.environ.pop(SWITCH, None)
        else:
            os.environ[SWITCH] = native
        for owner, name, value in reversed(saved):
            if owner is scene:
                delattr(owner, name)  # back to the class's method
            else:
                setattr(owner, name, value)


def bench_ceiling(cfg: PipelineConfig, b: BenchConfig) -> list[tuple[str, list[BenchRow]]]:
    """The babbling and experience rows of :func:`bench_rollouts` with parts of our rollout switched
    off (:data:`CEILING_VARIANTS`), each variant next to the bare loop in the same run: what a 0.90
    ratio would take, and what each part of the logged, judged rollout costs."""
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        r = _Rollouts(cfg, b, Path(tmp))
        try:
            memo: dict[Any, Any] = {}
            for label, parts in CEILING_VARIANTS:
                rows = []
                for phase, rate in r.rates():
                    run = r.ours(phase, rate)

                    def ours(run: Callable[[], int] = run, parts: frozenset[str] = parts) -> int:
                        with _switched_off(parts, r.scene, memo):
                            return run()

                    rows.append(_side_by_side(r.name(phase, rate), "rollouts/s", ours, r.bare(rate), b.repeats))
                out.append((label, rows))
        finally:
            r.close()
            r.scene.close()
    return out


# --- bench --encoding: the chunks' compression, measured on logged rollouts ----------------------
ENCODINGS: tuple[tuple[str, int], ...] = (("zstd", 1), ("zstd", 2), ("zstd", 0), ("zstd", 6), ("lz4", 0), ("none", 0))


def bench_encoding(cfg: PipelineConfig, b: BenchConfig) -> dict[str, Any]:
    """Every chunk encoding of :data:`ENCODINGS` on the messages of ``rollouts`` experience rollouts
    as collect logs them (their 21 frames each are most of the bytes): the CPU time to write them
    (median over ``repeats``, alternately), over that of writing them uncompressed, the bytes over
    the messages' own, and the CPU time to read them back; every message read back is checked to be
    the one written. The pure-Python writer has no level: only level 0 is measured with it."""
    from mcap.reader import make_reader

    from mindseye.dataset.mcap_files import ChunkEncoding, open_mcap

    library = cfg.collect.mcap_library
    encodings = [e for e in ENCODINGS if library == "foxglove_sdk" or e[1] == 0]
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        (root / "logged").mkdir()
        r = _Rollouts(cfg, b, root / "logged")
        phase, rate = r.rates()[1]
        r.ours(phase, rate)()
        r.close()
        r.scene.close()
        messages = []
        for shard in sorted((root / "logged").glob("*.mcap")):
            with open(shard, "rb") as f:
                for schema, channel, m in make_reader(f).iter_messages():
                    spec = (schema.name, schema.encoding, schema.data) if schema else ("", "", b"")
                    messages.append((channel.topic, channel.message_encoding, spec, m.log_time, m.data))
        raw = sum(len(m[4]) for m in messages)

        def write(encoding: tuple[str, int]) -> tuple[float, int]:
            path = root / "out.mcap"
            t = time.process_time()
            out = open_mcap(library, path, 4 * 1024 * 1024, ChunkEncoding(*encoding))  # type: ignore[arg-type]
            logs: dict[str, Callable[[int, bytes], None]] = {}
            for topic, encoding_, spec, log_time, data in messages:
                if topic not in logs:
                    logs[topic] = out.channel(topic, encoding_, spec)
                logs[topic](log_time, data)
            out.finish()
            return time.process_time() - t, path.stat().st_size

        def read() -> float:
            t = time.process_time()
            with open(root / "out.mcap", "rb") as f:
                back = [(c.topic, m.log_time, m.data) for _, c, m in make_reader(f).iter_messages(log_time_order=False)]
            seconds = time.process_time() - t
            if sorted(back) != sorted((m[0], m[3], m[4]) for m in messages):
                raise RuntimeError("bench --encoding: a message read back differs from the one written")
            return seconds

        times: dict[tuple[str, int], list[tuple[float, int, float]]] = {e: [] for e in encodings}
        for _ in range(b.repeats):
            for e in encodings:
                seconds, size = write(e)
                times[e].append((seconds, size, read()))
    none = statistics.median(t[0] for t in times[("none", 0)]) if ("none", 0) in times else 0.0
    rows = []
    for (compression, level), runs in times.items():
        seconds = statistics.median(t[0] for t in runs)
        rows.append(
            {
                "compression": compression,
                "level": level,
                "write_ms_per_mb": 1e3 * seconds / (raw / 1e6),
                "compress_ms_per_mb": 1e3 * (seconds - none) / (raw / 1e6),
                "bytes_ratio": runs[0][1] / raw,
                "read_ms_per_mb": 1e3 * statistics.median(t[2] for t in runs) / (raw / 1e6),
            }
        )
    return {"library": library, "messages": len(messages), "raw_mb": raw / 1e6, "rows": rows}


def format_encoding(figures: dict[str, Any]) -> str:
    out = [
        f"chunk encoding ({figures['library']}; {figures['messages']:,} messages of experience rollouts, "
        f"{figures['raw_mb']:.1f} MB)",
        f"{'compression':<16} {'write ms/MB':>12} {'of it compressing':>18} {'bytes / raw':>12} {'read ms/MB':>11}",
    ]
    for row in figures["rows"]:
        name = row["compression"] + (f" {row['level'] or 'default (3)'}" if row["compression"] == "zstd" else "")
        out.append(
            f"{name:<16} {row['write_ms_per_mb']:>12.2f} {row['compress_ms_per_mb']:>18.2f} "
            f"{row['bytes_ratio']:>12.4f} {row['read_ms_per_mb']:>11.2f}"
        )
    return "\n".join(out)


def format_ceiling(table: list[tuple[str, list[BenchRow]]]) -> str:
    width = max(len(label) for label, _ in table)
    names = [row.name.split(" rollouts")[0] for row in table[0][1]]
    out = [f"{'ours, with ...':<{width}} " + " ".join(f"{n + ' ours/bare':>22}" for n in names)]
    for label, rows in table:
        out.append(f"{label:<{width}} " + " ".join(f"{row.ratio:>22.3f}" for row in rows))
    return "\n".join(out)


def _bytes_per_image(frames: list[np.ndarray], image_format: str, library: str) -> float:
    """Shard bytes per frame over raw RGB bytes per frame (an empty shard's bytes subtracted)."""
    with tempfile.TemporaryDirectory() as tmp:
        sizes = []
        for n in (0, len(frames)):
            shard = ShardWriter(Path(tmp) / f"{n}.mcap", image_format, library=library)  # type: ignore[arg-type]
            rec = shard.begin_episode(0)
            for i, frame in enumerate(frames[:n]):
                rec.image(0.1 * i, frame)
            rec.end("none")
            shard.close()
            sizes.append((Path(tmp) / f"{n}.mcap").stat().st_size)
    return (sizes[1] - sizes[0]) / (len(frames) * frames[0].nbytes)


def _small(cfg: PipelineConfig, workers: int = 1, explored: int = 1, n_events: tuple[int, ...] | None = None, **exploration):
    """A small icub_tool collection config: ``explored`` infants on ``workers``, exploration overrides."""
    from dataclasses import replace

    c = cfg.collect
    infants = replace(c.infants, explored=explored, n_events=n_events or c.infants.n_events)
    return replace(c, scenes=("icub_tool",), workers=workers, infants=infants, exploration=replace(c.exploration, **exploration))


def _collect(small, data_dir: Path) -> Path:
    from mindseye.collect.stage import collect
    from mindseye.config.pipeline import LoadedConfig

    return collect(LoadedConfig.in_code(PipelineConfig(seed=0, collect=small), data_dir))[0]


def _peak_worker(cfg: PipelineConfig, budget: int) -> tuple[float, int]:
    """In a fresh process: collect one infant with babbling budget ``budget``; (peak RSS MiB, episodes)."""
    from mindseye.dataset.reader import Dataset
    from mindseye.runtime.peak_memory import peak_rss_mib

    with tempfile.TemporaryDirectory() as tmp:
        root = _collect(_small(cfg, n_events=(6,), babbling_rollouts=budget, experience_depth=1), Path(tmp))
        episodes = len(Dataset(root))
    return peak_rss_mib(), episodes


def bench_memory(cfg: PipelineConfig, b: BenchConfig) -> list[tuple[int, float, int]]:
    """(babbling budget, peak worker RSS MiB, episodes) at 1x and 4x ``b.scaling_rollouts``."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    out = []
    for budget in (b.scaling_rollouts, 4 * b.scaling_rollouts):
        with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
            rss, episodes = pool.submit(_peak_worker, cfg, budget).result()
        out.append((budget, rss, episodes))
    return out


def bench_scaling(cfg: PipelineConfig, b: BenchConfig) -> list[tuple[int, int, float]]:
    """Wall time of a small collection for (infants, workers) pairs: how collect scales."""
    out = []
    for infants, workers in ((1, 1), (2, 1), (2, 2), (4, 2)):
        small = _small(cfg, workers, infants, (6,), babbling_rollouts=b.scaling_rollouts, experience_depth=1)
        with tempfile.TemporaryDirectory() as tmp:
            t = time.perf_counter()
            _collect(small, Path(tmp))
            out.append((infants, workers, time.perf_counter() - t))
    return out


def bench_fetch(cfg: PipelineConfig, b: BenchConfig) -> tuple[list[BenchRow], dict[str, float]]:
    """Fetch physics next to a bare loop, its actions next to mink's solve loop, and the IK solve
    time of each action (ms, median)."""
    from mindseye.collect.control.ik import action_target, solve_ik
    from mindseye.collect.sim.fetch_sort import INIT_POSTURE, FetchScene
    from mindseye.vocab import ACTIONS

    f = cfg.collect.fetch_sort
    scene = FetchScene(f.scene)
    scene.reset("red")
    q0 = np.asarray(INIT_POSTURE)
    data = mujoco.MjData(scene.model)

    def ours() -> int:
        scene.reset("red")
        scene.step(b.physics_steps)
        return b.physics_steps

    def bare() -> int:
        mujoco.mj_resetData(scene.model, data)
        data.qpos[scene.arm_qpos_adr] = q0
        data.ctrl[:] = scene.data.ctrl
        mujoco.mj_step(scene.model, data, nstep=b.physics_steps)
        return b.physics_steps

    row = _side_by_side("fetch_sort physics", "steps/s", ours, bare, b.repeats)
    action_row = _bench_fetch_actions(scene, f.actions, b.repeats)
    scene.reset("red")
    obj = scene.object_pose().position
    qpos = scene.data.qpos.copy()
    times: dict[str, float] = {}
    for action in ACTIONS:
        # ML and MR keep x and z of the approach they follow (AR -> ML, AL -> MR), as the pushes do.
        previous = action_target({"ML": "AR", "MR": "AL"}.get(action, action), obj) if action in ("ML", "MR") else None
        target = action_target(action, obj, previous)
        runs = []
        for _ in range(b.repeats):
            t = time.perf_counter()
            solve_ik(scene.model, qpos, target, f.actions)
            runs.append(time.perf_counter() - t)
        times[action] = 1e3 * statistics.median(runs)
    scene.close()
    return [row, action_row], times


# Every action once, each from where the one before left the arm: from Init, after an approach, a
# prepare and a push (with its retreat), and the two sweeps that move the object.
_ACTION_SEQUENCES: tuple[tuple[str, ...], ...] = (("AC", "PL", "MR"), ("AR", "ML"), ("PC", "AL", "MR"), ("PR", "AR", "ML"))


def _bench_fetch_actions(scene: FetchScene, cfg: ActionConfig, repeats: int) -> BenchRow:
    """The Fetch's actions as collect executes them (Cartesian path, IK at every waypoint, physics,
    settle and retreat) with our solver of the arm's QP, next to the same loop solving each
    iteration with ``mink.solve_ik`` (the same waypoints and iterations: the two solvers' joints
    agree within 1e-9 rad, ``tests/collect/test_ik.py``)."""
    from dataclasses import replace

    from mindseye.collect.control.ik import execute_action

    def run(solver: Literal["arm", "mink"]) -> Callable[[], int]:
        actions = replace(cfg, solver=solver)

        def go() -> int:
            n = 0
            for sequence in _ACTION_SEQUENCES:
                scene.reset("red")
                previous = None
                for action in sequence:
                    previous = execute_action(scene, action, previous, actions).target
                    n += 1
            return n

        return go

    return _side_by_side("fetch_action (mink loop)", "actions/s", run("arm"), run("mink"), repeats)


def small_collection(cfg: PipelineConfig, b: BenchConfig, data_dir: Path) -> Path:
    """One explored infant with two experience repeats (the learn stage's bench reads it)."""
    return _collect(_small(cfg, babbling_rollouts=b.scaling_rollouts, experience_repeats=2), data_dir)


@dataclass(frozen=True)
class BenchReport:
    rows: list[BenchRow]
    scaling: list[tuple[int, int, float]]  # (infants, workers, wall seconds)
    ik_ms: dict[str, float]
    bytes_per_image: dict[str, float]  # image format -> shard bytes / raw RGB bytes
    memory: list[tuple[int, float, int]]  # (babbling budget, peak worker RSS MiB, episodes)
    learn: dict[str, float]  # the learn stage's figures (mindseye.learn.bench), filled by the CLI

    def to_json(self) -> dict:
        return {
            "rows": [{"name": r.name, "unit": r.unit, "ours": r.ours, "bare": r.bare, "ratio": r.ratio} for r in self.rows],
            "scaling": [{"infants": i, "workers": w, "seconds": t} for i, w, t in self.scaling],
            "ik_ms": self.ik_ms,
            "bytes_per_image": self.bytes_per_image,
            "worker_memory": [{"babbling_budget": n, "peak_rss_mib": m, "episodes": e} for n, m, e in self.memory],
            "learn": self.learn,
        }

    def format(self) -> str:
        return (
            format_rows(self.rows)
            + format_images(self.bytes_per_image)
            + format_memory(self.memory)
            + (format_scaling(self.scaling) + format_ik(self.ik_ms))
        )


def run_bench(cfg: PipelineConfig) -> BenchReport:
    rows = bench_icub(cfg, cfg.bench)
    rollout_rows, per_image = bench_rollouts(cfg, cfg.bench)
    rows += rollout_rows
    fetch_rows, ik_ms = bench_fetch(cfg, cfg.bench)
    rows += fetch_rows
    more = bool(cfg.bench.scaling_rollouts)
    return BenchReport(
        rows,
        bench_scaling(cfg, cfg.bench) if more else [],
        ik_ms,
        per_image,
        bench_memory(cfg, cfg.bench) if more else [],
        {},
    )


def format_images(per_image: dict[str, float]) -> str:
    return "\n\nbytes per image / raw RGB (one experience rollout's frames): " + ", ".join(
        f"{fmt} {r:.3f}" for fmt, r in per_image.items()
    )


def format_memory(memory: list[tuple[int, float, int]]) -> str:
    if not memory:
        return ""
    return "\nworker peak memory (one infant): " + ", ".join(f"budget {n}: {m:,.0f} MiB ({e} episodes)" for n, m, e in memory)


def format_ik(ik_ms: dict[str, float]) -> str:
    return "\n\nIK solve from Init (ms, median; ML/MR from AR/AL): " + ", ".join(f"{a} {t:.1f}" for a, t in ik_ms.items())


def format_scaling(runs: list[tuple[int, int, float]]) -> str:
    if not runs:
        return ""
    base = runs[0][2]
    out = ["", f"{'collect scaling':<28} {'infants':>8} {'workers':>8} {'seconds':>9} {'s/infant':>9} {'vs 1x1':>7}"]
    for infants, workers, secs in runs:
        out.append(f"{'':<28} {infants:>8} {workers:>8} {secs:>9.1f} {secs / infants:>9.1f} {secs / base:>7.2f}")
    return "\n".join(out)


def format_rows(rows: list[BenchRow]) -> str:
    def fmt(v: float, unit: str) -> str:
        if unit == "bytes/s":
            return f"{v / 1e6:,.1f} MB/s"
        return f"{v:,.1f} {unit}" if v < 100 else f"{v:,.0f} {unit}"

    width = max([28, *(len(r.name) for r in rows)])
    out = [f"{'benchmark':<{width}} {'ours':>16} {'bare':>16} {'ours/bare':>10}"]
    for r in rows:
        out.append(f"{r.name:<{width}} {fmt(r.ours, r.unit):>16} {fmt(r.bare, r.unit):>16} {r.ratio:>10.3f}")
    return "\n".join(out)
