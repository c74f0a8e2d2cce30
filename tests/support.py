"""Helpers the tests import (``from support import ...``; ``tests/`` is on pytest's pythonpath)."""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]


def _block_layout():
    from mindseye.learn.imagined_world import Layout

    return Layout(1, 8, 24)


BLOCK_LAYOUT = _block_layout()  # the imagery tests' map: one channel, 8 x 24 cells


def run_collect(tmp: Path, *overrides: str) -> list[Path]:
    """Run the collect stage from a copy of the repository's pipeline.yaml with ``overrides``,
    writing under ``tmp / "data"``; returns the dataset folders."""
    from mindseye.collect.stage import collect
    from mindseye.config.pipeline import load_pipeline

    path = tmp / "pipeline.yaml"
    path.write_text((REPO / "pipeline.yaml").read_text())
    loaded = load_pipeline(path, overrides=[f"data_dir={tmp / 'data'}", *overrides])
    return collect(loaded)


# A small real collection of both scenes (80x60 images, one explored infant of 2 and 3 events, one
# robot with a few sequences and test tasks), for the tests that run the stages end to end.
SMALL: dict[str, Any] = {
    "collect.icub_tool.image_width": 80,
    "collect.icub_tool.image_height": 60,
    "collect.infants.n_events": [2, 3],
    "collect.infants.explored": 1,
    "collect.exploration.babbling_rollouts": 40,
    "collect.exploration.experience_repeats": 2,
    "collect.pibb.max_updates": 2,
    "collect.fetch_sort.scene.image_width": 80,
    "collect.fetch_sort.scene.image_height": 60,
    "collect.fetch_sort.exhaustive_depth": 1,
    "collect.fetch_sort.random_sequences": 1,
    "collect.fetch_sort.random_length": 2,
    "collect.fetch_sort.test_positions": 1,
    "learn.planning.cycles_h2": [2],
}


def small_pipeline(
    root: Path, commands: list[str], main: Callable[[list[str]], int], extra: Mapping[str, Any] | None = None
) -> tuple[Path, Path, list[str]]:
    """Write a pipeline.yaml under ``root`` and run ``commands`` (e.g. ``["collect", "learn"]``) with
    :data:`SMALL` and ``extra`` (dotted keys) as ``--set`` overrides; returns the data folder, the
    config path and the overrides."""
    path = root / "pipeline.yaml"
    path.write_text(f"data_dir: {root / 'data'}\n")
    values = {**SMALL, **(extra or {})}
    sets = [a for k, v in values.items() for a in ("--set", f"{k}={json.dumps(v)}")]
    for command in commands:
        assert main([command, "--config", str(path), *sets]) == 0
    return root / "data", path, sets


def chain_imagery():
    """A 1x1x3 "map" (the toy at cell 0, 1 or 2) whose imagery knows that action 0 moves the toy one
    cell on and action 1 does nothing: (layout, the three cells' situations, the imagery)."""
    import numpy as np

    from mindseye.config.learn import ImageryConfig
    from mindseye.learn.imagery import SituatedImagery
    from mindseye.learn.imagined_world import Layout

    cells = np.eye(3)
    im = SituatedImagery(2, Layout(1, 1, 3), ImageryConfig(eta=1.0, winner_activation=1.0))
    for s in range(3):
        im.update(cells[s], 0, cells[min(s + 1, 2)])
        im.update(cells[s], 1, cells[s])
    return Layout(1, 1, 3), cells, im


def block(col: int, row: int = 3, width: int = 2):
    """A situation of BLOCK_LAYOUT (one 8x24 channel): a 2-row block of ``width`` cells whose left
    edge is at column ``col``."""
    import numpy as np

    plane = np.zeros((BLOCK_LAYOUT.height, BLOCK_LAYOUT.width))
    plane[row : row + 2, col : col + width] = 1.0
    return BLOCK_LAYOUT.pack(plane[None])


