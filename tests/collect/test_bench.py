"""mindseye bench: each figure is ours next to its bare baseline, from the same run."""

from __future__ import annotations

import json
import math

import pytest

from mindseye.cli import main

pytestmark = pytest.mark.slow


def test_bench_reports_side_by_side_ratios(write_config, tmp_path, capsys):
    path = str(write_config())
    out_json = tmp_path / "bench.json"
    tiny = [
        "bench.repeats=1",
        "bench.physics_steps=200",
        "bench.renders=2",
        "bench.rollouts=1",
        "bench.scaling_rollouts=1",
        "bench.learn_episodes=5",
        "collect.icub_tool.image_width=48",
        "collect.icub_tool.image_height=36",
        "collect.exploration.experience_depth=1",
        "collect.scenes=[icub_tool]",
    ]
    code = main(["bench", "--config", path, "--json", str(out_json), *[a for t in tiny for a in ("--set", t)]])
    assert code == 0
    report = json.loads(out_json.read_text())
    names = [r["name"] for r in report["rows"]]
    first_words = ["icub_tool", "icub_tool", "babbling", "experience", "settle", "fetch_sort", "fetch_action"]
    assert [n.split()[0] for n in names] == first_words
    assert names[2] == "babbling rollouts (2 frames, settle included)" and names[3].endswith("frames, settle included)")
    assert int(names[3].split("(")[1].split()[0]) >= 16  # 10 Hz over the 1.5 s movement, and its settle
    for r in report["rows"]:
        assert r["ours"] > 0 and r["bare"] > 0 and math.isclose(r["ratio"], r["ours"] / r["bare"])
    assert [(s["infants"], s["workers"]) for s in report["scaling"]] == [(1, 1), (2, 1), (2, 2), (4, 2)]
    assert all(s["seconds"] > 0 for s in report["scaling"])
    assert sorted(report["ik_ms"]) == sorted(["PC", "PL", "PR", "AC", "AL", "AR", "ML", "MR"])
    assert all(0 < t < 1000 for t in report["ik_ms"].values())
    assert 0 < report["bytes_per_image"]["raw"] < 1 and 0 < report["bytes_per_image"]["png"] < 1
    memory = report["worker_memory"]
    assert [m["babbling_budget"] for m in memory] == [1, 4] and all(m["peak_rss_mib"] > 50 for m in memory)
    assert memory[1]["episodes"] > memory[0]["episodes"]
    learn = report["learn"]
    assert learn["models"] >= 1 and learn["s_per_model"] > 0 and learn["s_per_1000_transitions"] > 0
    assert learn["peak_rss_mib_1x"] > 50 and learn["peak_ratio_4x_1x"] > 0
    text = capsys.readouterr().out
    assert text.splitlines()[0].split() == ["benchmark", "ours", "bare", "ours/bare"]
    assert "steps/s" in text and "actions/s" in text and "frames/s" in text and "rollouts/s" in text and "bytes per image" in text
    assert "collect scaling" in text and "IK solve from Init" in text and "learn:" in text


TINY_ROLLOUTS = [
    "bench.repeats=1",
    "bench.rollouts=2",
    "collect.icub_tool.image_width=48",
    "collect.icub_tool.image_height=36",
]


def test_bench_ceiling_switches_parts_off_and_back_on(write_config, tmp_path, capsys):
    import mindseye.collect.exploration.icub_tool as exploration
    from mindseye.collect.bench import CEILING_VARIANTS
    from mindseye.dataset.writer import EpisodeRecorder
    from mindseye.scenes import geometry

    before = (exploration.judge_icub, EpisodeRecorder.image, EpisodeRecorder.steps, EpisodeRecorder.record, geometry._use_native)
    out_json = tmp_path / "ceiling.json"
    args = ["bench", "--ceiling", "--config", str(write_config()), "--json", str(out_json)]
    assert main([*args, *[a for t in TINY_ROLLOUTS for a in ("--set", t)]]) == 0
    table = json.loads(out_json.read_text())["ceiling"]
    assert [v["variant"] for v in table] == [label for label, _ in CEILING_VARIANTS]
    for variant in table:
        assert [r["name"].split()[0] for r in variant["rows"]] == ["babbling", "experience"]
        assert all(r["ours"] > 0 and r["bare"] > 0 and math.isclose(r["ratio"], r["ours"] / r["bare"]) for r in variant["rows"])
    after = (exploration.judge_icub, EpisodeRecorder.image, EpisodeRecorder.steps, EpisodeRecorder.record, geometry._use_native)
    assert after == before  # every part switched back on
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split()[:3] == ["ours,", "with", "..."] and len(lines) == 1 + len(CEILING_VARIANTS)


def test_bench_encoding_measures_every_encoding_on_logged_rollouts(write_config, tmp_path, capsys):
    out_json = tmp_path / "encoding.json"
    args = ["bench", "--encoding", "--config", str(write_config()), "--json", str(out_json)]
    assert main([*args, *[a for t in TINY_ROLLOUTS for a in ("--set", t)]]) == 0
    figures = json.loads(out_json.read_text())["encoding"]
    rows = {(r["compression"], r["level"]): r for r in figures["rows"]}
    assert sorted(rows) == sorted([("zstd", 1), ("zstd", 2), ("zstd", 0), ("zstd", 6), ("lz4", 0), ("none", 0)])
    assert figures["messages"] > 100 and figures["raw_mb"] > 0.1
    # Sizes are deterministic: uncompressed is the messages plus MCAP's records; zstd's levels
    # compress more as they go up, and lz4 less than zstd's fastest.
    assert 1.0 < rows[("none", 0)]["bytes_ratio"] < 1.1
    ratios = [rows[e]["bytes_ratio"] for e in (("zstd", 6), ("zstd", 0), ("zstd", 2), ("zstd", 1), ("lz4", 0))]
    assert ratios == sorted(ratios) and ratios[-1] < 0.6
    assert rows[("none", 0)]["compress_ms_per_mb"] == 0.0
    assert all(r["write_ms_per_mb"] > 0 and r["read_ms_per_mb"] > 0 for r in rows.values())
    assert "chunk encoding (foxglove_sdk" in capsys.readouterr().out


def test_a_zstd_level_needs_zstd_and_the_rust_writer(write_config):
    from mindseye.config.pipeline import load_pipeline

    path = write_config()
    assert load_pipeline(path, overrides=["collect.chunk_level=1"]).config.collect.chunk_level == 1
    for bad in (["collect.chunk_compression=lz4"], ["collect.mcap_library=mcap"]):
        with pytest.raises(ValueError, match="chunk_level: 1 is a zstd level"):
            load_pipeline(path, overrides=["collect.chunk_level=1", *bad])
