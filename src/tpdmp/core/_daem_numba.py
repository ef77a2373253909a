"""Compiled DAEM iteration (optional; needs the ``fast`` extra, i.e. numba).

:func:`daem_iteration` performs exactly the computation of
:meth:`tpdmp.core.mixture._DAEMKernel.iterate` (E-step of Sects. 3.1/4.2 in log space, M-step with the
corrected A blocks of docs/method.rst §4.4, eigenvalue floor, exact ``phi`` normalization) as
loops over components and points, without NumPy's per-call overhead. It is imported only when
numba is installed; :mod:`tpdmp.core.mixture` falls back to the NumPy kernel otherwise, and the
tests compare the two to rounding. :func:`gmr_rows` / :func:`gmr_components` are the GMR of
:meth:`tpdmp.core.gmm.GMM.predict` / :meth:`tpdmp.core.gmm.GMM.condition` (the NumPy reference is
:func:`tpdmp.core.gmm.gmr` / :func:`tpdmp.core.gmm.condition`); :func:`point_forcing` is the
forcing term of ``TPDMP.step`` (the NumPy reference is
:func:`tpdmp.forcing._term._point_forcing`).

Differences in rounding only: the Cholesky factorizations and triangular solves are written
out; the eigenvalue floor first tests ``Sigma - eps I`` with a Cholesky factorization and calls
``eigh`` only for a component that fails it (the NumPy kernel decomposes every component when
one fails; a component whose eigenvalues are all ``>= eps`` is returned unchanged by both).
"""

from __future__ import annotations

import math
import os
import tempfile
import warnings

import numpy as np
from numba import njit
from numba.core import config as _numba_config

# numba freezes these module globals into the compiled code as constants, and its on-disk cache
# is invalidated by edits of this file only: after changing one of them in _numerics, delete
# the cached kernels (__pycache__/_daem_numba.*.nb[ci]); tests/test_fastpaths.py checks
# compiled_constants() against _numerics.
from ._numerics import DEAD, FLOOR, LOG_2PI, LOG_TINY, QUAD_MIN_SUM, TINY


def _private_cache_dir() -> str | None:
    """A per-user directory for numba's cache under the temp dir (mode 0700, owned by this
    user), or None if it cannot be made so: cache files are pickles, so a directory that
    others may write is not used."""
    uid = os.getuid() if hasattr(os, "getuid") else None
    name = f"tpdmp-numba-cache-{uid if uid is not None else 'user'}"
    path = os.path.join(tempfile.gettempdir(), name)
    try:
        os.makedirs(path, mode=0o700, exist_ok=True)
        st = os.stat(path)
        if (uid is not None and st.st_uid != uid) or st.st_mode & 0o022:
            return None
        tempfile.TemporaryFile(dir=path).close()
    except OSError:
        return None
    return path


def _cache_setup() -> tuple[bool, str | None]:
    """Where numba caches this module's kernels: ``(cache, previous NUMBA_CACHE_DIR)``.

    numba looks for a writable directory (``NUMBA_CACHE_DIR``, the package's ``__pycache__``,
    the user cache directory) when a ``cache=True`` function is *decorated*, and raises
    ``RuntimeError`` if there is none (a read-only install under a user without a writable
    home): importing this module would fail. Then this module's kernels are cached in
    :func:`_private_cache_dir` (``NUMBA_CACHE_DIR`` set for the decorations below and restored
    at the end of the module; each kernel keeps the directory it was given); if that is
    impossible too, they are compiled in every process (~20 s for a fit), with a warning.
    """
    def probe() -> int:  # decorated only (never compiled): numba's locators for this file
        return 0

    try:
        njit(cache=True)(probe)
        return True, None
    except RuntimeError:
        pass
    path = _private_cache_dir()
    if path is None:
        warnings.warn("numba finds no writable cache directory for tpdmp's compiled kernels: "
                      "they are compiled in every process (~20 s for the first fit); set "
                      "NUMBA_CACHE_DIR to a writable directory", RuntimeWarning, stacklevel=3)
        return False, None
    previous = _numba_config.CACHE_DIR  # type: ignore[attr-defined]
    _numba_config.CACHE_DIR = path  # type: ignore[attr-defined]
    return True, previous


_CACHE, _PREVIOUS_CACHE_DIR = _cache_setup()


_SKIP = -80.0
#: points per chunk of the E-step's candidate bound (see :func:`_complete_moments`)
_CHUNK = 32


@njit(cache=_CACHE)
def compiled_constants():
    """``(LOG_TINY, FLOOR, DEAD, LOG_2PI, QUAD_MIN_SUM, TINY)`` as compiled into (and cached
    with) the kernels."""
    return LOG_TINY, FLOOR, DEAD, LOG_2PI, QUAD_MIN_SUM, TINY


@njit(cache=_CACHE, error_model="numpy")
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


@njit(cache=_CACHE, error_model="numpy")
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


@njit(cache=_CACHE, error_model="numpy")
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


@njit(cache=_CACHE, error_model="numpy")
def _jacobi_eigh(A, V):
    """Eigen-decomposition of the symmetric A (D, D) in place by cyclic Jacobi rotations.

    On return the diagonal of ``A`` holds the eigenvalues and the columns of ``V`` the
    eigenvectors (``A_in = V diag(lambda) V^T`` to rounding). Each rotation zeroes ``A[p, q]``
    with ``t = sign(theta) / (|theta| + sqrt(theta^2 + 1))``, ``theta = (A_qq - A_pp) / (2 A_pq)``
    (the smaller angle); sweeps stop when every off-diagonal entry is below ``1e-17`` of
    ``sqrt(|A_pp A_qq|)`` (Jacobi's eigenvalues then have high relative accuracy) or below
    ``1e-300`` of the norm. No allocation: this replaces a LAPACK call of ~8 us on these
    small matrices.
    """
    D = A.shape[0]
    for i in range(D):
        for j in range(D):
            V[i, j] = 1.0 if i == j else 0.0
    norm = 0.0
    for i in range(D):
        for j in range(D):
            norm += A[i, j] * A[i, j]
    tiny = 1e-300 * math.sqrt(norm)
    for _sweep in range(60):
        rotated = False
        for p in range(D - 1):
            for q in range(p + 1, D):
                apq = A[p, q]
                if abs(apq) <= tiny or abs(apq) <= 1e-17 * math.sqrt(abs(A[p, p] * A[q, q])):
                    continue
                rotated = True
                theta = (A[q, q] - A[p, p]) / (2.0 * apq)
                t = 1.0 / (abs(theta) + math.sqrt(theta * theta + 1.0))
                if theta < 0.0:
                    t = -t
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                A[p, p] -= t * apq
                A[q, q] += t * apq
                A[p, q] = 0.0
                A[q, p] = 0.0
                for r in range(D):
                    if r != p and r != q:
                        arp = A[r, p]
                        arq = A[r, q]
                        A[r, p] = c * arp - s * arq
                        A[p, r] = A[r, p]
                        A[r, q] = s * arp + c * arq
                        A[q, r] = A[r, q]
                    vrp = V[r, p]
                    vrq = V[r, q]
                    V[r, p] = c * vrp - s * vrq
                    V[r, q] = s * vrp + c * vrq
        if not rotated:
            break


