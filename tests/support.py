"""Helpers the tests import (``from support import ...``; ``tests/`` is on pytest's pythonpath)."""

from __future__ import annotations

from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def run_collect(tmp: Path, *overrides: str) -> list[Path]:
    """Run the collect stage from a copy of the repository's pipeline.yaml with ``overrides``,
    writing under ``tmp / "data"``; returns the dataset folders."""
    from mindseye.collect.run import collect
    from mindseye.config.pipeline import load_pipeline

    path = tmp / "pipeline.yaml"
    path.write_text((REPO / "pipeline.yaml").read_text())
    loaded = load_pipeline(path, overrides=[f"data_dir={tmp / 'data'}", *overrides])
    cfg = loaded.config
    return collect(cfg.collect, seed=cfg.seed, data_dir=loaded.data_dir, resolved_config=loaded.to_yaml())
