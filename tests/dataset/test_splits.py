"""The held-out episodes of a scene's dataset (mindseye.dataset.splits) and an export's split ranges."""

from __future__ import annotations

from mindseye.dataset.splits import held_out_episodes
from mindseye.interop.lerobot_export import _split_ranges


def _icub(episode, individual, phase, repeat, failed=False):
    return {"episode_id": episode, "individual": individual, "phase": phase, "repeat": repeat, "failed": failed}


def _fetch(episode, individual, phase, depth, split="train", failed=False):
    return {"episode_id": episode, "individual": individual, "phase": phase, "depth": depth, "split": split, "failed": failed}


def test_the_icub_holds_out_each_infant_s_last_experience_repeat():
    rows = [
        _icub(0, 0, "babbling", 0),
        *(_icub(1 + r, 0, "experience", r) for r in range(3)),  # infant 0: repeats 0-2, the last is 2
        _icub(4, 0, "experience", 2, failed=True),  # failed: never held out
        _icub(5, 1, "experience", 0),
        _icub(6, 1, "experience", 1),  # infant 1: repeats 0-1
        _icub(7, 2, "experience", 0),  # infant 2: one repeat, nothing to hold out
    ]
    assert held_out_episodes("icub_tool", rows) == {3, 6}


def test_the_fetch_holds_out_its_odd_random_sequences_and_its_test_tasks():
    rows = [
        _fetch(0, 0, "tree", 1),
        *(_fetch(1 + k, 0, "random", 1 + k % 2) for k in range(6)),  # sequences 0, 1, 2 of two actions each
        _fetch(7, 0, "tree", 1, split="test"),
        _fetch(8, 1, "random", 1),
        _fetch(9, 1, "random", 1),  # robot 1: its sequence 1 is episode 9
    ]
    assert held_out_episodes("fetch_sort", rows) == {3, 4, 7, 9}
    assert held_out_episodes("generic", rows) == set()


def test_split_ranges_name_the_runs_of_train_and_test_episodes():
    assert _split_ranges([False, False, True, True, False, True]) == {"train": "0:2,4:5", "test": "2:4,5:6"}
    assert _split_ranges([False, False]) == {"train": "0:2"}
    assert _split_ranges([True]) == {"test": "0:1"} and _split_ranges([]) == {}
