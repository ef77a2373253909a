r"""Calibrated predictive band: leave-one-demo-out errors grown with the task distance.

*Not in the paper.* See :mod:`tpdmp.estimators.uncertainty` for the equations and the public entry point
(:func:`tpdmp.estimators.uncertainty.trajectory_uncertainty`); this module computes the calibration of one
fitted model (:func:`calibration`, cached in the model's fitted state) and the band for one task
value (:func:`calibrated_sd`). Every estimator is accepted: the calibration only refits the
estimator on subsets of its own demonstrations and calls ``generate``.
"""

from __future__ import annotations

import warnings
from typing import Any, NamedTuple

import numpy as np

from ..core.validation import FloatArray

#: Multiplier of the leave-one-out scale. Chosen on the 'tune' half of
#: :mod:`tpdmp.datasets.families` only, by the rule of benchmarks/band_coverage.py (the smallest kappa
#: of its grid whose median coverage of the +-2 sd band over the tune families reaches 95 %
#: inside and outside: 0.5 gives 99.0 % / 95.1 %, 0.35 gives 98.6 % / 89.7 %).
KAPPA = 0.5
#: Exponent ``p`` of the growth outside the demonstrated set, ``g = (1 + d_hull / ell)^p``
#: (``ell`` = :attr:`Calibration.reach`). Chosen on the tune halves only (the hand-made
#: families' and the seed-18 generated families'), by the rule of benchmarks/band_coverage.py
#: ``--tune-growth``: the smallest ``p`` of its grid whose median coverage of the +-2 sd band
#: outside the demonstrated set reaches 85 % on both tune halves (p = 1.5 gives 98.2 % / 79.7 %,
#: p = 2 gives 98.4 % / 86.6 %); KAPPA kept. ``p = 0`` is the band before the growth law
#: (``kind='loo'``).
GROWTH_POWER = 2.0
#: Distances (in spreads) below this count as "at a demo" (no leave-one-out term).
AT_DEMO = 1e-9
#: Share of the estimated sensor noise (``noise_std_``) of the smoothed DOFs that the band keeps
#: everywhere: the error a smoothing spline leaves (fixed a priori, at most half the noise for a
#: smoother that averages over 4 or more samples; not tuned).
NOISE_SHARE = 0.5


class Calibration(NamedTuple):
    """What the band of one fitted model is built from (all on its demonstrated grid).

    Attributes
    ----------
    u : ndarray, shape (n,)
        Normalized time ``t / duration`` of the demonstrated grid.
    scale : ndarray, shape (2, n, n_dofs)
        Leave-one-out error per unit distance, ``a(u)``; index 0 with the goal given, 1 with the
        goal left to the model.
    residual : ndarray, shape (2, n, n_dofs)
        RMS over the demos of the model's own error at their own task parameters, ``r(u)``.
    noise : ndarray, shape (n_dofs,)
        ``NOISE_SHARE * noise_std_`` on the DOFs the model smoothed, else 0.
    task : ndarray, shape (n_demos, n_task_dims)
        The demos' task parameters.
    spread : ndarray, shape (n_task_dims,)
        Range of every task dimension over the demos (fallback ``max(|T|, 1)``).
    reach : float
        ``ell``, the RMS over the demos of their leave-one-out distances ``d_o`` (in spreads):
        how far from the others the leave-one-out errors were measured (1 with two demos; 1 if
        no demo is apart from the others).
    shapes : ndarray, shape (n_loo, 2, n, n_dofs)
        The signed leave-one-out errors per unit distance whose RMS over the first axis is
        ``scale`` (one row per demo apart from the others): the shapes of the model's error
        over time and DOFs, for :func:`error_shapes`.
    basis : str
        ``'leave-one-out'`` (3 or more demos), ``'other-demo'`` (2 demos: the error of holding
        the other demo), or ``'leave-one-out (k of M other-demo)'`` where ``k`` refits were
        refused (e.g. the other demos do not vary along a task dimension) and the nearest other
        demo was held instead.
    """

    u: FloatArray
    scale: FloatArray
    residual: FloatArray
    noise: FloatArray
    task: FloatArray
    spread: FloatArray
    reach: float
    shapes: FloatArray
    basis: str


def task_spread(task: FloatArray) -> FloatArray:
    """Range of every task dimension over the demos; ``max(|T_d|, 1)`` where it is 0."""
    span = task.max(axis=0) - task.min(axis=0)
    scale = np.maximum(np.abs(task).max(axis=0), 1.0)
    return np.where(span > 1e-12 * scale, span, scale)


