"""DMPs (equations 4-6): closed forms, convergence, joint limits."""

from __future__ import annotations

import numpy as np
import pytest

from mindseye.collect.control.dmp import DMPConfig, basis_centres, canonical, discretize, integrate, n_params, split_params

CFG = DMPConfig()


def _theta(goal, weights=None, n=7):
    w = np.zeros((n, CFG.n_basis)) if weights is None else weights
    return np.r_[np.broadcast_to(goal, (n,)), np.ravel(w)]


def test_paper_parameter_count():
    assert n_params(7, CFG) == 35  # 7 goals + 4 shapes per joint (section 4.4)
    g, w = split_params(np.arange(35.0), 7, CFG)
    assert g.tolist() == list(range(7)) and w.shape == (7, 4) and w[0].tolist() == [7, 8, 9, 10]
    with pytest.raises(ValueError, match=r"expected 35 DMP parameters, got shape \(34,\)"):
        split_params(np.zeros(34), 7, CFG)


def test_canonical_system_closed_form():
    t = np.linspace(0, 2, 11)
    np.testing.assert_allclose(canonical(t, CFG), np.exp(-CFG.alpha_x * t / CFG.duration))
    traj = integrate(_theta(0.5), np.zeros(7), 0.02, CFG)
    np.testing.assert_allclose(traj.phase, np.exp(-CFG.alpha_x * traj.time / CFG.duration))


def test_zero_weights_match_the_critically_damped_solution():
    y0, g = np.linspace(-0.5, 0.5, 7), np.full(7, 0.8)
    traj = integrate(_theta(g), y0, 0.02, CFG)
    omega = CFG.alpha_y / (2 * CFG.duration)  # alpha_y = 4 beta_y: a double pole at -omega
    t = traj.time[:, None]
    expected = g + (y0 - g) * (1 + omega * t) * np.exp(-omega * t)
    np.testing.assert_allclose(traj.position, expected, atol=1e-12)
    # No overshoot: every joint approaches its goal monotonically and ends there.
    gap = (g - traj.position) * np.sign(g - y0)
    assert (gap >= -1e-12).all() and (np.diff(gap, axis=0) <= 1e-12).all()
    np.testing.assert_allclose(traj.position[-1], g, atol=1e-3)


def test_shaped_trajectories_still_end_at_the_goal():
    rng = np.random.default_rng(0)
    g = rng.uniform(-1, 1, 7)
    traj = integrate(_theta(g, rng.normal(0, 100, (7, 4))), np.zeros(7), 0.02, CFG)
    assert np.abs(traj.position - g).max() > 0.2  # the shape term really bends the path
    np.testing.assert_allclose(traj.position[-1], g, atol=0.02)


def test_discretization_is_the_matrix_exponential():
    ad, bd = discretize(0.02, CFG)
    tau, a, b = CFG.duration, CFG.alpha_y, CFG.beta_y
    m = np.array([[0, 1 / tau], [-a * b / tau, -a / tau]])
    evals, evecs = np.linalg.eig(m * 0.02 + 1e-9 * np.diag([1, -1]))  # split the double pole
    expm = (evecs @ np.diag(np.exp(evals)) @ np.linalg.inv(evecs)).real
    np.testing.assert_allclose(ad, expm, atol=1e-6)
    np.testing.assert_allclose(bd, np.linalg.solve(m, (ad - np.eye(2)) @ [0, 1 / tau]), atol=1e-9)


def test_trajectories_are_clipped_to_the_joint_limits():
    limits = np.tile([-0.3, 0.3], (7, 1))
    traj = integrate(_theta(0.29, np.full((7, 4), 400.0)), np.zeros(7), 0.02, CFG, limits)
    assert traj.clipped > 0  # the large shape weights overshoot the limit ...
    assert (traj.position <= 0.3).all() and (traj.position >= -0.3).all()  # ... and are clipped
    free = integrate(_theta(0.29), np.zeros(7), 0.02, CFG, limits)
    assert free.clipped == 0


def test_basis_functions_cover_the_movement():
    c, h = basis_centres(CFG)
    assert c[0] == 1.0 and c[-1] == pytest.approx(np.exp(-CFG.alpha_x))
    psi = np.exp(-h[:-1] * (c[:-1] - c[1:]) ** 2 / 4)  # neighbours meet half-way at width_overlap
    np.testing.assert_allclose(psi, CFG.width_overlap)


def test_a_relative_goal_is_the_same_movement_from_any_start():
    rng = np.random.default_rng(3)
    absolute, relative = DMPConfig(), DMPConfig(goal="relative")
    y0, delta, w = rng.normal(0, 0.3, 7), rng.normal(0, 0.5, 7), rng.normal(0, 100, 28)
    a = integrate(np.r_[y0 + delta, w], y0, 0.02, absolute)
    r = integrate(np.r_[delta, w], y0, 0.02, relative)
    np.testing.assert_allclose(r.position, a.position, atol=1e-12)  # the same DMP, written two ways
    other = y0 + rng.normal(0, 0.3, 7)
    moved = integrate(np.r_[delta, w], other, 0.02, relative)
    np.testing.assert_allclose(moved.position - other, r.position - y0, atol=1e-12)  # displaced, not reshaped
    np.testing.assert_allclose(moved.position[-1], other + delta, atol=0.02)
    fixed = integrate(np.r_[y0 + delta, w], other, 0.02, absolute)
    np.testing.assert_allclose(fixed.position[-1], y0 + delta, atol=0.02)  # an absolute goal is reached from anywhere