@njit(cache=_CACHE, error_model="numpy")
def _floor(S, work, eps):
    """Eigenvalue floor of the symmetric S (D, D) in place (as :func:`tpdmp.core.gmm.eigen_floor`).

    ``S`` is returned unchanged when ``S - eps I`` has a Cholesky factor (all eigenvalues above
    ``eps``); otherwise ``V diag(max(lambda, eps)) V^T``, symmetrized, with the eigenpairs from
    :func:`_jacobi_eigh`. ``work`` (3, D, D) is scratch space.
    """
    if eps <= 0.0:
        return
    D = S.shape[0]
    A = work[0]
    V = work[1]
    for i in range(D):
        for j in range(D):
            A[i, j] = S[i, j]
        A[i, i] -= eps
    if _chol(A, work[2]):
        return
    for i in range(D):
        for j in range(D):
            A[i, j] = S[i, j]
    _jacobi_eigh(A, V)
    for i in range(D):
        lam = A[i, i]
        A[i, i] = lam if lam > eps else eps
    for i in range(D):
        for j in range(i + 1):
            s = 0.0
            for m in range(D):
                s += V[i, m] * A[m, m] * V[j, m]
            S[i, j] = s
            S[j, i] = s


@njit(cache=_CACHE, error_model="numpy")
def _candidates(U, thr, n, cand):
    """Write into ``cand`` the indices ``k < n`` with ``U[k] >= thr`` (all of them if ``thr`` is
    not finite); return how many. The chunk skip of both EM kernels."""
    keep_all = not math.isfinite(thr)
    nc = 0
    for k in range(n):
        if keep_all or U[k] >= thr:
            cand[nc] = k
            nc += 1
    return nc


@njit(cache=_CACHE, error_model="numpy")
def _pair_terms(L, rdiag, mean, mids, av, bv, o_H, o_G, o_C, ck):
    """Constants of one component for the structured E-step of :func:`daem_iteration`.

    With ``ds = s - mu_s``, ``dF = F - mu_F`` and the task-like dims of point group ``o``
    offset by ``c_o = mids_o - mu_mid``, the whitened residual ``z = L^-1 (ds, c_o, dF)`` has
    ``z_j = a_j ds + b_{o,j}`` on the leading dims and ``z_F = (dF - alpha ds - gamma_o) r_F``
    (forward substitution is linear). So ``|z|^2 = A (ds + h_o)^2 + R_o + z_F^2`` with
    ``A = |a|^2``, ``h_o = a.b_o / A`` and ``R_o = |b_o - h_o a|^2`` (a sum of squares: no
    cancellation). Fills ``o_H[o] = h_o``, ``o_G[o] = gamma_o``, ``o_C[o] = ck - R_o / 2``;
    returns ``(A, alpha)``.
    """
    D = L.shape[0]
    f = D - 1
    av[0] = rdiag[0]
    for j in range(1, f):
        s = 0.0
        for m in range(j):
            s += L[j, m] * av[m]
        av[j] = -s * rdiag[j]
    A = 0.0
    alpha = 0.0
    for j in range(f):
        A += av[j] * av[j]
        alpha += L[f, j] * av[j]
    bv[0] = 0.0
    for o in range(mids.shape[0]):
        for j in range(1, f):
            s = mids[o, j - 1] - mean[j]
            for m in range(j):
                s -= L[j, m] * bv[m]
            bv[j] = s * rdiag[j]
        ab = 0.0
        for j in range(f):
            ab += av[j] * bv[j]
        h = ab / A
        R = 0.0
        gam = 0.0
        for j in range(f):
            r = bv[j] - h * av[j]
            R += r * r
            gam += L[f, j] * bv[j]
        o_H[o] = h
        o_G[o] = gam
        o_C[o] = ck - 0.5 * R
    return A, alpha


@njit(cache=_CACHE, error_model="numpy")
def _complete_moments(s, F, beta, ms, mF, Ak, alk, rF, H, Gm, Cc, mom):  # noqa: C901
    """E-step over the complete data of one DOF: weighted moments per (group, component).

    ``s, F`` (G, n) phase and forcing of each point; component constants from
    :func:`_pair_terms`. Accumulates into ``mom`` (G, MK, 6) the sums over the points of each
    group of ``q, q ds, q dF, q ds^2, q ds dF, q dF^2``; returns
    ``sum_i (1/beta) LSE_k(beta l_ik)``.

    Exactly the pairs the unstructured computation keeps (``beta (l - max) > _SKIP``) are
    evaluated. On a chunk of points with ``s`` in ``[s_lo, s_hi]`` and ``F`` in
    ``[F_lo, F_hi]``, ``l_k <= U_k = C_k - (A_k u^2 + r_F^2 w^2) / 2`` with ``u`` the distance
    of ``[s_lo, s_hi]`` to ``mu_s - h`` and ``w`` that of the range of ``F - alpha s`` over the
    box to its centre ``mu_F - alpha mu_s + gamma`` (each term minimized on its own, so a lower
    bound of ``|z|^2``). Every point's largest ``l`` is at least ``lam``, the smallest over the
    chunk of the exact ``l`` of the component with the largest bound; a component with
    ``U_k < lam + _SKIP / beta`` has a weight below ``e^_SKIP`` of the best at every point of
    the chunk and is not evaluated. The loops over the points of a chunk are contiguous (they
    vectorize); ``log`` is taken once per chunk of the product of the point sums (each in
    ``[1, MK]``).
    """
    G, n = s.shape
    MK = ms.shape[0]
    total = 0.0
    off = _SKIP / beta
    U = np.empty(MK)
    cand = np.empty(MK, dtype=np.int64)
    E = np.empty((MK, _CHUNK))
    mx = np.empty(_CHUNK)
    se = np.empty(_CHUNK)
    active = np.empty(MK, dtype=np.bool_)
    for o in range(G):
        for t0 in range(0, n, _CHUNK):
            c = min(_CHUNK, n - t0)
            sc = s[o, t0:t0 + c]
            Fc = F[o, t0:t0 + c]
            slo = sc[0]
            shi = slo
            Flo = Fc[0]
            Fhi = Flo
            for t in range(1, c):
                slo = min(slo, sc[t])
                shi = max(shi, sc[t])
                Flo = min(Flo, Fc[t])
                Fhi = max(Fhi, Fc[t])
            best = -np.inf
            kb = 0
            for k in range(MK):
                sig = ms[k] - H[o, k]
                u = slo - sig if sig < slo else (sig - shi if sig > shi else 0.0)
                a = alk[k]
                if a >= 0.0:
                    wlo = Flo - a * shi
                    whi = Fhi - a * slo
                else:
                    wlo = Flo - a * slo
                    whi = Fhi - a * shi
                cst = mF[k] - a * ms[k] + Gm[o, k]
                vd = (wlo - cst if cst < wlo else (cst - whi if cst > whi else 0.0)) * rF[k]
                v = Cc[o, k] - 0.5 * (Ak[k] * u * u + vd * vd)
                U[k] = v
                if v > best:
                    best = v
                    kb = k
            lam = np.inf
            for t in range(c):
                ds = sc[t] - ms[kb]
                u = ds + H[o, kb]
                v = (Fc[t] - mF[kb] - alk[kb] * ds - Gm[o, kb]) * rF[kb]
                lam = min(lam, Cc[o, kb] - 0.5 * (Ak[kb] * u * u + v * v))
            nc = _candidates(U, lam + off, MK, cand)
            mx[:c] = -np.inf
            for j in range(nc):
                k = cand[j]
                m_s, m_F, h, al = ms[k], mF[k], H[o, k], alk[k]
                g, r, C, A = Gm[o, k], rF[k], Cc[o, k], Ak[k]
                Ej = E[j]
                for t in range(c):
                    ds = sc[t] - m_s
                    u = ds + h
                    v = (Fc[t] - m_F - al * ds - g) * r
                    x = C - 0.5 * (A * u * u + v * v)
                    Ej[t] = x
                    mx[t] = max(mx[t], x)
            for t in range(c):
                if not math.isfinite(mx[t]):
                    mx[t] = 0.0
            se[:c] = 0.0
            for j in range(nc):
                Ej = E[j]
                act = False
                for t in range(c):
                    v = beta * (Ej[t] - mx[t])
                    # below _SKIP the weight (< e^-80 of the largest) changes no sum beyond rounding
                    if v > _SKIP:
                        x = math.exp(v)
                        act = True
                    else:
                        x = 0.0
                    Ej[t] = x
                    se[t] += x
                active[j] = act
            prod = 1.0
            for t in range(c):
                prod *= se[t]
                total += mx[t]
                se[t] = 1.0 / se[t]
            total += math.log(prod) / beta
            for j in range(nc):
                if not active[j]:
                    continue
                k = cand[j]
                m_s, m_F = ms[k], mF[k]
                Ej = E[j]
                a0 = a1 = a2 = a3 = a4 = a5 = 0.0
                for t in range(c):
                    q = Ej[t] * se[t]
                    ds = sc[t] - m_s
                    dF = Fc[t] - m_F
                    qs = q * ds
                    qF = q * dF
                    a0 += q
                    a1 += qs
                    a2 += qF
                    a3 += qs * ds
                    a4 += qs * dF
                    a5 += qF * dF
                mom[o, k, 0] += a0
                mom[o, k, 1] += a1
                mom[o, k, 2] += a2
                mom[o, k, 3] += a3
                mom[o, k, 4] += a4
                mom[o, k, 5] += a5
    return total


