"""The mindseye command: help everywhere, one-line errors with exit codes, nothing written on error."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from mindseye import cli
from mindseye.cli import main
from mindseye.dataset import Dataset
from mindseye.dataset.format import FORMAT_VERSION
from mindseye.errors import DatasetError, SimulationError

COMMANDS = ["collect", "learn", "evaluate", "run", "inspect", "view", "export", "import", "bench", "config"]
TINY = [
    "--set",
    "collect.scenes=[icub_tool]",
    "--set",
    "collect.icub_tool.image_width=48",
    "--set",
    "collect.icub_tool.image_height=36",
    "--set",
    "collect.infants.n_events=[2]",
    "--set",
    "collect.infants.explored=1",
    "--set",
    "collect.exploration.babbling_rollouts=3",
    "--set",
    "collect.workers=1",
]


def _mindseye(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mindseye", *args], capture_output=True, text=True, cwd=cwd)


@pytest.mark.parametrize("command", [None, *COMMANDS])
def test_help_at_every_level(command, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--help"] if command is None else [command, "--help"])
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: mindseye")
    if command not in (None, "inspect"):
        assert "--config PATH" in out and "--profile NAME" in out and "--set KEY=VALUE" in out


def test_elsewhere_than_linux_one_line_exit_2(monkeypatch, capsys):
    import mindseye

    monkeypatch.setattr(mindseye, "SUPPORTED_PLATFORM", False)
    assert main(["config"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mindseye: runs on Linux only") and err.count("\n") == 1


def test_version(capsys):
    from mindseye import __version__

    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0 and capsys.readouterr().out == f"mindseye {__version__}\n"


def test_without_a_pipeline_yaml_the_packaged_default_is_used_with_data_here(tmp_path):
    result = _mindseye("config", "--profile", "paper", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert (
        result.stdout.startswith("# resolved from mindseye's own pipeline.yaml, profile paper")
        and "explored: 30" in result.stdout
    )
    from mindseye.config.pipeline import DEFAULT_CONFIG, load_pipeline

    assert DEFAULT_CONFIG.is_file()
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(tmp_path)
        loaded = load_pipeline()
    assert loaded.source == DEFAULT_CONFIG.resolve() and loaded.data_dir == (tmp_path / "data").resolve()


def test_a_bad_override_is_blamed_on_set_not_on_the_file(write_config, tmp_path):
    path = write_config({"data_dir": str(tmp_path / "data")})
    result = _mindseye("config", "--config", str(path), "--set", "collect.workers=0")
    assert result.returncode == 2
    assert result.stderr == "mindseye: --set collect.workers: expected an integer >= 1 and <= 64, got 0\n"


def test_bad_config_is_one_line_exit_2_and_writes_nothing(write_config, tmp_path):
    path = write_config({"data_dir": str(tmp_path / "data"), "collect.icub_tool.image_width": 3})
    result = _mindseye("collect", "--config", str(path))
    assert result.returncode == 2
    assert result.stderr == (f"mindseye: {path}: collect.icub_tool.image_width: expected an integer >= 16 and <= 4096, got 3\n")
    assert not (tmp_path / "data").exists()


def test_an_unknown_section_is_named_exit_2(write_config, tmp_path):
    path = write_config(text="seed: 3\ncolect: {workers: 1}\n")
    result = _mindseye("collect", "--config", str(path))
    assert result.returncode == 2
    assert (
        result.stderr
        == f"mindseye: {path}: colect: unknown key (expected one of: bench, collect, data_dir, evaluate, executor, learn, seed)\n"
    )


def test_bad_override_and_profile_exit_2(write_config, capsys):
    path = str(write_config())
    assert main(["collect", "--config", path, "--set", "collect.workers=-1"]) == 2
    assert capsys.readouterr().err.endswith("collect.workers: expected an integer >= 1 and <= 64, got -1\n")
    assert main(["run", "--config", path, "--profile", "huge"]) == 2
    assert "profile: unknown profile 'huge' (expected one of: quick, medium, paper)" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("error", "code", "line"),
    [
        (
            DatasetError("data/x/index.parquet: unreadable Parquet index"),
            1,
            "mindseye: data/x/index.parquet: unreadable Parquet index\n",
        ),
        (SimulationError("icub_tool: non-finite state at t=0.1 s"), 4, "mindseye: icub_tool: non-finite state at t=0.1 s\n"),
        (KeyboardInterrupt(), 130, "mindseye: interrupted\n"),
    ],
)
def test_each_error_kind_has_its_exit_code(write_config, monkeypatch, capsys, error, code, line):
    def fail(name, loaded, strict=False):
        raise error

    monkeypatch.setattr(cli, "_stage", fail)
    assert main(["collect", "--config", str(write_config())]) == code
    assert capsys.readouterr().err == line


def test_run_stops_at_the_first_failing_stage(write_config, monkeypatch, capsys):
    called = []

    def stage(name, loaded, strict=False):
        called.append(name)
        if name == "collect":
            raise DatasetError("collect failed")

    monkeypatch.setattr(cli, "_stage", stage)
    assert main(["run", "--config", str(write_config())]) == 1
    assert called == ["collect"]


def test_evaluate_without_models_names_the_missing_dataset_and_exits_1(write_config, tmp_path, capsys):
    path = str(write_config({"data_dir": str(tmp_path / "nothing")}))
    assert main(["evaluate", "--config", path]) == 1
    assert f"{tmp_path / 'nothing' / 'icub_tool'}: no such dataset folder" in capsys.readouterr().err


def test_learn_without_a_dataset_names_it_and_exits_1(write_config, tmp_path, capsys):
    path = str(write_config({"data_dir": str(tmp_path / "nothing")}))
    assert main(["learn", "--config", path]) == 1
    assert f"{tmp_path / 'nothing' / 'icub_tool'}: no such dataset folder" in capsys.readouterr().err


@pytest.mark.slow
def test_a_config_with_only_a_seed_collects_on_the_defaults(tmp_path):
    path = tmp_path / "my.yaml"
    path.write_text("seed: 3\n")
    result = _mindseye("collect", "--config", str(path), *TINY)
    assert result.returncode == 0, result.stderr
    written = (tmp_path / "data" / "icub_tool" / "config.yaml").read_text()
    assert written.startswith("# resolved from my.yaml, profile (none)\nseed: 3\n")


@pytest.mark.slow
def test_collect_then_inspect(write_config, tmp_path, capsys):
    path = str(write_config({"data_dir": str(tmp_path / "data")}))
    assert main(["collect", "--config", path, *TINY]) == 0
    capsys.readouterr()
    assert main(["inspect", str(tmp_path / "data" / "icub_tool")]) == 0
    out = capsys.readouterr().out
    n = len(Dataset(tmp_path / "data" / "icub_tool"))
    assert n >= 3 and f"icub_tool, format {FORMAT_VERSION}, {n} episodes in 1 files" in out
    for topic, schema in [
        ("/camera/image", "foxglove.RawImage"),  # the default image_format
        ("/camera/calibration", "foxglove.CameraCalibration"),
        ("/tf", "foxglove.FrameTransforms"),
        ("/joint_states", "mindseye.JointState"),
        ("/episode", "mindseye.Episode"),
        ("/outcome", "mindseye.Outcome"),
        ("/action", "mindseye.Action"),
        ("/evidence", "mindseye.Evidence"),
    ]:
        assert any(line.split()[:2] == [topic, schema] for line in out.splitlines()), topic
    # every control step of every episode, the settle phase after the movement included (at least the
    # movement's 101 steps, 2 s + 0.02 s, per episode)
    steps = sum(r["n_joint_states"] for r in Dataset(tmp_path / "data" / "icub_tool").rows)
    assert steps >= n * 101 and f"{'/joint_states':<20} {'mindseye.JointState':<28} {steps:>8}" in out
    rows = Dataset(tmp_path / "data" / "icub_tool").rows
    lengths = [(r["end_ns"] - r["start_ns"]) / 1e9 for r in rows]
    assert 2.0 <= min(lengths) <= max(lengths) <= 4.0 + 1e-6  # the movement's 2 s, then at most 2 s to come to rest
    assert "time span:" in out and f"episode length: {min(lengths):.2f}-{max(lengths):.2f} s" in out
    assert "icub_tool individual 0 babbling:" in out
    assert "individual 0 detects [pull,touch]:" in out
    assert "visual event detection vs ground truth (agreement):" in out and "  babbling: " in out


@pytest.mark.slow
def test_inspect_a_damaged_dataset_is_one_line_exit_1(write_config, tmp_path, capsys):
    path = str(write_config({"data_dir": str(tmp_path / "data")}))
    assert main(["collect", "--config", path, *TINY]) == 0
    root = tmp_path / "data" / "icub_tool"
    info = json.loads((root / "info.json").read_text())
    (root / "info.json").write_text(json.dumps(info | {"format_version": 99}))
    capsys.readouterr()
    assert main(["inspect", str(root)]) == 1
    assert capsys.readouterr().err == f"mindseye: {root}: dataset format 99; this mindseye reads format {FORMAT_VERSION}\n"
    (root / "info.json").write_text(json.dumps(info))
    shard = root / "infant-000-0000.mcap"
    shard.write_bytes(shard.read_bytes()[:1000])
    assert main(["inspect", str(root)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"mindseye: {shard}: corrupt or truncated MCAP file")
    assert main(["inspect", str(tmp_path / "missing")]) == 1


def test_config_keys_list_every_leaf_of_the_resolved_yaml_with_its_range(write_config, tmp_path, capsys):
    import yaml

    assert main(["config", "--keys", "--config", str(write_config({"seed": 7}))]) == 0
    lines = capsys.readouterr().out.splitlines()
    keys = {line.split(": ", 1)[0]: line.split(": ", 1)[1] for line in lines}

    def leaves(tree, prefix=""):
        for k, v in tree.items():
            if isinstance(v, dict) and v:
                yield from leaves(v, f"{prefix}{k}.")
            else:
                yield f"{prefix}{k}", v

    capsys.readouterr()
    assert main(["config", "--config", str(write_config({"seed": 7}))]) == 0
    resolved = dict(leaves(yaml.safe_load(capsys.readouterr().out)))
    # every key, and nothing else; a mapping of names (collect.fetch_sort.goals) is one key
    owner = {leaf: next(k for k in keys if leaf == k or leaf.startswith(k + ".")) for leaf in resolved}
    assert set(owner.values()) == set(keys)
    for leaf, value in resolved.items():
        if owner[leaf] == leaf:
            assert keys[leaf].endswith(f"(here {json.dumps(value)})"), leaf
    assert keys["collect.fetch_sort.goals"].startswith("a mapping of names to one of 'left', 'right' ")
    assert keys["seed"] == "an integer >= 0 (here 7)"
    assert keys["collect.workers"].startswith("an integer >= 1 and <= 64 ")
    assert keys["collect.image_format"].startswith("one of 'png', 'raw' ")


@pytest.mark.parametrize(("argv", "name"), [(["import", "lerobot", "SRC"], "../escape"), (["export", "lerobot"], "/abs")])
def test_a_dataset_name_that_would_leave_data_dir_is_refused_before_anything(argv, name, tmp_path):
    args = [*argv, name] + (["out"] if argv[0] == "export" else [])
    out = _mindseye(*args, "--set", f"data_dir={tmp_path / 'data'}", cwd=tmp_path)
    assert (out.returncode, out.stderr) == (2, f"mindseye: NAME: {name!r} is not a plain folder name under data_dir\n")
    assert list(tmp_path.iterdir()) == []  # no data_dir, no out, nothing outside


def test_quiet_prints_no_progress_lines_and_verbose_more(write_config, tmp_path):
    cfg = str(write_config({"data_dir": str(tmp_path / "data")}))
    quiet = _mindseye("collect", "-q", "--config", cfg, *TINY)
    assert quiet.returncode == 0 and quiet.stderr == "", quiet.stderr
    assert "collect: dataset written to" in quiet.stdout
    loud = _mindseye("inspect", "-v", str(tmp_path / "data" / "icub_tool"))
    assert loud.returncode == 0
    normal = _mindseye("collect", "--config", cfg, *TINY, "--set", "seed=1")
    assert "collect icub_tool:" in normal.stderr  # the progress lines a quiet run leaves out


@pytest.mark.parametrize("brk", ["\n", "\r", "\x0b", "\x0c", "\x1c", "\x85", "\u2028"])
def test_a_problem_quoting_a_line_break_is_still_one_line(monkeypatch, capsys, brk):
    def fail(*_args, **_kwargs):
        raise DatasetError(f"a foreign file's text: a{brk}b")

    monkeypatch.setattr(cli, "_stage", fail)
    assert main(["learn"]) == 1
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and err.startswith("mindseye: a foreign file's text: a") and err.endswith("b\n")
