r"""Mixture of per-demonstration GMMs over (s, T, [g], F), fitted by DAEM with incomplete data.

Paper Sects. 3.1, 4 and the Appendix; corrected equations in the method page ``docs/method.rst`` §3-§5.
One mixture per DOF; all DOFs are fitted in one batched EM (leading axis ``B = n_dofs``).

Model (Sect. 3.1)::

    p(x) = sum_o phi_o sum_m pi_{o,m} N(x; mu_{o,m}, Sigma_{o,m}),   sum_o phi_o = 1
    mu_{o,m} = (mu^s_{o,m}, T_o, [g_o], mu^F_{o,m}),  Sigma_{o,m} = blkdiag-embedded per-demo
    covariance with eps_task * I on the task (and goal) dims.

Only ``phi`` and the full ``Sigma`` are updated; ``mu`` and ``pi`` stay those of the per-demo GMMs.

Incomplete data (Sect. 4.1): the IDGMM over the observed dims ``O = (s, T)`` is a W-component GMM on
``s`` times independent Gaussians on each task dim with the sample mean and (ddof=1) variance; it
stands for ``N`` virtual points (weight ``pi_w N``).

DAEM E-step at temperature beta (Sect. 3.1, 4.2; log space)::

    l_{i,o,m}   = log phi_o + log pi_{o,m} + log N(x_i; mu_{o,m}, Sigma_{o,m})
    log q_{i,o,m} = beta l_{i,o,m} - LSE_{r,l}(beta l_{i,r,l})
    l^c_{w,o,m} = log phi_o + log pi_{o,m} + log N(mu^obs_w; mu^O_{o,m}, Sigma^obs_w + Sigma^OO_{o,m})
    log d_{w,o,m} = beta l^c_{w,o,m} - LSE_{r,l}(beta l^c_{w,r,l}) + log(pi_w N)

M-step (Sect. 4.2 and Appendix, *corrected* A blocks of docs/method.rst §4.4 — the printed A21/A22
are garbled: A21 uses the whole block A where the calligraphic A is meant, and A22 has a wrong
transpose and a missing term)::

    phi_o   = (sum_i b_{i,o} + sum_{w,m} d_{w,o,m}) / (2N)
    Sigma   = (sum_i q (x_i - mu)(x_i - mu)^T + sum_w A_w) / (sum_i q + sum_w d_w)
    A_w     = d_w [ J calA_w J^T + diag(0, C) ],  J = (I; B),  B = Sigma^UO (Sigma^OO)^-1,
    C       = Sigma^UU - B Sigma^OU,  calA_w = Sigma^obs_w + delta delta^T,  delta = mu^obs_w - mu^O

followed by the eigenvalue floor ``eps``. The printed phi sentence ("to learn a having the same
constraints") is read as: phi has the constraints of pi (positive, summing to one).

Which (point, component) pairs can be skipped (issue 20 item 1). The compiled E-step skips, per
chunk of points, every component whose bound from above on ``beta l`` is more than 80 below a
point's largest (``_daem_numba._complete_moments``; equal to the NumPy kernel to rounding). That
bound already contains the task-dim Mahalanobis term of a far demo (``R_o`` of
``_daem_numba._pair_terms``), and it cannot skip far demos in this model: on the task rows the
IDGMM's A block is ``sum_w d_w (diag(var_T) + delta delta^T) >= d_k diag(var_T)`` (``var_T`` the
demos' sample variance, the same for every ``w``), so after every M-step (the eigenvalue floor
only raises eigenvalues)::

    Sigma^TT_k >= rho_k diag(var_T),   rho_k = d_k / (n_k + d_k)   (Loewner order)

with ``n_k = sum_i q_ik``, ``d_k = sum_w d_wk``; on average ``rho = w / (1 + w)`` for
``idgmm_weight = w`` (1/2 by default). A bound on ``l_ik`` from the task dims alone (a point of
demo ``o``, a component of demo ``o'``) subtracts ``(T_o - T_o')^T (Sigma^TT_k)^-1 (T_o - T_o') / 2
<= |z_o - z_o'|^2 / (2 rho_k)`` (``z`` the task parameters standardized by ``var_T``; per task
dim ``(z_o - z_o')^2 <= 2 (M - 1)``, and about 12 at most for demos spread uniformly over a
box): a factor of at least ``e^(-12 beta)`` per task dim at ``rho = 1/2``, far above the
``e^-80`` below which a pair changes nothing beyond rounding.
Measured (``benchmarks/results/fit_scaling.md``, 7 DOFs, 2 task dims, 12 / 25 / 50 demos), at
the fitted mixture: a point keeps 99-100 % of the ``M K`` components under the skip at
``beta = 0.1`` and 1, and has ``q >= 1e-6`` under 99.7-100 % of them at ``beta = 0.1`` and
49-64 % at ``beta = 1`` (``Sigma^TT`` diagonal: median 1.2-1.3); at ``q >= 1e-3``, a threshold
that changes the fit far beyond rounding, still 96-97 % at ``beta = 0.1``. No threshold that
leaves the outputs within rounding skips a share of the pairs that grows with the number of
demos, so the DAEM's cost stays ``N x M K``, quadratic in the number of demos. The lower bound
is tested (``tests/test_mixture.py``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ._backend import batch_blocks, compiled_kernels, run_blocks
from ._numerics import DEAD, FLOOR, LOG_2PI, LOG_TINY, chol_logdet, logsumexp
from .gmm import (
    chol_solve,
    cholesky,
    eigen_floor,
    em_loop,
    inverse_lower,
    solve_lower,
)
from .validation import FloatArray


@dataclass
class Mixture:
    """Arrays of the mixture of GMMs for ``B`` DOFs, ``M`` demos, ``K`` components, ``D`` dims.

    Attributes
    ----------
    log_phi : ndarray, shape (B, M)
    log_pi : ndarray, shape (B, M, K)
    means : ndarray, shape (B, M, K, D)
    covariances : ndarray, shape (B, M, K, D, D)
    task_idx : ndarray of int
        Indices of the task (and goal) dims in ``D``; ``0`` is ``s``, ``D - 1`` is ``F``.
    """

    log_phi: FloatArray
    log_pi: FloatArray
    means: FloatArray
    covariances: FloatArray
    task_idx: np.ndarray

    @property
    def shape(self) -> tuple[int, int, int, int]:
        B, M, K, D = self.means.shape
        return B, M, K, D

    def flat(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The mixture as one GMM per DOF with ``M K`` components (demo-major order).

        Returns
        -------
        weights : ndarray, shape (B, M K)
            Joint weights ``phi_o pi_{o,m}``, normalized per DOF.
        means : ndarray, shape (B, M K, D)
        covariances : ndarray, shape (B, M K, D, D)
        """
        B, M, K, D = self.shape
        w = np.exp(self.log_phi[..., None] + self.log_pi).reshape(B, M * K)
        return (w / w.sum(axis=-1, keepdims=True), self.means.reshape(B, M * K, D),
                self.covariances.reshape(B, M * K, D, D))


