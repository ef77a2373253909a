r"""Gaussian mixture models in log space: densities, EM with an eigenvalue floor, GMR, conditioning.

Paper Sect. 2.2 (GMM over (s, F) and GMR) and Sect. 6 (time-segment initialization).

* Densities use Cholesky factors and triangular solves; no covariance is ever inverted.
* EM (full covariances) floors the eigenvalues of every covariance at ``eps`` after every M-step
  and after initialization (paper Sect. 2.2, ref. [5]): ``Sigma <- V diag(max(lambda, eps)) V^T``.
* GMR (paper Sect. 2.2; the paper's ``mu_k^C`` is read ``mu_k^O``, docs/method.rst §2.2)::

      E[x_O | x_I] = sum_k h_k(x_I) [mu_k^O + Sigma_k^{OI} (Sigma_k^{II})^{-1} (x_I - mu_k^I)]
      log h_k = log pi_k + log N(x_I; mu_k^I, Sigma_k^{II}) - LSE_l(...)

  with the covariance by the law of total covariance.

Array functions accept any number of leading batch dimensions, so many small GMMs (one per demo
and DOF) are fitted in one vectorized EM.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ._backend import batch_blocks, compiled_kernels, run_blocks
from ._numerics import DEAD, FLOOR, LOG_2PI, chol_logdet, logsumexp
from .validation import FloatArray, as_finite_array, check_int, check_max_abs, check_positive

# ----------------------------------------------------------------------------------------------
# Linear algebra kernels
# ----------------------------------------------------------------------------------------------


def solve_lower(L: FloatArray, b: FloatArray) -> FloatArray:
    """Batched forward substitution ``L y = b`` for lower-triangular ``L``.

    Parameters
    ----------
    L : ndarray, shape (..., D, D)
        Lower-triangular factors (broadcast against ``b``).
    b : ndarray, shape (..., D)

    Returns
    -------
    y : ndarray, shape broadcast of (..., D)
    """
    D = L.shape[-1]
    shape = np.broadcast_shapes(L.shape[:-1], b.shape)
    y = np.empty(shape)
    for i in range(D):
        acc = b[..., i]
        if i:
            acc = acc - np.einsum("...j,...j->...", L[..., i, :i], y[..., :i])
        y[..., i] = acc / L[..., i, i]
    return y


def chol_solve(L: FloatArray, B: FloatArray) -> FloatArray:
    """Solve ``(L L^T) X = B`` for matrices ``B`` by two triangular solves (no inverse).

    Parameters
    ----------
    L : ndarray, shape (..., D, D)
        Lower-triangular Cholesky factors (broadcast against ``B``).
    B : ndarray, shape (..., D, R)
        Right-hand sides, one per column.

    Returns
    -------
    X : ndarray, shape broadcast of (..., D, R)
    """
    Bt = np.swapaxes(B, -1, -2)  # (..., R, D)
    Lb = L[..., None, :, :]
    y = solve_lower(Lb, Bt)
    # back substitution with L^T
    D = L.shape[-1]
    x = np.empty_like(y)
    for i in range(D - 1, -1, -1):
        acc = y[..., i]
        if i < D - 1:
            acc = acc - np.einsum("...j,...j->...", Lb[..., i + 1 :, i], x[..., i + 1 :])
        x[..., i] = acc / Lb[..., i, i]
    return np.swapaxes(x, -1, -2)


def inverse_lower(L: FloatArray) -> FloatArray:
    """``L^-1`` of lower-triangular factors (..., D, D) by forward substitution.

    Row ``i`` of ``solve_lower(L, I)`` is ``L^-1 e_i``; the transpose gives ``L^-1``. Used to
    precompute whitening factors ``z = L^-1 (x - mu)`` for matmul-based hot paths.

    Parameters
    ----------
    L : ndarray, shape (..., D, D)
        Lower-triangular factors with a non-zero diagonal.

    Returns
    -------
    L_inv : ndarray, shape (..., D, D)
        Lower-triangular inverses.
    """
    eye = np.broadcast_to(np.eye(L.shape[-1]), L.shape)
    return np.swapaxes(solve_lower(L[..., None, :, :], eye), -1, -2)


def symmetrize(S: FloatArray) -> FloatArray:
    """``(S + S^T) / 2`` over the last two axes.

    Parameters
    ----------
    S : ndarray, shape (..., D, D)

    Returns
    -------
    S_sym : ndarray, shape (..., D, D)
        Exactly symmetric.
    """
    return 0.5 * (S + np.swapaxes(S, -1, -2))


def eigen_floor(cov: FloatArray, eps: float) -> FloatArray:
    """The paper's eigenvalue regularization: ``V diag(max(lambda, eps)) V^T`` (Sect. 2.2).

    Parameters
    ----------
    cov : ndarray, shape (..., D, D)
    eps : float
        Eigenvalue floor (explicit; ``0`` only symmetrizes).

    Returns
    -------
    cov : ndarray, shape (..., D, D)
        Symmetric, all eigenvalues ``>= eps``.
    """
    S = symmetrize(cov)
    if eps <= 0:
        return S
    lam, V = np.linalg.eigh(S)
    if np.all(lam >= eps):
        return S
    lam = np.maximum(lam, eps)
    return symmetrize((V * lam[..., None, :]) @ np.swapaxes(V, -1, -2))


def cholesky(cov: FloatArray, name: str = "covariance") -> FloatArray:
    """Batched Cholesky factor with a clear error for a non positive-definite matrix.

    Parameters
    ----------
    cov : ndarray, shape (..., D, D)
        Symmetric matrices.
    name : str
        What ``cov`` is, for the error message.

    Returns
    -------
    L : ndarray, shape (..., D, D)
        Lower-triangular factors, ``L L^T = cov``.

    Raises
    ------
    ValueError
        If a matrix is not positive definite.
    """
    try:
        L: FloatArray = np.asarray(np.linalg.cholesky(cov), dtype=np.float64)
    except np.linalg.LinAlgError:
        raise ValueError(
            f"{name} is not positive definite; raise the eigenvalue floor eps"
        ) from None
    return L


def log_gaussian(X: FloatArray, means: FloatArray, chol: FloatArray) -> FloatArray:
    """Log-density of each point under each Gaussian.

    Parameters
    ----------
    X : ndarray, shape (..., n, D)
    means : ndarray, shape (..., K, D)
    chol : ndarray, shape (..., K, D, D)
        Lower Cholesky factors of the covariances.

    Returns
    -------
    logp : ndarray, shape (..., n, K)
    """
    diff = X[..., :, None, :] - means[..., None, :, :]
    z = solve_lower(chol[..., None, :, :, :], diff)
    maha = np.einsum("...d,...d->...", z, z)
    logdet = chol_logdet(chol)
    D = X.shape[-1]
    return -0.5 * (maha + logdet[..., None, :] + D * LOG_2PI)


# ----------------------------------------------------------------------------------------------
# Initialization and EM
# ----------------------------------------------------------------------------------------------


def _moments(X: FloatArray, resp: FloatArray, eps: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Weighted means, covariances and weights (M-step). X (..., n, D), resp (..., n, K)."""
    nk = resp.sum(axis=-2)  # (..., K)
    safe = np.maximum(nk, FLOOR)
    means = np.einsum("...nk,...nd->...kd", resp, X) / safe[..., None]
    diff = X[..., :, None, :] - means[..., None, :, :]
    covs = np.einsum("...nk,...nkd,...nke->...kde", resp, diff, diff) / safe[..., None, None]
    weights = nk / nk.sum(axis=-1, keepdims=True)
    return weights, means, eigen_floor(covs, eps)