@njit(cache=_CACHE, error_model="numpy")
def _moment_scatter(mom, mids, mean, scatter):
    """Lower triangle of ``sum_i q (x_i - mu)(x_i - mu)^T`` of one component from its moments.

    ``mom`` (G, 6) from :func:`_complete_moments`, ``mids`` (G, D - 2), ``mean`` (D,); the
    task-like offsets ``c_o`` are constant in a group. Returns the total responsibility.
    """
    D = mean.shape[0]
    f = D - 1
    tot = 0.0
    for o in range(mom.shape[0]):
        m0 = mom[o, 0]
        tot += m0
        scatter[0, 0] += mom[o, 3]
        scatter[f, 0] += mom[o, 4]
        scatter[f, f] += mom[o, 5]
        for j in range(1, f):
            cj = mids[o, j - 1] - mean[j]
            scatter[j, 0] += cj * mom[o, 1]
            scatter[f, j] += cj * mom[o, 2]
            cm = cj * m0
            for i in range(1, j + 1):
                scatter[j, i] += cm * (mids[o, i - 1] - mean[i])
    return tot


@njit(cache=_CACHE, error_model="numpy")
def _task_rows_constant(idg_means, idg_vars):
    """Whether every IDGMM component has the same mean and variance on the dims after ``s``
    (as :func:`tpdmp.core.mixture.build_idgmm` makes them: the task sample statistics)."""
    for w in range(1, idg_means.shape[0]):
        for i in range(1, idg_means.shape[1]):
            if idg_means[w, i] != idg_means[0, i] or idg_vars[w, i] != idg_vars[0, i]:
                return False
    return True


@njit(cache=_CACHE, error_model="numpy")
def _idgmm_log_terms_shared(covs, lw, means_obs, idg_means, idg_vars, ellc):
    """``ellc[w, k] = log N(mu_w; mu_k^O, Sigma_w + Sigma_k^OO) + lw[k]`` when the IDGMM
    components differ only in ``s`` (dim 0), with one factorization per component.

    Ordered (task dims, s), the convolved covariance ``[[A, c], [c^T, S_ss + v_w]]`` has the
    task block ``A = Sigma^TT + diag(v^T)`` and the cross terms ``c`` common to all ``w``: with
    ``A = L_t L_t^T``, ``l = L_t^-1 c`` and ``z_t = L_t^-1 (mu^T - mu_k^T)``, the last
    Cholesky entry is ``r_w = sqrt(S_ss + v_w - |l|^2)`` and the whitened ``s`` residual
    ``(mu_w^s - mu_k^s - l.z_t) / r_w``, so the quadratic form is ``|z_t|^2 + z_s^2`` and the
    log-determinant ``log det A + 2 log r_w`` (both do not depend on the order of the dims).
    Returns False if a convolved covariance is not positive definite.
    """
    MK = covs.shape[0]
    W, Do = idg_means.shape[0], idg_means.shape[1]
    f = Do - 1
    A = np.empty((f, f))
    Lt = np.empty((f, f))
    lv = np.empty(f)
    zt = np.empty(f)
    for k in range(MK):
        for i in range(f):
            for j in range(f):
                A[i, j] = covs[k, 1 + i, 1 + j]
            A[i, i] += idg_vars[0, 1 + i]
        if not _chol(A, Lt):
            return False
        qt = 0.0
        ll = 0.0
        lz = 0.0
        logdet = 0.0
        for i in range(f):
            a = covs[k, 1 + i, 0]
            b = idg_means[0, 1 + i] - means_obs[k, 1 + i]
            for j in range(i):
                a -= Lt[i, j] * lv[j]
                b -= Lt[i, j] * zt[j]
            lv[i] = a / Lt[i, i]
            zt[i] = b / Lt[i, i]
            qt += zt[i] * zt[i]
            ll += lv[i] * lv[i]
            lz += lv[i] * zt[i]
            logdet += 2.0 * math.log(Lt[i, i])
        for w in range(W):
            r2 = covs[k, 0, 0] + idg_vars[w, 0] - ll
            if not r2 > 0.0:
                return False
            zs = (idg_means[w, 0] - means_obs[k, 0] - lz) / math.sqrt(r2)
            ellc[w, k] = -0.5 * (qt + zs * zs + logdet + math.log(r2) + Do * LOG_2PI) + lw[k]
    return True


@njit(cache=_CACHE, error_model="numpy")
def _shared_sd(d, mean_obs, idg_means, idg_vars, Sd):
    """``S_d = sum_w d_w (diag(v_w) + delta_w delta_w^T)`` into ``Sd`` (Do, Do) when the IDGMM
    components differ only in ``s``: with ``delta_w = (e_w, c)`` (``c`` the same for all ``w``)
    it needs three sums over ``w``: ``sum d``, ``sum d e`` and ``sum d (v^s_w + e^2)``. Returns
    ``sum d``."""
    Do = Sd.shape[0]
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    for w in range(d.shape[0]):
        e = idg_means[w, 0] - mean_obs[0]
        s0 += d[w]
        s1 += d[w] * e
        s2 += d[w] * (idg_vars[w, 0] + e * e)
    Sd[0, 0] = s2
    for i in range(1, Do):
        ci = idg_means[0, i] - mean_obs[i]
        Sd[i, 0] = Sd[0, i] = ci * s1
        for j in range(1, i + 1):
            v = s0 * ci * (idg_means[0, j] - mean_obs[j])
            if i == j:
                v += s0 * idg_vars[0, i]
            Sd[i, j] = Sd[j, i] = v
    return s0