def nearest_distance(T: FloatArray, task: FloatArray, spread: FloatArray) -> float:
    """Euclidean distance from ``T`` (D,) to the nearest row of ``task`` (M, D), in spreads."""
    z = (np.asarray(T, dtype=float)[None, :] - task) / spread
    return float(np.sqrt(np.einsum("ij,ij->i", z, z).min()))


def _refit(model: Any, keep: list[int]) -> Any:
    """The same estimator (same parameters) fitted on the demos ``keep`` of ``model``.

    The demos are the model's own resampled (and, where it applied, smoothed) ones, so smoothing
    is switched off for the refit: it sees the data the model was fitted to.
    """
    params = model.get_params()
    if "smoothing" in params:
        params["smoothing"] = None
    sub = type(model)(**params)
    demos = [np.array(model.positions_[o]) for o in keep]
    times = [np.array(model.times_) for _ in keep]
    kwargs: dict[str, Any] = {"goals": np.array(model.goals_[keep])}
    if hasattr(model, "goal_as_task_param_"):
        kwargs["goal_as_task_param"] = bool(model.goal_as_task_param_)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a refit on fewer demos may warn; its error is measured
        sub.fit(demos, np.array(model.task_params_[keep]), times, **kwargs)
    return sub


def _errors(gen: Any, T: FloatArray, o: int, model: Any) -> FloatArray:
    """Error (2, n, B) of ``gen`` at ``T`` against demo ``o`` of ``model``: goal given, free."""
    x_o = model.positions_[o]
    out = np.empty((2,) + x_o.shape)
    for j, goal in enumerate((model.goals_[o], None)):
        _, x = gen.generate(T, start=model.starts_[o], goal=goal)
        out[j] = x - x_o
    return out


def calibration(model: Any) -> Calibration:
    """The calibration of a fitted model (computed once, then read from its fitted state).

    Costs ``n_demos`` refits of the estimator on the first call (none with 2 demos).

    Parameters
    ----------
    model : fitted estimator
        A snapshot (:func:`tpdmp.estimators._shared.snapshot`): the cache goes to its fitted state.

    Returns
    -------
    Calibration
    """
    key = repr(sorted(model.get_params().items()))  # set_params without a refit: recompute
    cache = model.__dict__.get("_band_calibration")  # read once: another thread may replace it
    if cache is not None and cache[0] == key:
        return cache[1]
    task = np.array(model.task_params_, dtype=float)
    M = task.shape[0]
    spread = task_spread(task)
    own = np.stack([_errors(model, task[o], o, model) for o in range(M)])  # (M, 2, n, B)
    loo = np.empty_like(own)
    dist = np.empty(M)
    held = 0
    for o in range(M):
        rest = [p for p in range(M) if p != o]
        dist[o] = nearest_distance(task[o], task[rest], spread)
        gen = None
        if M >= 3:
            try:
                gen, T_o = _refit(model, rest), task[o]
            except ValueError:  # e.g. the other demos do not vary along a task dimension
                gen = None
        if gen is None:  # hold the nearest other demo: the model at its task value
            z = (task[rest] - task[o]) / spread
            gen, T_o = model, task[rest[int(np.argmin(np.einsum("ij,ij->i", z, z)))]]
            held += 1
        loo[o] = _errors(gen, T_o, o, model)
    use = dist > AT_DEMO
    if np.any(use):
        ratio = loo[use] / dist[use, None, None, None]
        scale = np.sqrt(np.mean(ratio * ratio, axis=0))
        reach = float(np.sqrt(np.mean(dist[use] ** 2)))
    else:
        ratio = np.zeros((0,) + own.shape[1:])
        scale = np.zeros(own.shape[1:])
        reach = 1.0
    residual = np.sqrt(np.mean(own * own, axis=0))
    u = np.asarray(model.times_, dtype=float) / float(model.duration_)
    noise = np.zeros(own.shape[-1])
    if hasattr(model, "noise_std_") and hasattr(model, "smoothed_dofs_"):
        noise = NOISE_SHARE * np.where(model.smoothed_dofs_, model.noise_std_, 0.0)
    basis = ("other-demo" if held == M else "leave-one-out" if held == 0
             else f"leave-one-out ({held} of {M} other-demo)")
    cal = Calibration(u, scale, residual, noise, task, spread, reach, ratio, basis)
    model._band_calibration = (key, cal)  # one tuple, assigned whole
    return cal


