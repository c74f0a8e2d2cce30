"""The dependency direction: learn reads datasets without a simulator."""

from __future__ import annotations

import subprocess
import sys


def test_learn_and_the_dataset_reader_import_no_simulator():
    code = (
        "import sys, learn, collect, collect.dataset, collect.events, collect.dmp, collect.pibb; "
        "bad = [m for m in ('mujoco', 'mink', 'rerun') if m in sys.modules]; print(bad); sys.exit(bool(bad))"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