def blueprint_views(path, store) -> list[tuple[str, str, list[str]]]:
    """The views of one blueprint store of an .rrd: (class, origin, content queries with $origin
    expanded), from Rerun's own reader."""
    from collections import defaultdict

    import rerun as rr

    fields: dict[str, dict] = defaultdict(dict)
    for chunk in rr.chunk.RrdReader(path).stream(store=store):
        for row in chunk.to_record_batch().to_pylist():
            for key, value in row.items():
                if value is not None and key.startswith(("ViewBlueprint:", "ViewContents:")):
                    fields[chunk.entity_path.removesuffix("/ViewContents")][key] = value
    out = []
    for f in fields.values():
        if "ViewBlueprint:space_origin" in f:
            origin = f["ViewBlueprint:space_origin"][0]
            queries = [q.replace("$origin", origin) for q in f.get("ViewContents:query", [])]
            out.append((f["ViewBlueprint:class_identifier"][0], origin, queries))
    return sorted(out)


def blueprint_containers(path, store) -> list[dict]:
    """The containers of one blueprint store of an .rrd: per container its entity and its
    ``ContainerBlueprint`` fields (``container_kind``, ``display_name``, ...), from Rerun's own reader."""
    from collections import defaultdict

    import rerun as rr

    fields: dict[str, dict] = defaultdict(dict)
    for chunk in rr.chunk.RrdReader(path).stream(store=store):
        for row in chunk.to_record_batch().to_pylist():
            for key, value in row.items():
                if value is not None and key.startswith("ContainerBlueprint:"):
                    fields[chunk.entity_path][key.removeprefix("ContainerBlueprint:")] = value
    return [{"entity": e, **f} for e, f in fields.items() if "container_kind" in f]


def query_matches(query: str, entity: str) -> bool:
    """Whether a view content query (``a/b/**`` or an exact path, no leading slash) includes ``entity``."""
    entity = entity.lstrip("/")
    if query.endswith("/**"):
        root = query[: -len("/**")]
        return entity == root or entity.startswith(root + "/")
    return entity == query


def transitions(layout, before, action, after, **fields):
    """A :class:`~mindseye.learn.transitions.Transitions` of ``before``/``action``/``after`` whose
    other fields default to: none held out, every one moved and with its effect, no event, start
    "", no parent, no repeat group, no camera (``fields`` overrides any of them by name)."""
    import numpy as np

    from mindseye.learn.transitions import Transitions

    n = len(action)
    values = {
        "episode_id": np.arange(n),
        "held_out": np.zeros(n, bool),
        "moved": np.ones(n, bool),
        "effect": np.ones(n, bool),
        "event": -np.ones(n, np.int64),
        "start": np.array([""] * n, object),
        "parent_action": -np.ones(n, np.int64),
        "group": np.array([""] * n, object),
        "camera": None,
    }
    values |= {k: (v if k == "camera" else np.asarray(v)) for k, v in fields.items()}
    return Transitions(layout, action=np.asarray(action), before=np.stack(before), after=np.stack(after), **values)


def in_code(learn_cfg, data_dir: Path, seed: int = 0):
    """A :class:`~mindseye.config.pipeline.LoadedConfig` of the default pipeline with ``learn_cfg``
    (a LearnConfig) and ``seed``, writing under ``data_dir``: what a stage function takes."""
    from mindseye.config.pipeline import LoadedConfig, PipelineConfig

    return LoadedConfig.in_code(PipelineConfig(seed=seed, learn=learn_cfg), data_dir)


def assert_loads_no_simulator(code: str) -> None:
    """Run ``code`` in a fresh interpreter and fail if it left mujoco, mink or rerun imported."""
    import subprocess
    import sys

    check = (
        code
        + "\nimport sys\nbad = [m for m in ('mujoco', 'mink', 'rerun') if m in sys.modules]; print(bad); sys.exit(bool(bad))\n"
    )
    result = subprocess.run([sys.executable, "-c", check], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
