r"""Pure functions behind the library's additions to GMR1S (*not in the paper*).

The default :class:`tpdmp.TPDMP` writes its forcing term as three parts (each documented on the
class)::

    F(s, T) = P(s, T) + sigma_F GMR_r(s, z(T)) + sum_o w_o(T) C_o(s)

* ``z(T) = (T - c_T) / sigma_T``: task parameters standardized by the demos' mean and spread;
* ``P(s, T) = a(s) + B(s) z(T)``: a prior linear in the task parameters, least squares over the
  demos *at matched phase* (each sample ``s_t`` of the common grid separately);
* ``GMR_r``: the paper's mixture of GMMs, fitted to the standardized residual
  ``(F_o - P(., T_o)) / sigma_F``;
* ``C_o(s) = F_o(s) - [P + sigma_F GMR_r](s, T_o)``: what the first two parts miss at demo ``o``,
  weighted by a partition of unity ``w_o(T)`` with ``w_o(T_p) = delta_op`` so every demo is
  reproduced at its own task parameters.

Beyond the demonstrated box the model is blended per DOF between its own extrapolation and its
value at the nearest point of the box, ``F^(z_c) + lambda_b [F^(z) - F^(z_c)]``, with
``lambda_b`` chosen by leave-one-demo-out (:func:`leave_one_out_extrapolation`,
:func:`shrink_factor`); one rule (:func:`blend`, :func:`extrapolated`) for everything blended.

Functions of the phase are stored on the common sample grid ``s_t = exp(-alpha_s t / tau)``,
``t = j tau / (n - 1)``, which is uniform in ``j = -(n - 1) ln(s) / alpha_s``; values between
samples are linear in ``j`` (:func:`phase_index`, :func:`lerp_rows`).
"""

from __future__ import annotations

from bisect import bisect_right
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from ..core._numerics import FLOOR, TINY
from ..core.validation import FloatArray


def spread(values: FloatArray, fallback: FloatArray | None = None) -> FloatArray:
    """Standard deviation of each column of ``values`` (n, d); where it is zero (to rounding),
    ``fallback`` (default 1), shape (d,)."""
    sd = values.std(axis=0)
    alt = np.ones(values.shape[1]) if fallback is None else fallback
    return np.where(sd > 1e-12 * np.maximum(np.abs(values).max(axis=0), FLOOR), sd, alt)


