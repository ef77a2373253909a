"""Tests of tpdmp.core.gmm: linear-algebra kernels, densities, EM, GMR and conditioning.

Oracles: scipy.linalg / scipy.stats, the ``gmr`` package (independent GMR implementation),
closed-form Gaussian conditioning, and statistical recovery of a known GMM.
"""

from __future__ import annotations

import numpy as np
import pytest
from gmr import GMM as RefGMM
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy.linalg import cho_solve, solve_triangular
from scipy.special import logsumexp
from scipy.stats import multivariate_normal

from tpdmp.core import gmm


def random_spd(rng, D, batch=(), cond=100.0):
    """Random SPD matrices with eigenvalues in [1/cond, 1] (times a random scale)."""
    A = rng.normal(size=batch + (D, D))
    Q, _ = np.linalg.qr(A)
    lam = np.exp(rng.uniform(-np.log(cond), 0.0, size=batch + (D,)))
    scale = np.exp(rng.uniform(-1, 1, size=batch + (1, 1)))
    return scale * (Q * lam[..., None, :]) @ np.swapaxes(Q, -1, -2)


def random_gmm(rng, K, D):
    w = rng.dirichlet(np.ones(K) * 2)
    m = rng.normal(scale=2.0, size=(K, D))
    C = random_spd(rng, D, (K,))
    C = 0.5 * (C + np.swapaxes(C, -1, -2))
    return w, m, C


def assert_floored(covs, eps):
    """All eigenvalues >= eps, up to rounding of order 1e-16 |Sigma| (per matrix)."""
    ev = np.linalg.eigvalsh(covs)
    scale = np.abs(covs).max(axis=(-1, -2))
    assert np.all(ev.min(axis=-1) >= eps - 1e-13 * scale), (ev.min(axis=-1) - eps, scale)


def sample_gmm(rng, w, m, C, n):
    """Independent sampler (not tpdmp's): component labels + numpy multivariate normal."""
    lab = rng.choice(len(w), size=n, p=w)
    X = np.empty((n, m.shape[1]))
    for k in range(len(w)):
        idx = lab == k
        X[idx] = rng.multivariate_normal(m[k], C[k], size=idx.sum())
    return X, lab


# ----------------------------------------------------------------------------------------------
# Linear algebra kernels and densities
# ----------------------------------------------------------------------------------------------


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), D=st.integers(1, 6), R=st.integers(1, 4),
       batch=st.sampled_from([(), (3,), (2, 3)]))
def test_solve_lower_and_chol_solve_equal_scipy(seed, D, R, batch):
    rng = np.random.default_rng(seed)
    S = random_spd(rng, D, batch)
    L = np.linalg.cholesky(S)
    b = rng.normal(size=batch + (D,))
    B = rng.normal(size=batch + (D, R))
    y = gmm.solve_lower(L, b)
    X = gmm.chol_solve(L, B)
    for idx in np.ndindex(*batch):
        np.testing.assert_allclose(y[idx], solve_triangular(L[idx], b[idx], lower=True),
                                   rtol=1e-9, atol=1e-9 * np.abs(y[idx]).max())
        ref = cho_solve((L[idx], True), B[idx])
        np.testing.assert_allclose(X[idx], ref, rtol=1e-8, atol=1e-9 * np.abs(ref).max())


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), D=st.integers(1, 5), K=st.integers(1, 4),
       n=st.integers(1, 20))
def test_log_gaussian_equals_scipy(seed, D, K, n):
    rng = np.random.default_rng(seed)
    means = rng.normal(size=(K, D))
    covs = random_spd(rng, D, (K,))
    covs = 0.5 * (covs + np.swapaxes(covs, -1, -2))
    X = rng.normal(scale=3.0, size=(n, D))
    lp = gmm.log_gaussian(X, means, np.linalg.cholesky(covs))
    assert lp.shape == (n, K)
    for k in range(K):
        ref = multivariate_normal(means[k], covs[k]).logpdf(X)
        np.testing.assert_allclose(lp[:, k], np.atleast_1d(ref), rtol=1e-9, atol=1e-9)