def init_time_segments(X: FloatArray, n_components: int, eps: float) -> tuple[FloatArray, ...]:
    """Paper Sect. 6 initialization: equal contiguous segments of the samples (in time order).

    Means are segment means, covariances the unbiased sample covariances (as MATLAB ``cov``),
    weights ``n_k / n``; the eigenvalue floor follows.

    Parameters
    ----------
    X : ndarray, shape (..., n, D)
        Samples in time order.
    n_components : int
    eps : float

    Returns
    -------
    weights (..., K), means (..., K, D), covariances (..., K, D, D)
    """
    n = X.shape[-2]
    if n_components > n:
        raise ValueError(f"n_components ({n_components}) exceeds the number of samples ({n})")
    segs = np.array_split(np.arange(n), n_components)
    means = np.stack([X[..., idx, :].mean(axis=-2) for idx in segs], axis=-2)
    covs = []
    for k, idx in enumerate(segs):
        diff = X[..., idx, :] - means[..., k : k + 1, :]
        covs.append(np.einsum("...nd,...ne->...de", diff, diff) / max(len(idx) - 1, 1))
    weights = np.broadcast_to(
        np.array([len(idx) / n for idx in segs]), X.shape[:-2] + (n_components,)
    ).copy()
    return weights, means, eigen_floor(np.stack(covs, axis=-3), eps)


def _kmeans_labels(x: FloatArray, K: int, rng: np.random.Generator, n_init: int) -> np.ndarray:
    """Lloyd's k-means with k-means++ seeding; best of ``n_init`` restarts. x (n, D)."""
    best, best_cost = None, np.inf
    for _ in range(n_init):
        centers = [x[rng.integers(len(x))]]
        for _k in range(1, K):
            d2 = np.min(((x[:, None, :] - np.array(centers)[None]) ** 2).sum(-1), axis=1)
            p = d2 / d2.sum() if d2.sum() > 0 else None
            centers.append(x[rng.choice(len(x), p=p)])
        C = np.array(centers)
        for _it in range(100):
            lab = np.argmin(((x[:, None, :] - C[None]) ** 2).sum(-1), axis=1)
            newC = np.array([x[lab == k].mean(0) if np.any(lab == k) else C[k] for k in range(K)])
            if np.allclose(newC, C):
                break
            C = newC
        cost = ((x - C[lab]) ** 2).sum()
        if cost < best_cost:
            best, best_cost = lab, cost
    assert best is not None
    return best


