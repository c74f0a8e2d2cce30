"""Shared fixtures: the iCub scene at two image sizes (built once per session) and a config writer."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from support import REPO

import mindseye  # noqa: F401  (defaults MUJOCO_GL to egl before any test imports mujoco)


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
