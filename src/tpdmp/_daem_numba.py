"""Compiled DAEM iteration (optional; needs the ``fast`` extra, i.e. numba).

:func:`daem_iteration` performs exactly the computation of
:meth:`tpdmp.mixture._DAEMKernel.iterate` (E-step of Sects. 3.1/4.2 in log space, M-step with the
corrected A blocks of docs/method.rst §4.4, eigenvalue floor, exact ``phi`` normalization) as
loops over components and points, without NumPy's per-call overhead. It is imported only when
numba is installed; :mod:`tpdmp.mixture` falls back to the NumPy kernel otherwise, and the
tests compare the two to rounding.

Differences in rounding only: the Cholesky factorizations and triangular solves are written
out; the eigenvalue floor first tests ``Sigma - eps I`` with a Cholesky factorization and calls
``eigh`` only for a component that fails it (the NumPy kernel decomposes every component when
one fails; a component whose eigenvalues are all ``>= eps`` is returned unchanged by both).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_LOG_TINY = -700.0
_SKIP = -80.0
_TINY = math.exp(_LOG_TINY)
_LOG_2PI = math.log(2.0 * math.pi)


@njit(cache=True, error_model="numpy")
def _chol(A, L):
    """Lower Cholesky factor of A (D, D) into L; False if A is not positive definite."""
    D = A.shape[0]
    for i in range(D):
        for j in range(i + 1):
            s = A[i, j]
            for m in range(j):
                s -= L[i, m] * L[j, m]
            if i == j:
                if not s > 0.0:
                    return False
                L[i, i] = math.sqrt(s)
            else:
                L[i, j] = s / L[j, j]
        for j in range(i + 1, D):
            L[i, j] = 0.0
    return True


@njit(cache=True, error_model="numpy")
def _factor(S, L, rdiag):
    """Cholesky factor of S into L, ``1 / diag(L)`` into rdiag; returns ``log det S`` (NaN if S
    is not positive definite)."""
    if not _chol(S, L):
        return np.nan
    logdet = 0.0
    for i in range(S.shape[0]):
        logdet += 2.0 * math.log(L[i, i])
        rdiag[i] = 1.0 / L[i, i]
    return logdet


@njit(cache=True, error_model="numpy")
def _sq_whitened(L, rdiag, d, z):
    """``|z|^2`` with ``z = L^-1 d`` by forward substitution (``rdiag = 1 / diag(L)``); z (D,) out."""
    q = 0.0
    for i in range(d.shape[0]):
        s = d[i]
        for j in range(i):
            s -= L[i, j] * z[j]
        s *= rdiag[i]
        z[i] = s
        q += s * s
    return q


@njit(cache=True, error_model="numpy")
def _floor(S, work, eps):
    """Eigenvalue floor of the symmetric S (D, D) in place (as :func:`tpdmp.gmm.eigen_floor`).

    ``S`` is returned unchanged when ``S - eps I`` has a Cholesky factor (all eigenvalues above
    ``eps``); otherwise ``V diag(max(lambda, eps)) V^T``, symmetrized.
    """
    if eps <= 0.0:
        return
    D = S.shape[0]
    for i in range(D):
        for j in range(D):
            work[i, j] = S[i, j]
        work[i, i] -= eps
    if _chol(work.copy(), work):
        return
    lam, V = np.linalg.eigh(S)
    for i in range(D):
        if lam[i] < eps:
            lam[i] = eps
    for i in range(D):
        for j in range(D):
            s = 0.0
            for m in range(D):
                s += V[i, m] * lam[m] * V[j, m]
            work[i, j] = s
    for i in range(D):
        for j in range(D):
            S[i, j] = 0.5 * (work[i, j] + work[j, i])


@njit(cache=True, error_model="numpy")
def daem_iteration(diff, G, means_obs, idg_means, idg_vars, log_piN, log_pi, log_phi, covs,  # noqa: E501
                   beta, eps, n_data, denom, use_idgmm):
    """One DAEM EM iteration; shapes as in :class:`tpdmp.mixture._DAEMKernel`.

    Parameters
    ----------
    diff : (B, N, MK, D) residuals ``x_i - mu_k``
    G : (B, MK, W, Do*Do) ``diag(var_w) + delta delta^T``
    means_obs : (B, MK, Do); idg_means, idg_vars : (B, W, Do); log_piN : (W,)
    log_pi : (B, MK); log_phi : (B, M); covs : (B, MK, D, D)
    beta, eps, n_data, denom : float; use_idgmm : bool

    Returns
    -------
    new_covs (B, MK, D, D), new_log_phi (B, M), ll (B,), status (0 ok, 1 mixture covariance
    not positive definite, 2 IDGMM-convolved covariance not positive definite)
    """
    B, N, MK, D = diff.shape
    M = log_phi.shape[1]
    K = MK // M
    W = idg_means.shape[1]
    Do = idg_means.shape[2]
    Du = D - Do
    new = np.empty((B, MK, D, D))
    new_log_phi = np.empty((B, M))
    ll = np.zeros(B)
    L = np.empty((MK, D, D))
    rdiag = np.empty((MK, D))
    c = np.empty(MK)
    lw = np.empty(MK)
    ell = np.empty(MK)
    e = np.empty(MK)
    z = np.empty(D)
    scatter = np.zeros((MK, D, D))
    total = np.zeros(MK)
    Lc = np.empty((Do, Do))
    Sc = np.empty((Do, Do))
    zc = np.empty(Do)
    ellc = np.empty((W, MK))
    Bm = np.empty((Du, Do))
    X = np.empty((Do, Du))
    Ct = np.empty((Du, Du))
    Sd = np.empty((Do, Do))
    Auo = np.empty((Du, Do))
    Sf = np.empty((D, D))
    Lf = np.empty((D, D))
    for b in range(B):
        scatter[:] = 0.0
        total[:] = 0.0
        for k in range(MK):
            logdet = _factor(covs[b, k], L[k], rdiag[k])
            if math.isnan(logdet):
                return new, new_log_phi, ll, 1
            lw[k] = log_phi[b, k // K] + log_pi[b, k]
            c[k] = lw[k] - 0.5 * (logdet + D * _LOG_2PI)
        # E-step and scatter, complete data
        acc_ll = 0.0
        for n in range(N):
            mx = -np.inf
            if D == 3:  # (s, T, F), unrolled: z = L^-1 (x - mu) by forward substitution
                for k in range(MK):
                    z0 = diff[b, n, k, 0] * rdiag[k, 0]
                    z1 = (diff[b, n, k, 1] - L[k, 1, 0] * z0) * rdiag[k, 1]
                    z2 = (diff[b, n, k, 2] - L[k, 2, 0] * z0 - L[k, 2, 1] * z1) * rdiag[k, 2]
                    v = c[k] - 0.5 * (z0 * z0 + z1 * z1 + z2 * z2)
                    ell[k] = v
                    if v > mx:
                        mx = v
            else:
                for k in range(MK):
                    v = c[k] - 0.5 * _sq_whitened(L[k], rdiag[k], diff[b, n, k], z)
                    ell[k] = v
                    if v > mx:
                        mx = v
            if not math.isfinite(mx):
                mx = 0.0
            se = 0.0
            for k in range(MK):
                v = beta * (ell[k] - mx)
                # below _SKIP the weight (< e^-80 of the largest) changes no sum beyond rounding
                e[k] = math.exp(v) if v > _SKIP else _TINY
                se += e[k]
            acc_ll += math.log(se) / beta + mx
            inv = 1.0 / se
            for k in range(MK):
                if e[k] == _TINY:
                    continue
                q = e[k] * inv
                total[k] += q
                if D == 3:
                    d0, d1, d2 = diff[b, n, k, 0], diff[b, n, k, 1], diff[b, n, k, 2]
                    q0, q1, q2 = q * d0, q * d1, q * d2
                    scatter[k, 0, 0] += q0 * d0
                    scatter[k, 1, 0] += q1 * d0
                    scatter[k, 1, 1] += q1 * d1
                    scatter[k, 2, 0] += q2 * d0
                    scatter[k, 2, 1] += q2 * d1
                    scatter[k, 2, 2] += q2 * d2
                else:
                    for i in range(D):
                        di = q * diff[b, n, k, i]
                        for j in range(i + 1):
                            scatter[k, i, j] += di * diff[b, n, k, j]
        ll[b] = acc_ll / N
        if use_idgmm:
            # E-step, incomplete data: log N(mu_w; mu_k^O, Sigma_w + Sigma_k^OO) + log weight
            for k in range(MK):
                for w in range(W):
                    for i in range(Do):
                        for j in range(Do):
                            Sc[i, j] = covs[b, k, i, j]
                        Sc[i, i] += idg_vars[b, w, i]
                    if not _chol(Sc, Lc):
                        return new, new_log_phi, ll, 2
                    q = 0.0
                    logdet = 0.0
                    for i in range(Do):
                        s = idg_means[b, w, i] - means_obs[b, k, i]
                        for j in range(i):
                            s -= Lc[i, j] * zc[j]
                        zc[i] = s / Lc[i, i]
                        q += zc[i] * zc[i]
                        logdet += 2.0 * math.log(Lc[i, i])
                    ellc[w, k] = -0.5 * (q + logdet + Do * _LOG_2PI) + lw[k]
            for w in range(W):
                mx = -np.inf
                for k in range(MK):
                    v = beta * ellc[w, k]
                    ellc[w, k] = v
                    if v > mx:
                        mx = v
                if not math.isfinite(mx):
                    mx = 0.0
                se = 0.0
                for k in range(MK):
                    v = ellc[w, k] - mx
                    e[k] = math.exp(v if v > _LOG_TINY else _LOG_TINY)
                    se += e[k]
                scale = math.exp(log_piN[w]) / se
                for k in range(MK):
                    ellc[w, k] = e[k] * scale  # now d_{w,k}
            for k in range(MK):
                # S_d = sum_w d_w G_w, d_sum = sum_w d_w
                dsum = 0.0
                for i in range(Do):
                    for j in range(Do):
                        Sd[i, j] = 0.0
                for w in range(W):
                    dw = ellc[w, k]
                    dsum += dw
                    for i in range(Do):
                        for j in range(Do):
                            Sd[i, j] += dw * G[b, k, w, i * Do + j]
                # Bm = S_uo S_oo^-1 with chol(S_oo) the leading block of L[k]
                for u in range(Du):
                    for i in range(Do):  # forward: L y = S_ou[:, u]
                        s = covs[b, k, i, Do + u]
                        for j in range(i):
                            s -= L[k, i, j] * X[j, u]
                        X[i, u] = s / L[k, i, i]
                    for i in range(Do - 1, -1, -1):  # backward: L^T x = y
                        s = X[i, u]
                        for j in range(i + 1, Do):
                            s -= L[k, j, i] * X[j, u]
                        X[i, u] = s / L[k, i, i]
                for u in range(Du):
                    for i in range(Do):
                        Bm[u, i] = X[i, u]
                # C = S_uu - Bm S_ou ; A_uo = Bm S_d
                for u in range(Du):
                    for v in range(Du):
                        s = covs[b, k, Do + u, Do + v]
                        for i in range(Do):
                            s -= Bm[u, i] * covs[b, k, i, Do + v]
                        Ct[u, v] = s
                    for j in range(Do):
                        s = 0.0
                        for i in range(Do):
                            s += Bm[u, i] * Sd[i, j]
                        Auo[u, j] = s
                # lower triangle of the scatter: A_oo = S_d, A_uo, A_uu = A_uo Bm^T + d_sum C
                for i in range(Do):
                    for j in range(i + 1):
                        scatter[k, i, j] += Sd[i, j]
                for u in range(Du):
                    for j in range(Do):
                        scatter[k, Do + u, j] += Auo[u, j]
                    for v in range(u + 1):
                        s = dsum * Ct[u, v]
                        for i in range(Do):
                            s += Auo[u, i] * Bm[v, i]
                        scatter[k, Do + u, Do + v] += s
                total[k] += dsum
        # M-step: covariances (symmetric), eigenvalue floor, dead components, phi
        for k in range(MK):
            if total[k] < 1e-10 * n_data:  # no responsibility: keep the covariance
                new[b, k] = covs[b, k]
                continue
            t = total[k] if total[k] > 1e-300 else 1e-300
            for i in range(D):
                for j in range(i + 1):
                    v = scatter[k, i, j] / t
                    Sf[i, j] = v
                    Sf[j, i] = v
            _floor(Sf, Lf, eps)
            new[b, k] = Sf
        mx = -np.inf
        for m in range(M):
            s = 0.0
            for k in range(m * K, (m + 1) * K):
                s += total[k]
            v = math.log(s if s > 1e-300 else 1e-300) - math.log(denom)
            new_log_phi[b, m] = v
            if v > mx:
                mx = v
        s = 0.0
        for m in range(M):
            s += math.exp(new_log_phi[b, m] - mx)
        lse = mx + math.log(s)
        for m in range(M):
            new_log_phi[b, m] -= lse
    return new, new_log_phi, ll, 0


@njit(cache=True, error_model="numpy")
def change_statistic(old_log_phi, new_log_phi, old_covs, new_covs):
    """:func:`tpdmp.mixture.change` of flattened arrays: (P,) log-phi and (C, D, D) covariances."""
    out = 0.0
    for i in range(old_log_phi.shape[0]):
        v = abs(math.exp(new_log_phi[i]) - math.exp(old_log_phi[i]))
        if v > out:
            out = v
    C, D, _ = old_covs.shape
    for c in range(C):
        num = 0.0
        den = 0.0
        for i in range(D):
            for j in range(D):
                d = new_covs[c, i, j] - old_covs[c, i, j]
                num += d * d
                den += old_covs[c, i, j] * old_covs[c, i, j]
        v = math.sqrt(num) / math.sqrt(den)
        if v > out:
            out = v
    return out


@njit(cache=True, error_model="numpy")
def gmm_em_iteration(X, weights, means, covs, eps):  # noqa: C901
    """One EM iteration of :func:`tpdmp.gmm.fit_em` for a batch of full-covariance GMMs.

    Parameters
    ----------
    X : (P, n, D); weights : (P, K); means : (P, K, D); covs : (P, K, D, D); eps : float

    Returns
    -------
    new_weights (P, K), new_means (P, K, D), new_covs (P, K, D, D), ll (P,) the mean
    log-likelihood *before* the update (as :func:`tpdmp.gmm.e_step`), status (0 ok, 1 a
    covariance is not positive definite). A component with ``n_k < 1e-10 n`` keeps its mean and
    covariance and its weight is floored at 1e-300 (as in ``fit_em``).
    """
    P, n, D = X.shape
    K = weights.shape[1]
    new_w = np.empty((P, K))
    new_m = np.empty((P, K, D))
    new_c = np.empty((P, K, D, D))
    ll = np.zeros(P)
    L = np.empty((K, D, D))
    rdiag = np.empty((K, D))
    c = np.empty(K)
    lp = np.empty(K)
    z = np.empty(D)
    resp = np.empty((n, K))
    dv = np.empty(D)
    nk = np.empty(K)
    Sf = np.empty((D, D))
    Lf = np.empty((D, D))
    for p in range(P):
        for k in range(K):
            logdet = _factor(covs[p, k], L[k], rdiag[k])
            if math.isnan(logdet):
                return new_w, new_m, new_c, ll, 1
            w = weights[p, k]
            c[k] = (math.log(w) if w > 0.0 else -np.inf) - 0.5 * (logdet + D * _LOG_2PI)
        acc = 0.0
        for i in range(n):
            mx = -np.inf
            for k in range(K):
                for a in range(D):
                    dv[a] = X[p, i, a] - means[p, k, a]
                v = c[k] - 0.5 * _sq_whitened(L[k], rdiag[k], dv, z)
                lp[k] = v
                if v > mx:
                    mx = v
            se = 0.0
            for k in range(K):
                v = lp[k] - mx
                r = math.exp(v) if v > _SKIP else 0.0  # < e^-80 of the largest: no effect
                resp[i, k] = r
                se += r
            acc += math.log(se) + mx
            inv = 1.0 / se
            for k in range(K):
                resp[i, k] *= inv
        ll[p] = acc / n
        tot = 0.0
        for k in range(K):
            s = 0.0
            for i in range(n):
                s += resp[i, k]
            nk[k] = s
            tot += s
        any_dead = False
        for k in range(K):
            dead = nk[k] < 1e-10 * n
            any_dead = any_dead or dead
            new_w[p, k] = nk[k] / tot
            if dead:
                new_m[p, k] = means[p, k]
                new_c[p, k] = covs[p, k]
                continue
            safe = nk[k] if nk[k] > 1e-300 else 1e-300
            for a in range(D):
                s = 0.0
                for i in range(n):
                    s += resp[i, k] * X[p, i, a]
                new_m[p, k, a] = s / safe
            for a in range(D):
                for b in range(a + 1):
                    Sf[a, b] = 0.0
            for i in range(n):
                r = resp[i, k]
                if r == 0.0:
                    continue
                for a in range(D):
                    z[a] = X[p, i, a] - new_m[p, k, a]
                for a in range(D):
                    ra = r * z[a]
                    for b in range(a + 1):
                        Sf[a, b] += ra * z[b]
            for a in range(D):
                for b in range(a + 1):
                    v = Sf[a, b] / safe
                    Sf[a, b] = v
                    Sf[b, a] = v
            _floor(Sf, Lf, eps)
            new_c[p, k] = Sf
        if any_dead:
            s = 0.0
            for k in range(K):
                if new_w[p, k] < 1e-300:
                    new_w[p, k] = 1e-300
                s += new_w[p, k]
            for k in range(K):
                new_w[p, k] /= s
    return new_w, new_m, new_c, ll, 0