@njit(cache=_CACHE, error_model="numpy")
def _idgmm_scatter(covs, L, lw, G, means_obs, idg_means, idg_vars, log_piN, beta,  # noqa: C901
                   scatter, total):
    """Incomplete-data E-step and the corrected A blocks of one DOF (docs/method.rst §4.4).

    Adds ``sum_w A_w`` to the lower triangle of ``scatter`` (MK, D, D) and ``sum_w d_w`` to
    ``total`` (MK,); ``L`` are the Cholesky factors of ``covs`` (the observed dims lead).
    Returns False if an IDGMM-convolved covariance is not positive definite. With three or more
    observed dims whose IDGMM components differ only in ``s`` (:func:`tpdmp.core.mixture.build_idgmm`
    with two task dims, or one and an observed goal) the log-densities take one factorization
    per component (:func:`_idgmm_log_terms_shared`) and ``S_d`` three sums over ``w``
    (:func:`_shared_sd`, not the (MK, W, Do*Do) matrices ``G``); with ``s`` and one task dim
    (the paper's setting) both keep the general computation, so those fits are unchanged to
    the bit.
    """
    MK, D = covs.shape[0], covs.shape[1]
    W, Do = idg_means.shape[0], idg_means.shape[1]
    Du = D - Do
    Lc = np.empty((Do, Do))
    Sc = np.empty((Do, Do))
    zc = np.empty(Do)
    ellc = np.empty((W, MK))
    e = np.empty(MK)
    Bm = np.empty((Du, Do))
    X = np.empty((Do, Du))
    Ct = np.empty((Du, Du))
    Sd = np.empty((Do, Do))
    Auo = np.empty((Du, Do))
    # E-step, incomplete data: log N(mu_w; mu_k^O, Sigma_w + Sigma_k^OO) + log weight
    shared = Do >= 3 and _task_rows_constant(idg_means, idg_vars)
    if shared:
        if not _idgmm_log_terms_shared(covs, lw, means_obs, idg_means, idg_vars, ellc):
            return False
    else:
        for k in range(MK):
            for w in range(W):
                for i in range(Do):
                    for j in range(Do):
                        Sc[i, j] = covs[k, i, j]
                    Sc[i, i] += idg_vars[w, i]
                if not _chol(Sc, Lc):
                    return False
                q = 0.0
                logdet = 0.0
                for i in range(Do):
                    s = idg_means[w, i] - means_obs[k, i]
                    for j in range(i):
                        s -= Lc[i, j] * zc[j]
                    zc[i] = s / Lc[i, i]
                    q += zc[i] * zc[i]
                    logdet += 2.0 * math.log(Lc[i, i])
                ellc[w, k] = -0.5 * (q + logdet + Do * LOG_2PI) + lw[k]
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
            e[k] = math.exp(v if v > LOG_TINY else LOG_TINY)
            se += e[k]
        scale = math.exp(log_piN[w]) / se
        for k in range(MK):
            ellc[w, k] = e[k] * scale  # now d_{w,k}
    for k in range(MK):
        # S_d = sum_w d_w G_w, d_sum = sum_w d_w
        if shared:
            dsum = _shared_sd(ellc[:, k], means_obs[k], idg_means, idg_vars, Sd)
        else:
            dsum = 0.0
            for i in range(Do):
                for j in range(Do):
                    Sd[i, j] = 0.0
            for w in range(W):
                dw = ellc[w, k]
                dsum += dw
                for i in range(Do):
                    for j in range(Do):
                        Sd[i, j] += dw * G[k, w, i * Do + j]
        # Bm = S_uo S_oo^-1 with chol(S_oo) the leading block of L[k]
        for u in range(Du):
            for i in range(Do):  # forward: L y = S_ou[:, u]
                s = covs[k, i, Do + u]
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
                s = covs[k, Do + u, Do + v]
                for i in range(Do):
                    s -= Bm[u, i] * covs[k, i, Do + v]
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
    return True


@njit(cache=_CACHE, error_model="numpy")
def _m_step(covs, scatter, total, K, eps, n_data, denom, new, new_log_phi):
    """Covariances (symmetric, eigenvalue floor; a component without responsibility keeps its
    own) and the exactly normalized ``log phi`` of one DOF."""
    MK, D = covs.shape[0], covs.shape[1]
    M = new_log_phi.shape[0]
    Sf = np.empty((D, D))
    Lf = np.empty((3, D, D))
    for k in range(MK):
        if total[k] < DEAD * n_data:  # no responsibility: keep the covariance
            new[k] = covs[k]
            continue
        t = total[k] if total[k] > FLOOR else FLOOR
        for i in range(D):
            for j in range(i + 1):
                v = scatter[k, i, j] / t
                Sf[i, j] = v
                Sf[j, i] = v
        _floor(Sf, Lf, eps)
        new[k] = Sf
    mx = -np.inf
    for m in range(M):
        s = 0.0
        for k in range(m * K, (m + 1) * K):
            s += total[k]
        v = math.log(s if s > FLOOR else FLOOR) - math.log(denom)
        new_log_phi[m] = v
        if v > mx:
            mx = v
    s = 0.0
    for m in range(M):
        s += math.exp(new_log_phi[m] - mx)
    lse = mx + math.log(s)
    for m in range(M):
        new_log_phi[m] -= lse


