"""Foreign input, fuzzed (Hypothesis): mutated LeRobot info.json and tables, mutated and truncated
MCAP shards and index files of a dataset, mutated pipeline.yaml. Every case ends with exit 0, 1 or
2 and, when not 0, one line on stderr; no traceback; nothing written outside data_dir and nothing
already written changed. ``test_fuzz_*`` run a bounded, fixed set of cases (``MINDSEYE_FUZZ_CASES``, 40 a target);
``test_campaign_*``, under the slow marker, five times as many new ones (docs/operations.md has
what they found)."""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from support import REPO

from mindseye.cli import main
from mindseye.dataset.generic import GenericWriter, MapChannel

FUZZ_CASES = int(os.environ.get("MINDSEYE_FUZZ_CASES", "40"))
# the fast loop's cases are the same every run (derandomize)
SETTINGS = settings(
    max_examples=FUZZ_CASES,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
# the campaign under the slow marker: five times the cases, new ones every run
CAMPAIGN = settings(SETTINGS, max_examples=5 * FUZZ_CASES, derandomize=False)


def _fuzz(**strategies):
    """Two tests of one case body: ``test_fuzz_<name>`` (CI's cases) and, under the slow marker,
    ``test_campaign_<name>`` (five times as many, drawn anew), registered in this module."""

    def make(body):
        name = body.__name__.lstrip("_")
        globals()[f"test_fuzz_{name}"] = SETTINGS(given(**strategies)(body))
        globals()[f"test_campaign_{name}"] = pytest.mark.slow(CAMPAIGN(given(**strategies)(body)))
        return body

    return make


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**40), 2**40) | st.floats(allow_nan=True) | st.text(max_size=12),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=8,
)


def _run(*argv: str) -> tuple[int, str]:
    """The command in this process: its exit code and stderr (an uncaught exception fails the test)."""
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        code = main(list(argv))
    return code, err.getvalue()


def _one_line_or_none(code: int, err: str) -> None:
    """Exit 0, 1 or 2; on failure every line of stderr one of mindseye's own (a line per problem)."""
    assert code in (0, 1, 2), (code, err)
    lines = [line for line in err.splitlines() if line.strip()]
    if code:
        assert lines and all(line.startswith("mindseye") for line in lines), err
    assert "Traceback" not in err


def _tree(root: Path) -> dict[str, str]:
    """Every file under ``root`` and its digest."""
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(root.rglob("*")) if p.is_file()}


def _config(folder: Path, data_dir: Path) -> str:
    path = folder / "pipeline.yaml"
    path.write_text((REPO / "pipeline.yaml").read_text().replace("data_dir: data", f"data_dir: {data_dir}", 1))
    return str(path)


