"""mindseye: robots that learn action sequences by mental imagery (Seepanomwan).

The public API, importable from here (each loaded on first use, so ``import mindseye`` stays light
and imports no simulator)::

    loaded = mindseye.load_pipeline("pipeline.yaml", profile="quick", overrides=["seed=1"])
    mindseye.run_collect(loaded)        # explore in MuJoCo, log datasets under loaded.data_dir
    mindseye.run_learn(loaded)          # train the connections offline (no simulator)
    mindseye.run_evaluate(loaded)       # the paper's experiments, the report and the recording
    ds = mindseye.Dataset("data/icub_tool")   # a dataset's index rows, episodes and side tables

* ``load_pipeline``, ``LoadedConfig``, ``PipelineConfig``: the configuration (:mod:`mindseye.config`);
* ``run_collect``, ``run_learn``, ``run_evaluate``: the three stages (``collect``, ``learn`` and
  ``evaluate`` of each stage's ``stage`` module), each ``(loaded, *, strict=False)``;
* ``Dataset``, ``GenericWriter``: read a dataset; write one of your own before/after episodes;
* ``MindseyeError``, ``ConfigError``, ``DatasetError``, ``FormatVersionError``, ``SimulationError``:
  the errors (:mod:`mindseye.errors`), each with the exit code the command ends with.

The core (this folder) holds the CLI, the errors and the vocabulary at its root, and by kind:
``config/``, ``dataset/`` (format, writer, reader, check, inspect), ``interop/`` (LeRobot),
``perception/``, ``events/`` (labels as pure functions of a record), ``scenes/`` (the worlds'
figures) and ``runtime/`` (workers, progress, seeds, locks). The stages are the subpackages
:mod:`mindseye.collect` (MuJoCo), :mod:`mindseye.learn` (offline) and :mod:`mindseye.evaluate`.
"""

import os
import sys

# mindseye runs on Linux only: it renders offscreen through EGL and locks files with fcntl. The
# command says so in one line elsewhere (mindseye.cli).
SUPPORTED_PLATFORM = sys.platform.startswith("linux")

# Offscreen rendering through EGL (Mesa's software renderer on machines without a GPU); it must be
# set before mujoco is first imported, which only the collect stage does. A user's own choice is kept.
if SUPPORTED_PLATFORM:
    os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.2.0"

_API = {
    "load_pipeline": "mindseye.config.pipeline",
    "LoadedConfig": "mindseye.config.pipeline",
    "PipelineConfig": "mindseye.config.pipeline",
    "run_collect": "mindseye.collect.stage",
    "run_learn": "mindseye.learn.stage",
    "run_evaluate": "mindseye.evaluate.stage",
    "Dataset": "mindseye.dataset.reader",
    "GenericWriter": "mindseye.dataset.generic",
    "MindseyeError": "mindseye.errors",
    "ConfigError": "mindseye.errors",
    "DatasetError": "mindseye.errors",
    "FormatVersionError": "mindseye.errors",
    "SimulationError": "mindseye.errors",
}

__all__ = ["SUPPORTED_PLATFORM", "__version__", *_API]


def __getattr__(name: str) -> object:
    """The public API, imported on first use (PEP 562)."""
    if name not in _API:
        raise AttributeError(f"module 'mindseye' has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(_API[name]), name.removeprefix("run_"))


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_API))
