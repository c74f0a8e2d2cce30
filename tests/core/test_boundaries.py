"""The dependency direction: the core and learn import no simulator, nothing imports evaluate."""

from __future__ import annotations

import ast
import os
import pkgutil
from pathlib import Path

from support import assert_loads_no_simulator

import mindseye

ROOT = Path(mindseye.__file__).parent
STAGES = ("collect", "learn", "evaluate")


def _modules(package: str) -> list[str]:
    path = ROOT if package == "mindseye" else ROOT / package.split(".")[1]
    found = [package]
    for info in pkgutil.walk_packages([str(path)], prefix=package + "."):
        if (package == "mindseye" and info.name.split(".")[1] in STAGES) or info.name.endswith("__main__"):
            continue
        found.append(info.name)
    return found


def test_every_core_and_learn_module_imports_no_simulator():
    modules = _modules("mindseye") + _modules("mindseye.learn")
    assert {"mindseye.config.collect", "mindseye.dataset.reader", "mindseye.events", "mindseye.cli"} <= set(modules)
    assert_loads_no_simulator(f"import importlib\nfor m in {modules!r}: importlib.import_module(m)")


def test_the_simulator_free_controllers_and_the_tested_mind_import_no_simulator():
    assert_loads_no_simulator(
        "import mindseye.collect, mindseye.collect.control.dmp, mindseye.collect.control.pibb\n"
        "import mindseye.evaluate.mind, mindseye.evaluate.cell_figures"
    )


def _imports(module_file: Path, top_level_only: bool = False) -> set[str]:
    tree = ast.parse(module_file.read_text())
    names = set()
    for node in tree.body if top_level_only else ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def test_imports_point_one_way():
    """core -> nothing of the stages; learn -> core only; collect -> core; evaluate -> core, learn, collect."""
    allowed = {"mindseye": (), "learn": (), "collect": (), "evaluate": ("learn", "collect")}
    files = [Path(d) / f for d, _, names in os.walk(ROOT, followlinks=True) for f in names if f.endswith(".py")]
    assert ROOT / "collect" / "stage.py" in files  # the stage folders are reached through their links
    for path in files:
        part = path.relative_to(ROOT).parts[0]
        owner = part if part in STAGES else "mindseye"
        # The command line is the one core module that calls the stages: only inside its commands.
        dispatcher = path == ROOT / "cli.py"
        for name in _imports(path, top_level_only=dispatcher):
            if name.startswith("mindseye."):
                target = name.split(".")[1]
                if target in STAGES and target != owner:
                    assert target in allowed[owner], f"{path}: imports {name}"
            assert name.split(".")[0] not in STAGES, f"{path}: imports {name} (use mindseye.{name})"


def test_the_stage_folders_do_not_shadow_other_packages_under_pytest():
    """Only tests/ is put on sys.path, so a bare ``import evaluate`` is not our folder here."""
    import importlib.util

    for name in STAGES:
        spec = importlib.util.find_spec(name)
        assert spec is None or ROOT.parent not in Path(spec.origin or "").parents, f"{name} resolves to our folder"
