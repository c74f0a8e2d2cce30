"""mindseye collect: explore in MuJoCo and log image/action/outcome episodes (MCAP + Parquet).

Importing this package does not import MuJoCo: ``learn`` reads datasets through
:class:`collect.dataset.Dataset` without a simulator. The scenes live in ``collect.icub_scene``
(experiment 1, with ``dmp``, ``pibb``, ``events`` and ``skills``) and ``collect.fetch_scene``
(experiment 2, with ``ik`` and ``sorting``); ``collect.run`` is the stage's entry point.
"""

import os

# Offscreen rendering through EGL (Mesa's software renderer on machines without a GPU); must be set
# before mujoco is first imported. A user's own choice (e.g. osmesa) is kept.
os.environ.setdefault("MUJOCO_GL", "egl")

from collect.dataset import Dataset, DatasetError, Episode, ShardWriter  # noqa: E402
from collect.params import ConfigError  # noqa: E402
from collect.perception import PCMapConfig, centroid, pc_map  # noqa: E402

__all__ = ["ConfigError", "Dataset", "DatasetError", "Episode", "PCMapConfig", "ShardWriter", "centroid", "pc_map"]
