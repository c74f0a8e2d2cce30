"""mindseye learn: train the affordance, imagery and Q connections offline from logged datasets.

Reads datasets only through :mod:`collect.dataset`; never imports a simulator.
"""

from learn.config import LearnConfig

__all__ = ["LearnConfig"]
