"""What a user counts on in learn and evaluate: damaged files named, the rest done, restarts that
skip what was finished, the same results whatever the workers, no path outside data_dir."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from mcap.reader import make_reader
from support import small_pipeline

from mindseye.cli import main
from mindseye.dataset.reader import Dataset
from mindseye.dataset.tables import write_index
from mindseye.evaluate import stage as evaluate_stage
from mindseye.learn.transitions import icub_transitions

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """A small collection of both scenes and its models (kept pristine: tests work on copies)."""
    extra = {"collect.fetch_sort.test_positions": 2, "learn.planning.cycles_converged": 20}
    return small_pipeline(tmp_path_factory.mktemp("reliable"), ["collect", "learn"], main, extra)


@pytest.fixture
def copy(base, tmp_path):
    data, _, sets = base
    shutil.copytree(data, tmp_path / "data")
    path = tmp_path / "pipeline.yaml"
    path.write_text(f"data_dir: {tmp_path / 'data'}\n")
    return tmp_path / "data", str(path), sets


def _shard(data, scene="icub_tool"):
    return sorted((data / scene).glob("*.mcap"))[0]


def test_learn_names_a_truncated_shard_and_learns_the_rest(copy, capsys):
    data, path, sets = copy
    shard = _shard(data)
    shard.write_bytes(shard.read_bytes()[:1000])
    shutil.rmtree(data / "models")
    assert main(["learn", "--config", path, *sets]) == 1
    err = capsys.readouterr().err
    assert f"{shard}: truncated MCAP file" in err or f"{shard}: corrupt or truncated MCAP file" in err
    assert "mindseye learn: 1 problem (above); the rest was done and written" in err
    assert err.count("truncated MCAP file") == 1  # printed once
    assert (data / "models" / "fetch_sort" / "robot-000" / "card.json").is_file()  # the other dataset was learned


def test_evaluate_with_nothing_it_can_evaluate_writes_nothing_and_says_so(copy, capsys):
    data, path, sets = copy
    shutil.rmtree(data / "models")
    assert main(["evaluate", "--config", path, *sets]) == 1
    err = capsys.readouterr().err
    assert "mindseye evaluate: 2 problems (above); nothing was done" in err
    assert not (data / "results").exists() or not any((data / "results").iterdir())


def test_an_unwritable_data_dir_is_one_line_exit_1(copy, capsys):
    _, path, sets = copy
    assert main(["collect", "--config", path, *sets, "--set", "data_dir=/proc/nope"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("mindseye: ") and "Traceback" not in err


def _a_chunk_learn_reads(data: Path) -> tuple[Path, int]:
    """An iCub shard and the middle of a chunk holding an experience episode (learn reads those,
    not the babbling ones: bytes flipped elsewhere would go unread, so unnoticed)."""
    ds = Dataset(data / "icub_tool")
    row = next(r for r in ds.rows if r["phase"] == "experience" and not r["failed"])
    shard = data / "icub_tool" / row["file"]
    with open(shard, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    chunk = next(c for c in chunks if c.message_start_time <= row["end_ns"] and c.message_end_time >= row["start_ns"])
    return shard, chunk.chunk_start_offset + chunk.chunk_length // 2


def test_learn_names_a_shard_with_flipped_bytes(copy, capsys):
    data, path, sets = copy
    shard, middle = _a_chunk_learn_reads(data)
    raw = bytearray(shard.read_bytes())
    raw[middle : middle + 64] = bytes(b ^ 0xFF for b in raw[middle : middle + 64])
    shard.write_bytes(bytes(raw))
    shutil.rmtree(data / "models")
    assert main(["learn", "--config", path, *sets]) == 1
    err = capsys.readouterr().err
    assert f"mindseye: icub_tool individual 0: {shard}: corrupt" in err


def test_strict_stops_at_the_first_problem(copy, capsys):
    data, path, sets = copy
    (data / "icub_tool" / "index.parquet").write_bytes(b"not parquet")
    shutil.rmtree(data / "models")
    assert main(["learn", "--config", path, *sets, "--strict"]) == 1
    assert "unreadable Parquet index" in capsys.readouterr().err
    assert not (data / "models" / "fetch_sort").exists()  # it stopped before the next dataset


def test_a_damaged_index_and_a_missing_shard_are_named_and_the_other_dataset_goes_on(copy, capsys):
    data, path, sets = copy
    (data / "icub_tool" / "index.parquet").write_bytes(b"not parquet")
    missing = _shard(data, "fetch_sort")
    missing.unlink()
    shutil.rmtree(data / "models")
    assert main(["learn", "--config", path, *sets]) == 1
    err = capsys.readouterr().err
    assert f"dataset icub_tool: {data / 'icub_tool' / 'index.parquet'}: unreadable Parquet index" in err
    assert f"{missing}: MCAP file listed in the index is missing" in err


def test_a_learn_started_again_keeps_the_models_it_finished(copy, capsys):
    data, path, sets = copy
    card = data / "models" / "icub_tool" / "infant-000" / "card.json"
    before = card.stat().st_mtime_ns
    shutil.rmtree(data / "models" / "fetch_sort")  # as if it was killed before the Fetch
    assert main(["learn", "--config", path, *sets]) == 0
    out = capsys.readouterr().out
    n_icub = len(list((data / "models" / "icub_tool").iterdir()))
    assert f"learn: 1 models learned, {n_icub} up to date and kept" in out
    assert card.stat().st_mtime_ns == before


def test_evaluate_refuses_a_model_of_another_dataset_by_name_and_goes_on(copy, capsys, monkeypatch):
    data, path, sets = copy
    card = data / "models" / "icub_tool" / "infant-000" / "card.json"
    c = json.loads(card.read_text())
    c["index_sha256"] = "0" * 64
    card.write_text(json.dumps(c))
    real, pools = evaluate_stage.run_tasks, []

    def run_tasks(fn, tasks, *args):
        pools.append([t.dataset for t in tasks])
        return real(fn, tasks, *args)

    monkeypatch.setattr(evaluate_stage, "run_tasks", run_tasks)
    assert main(["evaluate", "--config", path, *sets]) == 1
    err = capsys.readouterr().err
    assert f"{card.parent}: the model card names another dataset" in err
    partial = data / "results" / "default.partial"
    rows = pq.read_table(partial / "results.parquet").to_pylist()
    assert {r["experiment"] for r in rows} == {"sorting"}  # the Fetch was evaluated all the same
    # both datasets' tasks in one pool, the iCub's first: a core its last task leaves idle takes the Fetch's
    assert len(pools) == 1
    assert pools[0] == ["icub_tool"] * pools[0].count("icub_tool") + ["fetch_sort"] * pools[0].count("fetch_sort")
    assert set(pools[0]) == {"icub_tool", "fetch_sort"}


def test_an_evaluation_killed_after_one_task_reruns_only_the_others(copy, monkeypatch):
    data, path, sets = copy
    # one worker, so the order of the tasks is known; no learning curves or replays (three evaluations)
    sets = [*sets, "--set", "evaluate.workers=1", "--set", "evaluate.curves=false", "--set", "evaluate.replays=0"]
    real, calls = evaluate_stage._run, []

    def dies_on_the_fetch(task):
        if task.scene == "fetch_sort":
            raise KeyboardInterrupt
        calls.append(task.scene)
        return real(task)

    monkeypatch.setattr(evaluate_stage, "_run", dies_on_the_fetch)
    assert main(["evaluate", "--config", path, *sets]) == 130
    assert calls == ["icub_tool"]
    saved = data / "results" / "default.partial" / "tasks"
    assert [p.name for p in sorted(saved.glob("*.json"))] == ["icub_tool-000.json"]
    monkeypatch.setattr(evaluate_stage, "_run", lambda task: (calls.append(task.scene), real(task))[1])
    assert main(["evaluate", "--config", path, *sets]) == 0
    assert calls == ["icub_tool", "fetch_sort"]  # the iCub task was not run again
    resumed = pq.read_table(data / "results" / "default" / "results.parquet")
    assert main(["evaluate", "--config", path, *sets, "--set", "evaluate.run=clean"]) == 0
    assert pq.read_table(data / "results" / "clean" / "results.parquet").equals(resumed)


def test_learned_weights_do_not_depend_on_the_workers(copy):
    data, path, sets = copy
    assert main(["learn", "--config", path, *sets, "--set", "learn.workers=1", "--set", "learn.datasets=[icub_tool]"]) == 0
    one = {p.parent.name: p.read_bytes() for p in (data / "models" / "icub_tool").glob("*/weights.npz")}
    shutil.rmtree(data / "models" / "icub_tool")
    assert main(["learn", "--config", path, *sets, "--set", "learn.workers=2", "--set", "learn.datasets=[icub_tool]"]) == 0
    two = {p.parent.name: p.read_bytes() for p in (data / "models" / "icub_tool").glob("*/weights.npz")}
    assert one == two and len(one) == 2


def test_a_failed_rollout_never_reaches_the_learned_weights(copy):
    data, _, _ = copy
    ds = Dataset(data / "icub_tool")
    rows = ds.rows
    victim = next(r for r in rows if r["phase"] == "experience" and r["chain_parent"] == -1)
    victim.update(failed=True, outcome="failed", error="injected: the physics diverged")
    write_index(ds.root, rows, "icub_tool")
    tr = icub_transitions(Dataset(data / "icub_tool"), victim["individual"], 32, 24)
    assert victim["episode_id"] not in set(tr.episode_id) and len(tr) > 0
    chained = [r["episode_id"] for r in rows if r["chain_parent"] == victim["episode_id"]]
    assert set(chained) <= set(tr.episode_id)  # its chained episodes are their own evidence


def test_no_dataset_or_run_name_reaches_outside_data_dir(copy, capsys):
    _, path, sets = copy
    assert main(["learn", "--config", path, *sets, "--set", 'learn.datasets=["../elsewhere"]']) == 2
    assert "learn.datasets: '../elsewhere' is not a plain folder name under data_dir" in capsys.readouterr().err
    assert main(["evaluate", "--config", path, *sets, "--set", "evaluate.run=/tmp/x"]) == 2
    assert "evaluate.run: '/tmp/x' is not a plain folder name under data_dir" in capsys.readouterr().err


_MAGIC = {
    ".mcap": b"\x89MCAP0\r\n",
    ".parquet": b"PAR1",
    ".npz": b"PK\x03\x04",  # a zip of .npy arrays, read above without pickles
    ".png": b"\x89PNG\r\n\x1a\n",
    ".rrd": b"RRF2",
}


def known_format(path) -> bool:
    """Whether ``path`` is a file of a format the project writes, judged by its bytes: the magic of
    a binary format (both ends of a Parquet file), or UTF-8 text that parses (JSON, a YAML mapping)
    or reads (Markdown, a lock's process id) for the text ones; and never a whole pickle of any
    protocol (its opcodes parsed, not run: protocol 0 is text)."""
    import pickletools
    import warnings

    import yaml

    raw = path.read_bytes()
    try:
        with warnings.catch_warnings():  # pickletools warns about the escapes of non-pickles
            warnings.simplefilter("ignore")
            list(pickletools.genops(raw))
        return False  # it parses as a pickle to its STOP opcode
    except Exception:  # noqa: BLE001 (any failure to parse: not a pickle)
        pass
    if path.suffix in _MAGIC:
        return raw.startswith(_MAGIC[path.suffix]) and (path.suffix != ".parquet" or raw.endswith(b"PAR1"))
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        return False
    if path.suffix == ".json":
        try:
            json.loads(text)
        except ValueError:
            return False
        return True
    if path.suffix == ".lock":
        return text == "" or text.strip().isdigit()
    if path.suffix == ".yaml":
        try:
            return isinstance(yaml.safe_load(text), dict)
        except yaml.YAMLError:
            return False
    return path.suffix == ".md" and "\x00" not in text


def test_known_format_tells_a_pickle_of_every_protocol_from_the_files_we_write(tmp_path):
    import pickle

    for protocol in range(pickle.HIGHEST_PROTOCOL + 1):
        for suffix in (".npz", ".json", ".parquet", ".yaml", ".mcap", ".lock"):
            path = tmp_path / f"p{protocol}{suffix}"
            path.write_bytes(pickle.dumps({"a": [1, 2]}, protocol=protocol))
            assert not known_format(path), (protocol, suffix)
    (tmp_path / "ok.json").write_text('{"a": 1}')
    (tmp_path / "ok.lock").write_text("123\n")
    assert known_format(tmp_path / "ok.json") and known_format(tmp_path / "ok.lock")


def test_no_file_the_project_reads_or_writes_is_a_pickle(copy):
    data, path, sets = copy
    assert main(["evaluate", "--config", path, *sets]) == 0
    for npz in data.rglob("*.npz"):
        with np.load(npz, allow_pickle=False) as z:  # raises on an object array
            assert all(z[k].dtype != object for k in z.files)
    for p in data.rglob("*"):
        if p.is_file():  # every file is of a known format by its magic bytes: none can be a pickle
            assert known_format(p), p
