"""Random smooth targets: minimum-jerk segments through clipped random waypoints."""

from __future__ import annotations

import numpy as np
import pytest

from collect.babbling import minimum_jerk, random_smooth_targets


def test_minimum_jerk_closed_form():
    tau = np.linspace(0, 1, 101)
    s = minimum_jerk(tau)
    assert s[0] == 0 and s[-1] == 1 and s[50] == pytest.approx(0.5)
    ds = np.gradient(s, tau)
    assert abs(ds[0]) < 1e-3 and abs(ds[-1]) < 1e-3
    assert ds.max() == pytest.approx(1.875, rel=1e-3)  # peak velocity 15/8 at tau = 1/2


def test_targets_start_at_q0_stay_in_limits_and_are_smooth():
    limits = np.array([[-1.0, 1.0], [0.0, 0.5], [-0.2, 0.2]])
    q0 = np.array([0.0, 0.45, 0.0])
    dt = 0.01
    t = random_smooth_targets(np.random.default_rng(0), q0, limits, 400, dt, 0.5, 0.8)
    assert t.shape == (400, 3)
    assert (t >= limits[:, 0]).all() and (t <= limits[:, 1]).all()
    assert np.abs(t[0] - q0).max() < 1e-3
    steps = np.diff(np.vstack([q0, t]), axis=0)
    # The largest step is bounded by the peak minimum-jerk velocity over the widest segment.
    assert np.abs(steps).max() <= 1.875 * 1.6 / 0.5 * dt + 1e-9


def test_same_seed_same_targets():
    limits = np.array([[-1.0, 1.0]] * 2)
    a = random_smooth_targets(np.random.default_rng(5), np.zeros(2), limits, 50, 0.02, 0.3, 0.4)
    b = random_smooth_targets(np.random.default_rng(5), np.zeros(2), limits, 50, 0.02, 0.3, 0.4)
    c = random_smooth_targets(np.random.default_rng(6), np.zeros(2), limits, 50, 0.02, 0.3, 0.4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