def test_log_gaussian_batched_equals_unbatched():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(4, 3, 10, 2))
    means = rng.normal(size=(4, 3, 5, 2))
    L = np.linalg.cholesky(random_spd(rng, 2, (4, 3, 5)))
    lp = gmm.log_gaussian(X, means, L)
    for i, j in np.ndindex(4, 3):
        np.testing.assert_allclose(lp[i, j], gmm.log_gaussian(X[i, j], means[i, j], L[i, j]),
                                   rtol=1e-13)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), D=st.integers(1, 6),
       eps=st.sampled_from([1e-8, 1e-6, 1e-4, 1e-1]))
def test_eigen_floor_lifts_small_eigenvalues(seed, D, eps):
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.normal(size=(D, D)))
    lam = rng.choice([-1.0, 0.0, 1e-12, 1e-3, 1.0, 10.0], size=D)
    S = (Q * lam) @ Q.T
    S_asym = S + 1e-3 * np.triu(rng.normal(size=(D, D)), 1)  # non-symmetric input
    out = gmm.eigen_floor(S_asym, eps)
    np.testing.assert_array_equal(out, out.T)
    ev = np.linalg.eigvalsh(out)
    # rounding of the V diag V^T reconstruction is ~1e-15 |S|
    assert ev.min() >= eps - 1e-13 * max(1.0, np.abs(lam).max())
    # eigenvalues above the floor are kept, the others are raised to eps
    ref = np.sort(np.maximum(np.linalg.eigvalsh(0.5 * (S_asym + S_asym.T)), eps))
    np.testing.assert_allclose(ev, ref, atol=1e-12 * max(1.0, np.abs(lam).max()))


def test_eigen_floor_leaves_well_conditioned_matrix_unchanged():
    rng = np.random.default_rng(1)
    S = random_spd(rng, 4, (3,), cond=10.0)
    S = 0.5 * (S + np.swapaxes(S, -1, -2))
    out = gmm.eigen_floor(S, 1e-6)
    np.testing.assert_array_equal(out, S)
    # eps = 0 only symmetrizes
    A = rng.normal(size=(3, 3))
    np.testing.assert_array_equal(gmm.eigen_floor(A, 0.0), 0.5 * (A + A.T))


def test_cholesky_error_names_argument():
    with pytest.raises(ValueError, match="my cov is not positive definite"):
        gmm.cholesky(np.diag([1.0, -1.0]), "my cov")


# ----------------------------------------------------------------------------------------------
# Initialization
# ----------------------------------------------------------------------------------------------


def test_init_time_segments_closed_form():
    rng = np.random.default_rng(2)
    X = rng.normal(size=(23, 2))
    w, m, C = gmm.init_time_segments(X, 4, eps=0.0)
    segs = np.array_split(np.arange(23), 4)
    np.testing.assert_allclose(w, [len(s) / 23 for s in segs], rtol=1e-15)
    for k, idx in enumerate(segs):
        np.testing.assert_allclose(m[k], X[idx].mean(0), rtol=1e-13)
        np.testing.assert_allclose(C[k], np.cov(X[idx].T, ddof=1), rtol=1e-12)  # MATLAB cov
    with pytest.raises(ValueError, match="n_components"):
        gmm.init_time_segments(X, 24, 1e-6)


def test_init_kmeans_separated_clusters_ordered_by_first_coordinate():
    rng = np.random.default_rng(3)
    centers = np.array([[0.1, 0.0], [0.9, 1.0], [0.5, -1.0]])
    X = np.concatenate([c + 0.01 * rng.normal(size=(30, 2)) for c in centers])
    w, m, C = gmm.init_kmeans(X, 3, 1e-6)
    order = np.argsort(-centers[:, 0])  # descending first coordinate (time order when it is s)
    np.testing.assert_allclose(m, [X[30 * i:30 * i + 30].mean(0) for i in order], atol=1e-12)
    np.testing.assert_allclose(w, 1 / 3, rtol=1e-12)
    for k, i in enumerate(order):
        np.testing.assert_allclose(C[k], np.cov(X[30 * i:30 * i + 30].T), rtol=1e-9)


# ----------------------------------------------------------------------------------------------
# EM
# ----------------------------------------------------------------------------------------------


TRUE_W = np.array([0.3, 0.45, 0.25])
TRUE_M = np.array([[0.9, 1.0], [0.5, -0.5], [0.1, 0.8]])
TRUE_C = np.array([
    [[0.004, 0.003], [0.003, 0.05]],
    [[0.006, -0.004], [-0.004, 0.03]],
    [[0.003, 0.0], [0.0, 0.02]],
])


