"""``mindseye view``: recordings and datasets in the Rerun viewer, on a desktop or served to a browser.

* ``mindseye view [RRD]`` opens an evaluate recording (default: the newest ``recording.rrd`` under
  ``data_dir/results/``) in the native viewer.
* ``mindseye view DATASET [--episode ID ... | --individual N]`` first logs the chosen episodes of a
  dataset (:func:`dataset_recording`; by default :func:`default_episodes` of the first individual) to
  ``data_dir/views/<dataset>.rrd`` and opens that.
* ``--web [--port N]`` serves either with Rerun's web viewer instead (:func:`serve_web`) and prints,
  as its last line on stdout, the URL to open: the viewer on port N, its ``url=`` the recording
  served over plain HTTP on 127.0.0.1, port N + 1 (Rerun 0.46's own ``rerun --serve-web FILE``, a gRPC proxy,
  left the recording with 0 rows in a browser here); SIGINT (exit 130) or SIGTERM (143) stops both servers.

On a machine without a display (no ``DISPLAY`` or ``WAYLAND_DISPLAY``) the native viewer cannot
open: it says so and prints the commands that can.
"""

from __future__ import annotations

import contextlib
import http.server
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.parse
import urllib.request
import uuid
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from mindseye.dataset.format import INDEX_PATH
from mindseye.dataset.reader import Dataset, Episode
from mindseye.errors import ConfigError, DatasetError
from mindseye.evaluate.recording import APPLICATION_ID, camera_archetypes, png_image

__all__ = [
    "DEFAULT_EPISODES",
    "default_episodes",
    "TIMELINE_TIME",
    "dataset_recording",
    "latest_recording",
    "rerun_command",
    "serve_web",
    "view",
]

DEFAULT_EPISODES = 30  # a dataset view's default episodes at most (default_episodes), so that it opens in seconds
# Markers for the tracked frames in 3D (half-size [m], colour): the bodies' shapes are the scene's, not the dataset's.
_MARKERS = {
    "toy": (0.03, (220, 40, 40)),
    "tool_tip": (0.02, (40, 180, 60)),
    "object": (0.03, (220, 40, 40)),
    "gripper": (0.02, (160, 160, 160)),
}
_COLOURS = {"red": (220, 40, 40), "blue": (40, 90, 220)}
TIMELINE_TIME = "time"  # duration: seconds from the episode's start


def latest_recording(data_dir: Path) -> Path:
    """The most recently written ``results/<run>/recording.rrd``."""
    found = sorted((Path(data_dir) / "results").glob("*/recording.rrd"), key=lambda p: p.stat().st_mtime)
    if not found:
        raise DatasetError(f"{Path(data_dir) / 'results'}: no recording (run mindseye evaluate first)")
    return found[-1]


def rerun_command() -> str:
    """The Rerun viewer of this environment (installed with rerun-sdk), else ``rerun`` on the PATH."""
    beside = Path(sys.executable).parent / "rerun"
    return str(beside) if beside.exists() else (shutil.which("rerun") or "rerun")


# --- datasets in the viewer ----------------------------------------------------------------------
def _chosen(ds: Dataset, episodes: Sequence[int], individual: int | None) -> list[int]:
    ok = [r for r in ds.rows if not r["failed"]] or ds.rows
    if episodes:
        known = {r["episode_id"] for r in ds.rows}
        missing = [e for e in episodes if e not in known]
        if missing:
            raise ConfigError("--episode", f"{ds.root}: no episode {missing[0]} (its ids run {min(known)}-{max(known)})")
        return list(episodes)
    individuals = sorted({r["individual"] for r in ok})
    who = individuals[0] if individual is None else individual
    if who not in individuals:
        raise ConfigError("--individual", f"{ds.root}: no individual {who} (it has {', '.join(map(str, individuals))})")
    return default_episodes([r for r in ok if r["individual"] == who])


