"""``mindseye inspect``: a human-readable summary of a dataset folder."""

from __future__ import annotations

from collections import Counter, defaultdict
from pathlib import Path
from typing import cast

import numpy as np

from mindseye.config.learn import LearnConfig
from mindseye.dataset.format import GENERIC
from mindseye.dataset.generic import channel_coverage, channel_planes, coverage_warnings, describe, map_channels
from mindseye.dataset.reader import Dataset
from mindseye.events import icub_scene_info
from mindseye.scenes.fetch_figures import format_sorting_figures
from mindseye.scenes.icub_figures import figures, format_figures, infant_table, retrievals

__all__ = ["summarize"]


def _span(start_ns: int, end_ns: int) -> str:
    return f"{start_ns / 1e9:.3f}-{end_ns / 1e9:.3f} s ({(end_ns - start_ns) / 1e9:.2f} s)"


def summarize(root: str | Path) -> str:
    """Files, episodes, channels with message counts, time span and outcome counts per group.

    Reads every shard's MCAP summary, so a truncated or corrupt shard raises ``DatasetError``.
    """
    ds = Dataset(root)
    lines = [f"dataset {ds.root}: {ds.scene}, format {ds.info['format_version']}, {len(ds)} episodes in {len(ds.files)} files"]
    channels: dict[str, list] = defaultdict(lambda: ["", 0])
    start, end, messages = None, None, 0
    for name in ds.files:
        s = ds.summary(name)
        n_eps = sum(r["file"] == name for r in ds.rows)
        size = (ds.root / name).stat().st_size
        lines.append(
            f"  {name}: {n_eps} episodes, {s['messages']} messages, {size / 1e6:.2f} MB, "
            f"log time {_span(s['start_ns'], s['end_ns'])}"
        )
        for topic, (schema, count) in s["channels"].items():
            channels[topic][0] = schema
            channels[topic][1] += count
        messages += s["messages"]
        start = s["start_ns"] if start is None else min(start, s["start_ns"])
        end = s["end_ns"] if end is None else max(end, s["end_ns"])
    lines.append(f"channels ({messages} messages):")
    for topic in sorted(channels):
        schema, count = channels[topic]
        lines.append(f"  {topic:<20} {schema:<28} {count:>8}")
    if start is not None:
        lines.append(f"time span: {_span(start, cast(int, end))}")  # end is set with start
    durations = [(r["end_ns"] - r["start_ns"]) / 1e9 for r in ds.rows]
    if durations:
        lines.append(f"episode length: {min(durations):.2f}-{max(durations):.2f} s")
    lines.append(f"outcomes: {_counts(r['outcome'] for r in ds.rows)}")
    if ds.scene == GENERIC:
        return "\n".join(lines + _generic(ds))
    by_group: dict[str, Counter] = defaultdict(Counter)
    for r in ds.rows:
        by_group[f"{r['scene']} individual {r['individual']} {r['phase']}"][r["outcome"]] += 1
    lines.append("outcomes per individual and phase:")
    for group in sorted(by_group):
        lines.append(f"  {group}: {_counts(by_group[group].elements())}")
    lines += _skills(ds)
    lines += _icub_figures(ds)
    lines += _agreement(ds.rows)
    lines += _sequences(ds.rows)
    if ds.scene == "fetch_sort":
        lines += format_sorting_figures(ds.rows, ds.config.collect.fetch_sort)
    failed = [r for r in ds.rows if r["failed"]]
    if failed:
        lines.append(f"failed episodes: {len(failed)}")
        for r in failed[:10]:
            lines.append(f"  episode {r['episode_id']}: {r['error']}")
    return "\n".join(lines)