@pytest.mark.parametrize("init", ["time", "kmeans"])
def test_em_recovers_known_gmm(init):
    rng = np.random.default_rng(10)
    n = 4000
    X, _ = sample_gmm(rng, TRUE_W, TRUE_M, TRUE_C, n)
    if init == "time":
        X = X[np.argsort(-X[:, 0])]  # time order for a phase-like first coordinate
    else:
        X = X[rng.permutation(n)]
    g = gmm.GMM.fit(X, 3, init=init)
    order = np.argsort(-g.means[:, 0])  # match components by their first coordinate
    w, m, C = g.weights[order], g.means[order], g.covariances[order]
    nk = TRUE_W * n
    np.testing.assert_array_less(np.abs(w - TRUE_W), 5 * np.sqrt(TRUE_W * (1 - TRUE_W) / n))
    var = np.diagonal(TRUE_C, axis1=1, axis2=2)
    np.testing.assert_array_less(np.abs(m - TRUE_M), 5 * np.sqrt(var / nk[:, None]))
    # Var of a sample covariance entry: (S_ii S_jj + S_ij^2) / n_k
    se_c = np.sqrt((var[:, :, None] * var[:, None, :] + TRUE_C**2) / nk[:, None, None])
    np.testing.assert_array_less(np.abs(C - TRUE_C), 5 * se_c)


def test_em_finds_mle_fixed_point():
    """At convergence the parameters are the responsibility-weighted moments (M-step fixed point),
    and the log-likelihood is at least that of the true parameters."""
    rng = np.random.default_rng(11)
    X, _ = sample_gmm(rng, TRUE_W, TRUE_M, TRUE_C, 600)
    X = X[np.argsort(-X[:, 0])]
    r = gmm.fit_em(X, 3, tol=1e-12, max_iter=2000)
    log_resp, ll = gmm.e_step(X, r.weights, r.means, r.covariances)
    resp = np.exp(log_resp)
    nk = resp.sum(0)
    np.testing.assert_allclose(r.weights, nk / len(X), atol=1e-6)
    np.testing.assert_allclose(r.means, (resp.T @ X) / nk[:, None], atol=1e-6)
    _, ll_true = gmm.e_step(X, TRUE_W, TRUE_M, TRUE_C)
    assert ll >= ll_true


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(8, 60), D=st.integers(1, 3),
       K=st.integers(1, 4), init=st.sampled_from(["time", "kmeans"]),
       duplicates=st.booleans())