# --- a LeRobot folder ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def lerobot_src(tmp_path_factory):
    import importlib.util

    # the hand-written LeRobot folder of the importer's own tests
    spec = importlib.util.spec_from_file_location("lerobot_tests", REPO / "tests" / "interop" / "test_lerobot_import.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.write_lerobot(tmp_path_factory.mktemp("lerobot") / "so100", n=4)


def _import_case(tmp_path: Path, src: Path) -> None:
    work = tmp_path / "case"
    shutil.rmtree(work, ignore_errors=True)
    data = work / "data"
    data.mkdir(parents=True)
    (data / "kept.txt").write_text("written before")
    before = _tree(work)
    code, err = _run("import", "lerobot", str(src), "x", "--config", _config(work, data), "--channel", "cube=40-85")
    _one_line_or_none(code, err)
    after = _tree(work)
    assert {k: v for k, v in after.items() if k in before} == before  # nothing already written changed
    assert all(k.startswith("data/") or k == "pipeline.yaml" for k in after)  # nothing outside data_dir
    if code:
        assert not any(k.startswith("data/x") for k in after)  # a failed import leaves no dataset


def _copy(src: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "src"
    shutil.rmtree(dst, ignore_errors=True)
    shutil.copytree(src, dst)
    return dst


@_fuzz(key=st.sampled_from(["features", "fps", "codebase_version", "splits", "video_path", "data_path", "robot_type", "*"]),
       value=json_values)  # fmt: skip
def _lerobot_info_json(lerobot_src, tmp_path, key, value):
    src = _copy(lerobot_src, tmp_path)
    info = json.loads((src / "meta" / "info.json").read_text())
    info = value if key == "*" else info | {key: value}
    (src / "meta" / "info.json").write_text(json.dumps(info))
    _import_case(tmp_path, src)


@_fuzz(
    table=st.sampled_from(["meta/episodes/chunk-000/file-000.parquet", "data/chunk-000/file-000.parquet", "meta/tasks.parquet"]),
    column=st.integers(0, 20),
    value=st.none() | st.integers(-5, 10**6) | st.text(max_size=6) | st.floats(allow_nan=True),
    drop=st.booleans(),
)
def _lerobot_tables(lerobot_src, tmp_path, table, column, value, drop):
    src = _copy(lerobot_src, tmp_path)
    path = src / table
    t = pq.read_table(path)
    name = t.column_names[column % t.num_columns]
    if drop:
        t = t.drop([name])
    else:
        t = t.set_column(t.column_names.index(name), name, pa.array([value] * t.num_rows))
    pq.write_table(t, path)
    _import_case(tmp_path, src)


# --- a dataset's MCAP shards and index ----------------------------------------------------------
@pytest.fixture(scope="module")
def dataset_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("generic") / "blobs"
    rng = np.random.default_rng(0)
    with GenericWriter(root, [MapChannel("blob", hue=(172, 8))]) as w:
        for k in range(8):
            img0, img1 = np.full((24, 32, 3), 200, np.uint8), np.full((24, 32, 3), 200, np.uint8)
            c = int(rng.integers(0, 20))
            img0[8:14, c : c + 6], img1[8:14, c + 4 : c + 10] = (220, 20, 20), (220, 20, 20)
            w.add(img0, img1, "right", task="right", split="train" if k < 6 else "test")
    return root


def _dataset_case(tmp_path: Path, root: Path) -> None:
    before = _tree(root)
    for argv in (["inspect", str(root)], ["inspect", "--check", str(root)]):
        code, err = _run(*argv)
        _one_line_or_none(code, err)  # (--check: a line per problem)
        assert code in (0, 1)
    data = root.parent
    code, err = _run("learn", "--config", _config(tmp_path, data), "--set", f"learn.datasets=[{root.name}]",
                     "--set", "learn.workers=1", "--set", "learn.models=fuzzmodels", "-q")  # fmt: skip
    _one_line_or_none(code, err)
    assert _tree(root) == before  # the readers changed nothing of the dataset
    shutil.rmtree(data / "fuzzmodels", ignore_errors=True)


@_fuzz(data=st.data())
def _mcap_shards_flipped_and_truncated(dataset_root, tmp_path, data):
    root = tmp_path / "d" / "blobs"
    shutil.rmtree(root.parent, ignore_errors=True)
    shutil.copytree(dataset_root, root)
    shard = sorted(root.glob("*.mcap"))[0]
    raw = bytearray(shard.read_bytes())
    if data.draw(st.booleans(), label="truncate"):
        raw = raw[: data.draw(st.integers(0, len(raw) - 1), label="at")]
    else:
        for _ in range(data.draw(st.integers(1, 8), label="flips")):
            i = data.draw(st.integers(0, len(raw) - 1), label="byte")
            raw[i] ^= data.draw(st.integers(1, 255), label="mask")
    shard.write_bytes(bytes(raw))
    _dataset_case(tmp_path, root)


@_fuzz(data=st.data())
def _index_and_info(dataset_root, tmp_path, data):
    root = tmp_path / "d" / "blobs"
    shutil.rmtree(root.parent, ignore_errors=True)
    shutil.copytree(dataset_root, root)
    target = data.draw(st.sampled_from(["index.parquet", "info.json"]), label="file")
    path = root / target
    if target == "info.json":
        info = json.loads(path.read_text())
        key = data.draw(st.sampled_from([*info, "*"]), label="key")
        value = data.draw(json_values, label="value")
        path.write_text(json.dumps(value if key == "*" else info | {key: value}))
    elif data.draw(st.booleans(), label="bytes"):
        raw = bytearray(path.read_bytes())
        raw = raw[: data.draw(st.integers(0, len(raw) - 1), label="at")]
        path.write_bytes(bytes(raw))
    else:
        t = pq.read_table(path)
        name = data.draw(st.sampled_from(t.column_names), label="column")
        value = data.draw(st.none() | st.integers(-3, 10**9) | st.text(max_size=8), label="value")
        pq.write_table(t.set_column(t.column_names.index(name), name, pa.array([value] * t.num_rows)), path)
    _dataset_case(tmp_path, root)


# --- pipeline.yaml -----------------------------------------------------------------------------
@_fuzz(data=st.data())
def _pipeline_yaml(tmp_path, data):
    lines = (REPO / "pipeline.yaml").read_text().splitlines()
    i = data.draw(st.integers(0, len(lines) - 1), label="line")
    how = data.draw(st.sampled_from(["value", "delete", "indent", "garbage"]), label="how")
    if how == "value" and ":" in lines[i]:
        key = lines[i].split(":", 1)[0]
        lines[i] = f"{key}: {json.dumps(data.draw(json_values, label='value'))}"
    elif how == "delete":
        del lines[i]
    elif how == "indent":
        lines[i] = "   " + lines[i]
    else:
        lines[i] = data.draw(st.text(max_size=20), label="text")
    path = tmp_path / "pipeline.yaml"
    path.write_text("\n".join(lines) + "\n")
    code, err = _run("config", "--config", str(path), "--set", f"data_dir={tmp_path / 'data'}")
    _one_line_or_none(code, err)
    assert code in (0, 2) and not (tmp_path / "data").exists()


def test_every_byte_of_a_shards_summary_section_flipped_is_one_dataset_error(dataset_root, tmp_path):
    """Exhaustive, not drawn: the MCAP summary section has no CRC the reader checks, so each of its
    bytes is flipped in turn (the campaign found a channel naming a schema it lacks: a KeyError)."""
    import struct

    from mindseye.dataset.inspection import summarize
    from mindseye.errors import DatasetError

    root = tmp_path / "blobs"
    shutil.copytree(dataset_root, root)
    shard = sorted(root.glob("*.mcap"))[0]
    clean = shard.read_bytes()
    footer = len(clean) - 8 - 29  # the footer record (opcode, length, summary start, offset start, crc), then the magic
    assert clean[footer] == 0x02
    (summary_start,) = struct.unpack_from("<Q", clean, footer + 9)
    assert 0 < summary_start < footer
    for i in range(summary_start, footer):
        raw = bytearray(clean)
        raw[i] ^= 0x01
        shard.write_bytes(bytes(raw))
        try:
            summarize(root)
        except DatasetError as exc:
            assert "\n" not in str(exc)
    shard.write_bytes(clean)
