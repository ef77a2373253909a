"""Oracles of docs/method.rst §10 for the mixture of GMMs, the IDGMM and the DAEM E/M steps."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import daem_reference
from tpdmp.core import mixture as mx
from tpdmp.core.dmp import forcing_targets
from tpdmp.core.gmm import conditional_terms, fit_em, gmr
from tpdmp.estimators.model import PAPER_MODEL, TPDMP

EPS = 1e-6


def _obstacle_F(Ts=(0.0903, 0.1598), n=200):
    t = np.linspace(0, 1, n)
    mj = 10 * t**3 - 15 * t**4 + 6 * t**5
    X = np.stack([np.stack([0.5 * mj, T * np.sin(np.pi * mj) ** 2], 1) for T in Ts])
    s, F = forcing_targets(X, t[1], 1.0)
    return s, F, np.array(Ts)[:, None]


@pytest.fixture(scope="module")
def setup():
    """Per-demo GMMs, the embedded mixture, complete data and IDGMM of the obstacle task."""
    s, F, T = _obstacle_F()
    M, n, B = F.shape
    Xsf = np.empty((B, M, n, 2))
    Xsf[..., 0] = s
    Xsf[..., 1] = np.moveaxis(F, 2, 0)
    demo = fit_em(Xsf, 6, EPS)
    mix = mx.build_mixture(demo.weights, demo.means, demo.covariances, T, eps_task=EPS)
    X = mx.complete_data(s, T, F)
    sg = fit_em(s[:, None], 15, EPS)
    idg = mx.build_idgmm(sg.weights, sg.means[:, 0], sg.covariances[:, 0, 0], T, B)
    return dict(s=s, F=F, T=T, demo=demo, mix=mix, X=X, idg=idg)


def _random_spd(rng, D, scale=1.0):
    A = rng.normal(size=(D, D))
    return scale * (A @ A.T + 0.5 * np.eye(D))


def test_build_mixture_embeds_per_demo_gmms(setup):
    mix, demo, T = setup["mix"], setup["demo"], setup["T"]
    assert mix.means.shape == (2, 2, 6, 3)
    np.testing.assert_array_equal(mix.means[..., 0], demo.means[..., 0])
    np.testing.assert_array_equal(mix.means[..., 2], demo.means[..., 1])
    np.testing.assert_array_equal(mix.means[:, 1, :, 1], T[1, 0])
    # eps on the task dim and zero cross-covariances with it
    np.testing.assert_array_equal(mix.covariances[..., 1, 1], EPS)
    np.testing.assert_array_equal(mix.covariances[..., 0, 1], 0.0)
    np.testing.assert_array_equal(mix.covariances[..., 1, 2], 0.0)
    np.testing.assert_allclose(np.exp(mix.log_phi).sum(-1), 1.0)


def test_idgmm_task_statistics(setup):
    idg, T = setup["idg"], setup["T"]
    np.testing.assert_allclose(idg.means[..., 1], T.mean())
    np.testing.assert_allclose(idg.variances[..., 1], np.var(T, ddof=1))
    np.testing.assert_allclose(np.exp(idg.log_pi).sum(), 1.0)
    with pytest.raises(ValueError, match="at least 2"):
        mx.build_idgmm(np.ones(1), np.zeros(1), np.ones(1), T[:1], 1)


def test_e_step_sums_and_finiteness(setup):
    """sum_{o,m} d_{w,o,m} = pi_w N; responsibilities finite although dT^2/eps ~ 2400."""
    mix, X, idg = setup["mix"], setup["X"], setup["idg"]
    N = X.shape[1]
    for beta in (0.1, 0.5, 1.0):
        est = daem_reference.e_step(mix, X, beta, idg)
        assert np.all(np.isfinite(est.log_q)) and np.all(np.isfinite(est.log_d))
        np.testing.assert_allclose(np.exp(est.log_q).sum(-1), 1.0, atol=1e-12)
        d = np.exp(est.log_d)
        np.testing.assert_allclose(d.sum(-1), np.broadcast_to(np.exp(idg.log_pi) * N, (2, 15)), rtol=1e-12)
        np.testing.assert_allclose(d.sum((-1, -2)), N, rtol=1e-12)


def test_e_step_finite_for_extreme_task_separation(setup):
    """Regression: cross-demo log-densities of -1e10 must not produce NaN responsibilities."""
    mix = setup["mix"]
    far = mx.Mixture(mix.log_phi, mix.log_pi, mix.means.copy(), mix.covariances, mix.task_idx)
    far.means[:, 1, :, 1] = 1e2  # (dT)^2 / eps ~ 1e10
    X = setup["X"].copy()
    X[:, 200:, 1] = 1e2
    est = daem_reference.e_step(far, X, 0.1, setup["idg"])
    assert np.all(np.isfinite(est.log_q))
    np.testing.assert_allclose(np.exp(est.log_q).sum(-1), 1.0, atol=1e-12)


def test_phi_sums_to_one_and_floor_every_step(setup):
    """sum(phi) = 1 at every beta; sum b + sum d = 2 N phi_new; eigenvalues >= eps."""
    mix, X, idg = setup["mix"], setup["X"], setup["idg"]
    N = X.shape[1]
    for beta in np.linspace(0.1, 1.0, 10):
        for _ in range(3):
            est = daem_reference.e_step(mix, X, float(beta), idg)
            new = daem_reference.m_step(mix, X, est, idg, EPS)
            B, M, K, D = mix.shape
            b = np.exp(est.log_q).reshape(B, -1, M, K).sum(-1).sum(1)
            dsum = np.exp(est.log_d).reshape(B, -1, M, K).sum((1, 3))
            np.testing.assert_allclose(b + dsum, 2 * N * np.exp(new.log_phi), rtol=1e-10)
            assert abs(np.exp(new.log_phi).sum(-1) - 1.0).max() < 1e-12
            lam = np.linalg.eigvalsh(new.covariances)
            assert lam.min() >= EPS * (1 - 1e-9)
            mix = new


def _mc_A(rng, Sigma, mu, o, mu_w, var_w, d, n=400_000):
    """Monte Carlo d * E_{x_O ~ N(mu_w, diag var_w)} E[(x - mu)(x - mu)^T | x_O]."""
    D = Sigma.shape[0]
    u = np.array([i for i in range(D) if i not in o])
    xo = mu_w + rng.normal(size=(n, len(o))) * np.sqrt(var_w)
    Soo = Sigma[np.ix_(o, o)]
    Suo = Sigma[np.ix_(u, o)]
    Bm = np.linalg.solve(Soo, Suo.T).T
    C = Sigma[np.ix_(u, u)] - Bm @ Suo.T
    x = np.empty((n, D))
    x[:, o] = xo
    # sample x_U from the component's conditional given x_O
    Lc = np.linalg.cholesky(C)
    x[:, u] = mu[u] + (xo - mu[o]) @ Bm.T + rng.normal(size=(n, len(u))) @ Lc.T
    diff = x - mu
    return d * diff.T @ diff / n


def test_A_blocks_match_monte_carlo():
    rng = np.random.default_rng(1)
    D = 4
    o = np.array([0, 1, 2])
    Sigma = _random_spd(rng, D)
    mu = rng.normal(size=D)
    mu_w = rng.normal(size=3)
    var_w = rng.uniform(0.2, 1.0, 3)
    d = 2.5
    idg = mx.IDGMM(np.zeros(1), mu_w[None, None], var_w[None, None], o)
    A, dsum = daem_reference.incomplete_scatter(np.full((1, 1, 1), d), idg, mu[None, None], Sigma[None, None])
    mc = _mc_A(rng, Sigma, mu, o, mu_w, var_w, d)
    np.testing.assert_allclose(dsum, d)
    np.testing.assert_allclose(A[0, 0], mc, atol=0.02 * np.abs(mc).max())


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), d=st.floats(0.01, 100.0))
def test_A_blocks_psd_and_schur(seed, d):
    """A >= 0; Schur complement A^UU - A^UO (A^OO)^-1 A^OU = d C; calA = Sigma^OO -> d Sigma^UU."""
    rng = np.random.default_rng(seed)
    D = 4
    o = np.array([0, 1])
    u = np.array([2, 3])
    Sigma = _random_spd(rng, D)
    mu = rng.normal(size=D)
    mu_w = rng.normal(size=2)
    var_w = rng.uniform(0.1, 2.0, 2)
    idg = mx.IDGMM(np.zeros(1), mu_w[None, None], var_w[None, None], o)
    A = daem_reference.incomplete_scatter(np.full((1, 1, 1), d), idg, mu[None, None],
                                          Sigma[None, None])[0][0, 0]
    assert np.linalg.eigvalsh(A).min() > -1e-9 * np.abs(A).max()
    np.testing.assert_allclose(A, A.T, atol=1e-12 * np.abs(A).max())
    Soo, Suo, Suu = Sigma[np.ix_(o, o)], Sigma[np.ix_(u, o)], Sigma[np.ix_(u, u)]
    C = Suu - Suo @ np.linalg.solve(Soo, Suo.T)
    Aoo, Auo, Auu = A[np.ix_(o, o)], A[np.ix_(u, o)], A[np.ix_(u, u)]
    np.testing.assert_allclose(Auu - Auo @ np.linalg.solve(Aoo, Auo.T), d * C,
                               rtol=1e-7, atol=1e-9 * np.abs(A).max())
    # calA = Sigma^OO: choose the IDGMM so that diag(var_w) + delta delta^T = Sigma^OO
    # (delta = 0, var_w diagonal) works only for diagonal Sigma^OO, so make it diagonal.
    S2 = Sigma.copy()
    S2[0, 1] = S2[1, 0] = 0.0
    S2 = S2 + np.eye(D) * 0.0
    if np.linalg.eigvalsh(S2).min() > 1e-6:
        idg2 = mx.IDGMM(np.zeros(1), mu[o][None, None], np.diag(S2)[o][None, None], o)
        A2 = daem_reference.incomplete_scatter(np.full((1, 1, 1), d), idg2, mu[None, None], S2[None, None])
        np.testing.assert_allclose(A2[0][0, 0][np.ix_(u, u)], d * S2[np.ix_(u, u)], rtol=1e-9)


def test_without_incomplete_data_per_demo_gmms_are_a_fixed_point(setup):
    """§10 oracle 5: DAEM without IDGMM returns to the per-demo GMMs; GMR at T_o = per-demo GMR."""
    mix, X, s = setup["mix"], setup["X"], setup["s"]
    fitted, _ = mx.fit_daem(mix, X, None, np.linspace(0.1, 1.0, 10), EPS, tol=1e-8,
                            max_iter=300)
    np.testing.assert_allclose(np.exp(fitted.log_phi), 0.5, atol=1e-6)
    rel = np.linalg.norm(fitted.covariances - mix.covariances, axis=(-2, -1)) / np.linalg.norm(
        mix.covariances, axis=(-2, -1))
    assert rel.max() < 2e-2  # up to the per-demo EM tolerance
    demo = setup["demo"]
    T = setup["T"]
    w, mu, S = fitted.flat()
    direct = conditional_terms(w, mu, S, [0, 1], [2])
    for o in range(2):
        x_in = np.broadcast_to(np.stack([s, np.full_like(s, T[o, 0])], 1), (2, len(s), 2))
        F_mix = gmr(direct, x_in, False)[0][..., 0]
        per = conditional_terms(demo.weights[:, o], demo.means[:, o], demo.covariances[:, o], [0], [1])
        F_demo = gmr(per, np.broadcast_to(s[None, :, None], (2, len(s), 1)), False)[0][..., 0]
        scale = np.abs(F_demo).max()
        np.testing.assert_allclose(F_mix, F_demo, atol=2e-2 * scale)


def test_conditional_gmm_gmr_equals_direct_gmr():
    """§10 oracle 6: GMR through p(s, F | T) equals direct GMR on (s, T) to 1e-10."""
    t = np.linspace(0, 1, 200)
    mj = 10 * t**3 - 15 * t**4 + 6 * t**5
    demos = [np.stack([0.5 * mj, T * np.sin(np.pi * mj) ** 2], 1) for T in (0.0903, 0.1598)]
    options = {**PAPER_MODEL["options"], "reproduction_tol": 1.0}
    m = TPDMP(**dict(PAPER_MODEL, iters_per_beta=5, options=options)).fit(demos,
                                                                          [[0.0903], [0.1598]])
    rng = np.random.default_rng(0)
    s = np.sort(rng.uniform(0.01, 1.0, 50))
    for Tq in (0.05, 0.12, 0.3, 1.0):
        F_cond = m.forcing_.fixed_gmr(s, np.array([Tq]), return_cov=True)
        F_dir = m.predict_forcing(s, np.column_stack([np.full_like(s, Tq)]), return_cov=True)
        # predict_forcing with a per-sample array that is constant takes the conditional path,
        # so evaluate the direct path explicitly too
        F_direct = m.forcing_.direct_gmr(s, np.full((len(s), 1), Tq))
        np.testing.assert_allclose(F_cond[0], F_direct, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(F_cond[0], F_dir[0], rtol=1e-10, atol=1e-10)


def test_only_phi_and_sigma_are_updated(setup):
    mix, X, idg = setup["mix"], setup["X"], setup["idg"]
    fitted, trace = mx.fit_daem(mix, X, idg, np.array([0.5, 1.0]), EPS, iters_per_beta=3)
    np.testing.assert_array_equal(fitted.means, mix.means)
    np.testing.assert_array_equal(fitted.log_pi, mix.log_pi)
    assert trace.n_iter == [3, 3]
    assert not np.allclose(fitted.covariances, mix.covariances)


def test_incomplete_data_spreads_the_task_variance(setup):
    """The IDGMM inflates Sigma^TT from eps towards the spread of the task parameters (§4.4)."""
    mix, X, idg = setup["mix"], setup["X"], setup["idg"]
    fitted, _ = mx.fit_daem(mix, X, idg, np.linspace(0.1, 1, 10), EPS, iters_per_beta=10)
    var_T = fitted.covariances[..., 1, 1]
    assert var_T.min() > 100 * EPS
    assert var_T.max() < 10 * np.var(setup["T"], ddof=1) + np.ptp(setup["T"]) ** 2


@pytest.mark.parametrize("backend", ["numpy", pytest.param("numba", marks=pytest.mark.skipif(
    importlib.util.find_spec("numba") is None, reason="numba (the 'fast' extra) not installed"))])
def test_incomplete_data_bounds_the_task_covariance_from_below(backend):
    """Sigma^TT_k >= rho_k diag(var_T), rho_k = d_k / (n_k + d_k), after every M-step (Loewner
    order; the module docstring's reason why no far demo's pair can be pruned), 2 task dims."""
    s, F, T1 = _obstacle_F(Ts=(0.05, 0.1, 0.2, 0.15))
    T = np.column_stack([T1[:, 0], [1.0, -0.5, 0.3, 2.0]])
    M, n, B = F.shape
    Xsf = np.stack([np.broadcast_to(s, (B, M, n)), np.moveaxis(F, 2, 0)], -1)
    demo = fit_em(Xsf, 3, EPS)
    mix = mx.build_mixture(demo.weights, demo.means, demo.covariances, T, eps_task=EPS)
    X = mx.complete_data(s, T, F)
    sg = fit_em(s[:, None], 6, EPS)
    idg = mx.build_idgmm(sg.weights, sg.means[:, 0], sg.covariances[:, 0, 0], T, B)
    kernel = mx._DAEMKernel(mix, X, idg, 1.0, backend=backend)
    var_T = np.var(T, axis=0, ddof=1)
    t = mix.task_idx
    for beta in (0.1, 0.1, 0.5, 1.0, 1.0):
        est = daem_reference.e_step(mix, X, beta, idg)
        n_k = np.exp(est.log_q).sum(axis=1)  # (B, MK)
        d_k = np.exp(est.log_d).sum(axis=1)
        rho = d_k / (n_k + d_k)
        new, _ = kernel.iterate(mix, beta, EPS)
        S = new.covariances.reshape(B, M * 3, 4, 4)[..., t[:, None], t]
        gap = np.linalg.eigvalsh(S - rho[..., None, None] * np.diag(var_T))
        # exact: gap >= 0. Rounding: Sigma is a sum over 800 points and 6 IDGMM components of
        # terms <= max |Sigma| (relative 1e-16 each) divided by the total, and rho comes from the
        # reference E-step (equal to the kernel's d to rounding): |error| < 1e3 * 1e-16 * max
        # |Sigma^TT| per entry; 1e-11 * max leaves a margin of 100 (a missing var_T term gives
        # gap ~ -rho var_T, i.e. -0.1 * max and below)
        assert gap.min() >= -1e-11 * np.abs(S).max(), (beta, gap.min())
        # and the bound is not vacuous: rho is near its mean w / (1 + w) = 1/2
        assert 0.05 < rho.mean() < 0.95
        mix = new


def test_projection_restores_per_demo_conditionals(setup):
    mix, X, idg = setup["mix"], setup["X"], setup["idg"]
    fitted, _ = mx.fit_daem(mix, X, idg, np.linspace(0.1, 1, 10), EPS, iters_per_beta=5)
    proj = mx.project_to_demos(fitted, mix)
    S = proj.covariances
    r, t = np.array([0, 2]), np.array([1])
    cond = S[..., r[:, None], r] - S[..., r[:, None], t] @ np.linalg.solve(
        S[..., t[:, None], t], S[..., t[:, None], r])
    np.testing.assert_allclose(cond, mix.covariances[..., r[:, None], r], rtol=1e-8, atol=1e-14)
    np.testing.assert_array_equal(S[..., t[:, None], t], fitted.covariances[..., t[:, None], t])


@pytest.mark.parametrize("g", [1.0, 0.5, 0.1])
def test_task_sharpening_keeps_every_conditional_and_scales_the_task_covariance(setup, g):
    """sharpen_task: Sigma^TT -> g Sigma^TT with p(s, F | T) (slopes and Schur complement) kept;
    checked against the generic conditioning at several T, also far outside the demos."""
    from tpdmp.core.gmm import condition

    mix, X, idg = setup["mix"], setup["X"], setup["idg"]
    fitted, _ = mx.fit_daem(mix, X, idg, np.linspace(0.1, 1, 10), EPS, iters_per_beta=5)
    sharp = mx.sharpen_task(fitted, g)
    t = np.array([1])
    np.testing.assert_allclose(sharp.covariances[..., t[:, None], t],
                               g * fitted.covariances[..., t[:, None], t], rtol=1e-15)
    assert np.all(np.linalg.eigvalsh(sharp.covariances) > 0)
    w0, mu0, S0 = fitted.flat()
    w1, mu1, S1 = sharp.flat()
    B = w0.shape[0]
    for Tq in (0.0903, 0.12, 0.1598, 0.3):
        Tb = np.full((B, 1), Tq)
        cw0, cm0, cS0 = condition(w0, mu0, S0, [1], Tb)
        cw1, cm1, cS1 = condition(w1, mu1, S1, [1], Tb)
        np.testing.assert_allclose(cm1, cm0, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(cS1, cS0, rtol=1e-8, atol=1e-14)
        if g == 1.0:
            np.testing.assert_array_equal(cw1, cw0)
    # sharper weighting: at a demo's own T its own components gain weight
    K = mix.shape[2]
    for o, To in enumerate(setup["T"][:, 0] if setup["T"].ndim == 2 else setup["T"]):
        Tb = np.full((B, 1), To)
        own0 = condition(w0, mu0, S0, [1], Tb)[0].reshape(B, -1, K)[:, o].sum(-1)
        own1 = condition(w1, mu1, S1, [1], Tb)[0].reshape(B, -1, K)[:, o].sum(-1)
        assert np.all(own1 >= own0 - 1e-12) if g < 1 else np.allclose(own1, own0)
