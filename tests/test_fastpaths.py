"""Fast paths equal their reference implementations (to 1e-10 relative, in practice ~1e-14).

Each hot-path kernel is compared with the generic, textbook code it replaces: the GMR kernels of
``TPDMP`` against :func:`tpdmp.core.gmm.condition` / :func:`tpdmp.core.gmm.gmr`, the online step kernel
against :func:`tpdmp.core.dmp.step`, the DAEM iteration against ``e_step`` + ``m_step``
(tests/daem_reference.py), and the
eigenvalue floor's Cholesky shortcut against the eigendecomposition.
"""

from __future__ import annotations

import functools
import importlib.util

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import daem_reference
from conftest import OBSTACLE_T, obstacle_demos
from tpdmp import PAPER_MODEL, TPDMP
from tpdmp.core import dmp
from tpdmp.core.gmm import condition, conditional_terms, gmr
from tpdmp.estimators.base import _fast_query_task, _step_kernel
from tpdmp.forcing import _predict, _prior, _term

RTOL = 1e-10

#: the paper's mixture alone in the data's units: the kernels below are its GMR, nothing added
#: (the library default's additions are checked in test_model.py: step == generate, own demos)
MIXTURE_ONLY = dict(PAPER_MODEL, n_components=5, n_input_components=6, iters_per_beta=3,
                    options={**PAPER_MODEL["options"], "reproduction_tol": 1.0})