@example(seed=21, n=10, D=2, K=4, init="time", duplicates=False)
def test_em_log_likelihood_non_decreasing(seed, n, D, K, init, duplicates):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, D)) * rng.uniform(0.01, 5.0, size=D)
    X[: n // 3] += 3.0
    if duplicates:  # repeated points: the eigenvalue floor is active
        X[n // 2:] = X[n // 2]
    r = gmm.fit_em(X, K, eps=1e-6, init=init, tol=-np.inf, max_iter=40)
    ll = np.array(r.log_likelihood)
    assert np.all(np.isfinite(ll))
    # EM with the eigenvalue floor is monotone in exact arithmetic; in floating point a
    # log-density is accurate to about u * cond(Sigma) relative, so once components collapse onto
    # the floor (cond ~ |Sigma| / eps) the converged plateau wobbles by that much (hypothesis
    # found seed=21, n=10, D=2, K=4, 'time': a -4.7e-10 step at cond 7e5, on both backends)
    lam = np.linalg.eigvalsh(r.covariances)
    rounding = 64 * np.finfo(float).eps * float(np.max(lam[:, -1] / lam[:, 0]))
    tol = max(1e-10, rounding) * max(1.0, np.abs(ll).max())
    assert np.all(np.diff(ll) >= -tol), np.diff(ll).min()
    # the floor holds after every M-step, hence for the result (up to the rounding of the
    # V diag V^T reconstruction, which scales with |Sigma|, not with eps)
    assert_floored(r.covariances, 1e-6)


def test_em_stopping_rule():
    rng = np.random.default_rng(4)
    X, _ = sample_gmm(rng, TRUE_W, TRUE_M, TRUE_C, 300)
    X = X[np.argsort(-X[:, 0])]
    r = gmm.fit_em(X, 3, tol=1e-6, min_iter=5, max_iter=500)
    ll = np.array(r.log_likelihood)
    assert r.n_iter == len(ll) > 5
    assert ll[-1] - ll[-2] < 1e-6
    assert np.all(np.diff(ll)[4:-1] >= 1e-6)  # it did not stop early
    r = gmm.fit_em(X, 3, tol=1e-6, min_iter=5, max_iter=3)
    assert r.n_iter == 3 and len(r.log_likelihood) == 3
    with pytest.raises(ValueError, match="init"):
        gmm.fit_em(X, 3, init="random")


def _halving_loop(x0, tol, min_iter, max_iter, keep_last=False, masked=True):
    """em_loop on the toy iteration x -> x / 2 (exact in binary floating point): the objective
    is x, the statistic the new x, so a member stops at the first iteration it >= min_iter with
    x0 / 2**it < tol."""
    def e_step(p, active, trace):
        return p / 2, p.copy()

    def m_step(p, new, active):
        return np.where(active, new, p) if masked else new

    x0 = np.asarray(x0, dtype=float)
    return gmm.em_loop(x0, e_step, m_step, lambda tr, old, new: new, tol, min_iter, max_iter,
                       x0.shape, keep_last)


def test_em_loop_stopping_rule_by_member():
    # 1 / 2**it < 1e-2 first at it = 7; 4 / 2**it first at it = 9; 1e-3 / 2 is below tol at
    # once, but no member stops before min_iter = 3
    r = _halving_loop([1.0, 1e-3, 4.0], 1e-2, 3, 50)
    assert r.n_iter == 9 and len(r.log_likelihood) == 9
    assert np.all(r.converged)
    # a stopped member keeps the parameters its last objective was evaluated at
    np.testing.assert_array_equal(r.params, [2.0**-6, 1e-3 / 4, 4 * 2.0**-8])
    np.testing.assert_array_equal(np.array(r.log_likelihood)[:, 0],
                                  [2.0**-j for j in range(7)] + [2.0**-6] * 2)
    np.testing.assert_array_equal(r.statistic, [2.0**-7, 1e-3 / 8, 4 * 2.0**-9])


def test_em_loop_keep_last_cap_and_fixed_count():
    # keep_last: the update the stop was measured on is applied (DAEM), else not (GMM EM)
    assert float(_halving_loop(1.0, 1e-2, 1, 50, keep_last=True, masked=False).params) == 2.0**-7
    assert float(_halving_loop(1.0, 1e-2, 1, 50, masked=False).params) == 2.0**-6
    r = _halving_loop(1.0, 1e-2, 1, 5)  # the cap comes first: not converged
    assert r.n_iter == 5 and not r.converged and float(r.params) == 2.0**-5
    r = _halving_loop(1.0, -np.inf, 1, 12)  # tol = -inf: exactly max_iter iterations
    assert r.n_iter == 12 and float(r.params) == 2.0**-12
    r = _halving_loop(1.0, 1e-2, 1, 0)  # no iteration
    assert r.n_iter == 0 and r.log_likelihood == [] and r.statistic == np.inf


def test_fit_em_min_iter_zero_tests_the_first_gain():
    """Regression: ``fit_em(min_iter=0)`` raised IndexError (a gain tested after one
    iteration); the first gain exists after two iterations, as with ``min_iter=1``."""
    rng = np.random.default_rng(4)
    X, _ = sample_gmm(rng, TRUE_W, TRUE_M, TRUE_C, 200)
    X = X[np.argsort(-X[:, 0])]
    r0 = gmm.fit_em(X, 3, min_iter=0, tol=1e-3)
    r1 = gmm.fit_em(X, 3, min_iter=1, tol=1e-3)
    assert r0.n_iter == r1.n_iter >= 2
    np.testing.assert_array_equal(r0.means, r1.means)


def test_batched_fit_em_members_stop_independently():
    """Regression: a batched fit ran every member until the *last* one converged, so members
    that converge early ended with different parameters than when fitted alone."""
    rng = np.random.default_rng(0)
    X = rng.normal(size=(4, 60, 2))
    X[:, :20] += 4
    X[:, 40:] -= 4
    X[2] *= 3
    for init in ("time", "kmeans"):
        rb = gmm.fit_em(X, 3, init=init)
        for b in range(4):
            r = gmm.fit_em(X[b], 3, init=init)
            np.testing.assert_allclose(rb.weights[b], r.weights, rtol=0, atol=1e-12)
            np.testing.assert_allclose(rb.means[b], r.means, rtol=0, atol=1e-12)
            np.testing.assert_allclose(rb.covariances[b], r.covariances, rtol=0, atol=1e-12)
            np.testing.assert_allclose(np.array(rb.log_likelihood)[: r.n_iter, b],
                                       r.log_likelihood, rtol=1e-13)


def test_batched_kmeans_init_matches_single_member():
    """Regression: k-means initialization shared one random stream across batch members, so a
    member's seeding (and clustering) depended on the members before it."""
    rng = np.random.default_rng(3)
    X = rng.uniform(size=(3, 40, 2))  # no cluster structure: the seeding decides the result
    w, m, c = gmm.init_kmeans(X, 6, 1e-6)
    for b in range(3):
        wb, mb, cb = gmm.init_kmeans(X[b], 6, 1e-6)
        # same clustering; moments agree to rounding (batched vs unbatched einsum)
        np.testing.assert_allclose(m[b], mb, rtol=0, atol=1e-14)
        np.testing.assert_allclose(c[b], cb, rtol=0, atol=1e-14)
        np.testing.assert_allclose(w[b], wb, rtol=0, atol=1e-14)


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), batch=st.sampled_from([(2,), (3,), (2, 2)]),
       init=st.sampled_from(["time", "kmeans"]))