def standardizer(values: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Centre and scale of each column: mean and :func:`spread`.

    Parameters
    ----------
    values : ndarray, shape (n, d)

    Returns
    -------
    center, scale : ndarray, shape (d,)
    """
    return values.mean(axis=0), spread(values)


class Prior(NamedTuple):
    """Standardization and linear prior of a fit (:func:`fit_prior`); shapes for ``M`` demos,
    ``n`` samples, ``B`` DOFs, ``D_T`` task dims."""

    #: centre and scale of the task parameters, shape (D_T,) each
    center: FloatArray
    scale: FloatArray
    #: the demos' standardized task parameters, shape (M, D_T)
    Z: FloatArray
    #: coefficients of ``P(s_t, z) = [1, z] coef[:, t]``, shape (1 + D_T, n, B)
    coef: FloatArray
    #: spread ``sigma_F`` of the forcing term per DOF, shape (B,)
    forcing_scale: FloatArray
    #: standardized residual ``(F_o - P(., z_o)) / sigma_F``, shape (M, n, B)
    residual: FloatArray
    #: the goal's prior coefficients (1 + D_T, B) and spread ``sigma_g`` (B,)
    goal_coef: FloatArray
    goal_scale: FloatArray
    #: standardized goal residual, shape (M, B); None without goals
    goal_residual: FloatArray | None


def fit_prior(T: FloatArray, F: FloatArray, goals: FloatArray | None, linear: bool,
              standardize: bool) -> Prior:
    r"""Standardize the task parameters and fit the linear prior at matched phase.

    ``z = (T - c_T) / sigma_T`` (:func:`standardizer`; ``c_T = 0, sigma_T = 1`` without
    ``standardize``), ``P(s_t, z) = a_t + B_t z`` by least squares over the demos at every sample
    ``t`` (:func:`fit_linear`; zero without ``linear``), the residual divided by the forcing
    term's spread ``sigma_F`` per DOF (:func:`spread`; 1 without ``standardize``); goals learned
    as task variables likewise (their spread falls back to ``sigma_F``).

    Parameters
    ----------
    T : ndarray, shape (M, D_T)
        Task parameters of the demos.
    F : ndarray, shape (M, n, B)
        Forcing targets on the sample grid.
    goals : ndarray, shape (M, B), optional
        Goals learned as task variables.
    linear, standardize : bool

    Returns
    -------
    Prior
    """
    M, n, B = F.shape
    D_T = T.shape[1]
    center, scale = standardizer(T) if standardize else (np.zeros(D_T), np.ones(D_T))
    Z = (T - center) / scale
    coef = fit_linear(Z, F) if linear else np.zeros((1 + D_T, n, B))
    R = F - np.einsum("mp,pnb->mnb", design(Z), coef)
    f_scale = spread(F.reshape(M * n, B)) if standardize else np.ones(B)
    g_coef, g_scale, g_res = np.zeros((1 + D_T, B)), np.ones(B), None
    if goals is not None:
        g_coef = fit_linear(Z, goals) if linear else g_coef
        if standardize:
            g_scale = spread(goals, fallback=f_scale)
        g_res = (goals - design(Z) @ g_coef) / g_scale
    return Prior(center, scale, Z, coef, f_scale, R / f_scale, g_coef, g_scale, g_res)


def fit_linear(Z: FloatArray, Y: FloatArray) -> FloatArray:
    """Least-squares coefficients of ``Y ~ [1, Z]`` (minimum norm if under-determined).

    Parameters
    ----------
    Z : ndarray, shape (M, D_T)
        Standardized task parameters of the demos.
    Y : ndarray, shape (M, ...)
        Values per demo (e.g. forcing targets on the sample grid).

    Returns
    -------
    coef : ndarray, shape (1 + D_T, ...)
        Intercept, then one slope per task dim.
    """
    X = np.hstack([np.ones((Z.shape[0], 1)), Z])
    flat = Y.reshape(Y.shape[0], -1)
    coef = np.linalg.lstsq(X, flat, rcond=None)[0]
    return coef.reshape((X.shape[1],) + Y.shape[1:])


def design(Z: FloatArray) -> FloatArray:
    """Rows ``[1, z]`` of the linear prior, shape (n, 1 + D_T), for ``Z`` of shape (n, D_T)."""
    return np.hstack([np.ones((Z.shape[0], 1)), Z])


def partition_nodes(Z_demos: FloatArray) -> tuple[FloatArray, np.ndarray, np.ndarray]:
    """Distinct demo task values, each demo's group and the group sizes (for
    :func:`partition_of_unity`, which depends on the demos only through them).

    Parameters
    ----------
    Z_demos : ndarray, shape (M, D_T)

    Returns
    -------
    uniq : ndarray, shape (U, D_T)
    group : ndarray of int, shape (M,)
    count : ndarray of int, shape (U,)
    """
    uniq, group, count = np.unique(Z_demos, axis=0, return_inverse=True, return_counts=True)
    return uniq, np.asarray(group).reshape(-1), count


def partition_of_unity(
    Z_demos: FloatArray, Z: FloatArray,
    nodes: tuple[FloatArray, np.ndarray, np.ndarray] | None = None,
) -> FloatArray:
    r"""Weights ``w_o(T)`` that sum to one, are ``>= 0`` and equal ``delta_op`` at demo ``p``.

    * One task dim: linear interpolation between neighbouring demo values (hat functions),
      clamped at the ends (outside the demonstrated range the nearest demo has weight 1).
    * Several task dims: inverse squared distance (Shepard) weights, exact at the demos.

    Demos with identical task parameters share their weight equally.

    Parameters
    ----------
    Z_demos : ndarray, shape (M, D_T)
        Standardized task parameters of the demos.
    Z : ndarray, shape (n, D_T)
        Standardized query task parameters.
    nodes : tuple, optional
        :func:`partition_nodes` of ``Z_demos``, if already computed (hot paths).

    Returns
    -------
    w : ndarray, shape (n, M)
    """
    D_T = Z_demos.shape[1]
    uniq, group, count = partition_nodes(Z_demos) if nodes is None else nodes
    U = uniq.shape[0]
    if U == 1:
        wu = np.ones((Z.shape[0], 1))
    elif D_T == 1:
        knots = uniq[:, 0]
        eye = np.eye(U)
        wu = np.stack([np.interp(Z[:, 0], knots, eye[i]) for i in range(U)], axis=1)
    else:
        d2 = np.sum((Z[:, None, :] - uniq[None, :, :]) ** 2, axis=-1)  # (n, U)
        hit = d2 <= 1e-24
        with np.errstate(divide="ignore"):
            inv = np.where(hit.any(axis=1, keepdims=True), hit.astype(float), 1.0 / d2)
        wu = inv / inv.sum(axis=1, keepdims=True)
    return wu[:, group] / count[group]


def partition_point(
    z: list[float], nodes: tuple[list[list[float]], list[int], list[int]]
) -> list[float]:
    """:func:`partition_of_unity` for one query, in Python floats (the ``step`` hot path).

    The same operations in the same order (1-D: ``np.interp``'s ``slope (x - x_j) + y_j`` on
    each hat function), so the weights equal those of :func:`partition_of_unity` to rounding
    (tests/test_fastpaths.py).

    Parameters
    ----------
    z : list of float, length D_T
        Standardized query task parameters.
    nodes : tuple of lists
        :func:`partition_nodes` of the demos as Python lists (``uniq``, ``group``, ``count``).

    Returns
    -------
    w : list of float, length n_demos
    """
    uniq, group, count = nodes
    U = len(uniq)
    wu = [0.0] * U
    if U == 1:
        wu[0] = 1.0
    elif len(z) == 1:
        x = z[0]
        if x <= uniq[0][0]:
            wu[0] = 1.0
        elif x >= uniq[-1][0]:
            wu[-1] = 1.0
        else:
            j = bisect_right(uniq, [x]) - 1  # uniq[j] <= x < uniq[j + 1]
            lo = uniq[j][0]
            dx = uniq[j + 1][0] - lo
            wu[j] = (-1.0 / dx) * (x - lo) + 1.0
            wu[j + 1] = (1.0 / dx) * (x - lo) + 0.0
    else:
        d2 = [sum((a - b) * (a - b) for a, b in zip(z, u, strict=True)) for u in uniq]
        hits = [float(d <= 1e-24) for d in d2]
        inv = hits if any(hits) else [1.0 / d for d in d2]
        total = sum(inv)
        wu = [v / total for v in inv]
    return [wu[g] / count[g] for g in group]


def phase_index(s: FloatArray, alpha_s: float, n_steps: int) -> tuple[np.ndarray, FloatArray]:
    """Lower grid index and fraction of each phase value on the uniform-in-time sample grid.

    Phases outside ``[s_{n-1}, 1]`` are clamped to the ends (the stored functions are held
    constant before the start and after ``t = tau``).

    Parameters
    ----------
    s : ndarray, shape (q,)
    alpha_s : float
    n_steps : int

    Returns
    -------
    i0 : ndarray of int, shape (q,)
    frac : ndarray, shape (q,)
    """
    with np.errstate(divide="ignore"):
        j = -np.log(np.maximum(s, TINY)) * ((n_steps - 1) / alpha_s)
    j = np.clip(j, 0.0, n_steps - 1.0)
    i0 = np.minimum(j.astype(int), n_steps - 2)
    return i0, j - i0


def lerp_rows(table: FloatArray, i0: np.ndarray, frac: FloatArray) -> FloatArray:
    """Rows of ``table`` (n_steps, ...) linearly interpolated at ``i0 + frac``."""
    f = frac.reshape(frac.shape + (1,) * (table.ndim - 1))
    return table[i0] * (1.0 - f) + table[i0 + 1] * f


#: :func:`shrink_factor` rounds weights this close to 0 or 1 to the end
SNAP = 1e-6


def leave_one_out_extrapolation(
    Z: FloatArray, F: FloatArray, goals: FloatArray | None = None,
) -> tuple[list[int], FloatArray, FloatArray]:
    r"""Forcing-term (and goal) errors of the two extrapolation rules, one demo held out at a time.

    For every demo ``o`` that lies outside the box ``[min, max]`` (per task dim) of the other
    demos, the cheap sub-model *prior + demo correction* (no mixture) is fitted to the others
    (``P_{-o}`` linear in ``z`` by least squares, ``C_p = F_p - P_{-o}(z_p)``, weights
    :func:`partition_of_unity`) and evaluated at ``z_o`` in two ways:

    * *trend*: the sub-model at ``z_o`` (its own extrapolation, ``lambda = 1``);
    * *held*: the sub-model at ``c_o``, the point of the others' box nearest to ``z_o``
      (``lambda = 0``).

    Demos inside the others' box carry no information on extrapolation (both rules agree there)
    and are skipped.

    Parameters
    ----------
    Z : ndarray, shape (M, D_T)
        Standardized task parameters of the demos.
    F : ndarray, shape (M, n, B)
        Forcing targets on the sample grid.
    goals : ndarray, shape (M, B), optional
        Goals learned as task variables (same rules).

    Returns
    -------
    held_out : list of int, length k
        The demos used.
    err_trend, err_held : ndarray, shape (k, 1 + n, B)
        Prediction minus the held-out demo: row 0 the goal (0 when ``goals`` is None), rows
        ``1:`` the forcing term on the sample grid.
    """
    M, n, B = F.shape
    Y = np.concatenate([np.zeros((M, 1, B)) if goals is None else goals[:, None, :], F], axis=1)
    used, e_trend, e_held = [], [], []
    for o in range(M):
        rest = np.arange(M) != o
        Zr, Yr = Z[rest], Y[rest]
        lo, hi = Zr.min(axis=0), Zr.max(axis=0)
        zq = np.vstack([Z[o], np.clip(Z[o], lo, hi)])  # (2, D_T): the demo, its held point
        if np.all(zq[0] == zq[1]) or np.linalg.matrix_rank(design(Zr)) < 1 + Z.shape[1]:
            continue  # inside the others' box, or the others do not determine a linear trend
        coef = fit_linear(Zr, Yr)  # (1 + D_T, 1 + n, B)
        C = Yr - np.einsum("mp,pnb->mnb", design(Zr), coef)
        w = partition_of_unity(Zr, zq)  # (2, M - 1)
        pred = (np.einsum("qp,pnb->qnb", design(zq), coef)
                + np.einsum("qm,mnb->qnb", w, C))
        used.append(o)
        e_trend.append(pred[0] - Y[o])
        e_held.append(pred[1] - Y[o])
    if not used:
        return used, np.zeros((0, 1 + n, B)), np.zeros((0, 1 + n, B))
    return used, np.array(e_trend), np.array(e_held)


def extrapolation_weights(
    Z: FloatArray, F: FloatArray, goals: FloatArray | None,
    deviation: Callable[[FloatArray, FloatArray], FloatArray], atol: FloatArray,
) -> FloatArray:
    r"""Per-DOF ``lambda`` of the blend beyond the box (``extrapolation='auto'``).

    The errors of both rules on the held-out demos (:func:`leave_one_out_extrapolation`) are
    rolled out through the DMP (``deviation``: the DMP is linear in the forcing term and the
    goal) and blended by least squares (:func:`shrink_factor`); 1 for every DOF when no demo
    lies outside the others' box with a linear trend of the others.

    Parameters
    ----------
    Z, F, goals : ndarray, shapes (M, D_T), (M, n, B), (M, B) or None
        As in :func:`leave_one_out_extrapolation`.
    deviation : callable
        ``deviation(dF (n, C), dg (C,)) -> (n, C)``: the rollout's deviation caused by forcing-
        term deviations on the sample grid and goal deviations, ``C`` columns at once.
    atol : ndarray, shape (B,)
        :func:`shrink_factor`'s rounding threshold (trajectory units).

    Returns
    -------
    lam : ndarray, shape (B,)
    """
    B = F.shape[2]
    used, e_trend, e_held = leave_one_out_extrapolation(Z, F, goals)
    if not used:
        return np.ones(B)
    k, n = len(used), F.shape[1]

    def roll(e: FloatArray) -> FloatArray:  # (k, 1 + n, B) -> (k, n, B)
        x = deviation(np.moveaxis(e[:, 1:], 1, 0).reshape(n, k * B), e[:, 0].reshape(k * B))
        return np.moveaxis(x.reshape(n, k, B), 0, 1)

    return shrink_factor(roll(e_trend), roll(e_held), atol)


def shrink_factor(x_trend: FloatArray, x_held: FloatArray, atol: FloatArray,
                  fallback: float = 1.0) -> FloatArray:
    r"""Per-DOF weight ``lambda`` in ``[0, 1]`` of the model's own extrapolation.

    The errors of the blend ``held + lambda (trend - held)`` are ``x_held + lambda (x_trend -
    x_held)`` (everything is linear in the forcing term); ``lambda`` minimizes their sum of
    squares over the held-out demos and time, clipped to ``[0, 1]`` (values within ``1e-6`` of
    an end are that end: rounding in the errors of an exact rule). A DOF for which the two rules
    differ by at most ``atol`` everywhere (no evidence) gets ``fallback``.

    Parameters
    ----------
    x_trend, x_held : ndarray, shape (k, n, B)
        Errors (e.g. trajectory deviations) of the two rules for ``k`` held-out demos.
    atol : ndarray, shape (B,)
        Differences up to this size are rounding, not evidence.
    fallback : float

    Returns
    -------
    lam : ndarray, shape (B,)
    """
    diff = x_trend - x_held
    num = -np.einsum("knb,knb->b", x_held, diff)
    den = np.einsum("knb,knb->b", diff, diff)
    ok = np.abs(diff).max(axis=(0, 1), initial=0.0) > atol
    lam = np.clip(np.where(ok, num / np.where(ok, den, 1.0), fallback), 0.0, 1.0)
    return np.where(lam > 1.0 - SNAP, 1.0, np.where(lam < SNAP, 0.0, lam))


def blend(V: Any, Vc: Any, lam: Any, one: Any) -> Any:
    r"""The blend beyond the demonstrated box, ``Vc + lambda_b (V - Vc)`` per DOF ``b``.

    The one implementation of the rule for every value the default model blends (forcing term,
    its variance, learned goal, terminal weights; arrays, and Python floats on the ``step`` hot
    path, with the same operations in the same order).

    Parameters
    ----------
    V : ndarray, shape (..., B), or list of B floats, or list of such lists
        The model's own value at ``z`` (its extrapolation).
    Vc : same type and shape as ``V``
        The value at ``z_c``, the point of the box nearest to ``z``.
    lam : ndarray or list of float, shape (B,)
        Weights ``lambda_b`` in ``[0, 1]``.
    one : ndarray or list of bool, shape (B,)
        ``lambda_b == 1``: there the result is exactly ``V``.

    Returns
    -------
    ndarray or list, as ``V``
    """
    if type(V) is list:
        if V and type(V[0]) is list:
            return [blend(v, vc, lam, one) for v, vc in zip(V, Vc, strict=True)]
        return [v if o else vc + w * (v - vc) for v, vc, w, o in zip(V, Vc, lam, one, strict=True)]
    return np.where(one, V, Vc + lam * (V - Vc))


def extrapolated(
    at: Callable[[Any, FloatArray], tuple[FloatArray, ...]], Z: FloatArray,
    box: tuple[FloatArray, FloatArray], lam: FloatArray, one: FloatArray,
) -> tuple[FloatArray, ...]:
    r"""Values of the model at ``Z``, blended (:func:`blend`) beyond the demonstrated box.

    ``at(rows, Z_rows)`` evaluates the model; it is called once at every row of ``Z``
    (``rows = slice(None)``) and, when some rows lie outside the box and not every
    ``lambda_b = 1``, once more at those rows' nearest points of the box ``z_c = clip(z, lo,
    hi)`` (``rows`` their indices). Inside the box nothing changes.

    Parameters
    ----------
    at : callable
        ``at(rows, Z_rows (r, D_T)) -> tuple of ndarray, each shape (r, B)``.
    Z : ndarray, shape (n, D_T)
        Standardized task parameters.
    box : tuple of ndarray, each shape (D_T,)
        Lower and upper corner of the demonstrated box (standardized).
    lam, one : ndarray, shape (B,)
        As in :func:`blend`.

    Returns
    -------
    tuple of ndarray, each shape (n, B)
        ``at(slice(None), Z)``, its rows outside the box blended (in place).
    """
    values = at(slice(None), Z)
    if np.all(one):
        return values
    Zc = np.clip(Z, box[0], box[1])
    rows = np.flatnonzero(np.any(Zc != Z, axis=1))
    if rows.size:
        for V, Vc in zip(values, at(rows, Zc[rows]), strict=True):
            V[rows] = blend(V[rows], Vc, lam, one)
    return values