def rel_err(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


@pytest.fixture(scope="module", params=[False, True], ids=["plain", "goal"])
def model(request):
    t, X = obstacle_demos("shape", OBSTACLE_T)
    return TPDMP(**MIXTURE_ONLY).fit(list(X), list(OBSTACLE_T), goal_as_task_param=request.param)


def reference_fixed(model, s, T):
    """The generic path: condition the joint mixture on T, then 1-D GMR of F on s."""
    w, mu, S = model.mixture_.flat()
    t_idx = list(range(1, 1 + model.n_task_dims_))  # the task dims follow s
    cw, cmu, cS = condition(w, mu, S, t_idx, np.broadcast_to(T, (w.shape[0], T.shape[0])))
    terms = conditional_terms(cw, cmu, cS, [0], [cmu.shape[-1] - 1])
    mean, cov = gmr(terms, np.broadcast_to(s[None, :, None], (w.shape[0], s.shape[0], 1)))
    return mean[..., 0].T, cov[..., 0, 0].T, (cw, cmu, cS)


@pytest.mark.parametrize("T", [0.0903, 0.13, 0.1598, 0.21, 0.02, 0.5])
def test_conditional_and_fixed_T_gmr_equal_generic(model, T):
    Tv = np.array([T])
    s = np.exp(-model.alpha_s * np.linspace(0.0, 1.0, 301))
    ref_mean, ref_var, (cw, cmu, cS) = reference_fixed(model, s, Tv)
    w, mu, S = model.forcing_.conditional(Tv)
    assert rel_err(w, cw) < RTOL and rel_err(mu, cmu) < RTOL and rel_err(S, cS) < RTOL
    mean, _ = model.forcing_.fixed_gmr(s, Tv, return_cov=False)  # chunked, skips components
    assert rel_err(mean, ref_mean) < RTOL
    mean2, var = model.forcing_.fixed_gmr(s, Tv, return_cov=True)  # every component
    assert rel_err(mean2, ref_mean) < RTOL and rel_err(var, ref_var) < RTOL


def test_fixed_T_gmr_unsorted_and_odd_lengths(model):
    rng = np.random.default_rng(3)
    Tv = np.array([0.12])
    for n in (1, 2, 24, 25, 26, 77):
        s = rng.uniform(-0.2, 1.2, n)  # unsorted, also outside the demonstrated phase range
        ref, _, _ = reference_fixed(model, s, Tv)
        got, _ = model.forcing_.fixed_gmr(s, Tv, return_cov=False)
        assert rel_err(got, ref) < RTOL, n


@pytest.mark.parametrize("seed", range(3))
def test_direct_gmr_equals_generic(model, seed):
    rng = np.random.default_rng(seed)
    n = 40
    s = rng.uniform(0.0, 1.0, n)
    T = rng.uniform(0.0, 0.3, (n, 1))
    x_in = np.broadcast_to(np.concatenate([s[:, None], T], 1), (model.n_dofs_, n, 2))
    ref, _ = gmr(model.forcing_.gmr.direct_terms, x_in, return_cov=False)
    assert rel_err(model.forcing_.direct_gmr(s, T), ref[..., 0].T) < RTOL
    # far from every component: still finite and equal to the generic GMR
    far = np.array([[3.0]] * n)
    ref, _ = gmr(model.forcing_.gmr.direct_terms, np.broadcast_to(np.concatenate([s[:, None], far], 1),
                                                (model.n_dofs_, n, 2)), return_cov=False)
    assert rel_err(model.forcing_.direct_gmr(s, far), ref[..., 0].T) < RTOL


def test_direct_gmr_variance_equals_generic(model):
    """:func:`tpdmp.forcing._predict.gmr_linear` with ``return_var``: the mean without it bit for bit and
    the variance of the generic :func:`tpdmp.core.gmm.gmr`, inside and far from every component;
    ``predict_forcing(return_cov=True)`` with changing task parameters uses it."""
    rng = np.random.default_rng(7)
    n = 40
    s = rng.uniform(0.0, 1.0, n)
    for T in (rng.uniform(0.0, 0.3, (n, 1)), np.full((n, 1), 3.0) + rng.uniform(0, 1e-3, (n, 1))):
        mean, var = _predict.gmr_linear(model.forcing_.gmr.direct, s, T, return_var=True)
        np.testing.assert_array_equal(mean, model.forcing_.direct_gmr(s, T))
        x_in = np.broadcast_to(np.concatenate([s[:, None], T], 1), (model.n_dofs_, n, 2))
        ref, cov = gmr(model.forcing_.gmr.direct_terms, x_in, return_cov=True)
        assert rel_err(mean, ref[..., 0].T) < 1e-12
        assert rel_err(var, cov[..., 0, 0].T) < 1e-12
    got = model.predict_forcing(s, T, return_cov=True)  # model units: T = 3 + noise per row
    np.testing.assert_array_equal(got[0], model.predict_forcing(s, T))
    assert rel_err(got[1], var * model.forcing_scale_**2) < 1e-15


@pytest.mark.parametrize("T", [0.0903, 0.13, 0.21, 0.02, 3.0])
def test_quadratic_step_gmr_equals_generic(model, T):
    """The polynomial-feature GMR of ``step`` (constant shift c_max) equals the generic GMR."""
    rng = np.random.default_rng(7)
    s = rng.uniform(0.0, 1.0, 6)
    Tm = np.full((6, 1), T)
    ref, _ = gmr(model.forcing_.gmr.direct_terms, np.broadcast_to(np.concatenate([s[:, None], Tm], 1),
                                                (model.n_dofs_, 6, 2)), return_cov=False)
    got = np.array(_predict.gmr_points(model.forcing_.gmr.direct, s.tolist(), Tm.tolist()))
    assert rel_err(got, ref[..., 0].T) < RTOL
    assert rel_err(model._step_forcing(float(s[0]), float(s[1]), Tm[0]), ref[:, :2, 0].T) < RTOL


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(s=st.floats(-0.5, 1.5), T=st.floats(-1.0, 1.0), ds=st.floats(0.0, 0.05))
def test_quadratic_step_gmr_equals_generic_anywhere(model, s, T, ds):
    """Property: for any phase pair and task value (also outside the data) the step GMR equals
    the generic one (the constant-shift path or its exact-shift fallback)."""
    x = np.array([[s, T], [s - ds, T]])
    ref, _ = gmr(model.forcing_.gmr.direct_terms, np.broadcast_to(x, (model.n_dofs_, 2, 2)), return_cov=False)
    got = model._step_forcing(s, s - ds, np.array([T]))
    assert np.all(np.isfinite(got))
    assert rel_err(got, ref[..., 0].T) < RTOL


def test_quadratic_step_gmr_far_query_takes_the_exact_shift(model, monkeypatch):
    """Far from every component all shifted weights underflow: the exact path must answer."""
    calls = []
    linear = _predict.gmr_linear
    monkeypatch.setattr(_predict, "gmr_linear", lambda f, s, T: calls.append(1) or linear(f, s, T))
    s, T = [0.3, 0.29], [[1e6], [1e6]]
    got = np.array(_predict.gmr_points(model.forcing_.gmr.direct, s, T))
    assert calls and np.all(np.isfinite(got))
    ref, _ = gmr(model.forcing_.gmr.direct_terms, np.broadcast_to(np.array([[0.3, 1e6], [0.29, 1e6]]),
                                                (model.n_dofs_, 2, 2)), return_cov=False)
    assert rel_err(got, ref[..., 0].T) < RTOL
    calls.clear()
    _predict.gmr_points(model.forcing_.gmr.direct, [0.3], [[0.12]])  # in range: the fast path alone
    assert not calls


def test_quadratic_step_gmr_two_task_dims():
    t, X = obstacle_demos("shape", OBSTACLE_T)
    T2 = np.column_stack([OBSTACLE_T, [0.5, -0.2]])
    model = TPDMP(**dict(MIXTURE_ONLY, n_components=4, n_input_components=5)).fit(list(X), T2)
    rng = np.random.default_rng(2)
    s = rng.uniform(0.0, 1.0, 5)
    T = rng.uniform(-0.3, 0.6, (5, 2))
    ref, _ = gmr(model.forcing_.gmr.direct_terms, np.broadcast_to(np.concatenate([s[:, None], T], 1),
                                                (model.n_dofs_, 5, 3)), return_cov=False)
    got = np.array(_predict.gmr_points(model.forcing_.gmr.direct, s.tolist(), T.tolist()))
    assert rel_err(got, ref[..., 0].T) < RTOL


def test_vectorized_goal_gmr_equals_the_conditional_gmm():
    """E[g | T] for many rows at once == the goal mean of the conditional GMM, row by row."""
    t, X = obstacle_demos("shape", OBSTACLE_T)
    model = TPDMP(**MIXTURE_ONLY).fit(list(X), list(OBSTACLE_T), goal_as_task_param=True)
    T = np.array([[0.02], [0.0903], [0.13], [0.1598], [0.3], [1e3]])
    got = model._predict_goal(T)
    for i, Ti in enumerate(T):
        cw, cmu, _ = model.forcing_.conditional(Ti)
        ref = np.einsum("bk,bk->b", cw, cmu[..., 1])  # g is right after s
        assert rel_err(got[i], ref) < RTOL


@pytest.mark.parametrize("gating", [False, True])
def test_step_kernel_equals_dmp_step(gating):
    rng = np.random.default_rng(1)
    disc = dmp.discretize(0.01, 1.3, 100.0, None, 3.0)
    for _ in range(5):
        x, v, start, goal = rng.normal(size=(4, 3))
        F = rng.normal(scale=50.0, size=(2, 3))
        s0 = float(rng.uniform(0.01, 1.0))
        xr, vr, s1 = dmp.step(x, v, s0, F[0], F[1], start, goal, disc, 100.0, gating)
        xf, xdf = _step_kernel(disc, 100.0, s0, s1, x, v / disc.tau, start, goal, F, gating)
        assert rel_err(xf, xr) < 1e-13 and rel_err(xdf * disc.tau, vr) < 1e-13


def test_fast_query_task_only_accepts_finite_float_vectors():
    good = np.array([0.1, 0.2])
    assert _fast_query_task(good, 2) is good
    for bad in ([0.1, 0.2], np.array([0.1, np.nan]), np.array([0.1, np.inf]), np.array([1, 2]),
                np.array([0.1]), np.array([[0.1, 0.2]]), 0.1):
        assert _fast_query_task(bad, 2) is None


def test_step_validates_array_input_and_equals_list_input(model):
    state = model.initial_state()
    with pytest.raises(ValueError, match="task_params"):
        model.step(state, np.array([np.nan]))
    with pytest.raises(ValueError, match="task_params"):
        model.step(state, np.array([0.1, 0.2]))
    a = model.step(state, np.array([0.12]))
    b = model.step(state, [0.12])
    np.testing.assert_array_equal(a.x, b.x)


# ----------------------------------------------------------------------------------------------
# DAEM iteration
# ----------------------------------------------------------------------------------------------


BACKENDS = ["numpy", pytest.param("numba", marks=pytest.mark.skipif(
    importlib.util.find_spec("numba") is None, reason="numba (the 'fast' extra) not installed"))]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("eps", [1e-6, 3e-3])  # 3e-3: the eigenvalue floor binds in most components
@pytest.mark.parametrize("variant", ["idgmm", "no_idgmm", "goal_missing", "goal_observed"])
@pytest.mark.parametrize("beta", [0.2, 1.0])
def test_daem_kernel_iteration_equals_e_step_m_step(variant, beta, eps, backend):
    from tpdmp.core import mixture as mx

    t, X = obstacle_demos("shape", OBSTACLE_T)
    goal_tp = variant.startswith("goal")
    model = TPDMP(n_components=4, n_input_components=5, iters_per_beta=2).fit(
        list(X), list(OBSTACLE_T), goal_as_task_param=goal_tp)
    goals = model.goals_ if goal_tp else None
    data = mx.complete_data(model.s_, model.task_params_, model.forcing_targets_, goals)
    w, m, c = model.demo_gmms_
    mix = mx.build_mixture(w, m, c, model.task_params_, goals, 1e-6)
    idg = None
    if variant != "no_idgmm":
        sg = model.idgmm_
        idg = mx.build_idgmm(np.exp(sg.log_pi), sg.means[0, :, 0], sg.variances[0, :, 0],
                             model.task_params_, model.n_dofs_,
                             goals if variant == "goal_observed" else None)
    kernel = mx._DAEMKernel(mix, data, idg, 1.5, backend=backend)
    assert (kernel.compiled is not None) == (backend == "numba")
    assert mx._DAEMKernel.applies(mix, idg)
    floored = 0
    for _ in range(4):  # a few iterations away from the initialization
        est = daem_reference.e_step(mix, data, beta, idg, 1.5)
        ref = daem_reference.m_step(mix, data, est, idg, eps, 1.5)
        new, ll = kernel.iterate(mix, beta, eps)
        assert rel_err(new.covariances, ref.covariances) < RTOL
        assert rel_err(new.log_phi, ref.log_phi) < RTOL
        assert rel_err(ll, est.log_likelihood) < RTOL
        assert kernel.change(mix, new) == pytest.approx(mx.change(mix, ref), rel=1e-9, abs=1e-15)
        floored += int(np.sum(np.linalg.eigvalsh(ref.covariances)[..., 0] < eps * (1 + 1e-9)))
        mix = ref
    if eps > 1e-4:
        assert floored > 0  # the floor's eigendecomposition branch was exercised


@functools.cache
def _small_fit(goal):
    """A small fit on the obstacle demos and its complete data (shared by the tests below)."""
    from tpdmp.core import mixture as mx

    t, X = obstacle_demos("shape", OBSTACLE_T)
    model = TPDMP(n_components=4, n_input_components=5, iters_per_beta=2).fit(
        list(X), list(OBSTACLE_T), goal_as_task_param=goal)
    goals = model.goals_ if goal else None
    return model, mx.complete_data(model.s_, model.task_params_, model.forcing_targets_, goals)


@pytest.mark.parametrize("goal", [False, True])
def test_daem_numpy_iteration_in_chunks_equals_one_chunk(goal):
    """The NumPy DAEM iteration over the complete data in chunks of points (bounded memory)
    equals the one-chunk iteration and the reference e_step + m_step to rounding."""
    from tpdmp.core import mixture as mx

    model, data = _small_fit(goal)
    mix, idg = model.initial_mixture_, model.idgmm_
    B, M, K, D = mix.shape
    whole = mx._DAEMKernel(mix, data, idg, 1.0, backend="numpy")
    per_point = B * M * K * D
    chunked = mx._DAEMKernel(mix, data, idg, 1.0, backend="numpy", chunk_elements=7 * per_point)
    assert whole.chunk >= data.shape[1] and chunked.chunk == 7  # 7 does not divide N
    for beta in (0.3, 1.0):
        a, ll_a = whole.iterate(mix, beta, 1e-6)
        b, ll_b = chunked.iterate(mix, beta, 1e-6)
        est = daem_reference.e_step(mix, data, beta, idg)
        ref = daem_reference.m_step(mix, data, est, idg, 1e-6)
        for got in (a, b):
            assert rel_err(got.covariances, ref.covariances) < RTOL
            assert rel_err(got.log_phi, ref.log_phi) < RTOL
        assert rel_err(b.covariances, a.covariances) < 1e-12
        assert rel_err(ll_b, ll_a) < 1e-13 and rel_err(ll_a, est.log_likelihood) < RTOL
        mix = a


def test_daem_kernel_rejects_a_non_leading_observed_layout():
    from tpdmp.core import mixture as mx

    model, data = _small_fit(False)
    idg = model.idgmm_
    task_only = mx.IDGMM(np.zeros(1), idg.means[:, :1, 1:], idg.variances[:, :1, 1:],
                         idg.obs_idx[1:])
    with pytest.raises(ValueError, match="leading dims"):
        mx.fit_daem(model.initial_mixture_, data, task_only, np.array([1.0]), 1e-6)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("bad_dof", [0, 1])
def test_daem_kernel_rejects_a_non_positive_definite_covariance(backend, bad_dof, monkeypatch):
    from tpdmp.core import _backend
    from tpdmp.core import mixture as mx

    t, X = obstacle_demos("shape", OBSTACLE_T)
    model = TPDMP(n_components=4, n_input_components=5, iters_per_beta=1).fit(
        list(X), list(OBSTACLE_T))
    # one DOF per thread: the error of either block reaches the caller
    monkeypatch.setattr(_backend, "PARALLEL_MIN_WORK", 0)
    monkeypatch.setattr(_backend, "_threads", 2)
    data = mx.complete_data(model.s_, model.task_params_, model.forcing_targets_, None)
    mix = model.mixture_
    bad = mix.covariances.copy()
    bad[bad_dof, 1, 2] = -np.eye(bad.shape[-1])
    mix = mx.Mixture(mix.log_phi, mix.log_pi, mix.means, bad, mix.task_idx)
    kernel = mx._DAEMKernel(mix, data, model.idgmm_, 1.0, backend=backend)
    with pytest.raises(ValueError, match="not positive definite"):
        kernel.iterate(mix, 0.5, 1e-6)


def test_backend_environment_variable_is_validated():
    import subprocess
    import sys

    code = "import tpdmp; print(tpdmp.get_backend())"
    env = {**__import__("os").environ, "TPDMP_BACKEND": "numpy"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == "numpy"
    env["TPDMP_BACKEND"] = "fortran"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode != 0 and "TPDMP_BACKEND" in out.stderr


def joint_demos(n_dofs=3, n_steps=150):
    """Three demos of an ``n_dofs``-joint reach whose shape depends on a scalar task parameter."""
    u = np.linspace(0.0, 1.0, n_steps)
    mj = 10 * u**3 - 15 * u**4 + 6 * u**5
    T = [0.1, 0.2, 0.35]
    return [np.stack([(0.3 + 0.1 * j + t) * mj + t * np.sin(np.pi * mj * (1 + j))
                      for j in range(n_dofs)], 1) for t in T], T


@pytest.mark.skipif(importlib.util.find_spec("numba") is None, reason="numba not installed")
def test_threaded_em_gives_the_same_bits_as_one_thread(monkeypatch):
    """DOFs (DAEM) and per-demo GMMs (EM) split over threads: every array equal to the bit."""
    from tpdmp.core import _backend

    demos, T = joint_demos()
    monkeypatch.setattr(_backend, "PARALLEL_MIN_WORK", 0)  # split even this small fit
    fits = {}
    before = _backend.get_backend()
    try:
        _backend.set_backend("numba")
        for n in (1, 2, 3):
            _backend.set_num_threads(n)
            assert len(_backend.batch_blocks(3, 1.0)) == (1 if n == 1 else 3)
            fits[n] = TPDMP(n_components=4, n_input_components=6, iters_per_beta=3).fit(
                demos, T, goal_as_task_param=True)
    finally:
        _backend.set_backend(before)
        _backend.set_num_threads(None)
    ref = fits[1]
    for n in (2, 3):
        m = fits[n]
        for a, b in ((m.mixture_.covariances, ref.mixture_.covariances),
                     (m.mixture_.log_phi, ref.mixture_.log_phi),
                     *zip(m.demo_gmms_, ref.demo_gmms_, strict=True)):
            np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(np.array(m.trace_.log_likelihood),
                                      np.array(ref.trace_.log_likelihood))


@pytest.mark.skipif(importlib.util.find_spec("numba") is None, reason="numba not installed")
def test_threaded_fit_in_a_forked_child():
    """A process forked after a threaded fit fits on threads too (a new pool; no hang)."""
    import multiprocessing as mp

    from tpdmp.core import _backend

    demos, T = joint_demos(n_steps=60)
    old = _backend.PARALLEL_MIN_WORK
    _backend.PARALLEL_MIN_WORK = 0
    try:
        _backend.set_num_threads(2)
        ref = TPDMP(n_components=3, n_input_components=4, iters_per_beta=1).fit(demos, T)
        with mp.get_context("fork").Pool(1) as pool:
            child = pool.apply_async(_fit_covariances, (demos, T)).get(timeout=120)
    finally:
        _backend.PARALLEL_MIN_WORK = old
        _backend.set_num_threads(None)
    np.testing.assert_array_equal(child, ref.mixture_.covariances)


def _fit_covariances(demos, T):
    return TPDMP(n_components=3, n_input_components=4, iters_per_beta=1).fit(
        demos, T).mixture_.covariances


def test_thread_settings(monkeypatch):
    from tpdmp.core import _backend

    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(ValueError, match="positive integer"):
            _backend.set_num_threads(bad)
    monkeypatch.setattr(_backend, "_threads", None)
    monkeypatch.setenv("TPDMP_NUM_THREADS", "3")
    assert _backend.get_num_threads() == 3
    monkeypatch.setenv("TPDMP_NUM_THREADS", "zero")
    with pytest.raises(ValueError, match="TPDMP_NUM_THREADS"):
        _backend.get_num_threads()
    monkeypatch.setattr(_backend, "_threads", 3)
    for n in (1, 2, 3, 7, 14):
        blocks = _backend.batch_blocks(n, 1e9)
        assert len(blocks) == min(6, n)  # two per thread
        assert [i for b in blocks for i in range(n)[b]] == list(range(n))  # contiguous, in order
        assert max(b.stop - b.start for b in blocks) - min(b.stop - b.start for b in blocks) <= 1
    assert _backend.batch_blocks(7, _backend.PARALLEL_MIN_WORK - 1) == [slice(0, 7)]
    assert _backend.run_blocks(lambda b: list(range(10)[b]), _backend.batch_blocks(10, 1e9)) == [
        [0, 1], [2], [3, 4], [5, 6], [7], [8, 9]]

    def fail_on(b):
        if b.start in (2, 5):
            raise ValueError(f"block {b.start}")
        return b.start

    with pytest.raises(ValueError, match="block 2"):  # the first failing block's error
        _backend.run_blocks(fail_on, _backend.batch_blocks(10, 1e9))


def test_backend_selection():
    from tpdmp.core import _backend

    with pytest.raises(ValueError, match="backend"):
        _backend.set_backend("fortran")
    with pytest.raises(ValueError, match="backend"):
        _backend.compiled_kernels("fortran")
    assert _backend.compiled_kernels("numpy") is None
    before = _backend.get_backend()
    try:
        _backend.set_backend("numpy")
        assert _backend.compiled_kernels() is None
    finally:
        _backend.set_backend(before)


@pytest.mark.skipif(importlib.util.find_spec("numba") is None, reason="numba not installed")
def test_compiled_kernels_use_the_constants_of_numerics():
    """numba freezes ``_numerics``' constants into its on-disk cache, which only edits of
    ``_daem_numba.py`` invalidate: a stale cache shows here."""
    from tpdmp.core import _numerics
    from tpdmp.core._daem_numba import compiled_constants

    assert compiled_constants() == (_numerics.LOG_TINY, _numerics.FLOOR, _numerics.DEAD,
                                    _numerics.LOG_2PI, _numerics.QUAD_MIN_SUM,
                                    _numerics.TINY), (
        "stale numba cache: delete src/tpdmp/core/__pycache__/_daem_numba.*.nb[ci]")


@pytest.mark.skipif(importlib.util.find_spec("numba") is None, reason="numba not installed")
@pytest.mark.parametrize("eps", [1e-6, 0.05])  # 0.05: the floor binds
@pytest.mark.parametrize("D", [1, 2, 3])
def test_compiled_gmm_em_iteration_equals_numpy(D, eps):
    """One compiled EM iteration == e_step + _moments (+ floor) on a batch of GMMs."""
    from tpdmp.core import gmm
    from tpdmp.core._daem_numba import gmm_em_iteration

    rng = np.random.default_rng(D)
    X = np.cumsum(rng.normal(size=(3, 120, D)), axis=1) * 0.1
    w, m, c = gmm.init_time_segments(X, 5, eps)
    for _ in range(3):
        log_resp, ll = gmm.e_step(X, w, m, c)
        w_ref, m_ref, c_ref = gmm._moments(X, np.exp(log_resp), eps)
        w_new, m_new, c_new, ll_c, status = gmm_em_iteration(X, w, m, c, eps)
        assert status == 0
        assert rel_err(ll_c, ll) < RTOL and rel_err(w_new, w_ref) < RTOL
        assert rel_err(m_new, m_ref) < RTOL and rel_err(c_new, c_ref) < RTOL
        w, m, c = w_ref, m_ref, c_ref


@pytest.mark.skipif(importlib.util.find_spec("numba") is None, reason="numba not installed")
def test_compiled_fit_em_keeps_the_stopping_rule_and_dead_components():
    from tpdmp.core import _backend, gmm

    rng = np.random.default_rng(0)
    X = np.stack([np.concatenate([rng.normal(0, 1, (60, 2)), rng.normal(8, 1, (60, 2))]),
                  rng.normal(0, 1, (120, 2))])
    X[1, :, :] = 1.0  # all points identical: components collapse to the floor / die
    X[1, :5] += 1e-3 * np.arange(5)[:, None]
    out = {}
    before = _backend.get_backend()
    try:
        for name in ("numpy", "numba"):
            _backend.set_backend(name)
            out[name] = gmm.fit_em(X, 4, 1e-6, "time", 1e-6, max_iter=60)
    finally:
        _backend.set_backend(before)
    a, b = out["numpy"], out["numba"]
    assert a.n_iter == b.n_iter and len(a.log_likelihood) == len(b.log_likelihood)
    for x, y in ((a.weights, b.weights), (a.means, b.means), (a.covariances, b.covariances)):
        assert rel_err(y, x) < 1e-8
    np.testing.assert_allclose(np.sum(b.weights, axis=-1), 1.0, rtol=1e-14)


def test_annealed_objective_is_the_log_likelihood_at_beta_one_and_tempered_below():
    """The trace value is mean_i (1/beta) LSE(beta l_i): >= the LL (beta < 1), == at beta = 1."""
    from tpdmp.core import mixture as mx

    t, X = obstacle_demos("shape", OBSTACLE_T)
    model = TPDMP(n_components=4, n_input_components=5, iters_per_beta=2).fit(
        list(X), list(OBSTACLE_T))
    data = mx.complete_data(model.s_, model.task_params_, model.forcing_targets_, None)
    mix = model.mixture_
    B, M, K, D = mix.shape
    lw = (mix.log_phi[..., None] + mix.log_pi).reshape(B, M * K)
    from tpdmp.core.gmm import cholesky, log_gaussian
    ell = log_gaussian(data, mix.means.reshape(B, M * K, D),
                       cholesky(mix.covariances.reshape(B, M * K, D, D))) + lw[:, None, :]
    from scipy.special import logsumexp as lse
    ll = lse(ell, axis=-1).mean(axis=-1)
    np.testing.assert_allclose(daem_reference.e_step(mix, data, 1.0).log_likelihood, ll, rtol=1e-12)
    hot = daem_reference.e_step(mix, data, 0.3).log_likelihood
    np.testing.assert_allclose(hot, (lse(0.3 * ell, axis=-1) / 0.3).mean(axis=-1), rtol=1e-12)
    assert np.all(hot >= ll)  # ||e^l||_b >= ||e^l||_1 for b < 1 (p-norms decrease in p)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("n_task", [2, 3, 5])
def test_daem_kernel_equals_e_step_m_step_for_more_task_dims(n_task, backend):
    """The structured kernel (residuals formed on the fly from per-demo constants) for task
    dims up to 5 with a learned goal, three demos, and an IDGMM."""
    from tpdmp.core import mixture as mx

    t, X = obstacle_demos("prop", (0.09, 0.12, 0.16), n_steps=80)
    rng = np.random.default_rng(n_task)
    T = np.column_stack([[0.09, 0.12, 0.16], rng.normal(size=(3, n_task - 1))])
    model = TPDMP(n_components=3, n_input_components=4, iters_per_beta=2).fit(
        list(X), T, goal_as_task_param=True)
    data = mx.complete_data(model.s_, model.task_params_, model.forcing_targets_, model.goals_)
    mix = model.mixture_
    kernel = mx._DAEMKernel(mix, data, model.idgmm_, 1.0, backend=backend)
    for beta in (0.3, 1.0):
        est = daem_reference.e_step(mix, data, beta, model.idgmm_)
        ref = daem_reference.m_step(mix, data, est, model.idgmm_, 1e-6)
        new, ll = kernel.iterate(mix, beta, 1e-6)
        assert rel_err(new.covariances, ref.covariances) < RTOL
        assert rel_err(new.log_phi, ref.log_phi) < RTOL
        assert rel_err(ll, est.log_likelihood) < RTOL
        mix = ref


def two_task_dim_fit():
    """A small fit with two task dims (three observed IDGMM dims) and its complete data."""
    from tpdmp.core import mixture as mx

    t, X = obstacle_demos("prop", (0.09, 0.12, 0.16), n_steps=80)
    T = np.column_stack([[0.09, 0.12, 0.16], [0.3, -0.5, 0.1]])
    model = TPDMP(n_components=3, n_input_components=4, iters_per_beta=2).fit(list(X), T)
    return model, mx.complete_data(model.s_, model.task_params_, model.forcing_targets_, None)


@pytest.mark.parametrize("backend", BACKENDS)
def test_daem_kernel_with_an_idgmm_whose_task_rows_differ(backend):
    """The compiled IDGMM E-step shares one factorization per component when the IDGMM's
    components differ only in s; an IDGMM whose task stats differ per component takes the
    general path, and both equal e_step + m_step."""
    from tpdmp.core import mixture as mx

    model, data = two_task_dim_fit()
    idg = model.idgmm_
    W = idg.log_pi.shape[0]
    bumped = mx.IDGMM(idg.log_pi, idg.means + np.linspace(0.0, 0.05, W)[None, :, None],
                      idg.variances * np.linspace(1.0, 2.0, W)[None, :, None], idg.obs_idx)
    mix = model.mixture_
    for g in (idg, bumped):
        kernel = mx._DAEMKernel(mix, data, g, 1.0, backend=backend)
        est = daem_reference.e_step(mix, data, 0.5, g)
        ref = daem_reference.m_step(mix, data, est, g, 1e-6)
        new, ll = kernel.iterate(mix, 0.5, 1e-6)
        assert rel_err(new.covariances, ref.covariances) < RTOL
        assert rel_err(new.log_phi, ref.log_phi) < RTOL


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("dim", [0, 1])  # s (the per-w entry) or a task dim (the shared block)
def test_daem_kernel_rejects_a_non_positive_definite_idgmm_covariance(backend, dim):
    from tpdmp.core import mixture as mx

    model, data = two_task_dim_fit()
    idg = model.idgmm_
    var = idg.variances.copy()
    var[..., dim] = -10.0  # the same for every w: the shared factorization's path
    bad = mx.IDGMM(idg.log_pi, idg.means, var, idg.obs_idx)
    kernel = mx._DAEMKernel(model.mixture_, data, bad, 1.0, backend=backend)
    with pytest.raises(ValueError, match="IDGMM-convolved covariance is not positive definite"):
        kernel.iterate(model.mixture_, 0.5, 1e-6)


@pytest.mark.parametrize("backend", BACKENDS)
def test_daem_kernel_on_data_without_demo_structure(backend):
    """Points whose task dims are not constant per demo (any X): still the reference iteration."""
    from tpdmp.core import mixture as mx

    t, X = obstacle_demos("shape", OBSTACLE_T, n_steps=60)
    model = TPDMP(n_components=3, n_input_components=4, iters_per_beta=2).fit(
        list(X), list(OBSTACLE_T))
    data = mx.complete_data(model.s_, model.task_params_, model.forcing_targets_, None)
    data = data + np.random.default_rng(0).normal(scale=1e-3, size=data.shape) * [0, 1, 0]
    mix = model.mixture_
    assert mx._grouped(data, 2)[0].shape[1] == data.shape[1]  # one point per group
    kernel = mx._DAEMKernel(mix, data, model.idgmm_, 1.0, backend=backend)
    est = daem_reference.e_step(mix, data, 0.5, model.idgmm_)
    ref = daem_reference.m_step(mix, data, est, model.idgmm_, 1e-6)
    new, ll = kernel.iterate(mix, 0.5, 1e-6)
    assert rel_err(new.covariances, ref.covariances) < RTOL
    assert rel_err(ll, est.log_likelihood) < RTOL


@pytest.mark.skipif(importlib.util.find_spec("numba") is None, reason="numba not installed")
@pytest.mark.parametrize("D", [1, 2, 3, 5, 8])
def test_compiled_eigenvalue_floor_equals_eigen_floor(D):
    """The Jacobi-based floor == V diag(max(lambda, eps)) V^T from LAPACK, also for
    near-singular matrices and repeated eigenvalues."""
    from tpdmp.core._daem_numba import _floor
    from tpdmp.core.gmm import eigen_floor

    rng = np.random.default_rng(D)
    work = np.empty((3, D, D))
    for case in range(20):
        A = rng.normal(size=(D, D)) * rng.uniform(0.01, 100.0, D)
        S = A @ A.T
        if case % 3 == 1 and D > 1:  # a direction at (or below) the floor
            v = rng.normal(size=D)
            v /= np.linalg.norm(v)
            S = S - (v @ S @ v - 1e-9) * np.outer(v, v)
            S = 0.5 * (S + S.T)
        if case % 3 == 2:  # repeated eigenvalues
            S = np.eye(D) * 1e-7
        eps = float(rng.choice([1e-6, 1e-2, 1.0]))
        ref = eigen_floor(S, eps)
        got = S.copy()
        _floor(got, work, eps)
        assert np.max(np.abs(got - ref)) <= 1e-12 * max(np.max(np.abs(ref)), 1.0)
        np.testing.assert_array_equal(got, got.T)


def test_chunked_gmr_equals_one_chunk(model, monkeypatch):
    """gmm.gmr in chunks of rows (bounded memory) == all rows at once, mean and covariance."""
    from tpdmp.core import gmm

    rng = np.random.default_rng(5)
    x = np.broadcast_to(np.column_stack([rng.uniform(0, 1, 333), rng.uniform(0, 0.3, 333)]),
                        (model.n_dofs_, 333, 2))
    whole = gmm.gmr(model.forcing_.gmr.direct_terms, x, True)
    monkeypatch.setattr(gmm, "GMR_CHUNK_ELEMENTS", 1)  # 64-row chunks
    parts = gmm.gmr(model.forcing_.gmr.direct_terms, x, True)
    assert parts[0].shape == whole[0].shape and parts[1].shape == whole[1].shape
    assert rel_err(parts[0], whole[0]) < 1e-14 and rel_err(parts[1], whole[1]) < 1e-14


@pytest.mark.skipif(importlib.util.find_spec("numba") is None, reason="numba not installed")
def test_compiled_gmm_em_with_localized_components_equals_numpy():
    """Many narrow components along a time-ordered first coordinate: the compiled E-step
    evaluates only the components a chunk's bound cannot rule out; the iteration still equals
    e_step + _moments, and members fitted in one batch stop independently."""
    from tpdmp.core import _backend, gmm
    from tpdmp.core._daem_numba import gmm_em_iteration

    s = np.exp(-3.0 * np.linspace(0.0, 1.0, 400))
    X = np.stack([np.column_stack([s, np.sin(6 * s + p)]) for p in (0.0, 1.0, 2.0)])
    w, m, c = gmm.init_time_segments(X, 20, 1e-6)
    for _ in range(3):
        log_resp, ll = gmm.e_step(X, w, m, c)
        w_ref, m_ref, c_ref = gmm._moments(X, np.exp(log_resp), 1e-6)
        w_new, m_new, c_new, ll_c, status = gmm_em_iteration(X, w, m, c, 1e-6)
        assert status == 0
        assert rel_err(ll_c, ll) < RTOL and rel_err(w_new, w_ref) < RTOL
        assert rel_err(m_new, m_ref) < RTOL and rel_err(c_new, c_ref) < RTOL
        w, m, c = w_ref, m_ref, c_ref
    before = _backend.get_backend()
    try:
        _backend.set_backend("numba")
        both = gmm.fit_em(X, 20, 1e-6, max_iter=40)
        alone = [gmm.fit_em(X[i], 20, 1e-6, max_iter=40) for i in range(3)]
    finally:
        _backend.set_backend(before)
    for i, r in enumerate(alone):
        np.testing.assert_array_equal(both.covariances[i], r.covariances)
        np.testing.assert_array_equal(both.weights[i], r.weights)


def test_chunked_direct_gmr_equals_one_chunk(model, monkeypatch):
    """ForcingTerm.direct_gmr over many queries in chunks of rows == one chunk."""
    from tpdmp.core import gmm

    rng = np.random.default_rng(6)
    s, T = rng.uniform(0, 1, 700), rng.uniform(0, 0.3, (700, 1))
    whole = model.forcing_.direct_gmr(s, T)
    monkeypatch.setattr(gmm, "GMR_CHUNK_ELEMENTS", 1)  # 256-row chunks
    parts = model.forcing_.direct_gmr(s, T)
    assert parts.shape == whole.shape and rel_err(parts, whole) < 1e-13


# ----------------------------------------------------------------------------------------------
# the default model's step: the three-part forcing term in Python floats
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("D_T", [1, 2])
def test_partition_point_equals_partition_of_unity(D_T):
    """The scalar partition of unity of ``step`` equals the array one: inside, at the demos
    (also duplicated ones), between them and beyond the ends."""
    from tpdmp.forcing import _prior

    rng = np.random.default_rng(5)
    Zd = rng.normal(size=(5, D_T))
    Zd[3] = Zd[1]  # two demos with the same task parameters share their weight
    nodes = _prior.partition_nodes(Zd)
    lists = (nodes[0].tolist(), nodes[1].tolist(), nodes[2].tolist())
    Zq = np.vstack([rng.uniform(-3.0, 3.0, (200, D_T)), Zd, Zd + 1e-13])
    ref = _prior.partition_of_unity(Zd, Zq, nodes)
    got = np.array([_prior.partition_point(z, lists) for z in Zq.tolist()])
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-15)
    shared = np.eye(5)
    shared[[1, 3]] = [0.0, 0.5, 0.0, 0.5, 0.0]
    np.testing.assert_array_equal(got[200:205], shared)


@functools.cache
def _default_fit(kind):
    t, X = obstacle_demos("shape", OBSTACLE_T)
    T = np.asarray(OBSTACLE_T, dtype=float)[:, None]
    if kind.startswith("2d"):  # a second task dim: inverse-distance partition of unity
        X = np.concatenate([X, X[:1] * 1.05])
        T = np.column_stack([np.append(T[:, 0], T[0, 0]), [0.0, 1.0, 0.5]])
    lam = 0.5 if kind.startswith("blend") else "auto"  # 0.5: blended beyond the box
    return TPDMP(extrapolation=lam, options={"reproduction_tol": 1.0}).fit(
        list(X), T, goal_as_task_param=kind.endswith("goal"))


def _query_tasks(model, seed):
    """The demos' task parameters and 12 random ones up to 50 % beyond the demonstrated box."""
    lo, hi = model.task_params_.min(axis=0), model.task_params_.max(axis=0)
    rng = np.random.default_rng(seed)
    return [*model.task_params_,
            *rng.uniform(lo - 0.5 * (hi - lo), hi + 0.5 * (hi - lo), (12, lo.shape[0]))]


@pytest.mark.parametrize("kind", ["1d", "2d", "goal", "blendgoal"])
def test_default_step_forcing_equals_predict_forcing(kind):
    """``step``'s forcing term of the default model (prior + mixture + demo correction, blended
    beyond the demonstrated box) equals the array path, inside, at the demos and outside."""
    model = _default_fit(kind)
    for T in _query_tasks(model, 1):
        for s0 in (1.0, 0.7, 0.2, 0.011, 1e-4):
            for ratio in (0.999, 0.97, 0.5):  # adjacent table rows, and a long period
                s1 = s0 * ratio
                got = model._step_forcing(s0, s1, np.asarray(T, dtype=float))
                ref = model._predict_forcing(np.array([s0, s1]), np.vstack([T, T]))
                assert rel_err(got, ref) < 1e-12, (T, s0, ratio)


@pytest.mark.parametrize("kind", ["goal", "2dgoal", "blendgoal"])
def test_default_step_goal_equals_predict_goal(kind):
    """``step``'s goal of a model that learns goals equals the array path bit for bit (inside,
    at the demos, outside the demonstrated box; one row, and many rows with repeats, as
    ``generate`` with changing task parameters)."""
    model = _default_fit(kind)
    tasks = np.array(_query_tasks(model, 2))
    rows = model._predict_goal(np.vstack([tasks, tasks[::-1]]))
    for i, T in enumerate(tasks):
        model._step_forcing(0.5, 0.49, T)
        got = model._step_goal(T, 0.5)
        np.testing.assert_array_equal(got, model._predict_goal(T[None])[0])
        np.testing.assert_array_equal(got, rows[i])
        np.testing.assert_array_equal(got, rows[-1 - i])


@pytest.mark.parametrize("two_dims", [False, True])
def test_goal_kernel_equals_the_generic_gmr(two_dims):
    """The goal kernel (:func:`tpdmp.forcing._term._goal_at`: quadratic features, and far from every
    component the exact per-query shift) == the generic :func:`tpdmp.core.gmm.gmr` of ``g | T``, on
    the paper's mixture alone (the mixture is the whole goal there), inside and far outside."""
    t, X = obstacle_demos("shape", OBSTACLE_T)
    T = np.asarray(OBSTACLE_T, dtype=float)[:, None]
    Tq = np.array([[0.02], [0.0903], [0.13], [0.1598], [0.3], [-0.4], [1e3]])
    if two_dims:
        T, Tq = np.column_stack([T, [0.5, -0.2]]), np.column_stack([Tq, np.linspace(-1, 2, 7)])
    model = TPDMP(**dict(MIXTURE_ONLY, n_components=4, n_input_components=5)).fit(
        list(X), T, goal_as_task_param=True)
    Z = model.forcing_.standardized(Tq)
    assert _predict.gmr_quadratic_list(model.forcing_.gmr.goal, Z[-1:, 0], Z[-1:, 1:]) is None  # far
    ref, _ = gmr(model.forcing_.gmr.goal_terms, np.broadcast_to(Z, (model.n_dofs_,) + Z.shape), False)
    got = model._predict_goal(Tq)
    for i in range(len(Tq)):
        assert rel_err(got[i], ref[:, i, 0] * model.goal_scale_) < 1e-12, Tq[i]


@pytest.mark.parametrize("kind", ["goal", "2dgoal", "blendgoal"])
def test_default_goal_equals_the_generic_gmr(kind):
    """The goal kernel (quadratic features, :func:`tpdmp.forcing._term._goal_at`) against an independent
    reference: the prior and the demo correction by array products, the mixture part by the
    generic :func:`tpdmp.core.gmm.gmr` of the goal given ``T``, blended beyond the box by the rule
    ``V_c + lambda (V - V_c)``."""
    model = _default_fit(kind)
    tasks = np.vstack([_query_tasks(model, 3), model.task_params_ * 3.0 + 1.0])
    D_T, tab = model.n_task_dims_, model.goal_table_

    def reference(Z):
        mix, _ = gmr(model.forcing_.gmr.goal_terms, np.broadcast_to(Z, (model.n_dofs_,) + Z.shape), False)
        w = _prior.partition_of_unity(model.forcing_.demo_z, Z)
        return (_prior.design(Z) @ tab[: 1 + D_T] + mix[..., 0].T * model.goal_scale_
                + w @ tab[1 + D_T :])

    Z = model.forcing_.standardized(tasks)
    ref = reference(Z)
    lam = model.extrapolation_weight_
    ref = reference(np.clip(Z, *model.forcing_.box)) * (1.0 - lam) + ref * lam
    assert (kind == "blendgoal") == bool(np.any(lam < 1.0))
    assert rel_err(model._predict_goal(tasks), ref) < 1e-12
    np.testing.assert_allclose(model._predict_goal(model.task_params_), model.goals_,
                               rtol=0, atol=1e-12 * np.abs(model.goals_).max())


# ----------------------------------------------------------------------------------------------
# gmm.GMM.predict / condition: the compiled row kernel against the NumPy reference (gmm.gmr)
# ----------------------------------------------------------------------------------------------

needs_numba = pytest.mark.skipif(importlib.util.find_spec("numba") is None,
                                 reason="numba not installed")


def random_gmr_case(seed, K, D, zero_weight):
    """A GMM with covariances of condition number <= 100 and means of spread 2 (the scale of
    tests/test_gmm.py's random_gmm), optionally with one weight exactly 0."""
    rng = np.random.default_rng(seed)
    w = rng.dirichlet(np.ones(K) * 2)
    if zero_weight and K > 1:
        w[0] = 0.0
        w /= w.sum()
    Q, _ = np.linalg.qr(rng.normal(size=(K, D, D)))
    lam = np.exp(rng.uniform(-np.log(100.0), 0.0, size=(K, D)))
    C = np.exp(rng.uniform(-1, 1, size=(K, 1, 1))) * (Q * lam[:, None, :]) @ np.swapaxes(Q, -1, -2)
    return rng, w, rng.normal(scale=2.0, size=(K, D)), 0.5 * (C + np.swapaxes(C, -1, -2))


def gmr_rounding_bound(w, m, C, ii, X):
    """First-order bounds on |compiled - reference| of GMR's mean (n, Do) and covariance
    (n, Do, Do), from the reference's own quantities. The two paths share the conditional terms
    and differ in the order of operations only; with u the unit roundoff and per component:

    * ``q = |L^-1 d|^2`` (``d = x - mu^I``): forward substitution is backward stable, so each
      path's z has relative error <= (Di + 1) u kappa (``kappa = || |L^-1| |L| ||_inf``, Skeel)
      and q <= (2 sqrt(Di) (Di + 1) kappa + Di) u q; twice for the difference of two paths;
    * the log-weight ``l = log w - (q + log det + Di log 2 pi) / 2`` adds 4 u (|log w| +
      |log det| + Di log 2 pi) + 2 u |l| (the constants are grouped differently): ``delta``;
    * normalized weights ``h = exp(l - LSE)``: relative error ``eps = delta + sum_j h_j delta_j
      + 2 u |l - LSE| + (K + 8) u`` (exp of both libraries within 2 ulp, the sum of K terms);
    * conditional means ``m = mu^O + R d``: ``dm = 2 (Di + 2) u (|mu^O| + |R| |d|)``;
    * mean: ``sum_k h_k (|m_k| (eps_k + K u) + dm_k)``; covariance ``sum_k h_k (S_k + dev dev^T)``:
      ``sum_k h_k ((eps_k + (K + 4) u) (|S_k| + |dev||dev|^T) + |Ddev| |dev|^T + |dev| |Ddev|^T)``
      with ``|Ddev| <= dm + tol_mean``;
    * results in the subnormal range (a weight ~1e-314) have an absolute, not relative, rounding
      error of half a subnormal spacing per operation: each bound also allows ``4 (K + 1)``
      spacings (``2^-1074``). Returned: the bounds of the mean, covariance, weights, h, eps and
      the bound of the conditional means.
    """
    from scipy.linalg import solve_triangular

    from tpdmp.core._numerics import LOG_2PI, chol_logdet, logsumexp

    u = np.finfo(float).eps / 2
    K, D = m.shape
    Di = len(ii)
    oo = [i for i in range(D) if i not in ii]
    t = conditional_terms(w, m, C, ii, oo)
    d = X[:, None, :] - t.mean_in[None]  # (n, K, Di)
    z = np.stack([solve_triangular(t.chol_in[k], d[:, k].T, lower=True).T for k in range(K)], 1)
    q = np.sum(z * z, axis=-1)  # (n, K)
    kappa = np.array([np.max(np.sum(np.abs(np.linalg.inv(L)) @ np.abs(L), axis=1))
                      for L in t.chol_in])
    logdet = chol_logdet(t.chol_in)
    with np.errstate(divide="ignore"):
        log_w = np.log(w)
    lp = log_w - 0.5 * (q + logdet + Di * LOG_2PI)
    lse = logsumexp(lp, axis=-1, keepdims=True)
    h = np.exp(lp - lse)
    live = h > 0  # a zero weight: both paths give exactly 0
    delta = np.where(live, u * ((4 * np.sqrt(Di) * (Di + 1) * kappa + 2 * Di) * q
                                + 4 * (np.abs(np.where(live, log_w, 0.0)) + np.abs(logdet)
                                       + Di * LOG_2PI) + 2 * np.abs(np.where(live, lp, 0.0))), 0.0)
    eps = (delta + np.sum(h * delta, axis=-1, keepdims=True)
           + 2 * u * np.abs(np.where(live, lp - lse, 0.0)) + (K + 8) * u)
    mk = t.mean_out[None] + np.einsum("koi,nki->nko", t.regression, d)
    dm = 2 * (Di + 2) * u * (np.abs(t.mean_out)[None]
                             + np.einsum("koi,nki->nko", np.abs(t.regression), np.abs(d)))
    mean = np.einsum("nk,nko->no", h, mk)
    tol_mean = np.einsum("nk,nko->no", h, np.abs(mk) * (eps + K * u)[..., None] + dm)
    dev = np.abs(mk - mean[:, None, :])
    ddev = dm + tol_mean[:, None, :]
    S = np.abs(t.cond_cov)[None] + dev[..., :, None] * dev[..., None, :]  # (n, K, Do, Do)
    tol_cov = np.einsum("nk,nkoe->noe", h, (eps + (K + 4) * u)[..., None, None] * S
                        + ddev[..., :, None] * dev[..., None, :] + dev[..., :, None] * ddev[..., None, :])
    sub = 4 * (K + 1) * np.finfo(float).smallest_subnormal
    return tol_mean + sub, tol_cov + sub, h * eps + sub, h, eps, dm + sub


def backend_predict(backend, g, ii, X):
    from tpdmp.core import _backend

    before = _backend.get_backend()
    try:
        _backend.set_backend(backend)
        mean, cov = g.predict(ii, X, return_cov=True)
        return mean, cov, g.predict(ii, X), (g.condition(ii, X[0]) if len(X) else None)
    finally:
        _backend.set_backend(before)


@needs_numba
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), K=st.integers(1, 12), D=st.integers(2, 5),
       n=st.integers(0, 200), scale=st.sampled_from([0.5, 2.0, 8.0]), zero_weight=st.booleans(),
       data=st.data())
