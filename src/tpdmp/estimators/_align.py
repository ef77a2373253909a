r"""Temporal alignment of repeated recordings: ``fit(..., align='dtw')`` (issue 21, item 2).

*Not in the paper* (it resamples every demo linearly to the mean duration, Sect. 3). Recordings
of one task value differ more in timing than in shape; their sample-wise mean at equal
normalized time mixes phases, which blurs the shape and its speed profile. With
``align='dtw'`` every estimator's ``fit`` brings the recordings of each group
(:mod:`tpdmp.estimators._groups`) to one phase before taking their mean, with one pure function
(:func:`align_groups`), on the resampled demos (normalized time ``u`` on ``n`` samples):

1. **features.** Positions and velocities ``dx/du`` of every recording, after a Gaussian
   filter of :data:`FEATURE_SMOOTH` ``n`` samples (sensor noise must not steer the warp), each
   DOF divided by its standard deviation over the group (positions and velocities separately).
2. **dynamic time warping** (:func:`dtw_path`) of every recording to the group's reference: the
   monotone path of least total squared feature distance through the ``n x n`` grid, within a
   Sakoe-Chiba band of :data:`BAND` ``n`` samples about the diagonal (cost ``O(BAND n^2)``; a
   warp outside it is refused). The **reference** is the group's medoid (least summed DTW cost
   to the others), then once the mean of the recordings aligned to it (one step of DTW
   barycenter averaging).
3. **smooth monotone warps** (:func:`smooth_warp`). A DTW path is a staircase: used as a warp
   it would put steps into the velocities and spikes into the accelerations that the forcing
   targets are made of. The path is reduced to the mean recording time at every reference
   sample, smoothed, sampled at :data:`KNOTS` + 1 equally spaced phases, made strictly
   increasing with slopes in ``[MIN_SLOPE, 1 / MIN_SLOPE]`` and ``0 -> 0``, ``1 -> 1``, and
   interpolated by a monotone cubic (PCHIP, ``scipy.interpolate.PchipInterpolator``):
   ``phi_o(v)``, reference phase ``v`` -> the recording's normalized time, C1 and strictly
   increasing.
4. **the timing law.** The group's mean timing ``m(v) = mean_o phi_o(v)`` (at each phase, the
   mean time the recordings reach it); every recording is re-timed onto it,
   ``x~_o(u) = x_o(phi_o(m^{-1}(u)))`` (so the recordings' time maps ``c_o = phi_o o m^{-1}``
   average to the identity). The group's mean motion (what the model reproduces) is the mean of
   the re-timed recordings: the shape of the group at its recordings' mean speed profile.
   A group of one recording is left as it is (``c_o`` the identity).

The estimators learn from these group means as from any demos, so ``generate`` and ``step`` give
the learned shape at the learned timing with no change (``step == generate`` exactly, as
before): the DMP's forcing term learns the speed profile with the shape, as a function of
``T`` like everything else. The time maps are kept (``time_maps_``, in model files).

Why within each group only: recordings of *different* task values differ in shape as well as
timing, and a warp between them would take a change of shape for a change of timing (mixing
task effects into the timing law); the prototype that warped every demo to one reference made
the timed error 2.4x worse (benchmarks/results/repeated/). The aligned group means keep the
timing of their recordings' mean: with 3 recordings a group's mean timing is itself random,
and no alignment inside the data can remove that (measured in ``benchmarks/repeated.py``,
column ``oracle``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core.validation import FloatArray
from . import _groups

#: accepted values of ``fit(..., align=)``
ALIGN_CHOICES = (None, "dtw")
#: half-width of the Sakoe-Chiba band, as a fraction of the samples (the recordings' time
#: shifts relative to each other must stay inside it)
BAND = 0.15
#: sd of the Gaussian filter of the DTW features, as a fraction of the samples
FEATURE_SMOOTH = 0.01
#: intervals of the monotone cubic through the thinned DTW path
KNOTS = 10
#: smallest slope of a warp (and 1 / the largest): a warp changes the local speed by at most
#: this factor
MIN_SLOPE = 0.25


def check_align(align: object) -> str | None:
    """Validate ``fit``'s ``align``.

    Parameters
    ----------
    align : object

    Returns
    -------
    None or 'dtw'

    Raises
    ------
    ValueError
        Anything else (naming ``align``).
    """
    if align is None or (isinstance(align, str) and align == "dtw"):
        return align
    raise ValueError(f"align must be None or 'dtw', got {align!r}")


def features(X: FloatArray) -> FloatArray:
    """DTW features of recordings on one grid: smoothed positions, scaled.

    Positions only: a time warp keeps positions (``x(phi(v))``) but scales velocities by
    ``phi'``, so velocities of two warped copies do not match.

    Parameters
    ----------
    X : ndarray, shape (n_rec, n, n_dofs)

    Returns
    -------
    F : ndarray, shape (n_rec, n, n_dofs)
        Every DOF after a Gaussian filter of :data:`FEATURE_SMOOTH` ``n`` samples, divided by its
        sd over all rows and samples (DOFs without spread unchanged).
    """
    from scipy.ndimage import gaussian_filter1d

    Xs = gaussian_filter1d(X, FEATURE_SMOOTH * X.shape[1], axis=1, mode="nearest")
    sd = Xs.reshape(-1, Xs.shape[2]).std(axis=0)
    return np.asarray(Xs / np.where(sd > 0, sd, 1.0))


def dtw_path(a: FloatArray, b: FloatArray, band: float = BAND) -> tuple[FloatArray, float]:
    """Dynamic time warping of ``a`` to ``b`` within a Sakoe-Chiba band.

    Steps ``(1, 0)``, ``(0, 1)``, ``(1, 1)``, each adding the squared distance of the cell
    reached; computed one anti-diagonal at a time (``2 n`` vectorized steps).

    Parameters
    ----------
    a, b : ndarray, shape (n, n_features)
        Two sequences of one length ``n >= 2``.
    band : float
        Half-width of the band, as a fraction of ``n`` (at least one sample).

    Returns
    -------
    idx : ndarray, shape (n,)
        For every sample ``j`` of ``b``, the mean index of the samples of ``a`` matched to it
        (non-decreasing, within the band of ``j``; the path runs from ``(0, 0)`` to
        ``(n - 1, n - 1)``).
    cost : float
        Total cost of the path.
    """
    n = a.shape[0]
    w = max(1, int(np.ceil(band * n)))
    C = ((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=2)  # C[i, j]
    D = np.full((n + 1, n + 1), np.inf)  # D[i + 1, j + 1]: best cost to the cell (i, j)
    D[0, 0] = 0.0
    for k in range(2 * n - 1):  # the anti-diagonal i + j = k, inside the band
        i = np.arange(max(0, k - n + 1, (k - w + 1) // 2), min(k, n - 1, (k + w) // 2) + 1)
        j = k - i
        D[i + 1, j + 1] = C[i, j] + np.minimum(np.minimum(D[i, j], D[i, j + 1]), D[i + 1, j])
    i, j = n - 1, n - 1
    acc = np.zeros(n)
    cnt = np.zeros(n)
    while True:  # back along the cheapest predecessors (diagonal first among equals)
        acc[j] += i
        cnt[j] += 1
        if i == 0 and j == 0:
            break
        diag, up, left = D[i, j], D[i, j + 1], D[i + 1, j]
        if diag <= up and diag <= left:
            i, j = i - 1, j - 1
        elif up <= left:
            i -= 1
        else:
            j -= 1
    return acc / cnt, float(D[n, n])


def smooth_warp(idx: FloatArray, knots: int = KNOTS, min_slope: float = MIN_SLOPE) -> FloatArray:
    """A DTW index map as a smooth, strictly increasing warp of ``[0, 1]`` onto itself.

    Parameters
    ----------
    idx : ndarray, shape (n,)
        From :func:`dtw_path`: matched sample of the recording per reference sample.
    knots : int
        Intervals of the monotone cubic.
    min_slope : float
        The knots' slopes are clipped to ``[min_slope, 1 / min_slope]`` (in ``(0, 1]``).

    Returns
    -------
    phi : ndarray, shape (n,)
        ``phi(v_j)`` on the grid ``v = linspace(0, 1, n)``: ``phi[0] = 0``, ``phi[-1] = 1``,
        strictly increasing.
    """
    from scipy.ndimage import uniform_filter1d

    n = idx.shape[0]
    v = np.linspace(0.0, 1.0, n)
    u = uniform_filter1d(idx / (n - 1), max(1, n // knots), mode="nearest")
    vk = np.linspace(0.0, 1.0, knots + 1)
    uk = np.interp(vk, v, u)
    uk[0], uk[-1] = 0.0, 1.0
    # slopes in [min_slope, 1 / min_slope], then rescaled to end at 1 (stays inside the range
    # up to the rescaling, which keeps every slope positive)
    slopes = np.clip(np.diff(uk) * knots, min_slope, 1.0 / min_slope)
    return _knot_warp(np.log(slopes), vk, v)


def _knot_warp(theta: FloatArray, knots: FloatArray, v: FloatArray) -> FloatArray:
    """The monotone cubic through ``(knots, cumsum(exp(theta)) / sum)`` at ``v``."""
    from scipy.interpolate import PchipInterpolator

    d = np.exp(theta)
    uk = np.concatenate([[0.0], np.cumsum(d)])
    out = np.asarray(PchipInterpolator(knots, uk / uk[-1])(v))
    out[0], out[-1] = 0.0, 1.0  # the ends exactly (v runs from 0 to 1)
    return out


def refine_warp(a: FloatArray, b: FloatArray, phi0: FloatArray, knots: int = KNOTS,
                min_slope: float = MIN_SLOPE) -> FloatArray:
    """The smooth monotone warp ``phi`` that brings ``a`` closest to ``b``, from ``phi0``.

    Least squares ``sum_j |a(phi(v_j)) - b(v_j)|^2`` (``a`` linearly interpolated) over the
    warps of :func:`smooth_warp`'s family: a monotone cubic through ``knots + 1`` equally
    spaced phases, its knot increments ``exp(theta_k)`` normalized to end at 1, every
    ``theta_k`` within ``log(1 / min_slope)`` of ``log(1 / knots)`` (slopes between the knots
    in ``[min_slope^2, 1 / min_slope^2]`` after the normalization); trust-region reflective
    (``scipy.optimize.least_squares``), finite-difference Jacobian.

    Parameters
    ----------
    a, b : ndarray, shape (n, n_features)
    phi0 : ndarray, shape (n,)
        Start (e.g. :func:`smooth_warp` of a DTW path).
    knots, min_slope :
        As in :func:`smooth_warp`.

    Returns
    -------
    phi : ndarray, shape (n,)
        ``phi[0] = 0``, ``phi[-1] = 1``, strictly increasing; never worse than ``phi0``'s
        knot interpolant.
    """
    from scipy.optimize import least_squares

    n = a.shape[0]
    v = np.linspace(0.0, 1.0, n)
    vk = np.linspace(0.0, 1.0, knots + 1)
    centre, half = -np.log(knots), -np.log(min_slope)
    theta0 = np.clip(np.log(np.maximum(np.diff(np.interp(vk, v, phi0)), 1e-300)),
                     centre - half, centre + half)

    def resid(theta: FloatArray) -> FloatArray:
        phi = _knot_warp(theta, vk, v)
        return np.stack([np.interp(phi, v, a[:, c]) for c in range(a.shape[1])],
                        axis=1).ravel() - b.ravel()

    res = least_squares(resid, theta0, bounds=(centre - half, centre + half), method="trf",
                        x_scale=1.0, ftol=1e-6, xtol=1e-6, max_nfev=50 * knots)
    theta = res.x if res.cost <= 0.5 * float(resid(theta0) @ resid(theta0)) else theta0
    return _knot_warp(theta, vk, v)


def retime(X: FloatArray, maps: FloatArray) -> FloatArray:
    """Recordings at other normalized times: ``X[o]`` at ``maps[o]``, linearly interpolated.

    Parameters
    ----------
    X : ndarray, shape (n_rec, n, n_dofs)
        On the grid ``linspace(0, 1, n)``.
    maps : ndarray, shape (n_rec, m)
        Normalized times in ``[0, 1]``.

    Returns
    -------
    out : ndarray, shape (n_rec, m, n_dofs)
    """
    grid = np.linspace(0.0, 1.0, X.shape[1])
    out = np.empty((X.shape[0], maps.shape[1], X.shape[2]))
    for o in range(X.shape[0]):
        for b in range(X.shape[2]):
            out[o, :, b] = np.interp(maps[o], grid, X[o, :, b])
    return out


def group_time_maps(X: FloatArray, band: float = BAND) -> FloatArray:
    """Time maps of the recordings of one group onto their mean timing law (module docstring).

    Parameters
    ----------
    X : ndarray, shape (n_rec, n, n_dofs)
        The group's resampled recordings, ``n_rec >= 2``.
    band : float
        See :func:`dtw_path`.

    Returns
    -------
    maps : ndarray, shape (n_rec, n)
        ``c_o(u_j)``: the normalized time of recording ``o`` shown at ``u_j`` of the group's
        mean timing; strictly increasing, ``0 -> 0``, ``1 -> 1``, ``mean_o c_o = u`` up to the
        interpolation of the inverse.
    """
    R, n, _ = X.shape
    grid = np.linspace(0.0, 1.0, n)
    F = features(X)
    cost = np.zeros((R, R))
    for p in range(R):
        for q in range(p + 1, R):
            cost[p, q] = cost[q, p] = dtw_path(F[p], F[q], band)[1]
    ref = F[int(np.argmin(cost.sum(axis=1)))]  # the medoid (first of equals)
    # to the medoid, then to the mean of the recordings aligned to it (refined by least squares)
    phi = np.stack([smooth_warp(dtw_path(F[o], ref, band)[0]) for o in range(R)])
    ref = retime(F, phi).mean(axis=0)
    phi = np.stack([refine_warp(F[o], ref, smooth_warp(dtw_path(F[o], ref, band)[0]))
                    for o in range(R)])
    mean_t = phi.mean(axis=0)  # m(v): strictly increasing, 0 -> 0, 1 -> 1
    v_of_u = np.interp(grid, mean_t, grid)  # m^{-1}
    maps = np.stack([np.interp(v_of_u, grid, p) for p in phi])
    maps[:, 0], maps[:, -1] = 0.0, 1.0
    return maps


def align_groups(X: FloatArray, labels: np.ndarray, align: str | None,
                 band: float = BAND) -> tuple[FloatArray, FloatArray | None]:
    """Re-time every group's recordings onto the group's mean timing law (module docstring).

    Parameters
    ----------
    X : ndarray, shape (n_recordings, n, n_dofs)
        Resampled recordings (one grid of normalized time).
    labels : ndarray of int, shape (n_recordings,)
        Their groups (:func:`tpdmp.estimators._groups.group_labels`).
    align : None or 'dtw'
        Validated (:func:`check_align`).
    band : float
        See :func:`dtw_path`.

    Returns
    -------
    aligned : ndarray, shape (n_recordings, n, n_dofs)
        ``X`` itself for ``align=None`` (the identity: bit-identical fits).
    maps : ndarray, shape (n_recordings, n), or None
        The time maps ``c_o`` (identity rows for groups of one); None for ``align=None``.
    """
    if align is None:
        return X, None
    n = X.shape[1]
    maps = np.tile(np.linspace(0.0, 1.0, n), (X.shape[0], 1))
    for g in np.unique(labels):
        rows = np.flatnonzero(labels == g)
        if rows.size > 1:
            maps[rows] = group_time_maps(X[rows], band)
    aligned = retime(X, maps)
    aligned[:, 0], aligned[:, -1] = X[:, 0], X[:, -1]  # ends kept exactly
    return aligned, maps


def aligned_groups(model: Any, X: FloatArray, T: FloatArray, goals: FloatArray | None,
                   align: str | None) -> _groups.DemoGroups:
    """The groups of a fit (:func:`tpdmp.estimators._groups.group_demos`), aligned if asked; sets the
    fitted ``align_`` and ``time_maps_`` of ``model`` (removes them for ``align=None``).

    Parameters
    ----------
    model : estimator
        Being fitted (its working copy).
    X : ndarray, shape (n_recordings, n, n_dofs)
        Resampled recordings.
    T : ndarray, shape (n_recordings, n_task_dims)
        Validated task parameters.
    goals : ndarray, shape (n_recordings, n_dofs), or None
    align : None or 'dtw'
        Validated.

    Returns
    -------
    DemoGroups
        ``group_demos(X, T, goals)`` for ``align=None`` (bit-identical to a fit without
        alignment); else its ``positions`` are the means of the re-timed recordings, and
        ``sd`` stays the spread at equal normalized time (timing included: what a new
        recording varies by about the model).
    """
    groups = _groups.group_demos(X, T, goals)  # the identity with one demo per task value
    if align is None:
        vars(model).pop("align_", None)
        vars(model).pop("time_maps_", None)
        return groups
    Xa, maps = align_groups(X, groups.labels, align)
    model.align_, model.time_maps_ = align, maps
    if groups.labels.shape[0] == groups.positions.shape[0]:
        return groups
    return groups._replace(positions=np.stack(
        [Xa[groups.labels == g].mean(axis=0) for g in range(groups.positions.shape[0])]))
