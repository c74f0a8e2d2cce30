"""The mindseye command: help everywhere, one-line errors with exit codes, nothing written on error."""

from __future__ import annotations

import subprocess
import sys

import pytest

from evaluate.cli import main

COMMANDS = ["collect", "learn", "evaluate", "run", "inspect", "bench"]
TINY = [
    "--set",
    "collect.icub_tool.image_width=48",
    "--set",
    "collect.icub_tool.image_height=36",
    "--set",
    "collect.infants.n_events=[2]",
    "--set",
    "collect.exploration.babbling_rollouts=3",
    "--set",
    "collect.workers=1",
]


def _mindseye(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "evaluate.cli", *args], capture_output=True, text=True, cwd=cwd)


@pytest.mark.parametrize("command", [None, *COMMANDS])
def test_help_at_every_level(command, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--help"] if command is None else [command, "--help"])
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: mindseye")
    if command is not None:
        assert "--config PATH" in out and "--profile NAME" in out and "--set KEY=VALUE" in out


def test_bad_config_is_one_line_exit_2_and_writes_nothing(write_config, tmp_path):
    path = write_config({"data_dir": str(tmp_path / "data"), "collect.icub_tool.image_width": 3})
    result = _mindseye("collect", "--config", str(path))
    assert result.returncode == 2
    assert result.stderr == (f"mindseye: {path}: collect.icub_tool.image_width: expected an integer >= 16 and <= 4096, got 3\n")
    assert not (tmp_path / "data").exists()


def test_bad_override_and_profile_exit_2(write_config, capsys):
    path = str(write_config())
    assert main(["collect", "--config", path, "--set", "collect.workers=-1"]) == 2
    assert capsys.readouterr().err.endswith("collect.workers: expected an integer >= 1 and <= 64, got -1\n")
    assert main(["run", "--config", path, "--profile", "huge"]) == 2
    assert "profile: unknown profile 'huge' (expected one of: quick, paper)" in capsys.readouterr().err


def test_collect_then_inspect(write_config, tmp_path, capsys):
    path = str(write_config({"data_dir": str(tmp_path / "data")}))
    assert main(["collect", "--config", path, *TINY]) == 0
    capsys.readouterr()
    assert main(["inspect", str(tmp_path / "data" / "icub_tool"), "--config", path]) == 0
    out = capsys.readouterr().out
    assert "3 episodes in 1 files" in out
    for topic, schema in [
        ("/camera/image", "foxglove.CompressedImage"),
        ("/tf", "foxglove.FrameTransforms"),
        ("/joint_states", "mindseye.JointState"),
        ("/episode", "mindseye.Episode"),
        ("/outcome", "mindseye.Outcome"),
        ("/action", "mindseye.Action"),
    ]:
        assert any(line.split()[:2] == [topic, schema] for line in out.splitlines()), topic
    assert "/joint_states        mindseye.JointState               303" in out  # 3 episodes x 101 control steps
    assert "time span:" in out and "episode length: 2.00-2.00 s" in out
    assert "icub_tool individual 0 babbling:" in out
    assert "individual 0 detects [pull,touch]:" in out
    assert "visual event detection vs ground truth (agreement):" in out and "  babbling: " in out


def test_inspect_a_corrupt_dataset_is_one_line_exit_1(write_config, tmp_path, capsys):
    path = str(write_config({"data_dir": str(tmp_path / "data")}))
    assert main(["collect", "--config", path, *TINY]) == 0
    shard = tmp_path / "data" / "icub_tool" / "infant-000-0000.mcap"
    shard.write_bytes(shard.read_bytes()[:1000])
    capsys.readouterr()
    assert main(["inspect", str(shard.parent), "--config", path]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"mindseye: {shard}: corrupt or truncated MCAP file")
    assert main(["inspect", str(tmp_path / "missing"), "--config", path]) == 1


def test_learn_and_evaluate_say_they_are_not_built(write_config, capsys):
    path = str(write_config())
    assert main(["learn", "--config", path]) == 3
    assert main(["evaluate", "--config", path]) == 3
    out = capsys.readouterr().out
    assert "mindseye learn: the affordance (Hebbian), imagery (Kohonen) and Q-learning connections are not built yet." in out
    assert "mindseye evaluate: the experiments, Rerun recordings and plots are not built yet." in out
