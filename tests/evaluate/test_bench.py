"""mindseye bench: each figure is ours next to its bare baseline, from the same run."""

from __future__ import annotations

import json
import math

from evaluate.cli import main


def test_bench_reports_side_by_side_ratios(write_config, tmp_path, capsys):
    path = str(write_config())
    out_json = tmp_path / "bench.json"
    code = main(
        [
            "bench",
            "--config",
            path,
            "--json",
            str(out_json),
            "--set",
            "bench.repeats=1",
            "--set",
            "bench.physics_steps=200",
            "--set",
            "bench.renders=2",
            "--set",
            "bench.messages=5",
            "--set",
            "collect.icub_tool.image_width=64",
            "--set",
            "collect.icub_tool.image_height=48",
        ]
    )
    assert code == 0
    rows = json.loads(out_json.read_text())
    assert [r["name"] for r in rows] == ["icub_tool physics", "icub_tool render", "MCAP write (PNG images)"]
    for r in rows:
        assert r["ours"] > 0 and r["bare"] > 0 and math.isclose(r["ratio"], r["ours"] / r["bare"])
    text = capsys.readouterr().out
    assert text.splitlines()[0].split() == ["benchmark", "ours", "bare", "ours/bare"]
    assert "steps/s" in text and "frames/s" in text and "MB/s" in text
