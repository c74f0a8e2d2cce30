"""The built wheel carries the stages and the default configuration (what `pip install` then
`mindseye run` in an empty folder needs)."""

from __future__ import annotations

import subprocess
import sys
import zipfile

import pytest
from support import REPO


@pytest.mark.slow
def test_the_wheel_holds_the_stages_and_the_default_config(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path), str(REPO)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr
    (wheel,) = tmp_path.glob("mindseye-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    assert "mindseye/config/pipeline.yaml" in names
    for module in ("collect/stage.py", "collect/sim/icub_tool.py", "learn/stage.py", "learn/imagery.py", "evaluate/stage.py"):
        assert f"mindseye/{module}" in names, module
    default = zipfile.ZipFile(wheel).read("mindseye/config/pipeline.yaml").decode()
    assert default == (REPO / "pipeline.yaml").read_text()