@dataclass
class IDGMM:
    """Incomplete-data GMM over the observed dims (Sect. 4.1).

    Attributes
    ----------
    log_pi : ndarray, shape (W,)
    means : ndarray, shape (B, W, Do)
    variances : ndarray, shape (B, W, Do)
        Diagonal covariances.
    obs_idx : ndarray of int, shape (Do,)
        Which mixture dims are observed (``s`` first, then the task dims).
    """

    log_pi: FloatArray
    means: FloatArray
    variances: FloatArray
    obs_idx: np.ndarray


def build_mixture(
    demo_weights: FloatArray, demo_means: FloatArray, demo_covs: FloatArray,
    task_params: FloatArray, goals: FloatArray | None = None, eps_task: float = 1e-6,
) -> Mixture:
    """Embed per-demo (s, F) GMMs into (s, T, [g], F) (Sect. 3.1).

    Parameters
    ----------
    demo_weights : ndarray, shape (B, M, K)
    demo_means : ndarray, shape (B, M, K, 2)
        Means over (s, F).
    demo_covs : ndarray, shape (B, M, K, 2, 2)
    task_params : ndarray, shape (M, D_T)
    goals : ndarray, shape (M, B), optional
        Per-demo goal of each DOF, appended as an extra task variable (Sect. 6.2.2).
    eps_task : float
        Variance on the task (and goal) dims; cross-covariances with them are zero.

    Returns
    -------
    Mixture
    """
    B, M, K, _ = demo_means.shape
    D_T = task_params.shape[1]
    n_extra = D_T + (0 if goals is None else 1)
    D = 2 + n_extra
    means = np.empty((B, M, K, D))
    means[..., 0] = demo_means[..., 0]
    means[..., -1] = demo_means[..., 1]
    means[..., 1 : 1 + D_T] = task_params[None, :, None, :]
    if goals is not None:
        means[..., 1 + D_T] = goals.T[:, :, None]
    covs = np.zeros((B, M, K, D, D))
    covs[..., 0, 0] = demo_covs[..., 0, 0]
    covs[..., 0, -1] = demo_covs[..., 0, 1]
    covs[..., -1, 0] = demo_covs[..., 1, 0]
    covs[..., -1, -1] = demo_covs[..., 1, 1]
    idx = np.arange(1, 1 + n_extra)
    covs[..., idx, idx] = eps_task
    log_phi = np.full((B, M), -np.log(M))
    return Mixture(log_phi, np.log(demo_weights), means, covs, idx)


