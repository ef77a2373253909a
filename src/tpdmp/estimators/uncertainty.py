r"""Trajectory uncertainty: a calibrated predictive band, and the GMR forcing variance.

*Not in the paper* (Pervez & Lee 2018 use only the GMR mean).

The calibrated band (:func:`trajectory_uncertainty`, every estimator)
---------------------------------------------------------------------
What the demonstrations leave undetermined is measured on the demonstrations themselves, by
leave-one-demo-out. For a fitted model with demos ``o = 1..M`` (task values ``T_o``, resampled
positions ``x_o(t)``, starts and goals):

* **distance.** Each task dimension is divided by its spread ``r_d`` (the range of the demos'
  values); ``d(T) = min_o |(T - T_o) / r|`` is the Euclidean distance to the *nearest demo* in
  these units: 0 at every demo's own ``T``, growing between the demos and outside them.
* **leave-one-out error.** For every demo ``o`` the same estimator (same parameters, the same
  resampled data, smoothing off because it was already applied) is fitted on the other demos and
  generates at ``T_o`` from ``x_o(0)``, with ``o``'s goal given and with the goal left to the
  model (predicted where goals are learned, else the mean goal of the others):
  ``e_o(t) = x^(-o)(t; T_o) - x_o(t)``, at distance ``d_o = d_{-o}(T_o)`` from the others.
  With ``M = 2`` no estimator can be fitted on one demo: ``e_o`` is then the error of
  **holding the other demo**, the model itself at the other demo's ``T_p`` with ``o``'s start
  (and goal), and ``d_o = |(T_o - T_p) / r|`` (= 1 for one task dimension): the band says the
  motion may change by as much per spread as the two demos differ. The same fall-back applies to
  a demo whose refit is refused (the others do not vary along a task dimension).
* **scale.** Per sample and DOF, ``a(t) = sqrt(mean_o (e_o(t) / d_o)^2)`` (the error per unit
  distance, RMS over the demos), separately for the two goal modes.
* **growth outside.** ``ell`` is the RMS of the ``d_o``: the distance at which the
  leave-one-out errors were measured. A query at hull distance ``h(T)``
  (:func:`tpdmp.estimators._distance.task_distance`: 0 inside the demonstrated set) gets the factor
  ``g(T) = (1 + h(T) / ell)^p`` with ``p`` = :data:`tpdmp.estimators._calibration.GROWTH_POWER` = 2
  (``g = 1`` inside). ``p = 1`` is the second-order Taylor bound: an extrapolation that is
  right to first order and misses the curvature ``c`` errs by ``(c / 2) h (h + ell)`` at
  ``h`` beyond the last demo, and by ``c ell^2`` at the left-out end demo (``a = c ell``),
  so ``e(h) = (a / 2) h (1 + h / ell)``; ``p = 2`` also lets the curvature grow beyond the
  demos (saturating and non-monotone laws), chosen on the tune halves (docs/trust.md).
* **band.**

  .. math::

      \mathrm{sd}(t, T) = \sqrt{(\kappa\, a(t)\, d(T)\, g(T))^2 + r(t)^2 + \nu^2},

  with ``r(t)`` the RMS over the demos of the model's own error at their own ``T`` (0 for a
  model that reproduces its demos: the band is then 0 there; Linear2S or TP-GMM, which do not,
  keep their own error), ``nu = 0.5 noise_std_`` on DOFs the model smoothed (the part of the
  sensor noise a smoothing spline leaves; 0 elsewhere) and ``kappa`` =
  :data:`tpdmp.estimators._calibration.KAPPA` = 0.5, fixed on the tuning half of
  :mod:`tpdmp.datasets.families` by the rule in ``benchmarks/band_coverage.py``. The goal mode of
  the call decides which ``a`` and ``r``: with ``goal`` given the goal's error is not part of
  the band; without it the model's own goal's error (its leave-one-out error where goals are
  learned) is. Other grids (``duration``, ``n_steps``) use ``a`` and ``r`` at equal normalized
  time ``t / duration``.

**Repeated task values** (:mod:`tpdmp.estimators._groups`, issue 21). A model fitted to several
recordings at one task value is fitted to their mean; how far the recordings scatter about it is
what a new recording varies by whatever the model does. The band then gets it as an aleatoric
floor, ``sd = sqrt(sd_band^2 + s_a(t)^2)``, with ``s_a = c s(t)``: ``s`` the within-group sample
standard deviation pooled over the groups (:func:`tpdmp.estimators._groups.pooled_sd`, the same at every
``T``: three recordings per group are too few to interpolate a per-group spread over ``T``), at
equal normalized time, and ``c = sqrt(1 + mean_g 1/n_g) t_{0.975, nu} / z_{0.975}``
(:func:`tpdmp.estimators._groups.predictive_factor`) so that ``mean +- 2 sd`` is the Student prediction
interval of a new recording at a group's task value (the group mean the model reproduces is
itself off by ``s / sqrt(n_g)``, and ``s`` has only ``nu = sum_g (n_g - 1)`` degrees of
freedom). The leave-one-out terms above are computed on the group means (one demo per
task value); a model without repeats has no floor (its ``sd`` is unchanged).

``sd`` is a standard deviation in the sense that ``mean +- 2 sd`` is meant to hold the true
motion about 95 % of the time; the coverage measured on the families (both halves) is in
``benchmarks/results/coverage.md`` and ``benchmarks/results/sealed/``. With two demos the band
is wide (nothing says how the motion bends between or beyond them). ``kind='loo'`` is the band
before the growth law (``p = 0``: linear in the distance everywhere), kept by name; inside the
demonstrated set the two are bit-identical. The
calibration costs ``M`` refits of the estimator on the first call (none for ``M = 2``) and is
kept in the fitted state; later calls cost about one ``generate``. The GMR variance is *not*
part of the band: with the default model it is not an error measure (at its own demos the model
is exact while the residual mixture's variance reaches 7 mm on the wave4 family) and the
leave-one-out error already measures the whole model.

The GMR forcing variance (:func:`forcing_variance_band`, ``kind='gmr'``)
------------------------------------------------------------------------

*Not in the paper* (Pervez & Lee 2018 use only the GMR mean). GMR gives, for every phase ``s``
and task value ``T``, the predictive variance ``Var[F | s, T]`` of the forcing term (paper
Sect. 2.2; :meth:`tpdmp.TPDMP.predict_forcing` with ``return_cov=True``). This module carries it
to the positions **by linearization, which here is exact**: the rollout of
:func:`tpdmp.core.dmp.rollout` (first-order hold of the sampled forcing term, exact integration) is
*affine* in the forcing samples of each DOF,

.. math::

    x_b = x_b^{(0)} + J F_b, \qquad J \in \mathbb R^{n \times n},

where ``x^(0)`` is the rollout with ``F = 0`` and column ``i`` of ``J`` is the response to a
unit forcing sample at step ``i`` (:func:`forcing_response`; ``J`` depends only on the DMP
constants, the duration and the sampling, not on the DOF or the task). With the forcing covariance
``C_b`` of DOF ``b`` over the ``n`` samples the position covariance is ``J C_b J^T``, exactly, for
any distribution of ``F`` with that covariance; no sampling is needed.

GMR gives only the *marginal* variance at each sample, not the correlation between samples, so a
choice is needed (parameter ``correlation``):

``'independent'``
    ``C_b = diag(var_b)``: independent steps. The position variance is ``sum_i J_ti^2 var_bi``.
    This narrows as the sampling gets finer (the DMP averages independent noise over more
    samples), so it is a *lower* bound of the spread of a smooth forcing error.
``'full'``
    ``C_b = sd_b sd_b^T``: fully correlated steps, i.e. the whole forcing curve is off by the same
    number of standard deviations, ``F = mean + z sd`` with one ``z ~ N(0, 1)`` per DOF. The
    position standard deviation is ``|J sd_b|``; it does not depend on the sampling and is the
    *upper* bound (Cauchy-Schwarz) of every correlation structure with these marginals.

With the terminal correction of the default model (:func:`tpdmp.core.dmp.terminal_coefficients`,
also linear in ``F``) ``J`` includes it, and the end of the motion has no variance.

DOFs are independent (one mixture per DOF). Goal and start are held fixed (for models that learn
the goal, at its GMR mean ``E[g | T]``); their uncertainty is not included. The bands are only as
good as the forcing variance: with the library's default :class:`tpdmp.TPDMP` it is the variance
of the mixture on the residual of the linear prior (the prior and the demo correction carry none),
so it is small and does not grow outside the demonstrated range; with ``tpdmp.PAPER_MODEL`` it is
the variance of the paper's whole mixture.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core import dmp
from ..core.validation import FloatArray, as_finite_array, check_bool, check_int, check_positive
from ._distance import model_task_distance, quiet, warn_extrapolation
from ._shared import snapshot

CORRELATIONS = ("independent", "full")


def forcing_response(
    n_steps: int, tau: float, dt: float, k: float = dmp.K_DEFAULT, d: float | None = None,
    alpha_s: float = dmp.ALPHA_S_DEFAULT, gating: bool = False, terminal: bool = False,
) -> FloatArray:
    """Response matrix ``J`` of the positions to the forcing samples (one DOF).

    :func:`tpdmp.core.dmp.rollout` with ``F0 = F[:-1]``, ``F1 = F[1:]`` returns
    ``x = x(F = 0) + J F`` for every forcing sequence ``F`` of shape (n_steps,): the rollout is
    linear in ``F`` (and in start and goal). Column ``i`` is the rollout of a unit forcing sample
    at step ``i`` with start = goal = 0.

    Parameters
    ----------
    n_steps : int
        Number of samples (>= 2).
    tau, dt : float
        Temporal scaling and sample spacing.
    k, d, alpha_s : float
        DMP constants (``d`` defaults to critical damping).
    gating : bool
        Include the ``(1 - s**10)`` gating (paper Sect. 6.2.2).
    terminal : bool
        Include the terminal correction (:func:`tpdmp.core.dmp.terminal_coefficients`, linear in
        ``F`` too): the end position and velocity then do not depend on ``F`` (``J[-1] = 0``).

    Returns
    -------
    J : ndarray, shape (n_steps, n_steps)
        ``J[t, i] = d x_t / d F_i``; lower triangular (``x_t`` depends only on ``F_0 .. F_t``,
        with ``J[0] = 0``) without the terminal correction.
    """
    n = check_int(n_steps, "n_steps", minimum=2)
    gating, terminal = check_bool(gating, "gating"), check_bool(terminal, "terminal")
    eye = np.eye(n)
    zero = np.zeros(n)
    x, xd = dmp.rollout(eye[:-1], eye[1:], zero, zero, tau, dt, k, d, alpha_s, gating=gating)
    if terminal:
        s = dmp.phase(np.arange(n, dtype=np.float64) * dt, tau, alpha_s)
        phi = dmp.terminal_basis(s, alpha_s, dmp.terminal_span(n))
        px, _ = dmp.rollout(phi[:-1], phi[1:], np.zeros(2), np.zeros(2), tau, dt, k, d, alpha_s,
                            gating=gating)
        x = x + px @ dmp.terminal_coefficients(x[-1], xd[-1], zero, n, tau, k, d, alpha_s,
                                               gating)
    return x


KINDS = ("calibrated", "loo", "gmr")


def trajectory_uncertainty(
    model: Any, task_params: Any, start: Any = None, goal: Any = None, duration: Any = None,
    n_steps: Any = None, correlation: str | None = None, kind: str = "calibrated",
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Mean trajectory and its calibrated predictive standard deviation.

    See the module docstring for the equations (``sd(t, T)`` from the leave-one-demo-out errors
    and the distance of ``T`` from the demos, plus the GMR forcing variance where the model has
    one). The first call on a fitted model computes its calibration (``n_demos`` refits of the
    same estimator on the other demos; none with two demos) and stores it in the fitted state;
    later calls cost about one ``generate``.

    Parameters
    ----------
    model : fitted estimator
        Any tpdmp estimator (:class:`tpdmp.TPDMP` and every baseline) for
        ``kind='calibrated'``; a model whose ``predict_forcing`` supports ``return_cov=True``
        (:class:`tpdmp.TPDMP`) for ``kind='gmr'``.
    task_params : array_like, shape (n_task_dims,)
        Fixed task parameters.
    start, goal, duration, n_steps :
        As in :meth:`tpdmp.BaseTaskDMP.generate`. With ``goal`` given the band is the one
        calibrated with the goal given (the goal's own error is then not part of it); without,
        the model's own goal's error is.
    correlation : {'independent', 'full'}, optional
        ``kind='gmr'`` only (default 'independent'): correlation of the GMR forcing term between
        samples (see :func:`forcing_variance_band`). Refused with ``kind='calibrated'``, which
        has no such choice.
    kind : {'calibrated', 'loo', 'gmr'}
        ``'calibrated'`` (default): the predictive band, growing with the distance outside the
        demonstrated set; ``'loo'``: the same band linear in the distance everywhere (the
        default before the growth law; equal inside the demonstrated set); ``'gmr'``: only the
        GMR forcing variance propagated through the DMP, :func:`forcing_variance_band` (the
        output of this function before the calibrated band existed).

    Returns
    -------
    times : ndarray, shape (n_steps,)
    mean : ndarray, shape (n_steps, n_dofs)
        Equal to ``model.generate(task_params, ...)``.
    sd : ndarray, shape (n_steps, n_dofs)
        Standard deviation of each position (zero at ``t = 0`` and, where the model reproduces
        its demos, at their own task parameters).

    Warns
    -----
    ExtrapolationWarning
        Once, when ``task_params`` is beyond :data:`tpdmp.estimators._distance.EXTRAPOLATION_THRESHOLD`
        (``model.task_distance``); never from the calibration's refits.
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    if correlation is not None and correlation not in CORRELATIONS:
        raise ValueError(f"correlation must be one of {CORRELATIONS}, got {correlation!r}")
    if kind == "gmr":
        return forcing_variance_band(model, task_params, start, goal, duration, n_steps,
                                     "independent" if correlation is None else correlation)
    if correlation is not None:
        raise ValueError("correlation applies to kind='gmr' only (the GMR forcing variance); "
                         "the calibrated band has no correlation choice")
    from ._calibration import GROWTH_POWER, calibrated_sd

    if not all(hasattr(model, a) for a in ("generate", "get_params", "_check_fitted")):
        raise ValueError(f"model must be a tpdmp estimator, got {type(model).__name__}")
    model = snapshot(model)  # one model throughout, even if another thread re-fits it
    model._check_fitted()
    T = _fixed_task(task_params)
    distance = float(model_task_distance(model, T))  # validates T; one warning per call
    with quiet():  # generate and the leave-one-out refits would warn again
        t, mean = model.generate(T, start=start, goal=goal, duration=duration, n_steps=n_steps)
        tau = float(model.duration_ if duration is None else duration)
        sd = calibrated_sd(model, T, t, tau, goal is not None, outside=distance,
                           power=GROWTH_POWER if kind == "calibrated" else 0.0)
        sd = _with_aleatoric(model, sd, t / tau)
    warn_extrapolation(distance)
    return t, mean, sd


def _with_aleatoric(model: Any, sd: FloatArray, u: FloatArray) -> FloatArray:
    """``sqrt(sd^2 + sd_a^2)`` with the aleatoric floor ``sd_a`` of repeated task values
    (:func:`tpdmp.estimators._groups.aleatoric_sd`); ``sd`` itself for a model without repeats."""
    from ._groups import aleatoric_sd

    labels = getattr(model, "groups_", None)
    if labels is None or labels.shape[0] == model.n_demos_:
        return sd
    return np.sqrt(sd**2 + aleatoric_sd(model, u) ** 2)


def _fixed_task(task_params: Any) -> FloatArray:
    T = np.asarray(task_params, dtype=float)
    if T.ndim > 1 or callable(task_params):
        raise ValueError("task_params must be one fixed task vector of shape (n_task_dims,)")
    return T


def _gmr_sd(model: Any, T: FloatArray, t: FloatArray, tau: float, correlation: str,
            ) -> FloatArray:
    """The GMR forcing variance of ``model`` at ``T`` propagated to the positions on ``t``."""
    s = dmp.phase(t, tau, model.alpha_s)
    try:
        _, var = model.predict_forcing(s, T, return_cov=True)
    except ValueError as exc:
        raise ValueError(f"{type(model).__name__} gives no forcing-term variance: {exc}") from exc
    key = (t.shape[0], tau, float(t[1] - t[0]), model.k, model.d_, model.alpha_s, model.gating,
           model._terminal_active())
    cache = model.__dict__.get("_response_cache")  # read once: another thread may replace it
    if cache is None or cache[0] != key:
        cache = model._response_cache = (key, forcing_response(*key))  # one tuple, whole
    J = cache[1]
    var = np.maximum(np.asarray(var, dtype=float), 0.0)
    if correlation == "independent":
        return np.sqrt((J * J) @ var)
    return np.abs(J @ np.sqrt(var))


def forcing_variance_band(
    model: Any, task_params: Any, start: Any = None, goal: Any = None, duration: Any = None,
    n_steps: Any = None, correlation: str = "independent",
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Mean trajectory and its standard deviation from the GMR forcing variance only.

    See the module docstring ("The GMR forcing variance") for the propagation (exact, through
    the linear rollout) and the two ``correlation`` choices. This is *not* a predictive band: it
    does not grow away from the demos (:func:`trajectory_uncertainty` is).

    Parameters
    ----------
    model : estimator
        A fitted DMP-based model whose ``predict_forcing`` supports ``return_cov=True``
        (:class:`tpdmp.TPDMP`).
    task_params : array_like, shape (n_task_dims,)
        Fixed task parameters.
    start, goal, duration, n_steps :
        As in :meth:`tpdmp.BaseTaskDMP.generate`.
    correlation : {'independent', 'full'}
        Correlation of the forcing term between samples.

    Returns
    -------
    times : ndarray, shape (n_steps,)
    mean : ndarray, shape (n_steps, n_dofs)
        Equal to ``model.generate(task_params, ...)``.
    sd : ndarray, shape (n_steps, n_dofs)
        Standard deviation of each position (zero at ``t = 0``).

    Warns
    -----
    ExtrapolationWarning
        Once, when ``task_params`` is beyond :data:`tpdmp.estimators._distance.EXTRAPOLATION_THRESHOLD`
        (``model.task_distance``).
    """
    if correlation not in CORRELATIONS:
        raise ValueError(f"correlation must be one of {CORRELATIONS}, got {correlation!r}")
    check_supported(model, "gmr")
    model = snapshot(model)  # one model throughout, even if another thread re-fits it
    model._check_fitted()
    T = _fixed_task(task_params)
    distance = float(model_task_distance(model, T))  # validates T; one warning per call
    with quiet():  # generate and predict_forcing would warn again
        t, mean = model.generate(T, start=start, goal=goal, duration=duration, n_steps=n_steps)
        tau = float(model.duration_ if duration is None else duration)
        sd = _gmr_sd(model, T, t, tau, correlation)
    warn_extrapolation(distance)
    return t, mean, sd