def growth(outside: float, reach: float, power: float = GROWTH_POWER) -> float:
    """Growth factor ``g = (1 + outside / reach)^power`` of the leave-one-out term.

    Parameters
    ----------
    outside : float
        Distance of the query from the demonstrated set (hull, in spreads; 0 inside).
    reach : float
        :attr:`Calibration.reach` (> 0).
    power : float
        :data:`GROWTH_POWER`; 0 gives 1 everywhere (the linear band, ``kind='loo'``).

    Returns
    -------
    float
        Exactly 1.0 inside (``outside = 0``) or for ``power = 0``.
    """
    if outside <= 0.0 or power == 0.0:
        return 1.0
    return float((1.0 + outside / reach) ** power)


def calibrated_sd(
    model: Any, T: FloatArray, t: FloatArray, tau: float, goal_given: bool,
    kappa: float = KAPPA, outside: float = 0.0, power: float = GROWTH_POWER,
) -> FloatArray:
    """Calibrated predictive sd (n_steps, n_dofs) of ``model.generate(T)`` on the grid ``t``.

    Parameters
    ----------
    model : fitted estimator (a snapshot)
    T : ndarray, shape (n_task_dims,)
    t : ndarray, shape (n_steps,)
        The generated grid (from 0 to ``tau``).
    tau : float
        Its duration.
    goal_given : bool
        Whether ``generate`` was given the goal (else the model's own goal).
    kappa : float
        Multiplier of the leave-one-out term.
    outside : float
        Distance of ``T`` from the demonstrated set (``model.task_distance(T)``, hull, spreads).
    power : float
        Exponent of the growth :func:`growth` (0: the linear band of ``kind='loo'``).

    Returns
    -------
    sd : ndarray, shape (n_steps, n_dofs)
    """
    cal = calibration(model)
    j = 0 if goal_given else 1
    d = nearest_distance(T, cal.task, cal.spread)
    scale, resid = _on_times(cal, t / tau, cal.scale[j]), _on_times(cal, t / tau, cal.residual[j])
    g = growth(outside, cal.reach, power)  # 1.0 inside: (kappa * d * 1.0) == kappa * d
    return np.sqrt((kappa * d * g * scale) ** 2 + resid**2 + cal.noise**2)


def _on_times(cal: Calibration, ut: FloatArray, values: FloatArray) -> FloatArray:
    """``values`` (n, B) on the calibration grid, linearly interpolated at ``ut`` (m,)."""
    if ut.shape == cal.u.shape and np.array_equal(ut, cal.u):
        return values
    return np.stack([np.interp(ut, cal.u, c) for c in values.T], axis=1)


def error_shapes(
    model: Any, T: FloatArray, t: FloatArray, tau: float, goal_given: bool,
    kappa: float = KAPPA, outside: float = 0.0, power: float = GROWTH_POWER,
) -> FloatArray:
    """The model's error at ``T`` as shapes over time and DOFs: ``Sigma = sum_k s_k s_k^T``.

    The leave-one-out term of :func:`calibrated_sd` as its measured signed errors,
    ``kappa d g l_o / sqrt(n_loo)`` per leave-one-out row ``l_o`` of
    :attr:`Calibration.shapes` (their correlation over time and between DOFs is the measured
    one), and the own-error and noise terms as one same-sign shape per DOF,
    ``sqrt(r_b^2 + noise_b^2)`` on DOF ``b``. On the calibration's grid the pointwise variance
    ``sum_k s_k(t, b)^2`` is ``calibrated_sd(...)**2`` (to rounding); between its points the
    shapes are interpolated linearly, the band's RMS is.

    Parameters
    ----------
    model, T, t, tau, goal_given, kappa, outside, power :
        As in :func:`calibrated_sd`.

    Returns
    -------
    shapes : ndarray, shape (n_loo + n_dofs, n_steps, n_dofs)
    """
    cal = calibration(model)
    j = 0 if goal_given else 1
    ut = t / tau
    c = kappa * nearest_distance(T, cal.task, cal.spread) * growth(outside, cal.reach, power)
    loo = [c / np.sqrt(cal.shapes.shape[0]) * _on_times(cal, ut, s[j]) for s in cal.shapes]
    own = np.sqrt(_on_times(cal, ut, cal.residual[j]) ** 2 + cal.noise**2)  # (m, B)
    B = own.shape[1]
    per_dof = np.zeros((B,) + own.shape)
    per_dof[np.arange(B), :, np.arange(B)] = own.T
    return np.concatenate([np.array(loo).reshape((-1,) + own.shape), per_dof])