def complete_data(
    s: FloatArray, task_params: FloatArray, forcing: FloatArray, goals: FloatArray | None = None
) -> FloatArray:
    """Complete data points ``x_i = (s_t, T_o, [g_o], F_o(s_t))`` for all demos.

    Parameters
    ----------
    s : ndarray, shape (n,)
    task_params : ndarray, shape (M, D_T)
    forcing : ndarray, shape (M, n, B)
    goals : ndarray, shape (M, B), optional

    Returns
    -------
    X : ndarray, shape (B, M * n, D)
    """
    M, n, B = forcing.shape
    D_T = task_params.shape[1]
    D = 2 + D_T + (0 if goals is None else 1)
    X = np.empty((B, M, n, D))
    X[..., 0] = s
    X[..., 1 : 1 + D_T] = task_params[None, :, None, :]
    if goals is not None:
        X[..., 1 + D_T] = goals.T[:, :, None]
    X[..., -1] = np.moveaxis(forcing, 2, 0)
    return X.reshape(B, M * n, D)


def build_idgmm(
    s_weights: FloatArray, s_means: FloatArray, s_vars: FloatArray, task_params: FloatArray,
    n_dofs: int, goals: FloatArray | None = None,
) -> IDGMM:
    """Assemble the IDGMM (Sect. 4.1) from a univariate GMM on ``s`` and the task sample stats.

    Parameters
    ----------
    s_weights, s_means, s_vars : ndarray, shape (W,)
        Univariate GMM fitted to the ``s`` samples.
    task_params : ndarray, shape (M, D_T)
        Task parameters; each dim gets the sample mean and the ``ddof=1`` variance.
    n_dofs : int
    goals : ndarray, shape (M, B), optional
        Variant B of docs/method.rst §4.5: the goal is an extra *observed* dim with its own stats.

    Returns
    -------
    IDGMM
    """
    W = s_weights.shape[0]
    M, D_T = task_params.shape
    if M < 2:
        raise ValueError("the IDGMM needs at least 2 demonstrations (task variance undefined)")
    t_mean = task_params.mean(axis=0)
    t_var = task_params.var(axis=0, ddof=1)
    cols_m = [np.broadcast_to(s_means, (n_dofs, W))[..., None],
              np.broadcast_to(t_mean, (n_dofs, W, D_T))]
    cols_v = [np.broadcast_to(s_vars, (n_dofs, W))[..., None],
              np.broadcast_to(t_var, (n_dofs, W, D_T))]
    obs = list(range(1 + D_T))
    if goals is not None:
        cols_m.append(np.broadcast_to(goals.mean(axis=0)[:, None, None], (n_dofs, W, 1)))
        cols_v.append(np.broadcast_to(goals.var(axis=0, ddof=1)[:, None, None], (n_dofs, W, 1)))
        obs.append(1 + D_T)
    return IDGMM(np.log(s_weights), np.concatenate(cols_m, -1), np.concatenate(cols_v, -1),
                 np.array(obs))


# ----------------------------------------------------------------------------------------------
# E-step and M-step
# ----------------------------------------------------------------------------------------------


def expected_log_density(idg: IDGMM, means_obs: FloatArray, covs_obs: FloatArray) -> FloatArray:
    """``log N(mu^obs_w; mu^O, Sigma^obs_w + Sigma^OO)`` (Appendix Eq. 3), shape (B, W, MK).

    Parameters
    ----------
    idg : IDGMM
    means_obs : ndarray, shape (B, MK, Do)
    covs_obs : ndarray, shape (B, MK, Do, Do)

    Returns
    -------
    log_density : ndarray, shape (B, W, MK)
        One value per DOF, IDGMM component ``w`` and mixture component.
    """
    S = covs_obs[:, None] + _diag(idg.variances)[:, :, None]  # (B, W, MK, Do, Do)
    L = cholesky(S, "IDGMM-convolved covariance")
    diff = idg.means[:, :, None, :] - means_obs[:, None]  # (B, W, MK, Do)
    z = solve_lower(L, diff)
    logdet = chol_logdet(L)
    Do = diff.shape[-1]
    return -0.5 * (np.einsum("...d,...d->...", z, z) + logdet + Do * LOG_2PI)


