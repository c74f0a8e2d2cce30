"""mindseye: robots that learn action sequences by mental imagery (Seepanomwan).

The core package imports no simulator: the CLI, the configuration of every stage
(:mod:`mindseye.config`), the dataset format, writer and reader (:mod:`mindseye.dataset`), the
vocabulary (:mod:`mindseye.vocab`), perception (:mod:`mindseye.perception`) and the judgement of
logged evidence (:mod:`mindseye.events`). The stages are subpackages: :mod:`mindseye.collect`
(MuJoCo), :mod:`mindseye.learn` (offline, no simulator) and :mod:`mindseye.evaluate`.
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

__all__ = ["SUPPORTED_PLATFORM", "__version__"]