def default_episodes(rows: Sequence[dict[str, Any]], limit: int = DEFAULT_EPISODES) -> list[int]:
    """A dataset view's default episodes of one individual's index ``rows``, so that it shows what
    happened: the first episode of every (phase, outcome) in the order they first occur; an iCub
    skill's PI^BB refinement (the first sample of every few updates of the target event refined
    most, at most 6); every Fetch action on every colour (an episode that moved the object where
    there is one). At most ``limit``, those of the first kinds first."""
    picked: dict[int, None] = {}
    firsts: dict[tuple[Any, Any], int] = {}
    for r in rows:
        firsts.setdefault((r.get("phase"), r.get("outcome")), r["episode_id"])
    picked |= dict.fromkeys(firsts.values())
    refined = [r for r in rows if r.get("phase") == "pibb" and r.get("pibb_sample") == 0]
    if refined:
        target = Counter(r.get("target_event") for r in refined).most_common(1)[0][0]
        updates = [r for r in refined if r.get("target_event") == target]
        picked |= dict.fromkeys(r["episode_id"] for r in updates[:: max(1, len(updates) // 6)][:6])
    actions: dict[tuple[Any, Any], dict[str, Any]] = {}
    for r in rows:
        if r.get("action") and r.get("color"):
            best = actions.setdefault((r["action"], r["color"]), r)
            if best.get("outcome") == "not_moved" and r.get("outcome") not in (None, "not_moved"):
                actions[(r["action"], r["color"])] = r
    picked |= dict.fromkeys(r["episode_id"] for _, r in sorted(actions.items()))
    return list(picked)[:limit]


def _title(meta: dict[str, Any]) -> str:
    """An episode's tab name: what it was (phase, the skill's event or the action, colour), how it
    came out, and its id."""
    parts = [meta.get("phase"), meta.get("target_event") or meta.get("skill_event") or meta.get("action"), meta.get("color")]
    if meta.get("pibb_update") is not None:
        parts.append(f"update {meta['pibb_update']}")
    parts.append(meta.get("outcome"))
    return " · ".join(str(p) for p in parts if p not in (None, "")) + f" · #{meta['episode_id']}"


def _info(ep: Episode) -> str:
    """The episode's index row and its action and outcome records, as a Markdown table."""
    lines = ["| field | value |", "| --- | --- |"]
    for k, v in ep.meta.items():
        if k in ("file", "start_ns", "end_ns") or v is None or isinstance(v, list):
            continue
        lines.append(f"| {k} | {v} |")
    for kind in ("action", "outcome"):
        rec = ep.record(kind)
        if rec:
            for k, v in rec.items():
                if k != "time" and not isinstance(v, list):
                    lines.append(f"| {kind}.{k} | {v} |")
    return "\n".join(lines)


def _eye(camera, target: np.ndarray | None = None) -> rrb.EyeControls3D | None:
    """A 3D eye a little behind and above the robot's camera, looking at ``target`` (the tracked
    bodies' mean position) or where the camera looks: the frustum, its image and the tracks in view
    (the default eye frames the small frame axes alone)."""
    if camera is None:
        return None
    position, forward = np.asarray(camera.position, float), -np.asarray(camera.rotation, float)[:, 2]
    look = position + 0.8 * forward if target is None else np.asarray(target, float)
    return rrb.EyeControls3D(position=position - 0.6 * forward + np.array([0.0, 0.0, 0.2]), look_target=look, eye_up=[0, 0, 1])


def _tracked_centre(ep: Episode) -> np.ndarray | None:
    tracks = [t.position for frame, t in ep.poses.items() if frame != "camera" and len(t.position)]
    return np.concatenate(tracks).mean(axis=0) if tracks else None


def _episode_layout(root: str, ep: Episode) -> rrb.Container:
    spatial = (
        [
            rrb.Spatial3DView(
                origin=root, name="world: camera, bodies and tracks", eye_controls=_eye(ep.camera, _tracked_centre(ep))
            )
        ]
        if ep.camera or ep.poses
        else []
    )
    return rrb.Horizontal(
        *spatial,
        rrb.Vertical(
            rrb.Spatial2DView(origin=f"{root}/camera", name="camera"),
            *(
                [rrb.TimeSeriesView(origin=f"{root}/joints", name="joint states", plot_legend=rrb.PlotLegend(visible=False))]
                if ep.joints
                else []
            ),  # fmt: skip
        ),
        rrb.Vertical(
            rrb.TextDocumentView(origin=f"{root}/info", name="index row, action and outcome"),
            rrb.TextLogView(origin=f"{root}/events", name="labels"),
            row_shares=[4, 1],
        ),
        column_shares=[2, 2, 2],
        name=_title(ep.meta),
    )


def dataset_recording(dataset: Path, out: Path, episodes: Sequence[int] = (), individual: int | None = None) -> Path:
    """Log episodes of ``dataset`` to the recording ``out``: per episode ``episode-<id>/``, the camera
    images under the logged calibration's pinhole and pose, the joint states (position and target) as
    series, the tracked frames of ``/tf`` as transforms, the index row with the action and outcome,
    and the labels at the episode's end; on the duration timeline ``time`` (seconds from the
    episode's start). Chosen: ``episodes`` by id, else :func:`default_episodes` of ``individual``
    (default: the first individual). Returns ``out``."""
    ds = Dataset(dataset)
    ids = _chosen(ds, episodes, individual)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    stream = rr.RecordingStream(APPLICATION_ID, recording_id=uuid.uuid4())
    stream.save(tmp)
    try:
        stream.set_log_time_enabled(False)
        stream.send_recording_name(f"{ds.root.name}: {len(ids)} episodes")
        wanted = set(ids)
        read = {ep.meta["episode_id"]: ep for ep in ds.episodes(lambda r: r["episode_id"] in wanted)}
        roots = [(f"episode-{k}", read[k]) for k in ids]
        stream.send_blueprint(
            rrb.Blueprint(
                rrb.Tabs(*(_episode_layout(r, ep) for r, ep in roots)),
                rrb.TimePanel(timeline=TIMELINE_TIME, state="collapsed"),
                rrb.BlueprintPanel(state="collapsed"),
                rrb.SelectionPanel(state="collapsed"),
            ),
            make_active=True,
            make_default=True,
        )
        for root, ep in roots:
            _log_episode(stream, root, ep)
        stream.flush()
    finally:
        stream.disconnect()
    os.replace(tmp, out)
    return out


def _log_episode(stream: rr.RecordingStream, root: str, ep: Episode) -> None:
    def at(t: float) -> None:
        stream.reset_time()
        stream.set_time(TIMELINE_TIME, duration=float(t))

    stream.log(root, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    if ep.camera is not None:
        stream.log(f"{root}/camera", *camera_archetypes(ep.camera), static=True)
    stream.log(f"{root}/info", rr.TextDocument(_info(ep), media_type=rr.MediaType.MARKDOWN), static=True)
    for t, image in zip(ep.image_time, ep.images):
        at(t)
        stream.log(f"{root}/camera/image", png_image(image))
    for name, frames in ep.masks.items():
        for t, mask in frames:
            at(t)
            stream.log(f"{root}/camera/mask/{name}", rr.SegmentationImage(mask.astype(np.uint8)))
    if ep.joints:
        names = [str(n) for n in ep.joints.get("name", [])] or [f"joint_{k}" for k in range(ep.joints["position"].shape[1])]
        for kind in ("position", "target"):
            for j, name in enumerate(names):
                stream.send_columns(
                    f"{root}/joints/{kind}/{name}",
                    indexes=[rr.TimeColumn(TIMELINE_TIME, duration=ep.joints["time"])],
                    columns=rr.Scalars.columns(scalars=ep.joints[kind][:, j]),
                )
    for frame, track in ep.poses.items():
        if frame == "camera":
            continue  # the pinhole's own pose, logged with it
        xyzw = np.c_[track.quaternion[:, 1:], track.quaternion[:, :1]]  # ours is w, x, y, z
        stream.send_columns(
            f"{root}/tf/{frame}",
            indexes=[rr.TimeColumn(TIMELINE_TIME, duration=track.time)],
            columns=rr.Transform3D.columns(translation=track.position, quaternion=xyzw),
        )
        size, colour = _MARKERS.get(frame, (0.02, (200, 200, 200)))
        if frame == "object":
            colour = _COLOURS.get(str(ep.meta.get("color")), colour)
        stream.log(
            f"{root}/tf/{frame}",
            rr.TransformAxes3D(0.05),
            rr.Boxes3D(half_sizes=[[size] * 3], colors=[colour], labels=[frame]),
            static=True,
        )
        stream.log(f"{root}/tracks/{frame}", rr.LineStrips3D([track.position], colors=[colour], radii=0.003), static=True)
    end = float(ep.image_time[-1]) if len(ep.image_time) else 0.0
    labels = ", ".join(f"{k} {ep.meta[k]}" for k in ("outcome", "detected_event", "true_event") if ep.meta.get(k))
    at(end)
    stream.log(f"{root}/events", rr.TextLog(labels or "no label"))


# --- serving to a browser ------------------------------------------------------------------------
_MAX_PORT = 65534  # the viewer's port; the recording goes on the next one


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class _OneFile(http.server.BaseHTTPRequestHandler):
    """Serves one file at ``/<its name>`` with CORS, so that the web viewer on another port may fetch it."""

    path_served: Path

    def _head(self) -> bool:
        if urllib.parse.unquote(self.path.split("?")[0]) != f"/{self.path_served.name}":
            self.send_error(404)
            return False
        self.send_response(200)
        self.send_header("Access-Control-Allow-Origin", "*")
        self.send_header("Content-Type", "application/octet-stream")
        self.send_header("Content-Length", str(self.path_served.stat().st_size))
        self.end_headers()
        return True

    def do_HEAD(self) -> None:  # noqa: N802 (http.server's name)
        self._head()

    def do_GET(self) -> None:  # noqa: N802
        if self._head():
            with open(self.path_served, "rb") as f:
                shutil.copyfileobj(f, self.wfile)

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002
        pass  # quiet: the URL is the output


def _answers(url: str) -> bool:
    try:
        with urllib.request.urlopen(url, timeout=2) as r:
            return r.status == 200
    except OSError:
        return False


def serve_web(rrd: Path, port: int = 9090, ready_timeout: float = 60.0) -> int:
    """Serve ``rrd`` with Rerun's web viewer on ``port`` and the file itself on ``port + 1`` (both on
    127.0.0.1: from another machine, forward both, e.g. ``ssh -L 9090:127.0.0.1:9090 -L
    9091:127.0.0.1:9091 host``) until SIGINT or SIGTERM; print the URL to open, last. Returns 128 +
    the signal's number when stopped by one (SIGINT: 130, as every command interrupted; SIGTERM: 143),
    the viewer's exit code if it ends by itself."""
    if not 1 <= port <= _MAX_PORT:
        raise ConfigError("--port", f"{port} is not a port from 1 to {_MAX_PORT} (the recording is served on port + 1)")
    rrd = Path(rrd).resolve()
    stop, caught = threading.Event(), []

    def on_signal(signum: int, _frame: Any) -> None:
        caught.append(signum)
        stop.set()

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    files: http.server.ThreadingHTTPServer | None = None
    viewer: subprocess.Popen | None = None
    try:
        handler = type("OneFile", (_OneFile,), {"path_served": rrd})
        try:
            files = http.server.ThreadingHTTPServer(("127.0.0.1", port + 1), handler)
        except OSError as exc:
            raise ConfigError("--port", f"cannot serve the recording on port {port + 1} ({exc.strerror})") from None
        file_url = f"http://127.0.0.1:{port + 1}/{urllib.parse.quote(rrd.name)}"
        threading.Thread(target=files.serve_forever, daemon=True).start()
        command = [rerun_command(), "--serve-web", "--web-viewer-port", str(port), "--port", str(_free_port())]
        try:
            viewer = subprocess.Popen(
                [*command, "--hide-welcome-screen"],
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                start_new_session=True,  # its own process group: stopped with all its children
            )
        except OSError as exc:
            raise ConfigError("", f"cannot start the Rerun viewer {command[0]} ({exc.strerror})") from None
        deadline = time.monotonic() + ready_timeout
        while not _answers(f"http://127.0.0.1:{port}/"):
            if stop.is_set():
                return 128 + caught[0]
            if viewer.poll() is not None:
                raise ConfigError("--port", f"the Rerun web viewer exited ({viewer.returncode}); is port {port} taken?")
            if time.monotonic() > deadline:
                raise ConfigError("--port", f"the Rerun web viewer did not answer on port {port} in {ready_timeout:.0f} s")
            time.sleep(0.2)
        print(f"mindseye view: serving {rrd} (viewer pid {viewer.pid}); stop with Ctrl-C. Open:", flush=True)
        print(f"http://127.0.0.1:{port}/?url={urllib.parse.quote(file_url, safe='')}", flush=True)
        while not stop.is_set() and viewer.poll() is None:
            stop.wait(0.5)
        if viewer.poll() is not None and not stop.is_set():
            print(f"mindseye view: the Rerun web viewer ended ({viewer.returncode})", file=sys.stderr)
            return viewer.returncode or 1
        return 128 + caught[0] if caught else 0
    finally:
        for sig, handler_before in previous.items():
            signal.signal(sig, handler_before)
        if viewer is not None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(viewer.pid, signal.SIGTERM)
            try:
                viewer.wait(10)
            except subprocess.TimeoutExpired:
                pass
            with contextlib.suppress(ProcessLookupError):  # and whatever of its group is left
                os.killpg(viewer.pid, signal.SIGKILL)
            viewer.wait()
        if files is not None:
            files.shutdown()
            files.server_close()


# --- the command ----------------------------------------------------------------------------------
def view(
    target: str | None,
    data_dir: Path,
    *,
    episodes: Sequence[int] = (),
    individual: int | None = None,
    web: bool = False,
    port: int = 9090,
) -> int:
    """``mindseye view``: ``target`` an .rrd, a dataset folder, or None (the newest evaluate recording)."""
    path = Path(target) if target else latest_recording(data_dir)
    if path.is_dir() and (path / INDEX_PATH).is_file():
        name = path.resolve().name + (f"-episodes-{'-'.join(map(str, episodes))}" if episodes else "")
        name += f"-individual-{individual}" if individual is not None and not episodes else ""
        path = dataset_recording(path, Path(data_dir) / "views" / f"{name}.rrd", episodes, individual)
        print(f"mindseye view: {path} written")
    elif episodes or individual is not None:
        raise ConfigError("--episode", "--episode and --individual choose episodes of a dataset folder, not of a recording")
    elif not path.is_file():
        raise DatasetError(f"{path}: no such recording or dataset")
    if web:
        return serve_web(path, port)
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        print(f"mindseye view: no display here; on a machine with one, run:  rerun {path.resolve()}")
        print(f"  or here, for a browser:  mindseye view --web {path}")
        return 0
    return subprocess.call([rerun_command(), str(path)])