def _diag(v: FloatArray) -> FloatArray:
    out = np.zeros(v.shape + (v.shape[-1],))
    idx = np.arange(v.shape[-1])
    out[..., idx, idx] = v
    return out


def _update(
    mix: Mixture, covs: FloatArray, scatter: FloatArray, total: FloatArray, phi_num: FloatArray,
    eps: float, N: int, denom: float,
) -> Mixture:
    """The M-step's new parameters from its sufficient statistics (shared by the DAEM kernel and
    the reference ``m_step`` of ``tests/daem_reference.py``).

    ``Sigma = floor_eps(scatter / total)`` (a component with ``total < 1e-10 N`` keeps its
    covariance ``covs``, shape (B, MK, D, D)) and ``phi = phi_num / denom`` renormalized in log
    space; ``scatter`` (B, MK, D, D), ``total`` (B, MK), ``phi_num`` (B, M).
    """
    B, M, K, D = mix.shape
    new = eigen_floor(scatter / np.maximum(total, FLOOR)[..., None, None], eps)
    dead = total < DEAD * N
    if np.any(dead):  # a component with no responsibility keeps its covariance
        new = np.where(dead[..., None, None], covs, new)
    log_phi = np.log(np.maximum(phi_num, FLOOR)) - np.log(denom)
    log_phi -= logsumexp(log_phi, axis=-1, keepdims=True)  # exact normalization
    return Mixture(log_phi, mix.log_pi, mix.means, new.reshape(B, M, K, D, D), mix.task_idx)


def change(old: Mixture, new: Mixture) -> float:
    """Stopping statistic of docs/method.rst §3.3: ``max(|dphi|, max ||dSigma||_F / ||Sigma||_F)``.

    Parameters
    ----------
    old, new : Mixture
        Two successive iterates of the same shape.

    Returns
    -------
    change : float
        Largest change of a demo weight or relative (Frobenius) change of a covariance.
    """
    dphi = np.max(np.abs(np.exp(new.log_phi) - np.exp(old.log_phi)))
    num = np.linalg.norm(new.covariances - old.covariances, axis=(-2, -1))
    den = np.linalg.norm(old.covariances, axis=(-2, -1))
    return float(max(dphi, np.max(num / den)))


