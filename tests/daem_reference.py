"""The literal DAEM iteration the fitted kernel is tested against (test-only code).

:func:`e_step` and :func:`m_step` state the equations of :mod:`tpdmp.core.mixture` (Sects. 3.1,
4.2 and the Appendix, with the corrected A blocks of docs/method.rst §4.4) for any observed-dim
layout, without the kernel's precomputation and chunking: one DAEM iteration of
:func:`tpdmp.core.mixture.fit_daem` (``_DAEMKernel.iterate``, NumPy or compiled) equals
``m_step(mix, X, e_step(mix, X, beta, idg), idg, eps)`` to rounding (tests/test_fastpaths.py).
They share with the kernel only the closing update ``tpdmp.core.mixture._update`` (covariance
floor, dead components, phi normalization) and :func:`tpdmp.core.mixture.expected_log_density`.
Benchmarks import this module with ``tests/`` on ``sys.path``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tpdmp.core._numerics import logsumexp
from tpdmp.core.gmm import chol_solve, cholesky, log_gaussian
from tpdmp.core.mixture import IDGMM, Mixture, _diag, _update, expected_log_density
from tpdmp.core.validation import FloatArray


@dataclass
class EStep:
    """Responsibilities of one E-step (all in log space), with the complete-data log-likelihood."""

    log_q: FloatArray  # (B, N, MK)
    log_d: FloatArray | None  # (B, W, MK)
    #: (B,) the annealed complete-data objective ``mean_i (1/beta) LSE_k(beta l_ik)`` (the
    #: negative free energy of DAEM per point; the log-likelihood at beta = 1)
    log_likelihood: FloatArray


def _joint_log_weights(mix: Mixture) -> FloatArray:
    B, M, K, _ = mix.shape
    return (mix.log_phi[..., None] + mix.log_pi).reshape(B, M * K)


def e_step(
    mix: Mixture, X: FloatArray, beta: float, idg: IDGMM | None = None,
    idgmm_weight: float = 1.0,
) -> EStep:
    """DAEM E-step (Sects. 3.1, 4.2) in log space: the reference of the fitted kernel.

    :func:`tpdmp.core.mixture.fit_daem` runs the same iteration with the constant parts precomputed
    and the data in chunks (``_DAEMKernel``, equal to :func:`e_step` + :func:`m_step` to
    rounding); this function and :func:`m_step` state the equations literally, for any
    observed-dim layout.

    Parameters
    ----------
    mix : Mixture
    X : ndarray, shape (B, N, D)
        Complete data.
    beta : float
        Temperature in (0, 1].
    idg : IDGMM, optional
        Incomplete data; ``None`` gives the Sect. 3.1 model.
    idgmm_weight : float
        The IDGMM stands for ``idgmm_weight * N`` points (paper: 1).

    Returns
    -------
    EStep
    """
    B, M, K, D = mix.shape
    lw = _joint_log_weights(mix)
    means = mix.means.reshape(B, M * K, D)
    covs = mix.covariances.reshape(B, M * K, D, D)
    ell = log_gaussian(X, means, cholesky(covs, "mixture covariance")) + lw[:, None, :]
    bl = beta * ell
    lse = logsumexp(bl, axis=-1, keepdims=True)
    ll = lse[..., 0].mean(axis=-1) / beta
    log_q = bl - lse
    log_d = None
    if idg is not None:
        o = idg.obs_idx
        ellc = expected_log_density(idg, means[..., o], covs[..., o[:, None], o]) + lw[:, None, :]
        bc = beta * ellc
        N = X.shape[1]
        log_d = (bc - logsumexp(bc, axis=-1, keepdims=True)
                 + idg.log_pi[None, :, None] + np.log(idgmm_weight * N))
    return EStep(log_q, log_d, ll)


def incomplete_scatter(
    d: FloatArray, idg: IDGMM, means: FloatArray, covs: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Sum over w of the corrected A blocks (docs/method.rst §4.4) and of ``d``.

    Parameters
    ----------
    d : ndarray, shape (B, W, MK)
        Incomplete-data responsibilities (already scaled by ``pi_w N``).
    idg : IDGMM
    means : ndarray, shape (B, MK, D)
    covs : ndarray, shape (B, MK, D, D)
        Current covariances (iteration t).

    Returns
    -------
    A_sum : ndarray, shape (B, MK, D, D)
        ``sum_w A_{w,o,m}`` in the original dim order.
    d_sum : ndarray, shape (B, MK)
    """
    D = means.shape[-1]
    o = idg.obs_idx
    u = np.array([i for i in range(D) if i not in set(o.tolist())])
    S_oo = covs[..., o[:, None], o]
    S_uo = covs[..., u[:, None], o]
    S_uu = covs[..., u[:, None], u]
    L = cholesky(S_oo, "observed covariance block")
    Bm = np.swapaxes(chol_solve(L, np.swapaxes(S_uo, -1, -2)), -1, -2)  # S_uo S_oo^-1
    C = S_uu - Bm @ np.swapaxes(S_uo, -1, -2)
    delta = idg.means[:, :, None, :] - means[:, None, :, o]  # (B, W, MK, Do)
    d_sum = d.sum(axis=1)  # (B, MK)
    # sum_w d_w calA_w = sum_w d_w (diag(var_w) + delta delta^T)
    S_d = _diag(np.einsum("bwk,bwd->bkd", d, idg.variances)) + np.einsum(
        "bwk,bwkd,bwke->bkde", d, delta, delta
    )
    A_oo = S_d
    A_uo = Bm @ S_d
    A_uu = A_uo @ np.swapaxes(Bm, -1, -2) + d_sum[..., None, None] * C
    A = np.empty(covs.shape)
    A[..., o[:, None], o] = A_oo
    A[..., u[:, None], o] = A_uo
    A[..., o[:, None], u] = np.swapaxes(A_uo, -1, -2)
    A[..., u[:, None], u] = A_uu
    return A, d_sum