def init_kmeans(
    X: FloatArray, n_components: int, eps: float, random_state: int = 0, n_init: int = 5
) -> tuple[FloatArray, ...]:
    """k-means initialization (docs/method.rst §11; not in the paper): hard clusters -> moments.

    Deterministic for a given seed.

    Parameters
    ----------
    X : ndarray, shape (..., n, D)
        Samples; every batch member is clustered separately.
    n_components : int
    eps : float
        Eigenvalue floor of the covariances.
    random_state : int
        Seed of each batch member's k-means.
    n_init : int
        k-means restarts; the best (lowest inertia) labelling is kept.

    Returns
    -------
    weights (..., K), means (..., K, D), covariances (..., K, D, D)
        As :func:`init_time_segments`; clusters ordered by decreasing mean of the first coordinate.
    """
    lead = X.shape[:-2]
    Xf = X.reshape((-1,) + X.shape[-2:])
    resp = np.zeros(Xf.shape[:-1] + (n_components,))
    for b in range(Xf.shape[0]):
        # a fresh generator per batch member: member b gets the same seeding as when fitted alone
        rng = np.random.default_rng(random_state)
        lab = _kmeans_labels(Xf[b], n_components, rng, n_init)
        # order clusters by their first-coordinate mean (descending: time order when it is s)
        order = np.argsort([-Xf[b][lab == k, 0].mean() if np.any(lab == k) else 0.0
                            for k in range(n_components)])
        resp[b, np.arange(len(lab)), np.argsort(order)[lab]] = 1.0
    w, m, c = _moments(Xf, resp, eps)
    # unbiased covariances, as in the time-segment initialization
    nk = resp.sum(axis=-2)
    c = eigen_floor(c * (nk / np.maximum(nk - 1, 1))[..., None, None], eps)
    return (w.reshape(lead + w.shape[1:]), m.reshape(lead + m.shape[1:]),
            c.reshape(lead + c.shape[1:]))


@dataclass
class EMResult:
    """Fitted GMM parameters (with batch dims) and the EM trace."""

    weights: FloatArray
    means: FloatArray
    covariances: FloatArray
    log_likelihood: list[FloatArray] = field(default_factory=list)
    n_iter: int = 0