def test_compiled_gmm_predict_and_condition_equal_the_reference(seed, K, D, n, scale, zero_weight,
                                                                data):
    """GMM.predict (mean, covariance) and GMM.condition on the compiled kernel == the NumPy
    reference (gmm.gmr / gmm.condition) within the derived rounding bound, for any input/output
    split (inputs in any order) and any number of rows (blocks of 64 and their remainders)."""
    from tpdmp.core import gmm

    ii = data.draw(st.permutations(range(D)).map(lambda p: p[: data.draw(st.integers(1, D - 1))]))
    rng, w, m, C = random_gmr_case(seed, K, D, zero_weight)
    X = m[rng.integers(K, size=n)][:, ii] + rng.normal(scale=scale, size=(n, len(ii)))
    g = gmm.GMM(w, m, C)
    ref_mean, ref_cov, ref_mean_only, ref_cond = backend_predict("numpy", g, ii, X)
    mean, cov, mean_only, cond = backend_predict("numba", g, ii, X)
    assert mean.shape == ref_mean.shape == (n, D - len(ii)) and cov.shape == ref_cov.shape
    np.testing.assert_array_equal(mean_only, mean)  # the mean does not depend on return_cov
    tol_mean, tol_cov, tol_w, h, eps, dm = gmr_rounding_bound(w, m, C, ii, X)
    assert np.all(np.abs(mean - ref_mean) <= tol_mean)
    assert np.all(np.abs(cov - ref_cov) <= tol_cov)
    np.testing.assert_array_equal(cov, np.swapaxes(cov, -1, -2))
    if n:
        assert np.all(np.abs(cond.weights - ref_cond.weights) <= tol_w[0])
        assert np.all(np.abs(cond.means - ref_cond.means) <= dm[0])
        np.testing.assert_array_equal(cond.covariances, ref_cond.covariances)  # shared terms
        # the bound is tight enough to mean something: below 1e-7 of the output's scale
        assert np.all(tol_mean <= 1e-7 * (1 + np.abs(ref_mean)))