def test_batched_fit_em_equals_separate_fits(seed, batch, init):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=batch + (30, 2)) * rng.uniform(0.1, 3.0, size=batch + (1, 2))
    X[..., :10, :] += 3.0
    rb = gmm.fit_em(X, 3, init=init, max_iter=100)
    for idx in np.ndindex(*batch):
        r = gmm.fit_em(X[idx], 3, init=init, max_iter=100)
        np.testing.assert_allclose(rb.means[idx], r.means, rtol=0, atol=1e-10)
        np.testing.assert_allclose(rb.covariances[idx], r.covariances, rtol=0, atol=1e-10)
        np.testing.assert_allclose(rb.weights[idx], r.weights, rtol=0, atol=1e-10)


def test_numerically_robust_responsibilities():
    """Points far from every component (log-densities ~ -1e8) give finite responsibilities that
    sum to 1, and GMR there is finite."""
    rng = np.random.default_rng(5)
    w, m, C = random_gmm(rng, 3, 2)
    C = C * 1e-4
    X = np.array([[1e4, -1e4], [3e3, 5e3], [0.0, 0.0]])
    log_resp, ll = gmm.e_step(X, w, m, C)
    assert np.all(np.isfinite(log_resp)) and np.all(np.isfinite(ll))
    np.testing.assert_allclose(np.exp(log_resp).sum(-1), 1.0, rtol=1e-12)
    g = gmm.GMM(w, m, C)
    assert np.all(np.isfinite(g.log_prob(X)))
    mean, cov = g.predict([0], X[:, :1], return_cov=True)
    assert np.all(np.isfinite(mean)) and np.all(np.isfinite(cov))
    # far to the right, the component with the widest input variance dominates... compare with
    # a direct log-space evaluation
    lp = np.log(w) + np.stack([multivariate_normal(m[k, :1], C[k, :1, :1]).logpdf(X[:, :1])
                               for k in range(3)], axis=-1)
    h = np.exp(lp - logsumexp(lp, axis=-1, keepdims=True))
    mk = m[:, 1] + C[:, 1, 0] / C[:, 0, 0] * (X[:, :1] - m[:, 0])
    np.testing.assert_allclose(mean[:, 0], (h * mk).sum(-1), rtol=1e-9)


def test_fit_floors_degenerate_data():
    """Collinear data: covariances are singular without the floor; all eigenvalues >= eps."""
    t = np.linspace(0, 1, 50)
    X = np.stack([t, 2 * t + 1], axis=1)
    g = gmm.GMM.fit(X, 3, eps=1e-5)
    assert_floored(g.covariances, 1e-5)
    assert np.all(np.isfinite(g.log_likelihood_))


# ----------------------------------------------------------------------------------------------
# GMR and conditioning
# ----------------------------------------------------------------------------------------------