def check_supported(model: Any, kind: str = "calibrated") -> None:
    """Refuse a model a band does not apply to (before any work).

    Parameters
    ----------
    model : estimator
    kind : {'calibrated', 'loo', 'gmr'}
        The band (:func:`trajectory_uncertainty`): the calibrated bands apply to every tpdmp
        estimator, the GMR forcing variance to models that have one (:class:`tpdmp.TPDMP`).

    Raises
    ------
    ValueError
        ``model`` is not a tpdmp estimator, or has no forcing-term variance for ``'gmr'``.
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    if not all(hasattr(model, a) for a in ("generate", "get_params", "_check_fitted")):
        raise ValueError(f"model must be a tpdmp estimator, got {type(model).__name__}")
    if kind == "gmr" and (not getattr(model, "has_forcing_variance", False)
                          or not hasattr(model, "k")):
        raise ValueError(
            f"the GMR forcing-variance band is not available for {type(model).__name__}: only "
            "TPDMP (gmr1s) has a forcing-term variance (the calibrated band applies to every "
            "estimator)")


def nominal_level(n_std: Any) -> float:
    """Probability mass of a Gaussian within ``+- n_std`` standard deviations.

    Parameters
    ----------
    n_std : float or array_like
        Half-widths in standard deviations (> 0).

    Returns
    -------
    float or ndarray
        ``erf(n_std / sqrt(2))``: 0.6827 for 1, 0.9545 for 2.
    """
    from scipy.special import erf

    z = as_finite_array(n_std, "n_std")
    if np.any(z <= 0):
        raise ValueError(f"n_std must be > 0, got {n_std!r}")
    out = erf(z / np.sqrt(2.0))
    return float(out) if out.ndim == 0 else out


#: Nominal levels of the coverage curve (:func:`observed_coverage`): 50 %, 1 sd, 80 %, 90 %,
#: 2 sd (the +-2 sd band of the coverage tables) and 99 %.
COVERAGE_LEVELS = (0.5, float(nominal_level(1.0)), 0.8, 0.9, float(nominal_level(2.0)), 0.99)


def observed_coverage(
    errors: Any, sd: Any, levels: Any = COVERAGE_LEVELS, atol: Any = 0.0,
) -> FloatArray:
    """Observed coverage of Gaussian bands ``+- z sd`` at nominal levels (a calibration check).

    For every nominal level ``p`` the half-width is ``z_p = Phi^-1((1 + p) / 2)`` standard
    deviations (1.96 for 95 %, 1 for 68.27 %); the observed coverage is the fraction of entries
    with ``|errors| <= z_p sd + atol``. A calibrated Gaussian band gives ``observed = p``: plotted
    against ``p`` (:func:`tpdmp.plot.plot_coverage`) the curve lies on the diagonal, below it
    where the band is too narrow.

    Parameters
    ----------
    errors : array_like, shape (...)
        Errors of the predicted mean against the truth (e.g. ``mean - x_true``, any shape).
    sd : array_like, same shape as ``errors``
        The predicted standard deviations (>= 0).
    levels : array_like, shape (n_levels,)
        Nominal levels in (0, 1).
    atol : float or array_like broadcastable to ``errors``
        Added to every half-width (>= 0): e.g. a rounding allowance so that entries both pin
        exactly (error and sd at rounding level) count as covered.

    Returns
    -------
    observed : ndarray, shape (n_levels,)
        Fraction of the entries inside each band.
    """
    from scipy.special import ndtri

    e = np.abs(as_finite_array(errors, "errors"))
    s = as_finite_array(sd, "sd")
    if s.shape != e.shape:
        raise ValueError(f"sd must have the shape of errors {e.shape}, got {s.shape}")
    if e.size == 0:
        raise ValueError("errors must not be empty")
    if np.any(s < 0):
        raise ValueError("sd must be >= 0")
    p = as_finite_array(levels, "levels", ndim=1)
    if p.size == 0 or np.any((p <= 0) | (p >= 1)):
        raise ValueError(f"levels must be a non-empty sequence in (0, 1), got {levels!r}")
    tol = as_finite_array(atol, "atol")
    if np.any(tol < 0):
        raise ValueError("atol must be >= 0")
    try:
        tol = np.broadcast_to(tol, e.shape)
    except ValueError:
        raise ValueError(f"atol must broadcast to the shape of errors {e.shape}, got "
                         f"{tol.shape}") from None
    z = ndtri(0.5 * (1.0 + p))
    return np.array([np.mean(e <= zi * s + tol) for zi in z])


def band_label(model: Any, kind: str = "calibrated", n_std: float = 2.0) -> str:
    """What the ``sd`` of :func:`trajectory_uncertainty` is for ``model``, in a few words (figure
    titles and the CLI).

    Parameters
    ----------
    model : estimator
        One :func:`check_supported` accepts for ``kind``.
    kind : {'calibrated', 'loo', 'gmr'}
    n_std : float
        Half-width of the drawn band in sd: its nominal level for ``'calibrated'`` and ``'loo'``
        (:func:`nominal_level`, e.g. 95 % for 2).

    Returns
    -------
    str
        e.g. ``'95 % predictive band (+-2 sd, calibrated by leave-one-demo-out)'`` (``'...
        calibrated by holding the other demo'`` with two demos,
        :class:`tpdmp.estimators._calibration.Calibration`'s ``basis``; the calibration is
        computed here if it was not), or for ``'gmr'`` e.g.
        ``'GMR variance of the residual mixture, not a predictive band'`` (the default
        :class:`tpdmp.TPDMP`: the linear prior and the demo correction carry no variance).
    """
    check_supported(model, kind)
    if kind in ("calibrated", "loo"):
        from ._calibration import calibration

        level = 100.0 * nominal_level(check_positive(n_std, "n_std"))
        digits = 0
        while digits < 6 and f"{level:.{digits}f}" == "100" + ("." + "0" * digits if digits else ""):
            digits += 1
        model = snapshot(model)
        model._check_fitted()
        with quiet():  # the leave-one-out refits generate outside their own demos
            basis = calibration(model).basis
        how = ("holding the other demo" if basis == "other-demo" else
               "leave-one-demo-out" if basis == "leave-one-out" else basis.replace(
                   "leave-one-out", "leave-one-demo-out"))
        grows = "" if kind == "calibrated" else ", linear in the distance"
        return (f"{level:.{digits}f} % predictive band (+-{n_std:g} sd, calibrated by {how}"
                f"{grows})")
    options = model.get_params().get("options") or {}
    what = ("the paper's mixture" if options.get("prior") == "none"
            else "the residual mixture")
    return f"GMR variance of {what}, not a predictive band"