def test_an_unscaled_forcing_term_does_not_depend_on_the_start():
    from mindseye.collect.control.dmp import forcing

    rng = np.random.default_rng(5)
    t = np.linspace(0.0, 1.5, 20)
    g, w = rng.normal(0, 0.5, 7), rng.normal(0, 40, (7, 4))
    scaled, unscaled = DMPConfig(), DMPConfig(scaling="none")
    y0, y1 = rng.normal(0, 0.3, 7), rng.normal(0, 0.3, 7)
    np.testing.assert_allclose(forcing(t, g, y0, w, unscaled), forcing(t, g, y1, w, unscaled))
    ratio = forcing(t, g, y0, w, scaled) / forcing(t, g, y0, w, unscaled)
    np.testing.assert_allclose(ratio, np.broadcast_to(g - y0, ratio.shape))


def _array_recurrence(theta, y0, dt, cfg, limits):
    """The recurrence on (n,) arrays, step by step: what integrate computed before it ran on floats."""
    from mindseye.collect.control.dmp import forcing

    y0 = np.ravel(np.asarray(y0, float))
    g, w = split_params(theta, len(y0), cfg)
    steps = int(round((cfg.duration + cfg.settle) / dt))
    ts = np.arange(steps + 1) * dt
    f = forcing(ts[:-1] + dt / 2, g, y0, w, cfg)
    ad, bd = discretize(dt, cfg)
    e, z = y0 - g, np.zeros(len(y0))
    pos, vel = [y0], [np.zeros(len(y0))]
    clipped = 0
    for k in range(steps):
        e, z = ad[0, 0] * e + ad[0, 1] * z + bd[0] * f[k], ad[1, 0] * e + ad[1, 1] * z + bd[1] * f[k]
        y = e + g
        out = np.zeros(len(y0), bool) if limits is None else (y < limits[:, 0]) | (y > limits[:, 1])
        if out.any():
            clipped += 1
            y = np.clip(y, limits[:, 0], limits[:, 1])
            e, z = y - g, np.where(out, 0.0, z)
        pos.append(y)
        vel.append(z / cfg.duration)
    return np.array(pos), np.array(vel), clipped


@pytest.fixture(params=["compiled", "reference"])
def recurrence(request, monkeypatch):
    """Each test below runs with the compiled recurrence (dmp_native) and with the reference on floats."""
    monkeypatch.setenv("MINDSEYE_NATIVE", "1" if request.param == "compiled" else "0")
    return request.param


def test_random_dmps_stay_inside_the_icub_joint_limits_and_are_the_array_recurrence_to_the_bit(small_scene, recurrence):
    limits = small_scene.arm_range
    rng = np.random.default_rng(3)
    clipped = 0
    for _ in range(50):
        theta = np.r_[rng.uniform(limits[:, 0], limits[:, 1]), rng.normal(0.0, 300.0, 28)]
        y0 = rng.uniform(limits[:, 0], limits[:, 1])
        traj = integrate(theta, y0, 0.02, CFG, limits)
        assert (traj.position >= limits[:, 0]).all() and (traj.position <= limits[:, 1]).all()
        pos, vel, n = _array_recurrence(theta, y0, 0.02, CFG, limits)
        assert traj.position.tobytes() == pos.tobytes() and traj.velocity.tobytes() == vel.tobytes()
        assert traj.clipped == n
        clipped += n > 0
    assert clipped > 5  # the shape weights really push some of them into the limits (every joint's state rewritten)


@pytest.mark.parametrize(
    "case",
    ["no limits", "nan goal", "nan weight", "signed zero at a limit", "both sides", "no steps", "one joint"],
)
def test_the_recurrence_edge_cases_are_the_array_recurrence_to_the_bit(case, recurrence):
    cfg, dt, n = CFG, 0.02, 3
    limits = np.tile([-1.0, 1.0], (n, 1))
    goal, weights, y0 = np.array([0.5, -0.2, 0.1]), np.zeros((n, cfg.n_basis)), np.zeros(n)
    if case == "no limits":
        limits, weights = None, np.full((n, cfg.n_basis), 900.0)
    elif case == "nan goal":
        goal[1] = np.nan
        weights[0] = 900.0  # joint 0 clips while joint 1 is NaN
    elif case == "nan weight":
        weights[2, 1] = np.nan
    elif case == "signed zero at a limit":
        limits[1] = (-1.0, -0.0)  # joint 1 stays at exactly 0.0 while joint 0 clips: np.clip gives -0.0
        goal = np.array([5.0, 0.0, 0.0])
    elif case == "both sides":
        weights[0], weights[1] = 2000.0, -2000.0
    elif case == "no steps":
        dt = 10.0  # longer than the movement: no step at all
    elif case == "one joint":
        n, limits, goal, weights, y0 = 1, np.array([[-0.3, 0.3]]), np.array([0.29]), np.full((1, cfg.n_basis), 900.0), 0.0
    theta = np.r_[goal, weights.ravel()]
    traj = integrate(theta, y0, dt, cfg, limits)
    pos, vel, clipped = _array_recurrence(theta, y0, dt, cfg, limits)
    assert traj.position.tobytes() == pos.tobytes() and traj.velocity.tobytes() == vel.tobytes()
    assert traj.clipped == clipped
    if case in ("signed zero at a limit", "both sides", "one joint"):
        assert clipped > 0