def e_step(
    X: FloatArray, weights: FloatArray, means: FloatArray, covs: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Log-responsibilities and per-batch mean log-likelihood.

    Parameters
    ----------
    X : ndarray, shape (..., n, D)
    weights, means, covs : GMM parameters with batch dims (..., K[, D[, D]])

    Returns
    -------
    log_resp : ndarray, shape (..., n, K)
    mean_ll : ndarray, shape (...)
    """
    with np.errstate(divide="ignore"):
        log_w = np.log(weights)
    lp = log_gaussian(X, means, cholesky(covs)) + log_w[..., None, :]
    norm = logsumexp(lp, axis=-1, keepdims=True)
    return lp - norm, norm[..., 0].mean(axis=-1)


@dataclass
class EMRun:
    """What :func:`em_loop` returns.

    Attributes
    ----------
    params : object
        The parameters at the end (as ``m_step`` builds them).
    log_likelihood : list
        The objective of every E-step, each of the batch shape (a float for an unbatched fit).
    n_iter : int
        Iterations run (E-steps).
    statistic : object
        The stopping statistic of the last iteration (``inf`` when none ran).
    converged : ndarray of bool, batch shape
        Which batch members met the stopping rule (the others ran into ``max_iter``).
    """

    params: Any
    log_likelihood: list[Any]
    n_iter: int
    statistic: Any
    converged: np.ndarray


def em_loop(
    params: Any,
    e_step: Callable[[Any, np.ndarray, list[Any]], tuple[Any, Any]],
    m_step: Callable[[Any, Any, np.ndarray], Any],
    statistic: Callable[[list[Any], Any, Any], Any],
    tol: float,
    min_iter: int,
    max_iter: int,
    batch_shape: tuple[int, ...] = (),
    keep_last: bool = False,
) -> EMRun:
    """The one EM loop of tpdmp: the per-demo GMMs (:func:`fit_em`), the DAEM at every
    temperature (:func:`tpdmp.core.mixture.fit_daem`) and the TP-GMM
    (:func:`tpdmp.baselines.tpgmm.fit_tpgmm_em`) run it with their own hooks.

    Iteration ``it = 1, 2, ..., max_iter``:

    1. ``stats, ll = e_step(params, active, trace)``: the E-step at ``params``; ``ll`` (the
       objective at ``params``, batch shape) is appended to ``trace``. ``stats`` is whatever the
       M-step needs (a fused compiled iteration may return the new parameters themselves).
    2. ``stat = statistic(trace, params, stats)``; from ``it >= min_iter`` on, every batch member
       with ``stat < tol`` stops (``tol = -inf``: exactly ``max_iter`` iterations).
    3. When no member is active the loop ends (after the M-step only if ``keep_last``: DAEM
       keeps the update its change statistic was measured on, the GMM EMs the parameters their
       last log-likelihood was measured at); else ``params = m_step(params, stats, active)``
       (``m_step`` keeps the stopped members' parameters).

    Parameters
    ----------
    params : object
        Initial parameters.
    e_step, m_step, statistic : callable
        The hooks above.
    tol : float
        Stop below this statistic.
    min_iter : int
        The first iteration at which a member may stop.
    max_iter : int
        At most this many iterations.
    batch_shape : tuple of int
        Shape of the batch members that stop independently (``()``: one fit).
    keep_last : bool
        Apply the M-step of the iteration in which the loop stops.

    Returns
    -------
    EMRun
    """
    trace: list[Any] = []
    active = np.ones(batch_shape, dtype=bool)
    stat: Any = np.inf
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007
        stats, ll = e_step(params, active, trace)
        trace.append(ll)
        stat = statistic(trace, params, stats)
        if it >= min_iter:
            active = active & np.logical_not(stat < tol)
            if not np.any(active):
                if keep_last:
                    params = m_step(params, stats, active)
                break
        params = m_step(params, stats, active)
    return EMRun(params, trace, it, stat, ~active)


def log_likelihood_gain(trace: list[Any], params: Any = None, stats: Any = None) -> Any:
    """The stopping statistic of the GMM EMs: the gain ``trace[-1] - trace[-2]`` of the mean
    log-likelihood (``inf`` after the first iteration, when there is no gain yet).

    Parameters
    ----------
    trace : list of ndarray or float
        The objectives so far (:func:`em_loop`).
    params, stats : object
        Unused (the :func:`em_loop` hook signature).

    Returns
    -------
    gain : ndarray or float
        Batch shape of the trace's entries.
    """
    return trace[-1] - trace[-2] if len(trace) > 1 else np.inf


def fit_em(
    X: FloatArray,
    n_components: int,
    eps: float = 1e-6,
    init: str = "time",
    tol: float = 1e-6,
    min_iter: int = 5,
    max_iter: int = 500,
    random_state: int = 0,
) -> EMResult:
    """EM for full-covariance GMMs, vectorized over leading batch dimensions (paper Sect. 2.2).

    Stops when every batch member's mean log-likelihood gain is below ``tol`` (after
    ``min_iter`` gains and at most ``max_iter`` iterations, docs/method.rst §2.1). A member that
    has converged is frozen while the others iterate, so a batched fit equals separate fits.

    Parameters
    ----------
    X : ndarray, shape (..., n, D)
        Samples (in time order for ``init='time'``).
    n_components : int
    eps : float
        Eigenvalue floor applied after initialization and every M-step.
    init : {'time', 'kmeans'}
        Time-segment initialization (paper) or k-means (option).
    tol, min_iter, max_iter : stopping rule.
    random_state : int
        Seed for k-means.

    Returns
    -------
    EMResult
        ``log_likelihood`` holds the mean log-likelihood (shape (...)) before each M-step.
    """
    if init == "time":
        w, m, c = init_time_segments(X, n_components, eps)
    elif init == "kmeans":
        w, m, c = init_kmeans(X, n_components, eps, random_state)
    else:
        raise ValueError(f"init must be 'time' or 'kmeans', got {init!r}")
    kern = compiled_kernels()

    def e_step(p: tuple[FloatArray, ...], active: np.ndarray, trace: list[Any]) -> tuple[Any, Any]:
        """E-step and M-step in one (the compiled kernel fuses them): the new parameters and
        the mean log-likelihood at ``p``."""
        w, m, c = p
        if kern is None:
            w_new, m_new, c_new, ll = _em_iteration(X, w, m, c, eps)
        elif np.all(active):
            w_new, m_new, c_new, ll = _em_iteration_compiled(kern, X, w, m, c, eps)
        else:  # the compiled loop runs member by member: skip the frozen ones (same results)
            w_new, m_new, c_new, ll = w.copy(), m.copy(), c.copy(), trace[-1].copy()
            w_new[active], m_new[active], c_new[active], ll[active] = _em_iteration_compiled(
                kern, X[active], w[active], m[active], c[active], eps)
        return (w_new, m_new, c_new), ll

    def m_step(p: tuple[FloatArray, ...], new: tuple[FloatArray, ...],
               active: np.ndarray) -> tuple[FloatArray, ...]:
        """The new parameters of the active members; a converged member keeps its own."""
        if np.all(active):
            return new
        w, m, c = p
        return (np.where(active[..., None], new[0], w),
                np.where(active[..., None, None], new[1], m),
                np.where(active[..., None, None, None], new[2], c))

    # Batch members stop independently: a converged member keeps its parameters while the others
    # iterate, so a batched fit equals fitting every member on its own. A gain needs two
    # iterations: the first stop is tested after min_iter gains, at iteration min_iter + 1.
    run = em_loop((w, m, c), e_step, m_step, log_likelihood_gain, tol, min_iter + 1, max_iter,
                  X.shape[:-2])
    w, m, c = run.params
    return EMResult(w, m, c, run.log_likelihood, run.n_iter)


def _em_iteration(
    X: FloatArray, w: FloatArray, m: FloatArray, c: FloatArray, eps: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """One EM iteration: the updated (weights, means, covariances) and the mean log-likelihood
    *before* the update. A component with ``n_k < 1e-10 n`` keeps its mean and covariance."""
    log_resp, ll = e_step(X, w, m, c)
    return (*m_step(X, np.exp(log_resp), eps, m, c), ll)


def m_step(
    X: FloatArray, resp: FloatArray, eps: float, means: FloatArray, covs: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """M-step of a full-covariance GMM: weights, means and floored covariances.

    A component whose responsibilities sum to less than ``DEAD * n`` (``tpdmp.core._numerics``) keeps
    its mean and covariance and a weight of at least ``FLOOR``. Used by :func:`fit_em` and by
    the TP-GMM EM (per frame, with shared responsibilities).

    Parameters
    ----------
    X : ndarray, shape (..., n, D)
    resp : ndarray, shape (..., n, K)
        Responsibilities (rows sum to 1).
    eps : float
        Eigenvalue floor of the new covariances.
    means : ndarray, shape (..., K, D)
    covs : ndarray, shape (..., K, D, D)
        The current parameters (kept for dead components).

    Returns
    -------
    weights (..., K), means (..., K, D), covariances (..., K, D, D)
    """
    nk = resp.sum(axis=-2)
    w_new, m_new, c_new = _moments(X, resp, eps)
    dead = nk < DEAD * X.shape[-2]  # keep a component that lost all its data
    if np.any(dead):
        m_new = np.where(dead[..., None], means, m_new)
        c_new = np.where(dead[..., None, None], covs, c_new)
        w_new = np.maximum(w_new, FLOOR)
        w_new /= w_new.sum(axis=-1, keepdims=True)
    return w_new, m_new, c_new


def _em_iteration_compiled(
    kern: Any, X: FloatArray, w: FloatArray, m: FloatArray, c: FloatArray, eps: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """:func:`_em_iteration` by the compiled kernel (batch dims flattened for the call)."""
    lead = X.shape[:-2]
    n, D = X.shape[-2:]
    K = w.shape[-1]
    args = (np.ascontiguousarray(X.reshape(-1, n, D), dtype=np.float64),
            np.ascontiguousarray(w.reshape(-1, K)), np.ascontiguousarray(m.reshape(-1, K, D)),
            np.ascontiguousarray(c.reshape(-1, K, D, D)))
    P = args[0].shape[0]
    # blocks of members on threads (the kernel releases the GIL; members are independent)
    parts = run_blocks(lambda b: kern.gmm_em_iteration(*(a[b] for a in args), float(eps)),
                       batch_blocks(P, P * n * K))
    if any(p[4] for p in parts):
        raise ValueError("covariance is not positive definite; raise the eigenvalue floor eps")
    w_new, m_new, c_new, ll = (np.concatenate([p[i] for p in parts]) for i in range(4))
    return (w_new.reshape(lead + (K,)), m_new.reshape(lead + (K, D)),
            c_new.reshape(lead + (K, D, D)), ll.reshape(lead))


# ----------------------------------------------------------------------------------------------
# GMR and conditioning
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ConditionalTerms:
    """Precomputed pieces of ``p(x_O | x_I)`` for every component (batch dims allowed).

    ``log_w`` are log mixture weights; ``chol_in`` the Cholesky factors of ``Sigma^{II}``;
    ``regression`` the matrices ``Sigma^{OI} (Sigma^{II})^{-1}``; ``cond_cov`` the Schur complements.
    """

    log_w: FloatArray  # (..., K)
    mean_in: FloatArray  # (..., K, Di)
    mean_out: FloatArray  # (..., K, Do)
    chol_in: FloatArray  # (..., K, Di, Di)
    regression: FloatArray  # (..., K, Do, Di)
    cond_cov: FloatArray  # (..., K, Do, Do)


def conditional_terms(
    weights: FloatArray, means: FloatArray, covs: FloatArray,
    in_idx: Sequence[int], out_idx: Sequence[int],
) -> ConditionalTerms:
    """Precompute GMR terms for an input/output split (once per model, not per query).

    Parameters
    ----------
    weights : ndarray, shape (..., K)
    means : ndarray, shape (..., K, D)
    covs : ndarray, shape (..., K, D, D)
    in_idx, out_idx : sequence of int
        Input dims ``I`` and output dims ``O`` (disjoint).

    Returns
    -------
    terms : ConditionalTerms
        The per-component pieces of ``p(x_O | x_I)``, shapes as listed in its attributes.
    """
    ii = np.asarray(in_idx)
    oo = np.asarray(out_idx)
    S_ii = covs[..., ii[:, None], ii]
    S_oi = covs[..., oo[:, None], ii]
    S_oo = covs[..., oo[:, None], oo]
    L = cholesky(S_ii, "input covariance block")
    reg = np.swapaxes(chol_solve(L, np.swapaxes(S_oi, -1, -2)), -1, -2)  # S_oi S_ii^-1
    cond = symmetrize(S_oo - reg @ np.swapaxes(S_oi, -1, -2))
    with np.errstate(divide="ignore"):  # a weight that underflowed to 0 gives log w = -inf
        log_w = np.log(weights)
    return ConditionalTerms(log_w, means[..., ii], means[..., oo], L, reg, cond)


#: Elements (query rows x components x batch) of the per-chunk temporaries of :func:`gmr`.
GMR_CHUNK_ELEMENTS = 1 << 18


def gmr(
    terms: ConditionalTerms, x_in: FloatArray, return_cov: bool = True
) -> tuple[FloatArray, FloatArray | None]:
    """Gaussian mixture regression ``E[x_O | x_I]`` and ``Cov[x_O | x_I]`` (paper Sect. 2.2).

    Parameters
    ----------
    terms : ConditionalTerms
        From :func:`conditional_terms`, batch dims ``(...)``.
    x_in : ndarray, shape (..., n, Di)
        Query inputs.
    return_cov : bool

    Returns
    -------
    mean : ndarray, shape (..., n, Do)
    cov : ndarray, shape (..., n, Do, Do) or None

    Notes
    -----
    The queries are processed in chunks of rows (:data:`GMR_CHUNK_ELEMENTS` per temporary), so
    the memory is bounded for any ``n``; each row's result does not depend on the chunking.

    The generic GMR (any input/output split, the full covariance, batch dims): the one of
    :meth:`GMM.predict` on the NumPy backend (its compiled twin
    :func:`tpdmp.core._daem_numba.gmr_rows`), of :class:`tpdmp.baselines.TPGMM` and of the
    per-demo fits (:func:`tpdmp.estimators._components.rollout_misfit`), and the tests'
    reference for the forcing term's kernels (:mod:`tpdmp.forcing._predict`). Those compute the
    same GMR in other float operations (one matmul of factors expanded about a reference point,
    components skipped), equal to this one to rounding only: the bits of ``TPDMP``'s outputs
    are theirs, the bits of the outputs above this function's, so neither replaces the other.
    """
    n = x_in.shape[-2]
    size = int(np.prod(np.broadcast_shapes(x_in.shape[:-2], terms.log_w.shape[:-1]), dtype=np.int64))
    rows = max(64, GMR_CHUNK_ELEMENTS // max(1, size * terms.log_w.shape[-1]))
    if n <= rows:
        return _gmr_rows(terms, x_in, return_cov)
    parts = [_gmr_rows(terms, x_in[..., i : i + rows, :], return_cov) for i in range(0, n, rows)]
    mean = np.concatenate([p[0] for p in parts], axis=-2)
    cov = np.concatenate([p[1] for p in parts], axis=-3) if return_cov else None
    return mean, cov


def _posterior(terms: ConditionalTerms, x_in: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Posterior component weights ``h`` (..., n, K) and conditional means ``mu^O + R (x - mu^I)``
    (..., n, K, Do) of every component at the query inputs ``x_in`` (..., n, Di)."""
    lp = log_gaussian(x_in, terms.mean_in, terms.chol_in) + terms.log_w[..., None, :]
    h = np.exp(lp - logsumexp(lp, axis=-1, keepdims=True))  # (..., n, K)
    diff = x_in[..., :, None, :] - terms.mean_in[..., None, :, :]  # (..., n, K, Di)
    mk = terms.mean_out[..., None, :, :] + np.einsum(
        "...koi,...nki->...nko", terms.regression, diff
    )
    return h, mk


def _gmr_rows(
    terms: ConditionalTerms, x_in: FloatArray, return_cov: bool
) -> tuple[FloatArray, FloatArray | None]:
    """:func:`gmr` on one chunk of query rows."""
    h, mk = _posterior(terms, x_in)
    mean = np.einsum("...nk,...nko->...no", h, mk)
    if not return_cov:
        return mean, None
    dev = mk - mean[..., :, None, :]
    cov = np.einsum("...nk,...koe->...noe", h, terms.cond_cov) + np.einsum(
        "...nk,...nko,...nke->...noe", h, dev, dev
    )
    return mean, cov


def _compiled_terms(t: ConditionalTerms) -> tuple[FloatArray, ...]:
    """The arguments ``(c, mean_in, L, mean_out, reg, cond_cov)`` of the compiled GMR kernels
    (:func:`tpdmp.core._daem_numba.gmr_rows`) for one GMM's conditional terms, C-contiguous."""
    Di = t.mean_in.shape[-1]
    c = t.log_w - 0.5 * (chol_logdet(t.chol_in) + Di * LOG_2PI)
    return tuple(np.ascontiguousarray(a, dtype=np.float64)
                 for a in (c, t.mean_in, t.chol_in, t.mean_out, t.regression, t.cond_cov))


def _gmr_compiled(
    kern: Any, t: ConditionalTerms, X: FloatArray, return_cov: bool
) -> tuple[FloatArray, FloatArray | None]:
    """:func:`gmr` of one GMM (no batch dims) by the compiled row kernel, equal to rounding.

    Memory: the outputs and O(K Do) scratch per thread, for any number of rows. Rows are split
    into contiguous blocks run on threads (:func:`tpdmp.core._backend.run_blocks`) when the work
    ``n K`` is large; each row is computed alone, so the result does not depend on the split.
    """
    n = X.shape[0]
    K, Do = t.mean_out.shape
    a = _compiled_terms(t)
    Xc = np.ascontiguousarray(X, dtype=np.float64)
    mean = np.empty((n, Do))
    cov = np.empty((n if return_cov else 0, Do, Do))
    run_blocks(lambda b: kern.gmr_rows(Xc[b], *a, mean[b], cov[b] if return_cov else cov),
               batch_blocks(n, n * K))
    return mean, cov if return_cov else None


def condition(
    weights: FloatArray, means: FloatArray, covs: FloatArray,
    in_idx: Sequence[int], x_in: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Condition a GMM on fixed input values: the GMM ``p(x_rest | x_in)`` (paper Sect. 4.3).

    Parameters
    ----------
    weights : ndarray, shape (..., K)
    means : ndarray, shape (..., K, D)
    covs : ndarray, shape (..., K, D, D)
    in_idx : sequence of int
        Conditioned dimensions.
    x_in : ndarray, shape (..., len(in_idx))

    Returns
    -------
    weights (..., K), means (..., K, D - Di), covariances (..., K, D - Di, D - Di)
        Over the remaining dimensions, in their original order.
    """
    D = means.shape[-1]
    out_idx = [i for i in range(D) if i not in set(in_idx)]
    t = conditional_terms(weights, means, covs, in_idx, out_idx)
    h, mk = _posterior(t, np.asarray(x_in, dtype=float)[..., None, :])  # one query row
    return h[..., 0, :], mk[..., 0, :, :], t.cond_cov


class GMM:
    """A Gaussian mixture model (a thin object over the array functions of this module).

    Parameters
    ----------
    weights : array_like, shape (n_components,)
    means : array_like, shape (n_components, n_features)
    covariances : array_like, shape (n_components, n_features, n_features)
    """

    #: mean log-likelihood per EM iteration (set by :meth:`fit`)
    log_likelihood_: FloatArray

    def __init__(self, weights: Any, means: Any, covariances: Any) -> None:
        w = as_finite_array(weights, "weights", ndim=1)
        m = as_finite_array(means, "means", ndim=2)
        c = as_finite_array(covariances, "covariances", ndim=3)
        if m.shape[0] != w.shape[0] or c.shape != (m.shape[0], m.shape[1], m.shape[1]):
            raise ValueError(
                f"inconsistent shapes: weights {w.shape}, means {m.shape}, covariances {c.shape}"
            )
        if np.any(w < 0) or not np.isclose(w.sum(), 1.0):
            raise ValueError("weights must be non-negative and sum to 1")
        self.weights = w
        self.means = m
        self.covariances = c
        self._chol = cholesky(c)

    @property
    def n_components(self) -> int:
        return int(self.weights.shape[0])

    @property
    def n_features(self) -> int:
        return int(self.means.shape[1])

    @classmethod
    def fit(
        cls, X: Any, n_components: int, eps: float = 1e-6, init: str = "time",
        tol: float = 1e-6, max_iter: int = 500, random_state: int = 0,
    ) -> GMM:
        """Fit by EM (see :func:`fit_em`).

        Parameters
        ----------
        X : array_like, shape (n_samples, n_features)
            Samples (in time order for ``init='time'``).
        n_components : int
        eps : float
            Eigenvalue floor of the covariances, ``>= 0``.
        init : {'time', 'kmeans'}
            Initialization (:func:`init_time_segments` or :func:`init_kmeans`).
        tol : float
            Stop when the mean log-likelihood gain is below this.
        max_iter : int
        random_state : int
            Seed of the k-means initialization.

        Returns
        -------
        gmm : GMM
            The fitted mixture; ``log_likelihood_`` holds the mean log-likelihood per iteration.
        """
        Xa = as_finite_array(X, "X", ndim=2)
        check_int(n_components, "n_components")
        check_positive(eps, "eps", strict=False)
        r = fit_em(Xa, n_components, eps, init, tol, max_iter=max_iter, random_state=random_state)
        g = cls(r.weights, r.means, r.covariances)
        g.log_likelihood_ = np.array(r.log_likelihood)
        return g

    def log_prob(self, X: Any) -> FloatArray:
        """Log-density of the mixture at each row of ``X``.

        Parameters
        ----------
        X : array_like, shape (n, n_features)

        Returns
        -------
        log_p : ndarray, shape (n,)
        """
        Xa = as_finite_array(X, "X", ndim=2)
        if Xa.shape[1] != self.n_features:
            raise ValueError(f"X must have {self.n_features} columns, got {Xa.shape[1]}")
        lp = log_gaussian(Xa, self.means, self._chol) + np.log(self.weights)
        return logsumexp(lp, axis=-1)

    def _check_idx(self, idx: Sequence[int], name: str, leave_output: bool = False) -> list[int]:
        out = [int(i) for i in np.atleast_1d(idx)]
        if len(set(out)) != len(out) or any(i < 0 or i >= self.n_features for i in out):
            raise ValueError(f"{name} must be distinct feature indices in [0, {self.n_features})")
        if leave_output and len(out) == self.n_features:
            raise ValueError(f"{name} must leave at least one of the {self.n_features} features "
                             "as output, got all of them")
        return out

    def condition(self, in_idx: Sequence[int], x_in: Any) -> GMM:
        """The conditional GMM over the other features given ``x[in_idx] = x_in``.

        Parameters
        ----------
        in_idx : sequence of int
            Distinct conditioned features; at least one feature must remain.
        x_in : array_like, shape (len(in_idx),)
            Their values (finite, at most :data:`tpdmp.core.validation.MAX_ABS_VALUE`).

        Returns
        -------
        GMM
            Over the remaining ``n_features - len(in_idx)`` features, in their order. Its
            weights and means come from the compiled kernel when numba is installed (equal to
            :func:`condition` to rounding, as :meth:`predict`).
        """
        idx = self._check_idx(in_idx, "in_idx", leave_output=True)
        xv = check_max_abs(as_finite_array(x_in, "x_in", ndim=1), "x_in")
        if xv.shape != (len(idx),):
            raise ValueError(f"x_in must have shape ({len(idx)},), got {xv.shape}")
        kern = compiled_kernels()
        if kern is None:
            return GMM(*condition(self.weights, self.means, self.covariances, idx, xv))
        out = [i for i in range(self.n_features) if i not in set(idx)]
        t = conditional_terms(self.weights, self.means, self.covariances, idx, out)
        a = _compiled_terms(t)
        h, mk = np.empty(self.n_components), np.empty((self.n_components, len(out)))
        kern.gmr_components(np.ascontiguousarray(xv), *a[:5], h, mk)
        return GMM(h, mk, t.cond_cov)

    def marginal(self, idx: Sequence[int]) -> GMM:
        """The marginal GMM over features ``idx``.

        Parameters
        ----------
        idx : sequence of int
            Distinct features to keep, in the order given.

        Returns
        -------
        GMM
            Over ``len(idx)`` features.
        """
        ii = np.asarray(self._check_idx(idx, "idx"))
        return GMM(self.weights, self.means[:, ii], self.covariances[:, ii[:, None], ii])

    def predict(
        self, in_idx: Sequence[int], X_in: Any, return_cov: bool = False
    ) -> FloatArray | tuple[FloatArray, FloatArray]:
        """GMR: conditional mean (and covariance) of the other features.

        Parameters
        ----------
        in_idx : sequence of int
            Distinct input features; at least one feature must remain as output.
        X_in : array_like, shape (n, len(in_idx))
            Finite, at most :data:`tpdmp.core.validation.MAX_ABS_VALUE` in magnitude (larger
            inputs would overflow the squared distances to NaN).
        return_cov : bool

        Returns
        -------
        mean : ndarray, shape (n, n_out)
        cov : ndarray, shape (n, n_out, n_out), if ``return_cov``

        Notes
        -----
        With numba installed (the ``fast`` extra; :func:`tpdmp.set_backend`) the rows run
        through the compiled kernel :func:`tpdmp.core._daem_numba.gmr_rows` (blocks of rows, memory
        O(K n_out) beyond the outputs, threads for large ``n K``); without it through
        :func:`gmr` (NumPy, chunks of rows). The two agree to rounding (tests/test_fastpaths.py);
        each is deterministic, and a row's result does not depend on the other rows.
        """
        idx = self._check_idx(in_idx, "in_idx", leave_output=True)
        Xa = check_max_abs(as_finite_array(X_in, "X_in", ndim=(1, 2)), "X_in")
        if Xa.ndim == 1:
            Xa = Xa[:, None]
        if Xa.shape[1] != len(idx):
            raise ValueError(f"X_in must have {len(idx)} columns, got {Xa.shape[1]}")
        out = [i for i in range(self.n_features) if i not in set(idx)]
        t = conditional_terms(self.weights, self.means, self.covariances, idx, out)
        kern = compiled_kernels()
        if kern is None:
            mean, cov = gmr(t, Xa, return_cov)
        else:
            mean, cov = _gmr_compiled(kern, t, Xa, return_cov)
        return (mean, cov) if return_cov else mean  # type: ignore[return-value]

    def sample(self, n_samples: int, random_state: int = 0) -> FloatArray:
        """Draw samples (deterministic for a given seed).

        Parameters
        ----------
        n_samples : int
        random_state : int

        Returns
        -------
        X : ndarray, shape (n_samples, n_features)
        """
        n_samples = check_int(n_samples, "n_samples")
        rng = np.random.default_rng(check_int(random_state, "random_state", minimum=0))
        comp = rng.choice(self.n_components, size=n_samples, p=self.weights)
        z = rng.standard_normal((n_samples, self.n_features))
        return self.means[comp] + np.einsum("nij,nj->ni", self._chol[comp], z)
