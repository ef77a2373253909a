"""Tests of tpdmp.core.dmp: forcing targets, exact rollout, reference integrators, RBFs, resampling.

Oracles are independent of the code under test: ``scipy.integrate.solve_ivp`` on the continuous
transformation system, closed-form limits of docs/method.rst §1.2, analytic derivatives of the
obstacle demos (conftest), and exactness of linear interpolation / finite differences on
polynomials.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from conftest import OBSTACLE_T, obstacle_demos
from dmp_reference import integrate_reference, rollout_loop
from tpdmp.core import dmp

K = dmp.K_DEFAULT
D = dmp.critical_damping(K)
ALPHA = dmp.ALPHA_S_DEFAULT


# ----------------------------------------------------------------------------------------------
# Independent reference: the continuous ODE integrated by solve_ivp
# ----------------------------------------------------------------------------------------------


def ivp_rollout(F0, F1, start, goal, tau, dt, k=K, d=D, alpha_s=ALPHA, v0=None, s_init=1.0,
                gating=False):
    """Integrate ``tau v' = k(g-x) - d v - k(g-x0) s + s k F``, ``tau x' = v`` with solve_ivp.

    On interval j the forcing is linear in time from F0[j] to F1[j] (gated, if asked, by
    ``1 - s**10`` at the two sample times), goal held per interval; s is the exact exponential.
    """
    F0 = np.asarray(F0, float)
    F1 = np.asarray(F1, float)
    m, nd = F0.shape
    start = np.asarray(start, float)
    goal = np.broadcast_to(np.asarray(goal, float), (m, nd))
    x = start.copy()
    v = np.zeros(nd) if v0 is None else np.asarray(v0, float).copy()
    xs, vs = [x.copy()], [v.copy()]

    def s_of(t):
        return s_init * np.exp(-alpha_s * t / tau)

    for j in range(m):
        t0 = j * dt
        f0, f1 = F0[j], F1[j]
        if gating:
            f0 = (1 - s_of(t0) ** 10) * f0
            f1 = (1 - s_of(t0 + dt) ** 10) * f1

        def rhs(t, z, f0=f0, f1=f1, g=goal[j], t0=t0):
            xx, vv = z[:nd], z[nd:]
            s = s_of(t)
            lam = (t - t0) / dt
            F = (1 - lam) * f0 + lam * f1
            vdot = (k * (g - xx) - d * vv - k * (g - start) * s + s * k * F) / tau
            return np.concatenate([vv / tau, vdot])

        sol = solve_ivp(rhs, (t0, t0 + dt), np.concatenate([x, v]), method="DOP853",
                        rtol=1e-11, atol=1e-13)
        assert sol.success
        x, v = sol.y[:nd, -1], sol.y[nd:, -1]
        xs.append(x.copy())
        vs.append(v.copy())
    return np.array(xs), np.array(vs) / tau


def interp_in_s(s_query, s_demo, F_demo):
    """Linear interpolation of F_tar(s) (s decreasing along the demo)."""
    return np.stack(
        [np.interp(s_query, s_demo[::-1], F_demo[::-1, j]) for j in range(F_demo.shape[1])],
        axis=1,
    )


# ----------------------------------------------------------------------------------------------
# Exact rollout vs continuous ODE, vs step recurrence
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "n, tau, gating, per_interval_goal, with_v0, s_init",
    [
        (60, 1.0, False, False, False, 1.0),
        (60, 1.0, True, False, False, 1.0),
        (5, 0.7, False, False, False, 1.0),  # large dt: 4 samples over the movement
        (5, 0.7, True, True, True, 1.0),
        (40, 2.5, False, True, True, 0.3),
        (3, 1.0, True, False, True, 1.0),  # dt = tau / 2
    ],
)
def test_rollout_matches_solve_ivp(n, tau, gating, per_interval_goal, with_v0, s_init):
    rng = np.random.default_rng(n + int(10 * tau))
    dt = tau / (n - 1)
    F = rng.normal(size=(n, 3))
    start = rng.normal(size=3)
    goal = rng.normal(size=(n - 1, 3)) if per_interval_goal else rng.normal(size=3)
    v0 = rng.normal(size=3) if with_v0 else None
    x, xd = dmp.rollout(F[:-1], F[1:], start, goal, tau, dt, v0=v0, s_init=s_init,
                        gating=gating)
    xr, xdr = ivp_rollout(F[:-1], F[1:], start, goal, tau, dt, v0=v0, s_init=s_init,
                          gating=gating)
    np.testing.assert_allclose(x, xr, atol=1e-8, rtol=0)
    np.testing.assert_allclose(xd * tau, xdr * tau, atol=1e-8, rtol=0)


def test_rollout_zero_order_hold_matches_solve_ivp():
    rng = np.random.default_rng(7)
    n, tau = 8, 1.2
    dt = tau / (n - 1)
    F = rng.normal(size=(n - 1, 2))
    x, _ = dmp.rollout(F, F, [0.1, -0.2], [1.0, 0.5], tau, dt)
    xr, _ = ivp_rollout(F, F, [0.1, -0.2], [1.0, 0.5], tau, dt)
    np.testing.assert_allclose(x, xr, atol=1e-8, rtol=0)


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(2, 80),
    n_dofs=st.integers(1, 3),
    tau=st.floats(0.2, 5.0),
    k=st.floats(10.0, 400.0),
    alpha_s=st.floats(1.0, 8.0),
    gating=st.booleans(),
    per_interval_goal=st.booleans(),
    with_v0=st.booleans(),
    s_init=st.floats(0.05, 1.0),
)
def test_rollout_equals_step_loop(seed, n, n_dofs, tau, k, alpha_s, gating, per_interval_goal,
                                  with_v0, s_init):
    rng = np.random.default_rng(seed)
    dt = tau / (n - 1)
    d = rng.uniform(0.5, 2.0) * dmp.critical_damping(k)
    F0 = rng.normal(size=(n - 1, n_dofs))
    F1 = rng.normal(size=(n - 1, n_dofs))
    start = rng.normal(size=n_dofs)
    goal = rng.normal(size=(n - 1, n_dofs) if per_interval_goal else n_dofs)
    v0 = rng.normal(size=n_dofs) if with_v0 else None
    kw = dict(k=k, d=d, alpha_s=alpha_s, v0=v0, s_init=s_init, gating=gating)
    x, xd = dmp.rollout(F0, F1, start, goal, tau, dt, **kw)
    xl, xdl = rollout_loop(F0, F1, start, goal, tau, dt, **kw)
    scale = 1.0 + np.abs(xl).max()
    np.testing.assert_allclose(x, xl, atol=1e-12 * scale, rtol=0)
    np.testing.assert_allclose(xd * tau, xdl * tau, atol=1e-12 * (1.0 + np.abs(xdl * tau).max()),
                               rtol=0)


def test_rollout_loop_accepts_lists_and_per_interval_goals():
    """Regression: rollout_loop ("parameters as rollout") failed on list start/goal and on a
    per-interval goal array, and had no v0; it now mirrors rollout."""
    F = [[0.2], [0.1], [-0.3]]
    x, xd = dmp.rollout(F, F, [0.0], [1.0], 1.0, 0.5)
    xl, xdl = rollout_loop(F, F, [0.0], [1.0], 1.0, 0.5)
    np.testing.assert_allclose(xl, x, atol=1e-13)
    goals = np.array([[1.0], [0.5], [2.0]])
    x, xd = dmp.rollout(F, F, [0.0], goals, 1.0, 0.5, v0=[0.4])
    xl, xdl = rollout_loop(F, F, [0.0], goals, 1.0, 0.5, v0=[0.4])
    np.testing.assert_allclose(xl, x, atol=1e-13)
    np.testing.assert_allclose(xdl, xd, atol=1e-13)


def test_free_response_is_critically_damped_closed_form():
    """F = g - x0 cancels the phase terms: x(t) = g + (e0 + (w e0 + e0') t) exp(-w t)."""
    tau, n = 0.8, 30
    dt = tau / (n - 1)
    g, x0, xd0 = 0.4, -0.3, 1.5
    F = np.full((n - 1, 1), g - x0)
    x, xd = dmp.rollout(F, F, [x0], [g], tau, dt, v0=[xd0 * tau])
    w = np.sqrt(K) / tau
    t = np.arange(n) * dt
    e0 = x0 - g
    expected = g + (e0 + (w * e0 + xd0) * t) * np.exp(-w * t)
    np.testing.assert_allclose(x[:, 0], expected, atol=1e-12)


# ----------------------------------------------------------------------------------------------
# Reproduction, goal change, temporal scaling
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("family", ["prop", "shape"])
@pytest.mark.parametrize("T", OBSTACLE_T)
def test_exact_forcing_target_reproduces_demo(family, T):
    t, X = obstacle_demos(family, [T])
    X = X[0]
    dt = t[1] - t[0]
    s, F = dmp.forcing_targets(X, dt)  # finite differences, as in the paper
    x, _ = dmp.rollout(F[:-1], F[1:], X[0], X[-1], t[-1], dt)
    err = np.abs(x - X).max(axis=0) / np.ptp(X, axis=0)
    assert np.all(err < 1e-3), err


def test_new_goal_is_reached_after_tau():
    t, X = obstacle_demos("shape", [0.1598])
    X = X[0]
    dt = t[1] - t[0]
    n = len(t)
    _, F = dmp.forcing_targets(X, dt)
    m = n - 1
    Fpad = np.vstack([F, np.repeat(F[-1:], 2 * m, axis=0)])  # hold F after tau (s -> 0)
    goal = np.array([0.8, 0.25])  # new goal, including y where the demo has g = x0
    x, xd = dmp.rollout(Fpad[:-1], Fpad[1:], X[0], goal, t[-1], dt)
    dist = np.abs(x[[m, 2 * m, 3 * m]] - goal).max(axis=1)
    assert dist[0] > dist[1] > dist[2]
    assert dist[2] < 1e-5
    assert np.abs(xd[-1]).max() < 1e-4


def test_temporal_scaling_same_samples_is_exact():
    """With the same samples, tau' = 2 tau and dt' = 2 dt is the same system in scaled time."""
    rng = np.random.default_rng(3)
    n, tau = 50, 1.0
    dt = tau / (n - 1)
    F = rng.normal(size=(n, 2))
    x, xd = dmp.rollout(F[:-1], F[1:], [0.0, 0.1], [0.5, -0.2], tau, dt)
    x2, xd2 = dmp.rollout(F[:-1], F[1:], [0.0, 0.1], [0.5, -0.2], 2 * tau, 2 * dt)
    np.testing.assert_allclose(x2, x, atol=1e-12)
    np.testing.assert_allclose(xd2, xd / 2, atol=1e-12)


@pytest.mark.parametrize("family", ["prop", "shape"])
def test_temporal_scaling_half_speed(family):
    """A rollout over 2 tau with the same F(s) traces the path at half speed: x'(2t) = x(t)."""
    t, X = obstacle_demos(family, [0.1598])
    X = X[0]
    dt = t[1] - t[0]
    tau = t[-1]
    s, F = dmp.forcing_targets(X, dt)
    x, xd = dmp.rollout(F[:-1], F[1:], X[0], X[-1], tau, dt)
    n2 = 2 * len(t) - 1
    t2 = np.linspace(0.0, 2 * tau, n2)
    s2 = dmp.phase(t2, 2 * tau)
    F2 = interp_in_s(s2, s, F)  # same learned F(s), evaluated at the new phases
    x2, xd2 = dmp.rollout(F2[:-1], F2[1:], X[0], X[-1], 2 * tau, t2[1])
    rng_ = np.ptp(X, axis=0)
    # both are first-order holds of the same F(s); they differ by O(dt^2) hold error
    assert np.all(np.abs(x2[::2] - x).max(axis=0) / rng_ < 1e-4)
    assert np.all(np.abs(2 * xd2[::2] - xd).max(axis=0) / np.abs(xd).max(axis=0) < 1e-3)


# ----------------------------------------------------------------------------------------------
# Forcing targets (docs/method.rst §1.2)
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("tau", [1.0, 2.0])
def test_forcing_target_at_start_at_rest(tau):
    """x = A (1 - cos(pi t / tau)) / 2 starts at rest with xdd_0 = A pi^2 / (2 tau^2)."""
    n = 101
    t = np.linspace(0.0, tau, n)
    A = np.array([0.7, -0.3])
    w = np.pi / tau
    X = 0.1 + A * (1 - np.cos(w * t[:, None])) / 2
    Xd = A * w * np.sin(w * t[:, None]) / 2
    Xdd = A * w**2 * np.cos(w * t[:, None]) / 2
    s, F = dmp.forcing_targets(X, t[1], velocities=Xd, accelerations=Xdd)
    assert s[0] == 1.0
    np.testing.assert_allclose(s[-1], 0.01, rtol=1e-12)
    np.testing.assert_allclose(F[0], tau**2 * (A * np.pi**2 / (2 * tau**2)) / K, rtol=1e-12)


def test_forcing_target_at_end_at_rest(obstacle):
    """At the end, at rest at g: F_tar -> g - x0 (not 0)."""
    t, X, Xd, Xdd = obstacle
    dt = t[1] - t[0]
    # shift and scale so that g - x0 is non-trivial in both DOFs
    # add a linear map of x to y so that g - x0 is non-zero in both DOFs
    M = np.array([[1.0, 0.3], [0.0, 1.0]])
    X, Xd, Xdd = X @ M + np.array([0.2, 0.0]), Xd @ M, Xdd @ M
    _, F = dmp.forcing_targets(X, dt, velocities=Xd, accelerations=Xdd)
    np.testing.assert_allclose(F[:, -1], [[0.5, 0.15]] * 2, atol=1e-9)
    np.testing.assert_allclose(F[:, 0], 0.0, atol=1e-12)  # min-jerk starts with xdd = 0


@settings(max_examples=30, deadline=None)
@given(
    coef=st.lists(st.floats(-2, 2), min_size=4, max_size=4),
    tau=st.floats(0.3, 3.0),
    k=st.floats(10.0, 300.0),
    alpha_s=st.floats(1.0, 7.0),
)
def test_forcing_target_solves_the_transformation_system(coef, tau, k, alpha_s):
    """Plugging F_tar into the transformation system returns the demo's acceleration."""
    n = 30
    t = np.linspace(0.0, tau, n)
    c = np.asarray(coef)
    x = (c[0] + c[1] * t + c[2] * t**2 + c[3] * t**3)[:, None]
    xd = (c[1] + 2 * c[2] * t + 3 * c[3] * t**2)[:, None]
    xdd = (2 * c[2] + 6 * c[3] * t)[:, None]
    d = dmp.critical_damping(k)
    s, F = dmp.forcing_targets(x, t[1], tau, alpha_s, k, velocities=xd, accelerations=xdd)
    np.testing.assert_allclose(s, np.exp(-alpha_s * t / tau), rtol=1e-12)
    g, x0 = x[-1], x[0]
    sc = s[:, None]
    acc = (k * (g - x) - d * tau * xd - k * (g - x0) * sc + sc * k * F) / tau**2
    np.testing.assert_allclose(acc, xdd, atol=1e-8 * (1 + np.abs(xdd).max() + np.abs(x).max()))


def test_finite_difference_forcing_target_matches_analytic(obstacle):
    t, X, Xd, Xdd = obstacle
    dt = t[1] - t[0]
    s, Fa = dmp.forcing_targets(X, dt, velocities=Xd, accelerations=Xdd)
    _, Ff = dmp.forcing_targets(X, dt)
    rng_ = np.ptp(Fa, axis=-2)
    # the forcing actually applied is s k F: its FD error is small everywhere
    assert np.all((np.abs(Ff - Fa) * s[:, None]).max(axis=-2) / rng_ < 1e-3)
    # and the interior error is small even without the s weight
    assert np.all(np.abs(Ff - Fa)[:, 5:-5].max(axis=-2) / rng_ < 2e-3)


def test_finite_difference_forcing_target_converges_second_order():
    errs = []
    for n in (200, 400, 800):
        t, X, Xd, Xdd = obstacle_demos("shape", [0.1598], n_steps=n, with_derivatives=True)
        s, Fa = dmp.forcing_targets(X, t[1], velocities=Xd, accelerations=Xdd)
        _, Ff = dmp.forcing_targets(X, t[1])
        # interior (fixed time window away from the ends)
        mask = (t > 0.05) & (t < 0.95)
        errs.append(np.abs(Ff - Fa)[:, mask].max())
    assert errs[0] / errs[1] > 3.5 and errs[1] / errs[2] > 3.5, errs


def test_derivatives_exact_on_quadratics():
    t = np.linspace(0.0, 2.0, 17)
    dt = t[1]
    X = np.stack([1 + 2 * t - 3 * t**2, -0.5 * t**2], axis=1)
    xd, xdd = dmp.derivatives(X[None], dt)
    np.testing.assert_allclose(xd[0], np.stack([2 - 6 * t, -t], 1), atol=1e-11)
    np.testing.assert_allclose(xdd[0], np.stack([np.full_like(t, -6), np.full_like(t, -1)], 1),
                               atol=1e-10)


def test_batched_forcing_targets_equal_single():
    t, X = obstacle_demos("shape", OBSTACLE_T)
    s, F = dmp.forcing_targets(X, t[1])
    for o in range(2):
        so, Fo = dmp.forcing_targets(X[o], t[1])
        np.testing.assert_array_equal(so, s)
        np.testing.assert_allclose(Fo, F[o], rtol=0, atol=1e-14)


# ----------------------------------------------------------------------------------------------
# Reference integrator
# ----------------------------------------------------------------------------------------------


def test_integrate_reference_converges_to_exact_rollout():
    """F(s) = a + b ln s is linear in time, so the first-order-hold rollout is exact for it."""
    tau, n = 1.3, 40
    t = np.linspace(0.0, tau, n)
    a = np.array([0.3, -1.0])
    b = np.array([0.5, 2.0])

    def forcing(s):
        return a + b * np.log(s)

    s = dmp.phase(t, tau)
    Fs = np.array([forcing(si) for si in s])
    start, goal = np.array([0.1, 0.2]), np.array([0.7, -0.3])
    x_exact, _ = dmp.rollout(Fs[:-1], Fs[1:], start, goal, tau, t[1])
    x_ivp, _ = ivp_rollout(Fs[:-1], Fs[1:], start, goal, tau, t[1])
    np.testing.assert_allclose(x_exact, x_ivp, atol=1e-8)
    errs = [
        np.abs(integrate_reference(forcing, start, goal, tau, t, n_sub=ns) - x_exact).max()
        for ns in (1, 2, 4, 8, 16, 32, 64)
    ]
    assert all(e1 > e2 for e1, e2 in zip(errs, errs[1:], strict=False)), errs
    # semi-implicit Euler is first order: halving h halves the error
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    assert np.all(ratios > 1.8), ratios
    assert errs[-1] < 5e-3 * np.ptp(x_exact, axis=0).min()


# ----------------------------------------------------------------------------------------------
# RBF forcing terms
# ----------------------------------------------------------------------------------------------


@settings(max_examples=30, deadline=None)
@given(
    n_basis=st.integers(2, 40),
    alpha_s=st.floats(0.5, 8.0),
    s=st.lists(st.floats(0.0, 1.5), min_size=1, max_size=20),
)
def test_rbf_features_partition_of_unity(n_basis, alpha_s, s):
    c, h = dmp.rbf_centers_widths(n_basis, alpha_s)
    Phi = dmp.rbf_features(np.array(s), c, h)
    assert Phi.shape == (len(s), n_basis)
    assert np.all(Phi >= 0)
    np.testing.assert_allclose(Phi.sum(axis=1), 1.0, rtol=1e-12)


def test_rbf_centers_equally_spaced_in_time_and_cross_at_half():
    n_basis = 10
    c, h = dmp.rbf_centers_widths(n_basis, ALPHA)
    # centres are the phases at equally spaced times over [0, tau]
    np.testing.assert_allclose(c, dmp.phase(np.linspace(0, 1, n_basis), 1.0, ALPHA), rtol=1e-12)
    mid = 0.5 * (c[:-1] + c[1:])
    np.testing.assert_allclose(np.exp(-h[:-1] * (mid - c[:-1]) ** 2), 0.5, rtol=1e-12)
    np.testing.assert_allclose(np.exp(-h[:-1] * (mid - c[1:]) ** 2), 0.5, rtol=1e-12)
    with pytest.raises(ValueError, match="n_basis"):
        dmp.rbf_centers_widths(1)
    with pytest.raises(ValueError, match="n_basis must be an integer"):  # 2.5 gave 3 basis
        dmp.rbf_centers_widths(2.5)  # functions spaced for 2.5


def test_fit_rbf_weights_recovers_function_in_span():
    rng = np.random.default_rng(0)
    c, h = dmp.rbf_centers_widths(12)
    s = dmp.phase(np.linspace(0, 1, 200), 1.0)
    Phi = dmp.rbf_features(s, c, h)
    w_true = rng.normal(size=(12, 2))
    F = Phi @ w_true
    w = dmp.fit_rbf_weights(Phi, F)
    np.testing.assert_allclose(Phi @ w, F, atol=1e-5 * np.abs(F).max())
    # and the weights are the least-squares solution (ridge only at rounding level)
    w_ls = np.linalg.lstsq(Phi, F, rcond=None)[0]
    np.testing.assert_allclose(Phi @ w, Phi @ w_ls, atol=1e-5 * np.abs(F).max())


# ----------------------------------------------------------------------------------------------
# Resampling
# ----------------------------------------------------------------------------------------------


def test_resample_demos_linear_signals_closed_form():
    """Linear signals on different durations/lengths/offsets map onto a common grid exactly."""
    spans = [1.0, 2.0, 0.5]
    offsets = [0.0, 3.0, -1.0]
    lengths = [50, 80, 31]
    a = np.array([[0.0, 1.0], [2.0, -1.0], [0.5, 0.5]])
    b = np.array([[1.0, -2.0], [0.3, 0.7], [4.0, 0.0]])
    demos, times = [], []
    for o in range(3):
        to = offsets[o] + np.linspace(0.0, spans[o], lengths[o])
        times.append(to)
        demos.append(a[o] + b[o] * to[:, None])
    t, P, dur = dmp.resample_demos(demos, times)
    assert dur == pytest.approx(np.mean(spans), rel=1e-14)
    assert P.shape == (3, max(lengths), 2)
    np.testing.assert_allclose(t, np.linspace(0, dur, max(lengths)), atol=1e-14)
    u = t / dur
    for o in range(3):
        expected = a[o] + b[o] * (offsets[o] + u[:, None] * spans[o])
        np.testing.assert_allclose(P[o], expected, atol=1e-12)
    # explicit grid
    t, P, dur = dmp.resample_demos(demos, times, n_steps=7, duration=4.0)
    assert dur == 4.0 and P.shape == (3, 7, 2)
    np.testing.assert_allclose(t, np.linspace(0, 4.0, 7), atol=1e-14)
    np.testing.assert_allclose(P[1], a[1] + b[1] * (3.0 + np.linspace(0, 1, 7)[:, None] * 2.0),
                               atol=1e-12)


def test_resample_demos_default_times_span_one_second():
    demos = [np.linspace(0, 1, 10)[:, None], np.linspace(0, 2, 25)[:, None]]
    t, P, dur = dmp.resample_demos(demos)
    assert dur == 1.0
    np.testing.assert_allclose(P[0, :, 0], t, atol=1e-14)
    np.testing.assert_allclose(P[1, :, 0], 2 * t, atol=1e-14)


def test_resample_demos_rejects_zero_duration():
    demos = [np.zeros((3, 1)), np.zeros((3, 1))]
    with pytest.raises(ValueError, match="times\\[1\\]"):
        dmp.resample_demos(demos, [np.arange(3.0), np.zeros(3)])
    with pytest.raises(ValueError, match="duration"):
        dmp.resample_demos(demos, duration=0.0)


def test_gate_closed_form():
    s = np.array([1.0, 0.9, 0.5, 0.0])
    F = np.ones((4, 2))
    np.testing.assert_allclose(dmp.gate(F, s), (1 - s**10)[:, None] * F, rtol=1e-15)
    assert np.all(dmp.gate(F, s)[0] == 0.0)


def test_check_times_grid():
    dt, t = dmp.check_times_grid(2.0, 5)
    assert dt == 0.5
    np.testing.assert_allclose(t, [0, 0.5, 1, 1.5, 2])
    with pytest.raises(ValueError, match="duration"):
        dmp.check_times_grid(0.0, 5)
    with pytest.raises(ValueError, match="n_steps"):
        dmp.check_times_grid(1.0, 1)
    with pytest.raises(ValueError, match="n_steps must be an integer"):  # was a TypeError
        dmp.check_times_grid(1.0, 5.0)


def test_building_blocks_name_a_bad_constant_instead_of_dividing_by_zero():
    F = np.zeros((4, 2))
    for kw, match in (({"dt": 0.0}, "dt must be > 0"), ({"tau": -1.0}, "tau must be > 0"),
                      ({"k": 0.0}, "k must be > 0"), ({"alpha_s": np.nan}, "alpha_s must be > 0"),
                      ({"d": -1.0}, "d must be >= 0")):
        args = {"tau": 1.0, "dt": 0.25, "k": 100.0, "d": None, "alpha_s": 3.0, **kw}
        with pytest.raises(ValueError, match=match):
            dmp.rollout(F, F, np.zeros(2), np.ones(2), **args)
    with pytest.raises(ValueError, match="tau must be > 0"):
        dmp.phase([0.1], 0.0)
    with pytest.raises(ValueError, match="dt must be > 0"):
        dmp.derivatives(np.zeros((5, 2)), 0.0)
    with pytest.raises(ValueError, match="k must be >= 0"):
        dmp.critical_damping(-1.0)
    with pytest.raises(ValueError, match=r"positions must have shape \(\.\.\., n_steps, n_dofs\)"):
        dmp.noise_std(np.zeros(30))


@pytest.mark.parametrize("n", [2, 3, 57])
@pytest.mark.parametrize("gating", [False, True])
def test_end_response_equals_the_last_sample_of_the_rollout(n, gating):
    """The end state as a linear map of start, goal and forcing term (no rollout) equals the
    rollout's last sample (the rollout loop of exact steps is the reference)."""
    rng = np.random.default_rng(n)
    tau, k = 1.3, 1000.0
    d = dmp.critical_damping(k)
    F = rng.normal(size=(n, 3))
    x0, g = rng.normal(size=3), rng.normal(size=3)
    dt = float(np.linspace(0.0, tau, n)[1])
    x, xd = rollout_loop(F[:-1], F[1:], x0, g, tau, dt, k, d, ALPHA, gating=gating)
    r = dmp.end_response(n, tau, k, d, ALPHA, gating)
    e = r.end_state(r.forcing_gain.T @ F, x0, g)
    np.testing.assert_allclose(e[0], x[-1], rtol=0, atol=1e-14 * (1 + np.abs(x).max()))
    np.testing.assert_allclose(e[1], xd[-1], rtol=0, atol=1e-14 * (1 + np.abs(xd).max()))
