"""Shared fixtures: a small-image iCub scene (built once per session) and config-file helpers."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

import mindseye  # noqa: F401  (defaults MUJOCO_GL to egl before any test imports mujoco)

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def small_scene():
    """The real iCub tool-use scene at 80x60 pixels (building it loads the URDF and 37 meshes)."""
    from mindseye.collect.sim.icub_tool import ICubToolScene
    from mindseye.config.collect import ICubToolSceneConfig

    scene = ICubToolScene(ICubToolSceneConfig(image_width=80, image_height=60))
    yield scene
    scene.close()


@pytest.fixture(scope="session")
def full_scene():
    """The scene at the paper's 320x240, for the perception tests that need real image detail."""
    from mindseye.collect.sim.icub_tool import ICubToolScene

    scene = ICubToolScene()
    yield scene
    scene.close()


@pytest.fixture
def write_config(tmp_path):
    """Write a pipeline.yaml into tmp_path: the repository's file, with sections replaced."""

    def write(overrides: dict | None = None, text: str | None = None) -> Path:
        path = tmp_path / "pipeline.yaml"
        if text is None:
            tree = yaml.safe_load((REPO / "pipeline.yaml").read_text())
            for key, value in (overrides or {}).items():
                node = tree
                *parents, last = key.split(".")
                for p in parents:
                    node = node.setdefault(p, {})
                node[last] = value
            text = yaml.safe_dump(tree, sort_keys=False)
        path.write_text(text)
        return path

    return write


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
