"""The README and docs/ say what the code does: the commands, the layout, the dataset columns and
channels; the README stays short and no file of the tree tells the project's issue history."""

from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

from support import REPO

from mindseye.dataset.format import CHANNELS, COMMON_COLUMNS, FETCH_COLUMNS, ICUB_COLUMNS

README = (REPO / "README.md").read_text()
DOCS = REPO / "docs"


def _section(doc: str, title: str) -> str:
    text = (DOCS / doc).read_text()
    start = text.index(f"\n## {title}\n")
    end = text.find("\n## ", start + 1)
    return text[start : end if end > 0 else None]


def test_the_ci_runs_exactly_the_readme_test_command():
    blocks = re.findall(r"```bash\n(.*?)\n```", README, re.S)
    assert blocks[0].endswith("&& mindseye run") and blocks[1].endswith(
        'pip install -q -e ".[test]" && ruff check . && ruff format --check . && mypy && pytest'
    )
    assert blocks[1] in (REPO / ".ci" / "run").read_text()


def test_the_layout_matches_the_tree():
    (block,) = re.findall(r"```\n(mindseye/.*?)\n```", _section("operations.md", "Layout"), re.S)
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
    text = (DOCS / "datasets.md").read_text()
    chunk = text[text.index(after) + len(after) :]
    names = chunk[chunk.index("`") + 1 : chunk.index("`", chunk.index("`") + 1)]
    return [c.strip() for c in names.split(",")]


def test_the_index_columns_are_the_declared_ones():
    assert _columns("all datasets:") == [c.name for c in COMMON_COLUMNS]
    assert _columns("`icub_tool` adds") == [c.name for c in ICUB_COLUMNS]
    assert _columns("`fetch_sort` adds") == [c.name for c in FETCH_COLUMNS]


def test_the_channel_table_is_the_declared_one():
    rows = re.findall(r"^\| `(/[\w/]+)` \| `([\w.]+)`", (DOCS / "datasets.md").read_text(), re.M)
    assert {t for t, _ in rows} == {c.topic for c in CHANNELS.values()}
    declared = {(c.topic, c.schema_name) for c in CHANNELS.values()}
    assert set(rows) <= declared


def test_the_readme_is_short_and_links_only_to_what_exists():
    assert len(README.splitlines()) <= 200
    for doc in [REPO / "README.md", *DOCS.glob("*.md")]:
        text = doc.read_text()
        for target in re.findall(r"\]\(([^)#\s]*)(?:#([\w-]+))?\)", text):
            path, anchor = target
            if path.startswith("http"):
                continue
            dest = (doc.parent / path) if path else doc
            assert dest.exists(), f"{doc.name} links to {path}, which does not exist"
            if anchor:
                headings = re.findall(r"^#+ (.+)$", dest.read_text(), re.M)
                slugs = {re.sub(r"[^\w\- ]", "", h).strip().lower().replace(" ", "-") for h in headings}
                assert anchor in slugs, f"{doc.name} links to {path}#{anchor}, a heading {dest.name} lacks"


def test_no_file_tells_the_issue_history():
    files = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True, check=True).stdout.split()
    pattern = re.compile(r"\bissues? ?#?\d+|\b(world|learner|imagery|speed) issue\b", re.I)
    hits = [
        f"{name}: {m.group(0)}"
        for name in files
        if name.endswith((".py", ".md", ".yaml", ".toml", ".txt", ".cfg"))
        and name != "tests/core/test_readme.py"
        and (REPO / name).is_file()
        for m in pattern.finditer((REPO / name).read_text(errors="replace"))
    ]
    assert not hits, hits


def test_every_measured_section_names_its_commit():
    """results.md and benchmarks.md: each section under a heading says at which commit it was measured."""
    for doc in ("results.md", "benchmarks.md"):
        sections = re.split(r"^#{2,} .+$", (DOCS / doc).read_text(), flags=re.M)[1:]
        for body in sections:
            if re.search(r"\d", body) and body.strip():
                assert re.search(r"\b(?=[0-9a-f]*[a-f])(?=[0-9a-f]*\d)[0-9a-f]{7,40}\b", body), (
                    f"{doc}: a section without a commit: {body.strip()[:80]}"
                )
