"""Behavioural tests of the baselines (docs/method.rst §6) on the obstacle demos of §7.1."""

from __future__ import annotations

import contextlib
import sys
import warnings

import numpy as np
import pytest

from tpdmp import ExtrapolationWarning
from tpdmp.baselines import (
    GPR1S,
    GPR2S,
    LWR2S,
    TPGMM,
    Linear2S,
    obstacle_frames,
    product_of_gaussians,
)
from tpdmp.baselines._twostep import fit_demo_weights
from tpdmp.core import dmp, gmm

T_DEMO = np.array([0.0903, 0.1598])
N_STEPS = 200


@pytest.fixture(scope="module", autouse=True)
def single_blas_thread():
    """One BLAS thread: the GP fits are small, and threads only contend on a busy machine."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover
        ctx = contextlib.nullcontext()
    else:
        ctx = threadpool_limits(limits=1, user_api="blas")
    with ctx:
        yield


def min_jerk(u: np.ndarray) -> np.ndarray:
    return 10 * u**3 - 15 * u**4 + 6 * u**5


def obstacle_demo(T: float, shape: bool = False, n: int = N_STEPS) -> np.ndarray:
    """§7.1: x = 0.5 mj(u), y = T sin^2(pi mj(u)); 'shape': exponent p(T) = 2 + 10 (T - 0.0903)."""
    m = min_jerk(np.linspace(0.0, 1.0, n))
    p = 2.0 + 10.0 * (T - 0.0903) if shape else 2.0
    return np.column_stack([0.5 * m, T * np.sin(np.pi * m) ** p])


@pytest.fixture(scope="module")
def prop_demos() -> list[np.ndarray]:
    return [obstacle_demo(T) for T in T_DEMO]


@pytest.fixture(scope="module")
def shape_demos() -> list[np.ndarray]:
    return [obstacle_demo(T, shape=True) for T in T_DEMO]


@pytest.fixture(scope="module")
def lwr(prop_demos):
    return LWR2S().fit(prop_demos, T_DEMO[:, None])


@pytest.fixture(scope="module")
def gpr2(prop_demos):
    return GPR2S().fit(prop_demos, T_DEMO[:, None])


@pytest.fixture(scope="module")
def gpr1(prop_demos):
    return GPR1S(n_restarts=0).fit(prop_demos, T_DEMO[:, None])


@pytest.fixture(scope="module")
def linear(prop_demos):
    return Linear2S().fit(prop_demos, T_DEMO[:, None])


@pytest.fixture(scope="module")
def tpgmm(prop_demos):
    return TPGMM().fit(prop_demos, T_DEMO[:, None])


@pytest.fixture(scope="module")
def models(lwr, gpr2, gpr1, linear, tpgmm):
    return {"LWR2S": lwr, "GPR2S": gpr2, "GPR1S": gpr1, "Linear2S": linear, "TPGMM": tpgmm}


def peak(model, T) -> float:
    return float(model.generate([T])[1][:, 1].max())


# ------------------------------------------------------------------------------------------------
# Reproduction of the demonstrations at their own task parameters
# ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["LWR2S", "GPR2S", "GPR1S", "Linear2S"])
def test_dmp_baselines_reproduce_demos_at_own_T(models, prop_demos, name):
    model = models[name]
    for T, demo in zip(T_DEMO, prop_demos, strict=True):
        t, x = model.generate([T])
        assert t.shape == (N_STEPS,) and x.shape == (N_STEPS, 2)
        assert abs(x[:, 1].max() - T) < 2e-3
        # 10 RBFs per DOF limit the fidelity to a few mm; the start and goal are exact.
        assert np.abs(x - demo).max() < 1e-2
        np.testing.assert_allclose(x[0], demo[0], atol=1e-12)
        np.testing.assert_allclose(x[-1], demo[-1], atol=2e-3)


@pytest.mark.parametrize("cls", [LWR2S, Linear2S])
def test_two_step_recovers_demo_parameters_at_own_T(shape_demos, cls):
    model = cls().fit(shape_demos, T_DEMO[:, None])
    theta = model.predict_params(T_DEMO[:, None])
    # LWR: the kernel two spacings away (weight 2^-16) is an equal blend of both demos
    spread = np.abs(model.demo_params_[1] - model.demo_params_[0]).max()
    assert np.abs(theta - model.demo_params_).max() < 1e-4 * spread


def test_step_one_weights_recover_an_rbf_forcing_term():
    rng = np.random.default_rng(0)
    c, h = dmp.rbf_centers_widths(10)
    s = dmp.phase(np.linspace(0, 1, 200), 1.0)
    w_true = rng.normal(size=(2, 3, 10))  # (demos, dofs, basis)
    Phi = dmp.rbf_features(s, c, h)
    F = np.einsum("nb,odb->ond", Phi, w_true)
    np.testing.assert_allclose(fit_demo_weights(s, F, c, h, "ls"), w_true, atol=1e-5)
    # per-kernel LWR: locally weighted means, so a constant target gives constant weights
    const = np.full((2, 200, 3), 0.7)
    np.testing.assert_allclose(fit_demo_weights(s, const, c, h, "lwr"), 0.7, rtol=1e-12)


@pytest.mark.parametrize("name", ["LWR2S", "GPR2S", "Linear2S", "TPGMM"])
def test_get_params_clones_the_estimator(models, prop_demos, name):
    model = models[name]
    clone = type(model)(**model.get_params()).fit(prop_demos, T_DEMO[:, None])
    np.testing.assert_allclose(clone.generate([0.13])[1], model.generate([0.13])[1],
                               atol=1e-12)


def test_more_basis_functions_reproduce_better(prop_demos):
    errs = []
    for n_basis in (10, 30):
        m = LWR2S(n_basis=n_basis).fit(prop_demos, T_DEMO[:, None])
        errs.append(np.abs(m.generate([T_DEMO[1]])[1] - prop_demos[1]).max())
    assert errs[1] < 0.2 * errs[0]


# ------------------------------------------------------------------------------------------------
# Extrapolation behaviour
# ------------------------------------------------------------------------------------------------


def test_lwr2s_saturates_outside_demo_range(lwr):
    top, bottom = peak(lwr, T_DEMO[1]), peak(lwr, T_DEMO[0])
    for T in (0.2, 0.26405, 1.0, 50.0):
        assert abs(peak(lwr, T) - top) < 2e-3
    for T in (0.05, 0.0, -10.0):
        assert abs(peak(lwr, T) - bottom) < 2e-3


def test_lwr2s_far_kernels_do_not_underflow(lwr):
    # exp(-h (T - c)^2) underflows to 0 for every kernel; log-space normalization does not.
    theta = lwr.predict_params([[1e4], [-1e4]])
    assert np.all(np.isfinite(theta))
    np.testing.assert_allclose(theta[0], lwr.local_params_[-1], rtol=1e-12)
    np.testing.assert_allclose(theta[1], lwr.local_params_[0], rtol=1e-12)


def test_lwr2s_two_task_dims_uses_tensor_grid(prop_demos):
    heights = np.array([0.09, 0.12, 0.16])
    demos = [obstacle_demo(h) for h in heights]
    T = np.column_stack([heights, [0.0, 1.0, 0.5]])  # a second task dimension
    m = LWR2S(n_task_kernels=5).fit(demos, T)
    assert m.kernel_centers_.shape == (25, 2)
    np.testing.assert_allclose(np.unique(m.kernel_centers_[:, 1]), np.linspace(0, 1, 5))
    theta = m.predict_params([[1e3, -1e3]])  # far corner: the local model of that corner
    corner = np.argmin(m.kernel_centers_[:, 1] - m.kernel_centers_[:, 0])
    np.testing.assert_allclose(theta[0], m.local_params_[corner], rtol=1e-12)


def test_gpr2s_reverts_to_zero_prior_mean_far_from_data(gpr2):
    near = np.abs(gpr2.predict_weights([0.12])).max()
    far = np.abs(gpr2.predict_weights([[1e3], [-1e3]])).max()
    assert near > 0.1 and far < 1e-8 * near
    # zero forcing term: y (with g = x0 = 0) never leaves the ground
    assert np.abs(gpr2.generate([1e3])[1][:, 1]).max() < 1e-8


def test_gpr2s_reports_hyperparameters_with_bounds(gpr2):
    span = np.ptp(T_DEMO)
    assert len(gpr2.hyperparameters_) == 2  # one GP per DOF
    for h in gpr2.hyperparameters_:
        assert 1e-2 * span * (1 - 1e-9) <= h.length_scale <= 1e2 * span * (1 + 1e-9)
        assert h.noise_var > 0 and h.signal_var > 0
    # the x DOF is identical in both demos: maximal correlation, i.e. the upper length bound
    assert "length_scale:upper" in gpr2.hyperparameters_[0].at_bounds



def test_gp_hyperparameters_do_not_depend_on_the_last_bits_of_tied_optima(prop_demos, monkeypatch):
    """With two demos the ML-II objective has a ridge of equal optima (it sees the 2 x 2 kernel
    matrix only through its two eigenvalues); the restarts of the y DOF land on different points
    of it with objectives equal to ~1e-15. Lowering every restart's objective by 4 ulps, as
    another scipy or machine may, must not change the choice (it did: the smallest by last bits
    was taken, and scipy 1.15 / scikit-learn 1.3 chose a point that misses the demos by 2.4 cm)."""
    import scipy.optimize

    ref = GPR2S().fit(prop_demos, T_DEMO[:, None]).hyperparameters_
    real = scipy.optimize.minimize
    calls = []

    def later_lower(*args, **kwargs):
        res = real(*args, **kwargs)
        if len(calls) % 6:  # each GP: the initial point, then 5 restarts
            res.fun = float(res.fun) - 4 * np.spacing(abs(float(res.fun)))
        calls.append(float(res.fun))
        return res

    monkeypatch.setattr(scipy.optimize, "minimize", later_lower)
    got = GPR2S().fit(prop_demos, T_DEMO[:, None]).hyperparameters_
    y_runs = np.array(calls[6:])
    assert len(calls) == 12 and np.sum(y_runs - y_runs.min() < 1e-13 * abs(y_runs.min())) >= 2
    assert [(h.signal_var, h.length_scale, h.noise_var) for h in got] == [
        (h.signal_var, h.length_scale, h.noise_var) for h in ref]
    # the rule itself: the first within LML_TIE_RTOL * max(|f|, 1) of the smallest
    from tpdmp.baselines.gpr2s import LML_TIE_RTOL, first_optimum

    a, b, c = np.zeros(1), np.ones(1), np.full(1, 2.0)
    assert first_optimum([(a, 10.0), (b, 10.0 - 5 * LML_TIE_RTOL), (c, 9.0)])[0] is c
    assert first_optimum([(a, 10.0), (b, 10.0 - 5 * LML_TIE_RTOL), (c, 10.0)])[0] is a
    assert first_optimum([(a, 1.0), (b, 1.0 - 2 * LML_TIE_RTOL)])[0] is b
    with pytest.raises(ValueError, match="optima"):
        first_optimum([])


def test_linear2s_is_affine_in_T(shape_demos):
    m = Linear2S().fit(shape_demos, T_DEMO[:, None])
    Ta, Tb = 0.05, 0.3
    xa, xb = m.generate([Ta])[1], m.generate([Tb])[1]
    for T in (0.1, 0.2, 0.5):
        lam = (T - Ta) / (Tb - Ta)
        np.testing.assert_allclose(m.generate([T])[1], xa + lam * (xb - xa), atol=1e-10)


def test_linear2s_extrapolates_the_scaled_bump(linear):
    # F_y is linear in T for y = T bump(t), so the line through both demos is the truth.
    for T in (0.2, 0.26405, 0.05):
        assert abs(peak(linear, T) - T) < 3e-3


def test_gpr1s_interpolates_training_points(gpr1):
    M, n = gpr1.n_demos_, gpr1.n_steps_
    F = gpr1.predict_forcing(np.tile(gpr1.s_, M), np.repeat(gpr1.task_params_, n, axis=0))
    F_tar = gpr1.forcing_targets_.reshape(M * n, -1)
    scale = np.abs(F_tar).max(axis=0)
    assert np.all(np.abs(F - F_tar).max(axis=0) < 1e-2 * scale)
    assert np.all(np.sqrt(np.mean((F - F_tar) ** 2, axis=0)) < 2e-3 * scale)


def test_gpr1s_prediction_matches_sklearn(prop_demos):
    pytest.importorskip("sklearn")
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

    demos = [d[::4] for d in prop_demos]  # 50 samples per demo
    m = GPR1S(n_restarts=0).fit(demos, T_DEMO[:, None])
    h = m.hyperparameters_[1]
    kernel = (ConstantKernel(h.signal_var, "fixed") * Matern(h.length_scale, "fixed", nu=1.5)
              + WhiteKernel(h.noise_var, "fixed"))
    X = np.column_stack([np.tile(m.s_, 2), np.repeat(T_DEMO, m.n_steps_)])
    y = m.forcing_targets_[:, :, 1].ravel()
    gp = GaussianProcessRegressor(kernel, optimizer=None).fit(X, y)
    s = np.linspace(0.01, 1.0, 7)
    Tq = np.linspace(0.0, 0.3, 7)[:, None]
    np.testing.assert_allclose(m.predict_forcing(s, Tq)[:, 1],
                               gp.predict(np.column_stack([s, Tq])), rtol=1e-6, atol=1e-9)


# ------------------------------------------------------------------------------------------------
# Goals predicted from T (striking-task mode)
# ------------------------------------------------------------------------------------------------


def goal_demos(n: int = 60) -> tuple[list[np.ndarray], np.ndarray]:
    """Demos whose x goal moves with T: x = (0.5 + T) mj(u)."""
    m = min_jerk(np.linspace(0.0, 1.0, n))
    return [np.column_stack([(0.5 + T) * m, T * np.sin(np.pi * m) ** 2]) for T in T_DEMO], T_DEMO


@pytest.mark.parametrize("cls", [Linear2S, LWR2S, GPR2S])
def test_two_step_predicts_goals(cls):
    demos, T = goal_demos()
    m = cls().fit(demos, T[:, None], goal_as_task_param=True)
    assert m.learns_goal_
    for o, To in enumerate(T):
        _, x = m.generate([To])
        np.testing.assert_allclose(x[-1, 0], demos[o][-1, 0], atol=3e-3)
    if cls is Linear2S:  # the goal is affine in T: exact extrapolation
        assert abs(m.generate([0.3])[1][-1, 0] - 0.8) < 3e-3


def test_gpr1s_time_varying_goal_and_step():
    demos, T = goal_demos()
    m = GPR1S(n_restarts=0).fit(demos, T[:, None], goal_as_task_param=True)
    s = m.s_
    for o, To in enumerate(T):
        np.testing.assert_allclose(m.goal_at(s, [To])[:, 0], demos[o][-1, 0], atol=1e-3)
        _, x = m.generate([To])
        np.testing.assert_allclose(x[-1, 0], demos[o][-1, 0], atol=3e-3)
    _, x = m.generate([0.12])
    state, xs = m.initial_state(), [m.initial_state().x]
    for _ in range(m.n_steps_ - 1):
        state = m.step(state, [0.12])
        xs.append(state.x)
    np.testing.assert_allclose(np.array(xs), x, atol=1e-10)


def test_gpr1s_step_is_the_base_step_towards_the_goal_gp_at_the_phase():
    """GPR1S with learned goals steps by the base's one step form (``_step_kernel``), towards
    the goal GP at the phase of the period's start: by hand with the same operations on the same
    inputs, the same bits at every step, with task parameters that change while it runs. (Its
    former own step, :func:`tpdmp.core.dmp.step`, differed by rounding: this fails on it.) The goal
    moves with the phase, so a constant goal would fail too."""
    from tpdmp.estimators.base import _step_kernel

    demos, T = goal_demos()
    m = GPR1S(n_restarts=0).fit(demos, T[:, None], goal_as_task_param=True)
    state = m.initial_state()
    goals = []
    for j in range(m.n_steps_ - 1):
        Tj = np.array([0.1 + 0.1 * j / (m.n_steps_ - 2)])
        disc = dmp.discretize(state.dt, state.duration, m.k, m.d_, m.alpha_s)
        s0, s1 = state.s, state.s * disc.decay
        F = m.predict_forcing(np.array([s0, s1]), np.vstack([Tj, Tj]))
        goal = m.goal_at(np.array([s0]), Tj)[0]
        x, xd = _step_kernel(disc, m.k, s0, s1, state.x, state.xd, state.start, goal, F,
                             m.gating)
        state = m.step(state, Tj)
        np.testing.assert_array_equal(state.goal, goal)
        np.testing.assert_array_equal(state.x, x)
        np.testing.assert_array_equal(state.xd, xd)
        assert state.s == s1
        goals.append(goal)
    assert np.ptp(np.array(goals)[:, 0]) > 1e-3


@pytest.mark.parametrize("varying", [False, True])
def test_gpr1s_generate_aims_at_the_goal_gp_of_each_interval(varying):
    """With learned goals GPR1S's generate rolls out towards ``g(s_j, T_j)`` of every sample
    interval (docs/method.rst §6.4), for fixed task parameters too: the same operations by hand
    (forcing at the intervals' two ends, goal GP at their starts) give the same bits. A constant
    goal (the base's ``_predict_goal``, ``g(s_end, T)``) fails it: the goal GP varies with ``s``.
    Beyond the demos it warns once per call."""
    demos, T = goal_demos()
    m = GPR1S(n_restarts=0).fit(demos, T[:, None], goal_as_task_param=True)
    n, tau = m.n_steps_, m.duration_
    dt, t = dmp.check_times_grid(tau, n)
    s = dmp.phase(t, tau, m.alpha_s)
    Ti = np.linspace(0.1, 0.2, n - 1)[:, None] if varying else np.full((n - 1, 1), 0.2)
    with pytest.warns(ExtrapolationWarning) as rec:
        _, x, xd = m.generate(np.vstack([Ti, Ti[-1:]]), return_velocities=True)
    assert sum(r.category is ExtrapolationWarning for r in rec) == 1
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ExtrapolationWarning)
        F = m.predict_forcing(np.concatenate([s[:-1], s[1:]]), np.vstack([Ti, Ti]))
        goals = m.goal_at(s[:-1], Ti)
    assert np.ptp(goals) > 1e-6  # a goal that moves with the phase, so the check has teeth
    x_ref, xd_ref = dmp.rollout(F[: n - 1], F[n - 1 :], m.start_, goals, tau, dt, m.k, m.d_,
                                m.alpha_s, gating=m.gating)
    np.testing.assert_array_equal(x, x_ref)
    np.testing.assert_array_equal(xd, xd_ref)


# ------------------------------------------------------------------------------------------------
# Online execution
# ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["LWR2S", "GPR2S", "GPR1S", "Linear2S", "TPGMM"])
@pytest.mark.parametrize("T", [0.12, 0.25])
def test_step_with_fixed_T_equals_generate(models, name, T):
    model = models[name]
    _, x = model.generate([T])
    if name == "TPGMM":
        state = model.initial_state(task_params=[T])
    else:
        state = model.initial_state()
    xs = [state.x]
    for _ in range(N_STEPS - 1):
        state = model.step(state, [T])
        xs.append(state.x)
    np.testing.assert_allclose(np.array(xs), x, atol=1e-10)


@pytest.mark.parametrize("name", ["LWR2S", "GPR2S", "GPR1S", "Linear2S", "TPGMM"])
def test_past_the_duration_step_equals_generate_with_t_end_and_holds(models, name):
    """TP-GMM's time-driven GMR used to extrapolate in time after the duration (0.85 m off the
    goal after 5 s of steps); every method now continues as ``generate(t_end=...)``."""
    model = models[name]
    t, x = model.generate([0.2], t_end=3 * model.duration_)
    assert len(t) == 3 * (N_STEPS - 1) + 1
    state = model.initial_state(task_params=[0.2]) if name == "TPGMM" else model.initial_state()
    xs = [state.x]
    for _ in range(len(t) - 1):
        state = model.step(state, [0.2])
        xs.append(state.x)
    np.testing.assert_allclose(np.array(xs), x, atol=1e-10)
    after = x[N_STEPS - 1:]
    assert np.abs(after - after[-1]).max() < 0.02 * np.ptp(x, axis=0).max()  # settled
    if name == "TPGMM":  # it holds the end of the demonstrated time
        np.testing.assert_array_equal(after, np.broadcast_to(x[N_STEPS - 1], after.shape))

@pytest.mark.parametrize("name", ["LWR2S", "GPR2S", "TPGMM"])
def test_step_with_switching_T_equals_generate(models, name):
    # §7.2: the height is multiplied by 1.5 after one third of the motion
    model = models[name]
    T0 = 0.11
    switch = (N_STEPS - 1) // 3
    sched = np.where(np.arange(N_STEPS) < switch, T0, 1.5 * T0)[:, None]
    _, x = model.generate(sched)
    _, x_call = model.generate(lambda t: [T0 if t < switch / (N_STEPS - 1) - 1e-12
                                          else 1.5 * T0])
    np.testing.assert_allclose(x_call, x, atol=1e-12)
    state = model.initial_state(task_params=sched[0]) if name == "TPGMM" else model.initial_state()
    xs = [state.x]
    for j in range(N_STEPS - 1):
        state = model.step(state, sched[j])
        xs.append(state.x)
    np.testing.assert_allclose(np.array(xs), x, atol=1e-10)


def test_two_step_switching_T_keeps_state_continuous_and_reaches_new_height(lwr):
    T0 = 0.1
    switch = (N_STEPS - 1) // 3
    _, x = lwr.generate(lambda t: [T0 if t < switch / (N_STEPS - 1) - 1e-12 else 1.5 * T0])
    assert np.abs(np.diff(x, axis=0)).max() < 0.02  # no jump at the switch
    assert x[:, 1].max() > peak(lwr, T0) + 0.02


# ------------------------------------------------------------------------------------------------
# TP-GMM
# ------------------------------------------------------------------------------------------------


def test_product_of_two_1d_gaussians_closed_form():
    m1, v1, m2, v2 = 1.0, 4.0, -2.0, 1.0
    mean, cov = product_of_gaussians(np.array([[m1], [m2]]), np.array([[[v1]], [[v2]]]))
    np.testing.assert_allclose(cov, [[v1 * v2 / (v1 + v2)]], rtol=1e-12)
    np.testing.assert_allclose(mean, [(m1 * v2 + m2 * v1) / (v1 + v2)], rtol=1e-12)


def test_product_of_gaussians_matches_information_form():
    rng = np.random.default_rng(3)
    P, K, D = 3, 4, 3
    means = rng.normal(size=(P, K, D))
    B = rng.normal(size=(P, K, D, D))
    covs = B @ np.swapaxes(B, -1, -2) + 0.1 * np.eye(D)
    mean, cov = product_of_gaussians(means, covs)
    for k in range(K):
        prec = [np.linalg.inv(covs[j, k]) for j in range(P)]
        S = np.linalg.inv(sum(prec))
        mu = S @ sum(prec[j] @ means[j, k] for j in range(P))
        np.testing.assert_allclose(cov[k], S, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(mean[k], mu, rtol=1e-9, atol=1e-12)


def test_tpgmm_moving_height_frame_raises_peak(tpgmm):
    peaks = [peak(tpgmm, T) for T in np.linspace(0.0903, 0.26405, 8)]
    assert np.all(np.diff(peaks) > 0)


def test_tpgmm_translating_all_frames_translates_output(tpgmm):
    shift = np.array([0.3, -0.2])
    x0, g = tpgmm.start_, tpgmm.goal_
    _, x = tpgmm.generate([0.12])
    _, xs = tpgmm.generate([0.12], start=x0 + shift, goal=g + shift)
    np.testing.assert_allclose(xs - x, np.broadcast_to(shift, x.shape), atol=1e-10)


def test_tpgmm_switching_T_jumps_to_the_new_reproduction(tpgmm):
    switch = (N_STEPS - 1) // 3
    sched = np.where(np.arange(N_STEPS) < switch, 0.1, 0.15)[:, None]
    _, x = tpgmm.generate(sched)
    _, x_old = tpgmm.generate([0.1])
    _, x_new = tpgmm.generate([0.15])
    # memoryless: each sample is the GMR for the frames of the previous interval
    np.testing.assert_allclose(x[: switch + 1], x_old[: switch + 1], atol=1e-12)
    np.testing.assert_allclose(x[switch + 1 :], x_new[switch + 1 :], atol=1e-12)


def test_tpgmm_rotated_frame_rotates_output(prop_demos):
    # demos are rotated copies of one motion; a single frame rotated by T sees identical data
    def rot(a):
        return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])

    def rotating_frame(T, start, goal):
        A = np.eye(3)
        A[1:, 1:] = rot(T[0])
        return A[None], np.concatenate([[0.0], start])[None]

    base = prop_demos[1]
    angles = np.array([0.0, 0.4])
    demos = [base @ rot(a).T for a in angles]
    m = TPGMM(frames=rotating_frame).fit(demos, angles[:, None])
    _, x0 = m.generate([0.0], start=[0.0, 0.0])
    _, x1 = m.generate([1.2], start=[0.0, 0.0])
    np.testing.assert_allclose(x1, x0 @ rot(1.2).T, atol=1e-10)
    assert np.abs(x0 - base).max() < 0.03  # and the local GMR resembles the motion


def test_tpgmm_em_likelihood_is_monotone(tpgmm):
    ll = tpgmm.log_likelihood_
    assert ll.shape[0] >= 5
    assert np.all(np.diff(ll) >= -1e-10)
    for S in tpgmm.covariances_.reshape(-1, 3, 3):
        assert np.linalg.eigvalsh(S).min() >= tpgmm.eps * (1 - 1e-9)


def test_tpgmm_single_frame_em_equals_plain_gmm_em(prop_demos):
    def one_frame(T, start, goal):
        return np.eye(3)[None], np.zeros((1, 3))

    m = TPGMM(n_components=4, frames=one_frame, min_iter=20, max_iter=20).fit(
        prop_demos, T_DEMO[:, None])
    # plain GMM EM on (t, x) sorted by time: equal time bins == equal segments here
    t = m.times_
    data = np.vstack([np.column_stack([t, d]) for d in prop_demos])
    data = data[np.argsort(data[:, 0], kind="stable")]
    ref = gmm.fit_em(data, 4, eps=1e-6, init="time", min_iter=20, max_iter=20)
    np.testing.assert_allclose(m.weights_, ref.weights, rtol=1e-8)
    np.testing.assert_allclose(m.means_[0], ref.means, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(m.covariances_[0], ref.covariances, rtol=1e-6, atol=1e-12)


def test_tpgmm_reproduction_passes_near_the_height_frame(tpgmm):
    # coarse (4 components, as in the paper): within 4 cm of the desired height at the demos
    for T in T_DEMO:
        assert abs(peak(tpgmm, T) - T) < 0.04


def test_obstacle_frames_layout():
    A, b = obstacle_frames(np.array([0.2]), np.array([0.1, 0.05]), np.array([0.5, 0.0]))
    np.testing.assert_array_equal(A, np.broadcast_to(np.eye(3), (3, 3, 3)))
    np.testing.assert_allclose(b, [[0, 0.1, 0.05], [0, 0.1, 0.25], [0, 0.5, 0.0]])


# ------------------------------------------------------------------------------------------------
# Input validation
# ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: LWR2S(n_basis=1), "n_basis"),
        (lambda: LWR2S(n_task_kernels=1), "n_task_kernels"),
        (lambda: Linear2S(weight_fit="foo"), "weight_fit"),
        (lambda: GPR2S(nu=0.7), "nu"),
        (lambda: GPR2S(n_restarts=-1), "n_restarts"),
        (lambda: GPR1S(max_fit_points=1), "max_fit_points"),
        (lambda: TPGMM(n_components=0), "n_components"),
        (lambda: TPGMM(frames="start"), "frames"),
        (lambda: TPGMM(eps=-1.0), "eps"),
    ],
)
def test_bad_hyperparameters_raise(prop_demos, make, match):
    with pytest.raises(ValueError, match=match):
        make().fit(prop_demos, T_DEMO[:, None])


@pytest.mark.parametrize("name", ["LWR2S", "GPR2S", "GPR1S", "Linear2S", "TPGMM"])
def test_bad_query_inputs_raise(models, name):
    model = models[name]
    with pytest.raises(ValueError, match="task_params"):
        model.generate([0.1, 0.2])
    with pytest.raises(ValueError, match="task_params"):
        model.generate([np.nan])
    with pytest.raises(ValueError, match="task_params"):
        model.generate(np.full((5, 1), 0.1))  # wrong number of rows
    with pytest.raises(ValueError, match="start"):
        model.generate([0.1], start=[0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="n_steps"):
        model.generate([0.1], n_steps=1)
    with pytest.raises(ValueError, match="task_params"):
        model.step(model.initial_state(), [0.1, 0.2])


@pytest.mark.parametrize("cls", [LWR2S, GPR1S, TPGMM])
def test_bad_training_inputs_raise(prop_demos, cls):
    with pytest.raises(ValueError, match="task_params"):
        cls().fit(prop_demos, [0.1, 0.1])
    with pytest.raises(ValueError, match="demos"):
        cls().fit(prop_demos[:1], [0.1])
    with pytest.raises(ValueError, match="not fitted"):
        cls().generate([0.1])


def test_frames_with_wrong_shape_raise(prop_demos):
    def bad(T, start, goal):
        return np.eye(2)[None], np.zeros((1, 2))

    with pytest.raises(ValueError, match="frames"):
        TPGMM(frames=bad).fit(prop_demos, T_DEMO[:, None])
    with pytest.raises(ValueError, match="obstacle_frames"):
        TPGMM().fit([np.column_stack([d, d]) for d in prop_demos], T_DEMO[:, None])


def test_gp_baselines_explain_missing_sklearn(prop_demos, monkeypatch):
    monkeypatch.setitem(sys.modules, "sklearn", None)
    monkeypatch.setitem(sys.modules, "sklearn.gaussian_process", None)
    for cls in (GPR2S, GPR1S):
        with pytest.raises(ImportError, match=r"\.\[baselines\]"):
            cls().fit(prop_demos, T_DEMO[:, None])
