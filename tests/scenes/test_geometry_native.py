"""The felt distance's compiled path (mindseye.scenes.geometry_native) against its numpy reference:
the same numbers to the bit, and a self-check that notices when they are not."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from mindseye.scenes import geometry, geometry_native


def _native(p, q, tool, toy, cap=np.inf):
    return geometry._closest_approach_native(np.atleast_2d(p).astype(float), np.atleast_2d(q).astype(float), tool, toy, cap)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_compiled_path_is_the_reference_to_the_bit(seed):
    tracks = geometry.check_tracks(np.random.default_rng(seed))
    for cap in (0.2, 0.02, np.inf):
        for p, q, tool, toy in tracks:
            ref = geometry.closest_approach_reference(p, q, tool, toy, cap)
            assert np.float64(_native(p, q, tool, toy, cap)).tobytes() == np.float64(ref).tobytes()


def test_the_check_tracks_reach_every_branch(monkeypatch):
    calls = {"handle": 0, "blade": 0, "capped blade": 0}
    handle, blade = geometry_native.handle_solve, geometry_native.blade_solve

    def count_handle(*args):
        calls["handle"] += 1
        return handle(*args)

    def count_blade(*args):
        calls["blade"] += 1
        out = blade(*args)
        calls["capped blade"] += int((blade(*args[:5], 40, *args[6:]) != out).any())  # still moving at 40 iterations
        return out

    monkeypatch.setattr(geometry_native, "handle_solve", count_handle)
    monkeypatch.setattr(geometry_native, "blade_solve", count_blade)
    tracks = geometry.check_tracks(np.random.default_rng(0))
    distances = [_native(*t) for t in tracks]
    assert calls["handle"] >= 10 and calls["blade"] >= 10 and calls["capped blade"] >= 1
    assert 0 < sum(d == 0.0 for d in distances) < len(tracks) // 4  # some overlap, most do not
    assert sum(len(t[0]) == 1 for t in tracks) >= 2  # one-pose tracks (numpy's products are dot products there)


@pytest.mark.parametrize("part", ["bounds", "handle_solve", "blade_solve"])
def test_the_self_check_notices_a_one_ulp_difference(monkeypatch, part):
    original = getattr(geometry_native, part)

    def off_by_one_ulp(*args):
        out = original(*args)
        if part == "bounds":
            best, *rest = out
            return (np.nextafter(best, np.inf), *rest)
        return np.nextafter(out, np.inf)

    monkeypatch.setattr(geometry_native, part, off_by_one_ulp)
    assert not geometry.native_agrees(geometry.check_tracks(np.random.default_rng(0)))


def test_a_disagreeing_machine_keeps_the_reference(monkeypatch, caplog):
    monkeypatch.setattr(geometry, "native_agrees", lambda tracks: False)
    geometry._native_here.cache_clear()
    try:
        with caplog.at_level(logging.WARNING, logger="mindseye"):
            assert geometry._use_native() is False
        assert "the reference is used" in caplog.text
        monkeypatch.setattr(geometry, "_closest_approach_native", lambda *a: pytest.fail("the compiled path was used"))
        p, q, tool, toy = geometry.check_tracks(np.random.default_rng(4))[0]
        assert geometry.closest_approach(p, q, tool, toy) == geometry.closest_approach_reference(p, q, tool, toy)
    finally:
        geometry._native_here.cache_clear()


def test_mindseye_native_0_keeps_the_reference(monkeypatch):
    monkeypatch.setenv("MINDSEYE_NATIVE", "0")
    geometry._native_here.cache_clear()
    try:
        assert geometry._use_native() is False
    finally:
        geometry._native_here.cache_clear()
    monkeypatch.delenv("MINDSEYE_NATIVE")
    monkeypatch.setattr(geometry, "native_agrees", lambda tracks: True)
    try:
        assert geometry._use_native() is True  # otherwise the self-check decides
    finally:
        geometry._native_here.cache_clear()


@pytest.mark.parametrize("case", ["nan position", "infinite quaternion", "zero quaternion", "empty track"])
def test_poses_the_kernels_do_not_take_go_to_the_reference(monkeypatch, case):
    if not geometry._use_native():  # (the once-per-process check runs the compiled path)
        pytest.skip("the compiled path is not used on this machine: every track takes the reference")
    monkeypatch.setattr(geometry, "_closest_approach_native", lambda *a: pytest.fail("the compiled path was used"))
    p, q, tool, toy = geometry.check_tracks(np.random.default_rng(5))[0]
    p, q = np.array(p, float), np.array(q, float)
    if case == "nan position":
        p[0, 0] = np.nan
    elif case == "infinite quaternion":
        q[0, 1] = np.inf
    elif case == "zero quaternion":
        q[0] = 0.0
    else:
        p, q = p[:0], q[:0]
    with np.errstate(all="ignore"):
        if case == "empty track":
            with pytest.raises(ValueError):  # numpy's min of nothing, as before the compiled path
                geometry.closest_approach(p, q, tool, toy)
        else:
            d = geometry.closest_approach(p, q, tool, toy)
            assert np.isnan(d) or d >= 0.0