def _grouped(X: FloatArray, n_groups: int) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Complete data as groups whose task-like dims (all but the first and last) are constant.

    Returns ``s, F`` (B, G, n) and ``mids`` (B, G, D - 2). The data of :func:`complete_data`
    form ``n_groups`` such groups (the demonstrations); any other ``X`` is split into groups of
    one point (still exact, only slower).
    """
    B, N, D = X.shape
    G = n_groups if N % n_groups == 0 else N
    Xg = X.reshape(B, G, N // G, D)
    if not np.all(Xg[:, :, 1:, 1:-1] == Xg[:, :, :1, 1:-1]):
        G = N
        Xg = X.reshape(B, G, 1, D)
    return (np.ascontiguousarray(Xg[..., 0]), np.ascontiguousarray(Xg[..., -1]),
            np.ascontiguousarray(Xg[:, :, 0, 1:-1]))


#: Elements (B x MK x points x D) of the per-chunk residual temporaries of the NumPy DAEM
#: iteration: the complete data are processed in chunks of points, so its peak memory is linear
#: in the number of demonstrations (the (B, MK, N, D) residuals would be quadratic: MK and N
#: both grow with the demos). Problems below this size run as one chunk.
DAEM_CHUNK_ELEMENTS = 1 << 22


class _DAEMKernel:
    """One DAEM iteration (E-step + M-step) with the constant parts precomputed.

    This is the one implementation :func:`fit_daem` runs (compiled, or this class's NumPy code);
    ``e_step`` and ``m_step`` of ``tests/daem_reference.py`` are the literal reference it is
    tested against (``tests/test_fastpaths.py``: equal to rounding). The means, ``pi``, the data and the IDGMM
    never change during DAEM, so the IDGMM offsets ``mu^obs_w - mu^O_k`` and the matrices
    ``diag(var_w) + delta delta^T`` are formed once; per iteration only ``phi`` and ``Sigma``
    enter. The NumPy code processes the complete data in chunks of points (each point's
    responsibilities depend on that point alone; the sufficient statistics are sums over
    points), with at most ``chunk_elements`` (default :data:`DAEM_CHUNK_ELEMENTS`) residuals
    per chunk; a problem that fits in one chunk keeps its residuals ``x_i - mu_k`` for all
    iterations. The observed dims of the IDGMM must be the leading dims (as built by
    :func:`build_idgmm`), so ``chol(Sigma^OO)`` is the leading block of ``chol(Sigma)``.
    """

    def __init__(self, mix: Mixture, X: FloatArray, idg: IDGMM | None, idgmm_weight: float,
                 backend: str | None = None, chunk_elements: int | None = None) -> None:
        if not self.applies(mix, idg):
            raise ValueError("the IDGMM's observed dims must be the leading dims of the mixture "
                             "(s, then the task dims), as build_idgmm builds them")
        B, M, K, D = mix.shape
        self.compiled = compiled_kernels(backend)
        self.shape = (B, M, K, D)
        self.N = X.shape[1]
        self.log_pi = mix.log_pi.reshape(B, M * K)
        means = mix.means.reshape(B, M * K, D)
        self.idg = idg
        if self.compiled is None:
            self.X, self.means = X, means
            budget = DAEM_CHUNK_ELEMENTS if chunk_elements is None else int(chunk_elements)
            self.chunk = max(1, budget // (B * M * K * D))  # points per chunk
            self._whole = self._residuals(0, self.N) if self.N <= self.chunk else None
        else:  # the compiled kernel forms the residuals on the fly from the grouped data
            self._c_data = _grouped(X, M) + (np.ascontiguousarray(means),)
        if idg is not None:
            Do = idg.obs_idx.shape[0]
            self.Do = Do
            W = idg.log_pi.shape[0]
            delta = idg.means[:, :, None, :] - means[:, None, :, :Do]  # (B, W, MK, Do)
            G = delta[..., :, None] * delta[..., None, :]
            idx = np.arange(Do)
            G[..., idx, idx] += idg.variances[:, :, None, :]
            # (B, MK, W, Do*Do): sum_w d_w G_w is one matmul
            self.G = np.ascontiguousarray(np.moveaxis(G, 1, 2).reshape(B, M * K, W, Do * Do))
            self.log_piN = idg.log_pi[None, :, None] + np.log(idgmm_weight * self.N)
            self.denom = float(self.N) + idgmm_weight * self.N
            self._c_idg = (self.G, np.ascontiguousarray(means[..., :Do]),
                           np.ascontiguousarray(idg.means), np.ascontiguousarray(idg.variances),
                           np.ascontiguousarray(self.log_piN[0, :, 0]))
        else:
            self.denom = float(self.N)
            Do = min(2, D)  # placeholders of the right rank for the compiled kernel
            self._c_idg = (np.zeros((B, M * K, 1, Do * Do)), np.zeros((B, M * K, Do)),
                           np.zeros((B, 1, Do)), np.ones((B, 1, Do)), np.zeros(1))
        self.log_pi = np.ascontiguousarray(self.log_pi)

    def _residuals(self, a: int, b: int) -> tuple[FloatArray, FloatArray]:
        """Residuals ``x_i - mu_k`` of points ``a:b``, (B, MK, n, D) and transposed (B, MK, D, n)."""
        diff = self.X[:, None, a:b, :] - self.means[:, :, None, :]
        return diff, np.ascontiguousarray(np.swapaxes(diff, -1, -2))

    @staticmethod
    def _complete_data_step(
        diff: FloatArray, diff_t: FloatArray, linv_t: FloatArray, const: FloatArray, beta: float,
        per_point: FloatArray,
    ) -> tuple[FloatArray, FloatArray]:
        """E-step and M-step statistics of one chunk of complete-data points.

        ``z = L^-1 (x - mu)`` by one matmul, ``l = const - |z|^2 / 2``, ``q = softmax_k(beta l)``;
        writes ``(1/beta) LSE_k(beta l)`` of each point into ``per_point`` (B, n) and returns
        ``sum_i q`` (B, MK) and ``sum_i q (x_i - mu)(x_i - mu)^T`` (B, MK, D, D).
        """
        z = diff @ linv_t  # (B, MK, n, D)
        ell = const - 0.5 * np.einsum("bknd,bknd->bkn", z, z)  # (B, MK, n)
        m = np.max(ell, axis=1, keepdims=True)
        m = np.where(np.isfinite(m), m, 0.0)
        # exp of log-weights below LOG_TINY is clipped (weights < 1e-304 of the best change
        # nothing): an exp whose result underflows runs ~8x slower
        e = np.exp(np.maximum(beta * (ell - m), LOG_TINY))
        se = np.sum(e, axis=1, keepdims=True)
        per_point[...] = np.log(se[:, 0]) / beta + m[:, 0]
        q = e / se  # (B, MK, n)
        return q.sum(axis=-1), (diff_t * q[:, :, None, :]) @ diff

    def change(self, old: Mixture, new: Mixture) -> float:
        """:func:`change` (compiled when the iteration is)."""
        if self.compiled is None:
            return change(old, new)
        D = old.shape[3]
        return float(self.compiled.change_statistic(
            old.log_phi.ravel(), new.log_phi.ravel(),
            old.covariances.reshape(-1, D, D), new.covariances.reshape(-1, D, D)))

    @staticmethod
    def applies(mix: Mixture, idg: IDGMM | None) -> bool:
        """Whether the kernel's layout assumption (observed dims leading) holds."""
        return idg is None or bool(np.array_equal(idg.obs_idx, np.arange(idg.obs_idx.shape[0])))

    def iterate(self, mix: Mixture, beta: float, eps: float) -> tuple[Mixture, FloatArray]:
        """One DAEM iteration from ``mix`` at temperature ``beta``: the new mixture and the E-step's
        annealed log-likelihood (B,); the reference ``m_step(mix, X, e_step(mix, X, beta, idg),
        idg, eps)`` of ``tests/daem_reference.py``."""
        B, M, K, D = self.shape
        MK = M * K
        covs = mix.covariances.reshape(B, MK, D, D)
        if self.compiled is not None:
            *per_dof, lpn = self._c_idg
            per_dof = [*self._c_data, *per_dof]
            log_phi, covs = np.ascontiguousarray(mix.log_phi), np.ascontiguousarray(covs)

            def block(b: slice) -> tuple[Any, ...]:  # DOFs b (the kernel releases the GIL)
                return self.compiled.daem_iteration(  # type: ignore[union-attr]
                    *(a[b] for a in per_dof), lpn, self.log_pi[b], log_phi[b], covs[b],
                    float(beta), float(eps), float(self.N), float(self.denom),
                    self.idg is not None)

            parts = run_blocks(block, batch_blocks(B, B * self.N * MK))
            status = next((int(p[3]) for p in parts if p[3]), 0)
            new_c, log_phi_c, ll_c = (np.concatenate([p[i] for p in parts]) for i in range(3))
            if status:
                what = "mixture covariance" if status == 1 else "IDGMM-convolved covariance"
                raise ValueError(f"{what} is not positive definite; raise the eigenvalue floor eps")
            return (Mixture(log_phi_c, mix.log_pi, mix.means, new_c.reshape(B, M, K, D, D),
                            mix.task_idx), ll_c)
        lw = (mix.log_phi[..., None] + mix.log_pi).reshape(B, MK)
        L = cholesky(covs, "mixture covariance")
        linv_t = np.swapaxes(inverse_lower(L), -1, -2)
        const = (lw - 0.5 * (chol_logdet(L) + D * LOG_2PI))[..., None]  # (B, MK, 1)
        per_point = np.empty((B, self.N))  # (1/beta) LSE_k(beta l_ik) of every point
        for a in range(0, self.N, self.chunk):
            b = min(a + self.chunk, self.N)
            diff, diff_t = self._residuals(a, b) if self._whole is None else self._whole
            q_sum_c, scatter_c = self._complete_data_step(diff, diff_t, linv_t, const, beta,
                                                          per_point[:, a:b])
            if a == 0:
                q_sum, scatter = q_sum_c, scatter_c
            else:
                q_sum += q_sum_c
                scatter += scatter_c
        ll = per_point.mean(axis=-1)
        total = q_sum
        phi_num = q_sum.reshape(B, M, K).sum(-1)
        idg = self.idg
        if idg is not None:
            Do = self.Do
            o = idg.obs_idx
            ellc = expected_log_density(idg, mix.means.reshape(B, MK, D)[..., o],
                                        covs[..., :Do, :Do]) + lw[:, None, :]  # (B, W, MK)
            bc = beta * ellc
            mc = np.max(bc, axis=-1, keepdims=True)
            mc = np.where(np.isfinite(mc), mc, 0.0)
            ec = np.exp(np.maximum(bc - mc, LOG_TINY))
            d = ec / np.sum(ec, axis=-1, keepdims=True) * np.exp(self.log_piN)  # (B, W, MK)
            d_sum = d.sum(axis=1)
            S_d = (np.swapaxes(d, 1, 2)[:, :, None, :] @ self.G).reshape(B, MK, Do, Do)
            S_ou = covs[..., :Do, Do:]
            Bm = np.swapaxes(chol_solve(L[..., :Do, :Do], S_ou), -1, -2)  # S_uo S_oo^-1
            C = covs[..., Do:, Do:] - Bm @ S_ou
            A_uo = Bm @ S_d
            scatter[..., :Do, :Do] += S_d
            scatter[..., Do:, :Do] += A_uo
            scatter[..., :Do, Do:] += np.swapaxes(A_uo, -1, -2)
            scatter[..., Do:, Do:] += A_uo @ np.swapaxes(Bm, -1, -2) + d_sum[..., None, None] * C
            total = total + d_sum
            phi_num = phi_num + d_sum.reshape(B, M, K).sum(-1)
        return _update(mix, covs, scatter, total, phi_num, eps, self.N, self.denom), ll


@dataclass
class DAEMTrace:
    """What happened during annealing: iterations and final change per beta, and per iteration
    the annealed complete-data objective ``mean_i (1/beta) LSE_k(beta l_ik)`` of shape (B,)
    (the mean log-likelihood at ``beta = 1``)."""

    betas: list[float] = field(default_factory=list)
    n_iter: list[int] = field(default_factory=list)
    final_change: list[float] = field(default_factory=list)
    log_likelihood: list[FloatArray] = field(default_factory=list)


def fit_daem(
    mix: Mixture,
    X: FloatArray,
    idg: IDGMM | None,
    betas: FloatArray,
    eps: float,
    tol: float = 1e-4,
    min_iter: int = 5,
    max_iter: int = 200,
    iters_per_beta: int | None = None,
    idgmm_weight: float = 1.0,
    callback: Callable[[dict[str, Any]], None] | None = None,
) -> tuple[Mixture, DAEMTrace]:
    """Deterministic-annealing EM (Ueda & Nakano 1998; paper Sects. 3.1 and 4.2).

    At each temperature EM (:func:`tpdmp.core.gmm.em_loop`, one iteration ``_DAEMKernel.iterate``)
    runs until the change statistic (:func:`change`) is below ``tol`` (after ``min_iter``, at
    most ``max_iter`` iterations), or exactly ``iters_per_beta`` iterations when given; the
    result initializes the next temperature.

    Parameters
    ----------
    mix : Mixture
        Initial parameters (from :func:`build_mixture`).
    X : ndarray, shape (B, N, D)
    idg : IDGMM or None
        ``None`` disables incomplete data (ablation).
    betas : ndarray, shape (n_betas,)
        Temperature schedule, ending at 1 (``[1.0]`` = no DAEM, ablation).
    eps : float
        Eigenvalue floor.
    tol, min_iter, max_iter, iters_per_beta :
        Per-temperature stopping rule.
    idgmm_weight : float
    callback : callable, optional
        Called after each temperature with ``{'stage': 'daem', 'beta', 'n_iter',
        'log_likelihood', 'change'}`` (progress of long fits).

    Returns
    -------
    mix : Mixture
    trace : DAEMTrace
    """
    trace = DAEMTrace()
    kernel = _DAEMKernel(mix, X, idg, idgmm_weight)
    # iters_per_beta: exactly that many iterations (no statistic is below -inf)
    cap, stop_below = (max_iter, tol) if iters_per_beta is None else (iters_per_beta, -np.inf)

    def m_step(old: Mixture, new: Mixture, active: Any) -> Mixture:  # iterate did it
        return new

    def statistic(log_likelihoods: Any, old: Mixture, new: Mixture) -> float:
        return kernel.change(old, new)

    for beta in betas:  # the annealing schedule; at each temperature the one EM loop
        def e_step(p: Mixture, active: Any, log_likelihoods: Any,
                   b: float = float(beta)) -> tuple[Mixture, FloatArray]:
            return kernel.iterate(p, b, eps)  # E-step and M-step in one

        run = em_loop(mix, e_step, m_step, statistic, stop_below, min_iter, cap, keep_last=True)
        mix = run.params
        trace.log_likelihood.extend(run.log_likelihood)
        trace.betas.append(float(beta))
        trace.n_iter.append(run.n_iter)
        trace.final_change.append(run.statistic)
        if callback is not None:
            callback({"stage": "daem", "beta": float(beta), "n_iter": run.n_iter,
                      "log_likelihood": trace.log_likelihood[-1], "change": run.statistic})
    return mix, trace


def _task_blocks(mix: Mixture) -> tuple[np.ndarray, np.ndarray, FloatArray, FloatArray, FloatArray]:
    """Task dims t, other dims r, ``Sigma^TT``, ``Sigma^{RT}`` and ``B = Sigma^{RT} (Sigma^TT)^-1``."""
    t = mix.task_idx
    D = mix.shape[3]
    r = np.array([i for i in range(D) if i not in set(t.tolist())])
    S = mix.covariances
    S_tt = S[..., t[:, None], t]
    S_rt = S[..., r[:, None], t]
    L = cholesky(S_tt, "task covariance block")
    Bm = np.swapaxes(chol_solve(L, np.swapaxes(S_rt, -1, -2)), -1, -2)
    return t, r, S_tt, S_rt, Bm


def project_to_demos(mix: Mixture, initial: Mixture) -> Mixture:
    """Optional post-DAEM projection (docs/method.rst §11; *not in the paper*).

    Keeps ``Sigma^TT`` and the regression ``B = Sigma^{RT} (Sigma^TT)^-1`` of every component and
    resets the conditional covariance of the other dims ``R`` to the per-demo one:
    ``Sigma^RR = Sigma0^RR + B Sigma^TT B^T``. Each demo's components conditioned on its own task
    parameters then equal its per-demo GMM exactly.

    Parameters
    ----------
    mix : Mixture
        The fitted mixture.
    initial : Mixture
        The per-demo GMMs it started from (same shape).

    Returns
    -------
    projected : Mixture
        A new mixture; ``mix`` is not modified.
    """
    t, r, S_tt, S_rt, Bm = _task_blocks(mix)
    new = mix.covariances.copy()
    new[..., r[:, None], r] = initial.covariances[..., r[:, None], r] + Bm @ np.swapaxes(S_rt, -1, -2)
    return Mixture(mix.log_phi, mix.log_pi, mix.means, new, mix.task_idx)


def sharpen_task(mix: Mixture, g: float) -> Mixture:
    """Optional post-DAEM sharpening of the weighting in T (*not in the paper*; docs/sensitivity.md
    §3b).

    Scales every component's task covariance by ``g`` while keeping its conditional
    ``p(rest | T)`` (regression ``B = Sigma^{RT} (Sigma^TT)^-1`` and Schur complement ``C``)::

        Sigma^TT -> g Sigma^TT,  Sigma^{RT} -> g Sigma^{RT},  Sigma^RR -> C + g B Sigma^TT B^T

    In GMR only the weights change: a component's task likelihood ``N(T; mu^T, Sigma^TT)`` becomes
    ``N(T; mu^T, g Sigma^TT)``, so for ``g < 1`` a demo's components dominate near its own task
    parameters (the other demo's share at T_o falls from ~25 % to ~1 % at g = 0.25 on the obstacle
    demos).

    Parameters
    ----------
    mix : Mixture
    g : float
        Scale in (0, 1]; 1 returns ``mix`` unchanged.

    Returns
    -------
    Mixture
    """
    if g == 1.0:
        return mix
    t, r, S_tt, S_rt, Bm = _task_blocks(mix)
    S = mix.covariances
    BSB = Bm @ np.swapaxes(S_rt, -1, -2)  # B Sigma^TT B^T
    new = S.copy()
    new[..., t[:, None], t] = g * S_tt
    new[..., r[:, None], t] = g * S_rt
    new[..., t[:, None], r] = g * np.swapaxes(S_rt, -1, -2)
    new[..., r[:, None], r] = S[..., r[:, None], r] - (1.0 - g) * BSB
    return Mixture(mix.log_phi, mix.log_pi, mix.means, new, mix.task_idx)