def test_gmr_far_inputs_are_finite_or_a_named_error_and_an_empty_output_is_refused():
    """Far queries follow the widest component's line (finite); beyond MAX_ABS_VALUE the squared
    distances would overflow to NaN, so they are refused, as is a query with no output left."""
    from tpdmp.core.validation import MAX_ABS_VALUE

    rng = np.random.default_rng(0)
    g = gmm.GMM.fit(rng.normal(size=(60, 2)), 2)
    for x in (1e6, 1e30, MAX_ABS_VALUE):
        mean, cov = g.predict([0], [[x], [-x]], return_cov=True)
        assert np.all(np.isfinite(mean)) and np.all(np.isfinite(cov))
    with pytest.raises(ValueError, match="X_in has values beyond"):
        g.predict([0], [[1e155]])
    with pytest.raises(ValueError, match="x_in has values beyond"):
        g.condition([0], [1e155])
    for call in (lambda: g.predict([0, 1], np.zeros((3, 2))), lambda: g.condition([1, 0], [0, 0])):
        with pytest.raises(ValueError, match="in_idx must leave at least one"):
            call()


def test_sample_names_a_bad_count_or_seed():
    g = gmm.GMM([1.0], np.zeros((1, 2)), np.eye(2)[None])
    for kw, name in (({"n_samples": -3}, "n_samples"), ({"n_samples": 2.5}, "n_samples"),
                     ({"n_samples": 4, "random_state": "x"}, "random_state")):
        with pytest.raises(ValueError, match=name):
            g.sample(**kw)
    assert g.sample(4).shape == (4, 2)


def test_gmr_single_gaussian_is_linear_regression():
    rng = np.random.default_rng(6)
    D = 5
    mu = rng.normal(size=D)
    S = random_spd(rng, D)
    S = 0.5 * (S + S.T)
    ii, oo = [0, 3], [1, 2, 4]
    Xi = rng.normal(size=(7, 2))
    mean, cov = gmm.GMM([1.0], mu[None], S[None]).predict(ii, Xi, return_cov=True)
    B = np.linalg.solve(S[np.ix_(ii, ii)], S[np.ix_(ii, oo)]).T  # S_oi S_ii^-1
    np.testing.assert_allclose(mean, mu[oo] + (Xi - mu[ii]) @ B.T, rtol=1e-10, atol=1e-12)
    schur = S[np.ix_(oo, oo)] - B @ S[np.ix_(ii, oo)]
    np.testing.assert_allclose(cov, np.broadcast_to(schur, (7, 3, 3)), rtol=1e-10, atol=1e-12)


def test_gmr_single_gaussian_matches_least_squares_on_samples():
    """Statistical check: the GMR line of a Gaussian equals the OLS fit of its samples."""
    rng = np.random.default_rng(7)
    S = np.array([[1.0, 0.6], [0.6, 0.5]])
    mu = np.array([0.3, -0.2])
    Z = rng.multivariate_normal(mu, S, size=20000)
    A = np.column_stack([np.ones(len(Z)), Z[:, 0]])
    coef, res, *_ = np.linalg.lstsq(A, Z[:, 1], rcond=None)
    xq = np.array([[-1.0], [0.0], [2.0]])
    mean, cov = gmm.GMM([1.0], mu[None], S[None]).predict([0], xq, return_cov=True)
    np.testing.assert_allclose(mean[:, 0], coef[0] + coef[1] * xq[:, 0], atol=0.03)
    np.testing.assert_allclose(cov[:, 0, 0], res[0] / len(Z), rtol=0.05)


