"""The one switch of the compiled parts (the felt distance, the DMP's recurrence): ``MINDSEYE_NATIVE=0``
in the environment keeps their numpy references. Read at each call, so that a bench or a test can
turn it for a while."""

from __future__ import annotations

import os

__all__ = ["SWITCH", "native_allowed"]

SWITCH = "MINDSEYE_NATIVE"


def native_allowed() -> bool:
    """Whether the compiled parts may run (anything but ``MINDSEYE_NATIVE=0``)."""
    return os.environ.get(SWITCH, "1") != "0"
