"""mindseye: robots that learn action sequences by mental imagery (Seepanomwan).

The core package imports no simulator: the CLI, the configuration of every stage
(:mod:`mindseye.config`), the dataset format, writer and reader (:mod:`mindseye.dataset`), the
vocabulary (:mod:`mindseye.vocab`), perception (:mod:`mindseye.perception`) and the judgement of
logged evidence (:mod:`mindseye.events`). The stages are subpackages: :mod:`mindseye.collect`
(MuJoCo), :mod:`mindseye.learn` (offline, no simulator) and :mod:`mindseye.evaluate`.
"""

import os

# Offscreen rendering through EGL (Mesa's software renderer on machines without a GPU); it must be
# set before mujoco is first imported, which only the collect stage does. A user's own choice is kept.
os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.2.0"

__all__ = ["__version__"]
