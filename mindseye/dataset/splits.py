"""Which episodes of a scene's dataset are held out to score the imagery, from its index rows alone.

One rule, read by the learn stage (:mod:`mindseye.learn.transitions`) and written into an export's
``test`` split (:mod:`mindseye.interop.lerobot_export`), so that a dataset exported and imported back is scored on
the transitions the learn stage holds out of the dataset itself (the learn stage scores the
Fetch's test tasks apart, as its test positions; an export's one test split holds both):

* ``icub_tool``: each explored infant's last experience repeat (a skill's repeats from a posture are
  near-copies of each other: the last one scores how the others carry over); with one repeat,
  nothing;
* ``fetch_sort``: each robot's odd-numbered random sequences (the even-numbered train), and its test
  tasks' episodes (positions it never trains at).

Failed episodes are never held out (nothing learns from them).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

__all__ = ["held_out_episodes"]


def _fetch_sequences(rows: Iterable[Mapping[str, Any]]) -> dict[int, int]:
    """One Fetch robot's random sequences: episode id -> the sequence's number (0, 1, ...), a new
    sequence at every depth-1 action, in episode order."""
    out, k = {}, -1
    for r in sorted((r for r in rows if r["phase"] == "random"), key=lambda r: r["episode_id"]):
        k += r["depth"] == 1
        out[r["episode_id"]] = k
    return out


def held_out_episodes(scene: str, rows: Iterable[Mapping[str, Any]]) -> set[int]:
    """The ids of the held-out episodes of a ``scene`` dataset's index ``rows`` (the rule above);
    another scene holds none out by this rule (a generic dataset has its own split)."""
    by_individual: dict[int, list[Mapping[str, Any]]] = {}
    for r in rows:
        if not r["failed"]:
            by_individual.setdefault(int(r["individual"]), []).append(r)
    out: set[int] = set()
    for mine in by_individual.values():
        if scene == "icub_tool":
            experience = [r for r in mine if r["phase"] == "experience"]
            last = max((r["repeat"] for r in experience), default=0)
            out |= {r["episode_id"] for r in experience if last > 0 and r["repeat"] == last}
        elif scene == "fetch_sort":
            out |= {r["episode_id"] for r in mine if r["split"] != "train"}
            sequences = _fetch_sequences(r for r in mine if r["split"] == "train")
            out |= {e for e, k in sequences.items() if k % 2 == 1}
    return out
