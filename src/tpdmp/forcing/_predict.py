r"""Prediction kernels of :class:`tpdmp.TPDMP`: the GMR of the fitted mixture, as pure functions.

The estimator precomputes the factors here once per fit (:func:`direct_factors`,
:func:`fixed_task_factors`, by Cholesky factors and triangular solves, no inverted covariance)
and its prediction methods only call the evaluators:

* :func:`gmr_linear` / :func:`gmr_points`: the direct GMR ``E[F | s, T]`` of paper Sect. 3.1
  for per-sample task parameters (the second for a few points, the ``step`` hot path; also the
  goal ``E[g | T]``, with the first task dim in the role of ``s``); ``return_var`` adds the
  variance;
* :func:`gmr_fixed` (:func:`conditional_log`, then a 1-D GMR): the GMR through the
  conditional GMM ``p(s, F | T)`` for fixed task parameters (paper Sect. 4.3).

Every kernel equals the generic :func:`tpdmp.core.gmm.gmr` / :func:`tpdmp.core.gmm.condition` to rounding
(tests/test_fastpaths.py). Shapes: ``B`` DOFs (batch), ``K`` components (``M K`` in the model),
``Di = 1 + D_T`` GMR inputs ``(s, T)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal, overload

import numpy as np

from ..core._numerics import LOG_2PI, LOG_TINY, QUAD_MIN_SUM, TINY, chol_logdet, logsumexp
from ..core.gmm import GMR_CHUNK_ELEMENTS, ConditionalTerms, inverse_lower
from ..core.validation import FloatArray

#: A component is skipped on a chunk of query points only if its log-weight there is provably at
#: least ``SKIP_MARGIN + log(K) + log1p(R_k / A)`` below the best one (see :func:`_gmr_1d_mean`).
SKIP_MARGIN = 41.5  # e^-41.5 < 1e-18


@dataclass(frozen=True)
class DirectFactors:
    """Precomputed direct GMR ``(s, T) -> F`` of every DOF (from :func:`direct_factors`).

    ``G`` (B, Di + 1, (Di + 3) K) maps the centered, augmented input ``(x - x_ref, 1)`` to, per
    component, the whitened residuals ``z / sqrt(2)``, ``sqrt(c_max - c_k)``, the regression mean
    and 1 (:func:`gmr_linear`). ``Q`` (n_feat, 3 B K) maps the quadratic features
    ``phi(x') = (1, x'_i, x'_i x'_j (i <= j))`` to ``log h_k - c_max`` and (regression mean, 1)
    per component (:func:`gmr_quadratic_list`); ``pairs`` lists the ``(i, j)`` of the quadratic
    features (``pair_index`` as an array), ``x_ref_list`` is ``x_ref`` as Python floats,
    ``floor`` the ``LOG_TINY`` operand, ``cond_var`` the conditional variance of ``F`` in each
    component (:func:`gmr_linear` with ``return_var``).
    """

    x_ref: FloatArray  # (Di,)
    G: FloatArray  # (B, Di + 1, (Di + 3) K)
    Q: FloatArray  # (n_feat, 3 B K)
    x_ref_list: list[float]
    pairs: list[tuple[int, int]]
    pair_index: np.ndarray  # (n_pairs, 2) int64: ``pairs`` as an array (compiled kernels)
    floor: FloatArray  # (K,)
    n_dofs: int
    cond_var: FloatArray  # (B, K) variance of F given the inputs in each component


@dataclass(frozen=True)
class FixedTaskFactors:
    """Precomputed conditional GMM ``p(s, [g], F | T)`` and its 1-D GMR of ``F`` on ``s``.

    ``cond`` holds the T-independent terms (inputs: the task dims), ``linv`` the inverses of
    their Cholesky factors (B, K, D_T, D_T), ``const`` (B, K) the log-density constants; ``sig``,
    ``slope``, ``var`` (B, K) the standard deviation of ``s``, the regression slope of ``F`` on
    ``s`` and the conditional variance inside each conditional component (independent of T);
    ``const_1d`` (B, K) is ``-log sig - log(2 pi) / 2``.
    """

    cond: ConditionalTerms
    linv: FloatArray
    const: FloatArray
    sig: FloatArray
    slope: FloatArray
    var: FloatArray
    const_1d: FloatArray


def direct_factors(terms: ConditionalTerms) -> DirectFactors:
    r"""Factors of the direct GMR from its conditional terms (inputs ``(s, T)``, output ``F``).

    With ``L`` the Cholesky factor of a component's input covariance, ``z = L^-1 (x - mu_in)``,
    ``c_k = log w_k - log det(L L^T) / 2 - Di log(2 pi) / 2`` and ``x' = x - x_ref``
    (``x_ref`` the mean of the input means, which keeps the expansion well conditioned)::

        log h_k - c_max = -(c_max - c_k) - |z|^2 / 2            (linear form: G)
                        = c_k - c_max - mu'^T P mu' / 2 + (P mu')^T x' - x'^T P x' / 2
        m_k(x')         = mu_F - R mu' + R x'                    (R = Sigma^{FI} (Sigma^{II})^-1)

    with ``P = L^-T L^-1``, ``mu' = mu_in - x_ref`` (quadratic form: Q).

    Parameters
    ----------
    terms : ConditionalTerms
        Batch dim ``B``, ``K`` components, ``Di`` inputs, one output.

    Returns
    -------
    DirectFactors
    """
    B, K, Di = terms.mean_in.shape
    linv = inverse_lower(terms.chol_in) * np.sqrt(0.5)  # (B, K, Di, Di)
    x_ref = terms.mean_in.mean(axis=(0, 1))  # (Di,)
    mu_c = terms.mean_in - x_ref  # (B, K, Di)
    c = terms.log_w - 0.5 * (chol_logdet(terms.chol_in) + Di * LOG_2PI)  # (B, K)
    reg = terms.regression[..., 0, :]  # (B, K, Di)
    G = np.zeros((B, Di + 1, Di + 3, K))  # (B, input j | constant, block, component)
    G[:, :Di, :Di] = np.moveaxis(linv, (1, 2, 3), (3, 2, 1))
    G[:, Di, :Di] = -np.swapaxes(np.sum(linv * mu_c[..., None, :], axis=-1), 1, 2)
    G[:, Di, Di] = np.sqrt(c.max(axis=-1, keepdims=True) - c)
    G[:, :Di, Di + 1] = np.swapaxes(reg, 1, 2)
    G[:, Di, Di + 1] = terms.mean_out[..., 0] - np.sum(reg * mu_c, axis=-1)
    G[:, Di, Di + 2] = 1.0
    P = np.swapaxes(linv, -1, -2) @ linv * 2.0  # (B, K, Di, Di); linv carried sqrt(1/2)
    Pm = np.einsum("bkij,bkj->bki", P, mu_c)
    iu = np.triu_indices(Di)
    quad = -0.5 * P[..., iu[0], iu[1]] * np.where(iu[0] == iu[1], 1.0, 2.0)
    n_feat = 1 + Di + iu[0].size
    Q = np.zeros((n_feat, B * K + B * K * 2))  # (feature, logits (B, K) | (B, K, 2))
    QL = Q[:, : B * K].reshape(n_feat, B, K)
    QM = Q[:, B * K :].reshape(n_feat, B, K, 2)  # (mean, one) of each component
    QL[0] = (c - c.max(axis=-1, keepdims=True)) - 0.5 * np.sum(Pm * mu_c, axis=-1)
    QL[1 : 1 + Di] = np.moveaxis(Pm, -1, 0)
    QL[1 + Di :] = np.moveaxis(quad, -1, 0)
    QM[0, ..., 0] = terms.mean_out[..., 0] - np.sum(reg * mu_c, axis=-1)
    QM[1 : 1 + Di, ..., 0] = np.moveaxis(reg, -1, 0)
    QM[0, ..., 1] = 1.0  # the weight sum comes out of the same product as the weighted mean
    return DirectFactors(
        x_ref=x_ref, G=G.reshape(B, Di + 1, (Di + 3) * K), Q=Q, x_ref_list=x_ref.tolist(),
        pairs=list(zip(iu[0].tolist(), iu[1].tolist(), strict=True)),
        pair_index=np.stack(iu, axis=1).astype(np.int64),
        floor=np.full(K, LOG_TINY),  # an array operand: faster than a scalar
        n_dofs=B, cond_var=terms.cond_cov[..., 0, 0])


@overload
def gmr_linear(f: DirectFactors, s: FloatArray, T: FloatArray,
               return_var: Literal[False] = False) -> FloatArray: ...
@overload
def gmr_linear(f: DirectFactors, s: FloatArray, T: FloatArray,
               return_var: Literal[True]) -> tuple[FloatArray, FloatArray]: ...
def gmr_linear(
    f: DirectFactors, s: FloatArray, T: FloatArray, return_var: bool = False
) -> FloatArray | tuple[FloatArray, FloatArray]:
    """Direct GMR ``E[F | s, T]`` for per-sample task parameters: one matmul with ``f.G``;
    with ``return_var`` also the GMR variance ``Var[F | s, T]`` (paper Sect. 2.2),
    ``sum_k h_k (sigma_k^2 + (m_k - E[F])^2) / sum_k h_k``.

    The one direct GMR of arrays (``generate`` and the variance band with changing task
    parameters, the exact-shift fallback of ``step`` and of the goal). The mean has the same
    bits with and without ``return_var`` (the variance is computed after it, from the same
    weights): with changing task parameters ``predict_forcing(..., return_cov=True)[0] ==
    predict_forcing(...)`` bit for bit (tests/test_fastpaths.py).

    Agrees with the textbook ``L^-1 (x - mu)`` form to rounding of order
    ``|z| u ||L^-1|| (||x - x_ref|| + ||mu - x_ref||)`` in the log-weights (exact per-query
    shift, clipped at ``LOG_TINY`` before ``exp``). Many queries are processed in chunks of rows
    (bounded temporaries, as :func:`tpdmp.core.gmm.gmr`).

    Parameters
    ----------
    f : DirectFactors
    s : ndarray, shape (n,)
    T : ndarray, shape (n, D_T)
    return_var : bool

    Returns
    -------
    F : ndarray, shape (n, B)
        Without ``return_var``; with it the pair ``(F, var)``, both of shape (n, B).
    """
    F, var = _gmr_linear_chunks(f, s, T, return_var)
    if not return_var:
        return F
    assert var is not None
    return F, var


def _gmr_linear_chunks(
    f: DirectFactors, s: FloatArray, T: FloatArray, return_var: bool
) -> tuple[FloatArray, FloatArray | None]:
    """:func:`gmr_linear` over chunks of rows."""
    n = s.shape[0]
    rows = max(256, GMR_CHUNK_ELEMENTS // f.G[..., 0, :].size)
    if n <= rows:
        return _gmr_linear_rows(f, s, T, return_var)
    parts = [_gmr_linear_rows(f, s[i : i + rows], T[i : i + rows], return_var)
             for i in range(0, n, rows)]
    var = np.concatenate([p[1] for p in parts if p[1] is not None]) if return_var else None
    return np.concatenate([p[0] for p in parts]), var


def _gmr_linear_rows(
    f: DirectFactors, s: FloatArray, T: FloatArray, return_var: bool
) -> tuple[FloatArray, FloatArray | None]:
    """:func:`_gmr_linear_chunks` on one chunk of rows."""
    Di = T.shape[1] + 1
    n = s.shape[0]
    xa = np.empty((n, Di + 1))
    xa[:, 0] = s
    xa[:, 1:Di] = T
    xa[:, :Di] -= f.x_ref
    xa[:, Di] = 1.0
    Y = xa @ f.G  # (B, n, (Di + 3) K)
    B = Y.shape[0]
    Y4 = Y.reshape(B, n, Di + 3, -1)
    W = Y4[:, :, : Di + 1]
    q = np.einsum("bnrk,bnrk->bnk", W, W)  # c_max - log h
    np.subtract(np.minimum.reduce(q, axis=-1, keepdims=True), q, out=q)
    h = np.exp(np.maximum(q, LOG_TINY, out=q), out=q)
    r = np.einsum("bnk,bnrk->bnr", h, Y4[:, :, Di + 1 :])  # (weighted mean, weight sum)
    F = r[..., 0] / r[..., 1]
    if not return_var:
        return F.T, None
    dev = Y4[:, :, Di + 1] - F[..., None]  # (B, n, K): m_k - E[F]
    var = np.einsum("bnk,bnk->bn", h, f.cond_var[:, None, :] + dev * dev) / r[..., 1]
    return F.T, var.T


def gmr_points(f: DirectFactors, s: Any, T: Any) -> list[list[float]]:
    """Direct GMR ``E[F | s, T]`` at a few points given as Python numbers (n lists of B floats):
    :func:`gmr_quadratic_list`, or where it declines (far from every component) :func:`gmr_linear`
    with the exact per-query shift (the ``step`` hot path: forcing term and goal)."""
    F = gmr_quadratic_list(f, s, T)
    if F is None:
        return gmr_linear(f, np.asarray(s, dtype=float), np.asarray(T, dtype=float)).tolist()
    return F


def gmr_quadratic_list(f: DirectFactors, s: Any, T: Any) -> list[list[float]] | None:
    """Direct GMR ``E[F | s, T]`` as one matmul of quadratic features (a few query points).

    ``log h_k - c_max`` and the regression means of every component come out of one product
    ``phi(x') Q``. The weights are ``exp`` of the log-weights shifted by the constant
    ``c_max >= max_k log h_k`` (no per-query maximum is needed for overflow safety). If for some
    query the weight sum is below :data:`QUAD_MIN_SUM` (far from every component), the largest
    weight may be within reach of the ``LOG_TINY`` clip and the function returns ``None``: the
    caller recomputes with the exact per-query shift (:func:`gmr_linear`). Otherwise each clipped
    weight is ``< e^-700`` and their sum below ``e^-39`` of the largest one, beneath rounding.
    The polynomial form equals the linear one to rounding of order
    ``u ||P|| (||x'|| + ||mu'||)^2`` in the log-weights.

    Parameters
    ----------
    f : DirectFactors
    s : sequence of float, length n
    T : sequence of sequences of float, shape (n, D_T)
        Plain Python numbers (the features are built in Python: this is for a few points).

    Returns
    -------
    F : list of n lists of B floats, or None (see above)
    """
    xr = f.x_ref_list
    rows = []
    if len(xr) == 2:  # one task dim, unrolled: (1, s, T, s^2, s T, T^2)
        for si, Ti in zip(s, T, strict=True):
            a, b = si - xr[0], Ti[0] - xr[1]
            rows.append([1.0, a, b, a * a, a * b, b * b])
    else:
        for si, Ti in zip(s, T, strict=True):
            x = [si - xr[0]] + [t - r for t, r in zip(Ti, xr[1:], strict=True)]
            rows.append([1.0, *x, *[x[i] * x[j] for i, j in f.pairs]])
    n, B = len(rows), f.n_dofs
    cut = B * f.floor.shape[0]
    Y = np.array(rows) @ f.Q
    lg = Y[:, :cut].reshape(n, B, -1)  # log h_k - c_max <= 0
    h = np.exp(np.maximum(lg, f.floor), out=lg)
    r = h[:, :, None, :] @ Y[:, cut:].reshape(n, B, -1, 2)  # (n, B, 1, (sum h m, sum h))
    rl = r.ravel().tolist()  # a handful of numbers: Python beats two NumPy calls here
    num, den = rl[0::2], rl[1::2]
    if min(den) < QUAD_MIN_SUM:
        return None
    F = [a / b for a, b in zip(num, den, strict=True)]
    return [F[i : i + B] for i in range(0, n * B, B)]


@dataclass(frozen=True)
class PhaseGrid:
    """A phase grid and per-sample weights for :func:`gmr_quadratic_sum` (from
    :func:`phase_grid`): ``powers`` (3, n) are ``(1, a, a^2)`` with ``a = s - x_ref[0]``,
    ``stacked`` (2 n, R) the weights over ``a`` times the weights."""

    powers: FloatArray
    stacked: FloatArray


def phase_grid(f: DirectFactors, s: FloatArray, weights: FloatArray) -> PhaseGrid:
    """:class:`PhaseGrid` of the phases ``s`` (n,) and weights (n, R) (once per grid)."""
    a = np.asarray(s, dtype=float) - f.x_ref_list[0]
    weights = np.asarray(weights, dtype=float)
    return PhaseGrid(np.stack([np.ones_like(a), a, a * a]),
                     np.concatenate([weights, a[:, None] * weights]))


def gmr_quadratic_sum(f: DirectFactors, grid: PhaseGrid, z: list[float]) -> FloatArray | None:
    """Weighted sum ``sum_i weights_i E[F | s_i, z]`` of the direct GMR over a phase grid at one
    task value, shape (B, R) (the quadratic form of :func:`gmr_quadratic_list`, collected in
    powers of the phase; no array of the GMR on the grid).

    For fixed ``z`` the features ``phi(x')`` are ``(1, a, a^2)`` (``a = s - x_ref[0]``) times a
    3 x n_feat matrix of the task part, so the log-weights ``phi(x') Q = (1, a, a^2) (M(z) Q)``
    (shifted by ``c_max`` as there) come from one (B K, 3) x (3, n) product; the regression
    means are linear in ``a``, so one product per DOF gives each sample's weighted mean in two
    parts and its weight sum, and one more the sum over the grid. Returns None, as
    :func:`gmr_quadratic_list`, if some weight sum is below :data:`QUAD_MIN_SUM` (the caller
    recomputes with the exact per-query shift); above it the weights that the clip at
    ``LOG_TINY`` of :func:`gmr_quadratic_list` would change (each below ``e^-700``) sum to less
    than ``K e^-50`` of their sample's weight sum, so there is no clip here.

    Parameters
    ----------
    f : DirectFactors
    grid : PhaseGrid
        :func:`phase_grid` of the phases and weights.
    z : list of float, length D_T
        Standardized task value.

    Returns
    -------
    S : ndarray, shape (B, R), or None
    """
    b = [t - r for t, r in zip(z, f.x_ref_list[1:], strict=True)]
    D = len(b)
    M = np.zeros((3, f.Q.shape[0]))  # feature -> coefficient of (1, a, a^2)
    M[0, 0] = 1.0
    M[1, 1] = 1.0
    M[0, 2 : 2 + D] = b
    for col, (i, j) in enumerate(f.pairs, start=2 + D):
        if i == 0:
            M[2 if j == 0 else 1, col] = 1.0 if j == 0 else b[j - 1]
        else:
            M[0, col] = b[i - 1] * b[j - 1]
    Qz = (M @ f.Q).T  # (3 B K, 3)
    B, K = f.n_dofs, f.floor.shape[0]
    cut = B * K
    h = Qz[:cut] @ grid.powers  # (B K, n): log h_k - c_max <= 0
    np.exp(h, out=h)
    # per DOF, (mean at a = 0, slope in a, one) of each component: (B, 3, n)
    W = np.ones((B, 3, K))
    W[:, :2] = np.swapaxes(Qz[cut:, :2].reshape(B, K, 2, 2)[:, :, 0], 1, 2)
    r = W @ h.reshape(B, K, -1)
    den = r[:, 2:]
    if not float(den.min()) >= QUAD_MIN_SUM:  # (also NaN: overflow of extreme task values)
        return None
    parts = np.divide(r[:, :2], den)  # the two parts of E[F | s_i, z]
    return parts.reshape(B, -1) @ grid.stacked


def fixed_task_factors(cond: ConditionalTerms) -> FixedTaskFactors:
    """Factors of the conditional GMM ``p(s, [g], F | T)`` (inputs: the task dims; outputs
    ``(s, [g], F)``, ``s`` first and ``F`` last) and of its 1-D GMR of ``F`` on ``s``.

    Parameters
    ----------
    cond : ConditionalTerms
        Batch dim ``B``, ``K`` components, ``D_T`` inputs.

    Returns
    -------
    FixedTaskFactors
    """
    D_T = cond.mean_in.shape[-1]
    cS = cond.cond_cov
    sig = np.sqrt(cS[..., 0, 0])  # the 1x1 Cholesky factor of Sigma^{ss|T}
    slope = cS[..., -1, 0] / cS[..., 0, 0]
    return FixedTaskFactors(
        cond=cond, linv=inverse_lower(cond.chol_in),
        const=cond.log_w - 0.5 * (chol_logdet(cond.chol_in) + D_T * LOG_2PI),
        sig=sig, slope=slope, var=cS[..., -1, -1] - slope * cS[..., 0, -1],
        const_1d=-np.log(sig) - 0.5 * LOG_2PI)


def conditional_log(f: FixedTaskFactors, T: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Log-weights and means of ``p(s, [g], F | T)`` (paper Sect. 4.3).

    Equals :func:`tpdmp.core.gmm.condition` on the joint mixture to rounding. Both start from the
    same factorization, :func:`tpdmp.core.gmm.conditional_terms` (Cholesky factor of
    ``Sigma^{TT}``, regression, Schur complement: computed once per fit here); they differ in
    the whitening, here by the precomputed inverse factor (:class:`FixedTaskFactors`, one
    product per query, whose bits every fixed-T ``generate`` has), there by a triangular solve
    per query (the bits of ``GMM.condition`` on the NumPy backend).

    Parameters
    ----------
    f : FixedTaskFactors
    T : ndarray, shape (D_T,)

    Returns
    -------
    log_w : ndarray, shape (B, K)
    means : ndarray, shape (B, K, D - D_T)
    """
    c = f.cond
    diff = T - c.mean_in  # (B, K, D_T)
    z = np.sum(f.linv * diff[..., None, :], axis=-1)
    lp = f.const - 0.5 * np.sum(z * z, axis=-1)
    log_w = lp - logsumexp(lp, axis=-1, keepdims=True)
    mu = c.mean_out + np.sum(c.regression * diff[..., None, :], axis=-1)
    return log_w, mu


def gmr_fixed(
    f: FixedTaskFactors, s: FloatArray, T: FloatArray, return_cov: bool
) -> tuple[FloatArray, FloatArray | None]:
    """GMR ``E[F | s, T]`` (and ``Var``) for fixed ``T`` through the conditional GMM (Sect. 4.3).

    The one GMR of fixed task parameters (``generate`` at one ``T``, the demo correction of
    ``fit``, the variance band at one ``T``). The goal dim (if any) is marginalized and ``F``
    regressed on ``s``: one 1-D GMR per DOF, by one of two kernels:

    * the mean alone (``return_cov=False``): :func:`_gmr_1d_mean`, which skips the components
      whose weight is provably negligible for the mean (its bound covers ``|m_k|`` only);
    * with the variance: :func:`_gmr_1d_var` over every component (a skipped component's
      ``h_k (sigma_k^2 + (m_k - E[F])^2)`` is not covered by that bound).

    They agree to rounding only, not bit for bit: on the five families of
    ``benchmarks/output_hashes.py`` (TPDMP and PAPER_MODEL, 401 phases at a demo's own and at
    the mean T) 0-88 % of the means differ, by at most 2.5e-15 relative. The variance path's
    mean is the public ``predict_forcing(..., return_cov=True)[0]`` and the mean path's that of
    ``predict_forcing`` / ``generate``: merging the kernels changes one of them, so both stay.

    Parameters
    ----------
    f : FixedTaskFactors
    s : ndarray, shape (n,)
    T : ndarray, shape (D_T,)
    return_cov : bool

    Returns
    -------
    mean : ndarray, shape (n, B)
    var : ndarray, shape (n, B), or None unless ``return_cov``
    """
    log_w, cmu = conditional_log(f, T)  # dims (s, [g], F)
    c = log_w + f.const_1d
    mu_s, mu_F = cmu[..., 0], cmu[..., -1]
    if not return_cov:
        return _gmr_1d_mean(s, c, mu_s, f.sig, mu_F, f.slope).T, None
    mean, var = _gmr_1d_var(s, c, mu_s, f.sig, mu_F, f.slope, f.var)
    return mean.T, var.T


def _gmr_1d_var(
    s: FloatArray, c: FloatArray, mu_s: FloatArray, sig: FloatArray, mu_F: FloatArray,
    slope: FloatArray, var: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """1-D GMR ``E[F | s]`` and ``Var[F | s]`` over every component (the variance kernel of
    :func:`gmr_fixed`; its mean is the public one of ``predict_forcing(..., return_cov=True)``).

    Parameters
    ----------
    s : ndarray, shape (n,)
    c : ndarray, shape (B, K)
        ``log w_k - log sigma_k - log(2 pi) / 2``.
    mu_s, sig, mu_F, slope, var : ndarray, shape (B, K)
        Input mean and standard deviation, output mean, regression slope and conditional
        variance of each component.

    Returns
    -------
    mean, var : ndarray, shape (B, n)
    """
    d = s[None, :, None] - mu_s[:, None, :]  # (B, n, K)
    z = d / sig[:, None, :]
    lp = c[:, None, :] - 0.5 * (z * z)
    lp -= lp.max(axis=-1, keepdims=True)
    h = np.exp(np.maximum(lp, LOG_TINY, out=lp))
    h /= h.sum(axis=-1, keepdims=True)
    mk = mu_F[:, None, :] + slope[:, None, :] * d
    mean = np.sum(h * mk, axis=-1)
    dev = mk - mean[..., None]
    return mean, np.sum(h * (var[:, None, :] + dev * dev), axis=-1)


def _gmr_1d_mean(
    s: FloatArray, c: FloatArray, mu_s: FloatArray, sig: FloatArray, mu_F: FloatArray,
    slope: FloatArray, chunk: int = 100,
) -> FloatArray:
    """1-D GMR mean ``E[F | s]`` (arguments as :func:`_gmr_1d_var`), skipping negligible
    components (the mean kernel of :func:`gmr_fixed`).

    The sorted query points are split into chunks ``[a, b]``. On a chunk, component ``k`` has
    log-weight ``l_k(s) = c_k - z_k(s)^2 / 2 <= U_k`` (``z`` at the point of ``[a, b]`` nearest
    ``mu_k``), and the largest log-weight is at least ``L = max_j min(l_j(a), l_j(b))`` (each
    ``l_j`` is concave). Component ``k`` is skipped there only if
    ``U_k < L - 41.5 - log(K) - log1p(R_k / A)``, where ``R_k`` bounds ``|mu^F_k + slope_k (s -
    mu_k)|`` on the chunk and ``A = max_k |mu^F_k|``. The skipped components then change the
    weighted mean by less than ``1e-18 (A + |F|)``, far below the rounding error of the sum;
    the result equals the full GMR to rounding. Log-weights are shifted per chunk by the upper
    bound ``max_k U_k`` (the exact per-point maximum only if that bound is loose by > 600) and
    clipped at -700 before ``exp`` (weights < 1e-304 of the best change nothing).

    Returns
    -------
    mean : ndarray, shape (B, n)
    """
    B, K = c.shape
    n = s.shape[0]
    order = np.argsort(s, kind="stable")
    n_chunks = -(-n // chunk)
    ss = np.empty(n_chunks * chunk)
    ss[:n] = s[order]
    ss[n:] = ss[n - 1]  # pad the last chunk with its last point (results are dropped)
    sc = ss.reshape(n_chunks, chunk)
    lo, hi = sc[:, :1], sc[:, -1:]  # (C, 1) chunk ends
    mu, sg, cc = mu_s[:, None, :], sig[:, None, :], c[:, None, :]  # (B, 1, K)
    z_lo = (lo - mu) / sg  # (B, C, K)
    z_hi = (hi - mu) / sg
    l_lo = cc - 0.5 * (z_lo * z_lo)
    l_hi = cc - 0.5 * (z_hi * z_hi)
    lower = np.max(np.minimum(l_lo, l_hi), axis=-1, keepdims=True)  # (B, C, 1)
    z_near = np.where(z_lo * z_hi <= 0.0, 0.0, np.minimum(np.abs(z_lo), np.abs(z_hi)))
    upper = cc - 0.5 * (z_near * z_near)
    a = slope[:, None, :]
    R = np.maximum(np.abs(mu_F[:, None, :] + a * (lo - mu)), np.abs(mu_F[:, None, :] + a * (hi - mu)))
    A = max(float(np.max(np.abs(mu_F))), TINY)
    keep = upper - lower >= -(SKIP_MARGIN + np.log(K) + np.log1p(R / A))
    W = int(keep.sum(axis=-1).max())
    idx = np.argsort(~keep, axis=-1, kind="stable")[..., :W]  # kept components first (B, C, W)
    bi = np.arange(B)[:, None, None]
    valid = np.take_along_axis(keep, idx, axis=-1)
    # Shift the log-weights of each chunk by their upper bound U >= max_k l_k(s): when
    # U - L <= 600 the largest weight is >= e^-600 (no underflow of the sum) and none exceeds 1,
    # so the exact per-point maximum (a full pass over the data) is not needed.
    top = np.max(upper, axis=-1, keepdims=True)  # (B, C, 1)
    exact_max = not bool(np.all(top - lower <= 600.0))
    with np.errstate(divide="ignore"):
        cg = np.where(valid, c[bi, idx] - (0.0 if exact_max else top), -np.inf)[:, :, None, :]
    mu_g = mu_s[bi, idx]  # (B, C, W)
    d = np.subtract(sc[None, :, :, None], mu_g[:, :, None, :])  # (B, C, chunk, W)
    np.multiply(d, (np.sqrt(0.5) / sig[bi, idx])[:, :, None, :], out=d)  # z / sqrt(2)
    np.multiply(d, d, out=d)
    lp = np.subtract(cg, d, out=d)
    if exact_max:
        np.subtract(lp, lp.max(axis=-1, keepdims=True), out=lp)
    floor = np.full(lp.shape[-1], LOG_TINY)  # an array operand: ~1.5x faster than a scalar
    h = np.exp(np.maximum(lp, floor, out=lp), out=lp)
    # sum_k h_k (mu_F + slope (s - mu_s)) with s - mu_s = (s - s_mid) + (s_mid - mu_s): one
    # matmul gives it and sum_k h_k; s_mid (the chunk middle) keeps the split well conditioned
    s_mid = 0.5 * (lo + hi)  # (C, 1)
    sl = slope[bi, idx]
    P = np.empty(sl.shape + (3,))
    P[..., 0] = mu_F[bi, idx] + sl * (s_mid - mu_g)
    P[..., 1] = sl
    P[..., 2] = 1.0
    r = h @ P  # (B, C, chunk, 3)
    F = ((r[..., 0] + (sc - s_mid) * r[..., 1]) / r[..., 2]).reshape(B, -1)
    out = np.empty((B, n))
    out[:, order] = F[:, :n]
    return out
