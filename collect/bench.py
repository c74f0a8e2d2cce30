"""``mindseye bench``: our code next to the bare baseline it wraps, measured side by side.

These machines are shared and noisy, so every figure is a ratio of two measurements taken
alternately in the same run (A, B, A, B, ...), and the reported ratio is the median over repeats.

* physics: :meth:`ICubToolScene.step` driven at the control rate (targets set every substep block,
  NaN check included) versus a bare ``mujoco.mj_step`` loop on the same compiled model;
* render: :meth:`ICubToolScene.render` versus a bare ``mujoco.Renderer`` on the same model and camera;
* MCAP write: the same serialized image messages through :class:`ShardWriter` (zstd chunks, index,
  rename) versus ``write()`` of the same bytes to a plain file, both fsynced.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage

from mindseye.collect.sim.base import make_renderer
from mindseye.collect.sim.icub_tool import POSTURES, ICubToolScene
from mindseye.config.collect import control_substeps
from mindseye.config.pipeline import BenchConfig, PipelineConfig
from mindseye.dataset.writer import ShardWriter

__all__ = ["BenchRow", "format_rows", "run_bench"]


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
    t = time.perf_counter()
    n = fn()
    return n / (time.perf_counter() - t)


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

    def bare_render() -> int:
        for _ in range(b.renders):
            renderer.update_scene(scene.data, camera=cam)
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

    # MCAP: serialized PNG image messages of the real scene, written both ways.
    scene.reset(posture)
    image = scene.render()
    scene.close()
    import cv2

    ok, png = cv2.imencode(".png", image[:, :, ::-1])
    payload = CompressedImage(frame_id="camera", data=png.tobytes(), format="png").SerializeToString()
    nbytes = len(payload) * b.messages
    with tempfile.TemporaryDirectory() as tmp:
        target = Path(tmp)

        def ours_mcap() -> int:
            shard = ShardWriter(target / "bench.mcap")
            for i in range(b.messages):
                shard.write_message("image_png", i * 1000 + 1, payload)
            shard.close()
            return nbytes

        def bare_file() -> int:
            with open(target / "bench.bin", "wb") as f:
                for _ in range(b.messages):
                    f.write(payload)
                f.flush()
                os.fsync(f.fileno())
            return nbytes

        rows.append(_side_by_side("MCAP write (PNG images)", "bytes/s", ours_mcap, bare_file, b.repeats))
    return rows


def bench_dmp_rollouts(cfg: PipelineConfig, b: BenchConfig) -> BenchRow:
    """Babbling rollouts as collect runs them (DMP, physics, renders, logging, event detection)
    versus a bare loop of the same physics steps and renders."""
    from mindseye.collect.control.dmp import integrate
    from mindseye.collect.experiments.icub_tool import Infant, RolloutContext, frame_schedule, rollout
    from mindseye.dataset.writer import RotatingShardWriter

    c = cfg.collect
    scene = ICubToolScene(c.icub_tool)
    rng = np.random.default_rng(0)
    posture = "tool_behind_toy"
    scene.reset(posture)
    y0 = scene.arm_qpos()
    thetas = [
        np.r_[
            np.clip(y0 + rng.normal(0, c.exploration.goal_std, 7), scene.arm_range[:, 0], scene.arm_range[:, 1]),
            rng.normal(0, c.exploration.weight_std, 28),
        ]
        for _ in range(b.rollouts)
    ]
    substeps = control_substeps(c.exploration.control_dt, scene.model.opt.timestep)
    renderer = make_renderer(scene.model, c.icub_tool.image_height, c.icub_tool.image_width)
    cam = scene.model.camera("right_eye").id
    data = mujoco.MjData(scene.model)
    trajectories = [integrate(t, y0, c.exploration.control_dt, c.dmp, scene.arm_range) for t in thetas]
    take = frame_schedule(trajectories[0].time, c.exploration.search_image_rate)  # the frames babbling takes
    with tempfile.TemporaryDirectory() as tmp:
        writer = RotatingShardWriter(
            Path(tmp), "icub_tool", 0, c.image_format, 10**6, 0, 10**6, camera=scene.camera_model(), skill="dmp"
        )
        ctx = RolloutContext(
            scene,
            c.dmp,
            c.exploration,
            c.events,
            c.pc_map,
            writer.begin_episode,
            Infant(0, ("pull", "touch"), np.random.SeedSequence(0)),
        )

        def ours() -> int:
            for theta in thetas:
                scene.reset(posture)
                rollout(ctx, theta, c.exploration.search_image_rate, None, {"phase": "babbling", "posture": posture})
            return len(thetas)

        def bare() -> int:
            for traj in trajectories:
                mujoco.mj_resetData(scene.model, data)
                data.qpos[scene.arm_qpos_adr] = y0
                data.ctrl[:] = y0
                mujoco.mj_forward(scene.model, data)
                last = len(traj.position) - 1
                for k in range(last + 1):
                    if take[k]:
                        renderer.update_scene(data, camera=cam)
                        renderer.render()
                    if k < last:
                        data.ctrl[:] = traj.position[k + 1]
                        mujoco.mj_step(scene.model, data, nstep=substeps)
            return len(trajectories)

        row = _side_by_side(f"DMP babbling rollouts ({int(take.sum())} frames)", "rollouts/s", ours, bare, b.repeats)
        writer.close()
    renderer.close()
    scene.close()
    return row


def bench_scaling(cfg: PipelineConfig, b: BenchConfig) -> list[tuple[int, int, float]]:
    """Wall time of a small collection for (infants, workers) pairs: how collect scales."""
    from dataclasses import replace

    from mindseye.collect.run import collect

    out = []
    for infants, workers in ((1, 1), (2, 1), (2, 2), (4, 2)):
        c = cfg.collect
        small = replace(
            c,
            scenes=("icub_tool",),
            workers=workers,
            infants=replace(c.infants, explored=infants, n_events=(6,)),
            exploration=replace(c.exploration, babbling_rollouts=b.scaling_rollouts, experience_depth=1),
        )
        with tempfile.TemporaryDirectory() as tmp:
            t = time.perf_counter()
            collect(small, seed=0, data_dir=Path(tmp), resolved_config="")
            out.append((infants, workers, time.perf_counter() - t))
    return out


def bench_fetch(cfg: PipelineConfig, b: BenchConfig) -> tuple[BenchRow, dict[str, float]]:
    """Fetch physics next to a bare loop, and the IK solve time of each action (ms, median)."""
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
    return row, times


def run_bench(cfg: PipelineConfig) -> tuple[list[BenchRow], list[tuple[int, int, float]], dict[str, float]]:
    rows = bench_icub(cfg, cfg.bench)
    rows.append(bench_dmp_rollouts(cfg, cfg.bench))
    fetch_row, ik_ms = bench_fetch(cfg, cfg.bench)
    rows.append(fetch_row)
    return rows, bench_scaling(cfg, cfg.bench) if cfg.bench.scaling_rollouts else [], ik_ms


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
        return f"{v / 1e6:,.1f} MB/s" if unit == "bytes/s" else f"{v:,.0f} {unit}"

    out = [f"{'benchmark':<28} {'ours':>16} {'bare':>16} {'ours/bare':>10}"]
    for r in rows:
        out.append(f"{r.name:<28} {fmt(r.ours, r.unit):>16} {fmt(r.bare, r.unit):>16} {r.ratio:>10.3f}")
    return "\n".join(out)