def m_step(
    mix: Mixture, X: FloatArray, est: EStep, idg: IDGMM | None, eps: float,
    idgmm_weight: float = 1.0,
) -> Mixture:
    """M-step updating only ``phi`` and ``Sigma`` (Sects. 3.1 and 4.2, corrected).

    Parameters
    ----------
    mix : Mixture
        Current parameters.
    X : ndarray, shape (B, N, D)
    est : EStep
    idg : IDGMM or None
    eps : float
        Eigenvalue floor applied to every updated covariance.
    idgmm_weight : float

    Returns
    -------
    Mixture
        New parameters (means and pi unchanged). ``sum(phi) == 1`` up to rounding.
    """
    B, M, K, D = mix.shape
    N = X.shape[1]
    means = mix.means.reshape(B, M * K, D)
    covs = mix.covariances.reshape(B, M * K, D, D)
    q = np.exp(est.log_q)  # (B, N, MK)
    q_sum = q.sum(axis=1)
    diff = X[:, None, :, :] - means[:, :, None, :]  # (B, MK, N, D)
    qt = np.swapaxes(q, 1, 2)[..., None]  # (B, MK, N, 1)
    scatter = np.swapaxes(diff * qt, -1, -2) @ diff  # sum_i q (x_i - mu)(x_i - mu)^T
    total = q_sum
    phi_num = q_sum.reshape(B, M, K).sum(-1)
    denom = float(N)
    if idg is not None and est.log_d is not None:
        d = np.exp(est.log_d)
        A, d_sum = incomplete_scatter(d, idg, means, covs)
        scatter = scatter + A
        total = total + d_sum
        phi_num = phi_num + d_sum.reshape(B, M, K).sum(-1)
        denom += idgmm_weight * N
    return _update(mix, covs, scatter, total, phi_num, eps, N, denom)
