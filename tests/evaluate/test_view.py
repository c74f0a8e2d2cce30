"""``mindseye view``: a dataset's episodes as a recording (read back with Rerun's reader), and the
web viewer served on a port with the recording over plain HTTP, stopped by SIGINT or SIGTERM."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import time
import urllib.parse
import urllib.request
from datetime import timedelta
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
from support import REPO, blueprint_views, query_matches

from mindseye.dataset.tables import write_index, write_info
from mindseye.dataset.writer import ShardWriter
from mindseye.evaluate.view import dataset_recording
from mindseye.perception.camera import CameraModel

JOINTS = ("shoulder", "elbow")


def _dataset(root: Path) -> Path:
    """Two episodes written by hand: a camera with its calibration, two frames, joint states, a tracked frame."""
    root.mkdir()
    camera = CameraModel(32, 24, 30.0, np.array([0.0, -1.0, 1.0]), np.eye(3))
    shard = ShardWriter(root / "robot-000-0000.mcap", "png", camera=camera)
    rng = np.random.default_rng(0)
    for k in range(2):
        rec = shard.begin_episode(k, scene="fetch_sort", individual=0, phase="random", action="PL", color="red")
        for step, t in enumerate((0.0, 0.5, 1.0, 1.5)):
            rec.joint_state(t, JOINTS, np.array([0.1 * step, -0.2]), np.zeros(2), np.array([0.1 * step + 0.05, -0.2]))
            rec.poses(t, {"object": (np.array([0.5, 0.1 * step, 0.4]), np.array([1.0, 0.0, 0.0, 0.0]))})
        rec.image(0.0, rng.integers(0, 255, (24, 32, 3), dtype=np.uint8))
        rec.image(1.5, rng.integers(0, 255, (24, 32, 3), dtype=np.uint8))
        rec.end("moved_left" if k == 0 else "not_moved")
    write_info(root, "fetch_sort", "png")
    write_index(root, shard.close(), "fetch_sort")
    return root


def _rows(path: Path) -> dict[str, list[dict]]:
    rows: dict[str, list[dict]] = {}
    for chunk in rr.chunk.RrdReader(path).stream():
        rows.setdefault(chunk.entity_path, []).extend(chunk.to_record_batch().to_pylist())
    return rows


def test_a_dataset_opens_on_its_episodes_frames_on_a_seconds_timeline(tmp_path):
    path = dataset_recording(_dataset(tmp_path / "d"), tmp_path / "views" / "d.rrd")
    (store,) = rr.chunk.RrdReader(path).blueprints()
    views = blueprint_views(path, store)
    rows = _rows(path)
    assert {(kind, origin) for kind, origin, _ in views} >= {
        ("3D", "episode-0"),
        ("2D", "episode-0/camera"),
        ("TimeSeries", "episode-0/joints"),
        ("TextDocument", "episode-0/info"),
        ("TextLog", "episode-0/events"),
        ("3D", "episode-1"),
    }
    for kind, origin, queries in views:
        shown = [e for e in rows if any(query_matches(q, e) for q in queries)]
        assert shown, f"the {kind} view at {origin} shows nothing"
        if kind in ("2D", "3D"):
            assert any(row.get("EncodedImage:blob") is not None for e in shown for row in rows[e])
    images = [r for r in rows["/episode-0/camera/image"] if r.get("EncodedImage:blob") is not None]
    assert sorted(r["time"] for r in images) == [timedelta(0), timedelta(seconds=1.5)]  # seconds, not dates
    assert any(r.get("Pinhole:image_from_camera") is not None for r in rows["/episode-0/camera"])
    target = [r["Scalars:scalars"] for r in rows["/episode-0/joints/target/shoulder"] if r.get("Scalars:scalars")]
    np.testing.assert_allclose(np.ravel(target), [0.05, 0.15, 0.25, 0.35])
    assert len([r for r in rows["/episode-0/tf/object"] if r.get("Transform3D:translation") is not None]) == 4
    result = subprocess.run([str(Path(sys.executable).parent / "rerun"), "rrd", "verify", str(path)], capture_output=True)
    assert result.returncode == 0, result.stderr


def test_the_default_episodes_show_every_phase_and_outcome_a_refinement_and_every_action():
    from mindseye.evaluate.view import default_episodes

    def row(i, phase, outcome, **more):
        return {"episode_id": i, "phase": phase, "outcome": outcome, **more}

    icub = [row(0, "babbling", "none"), row(1, "babbling", "none"), row(2, "babbling", "touch")]
    icub += [row(10 + u, "pibb", "pull", pibb_sample=0, pibb_update=u, target_event="pull") for u in range(12)]
    icub += [row(30, "pibb", "touch", pibb_sample=0, pibb_update=0, target_event="touch"), row(31, "pibb", "pull", pibb_sample=1)]
    icub += [row(40, "experience", "none"), row(41, "experience", "lost")]
    # one of each (phase, outcome) in order, then every second update of the most refined target, 6 of them
    assert default_episodes(icub) == [0, 2, 10, 30, 40, 41, 12, 14, 16, 18, 20]
    assert default_episodes(icub, limit=3) == [0, 2, 10]
    fetch = [
        row(0, "exhaustive", "not_moved", action="PL", color="red"),
        row(1, "exhaustive", "moved_left", action="PL", color="red"),
    ]
    fetch += [
        row(2, "exhaustive", "not_moved", action="PL", color="blue"),
        row(3, "random", "not_moved", action="ML", color="red"),
    ]
    # (PL, red): the episode that moved the object is the one of its pair; (PL, blue) and (ML, red) their only ones
    assert default_episodes(fetch) == [0, 1, 3, 2]


def test_view_refuses_an_unknown_episode(tmp_path):
    from mindseye.errors import ConfigError

    with pytest.raises(ConfigError, match="no episode 7"):
        dataset_recording(_dataset(tmp_path / "d"), tmp_path / "v.rrd", episodes=[7])


def test_view_web_says_in_one_line_that_its_port_is_taken(tmp_path, capsys):
    from mindseye.cli import main

    rrd = dataset_recording(_dataset(tmp_path / "d"), tmp_path / "d.rrd")
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1] - 1  # the recording is served on port + 1: taken
        code = main(["view", "--web", "--port", str(port), "--config", str(REPO / "pipeline.yaml"), str(rrd)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and f"cannot serve the recording on port {port + 1}" in err


@pytest.mark.parametrize("port", [0, 65535, 99999, -1])
def test_view_web_says_in_one_line_that_a_port_is_out_of_range(tmp_path, capsys, port):
    from mindseye.cli import main

    rrd = dataset_recording(_dataset(tmp_path / "d"), tmp_path / "d.rrd")
    code = main(["view", "--web", "--port", str(port), "--config", str(REPO / "pipeline.yaml"), str(rrd)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and f"--port: {port} is not a port from 1 to 65534" in err


def test_view_help_names_both_ports(capsys):
    from mindseye.cli import main

    with pytest.raises(SystemExit):
        main(["view", "--help"])
    assert "the recording on N + 1" in " ".join(capsys.readouterr().out.split())


@pytest.mark.slow
@pytest.mark.parametrize(("stop", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_view_web_serves_the_viewer_and_the_recording_and_stops_on_a_signal(tmp_path, stop, code):
    rrd = dataset_recording(_dataset(tmp_path / "d"), tmp_path / "d.rrd")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    mindseye = Path(sys.executable).parent / "mindseye"
    cmd = [str(mindseye), "view", "--web", "--port", str(port), "--config", str(REPO / "pipeline.yaml"), str(rrd)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    try:
        started, lines = time.monotonic(), []
        while not (lines and lines[-1].startswith("http://")):
            line = proc.stdout.readline()
            assert line, f"mindseye view --web ended: {proc.stderr.read()}"
            lines.append(line.strip())
        assert time.monotonic() - started < 30
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10) as r:
            assert r.status == 200  # the web viewer
        url = urllib.parse.parse_qs(urllib.parse.urlparse(lines[-1]).query)["url"][0]
        assert url.startswith("http://127.0.0.1:")
        with urllib.request.urlopen(url, timeout=10) as r:
            assert r.headers["Access-Control-Allow-Origin"] == "*" and r.read() == rrd.read_bytes()
        viewer = int(re.search(r"viewer pid (\d+)", lines[-2]).group(1))
        proc.send_signal(stop)
        assert proc.wait(20) == code
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:  # the viewer's process group goes with it
            try:
                os.killpg(viewer, 0)
            except ProcessLookupError:
                break
            time.sleep(0.1)
        else:
            pytest.fail(f"the viewer's process group {viewer} is still there")
    finally:
        if proc.poll() is None:
            proc.kill()
