r"""Repeated task values: demonstrations recorded several times at one task value (issue 21).

*Not in the paper* (one demonstration per task value is the paper's special case). Users record
one situation several times on purpose, to show its variability. Every estimator groups its
demonstrations here, after resampling (:func:`tpdmp.core.dmp.resample_demos`) and before anything
else, with one pure function (:func:`group_demos`):

* **groups.** Two demos are *at the same task value* when every task dimension ``d`` differs by
  at most :data:`GROUP_TOL` times the demos' range ``r_d`` in it (``|T_a,d - T_b,d| <= GROUP_TOL
  r_d``); the groups are the connected components of that relation, numbered by their first
  member in the given order. At least two groups are needed (``ValueError`` naming
  ``task_params``).
* **what the model is fitted to.** One demo per group: the group's *mean motion*, the sample-wise
  mean of its resampled recordings (at equal normalized time), at the mean of its task values,
  with the mean of its goals (where goals are given; else the mean motion's last sample, which is
  the mean of the recordings' last samples). The estimators then see one demo per task value, as
  in the paper; :class:`tpdmp.TPDMP`'s demo correction is exact to the group mean, and
  ``reproduction_errors()`` measures against the group means.
* **the spread.** Per group, sample and DOF the sample standard deviation (``ddof = 1``) of its
  resampled recordings about their mean, ``group_sd_`` (0 for a group of one). It is the
  aleatoric part of the uncertainty band (:func:`aleatoric_sd`).

With one demo per task value (every group of one) the preprocessing is the identity: the arrays
given are returned themselves, so every output is bit-identical to a fit without this step.

Grouping uses the demos' range in every task dimension, so it does not depend on the units of
``T``. The tolerance is tight on purpose: task values measured by a sensor and meant to be
equal should be rounded to the sensor's resolution before ``fit`` (demos that differ by more are
distinct task values, as before).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from ..core.validation import FloatArray

#: Demos whose task values differ by at most this fraction of the demos' range, in every task
#: dimension, form one group (are "at the same task value").
GROUP_TOL = 1e-6


class DemoGroups(NamedTuple):
    """The demos grouped by task value (:func:`group_demos`).

    Attributes
    ----------
    positions : ndarray, shape (n_groups, n_steps, n_dofs)
        Mean motion of every group.
    task_params : ndarray, shape (n_groups, n_task_dims)
        Mean task value of every group.
    goals : ndarray, shape (n_groups, n_dofs), or None
        Mean goal of every group (None when no goals were given).
    labels : ndarray of int, shape (n_demos,)
        The group of every given demo.
    sd : ndarray, shape (n_groups, n_steps, n_dofs)
        Sample standard deviation of the group's recordings about their mean (0 for a group of
        one).
    """

    positions: FloatArray
    task_params: FloatArray
    goals: FloatArray | None
    labels: np.ndarray
    sd: FloatArray


def group_labels(task_params: FloatArray, tol: float = GROUP_TOL) -> np.ndarray:
    """The group of every demo: connected components of "within ``tol`` of the range".

    Parameters
    ----------
    task_params : ndarray, shape (n_demos, n_task_dims)
        Validated task parameters.
    tol : float
        Fraction of the demos' range per task dimension (:data:`GROUP_TOL`).

    Returns
    -------
    labels : ndarray of int, shape (n_demos,)
        ``0 .. n_groups - 1``, numbered by the first member of each group.
    """
    T = np.asarray(task_params, dtype=float)
    M = T.shape[0]
    span = np.ptp(T, axis=0)
    close = np.all(np.abs(T[:, None, :] - T[None, :, :]) <= tol * span, axis=2)  # (M, M)
    root = np.arange(M)
    while True:  # propagate the smallest index through the components
        new = np.array([root[close[o]].min() for o in range(M)])
        if np.array_equal(new, root):
            break
        root = new
    _, labels = np.unique(root, return_inverse=True)  # roots are first members: order kept
    return np.asarray(labels, dtype=np.int64).reshape(-1)


def group_demos(
    positions: FloatArray, task_params: FloatArray, goals: FloatArray | None = None,
    tol: float = GROUP_TOL,
) -> DemoGroups:
    """Group resampled demos by task value: the mean motion of each group and its spread.

    Parameters
    ----------
    positions : ndarray, shape (n_demos, n_steps, n_dofs)
        Resampled demonstrations (one time grid).
    task_params : ndarray, shape (n_demos, n_task_dims)
        Validated task parameters (repeated rows allowed).
    goals : ndarray, shape (n_demos, n_dofs), optional
    tol : float
        See :data:`GROUP_TOL`.

    Returns
    -------
    DemoGroups
        With every group of one, ``positions``, ``task_params`` and ``goals`` are the arrays
        given (the identity).

    Raises
    ------
    ValueError
        Fewer than two groups (``task_params``).
    """
    X = positions
    labels = group_labels(task_params, tol)
    G_n = int(labels.max()) + 1
    if G_n < 2:
        raise ValueError("task_params: every demo is at the same task value (one group of "
                         "repeated demos); at least two distinct task values are needed")
    if G_n == X.shape[0]:
        return DemoGroups(X, task_params, goals, labels, np.zeros_like(X))
    Xg = np.empty((G_n,) + X.shape[1:])
    sd = np.zeros_like(Xg)
    Tg = np.empty((G_n, task_params.shape[1]))
    Gg = None if goals is None else np.empty((G_n, goals.shape[1]))
    for g in range(G_n):
        rows = np.flatnonzero(labels == g)
        Xg[g] = X[rows].mean(axis=0)
        Tg[g] = task_params[rows].mean(axis=0)
        if Gg is not None and goals is not None:
            Gg[g] = goals[rows].mean(axis=0)
        if rows.size > 1:
            sd[g] = X[rows].std(axis=0, ddof=1)
    return DemoGroups(Xg, Tg, Gg, labels, sd)


def pooled_sd(group_sd: FloatArray, labels: np.ndarray) -> FloatArray:
    """Pooled within-group standard deviation per sample and DOF.

    ``sqrt(sum_g (n_g - 1) sd_g^2 / sum_g (n_g - 1))`` over the groups of two or more (0 when
    there is none).

    Parameters
    ----------
    group_sd : ndarray, shape (n_groups, n_steps, n_dofs)
    labels : ndarray of int, shape (n_demos,)

    Returns
    -------
    sd : ndarray, shape (n_steps, n_dofs)
    """
    dof = np.bincount(labels, minlength=group_sd.shape[0]) - 1.0
    total = float(dof.sum())
    if total <= 0:
        return np.zeros(group_sd.shape[1:])
    return np.sqrt(np.tensordot(dof, group_sd**2, axes=1) / total)


def predictive_factor(labels: np.ndarray) -> float:
    """What the pooled spread ``s`` is multiplied by to give a predictive sd for a new recording.

    A new recording at a group's task value differs from the model there (the group's mean of
    ``n_g`` recordings) by its own scatter plus the mean's error, variance ``sigma^2 (1 +
    1/n_g)``; ``s`` estimates ``sigma`` with ``nu = sum_g (n_g - 1)`` degrees of freedom, so the
    95 % prediction interval is ``+- t_{0.975, nu} s sqrt(1 + 1/n_g)`` (Student). The factor
    makes it ``+- z_{0.975} sd`` (the band's ``mean +- 2 sd`` convention):
    ``sqrt(1 + mean_g 1/n_g) t_{0.975, nu} / z_{0.975}`` (1.44 for 3 groups of 3, about 1 for many
    large groups).

    Parameters
    ----------
    labels : ndarray of int, shape (n_recordings,)

    Returns
    -------
    factor : float (nan without a group of two or more)
    """
    from scipy.stats import norm, t

    sizes = np.bincount(labels)
    nu = float(np.sum(sizes - 1))
    if nu <= 0:
        return float("nan")
    return float(np.sqrt(1.0 + np.mean(1.0 / sizes)) * t.ppf(0.975, nu) / norm.ppf(0.975))


def aleatoric_sd(model: Any, u: FloatArray) -> FloatArray:
    """The aleatoric floor of the band of ``model`` at normalized times ``u``: the pooled spread
    of its repeated demos (:func:`pooled_sd`) times :func:`predictive_factor`, linearly
    interpolated from its grid.

    The spread of the recordings at one task value is what a new recording there varies by
    whatever the model does; it is pooled over the groups (one number per sample and DOF, the
    same at every task value) because with a few recordings per group a per-group estimate is
    too noisy to interpolate over ``T``.

    Parameters
    ----------
    model : fitted estimator
    u : ndarray, shape (n,)
        Normalized times ``t / duration``.

    Returns
    -------
    sd : ndarray, shape (n, n_dofs)
        Zeros for a model without repeated demos (fitted with one demo per task value, or loaded
        from a file written before groups existed).
    """
    sd_g, labels = getattr(model, "group_sd_", None), getattr(model, "groups_", None)
    if sd_g is None or labels is None or labels.shape[0] == sd_g.shape[0]:
        return np.zeros((u.shape[0], int(model.n_dofs_)))
    pooled = pooled_sd(sd_g, labels) * predictive_factor(labels)
    grid = np.asarray(model.times_, dtype=float) / float(model.duration_)
    if u.shape == grid.shape and np.array_equal(u, grid):
        return pooled
    return np.stack([np.interp(u, grid, c) for c in pooled.T], axis=1)
