"""The README says what the code does: its commands, its layout, its dataset columns and channels."""

from __future__ import annotations

import os
import re
from pathlib import Path

from support import REPO

from mindseye.dataset.format import CHANNELS, COMMON_COLUMNS, FETCH_COLUMNS, ICUB_COLUMNS

README = (REPO / "README.md").read_text()


def _section(title: str) -> str:
    start = README.index(f"\n## {title}\n")
    end = README.find("\n## ", start + 1)
    return README[start : end if end > 0 else None]


def test_the_ci_runs_exactly_the_readme_test_command():
    blocks = re.findall(r"```bash\n(.*?)\n```", README, re.S)
    assert blocks[0].endswith("&& mindseye run") and blocks[1].endswith('pip install -q -e ".[test]" && pytest')
    assert blocks[1] in (REPO / ".ci" / "run").read_text()


def test_the_layout_matches_the_tree():
    (block,) = re.findall(r"```\n(mindseye/.*?)\n```", _section("Layout"), re.S)
    listed: set[str] = set()
    stack: list[tuple[int, str]] = []
    for line in block.splitlines():
        name = line.strip().split("  ")[0].strip()
        indent = len(line) - len(line.lstrip())
        if not name:
            continue
        while stack and stack[-1][0] >= indent:
            stack.pop()
        parent = stack[-1][1] if stack else ""
        for part in name.replace(" -> ", "->").split(", "):
            part = part.split("->")[0].strip()
            path = parent + part
            listed.add(path.rstrip("/"))
            if part.endswith("/"):
                stack.append((indent, path))
    for path in listed:
        assert (REPO / path).exists() or (REPO / path).is_symlink(), f"README lists {path}, which does not exist"
    modules = {
        str(Path(d, f).relative_to(REPO))
        for top in ("mindseye", "collect", "learn", "evaluate")
        for d, _, files in os.walk(REPO / top)
        for f in files
        if f.endswith(".py") and f not in ("__init__.py", "__main__.py")
    }
    assert modules <= listed, f"not in the README's layout: {sorted(modules - listed)}"


def _columns(after: str) -> list[str]:
    text = _section("The datasets")
    chunk = text[text.index(after) + len(after) :]
    names = chunk[chunk.index("`") + 1 : chunk.index("`", chunk.index("`") + 1)]
    return [c.strip() for c in names.split(",")]


def test_the_index_columns_are_the_declared_ones():
    assert _columns("all datasets:") == [c.name for c in COMMON_COLUMNS]
    assert _columns("`icub_tool` adds") == [c.name for c in ICUB_COLUMNS]
    assert _columns("`fetch_sort` adds") == [c.name for c in FETCH_COLUMNS]


def test_the_channel_table_is_the_declared_one():
    rows = re.findall(r"^\| `(/[\w/]+)` \| `([\w.]+)`", _section("The datasets"), re.M)
    assert {t for t, _ in rows} == {c.topic for c in CHANNELS.values()}
    declared = {(c.topic, c.schema_name) for c in CHANNELS.values()}
    assert set(rows) <= declared
