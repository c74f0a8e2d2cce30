"""``mindseye inspect --check DATASET``: verify every file of a dataset, and name each problem.

What is checked (reading every byte of every shard, with plain ``mcap``):

* the format version and the index, side tables and configuration open (:class:`~mindseye.dataset.Dataset`);
* every shard the index names exists, has its summary (it was closed) and every chunk's CRC matches;
* every indexed episode is complete: its ``begin`` and ``end`` markers on ``/episode`` are in its
  shard, at the index's ``start_ns`` and ``end_ns``, and its image and joint-state counts match;
* no episode in a shard is missing from the index, and no ``*.mcap`` file in the folder is unindexed.
"""

from __future__ import annotations

import bisect
import json
from collections import defaultdict
from pathlib import Path
from typing import Any

from mcap.reader import make_reader

from mindseye.dataset.format import CHANNELS, GENERIC, INFO_PATH
from mindseye.dataset.generic import map_channels
from mindseye.dataset.reader import Dataset
from mindseye.errors import MindseyeError

__all__ = ["check_dataset"]

_EPISODE, _IMAGE, _JOINTS = CHANNELS["episode"].topic, CHANNELS["image_png"].topic, CHANNELS["joint_states"].topic


def _scan(path: Path) -> tuple[dict[int, dict[str, int]], dict[int, dict[str, int]]]:
    """Markers (episode id -> marker -> log time) and per-episode message counts of one shard."""
    markers: dict[int, dict[str, int]] = defaultdict(dict)
    counts: dict[int, dict[str, int]] = defaultdict(lambda: defaultdict(int))
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        if reader.get_summary() is None:
            raise ValueError("truncated (no summary section: the shard was never closed)")
        messages = []
        for _, channel, message in reader.iter_messages(log_time_order=True):
            if channel.topic == _EPISODE:
                m = json.loads(message.data)
                markers[int(m["episode_id"])][m["marker"]] = message.log_time
            elif channel.topic in (_IMAGE, _JOINTS):
                messages.append((message.log_time, channel.topic))
    spans = sorted((m["begin"], m["end"], eid) for eid, m in markers.items() if "begin" in m and "end" in m)
    begins = [b for b, _, _ in spans]
    for t, topic in messages:  # episodes occupy disjoint log-time slots
        k = bisect.bisect_right(begins, t) - 1
        if k >= 0 and t <= spans[k][1]:
            counts[spans[k][2]][topic] += 1
    return dict(markers), {k: dict(v) for k, v in counts.items()}


def check_dataset(root: Path) -> list[str]:
    """Every problem found in the dataset at ``root``, one line each (empty: all is well)."""
    root = Path(root)
    try:
        ds = Dataset(root)
        if ds.scene == GENERIC:
            map_channels(ds.info, str(root / INFO_PATH))  # a generic dataset has no config.yaml, its channels instead
        else:
            ds.config  # noqa: B018  (parses config.yaml)
        for name in ds.info.get("side_tables", {}):
            ds.table(name)
    except MindseyeError as exc:
        return [str(exc)]
    problems: list[str] = []
    by_file: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for r in ds.rows:
        by_file[r["file"]].append(r)
    for name in sorted(by_file):
        path = root / name
        if not path.is_file():
            problems.append(f"{path}: MCAP file listed in the index is missing ({len(by_file[name])} episodes)")
            continue
        try:
            markers, counts = _scan(path)
        except Exception as exc:
            problems.append(f"{path}: corrupt or truncated MCAP file ({type(exc).__name__}: {exc})")
            continue
        indexed = set()
        for r in by_file[name]:
            eid = r["episode_id"]
            indexed.add(eid)
            m = markers.get(eid, {})
            if m.get("begin") != r["start_ns"] or m.get("end") != r["end_ns"]:
                problems.append(f"{path}: episode {eid} is incomplete (its begin or end marker is missing or moved)")
                continue
            got = counts.get(eid, {})
            for topic, column in ((_IMAGE, "n_images"), (_JOINTS, "n_joint_states")):
                if got.get(topic, 0) != r[column]:
                    problems.append(f"{path}: episode {eid} has {got.get(topic, 0)} {topic} messages, the index says {r[column]}")
        for eid in sorted(set(markers) - indexed):
            problems.append(f"{path}: episode {eid} is in the file but missing from the index")
    for path in sorted(root.glob("*.mcap")):
        if path.name not in by_file:
            problems.append(f"{path}: MCAP file not in the index")
    return problems