@njit(cache=_CACHE, error_model="numpy")
def _daem_member(s, F, mids, means, G, means_obs, idg_means, idg_vars, log_piN, log_pi,
                 log_phi, covs, beta, eps, n_data, denom, use_idgmm, new, new_log_phi):
    """One DAEM iteration of one DOF (arguments as :func:`daem_iteration` without the DOF
    axis); returns ``(mean annealed objective, status)``."""
    MK, D = means.shape[0], means.shape[1]
    M = log_phi.shape[0]
    K = MK // M
    G_n = F.shape[0]
    L = np.empty((MK, D, D))
    rdiag = np.empty((MK, D))
    lw = np.empty(MK)
    ms = np.empty(MK)
    mF = np.empty(MK)
    Ak = np.empty(MK)
    alk = np.empty(MK)
    rF = np.empty(MK)
    H = np.empty((G_n, MK))
    Gm = np.empty((G_n, MK))
    Cc = np.empty((G_n, MK))
    av = np.empty(D)
    bv = np.empty(D)
    for k in range(MK):
        logdet = _factor(covs[k], L[k], rdiag[k])
        if math.isnan(logdet):
            return 0.0, 1
        lw[k] = log_phi[k // K] + log_pi[k]
        ck = lw[k] - 0.5 * (logdet + D * LOG_2PI)
        Ak[k], alk[k] = _pair_terms(L[k], rdiag[k], means[k], mids, av, bv, H[:, k], Gm[:, k],
                                    Cc[:, k], ck)
        ms[k] = means[k, 0]
        mF[k] = means[k, D - 1]
        rF[k] = rdiag[k, D - 1]
    mom = np.zeros((G_n, MK, 6))
    obj = _complete_moments(s, F, beta, ms, mF, Ak, alk, rF, H, Gm, Cc, mom)
    scatter = np.zeros((MK, D, D))
    total = np.zeros(MK)
    for k in range(MK):
        total[k] = _moment_scatter(mom[:, k], mids, means[k], scatter[k])
    if use_idgmm and not _idgmm_scatter(covs, L, lw, G, means_obs, idg_means, idg_vars, log_piN,
                                        beta, scatter, total):
        return 0.0, 2
    _m_step(covs, scatter, total, K, eps, n_data, denom, new, new_log_phi)
    return obj / (F.shape[0] * F.shape[1]), 0


@njit(cache=_CACHE, error_model="numpy", nogil=True)
def daem_iteration(s, F, mids, means, G, means_obs, idg_means, idg_vars, log_piN, log_pi,
                   log_phi, covs, beta, eps, n_data, denom, use_idgmm):
    """One DAEM EM iteration for all DOFs; the computation of
    :meth:`tpdmp.core.mixture._DAEMKernel.iterate` without storing any residual.

    The complete data come in groups (the demonstrations) whose task-like dims (all but the
    first, ``s``, and the last, ``F``) are constant: point ``t`` of group ``o`` of DOF ``b`` is
    ``(s[b, o, t], mids[b, o], F[b, o, t])``. The E-step then needs, per point and component,
    only a quadratic in ``(s - mu_s, F - mu_F)`` (:func:`_pair_terms`, the same work for any
    number of task dims) and the M-step six weighted moments per group and component
    (:func:`_complete_moments`, :func:`_moment_scatter`).

    Parameters
    ----------
    s, F : (B, G, n); mids : (B, G, D - 2); means : (B, MK, D)
    G : (B, MK, W, Do*Do) ``diag(var_w) + delta delta^T``
    means_obs : (B, MK, Do); idg_means, idg_vars : (B, W, Do); log_piN : (W,)
    log_pi : (B, MK); log_phi : (B, M); covs : (B, MK, D, D)
    beta, eps, n_data, denom : float; use_idgmm : bool

    Returns
    -------
    new_covs (B, MK, D, D), new_log_phi (B, M), ll (B,), status (0 ok, 1 mixture covariance
    not positive definite, 2 IDGMM-convolved covariance not positive definite)
    """
    B, MK, D = means.shape
    M = log_phi.shape[1]
    new = np.empty((B, MK, D, D))
    new_log_phi = np.empty((B, M))
    ll = np.zeros(B)
    for b in range(B):
        ll[b], status = _daem_member(s[b], F[b], mids[b], means[b], G[b], means_obs[b],
                                     idg_means[b], idg_vars[b], log_piN, log_pi[b], log_phi[b],
                                     covs[b], beta, eps, n_data, denom, use_idgmm, new[b],
                                     new_log_phi[b])
        if status:
            return new, new_log_phi, ll, status
    return new, new_log_phi, ll, 0


@njit(cache=_CACHE, error_model="numpy")
def change_statistic(old_log_phi, new_log_phi, old_covs, new_covs):
    """:func:`tpdmp.core.mixture.change` of flattened arrays: (P,) log-phi and (C, D, D) covariances."""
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


@njit(cache=_CACHE, error_model="numpy")
def _gmm_e_step(X, c, means, L, rdiag, resp, first, last):  # noqa: C901
    """E-step of one GMM: responsibilities into ``resp`` (K, n), which must be zero on entry
    (only the non-zero ones, above ``e^_SKIP`` of a point's largest, are written);
    ``first[k]``/``last[k]`` the first and last point with a non-zero one. Returns
    ``sum_i log p(x_i)``. With ``D == 2`` the whitened distance is written out (the operations
    of :func:`_sq_whitened` in the same order) on per-chunk copies of the candidates' constants.

    The pairs evaluated are exactly those that can pass the cut: on a chunk of points with
    ``x_0`` in ``[lo, hi]``, ``log N_k(x) + log w_k <= U_k = c_k - (u r_0)^2 / 2`` (``u`` the
    distance of ``mu_k0`` to ``[lo, hi]``, ``r_0 = 1 / L_00``; the other whitened coordinates
    only lower it), and every point's largest term is at least ``lam``, the smallest over the
    chunk of the exact term of the component with the largest bound. A component with
    ``U_k < lam + _SKIP`` gets a zero responsibility at every point of the chunk, as in the
    full computation, so the result is the same to the last bit (zeros add nothing).
    """
    n, D = X.shape
    K = c.shape[0]
    U = np.empty(K)
    cand = np.empty(K, dtype=np.int64)
    lp = np.empty(K)
    z = np.empty(D)
    dv = np.empty(D)
    P2 = np.empty((6, K))
    first[:] = n
    last[:] = -1
    acc = 0.0
    for i0 in range(0, n, _CHUNK):
        i1 = min(n, i0 + _CHUNK)
        lo = X[i0, 0]
        hi = lo
        for i in range(i0 + 1, i1):
            lo = min(lo, X[i, 0])
            hi = max(hi, X[i, 0])
        best = -np.inf
        kb = 0
        for k in range(K):
            m0 = means[k, 0]
            u = (lo - m0 if m0 < lo else (m0 - hi if m0 > hi else 0.0)) * rdiag[k, 0]
            v = c[k] - 0.5 * u * u
            U[k] = v
            if v > best:
                best = v
                kb = k
        lam = np.inf
        for i in range(i0, i1):
            for a in range(D):
                dv[a] = X[i, a] - means[kb, a]
            lam = min(lam, c[kb] - 0.5 * _sq_whitened(L[kb], rdiag[kb], dv, z))
        nc = _candidates(U, lam + _SKIP, K, cand)
        if D == 2:
            for j in range(nc):
                k = cand[j]
                P2[0, j] = means[k, 0]
                P2[1, j] = rdiag[k, 0]
                P2[2, j] = means[k, 1]
                P2[3, j] = L[k, 1, 0]
                P2[4, j] = rdiag[k, 1]
                P2[5, j] = c[k]
        for i in range(i0, i1):
            mx = -np.inf
            if D == 2:  # the (s, F) GMMs
                x0 = X[i, 0]
                x1 = X[i, 1]
                for j in range(nc):
                    z0 = (x0 - P2[0, j]) * P2[1, j]
                    z1 = ((x1 - P2[2, j]) - P2[3, j] * z0) * P2[4, j]
                    lp[j] = P2[5, j] - 0.5 * (z0 * z0 + z1 * z1)
            else:
                for j in range(nc):
                    k = cand[j]
                    for a in range(D):
                        dv[a] = X[i, a] - means[k, a]
                    lp[j] = c[k] - 0.5 * _sq_whitened(L[k], rdiag[k], dv, z)
            for j in range(nc):
                v = lp[j]
                if v > mx:
                    mx = v
            se = 0.0
            for j in range(nc):
                v = lp[j] - mx
                r = math.exp(v) if v > _SKIP else 0.0  # < e^-80 of the largest: no effect
                lp[j] = r
                se += r
            acc += math.log(se) + mx
            inv = 1.0 / se
            for j in range(nc):
                if lp[j] != 0.0:
                    k = cand[j]
                    resp[k, i] = lp[j] * inv
                    if first[k] == n:
                        first[k] = i
                    last[k] = i
    return acc


@njit(cache=_CACHE, error_model="numpy", nogil=True)
def gmm_em_iteration(X, weights, means, covs, eps):  # noqa: C901
    """One EM iteration of :func:`tpdmp.core.gmm.fit_em` for a batch of full-covariance GMMs.

    Parameters
    ----------
    X : (P, n, D); weights : (P, K); means : (P, K, D); covs : (P, K, D, D); eps : float

    Returns
    -------
    new_weights (P, K), new_means (P, K, D), new_covs (P, K, D, D), ll (P,) the mean
    log-likelihood *before* the update (as :func:`tpdmp.core.gmm.e_step`), status (0 ok, 1 a
    covariance is not positive definite). A component with ``n_k < DEAD n`` keeps its mean and
    covariance and its weight is floored at ``FLOOR`` (``tpdmp.core._numerics``, as in ``fit_em``).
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
    z = np.empty(D)
    resp = np.zeros((K, n))
    first = np.empty(K, dtype=np.int64)
    last = np.empty(K, dtype=np.int64)
    nk = np.empty(K)
    msum = np.empty((K, D))
    Sf = np.empty((D, D))
    Lf = np.empty((3, D, D))
    for p in range(P):
        for k in range(K):
            logdet = _factor(covs[p, k], L[k], rdiag[k])
            if math.isnan(logdet):
                return new_w, new_m, new_c, ll, 1
            w = weights[p, k]
            c[k] = (math.log(w) if w > 0.0 else -np.inf) - 0.5 * (logdet + D * LOG_2PI)
        acc = _gmm_e_step(X[p], c, means[p], L, rdiag, resp, first, last)
        ll[p] = acc / n
        tot = 0.0
        for k in range(K):
            s = 0.0
            for a in range(D):
                msum[k, a] = 0.0
            for i in range(first[k], last[k] + 1):  # the other responsibilities are zero
                r = resp[k, i]
                s += r
                for a in range(D):
                    msum[k, a] += r * X[p, i, a]
            nk[k] = s
            tot += s
        any_dead = False
        for k in range(K):
            dead = nk[k] < DEAD * n
            any_dead = any_dead or dead
            new_w[p, k] = nk[k] / tot
            if dead:
                new_m[p, k] = means[p, k]
                new_c[p, k] = covs[p, k]
                continue
            safe = nk[k] if nk[k] > FLOOR else FLOOR
            for a in range(D):
                new_m[p, k, a] = msum[k, a] / safe
            for a in range(D):
                for b in range(a + 1):
                    Sf[a, b] = 0.0
            for i in range(first[k], last[k] + 1):
                r = resp[k, i]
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
        for k in range(K):  # zero again for the next member
            resp[k, first[k]:last[k] + 1] = 0.0
        if any_dead:
            s = 0.0
            for k in range(K):
                if new_w[p, k] < FLOOR:
                    new_w[p, k] = FLOOR
                s += new_w[p, k]
            for k in range(K):
                new_w[p, k] /= s
    return new_w, new_m, new_c, ll, 0


# ----------------------------------------------------------------------------------------------
# GMR of tpdmp.core.gmm.GMM (predict / condition)
# ----------------------------------------------------------------------------------------------


@njit(cache=_CACHE, error_model="numpy")
def _row_weights(x, c, mean_in, L, rdiag, h, d, z):
    """Unnormalized posterior weights ``h_k = exp(l_k - max_j l_j)`` of one query ``x`` (Di,)
    into ``h`` (K,), ``l_k = c_k - |L_k^-1 (x - mu_k)|^2 / 2``; returns ``sum_k h_k``."""
    K, Di = mean_in.shape
    top = -np.inf
    for k in range(K):
        for j in range(Di):
            d[j] = x[j] - mean_in[k, j]
        v = c[k] - 0.5 * _sq_whitened(L[k], rdiag[k], d, z)
        h[k] = v
        if v > top:
            top = v
    tot = 0.0
    for k in range(K):
        v = math.exp(h[k] - top)
        h[k] = v
        tot += v
    return tot


@njit(cache=_CACHE, error_model="numpy")
def _component_mean(x, k, mean_in, mean_out, reg, out):
    """``mu^O_k + R_k (x - mu^I_k)`` into ``out`` (Do,)."""
    Do, Di = reg.shape[1], reg.shape[2]
    for o in range(Do):
        s = mean_out[k, o]
        for j in range(Di):
            s += reg[k, o, j] * (x[j] - mean_in[k, j])
        out[o] = s


#: query rows per block of :func:`gmr_rows` (scratch O(K Do _GMR_BLOCK))
_GMR_BLOCK = 64
#: :func:`_exp_block` gives 0 at and below this (``e^-708 < 3.4e-308``, near the smallest
#: normal double; the factor ``2^k`` below stays a normal number above it)
_EXP_MIN = -708.0
_LOG2E = 1.4426950408889634
_LN2_HI = 0.6931471803691238  # ln 2 to 32 bits: k _LN2_HI is exact for |k| < 2^20
_LN2_LO = 1.9082149292705877e-10  # ln 2 - _LN2_HI
_SHIFT = 6755399441055744.0  # 1.5 2^52: v + _SHIFT rounds v to an integer in the low bits
_SHIFT_BITS = int(np.array(_SHIFT).view(np.int64))
_E2, _E3, _E4, _E5, _E6, _E7, _E8, _E9, _E10, _E11, _E12, _E13 = (
    1.0 / math.factorial(j) for j in range(2, 14))


@njit(cache=_CACHE, error_model="numpy")
def _exp_block(lp, top, nb, vb, tb, tbi, sbi, sbf):
    """``lp[i] <- exp(lp[i] - top[i])`` for ``i < nb``, in loops that vectorize (``math.exp``
    is a scalar library call, ~80 % of :func:`gmr_rows` with it); 0 at or below
    :data:`_EXP_MIN`. ``vb``, ``tb``, ``sbi`` are scratch of length ``>= nb``, ``tbi`` and
    ``sbf`` views of ``tb`` and ``sbi`` as int64 and float64.

    ``exp(v) = 2^k exp(r)``, ``k = round(v / ln 2)`` (by adding :data:`_SHIFT`),
    ``r = v - k ln 2`` (two-part ``ln 2``, ``|r| <= 0.347``), ``exp(r)`` by its Taylor
    polynomial of degree 13 in Horner form (truncation ``< 0.347^14 / 14! < 5e-18``), and
    ``2^k`` built from its exponent bits. Within 2 ulps of the exact exp on ``(-708, 0]``
    (measured 1.12; numpy.exp itself is 0.68 ulp off on numpy 2.4, 1.49 on numpy 1.24;
    tests/test_fastpaths.py).
    """
    for i in range(nb):
        v = max(lp[i] - top[i], _EXP_MIN)
        vb[i] = v
        tb[i] = v * _LOG2E + _SHIFT
    for i in range(nb):
        sbi[i] = (tbi[i] - _SHIFT_BITS + 1023) << 52  # the bits of 2^k
    for i in range(nb):
        kf = tb[i] - _SHIFT
        r = (vb[i] - kf * _LN2_HI) - kf * _LN2_LO
        p = _E13 * r + _E12
        p = p * r + _E11
        p = p * r + _E10
        p = p * r + _E9
        p = p * r + _E8
        p = p * r + _E7
        p = p * r + _E6
        p = p * r + _E5
        p = p * r + _E4
        p = p * r + _E3
        p = p * r + _E2
        p = p * r + 1.0
        p = p * r + 1.0
        lp[i] = p * sbf[i] if lp[i] - top[i] > _EXP_MIN else 0.0


@njit(cache=_CACHE, error_model="numpy", nogil=True)
def gmr_rows(X, c, mean_in, L, mean_out, reg, cond_cov, mean, cov):  # noqa: C901
    """GMR ``E[x_O | x_I]`` (and ``Cov``) of one GMM at the rows of ``X``, as
    :func:`tpdmp.core.gmm.gmr` (equal to rounding).

    Parameters
    ----------
    X : (n, Di) queries; c : (K,) ``log w_k - log det(Sigma_k^II) / 2 - Di log(2 pi) / 2``;
    mean_in : (K, Di); L : (K, Di, Di) Cholesky factors of ``Sigma^II``; mean_out : (K, Do);
    reg : (K, Do, Di) ``Sigma^OI (Sigma^II)^-1``; cond_cov : (K, Do, Do) Schur complements;
    mean : (n, Do) output; cov : (n, Do, Do) output, or shape (0, Do, Do) for no covariance.

    Rows are processed in blocks of :data:`_GMR_BLOCK`, component by component, with the loops
    over the rows of a block innermost (they vectorize); every row goes through the same
    operations whatever the block, so its result does not depend on the other rows. Per row:
    ``l_k = c_k - |z_k|^2 / 2`` with ``z_k = L_k^-1 (x - mu^I_k)`` by forward substitution,
    ``h_k = exp(l_k - max_j l_j)`` by :func:`_exp_block` (0 more than 708 below the largest:
    such a weight, < 3.4e-308 of the largest, changes nothing above rounding),
    ``E = sum_k h_k m_k / sum_k h_k`` with ``m_k = mu^O_k + R_k (x - mu^I_k)``, and
    ``Cov = sum_k (h_k S_k + (h_k (m_k - E)) (m_k - E)^T) / sum_k h_k``. Memory: O(K Do _GMR_BLOCK)
    scratch besides the outputs, for any ``n``.
    """
    n, Di = X.shape
    K = c.shape[0]
    Do = mean_out.shape[1]
    want_cov = cov.shape[0] == n and n > 0
    BLK = _GMR_BLOCK
    rdiag = np.empty((K, Di))
    for k in range(K):
        for j in range(Di):
            rdiag[k, j] = 1.0 / L[k, j, j]
    xb = np.empty((Di, BLK))
    zb = np.empty((Di, BLK))
    lp = np.empty((K, BLK))
    top = np.empty(BLK)
    tot = np.empty(BLK)
    q = np.empty(BLK)
    mv = np.empty(BLK)
    acc = np.empty((Do, BLK))
    mk = np.empty((K, Do, BLK)) if want_cov else np.empty((0, Do, BLK))
    vb = np.empty(BLK)
    tb = np.empty(BLK)
    tbi = tb.view(np.int64)
    sbi = np.empty(BLK, dtype=np.int64)
    sbf = sbi.view(np.float64)
    for i0 in range(0, n, BLK):
        nb = min(BLK, n - i0)
        for j in range(Di):
            for i in range(nb):
                xb[j, i] = X[i0 + i, j]
        for i in range(nb):
            top[i] = -np.inf
        for k in range(K):  # log-weights l_k of the block's rows
            for i in range(nb):
                q[i] = 0.0
            for j in range(Di):
                mu = mean_in[k, j]
                r = rdiag[k, j]
                for i in range(nb):
                    zb[j, i] = xb[j, i] - mu
                for m in range(j):
                    a = L[k, j, m]
                    for i in range(nb):
                        zb[j, i] -= a * zb[m, i]
                for i in range(nb):
                    v = zb[j, i] * r
                    zb[j, i] = v
                    q[i] += v * v
            ck = c[k]
            for i in range(nb):
                v = ck - 0.5 * q[i]
                lp[k, i] = v
                top[i] = max(top[i], v)
        for i in range(nb):
            tot[i] = 0.0
        for o in range(Do):
            for i in range(nb):
                acc[o, i] = 0.0
        for k in range(K):  # weights and the weighted conditional means
            _exp_block(lp[k], top, nb, vb, tb, tbi, sbi, sbf)
            for i in range(nb):
                tot[i] += lp[k, i]
            for o in range(Do):
                for i in range(nb):
                    mv[i] = mean_out[k, o]
                for j in range(Di):
                    a = reg[k, o, j]
                    mu = mean_in[k, j]
                    for i in range(nb):
                        mv[i] += a * (xb[j, i] - mu)
                for i in range(nb):
                    acc[o, i] += lp[k, i] * mv[i]
                if want_cov:
                    for i in range(nb):
                        mk[k, o, i] = mv[i]
        for o in range(Do):
            for i in range(nb):
                acc[o, i] /= tot[i]
                mean[i0 + i, o] = acc[o, i]
        if not want_cov:
            continue
        for o in range(Do):
            for e in range(o + 1):
                for i in range(nb):
                    q[i] = 0.0
                for k in range(K):
                    s_oe = cond_cov[k, o, e]
                    for i in range(nb):  # (h dev_o) dev_e: 0 for a zero weight, however far
                        h = lp[k, i]
                        q[i] += h * s_oe + (h * (mk[k, o, i] - acc[o, i])) * (mk[k, e, i] - acc[e, i])
                for i in range(nb):
                    v = q[i] / tot[i]
                    cov[i0 + i, o, e] = v
                    cov[i0 + i, e, o] = v


@njit(cache=_CACHE, error_model="numpy")
def gmr_components(x, c, mean_in, L, mean_out, reg, h, mk):
    """Posterior weights ``h`` (K,) (normalized) and conditional means ``mk`` (K, Do) of every
    component at one query ``x`` (Di,): the conditional GMM of :func:`tpdmp.core.gmm.condition`
    (arguments as :func:`gmr_rows`)."""
    K, Di = mean_in.shape
    rdiag = np.empty((K, Di))
    for k in range(K):
        for j in range(Di):
            rdiag[k, j] = 1.0 / L[k, j, j]
    tot = _row_weights(x, c, mean_in, L, rdiag, h, np.empty(Di), np.empty(Di))
    for k in range(K):
        h[k] /= tot
        _component_mean(x, k, mean_in, mean_out, reg, mk[k])



# -- the step's forcing term and the terminal weights' grid sum (tpdmp.forcing._term) ---------------
@njit(cache=_CACHE, error_model="numpy")
def _mixture_point(s, z, xr, pairs, Q, B, phi, Y, h, scratch, si, num, den, off):
    """Direct GMR sums of one query ``(s, z)``: ``num[off + b] = sum_k h_k m_k``,
    ``den[off + b] = sum_k h_k`` per DOF, the quadratic form of
    :func:`tpdmp.forcing._predict.gmr_quadratic_list`: ``Y = phi Q`` (features ``phi``), weights
    ``h_k = exp(max(Y_k, LOG_TINY))`` (shift ``c_max``) by the exp of :func:`_exp_block`
    (exact to 2 ulps there). Returns False if a log-weight exceeds 700 (rounding of extreme
    task values; the reference overflows there). ``phi`` (n_feat,), ``Y`` (3 B K,), ``h``
    (B K,), ``scratch`` (4, B K) (``_exp_block``'s ``top`` = 0, ``vb``, ``tb`` and ``sbf``)
    and ``si`` (``scratch[3]`` as int64) are scratch."""
    Di = xr.shape[0]
    phi[0] = 1.0
    phi[1] = s - xr[0]
    for j in range(1, Di):
        phi[1 + j] = z[j - 1] - xr[j]
    for p in range(pairs.shape[0]):
        phi[1 + Di + p] = phi[1 + pairs[p, 0]] * phi[1 + pairs[p, 1]]
    n_col = Q.shape[1]
    for c in range(n_col):
        Y[c] = 0.0
    for f in range(phi.shape[0]):  # rows of Q: contiguous, the loop over columns vectorizes
        pf = phi[f]
        for c in range(n_col):
            Y[c] += pf * Q[f, c]
    cut = h.shape[0]
    top = -np.inf
    for c in range(cut):
        v = max(Y[c], LOG_TINY)
        h[c] = v
        top = max(top, v)
    if not top <= 700.0:
        return False
    tb = scratch[2]
    _exp_block(h, scratch[0], cut, scratch[1], tb, tb.view(np.int64), si, scratch[3])
    K = cut // B
    for b in range(B):
        sn = 0.0
        sd = 0.0
        for k in range(K):
            c = b * K + k
            sn += h[c] * Y[cut + 2 * c]
            sd += h[c]
        num[off + b] = sn
        den[off + b] = sd
    return True


@njit(cache=_CACHE, error_model="numpy")
def _partition_weights(z, uniq, group, count, w):
    """:func:`tpdmp.forcing._prior.partition_point` of ``z`` (D_T,) into ``w`` (M,) (the same formulas:
    hat functions in one task dim, inverse squared distances in several)."""
    U, D = uniq.shape
    wu = np.zeros(U)
    if U == 1:
        wu[0] = 1.0
    elif D == 1:
        x = z[0]
        if x <= uniq[0, 0]:
            wu[0] = 1.0
        elif x >= uniq[U - 1, 0]:
            wu[U - 1] = 1.0
        else:
            j = 0
            while uniq[j + 1, 0] <= x:  # uniq[j] <= x < uniq[j + 1]
                j += 1
            lo = uniq[j, 0]
            dx = uniq[j + 1, 0] - lo
            wu[j] = (-1.0 / dx) * (x - lo) + 1.0
            wu[j + 1] = (1.0 / dx) * (x - lo) + 0.0
    else:
        hit = False
        for u in range(U):
            d2 = 0.0
            for j in range(D):
                e = z[j] - uniq[u, j]
                d2 += e * e
            wu[u] = d2
            hit = hit or d2 <= 1e-24
        total = 0.0
        for u in range(U):
            wu[u] = (1.0 if wu[u] <= 1e-24 else 0.0) if hit else 1.0 / wu[u]
            total += wu[u]
        for u in range(U):
            wu[u] /= total
    for o in range(group.shape[0]):
        w[o] = wu[group[o]] / count[group[o]]


@njit(cache=_CACHE, error_model="numpy")
def point_forcing(s0, s1, T, task, xr, pairs, Q, table, dofs, uniq, group, count, flags, rate,
                  out):  # noqa: C901
    """Forcing term of one control period into ``out`` (2, B), as
    :meth:`tpdmp.forcing._term.ForcingTerm.point` (equal to rounding; its NumPy reference is
    :func:`tpdmp.forcing._term._point_forcing`): ``sigma_F GMR_r(s, z) + coef . table`` at the phases
    ``s0, s1`` and ``z = (T - center) / scale``, and beyond the demonstrated box (``clip``) the
    blend with the box's nearest point. Returns False, ``out`` unspecified, where a weight sum
    is below :data:`tpdmp.core._numerics.QUAD_MIN_SUM` (far from every component: the caller takes
    the reference, with the exact per-query shift).

    ``task`` (4, D_T): center, scale, box low, box high; ``xr``, ``pairs``, ``Q``:
    :class:`tpdmp.forcing._predict.DirectFactors`; ``table`` (n_steps, 1 + D_T + M, B); ``dofs``
    (3, B): forcing scale, blend weight, blend weight == 1 (1.0 / 0.0); ``uniq``, ``group``,
    ``count``: :func:`tpdmp.forcing._prior.partition_nodes`; ``flags``: (last grid index, clip,
    tables, correction); ``rate``: ``(n_steps - 1) / alpha_s``.
    """
    D = T.shape[0]
    B = out.shape[1]
    K = Q.shape[1] // (3 * B)
    last, clip, tables, correction = flags[0], flags[1], flags[2], flags[3]
    M = group.shape[0]
    zs = np.empty((2, D))
    n_pts = 1
    outside = False
    for j in range(D):
        v = (T[j] - task[0, j]) / task[1, j]
        zs[0, j] = v
        c = min(max(v, task[2, j]), task[3, j])
        zs[1, j] = c
        outside = outside or c != v
    if clip and outside:
        n_pts = 2
    j0 = min(max(-math.log(max(s0, TINY)) * rate, 0.0), float(last))
    j1 = min(max(-math.log(max(s1, TINY)) * rate, 0.0), float(last))
    i0, i1 = min(int(j0), last - 1), min(int(j1), last - 1)
    f0, f1 = j0 - i0, j1 - i1
    g0, g1 = 1.0 - f0, 1.0 - f1
    phi = np.empty(Q.shape[0])
    Y = np.empty(Q.shape[1])
    h = np.empty(B * K)
    scratch = np.zeros((4, B * K))  # _exp_block's top (0), vb, tb and the bits of 2^k
    si = scratch[3].view(np.int64)
    num = np.empty(2 * B)
    den = np.empty(2 * B)
    coef = np.zeros(1 + D + M)
    vals = np.empty((2, 2, B))
    for q in range(n_pts):
        z = zs[q]
        if not (_mixture_point(s0, z, xr, pairs, Q, B, phi, Y, h, scratch, si, num, den, 0)
                and _mixture_point(s1, z, xr, pairs, Q, B, phi, Y, h, scratch, si, num, den, B)):
            return False
        for i in range(2 * B):
            if not den[i] >= QUAD_MIN_SUM:
                return False
        if tables:
            coef[0] = 1.0
            for j in range(D):
                coef[1 + j] = z[j]
            if correction:
                _partition_weights(z, uniq, group, count, coef[1 + D :])
        for b in range(B):
            c = dofs[0, b]
            v0 = num[b] / den[b] * c
            v1 = num[B + b] / den[B + b] * c
            if tables:
                t00 = 0.0
                t01 = 0.0
                t10 = 0.0
                t11 = 0.0
                for p in range(coef.shape[0]):
                    cp = coef[p]
                    t00 += cp * table[i0, p, b]
                    t01 += cp * table[i0 + 1, p, b]
                    t10 += cp * table[i1, p, b]
                    t11 += cp * table[i1 + 1, p, b]
                v0 += t00 * g0 + t01 * f0
                v1 += t10 * g1 + t11 * f1
            vals[q, 0, b] = v0
            vals[q, 1, b] = v1
    for r in range(2):
        for b in range(B):
            v = vals[0, r, b]
            if n_pts == 2 and dofs[2, b] == 0.0:
                vc = vals[1, r, b]
                v = vc + dofs[1, b] * (v - vc)
            out[r, b] = v
    return True


if _PREVIOUS_CACHE_DIR is not None:  # every kernel above has its cache directory: restore
    _numba_config.CACHE_DIR = _PREVIOUS_CACHE_DIR  # type: ignore[attr-defined]