@needs_numba
def test_compiled_gmm_predict_blocks_and_threads_give_the_same_bits(monkeypatch):
    """Each row of the compiled GMR is computed alone: rows predicted one by one, in a
    different order, or split over threads (work n K above PARALLEL_MIN_WORK) give the same
    bits as one call; far queries (up to MAX_ABS_VALUE) stay finite as on the reference."""
    from tpdmp.core import _backend, gmm
    from tpdmp.core.validation import MAX_ABS_VALUE

    rng, w, m, C = random_gmr_case(3, 40, 4, True)
    g = gmm.GMM(w, m, C)
    X = rng.normal(scale=3.0, size=(_backend.PARALLEL_MIN_WORK // 40 + 77, 2))
    before = _backend.get_backend()
    try:
        _backend.set_backend("numba")
        monkeypatch.setattr(gmm, "gmr", None)  # the compiled path must not call the reference
        _backend.set_num_threads(1)
        one = g.predict([3, 1], X, return_cov=True)
        _backend.set_num_threads(2)
        assert len(_backend.batch_blocks(len(X), len(X) * 40)) == 4
        two = g.predict([3, 1], X, return_cov=True)
        perm = rng.permutation(len(X))[:300]
        rows = [g.predict([3, 1], X[i : i + 1], return_cov=True) for i in perm[:20]]
        shuffled = g.predict([3, 1], X[perm], return_cov=True)
        far = g.predict([0], [[MAX_ABS_VALUE], [-MAX_ABS_VALUE]], return_cov=True)
    finally:
        _backend.set_num_threads(None)
        _backend.set_backend(before)
    for a, b in zip(one, two, strict=True):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(one, shuffled, strict=True):
        np.testing.assert_array_equal(a[perm], b)
    for i, r in zip(perm[:20], rows, strict=True):
        np.testing.assert_array_equal(r[0][0], one[0][i])
        np.testing.assert_array_equal(r[1][0], one[1][i])
    assert np.all(np.isfinite(far[0])) and np.all(np.isfinite(far[1]))


@needs_numba
def test_vectorized_exp_of_the_gmr_kernel_is_within_two_ulps_of_the_exact_exp():
    """_exp_block (the weights of gmr_rows) against the exact exp on (-708, 0], 0 at and below
    -708, including -inf.

    The reference is exp in extended precision (x86's 64-bit-mantissa long double, relative error
    ~1e-19, i.e. exact at double's scale), not numpy.exp, whose accuracy depends on the version
    (measured here on this test's points: numpy 2.4 0.68 ulp, numpy 1.24, the oldest supported, 1.49
    ulp, so "within 1 ulp of numpy.exp" failed there). Bound: the final ``p r + 1`` rounds (0.5 u
    relative), ``r = v - k ln 2`` rounds once (0.5 u |r| <= 0.17 u), the Horner value ``p`` enters
    as ``p r`` (<= 0.2 u), the Taylor truncation 5e-18 (0.02 u): a relative error <= 0.9 u, and a
    relative error of x u is at most 2x ulps (the ulp of a double in [2^e, 2^(e+1)) is u 2^e):
    2 ulps. Measured: 1.12 ulps.
    """
    from tpdmp.core._daem_numba import _exp_block

    if np.finfo(np.longdouble).eps > 1e-18:
        pytest.skip("no extended-precision long double on this platform")
    rng = np.random.default_rng(0)
    v = np.concatenate([-rng.uniform(0.0, 708.0, 200_000), -rng.uniform(0.0, 1.0, 20_000),
                        -np.arange(0, 709) * np.log(2.0), [0.0, -1e-300, -707.999, -708.0,
                                                          -708.5, -1e300, -np.inf]])
    top = rng.normal(size=v.shape) * 10.0
    lp = v + top
    v = lp - top  # the kernel's own difference
    got = np.empty_like(v)
    B = 64
    tb, sb = np.empty(B), np.empty(B, dtype=np.int64)
    for i0 in range(0, len(v), B):
        nb = min(B, len(v) - i0)
        seg = lp[i0 : i0 + nb].copy()
        _exp_block(seg, top[i0 : i0 + nb], nb, np.empty(B), tb, tb.view(np.int64), sb,
                   sb.view(np.float64))
        got[i0 : i0 + nb] = seg
    inside = v > -708.0
    exact = np.exp(v[inside].astype(np.longdouble))
    ulps = np.abs(got[inside].astype(np.longdouble) - exact) / np.spacing(exact.astype(float))
    assert float(np.max(ulps)) <= 2.0
    assert np.all(got[~inside] == 0.0) and np.any(~inside)
    assert got[np.flatnonzero(v == 0.0)].tolist() == [1.0] * int(np.sum(v == 0.0))


#: run in a child before tpdmp's kernels are imported: numba may write no directory outside the
#: temp dir (what a read-only install under a user without a writable home gives numba)
_READ_ONLY_INSTALL = """
import tempfile, numba.core.caching as c
_ensure = c._CacheLocator.ensure_cache_path
def _refuse(self):
    if not self.get_cache_path().startswith(tempfile.gettempdir()):
        raise PermissionError(13, "read-only file system", self.get_cache_path())
    return _ensure(self)
c._CacheLocator.ensure_cache_path = _refuse
import json, warnings
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    from tpdmp.core import _daem_numba as dn
from numba.core import config
out = {"cache": dn._CACHE, "cache_dir": config.CACHE_DIR, "warnings": [str(w.message) for w in caught]}
if dn._CACHE:
    dn.compiled_constants()
    out["path"] = dn.compiled_constants.stats.cache_path
    out["hits"] = sum(dn.compiled_constants.stats.cache_hits.values())
print(json.dumps(out))
"""


@needs_numba
@pytest.mark.skipif(not hasattr(__import__("os"), "getuid"), reason="POSIX user ids")
def test_kernels_without_a_writable_cache_directory_use_a_private_one(tmp_path):
    """numba raises RuntimeError at the decoration of a cache=True kernel when no cache
    directory is writable (importing the kernels failed: every fit and GMM.predict raised).
    The kernels are then cached in a per-user 0700 directory of the temp dir (a second process
    loads them from there), numba's own setting is restored, and a directory others may write
    is not used (compiled per process, with a warning)."""
    import json
    import os
    import subprocess
    import sys

    import tpdmp

    env = {**os.environ, "TMPDIR": str(tmp_path), "NUMBA_CACHE_DIR": "",
           "PYTHONPATH": os.path.dirname(os.path.dirname(tpdmp.__file__))}

    def child():
        res = subprocess.run([sys.executable, "-c", _READ_ONLY_INSTALL], env=env,
                             capture_output=True, text=True, check=True)
        return json.loads(res.stdout.strip().splitlines()[-1])

    first, second = child(), child()
    private = tmp_path / f"tpdmp-numba-cache-{os.getuid()}"
    for r in (first, second):
        assert r["cache"] and r["cache_dir"] == "" and r["warnings"] == []
        assert r["path"].startswith(str(private))
    assert (first["hits"], second["hits"]) == (0, 1)
    assert private.stat().st_mode & 0o777 == 0o700
    private.chmod(0o777)  # writable by others: cache files are pickles, not loaded from there
    third = child()
    assert not third["cache"] and "NUMBA_CACHE_DIR" in third["warnings"][0]


def _reference_point(ft, s0, s1, T):
    """``step``'s forcing term as it was composed before it was fused into
    :func:`tpdmp.forcing._term._point_forcing`: the phase rows, :func:`tpdmp.forcing._predict.gmr_points`,
    the table contracted and interpolated, and the sum, one function each (the same operations
    on the same arrays, so the same bits)."""
    import math

    rows, fracs = [], []
    last = ft.n_steps - 1
    for s in (s0, s1):
        j = min(max(-math.log(max(s, 1e-300)) * (last / ft.alpha_s), 0.0), float(last))
        i0 = min(int(j), last - 1)
        rows += [i0, i0 + 1]
        fracs.append(j - i0)
    out = []
    for z, coef in ft.points(np.asarray(T, dtype=float)):
        mix = _predict.gmr_points(ft.gmr.direct, (s0, s1), (z, z))
        scale = ft.forcing_scale.tolist()
        if coef is None:
            out.append([[m * c for m, c in zip(row, scale, strict=True)] for row in mix])
            continue
        i0, j0 = rows[0], rows[2]
        if 0 <= j0 - i0 <= 1:
            tab = (coef @ ft.forcing_table[i0 : j0 + 2]).tolist()
            tab = [tab[0], tab[1], tab[j0 - i0], tab[j0 - i0 + 1]]
        else:
            tab = (coef @ ft.forcing_table[rows]).tolist()
        tab = [[a * (1.0 - f) + b * f for a, b in zip(tab[2 * i], tab[2 * i + 1], strict=True)]
               for i, f in enumerate(fracs)]
        out.append([[m * c + t for m, c, t in zip(row, scale, trow, strict=True)]
                    for row, trow in zip(mix, tab, strict=True)])
    if len(out) == 1:
        return np.array(out[0])
    return np.array(_prior.blend(out[0], out[1], ft.lam.tolist(), ft.lam_one.tolist()))


def _point_cases(kind):
    """A fitted model, its query task values (inside, at the demos, beyond the box, and one far
    from every component, last) and phase pairs (adjacent table rows and a long period, the
    start and the end of the grid, clamped) for the tests of ``step``'s forcing term."""
    if kind == "paper":
        model = TPDMP(**MIXTURE_ONLY).fit(list(obstacle_demos("shape", OBSTACLE_T)[1]),
                                          list(OBSTACLE_T))
    elif kind == "3d":  # three task dims: every kind of quadratic feature, Shepard weights
        from tpdmp.datasets.families import get_family

        fam = get_family("target3")
        model = TPDMP(extrapolation=0.5, options={"reproduction_tol": 1.0}).fit(
            list(fam.demos), fam.task)
    else:
        model = _default_fit(kind)
    ft = model.forcing_
    rng = np.random.default_rng(11)
    far = model.task_params_[0] + 1e3 * (model.task_params_.max(0) - model.task_params_.min(0))
    assert _predict.gmr_quadratic_list(ft.gmr.direct, [0.5], [ft.standardized(far).tolist()]) is None
    phases = [(1.0, 0.99), (1e-9, 5e-10), (0.3, 0.01)] + [
        (s, s * r) for s, r in zip(rng.uniform(0.0, 1.0, 40), rng.choice([0.999, 0.97, 0.4], 40),
                                   strict=True)]
    tasks = [np.asarray(T, dtype=float) for T in [*_query_tasks(model, 4), far]]
    return model, tasks, phases


def _on_backend(name):
    from tpdmp.core import _backend

    before = _backend.get_backend()
    _backend.set_backend(name)
    yield
    _backend.set_backend(before)


@pytest.fixture
def numpy_backend():
    """The NumPy backend for one test (the reference implementations)."""
    yield from _on_backend("numpy")


@pytest.fixture
def numba_backend():
    """The compiled backend for one test (whatever ``TPDMP_BACKEND`` says)."""
    yield from _on_backend("numba")


@pytest.mark.parametrize("kind", ["1d", "2d", "goal", "blendgoal", "paper", "3d"])
def test_fused_step_forcing_gives_the_bits_of_its_parts(kind, numpy_backend):
    """The fused forcing term of ``step`` (the NumPy backend's) equals the composition of its
    parts bit for bit: inside, at the demos and beyond the box (blended), adjacent table rows
    and a long period, the start and the end of the grid (clamped), and far from every
    component (the exact per-query shift)."""
    model, tasks, phases = _point_cases(kind)
    ft = model.forcing_
    for T in tasks:
        for s0, s1 in phases:
            np.testing.assert_array_equal(ft.point(s0, s1, T), _reference_point(ft, s0, s1, T))


def _point_rounding_bound(ft, s0, s1, T):
    """Bound (2, B) on ``|compiled - reference|`` of ``step``'s forcing term: two evaluations
    of the same formulas that differ only in the order of their sums (BLAS products against
    loops) and in ``exp`` (numpy's, within 1 ulp, against the compiled kernels' vectorized one,
    within 2 ulps: test_vectorized_exp_of_the_gmr_kernel_is_within_two_ulps_of_the_exact_exp;
    an ulp is at most ``2 u`` relative, so the two differ by at most ``6 u`` relative).

    With ``u`` the unit roundoff and ``g(n) = n u / (1 - n u)`` (the bound of an n-term sum or
    dot product, ``|error| <= g(n) sum |terms|``), per DOF and phase: the log-weights
    ``l_k = phi . Q_k`` (``n_f`` features) differ by at most ``2 g(n_f) L_k`` with
    ``L_k = sum_f |phi_f Q_fk|`` (the features themselves are the same operations), so each
    weight ``h_k = exp(l_k)`` by a relative ``rho <= 2 g(n_f) max_k L_k + 6 u`` (first order;
    clipping at ``LOG_TINY`` only shrinks it); the means ``m_k = phi . Qm_k`` by
    ``2 g(n_f) sum_f |phi_f Qm_fk|``; the sums over the ``K`` components by ``g(K)`` of their
    absolute sums each. For ``F = sum h m / sum h`` that gives
    ``|dF| <= (rho + 2 g(K)) (sum h |m| / sum h + |F|) + sum h |dm| / sum h + u |F|``, times the
    scale, plus ``2 u`` of the result for the product and the sum with the table. The table
    rows ``coef . table[i]`` (``P`` terms) differ by ``2 g(P) |coef| . |table[i]|`` each, their
    interpolation adds ``2 u``; the blend beyond the box, ``vc + lam (v - vc)``, propagates
    ``|dvc| + lam (|dv| + |dvc|)`` plus ``3 u`` of its terms."""
    u = np.finfo(float).eps / 2

    def g(n):
        return n * u / (1 - n * u)

    d = ft.gmr.direct
    B, K = d.n_dofs, d.floor.shape[0]
    nf, cut = d.Q.shape[0], d.n_dofs * d.floor.shape[0]
    last = ft.n_steps - 1
    parts = []
    for z, coef in ft.points(T):
        bound, value = np.empty((2, B)), np.empty((2, B))
        for r, s in enumerate((s0, s1)):
            x = [s - d.x_ref_list[0]] + [t - c for t, c in zip(z, d.x_ref_list[1:], strict=True)]
            phi = np.array([1.0, *x, *[x[i] * x[j] for i, j in d.pairs]])
            A = np.abs(phi[:, None] * d.Q).sum(axis=0)
            L, Mabs = A[:cut].reshape(B, K), A[cut:].reshape(B, K, 2)[..., 0]
            Y = phi @ d.Q
            h = np.exp(np.maximum(Y[:cut].reshape(B, K), d.floor))
            m = Y[cut:].reshape(B, K, 2)[..., 0]
            den = h.sum(axis=1)
            F = (h * m).sum(axis=1) / den
            rho = 2 * g(nf) * L.max(axis=1) + 6 * u
            dF = ((rho + 2 * g(K)) * ((h * np.abs(m)).sum(axis=1) / den + np.abs(F))
                  + 2 * g(nf) * (h * Mabs).sum(axis=1) / den + u * np.abs(F))
            bound[r] = dF * ft.forcing_scale
            value[r] = np.abs(F * ft.forcing_scale)
            if coef is not None:
                j = min(max(-np.log(max(s, 1e-300)) * (last / ft.alpha_s), 0.0), float(last))
                i0 = min(int(j), last - 1)
                rows = np.abs(coef) @ np.abs(ft.forcing_table[i0 : i0 + 2])  # (2, B)
                tab = rows[0] * (1.0 - (j - i0)) + rows[1] * (j - i0)
                bound[r] += 2 * g(coef.shape[0]) * tab + 2 * u * tab
                value[r] += tab
        parts.append((bound + 2 * u * value, value))
    if len(parts) == 1:
        return parts[0][0]
    (dv, v), (dvc, vc) = parts
    lam = np.where(ft.lam_one, 1.0, ft.lam)
    blended = dvc + lam * (dv + dvc) + 3 * u * (vc + lam * (v + vc))
    return np.where(ft.lam_one, dv, blended)


@needs_numba
@pytest.mark.parametrize("kind", ["1d", "2d", "goal", "blendgoal", "paper", "3d"])
def test_compiled_step_forcing_equals_the_reference_within_its_rounding(kind, numba_backend):
    """The compiled forcing term of ``step`` (:func:`tpdmp.core._daem_numba.point_forcing`, what
    ``ForcingTerm.point`` returns on the numba backend) equals the NumPy reference within the
    rounding bound of :func:`_point_rounding_bound`, at the cases of the bit-for-bit test above;
    far from every component it declines and ``point`` returns the reference's bits (the exact
    per-query shift)."""
    from tpdmp.core import _daem_numba

    model, tasks, phases = _point_cases(kind)
    ft = model.forcing_
    worst = 0.0
    for T in tasks:
        far = T is tasks[-1]
        for s0, s1 in phases:
            ref = _reference_point(ft, s0, s1, T)
            out = np.empty_like(ref)
            assert _daem_numba.point_forcing(s0, s1, T, *ft._point_arrays, out) is not far
            got = ft.point(s0, s1, T)
            if far:
                np.testing.assert_array_equal(got, ref)
                continue
            np.testing.assert_array_equal(got, out)
            bound = _point_rounding_bound(ft, s0, s1, T)
            assert np.all(np.abs(got - ref) <= bound), (T, s0, s1, got - ref, bound)
            worst = max(worst, float(np.max(np.abs(got - ref) / np.maximum(bound, 1e-300))))
    assert worst < 1.0


@pytest.mark.parametrize("kind", ["goal", "2dgoal", "blendgoal", "3dgoal", "1dof", "paper"])
def test_batched_goal_gives_the_bits_of_the_step_goal(kind):
    """The goal of many distinct rows (one vectorized pass, :func:`tpdmp.forcing._term._goal_rows`)
    equals the goal of ``step`` (:meth:`~tpdmp.forcing._term.ForcingTerm.goal_point`, Python floats)
    bit for bit on every row: 600 random rows inside and up to twice the range beyond the box,
    the demos' own, repeated rows, and rows far from every component (the exact shift)."""
    if kind == "paper":
        t, X = obstacle_demos("shape", OBSTACLE_T)
        model = TPDMP(**MIXTURE_ONLY).fit(list(X), list(OBSTACLE_T), goal_as_task_param=True)
    elif kind in ("3dgoal", "1dof"):  # 3 task dims (inverse-distance weights); one DOF
        from tpdmp.datasets.families import get_family

        fam = get_family("target3" if kind == "3dgoal" else "slide1")
        model = TPDMP(options={"reproduction_tol": 1.0}).fit(list(fam.demos), fam.task,
                                                             goal_as_task_param=True)
    else:
        model = _default_fit(kind)
    assert model.learns_goal_
    ft = model.forcing_
    lo, hi = model.task_params_.min(axis=0), model.task_params_.max(axis=0)
    rng = np.random.default_rng(7)
    far = model.task_params_[:1] + 1e3 * (hi - lo)
    z = ft.standardized(far)[0].tolist()
    assert _predict.gmr_quadratic_list(ft.gmr.goal, [z[0]], [z[1:]]) is None  # far
    T = np.vstack([rng.uniform(lo - 2.0 * (hi - lo), hi + 2.0 * (hi - lo), (600, lo.shape[0])),
                   model.task_params_, far, -far])
    T = np.vstack([T, T[::5]])  # repeats
    got = ft.goal(T)
    ref = np.array([ft.goal_point(t) for t in T])
    np.testing.assert_array_equal(got, ref)
    for idx in ([0, 600], [1, 601, 602, 2][:_term.GOAL_POINT_ROWS]):  # a few rows (each by
        # goal_point's computation) have the bits of the vectorized pass over many
        assert 1 < len(idx) <= _term.GOAL_POINT_ROWS < T.shape[0]
        np.testing.assert_array_equal(ft.goal(T[idx]), got[idx])
    assert kind not in ("blendgoal", "1dof") or not ft.identity  # beyond the box: blended
