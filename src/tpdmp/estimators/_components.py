r"""Per-demonstration GMMs of :class:`tpdmp.TPDMP` and the choice of ``K`` and ``W`` from the data.

Pure functions behind step 2 of the estimator's pipeline (paper Sects. 2.2, 6): one GMM over
``(s, F)`` per demonstration and DOF, all fitted in one batched EM (:func:`tpdmp.core.gmm.fit_em`).
With ``n_components='auto'`` the number of components ``K`` is the smallest of :data:`K_LADDER`
whose GMMs, rolled out alone through the DMP, reproduce every demo's target within tolerance
(docs/method.rst §11; the paper hand-sets ``K``), and ``W`` follows from ``K``
(:func:`input_components`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ..core.gmm import EMResult, conditional_terms, fit_em, gmr
from ..core.validation import FloatArray

#: Candidate numbers of components per demonstration for ``n_components='auto'``.
K_LADDER = (2, 3, 4, 6, 8, 12, 16, 24, 32)
#: ``'auto'`` tries at most this many components over all demos (``K <= budget / n_demos``):
#: the DAEM cost grows with ``M K``.
K_BUDGET = 48


def demo_samples(s: FloatArray, R: FloatArray) -> FloatArray:
    """The samples ``(s, F)`` of every DOF and demo as one batch for :func:`tpdmp.core.gmm.fit_em`.

    Parameters
    ----------
    s : ndarray, shape (n_steps,)
        Phase of the common sample grid.
    R : ndarray, shape (n_demos, n_steps, n_dofs)
        Forcing-term targets (or their residuals) of every demo.

    Returns
    -------
    X : ndarray, shape (n_dofs, n_demos, n_steps, 2)
        ``X[b, o, t] = (s_t, R[o, t, b])``.
    """
    M, n, B = R.shape
    X = np.empty((B, M, n, 2))
    X[..., 0] = s
    X[..., 1] = np.moveaxis(R, 2, 0)
    return X


def k_candidates(n_demos: int, n_steps: int) -> list[int]:
    """The ``K`` that ``'auto'`` tries, smallest first.

    :data:`K_LADDER` up to ``min(n_steps // 4, max(K_LADDER[0], K_BUDGET // n_demos))``, or the
    smallest rung (at most ``n_steps``) when none fits.

    Parameters
    ----------
    n_demos, n_steps : int

    Returns
    -------
    list of int
    """
    k_max = max(K_LADDER[0], K_BUDGET // n_demos)
    return [K for K in K_LADDER if K <= min(n_steps // 4, k_max)] or [min(K_LADDER[0], n_steps)]


def input_components(n_components: int, n_steps: int) -> int:
    """``W`` of ``n_input_components='auto'``: ``clip(ceil(2.5 K), 10, n_steps)``.

    The paper's obstacle-task ratio ``W / K = 15 / 6`` (Sect. 6.1), at least 10, at most the
    samples per demo.

    Parameters
    ----------
    n_components : int
        ``K``, components per demonstration GMM.
    n_steps : int
        Samples per demonstration.

    Returns
    -------
    int
    """
    return min(n_steps, max(10, int(np.ceil(2.5 * n_components))))


def rollout_misfit(
    fit: EMResult, s: FloatArray, X: FloatArray, scale: FloatArray, limit: FloatArray,
    deviation: Callable[[FloatArray], FloatArray],
) -> float:
    """Worst rollout error of the per-demo GMMs' GMR against their targets, per tolerance.

    Parameters
    ----------
    fit : EMResult
        Batched per-demo GMMs over ``(s, F)``, leading axes (n_dofs, n_demos).
    s : ndarray, shape (n_steps,)
    X : ndarray, shape (n_dofs, n_demos, n_steps, 2)
        The samples the GMMs were fitted to (:func:`demo_samples`).
    scale : ndarray, shape (n_dofs,)
        Units of the forcing term per unit of ``X[..., 1]``.
    limit : ndarray, shape (n_dofs,)
        Tolerated rollout error of each DOF.
    deviation : callable
        Rollout deviation ``(n_steps, C) -> (n_steps, C)`` caused by a forcing-term deviation on
        the sample grid (the DMP is linear).

    Returns
    -------
    float
        ``max_{b, o} max_t |x_{b,o}(t)| / limit_b``: at most 1 when every demo is reproduced.
    """
    B, M, n = X.shape[:3]
    terms = conditional_terms(fit.weights, fit.means, fit.covariances, [0], [1])
    Fg = gmr(terms, np.broadcast_to(s[:, None], (B, M, n, 1)), return_cov=False)[0]
    dF = ((Fg[..., 0] - X[..., 1]) * scale[:, None, None])  # (B, M, n)
    x = deviation(dF.reshape(B * M, n).T)
    return float(np.max(np.abs(x).max(axis=0).reshape(B, M) / limit[:, None]))


def smallest_sufficient_gmms(
    s: FloatArray, X: FloatArray, eps: float, em: dict[str, Any], scale: FloatArray,
    limit: FloatArray, deviation: Callable[[FloatArray], FloatArray],
) -> EMResult:
    """Per-demo GMMs with the smallest ``K`` of :func:`k_candidates` whose rollout is within
    ``limit`` (:func:`rollout_misfit` <= 1), else those that come closest.

    Parameters
    ----------
    s : ndarray, shape (n_steps,)
    X : ndarray, shape (n_dofs, n_demos, n_steps, 2)
        Samples (:func:`demo_samples`).
    eps : float
        Eigenvalue floor of the EM.
    em : dict
        Further keyword arguments of :func:`tpdmp.core.gmm.fit_em` (``init``, ``tol``, ...).
    scale, limit : ndarray, shape (n_dofs,)
    deviation : callable
        See :func:`rollout_misfit`.

    Returns
    -------
    EMResult
        Leading axes (n_dofs, n_demos); ``K`` is ``means.shape[-2]``.
    """
    best, best_err = None, np.inf
    for K in k_candidates(X.shape[1], X.shape[2]):
        fit = fit_em(X, K, eps, **em)
        worst = rollout_misfit(fit, s, X, scale, limit, deviation)
        if worst < best_err:
            best, best_err = fit, worst
        if worst <= 1.0:
            break
    assert best is not None  # k_candidates is never empty
    return best
