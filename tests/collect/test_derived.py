"""An infant derived from one that detects more events is the infant explored on its own.

The argument of the README's model notes, checked for real in the simulator: with the same seed, an
infant that detects pull, touch and two of the moves finds exactly the skills (same DMP parameters)
and logs exactly the experience episodes (same toy displacements) that the six-event infant has among
its skills for those events.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mindseye.collect.exploration.icub_tool import Infant, RolloutContext, explore_infant
from mindseye.config.collect import CollectConfig, DMPConfig, ExplorationConfig, PIBBConfig

pytestmark = pytest.mark.slow


class Recorder:
    """Keeps what a rollout logs in its index row (a test double for the shard writer)."""

    def __init__(self, rows: list[dict], meta: dict):
        self.rows, self.meta = rows, meta

    def steps(self, *args):
        pass

    def record(self, *args):
        pass

    def end(self, outcome, failed=False, error="", **columns):
        row = {"episode_id": len(self.rows), "outcome": outcome, "failed": failed, **self.meta, **columns}
        self.rows.append(row)
        return row


def _explore(scene, events, seed):
    rows: list[dict] = []
    cfg = CollectConfig()
    ex = replace(ExplorationConfig(), babbling_rollouts=80, experience_image_rate=0.0)
    dmp = DMPConfig()
    ctx = RolloutContext(scene, dmp, ex, cfg.events, cfg.pc_map, lambda **meta: Recorder(rows, meta), Infant(0, events, seed))
    skills = explore_infant(ctx, PIBBConfig(n_samples=3, max_updates=2))
    return skills, rows


def _experience(rows, skills):
    """Experience episodes keyed by what was played: (posture, repeat, first skill's event, second's)."""
    event = {s.neuron: s.event for s in skills}
    by_id = {r["episode_id"]: r for r in rows}
    out = {}
    for r in rows:
        if r["phase"] != "experience" or r["neuron"] not in event:
            continue
        first = by_id.get(r["chain_parent"])
        if first is not None and first["neuron"] not in event:
            continue
        key = (
            r["repeat"],
            first["posture"] if first else r["posture"],
            event[first["neuron"]] if first else "",
            event[r["neuron"]],
        )
        out[key] = (round(r["toy_dx"], 12), round(r["toy_dy"], 12), r["true_event"])  # finite: the toy is simulated
    return out


def test_a_four_event_infant_is_the_six_event_one_restricted_to_its_events(small_scene):
    seed = np.random.SeedSequence(11).spawn(1)[0]
    # west is common in babbling and north rare: the six-event infant binds west, the four-event one cannot
    events = ("pull", "touch", "east", "north")
    six, rows6 = _explore(small_scene, ("pull", "touch", "east", "north", "south", "west"), seed)
    four, rows4 = _explore(small_scene, events, seed)
    assert "east" in {s.event for s in four}, "80 babbling rollouts should bind a move"
    kept = [s for s in six if s.event in events]
    assert [(s.event, s.babbling) for s in four] == [(s.event, s.babbling) for s in kept]
    for a, b in zip(four, kept):
        np.testing.assert_array_equal(a.theta, b.theta)
    assert len(rows4) < len(rows6) and len(six) > len(four)  # the six-event infant owns more
    mine, derived = _experience(rows4, four), _experience(rows6, kept)
    assert mine and mine == derived
