r"""Distance of task parameters from the demonstrated set, and the extrapolation warning.

*Not in the paper.* A model answers every query with the same confidence; the distance says how
far a query is from what was shown, in units a user can read:

* **the demonstrated set** is the *convex hull* of the demos' task parameters (for one task
  dimension the interval ``[min, max]``). A box (the per-dimension ranges) would call a query
  "demonstrated" that no demo is near: with demos on a diagonal of a 2-D task space, the
  opposite corners of their box are as far from every demo as the box is wide. Every point of
  the hull is a convex combination of demos, which is what the estimators interpolate;
* **the spread** of task dimension ``d`` is the range ``max_o T_od - min_o T_od`` of the demos;
  where all demos are equal in ``d`` (``fit`` refuses that, so only the pure function sees it)
  the fallback is ``max(|T_d|, 1)``, the scale of :func:`tpdmp.core.validation.check_task_params`;
* **the distance** is the Euclidean distance from the query to the hull after dividing every
  task dimension by its spread: 0 inside (to ``1e-9`` spreads, the accuracy of the projection),
  ``0.5`` half a range beyond the last demo for one task dimension.

The projection onto the hull is Wolfe's minimum-norm-point algorithm (Wolfe 1976, a finite
active-set method) on the demos shifted by the query; for one task dimension the closed form.

:data:`EXTRAPOLATION_THRESHOLD` is where :class:`tpdmp.ExtrapolationWarning` starts.
"""

from __future__ import annotations

import contextlib
import contextvars
import os
import sys
import types
import warnings
from collections.abc import Iterator

import numpy as np

from ..core._warnings import ExtrapolationWarning
from ..core.validation import FloatArray

#: Distance (in demonstrated spreads, :func:`task_distance`) beyond which ``generate``,
#: ``predict_goal``, ``predict_forcing`` and ``trajectory_uncertainty`` emit
#: :class:`tpdmp.ExtrapolationWarning`. A documented default, not a measured optimum: on the
#: validation families (benchmarks/distance_error.py, benchmarks/README.md "Distance from the
#: demonstrations") the default model's error grows from the hull on without a knee where the
#: task is nonlinear in T and stays flat where it is linear; at 0.25 spreads it is 1.5x, 5x and
#: 11x the interpolation error on swing_up, wave4 and fold (2.0, 11.3 and 16.5 % of the range).
EXTRAPOLATION_THRESHOLD = 0.25
#: Distances below this many spreads are reported as 0 (the projection's accuracy).
INSIDE_TOL = 1e-9
#: set inside :func:`quiet`: a public call made by another one that warns for both
_QUIET: contextvars.ContextVar[bool] = contextvars.ContextVar("tpdmp_quiet_extrapolation",
                                                              default=False)


@contextlib.contextmanager
def quiet() -> Iterator[None]:
    """No :class:`tpdmp.ExtrapolationWarning` from :func:`warn_extrapolation` in this context
    (this thread / task only): a call that warns once for the public calls it makes. Unlike
    :func:`warnings.catch_warnings` it leaves the user's warning filters alone."""
    token = _QUIET.set(True)
    try:
        yield
    finally:
        _QUIET.reset(token)


def task_spread(task_params: FloatArray) -> FloatArray:
    """Spread of every task dimension over the demos: its range, with the documented fallback.

    Parameters
    ----------
    task_params : ndarray, shape (n_demos, n_task_dims)
        The demos' task parameters.

    Returns
    -------
    spread : ndarray, shape (n_task_dims,)
        ``max - min`` per dimension; ``max(|T_d|, 1)`` where every demo has the same value.
    """
    T = np.asarray(task_params, dtype=float)
    span = T.max(axis=0) - T.min(axis=0)
    scale = np.maximum(np.abs(T).max(axis=0), 1.0)
    return np.where(span > 1e-12 * scale, span, scale)


def _affine_min(P: FloatArray) -> FloatArray:
    """Weights ``v`` (k,) with ``sum v = 1`` minimizing ``|v @ P|`` (P (k, D), affinely
    independent rows): the KKT system of the equality-constrained least squares."""
    k = P.shape[0]
    A = np.zeros((k + 1, k + 1))
    A[:k, :k] = P @ P.T
    A[:k, k] = A[k, :k] = 1.0
    b = np.zeros(k + 1)
    b[k] = 1.0
    return np.linalg.lstsq(A, b, rcond=None)[0][:k]


def _min_norm_point(P: FloatArray) -> FloatArray:
    """The point of smallest norm in the convex hull of the rows of ``P`` (m, D) (Wolfe 1976)."""
    norms = np.einsum("ij,ij->i", P, P)
    scale = max(float(norms.max()), 1e-300)
    S = [int(np.argmin(norms))]
    w = np.ones(1)
    x = P[S[0]]
    for _ in range(50 * P.shape[0] + 50):  # major cycles (finite; the cap guards rounding)
        j = int(np.argmin(P @ x))
        if x @ x - P[j] @ x <= 1e-12 * scale or j in S:
            break
        S.append(j)
        w = np.append(w, 0.0)
        while True:  # minor cycles: the affine minimum of S, moved back into the simplex
            v = _affine_min(P[S])
            if np.all(v > 1e-14):
                w = v
                break
            neg = v <= 1e-14
            theta = float(np.min(w[neg] / np.maximum(w[neg] - v[neg], 1e-300)))
            w = (1.0 - theta) * w + theta * v
            keep = w > 1e-14
            keep[np.argmax(w)] = True
            S = [s for s, k in zip(S, keep, strict=True) if k]
            w = w[keep] / w[keep].sum()
        x = w @ P[S]
    return x