SPLITS = [([0], [1, 2, 3]), ([1, 3], [0, 2]), ([0, 1, 2], [3]), ([2], [0, 1, 3])]


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("split", SPLITS)
def test_gmr_equals_gmr_package(seed, split):
    rng = np.random.default_rng(seed)
    K, D = 4, 4
    w, m, C = random_gmm(rng, K, D)
    ii, oo = split
    X_in = rng.normal(scale=1.5, size=(25, len(ii)))
    ours = gmm.GMM(w, m, C)
    ref = RefGMM(K, priors=w, means=m, covariances=C)
    mean, cov = ours.predict(ii, X_in, return_cov=True)
    np.testing.assert_allclose(mean, ref.predict(np.array(ii), X_in), rtol=1e-8, atol=1e-10)
    for q in range(0, 25, 6):
        rc = ref.condition(np.array(ii), X_in[q])
        oc = ours.condition(ii, X_in[q])
        np.testing.assert_allclose(oc.weights, rc.priors, rtol=1e-8, atol=1e-12)
        np.testing.assert_allclose(oc.means, rc.means, rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(oc.covariances, rc.covariances, rtol=1e-8, atol=1e-10)
        # law of total covariance over gmr's conditional mixture
        mu_c = rc.priors @ rc.means
        dev = rc.means - mu_c
        cov_ref = np.einsum("k,kij->ij", rc.priors, rc.covariances) + np.einsum(
            "k,ki,kj->ij", rc.priors, dev, dev)
        np.testing.assert_allclose(cov[q], cov_ref, rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(mean[q], mu_c, rtol=1e-8, atol=1e-10)


def test_batched_gmr_equals_unbatched():
    rng = np.random.default_rng(8)
    params = [random_gmm(rng, 3, 3) for _ in range(4)]
    W = np.stack([p[0] for p in params])
    M = np.stack([p[1] for p in params])
    C = np.stack([p[2] for p in params])
    xq = rng.normal(size=(4, 6, 1))
    terms = gmm.conditional_terms(W, M, C, [0], [1, 2])
    mean, cov = gmm.gmr(terms, xq)
    for b in range(4):
        mb, cb = gmm.GMM(*params[b]).predict([0], xq[b], return_cov=True)
        np.testing.assert_allclose(mean[b], mb, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(cov[b], cb, rtol=1e-12, atol=1e-14)
    wc, mc, cc = gmm.condition(W, M, C, [1], xq[:, 0])
    for b in range(4):
        g = gmm.GMM(*params[b]).condition([1], xq[b, 0])
        np.testing.assert_allclose(wc[b], g.weights, rtol=1e-12)
        np.testing.assert_allclose(mc[b], g.means, rtol=1e-12)


def test_log_prob_and_marginal():
    rng = np.random.default_rng(9)
    w, m, C = random_gmm(rng, 3, 3)
    g = gmm.GMM(w, m, C)
    X = rng.normal(size=(10, 3))
    ref = np.log(sum(w[k] * multivariate_normal(m[k], C[k]).pdf(X) for k in range(3)))
    np.testing.assert_allclose(g.log_prob(X), ref, rtol=1e-10)
    gm = g.marginal([2, 0])
    ref = np.log(sum(w[k] * multivariate_normal(m[k, [2, 0]], C[k][np.ix_([2, 0], [2, 0])])
                     .pdf(X[:, [2, 0]]) for k in range(3)))
    np.testing.assert_allclose(gm.log_prob(X[:, [2, 0]]), ref, rtol=1e-10)


def test_sample_moments():
    g = gmm.GMM(TRUE_W, TRUE_M, TRUE_C)
    X = g.sample(20000, random_state=1)
    mean = TRUE_W @ TRUE_M
    dev = TRUE_M - mean
    cov = np.einsum("k,kij->ij", TRUE_W, TRUE_C) + np.einsum("k,ki,kj->ij", TRUE_W, dev, dev)
    se = np.sqrt(np.diag(cov) / len(X))
    np.testing.assert_array_less(np.abs(X.mean(0) - mean), 5 * se)
    np.testing.assert_allclose(np.cov(X.T), cov, rtol=0.05, atol=2e-3)


def test_gmm_validation_errors():
    w, m, C = TRUE_W, TRUE_M, TRUE_C
    with pytest.raises(ValueError, match="weights"):
        gmm.GMM([0.5, 0.6, 0.1], m, C)
    with pytest.raises(ValueError, match="inconsistent shapes"):
        gmm.GMM(w, m[:2], C)
    with pytest.raises(ValueError, match="covariances"):
        gmm.GMM(w, m, np.full_like(C, np.nan))
    g = gmm.GMM(w, m, C)
    with pytest.raises(ValueError, match="in_idx"):
        g.predict([0, 0], np.zeros((2, 2)))
    with pytest.raises(ValueError, match="in_idx"):
        g.predict([5], np.zeros((2, 1)))
    with pytest.raises(ValueError, match="X_in"):
        g.predict([0], np.zeros((2, 2)))
    with pytest.raises(ValueError, match="x_in"):
        g.condition([0], [1.0, 2.0])
    with pytest.raises(ValueError, match="X"):
        gmm.GMM.fit(np.full((10, 2), np.inf), 2)