def _generic(ds: Dataset, sample: int = 200) -> list[str]:
    """A generic dataset: its map channels (with their coverage of the map in the first frames of up
    to ``sample`` episodes, evenly spread, and a warning for a channel that covers most of it),
    actions and splits."""
    channels = map_channels(ds.info, str(ds.root / "info.json"))
    rows = [r for r in ds.rows if not r["failed"] and r["n_images"]]
    chosen = {r["episode_id"] for r in rows[:: max(1, len(rows) // sample)][:sample]}
    pc = LearnConfig()
    size = (pc.map_width, pc.map_height)
    maps = [
        channel_planes(ep.images[0], channels, {n: f[0][1] for n, f in ep.masks.items() if f}, size)
        for ep in ds.episodes(lambda r: r["episode_id"] in chosen)
    ]
    coverage = channel_coverage(np.stack(maps) if maps else np.zeros((0, len(channels), 1, 1)), pc.imagery.occupied)
    share = ", ".join(f"{c.name} {100 * v:.0f} %" for c, v in zip(channels, coverage))
    return [
        f"map channels: {describe(ds.root)}",
        f"map coverage (first frames of {len(maps)} episodes, {size[0]}x{size[1]} cells): {share or 'none'}",
        *(f"warning: {w}" for w in coverage_warnings([c.name for c in channels], coverage)),
        f"actions: {_counts(r['action'] for r in ds.rows)}",
        f"splits: {_counts(r['split'] or '(none: learn holds out the last fifth)' for r in ds.rows)}",
        f"failed episodes: {sum(r['failed'] for r in ds.rows)}",
    ]


def _counts(items) -> str:
    c = Counter(items)
    return ", ".join(f"{k} {v}" for k, v in sorted(c.items())) or "none"


def _skills(ds: Dataset) -> list[str]:
    if "skills" not in ds.info.get("side_tables", {}):
        return []
    skills = ds.table("skills")
    lines = ["discovered skills (PMC neuron: event):"]
    infants = sorted(
        {(s["individual"], s["infant_events"]) for s in skills} | {(r["individual"], r.get("infant_events", "")) for r in ds.rows}
    )
    for individual, events in infants:
        mine = [s for s in skills if s["individual"] == individual]
        owned = sorted({s["event"] for s in mine})
        text = ", ".join(f"{s['neuron']}: {s['event']}" + ("" if s["converged"] else " (not converged)") for s in mine)
        lines.append(
            f"  individual {individual} detects [{events}]: {len(owned)} of {len(events.split(','))} events "
            f"discovered; {text or 'none'}"
        )
    return lines


def _agreement(rows: list[dict]) -> list[str]:
    """How often the visual HIP detectors agree with the physics ground truth, per phase."""
    if not rows or "detected_event" not in rows[0]:
        return []
    lines = ["visual event detection vs ground truth (agreement):"]
    for phase in sorted({r["phase"] for r in rows}):
        mine = [r for r in rows if r["phase"] == phase and not r["failed"]]
        if not mine:
            continue
        agree = sum(r["detected_event"] == r["true_event"] for r in mine)
        confusions = Counter((r["true_event"], r["detected_event"]) for r in mine if r["detected_event"] != r["true_event"])
        worst = ", ".join(f"{t}->{d} {n}" for (t, d), n in confusions.most_common(3))
        lines.append(
            f"  {phase}: {agree}/{len(mine)} = {100 * agree / len(mine):.1f}%" + (f" (true->seen: {worst})" if worst else "")
        )
    return lines


def _sequences(rows: list[dict]) -> list[str]:
    """Fetch datasets: which action sequences moved the object to each side, per colour and task
    (training at the centre, each test task), over the robots."""
    if not rows or "sequence" not in rows[0]:
        return []
    lines = ["sequences that moved the object (colour, task: side <- sequences; * = the user's goal):"]

    def task(r: dict) -> tuple:
        return (r["color"], r["split"], r["test_task"])

    for color, split, test_task in sorted({task(r) for r in rows}):
        here = [r for r in rows if task(r) == (color, split, test_task)]
        parts = []
        for side in ("left", "right"):
            seqs = sorted({r["sequence"] for r in here if r["outcome"] == f"moved_{side}"}, key=lambda q: (len(q), q))
            star = "*" if here[0]["goal"] == side else ""
            shown = ", ".join(seqs[:8]) + (f" (+{len(seqs) - 8})" if len(seqs) > 8 else "")
            parts.append(f"{side}{star} <- {shown or 'none'}")
        name = "centre" if split == "train" else f"test task {test_task}"
        lines.append(f"  {color}, {name}, {len(here)} steps: " + "; ".join(parts))
    return lines


def _icub_figures(ds: Dataset) -> list[str]:
    """The lines ``mindseye inspect`` prints for an ``icub_tool`` dataset."""
    side = ds.info.get("side_tables", {})
    if "infants" not in side or "skills" not in side:
        return []
    skills, infants = ds.table("skills"), ds.table("infants")
    area = icub_scene_info(ds.config.collect.icub_tool).area
    physics = retrievals(ds.rows, skills, infants)
    camera = retrievals(ds.rows, skills, infants, judge="camera", area=area)
    return format_figures(figures(physics, ds.rows), figures(camera, ds.rows)) + infant_table(physics)