def task_distance(demo_task: FloatArray, query: FloatArray) -> FloatArray:
    """Distance of queries from the convex hull of the demos' task parameters, in spreads.

    See the module docstring (hull, spread, tolerance).

    Parameters
    ----------
    demo_task : ndarray, shape (n_demos, n_task_dims)
        The demos' task parameters.
    query : ndarray, shape (n, n_task_dims)
        Task parameters to measure (finite).

    Returns
    -------
    distance : ndarray, shape (n,)
        0 inside the hull, else the Euclidean distance to it with every task dimension divided
        by :func:`task_spread`.
    """
    D = np.asarray(demo_task, dtype=float)
    Q = np.asarray(query, dtype=float)
    spread = task_spread(D)
    U, V = Q / spread, D / spread
    if V.shape[1] == 1:
        lo, hi = V.min(), V.max()
        out = np.maximum(np.maximum(lo - U[:, 0], U[:, 0] - hi), 0.0)
    elif U.shape[0] == 1:
        out = np.array([float(np.linalg.norm(_min_norm_point(V - U[0])))])
    else:
        uniq, inv = np.unique(U, axis=0, return_inverse=True)
        dist = np.array([float(np.linalg.norm(_min_norm_point(V - u))) for u in uniq])
        out = dist[np.asarray(inv).reshape(-1)]
    return np.where(out > INSIDE_TOL, out, 0.0)


def worst_distance(demo_task: FloatArray, query: FloatArray) -> float:
    """The largest :func:`task_distance` of the rows of ``query`` if it exceeds
    :data:`EXTRAPOLATION_THRESHOLD`, else a value at most the threshold.

    Exact where it matters and cheap for long task sequences: the distance to the demos' box
    (a lower bound of the hull distance) and to the nearest demo (an upper bound) are
    vectorized, and the projection runs only for rows whose upper bound exceeds both the
    threshold and the best distance found so far (largest bound first).

    Parameters
    ----------
    demo_task : ndarray, shape (n_demos, n_task_dims)
    query : ndarray, shape (n, n_task_dims)

    Returns
    -------
    float
    """
    D = np.asarray(demo_task, dtype=float)
    Q = np.asarray(query, dtype=float)
    if D.shape[1] == 1 or Q.shape[0] == 1:
        return float(task_distance(D, Q).max())
    Q = np.unique(Q, axis=0)
    spread = task_spread(D)
    U, V = Q / spread, D / spread
    below = np.maximum(V.min(axis=0) - U, 0.0) + np.maximum(U - V.max(axis=0), 0.0)
    best = max(float(np.sqrt((below**2).sum(axis=1)).max()), EXTRAPOLATION_THRESHOLD)
    upper = np.sqrt(((U[:, None, :] - V[None]) ** 2).sum(axis=2)).min(axis=1)
    for i in np.argsort(-upper):
        if upper[i] <= best:
            break
        best = max(best, float(task_distance(D, Q[i:i + 1])[0]))
    return best


def _outside_stacklevel() -> int:
    """The ``stacklevel`` of :func:`warnings.warn`, called here, that names the first frame
    outside the tpdmp package: the user's call, however many library frames (wrappers, public
    methods calling each other) lie between."""
    package = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # tpdmp/, not estimators/
    frame: types.FrameType | None = sys._getframe(1)
    level = 1
    while frame is not None and os.path.abspath(frame.f_code.co_filename).startswith(package):
        frame, level = frame.f_back, level + 1
    return level


def warn_extrapolation(distance: float) -> None:
    """Emit one :class:`tpdmp.ExtrapolationWarning` if ``distance`` exceeds
    :data:`EXTRAPOLATION_THRESHOLD` (nothing inside :func:`quiet`), attributed to the first
    caller outside tpdmp.

    Parameters
    ----------
    distance : float
        The largest :func:`task_distance` of a call's task values (:func:`worst_distance`).
    """
    if distance > EXTRAPOLATION_THRESHOLD and not _QUIET.get():
        warnings.warn(
            f"the task parameters are {distance:.3g} demonstrated spreads outside the "
            f"demonstrated set (threshold {EXTRAPOLATION_THRESHOLD:g}): this is an "
            "extrapolation, check the motion before using it (model.task_distance(T) gives "
            "the distance)", ExtrapolationWarning, stacklevel=_outside_stacklevel())


def model_task_distance(model: object, task_params: object) -> float | FloatArray:
    """:func:`task_distance` of a fitted estimator's demos (``task_params_``) and a query.

    Parameters
    ----------
    model : fitted estimator
        Has ``task_params_`` (n_demos, n_task_dims).
    task_params : array_like, shape (n_task_dims,) or (n, n_task_dims)
        One task value, or one per row.

    Returns
    -------
    distance : float, or ndarray of shape (n,)
        A float for one task value, an array for rows.
    """
    from ..core.validation import as_finite_array, check_query_task

    demos = np.asarray(model.task_params_)  # type: ignore[attr-defined]
    D_T = demos.shape[1]
    arr = as_finite_array(task_params, "task_params", ndim=(0, 1, 2))
    if arr.ndim < 2:
        return float(task_distance(demos, check_query_task(arr, D_T)[None])[0])
    if arr.shape[1] != D_T or arr.shape[0] == 0:
        raise ValueError(f"task_params must have shape (n, {D_T}) with n >= 1, got {arr.shape}")
    return task_distance(demos, arr)
