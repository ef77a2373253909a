r"""The task parameters of a motion in progress, from its first part (issue 19 item 4).

*Not in the paper.* A fitted estimator maps task parameters ``T`` to a motion ``x(t; T)`` from a
given start. Given the first part of an observed motion, times ``t_i`` and positions ``y_i``
(``i = 0 .. n - 1``, the motion starting at ``y_0`` at ``t_0``), :func:`infer_task` returns the
``T`` whose generated motion, from the same start, explains the observed part best in least
squares, and its uncertainty::

    T_hat = argmin_T  sum_i sum_b ((x_b(t_i - t_0; T) - y_ib) / r_b)^2

with ``r_b`` the demonstrated range of DOF ``b`` (every DOF counts in relative terms, whatever
its units). The motion is the estimator's own ``generate(T, start=y_0, goal=..., duration=...)``:
the demonstrated duration and the goal the model aims at for ``T`` (learned, or the mean
demonstrated goal) unless they are given.

Search (in task coordinates ``z = (T - c) / w``, ``c`` the centre and ``w`` the spread of the
demos' task values per dimension, :func:`tpdmp.estimators._distance.task_spread`):

1. a coarse grid over the demonstrated box widened by ``widen`` spreads on each side
   (:data:`GRID_POINTS` per dimension), evaluated in one batch on a coarse integration grid
   (at most :data:`COARSE_INTERVALS` sample intervals over the observed part); equal costs
   (to :data:`TIE_BREAK`) go to the point nearest the centre;
2. Levenberg-Marquardt from each of the best :data:`MAX_STARTS` local minima of the grid (no
   axis neighbour costs less) whose cost is within :data:`START_RATIO` times the best, on the
   model's own time grid, with a forward-difference Jacobian (step :data:`FD_STEP` spreads),
   first damping :data:`LM_LAMBDA0`, the iterate clipped to the widened box (a coordinate at a
   bound where the cost falls outwards is held there and the step solved for the others),
   until a step is below :data:`XTOL` spreads or no decrease of the cost is resolvable from
   rounding (:data:`COST_FLOOR`); the lowest cost wins.

The motion of a candidate ``T`` is computed on the observed part only, for a whole batch of
candidates at once: the forcing term of ``predict_forcing`` at the phases of the part, the goal
as ``generate`` aims at it, and :func:`tpdmp.core.dmp.rollout` (the DMP is independent per DOF, so the
candidates are stacked as extra DOFs), read at the observed times by cubic Hermite interpolation
from the positions and velocities on the grid (exact at grid points). This is ``generate``'s own
computation where the observed part lies before anything that depends on the rest of the motion;
where it does not (the terminal correction of the last tenth of the motion, a goal that changes
along the motion as GPR1S's), the estimate is checked: the prefix at the estimate is compared
with ``generate``'s, and if they differ by more than :data:`CHECK_RTOL` of a DOF's range the
whole search (grid and Levenberg-Marquardt) is repeated with ``generate`` itself for every
candidate (slower; the result's ``path`` says which was used).

Uncertainty (``cov``). At the estimate, with ``J`` the Jacobian of the weighted residuals ``r``
(``N = n x n_dofs`` of them) with respect to ``T`` and ``J^+`` its pseudo-inverse, the residual
of every DOF ``b`` is split into a white part (sensor noise) and a smooth part (the model's
misfit of this motion, correlated over the whole part)::

    sigma_b^2 = sum_i (r_{i+1,b} - r_{i,b})^2 / (2 (n - 1))          (first differences)
    E_b       = max(sum_i r_{i,b} r_{i+1,b} - 2 sigma_b^2 sqrt(n - 1), 0)   (lag-1 products)
    cov       = J^+ diag(sigma_b^2) J^+^T + (sum_b E_b) (J^T J)^-1

For white noise of variance ``sigma_b^2`` the differences estimate it and the lag-1 sum is
``0 +- sigma_b^2 sqrt(n - 1)``, so ``E_b`` is 0 but in about 2 % of cases and ``cov`` is the
least-squares covariance with that noise in each DOF (``sigma^2 (J^T J)^-1`` if it is the
same). For a smooth misfit the lag-1 sum is its energy ``|e|^2``; it is counted as *one*
sample of that energy, the Cauchy-Schwarz bound ``|delta T| <= |e| / sigma_min(J)`` on the shift
a misfit ``e`` can cause, not as ``N`` independent errors. Both parts are seen only through the
residual, which is orthogonal to the columns of ``J``: a model error that looks exactly like a
change of ``T`` is invisible to any fit of this kind.

The model error (``uncertainty='calibrated'``, the default). Linearized at the truth, the
observed part is ``y = x(T*) + e + eps`` with ``e`` the model's error at ``T*`` (systematic,
correlated over the whole part) and ``eps`` the sensor noise, so ``T_hat - T* = J^+ e + J^+
eps`` and ``Var(T_hat) = J^+ Sigma_noise J^+^T + J^+ Sigma_model J^+^T``. The calibrated band of
:mod:`tpdmp.estimators.uncertainty` is the pointwise sd ``m_b(t)`` of ``e`` at the estimate
(leave-one-demo-out errors grown with the distance). Its correlation is not white: ``e`` of one
DOF has the same sign over stretches of the motion. With :data:`MODEL_SHAPES` ``'same-sign'``
every DOF's error is taken as one error of that shape, ``Sigma_model = sum_b c^2 m_b m_b^T``
(full correlation over time, none between DOFs); with ``'measured'`` the correlation is the
leave-one-out errors' own (:func:`tpdmp.estimators._calibration.error_shapes`). Either way ``J^+
Sigma_model J^+^T = sum_k (J^+ s_k)(J^+ s_k)^T`` over the shapes ``s_k``. The multiplier ``c``
(:data:`MODEL_SCALE`) and the choice of correlation were made on the tune halves only
(benchmarks/task_inference.py, its rule): ``'measured'`` with ``c = 4``, the smallest scale
whose ``+-2 sd`` held the truth in at least 95 % of the identifiable cases on both tune sets
(``'same-sign'`` reached it there too, with a larger median sd). ``c > 1`` says that the band at
the estimate under-states the error that matters here: the band is calibrated on whole motions
and inside the demonstrated set holds less than its nominal rate (87.6 % sealed, the uncertainty
page).

Settings. The tuned choices (the model error's correlation and multiplier, the weighting, the
identifiability rule) are one immutable :class:`_Settings`, :data:`DEFAULT_SETTINGS` unless
another is passed to :func:`infer_task` (its private ``settings``; the benchmark's tune mode
does): nothing is read from module state at call time, so calls in concurrent threads with
different settings give each its own serial result.

Directions the part does not determine. Where ``J`` has rank below ``n_task_dims`` (singular
values below :data:`RANK_RTOL` of the largest), or the residual's covariance (white and smooth
parts, without the model error) gives a direction an sd above :data:`IDENTIFIABLE_SD` spreads,
the observed part does not say where ``T`` lies along it: the estimate is set to the demos'
mean task value along those directions and Levenberg-Marquardt refits the others on that
subspace. The fallback is kept if those directions are still undetermined at its point (the
model is nonlinear in ``T``: where they are not, the data tell the mean from the least-squares
estimate, and the least-squares estimate stays). ``identifiable`` is False for every task
dimension whose residual sd exceeds :data:`IDENTIFIABLE_SD` spreads (infinite on the null
space), and ``cov`` keeps the honest, huge or infinite, values.

Observations in other coordinates (:class:`Frame`): :class:`tpdmp.estimators.pose.PoseDMP` compares
poses, the wrapped estimator's motion starting at the tangent coordinates of the observed first
pose for each candidate's goal, a quaternion's residual being the rotation vector
``2 log(q_model q_obs*)``; TP-GMM, not a DMP, gives its regression ``E[x | t]`` at the observed
times directly (``direct``), with its start frame at the first observation or where it is given.

Why least squares on the positions, and not TPDMP's density over ``(s, T, F)``: the forcing
values of an observed part need its second derivative, ``F = (tau^2 xdd + d tau xd - k (g - x) +
k (g - x0) s) / (k s)``; finite differences turn sensor noise ``sigma`` into forcing noise
``sqrt(6) sigma tau^2 / (dt^2 k s)``, 0.025 at the start and 0.39 at 60 % of the motion for 1 mm
at 10 ms with ``tau = 1``, ``k = 1000``, ``alpha_s = ln 100``: the size of the forcing term itself
(about ``g - x0``). And the default TPDMP's forcing term is a linear prior plus the mixture's GMR
of its residual plus a demo correction, so the mixture's likelihood is not the likelihood of the
motions it generates. The positions are what is observed, and what every estimator predicts.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from ..core import dmp
from ..core.validation import (
    FloatArray,
    as_finite_array,
    as_seconds,
    check_finite_result,
    check_max_abs,
    check_vector,
)
from ._distance import quiet, task_spread

#: fewest observed samples :func:`infer_task` accepts
MIN_SAMPLES = 5
#: most observed samples it accepts (2**18: 26 s at 10 kHz). The residual, its Jacobian and the
#: model-error shapes are arrays of ``n * n_dofs`` per task dim or demo (at this cap, 7 DOFs and
#: a 3-D task about 45 MB each); a longer part is refused with a ValueError naming ``times``
#: rather than growing without bound (decimate it: every k-th sample keeps its information but
#: for the averaging of sensor noise)
MAX_SAMPLES = 1 << 18
#: floats per block of the coarse grid's residuals (32 MB): the grid's candidates are
#: evaluated this many samples x DOFs at a time (all at once for parts of up to 2**22 / 125
#: values, every part of the benchmark), so the grid's memory does not grow with its size
GRID_BLOCK = 1 << 22
#: default widening of the searched box beyond the demonstrated one, in spreads per side
WIDEN = 0.5
#: coarse-grid points per task dimension, for 1, 2, 3 task dimensions (3 beyond)
GRID_POINTS = (17, 9, 5)
#: most sample intervals over the observed part in the coarse-grid stage
COARSE_INTERVALS = 64
#: Levenberg-Marquardt runs from at most this many local minima of the coarse grid, those of
#: a cost within START_RATIO times the best
MAX_STARTS = 3
START_RATIO = 10.0
#: relative penalty on ``|z|^2`` in the coarse grid's choice: equal costs go to the centre
TIE_BREAK = 1e-9
#: Levenberg-Marquardt stops when a step is below this, in spreads
XTOL = 1e-9
#: most Levenberg-Marquardt iterations
MAX_ITER = 50
#: Levenberg-Marquardt's first damping (relative to ``diag(J^T J)``). The search starts at a
#: grid point near a minimum, where the Gauss-Newton step is good and damping only slows it:
#: ``lam`` shortens a step by about ``lam / (1 + lam)``, so from ``1e-3`` (divided by 10 per
#: accepted step) an affine model took three evaluations to go below XTOL, from ``1e-6`` two
#: (it is multiplied by 10 after a rejected step as before)
LM_LAMBDA0 = 1e-6
#: a rejected step whose predicted decrease of the cost (the linear model's, ``|r|^2 - |r + J
#: step|^2``) is below ``2 COST_FLOOR eps sqrt(N) |r|`` ends the search as converged: every
#: residual is computed to a few ``eps`` of its DOF's range, which puts the cost's rounding at
#: ``2 eps |r| sqrt(N)`` times a few, so no decrease is resolvable from there (before, the damping
#: was raised by 10 per rejection until a step fell below XTOL, up to 12 evaluations of noise)
COST_FLOOR = 16.0
#: forward-difference step of the Jacobian, in spreads (the prefix is smooth in T; the
#: difference quotient's truncation error is O(FD_STEP), its rounding error O(1e-16 / FD_STEP))
FD_STEP = 1e-6
#: the batched prefix must equal generate's at the estimate to this fraction of each DOF's range
CHECK_RTOL = 1e-8
_EPS = float(np.finfo(float).eps)
#: the choices of ``uncertainty``
UNCERTAINTIES = ("calibrated", "residual")
#: the choices of :attr:`_Settings.shapes`, :attr:`_Settings.weights`, :attr:`_Settings.identify`
SHAPES_CHOICES = ("measured", "same-sign")
WEIGHTS_CHOICES = ("none", "band", "gls")
IDENTIFY_CHOICES = ("residual", "white", "off")
#: The default settings (:data:`DEFAULT_SETTINGS`), one name each for the documentation; the
#: library reads them only once, here: reassigning a name changes nothing (give another
#: :class:`_Settings` to :func:`infer_task` instead). Multiplier of the calibrated band's model
#: error in ``cov`` (``uncertainty='calibrated'``):
MODEL_SCALE = 4.0
#: how that model error is correlated: ``'measured'``, the band's leave-one-out error shapes
#: (:func:`tpdmp.estimators._calibration.error_shapes`), or ``'same-sign'``, the band's sd as one error of
#: the same sign over the part per DOF
MODEL_SHAPES = "measured"
#: ``'none'``: the residuals as they are; ``'band'``: refitted divided by the calibrated band
#: at the first estimate; ``'gls'``: refitted whitened by the noise plus the measured
#: model-error shapes. Neither lowered the error on the tune halves (benchmarks/task_inference.py,
#: the weighting rule; results/task_inference_tune_weights.md): kept for that comparison only
WEIGHTS = "none"
#: which covariance decides ``identifiable``: ``'residual'`` (white and smooth parts),
#: ``'white'`` (the white part), ``'off'`` (only the null space of ``J``)
IDENTIFY = "residual"
#: a direction of ``T`` whose sd exceeds this many spreads counts as not determined by the
#: observed part (``identifiable``; the estimate falls back to the demos' mean along it)
IDENTIFIABLE_SD = 0.5
#: singular values of the Jacobian below this fraction of the largest count as zero
RANK_RTOL = 1e-10


class _Settings(NamedTuple):
    """The tuned choices of :func:`infer_task`, immutable and passed down explicitly (no module
    state is read at call time, so concurrent calls with different settings do not interact).
    Build one with :func:`make_settings` (validated); :data:`DEFAULT_SETTINGS` holds the defaults.

    Attributes
    ----------
    shapes : {'measured', 'same-sign'}
        Correlation of the calibrated model error (:data:`MODEL_SHAPES`).
    scale : float
        Its multiplier, finite and >= 0 (:data:`MODEL_SCALE`).
    weights : {'none', 'band', 'gls'}
        Weighting of the residuals (:data:`WEIGHTS`).
    identify : {'residual', 'white', 'off'}
        The covariance that decides ``identifiable`` (:data:`IDENTIFY`).
    """

    shapes: str
    scale: float
    weights: str
    identify: str


def make_settings(shapes: Any = MODEL_SHAPES, scale: Any = MODEL_SCALE, weights: Any = WEIGHTS,
             identify: Any = IDENTIFY) -> _Settings:
    """Validated :class:`_Settings` (the defaults for what is not given).

    Parameters
    ----------
    shapes : {'measured', 'same-sign'}
    scale : float
        Finite, >= 0.
    weights : {'none', 'band', 'gls'}
    identify : {'residual', 'white', 'off'}

    Returns
    -------
    _Settings

    Raises
    ------
    ValueError
        A value not among its choices, or ``scale`` not a finite number >= 0 (named).
    """
    for name, value, choices in (("shapes", shapes, SHAPES_CHOICES),
                                 ("weights", weights, WEIGHTS_CHOICES),
                                 ("identify", identify, IDENTIFY_CHOICES)):
        if not isinstance(value, str) or value not in choices:
            raise ValueError(f"settings.{name} must be one of {choices}, got {value!r}")
    if isinstance(scale, bool) or not isinstance(scale, (int, float, np.floating, np.integer)):
        raise ValueError(f"settings.scale must be a number, got {scale!r}")
    if not (math.isfinite(float(scale)) and float(scale) >= 0.0):
        raise ValueError(f"settings.scale must be finite and >= 0, got {scale!r}")
    return _Settings(shapes, float(scale), weights, identify)


def _check_settings(value: Any) -> _Settings:
    """``value`` if it is a valid :class:`_Settings` (ValueError naming ``settings``)."""
    if not isinstance(value, _Settings):
        raise ValueError(f"settings must be a _Settings (tpdmp.estimators._infer.make_settings), "
                         f"got {type(value).__name__}")
    return make_settings(*value)


#: the settings :func:`infer_task` uses unless given others (the tuned choices above)
DEFAULT_SETTINGS = make_settings()


class TaskEstimate(NamedTuple):
    """The result of :meth:`tpdmp.BaseTaskDMP.infer_task`.

    Attributes
    ----------
    task_params : ndarray, shape (n_task_dims,)
        The task parameters whose motion explains the observed part best (least squares).
    cov : ndarray, shape (n_task_dims, n_task_dims)
        Their covariance (white residual plus smooth misfit, see :mod:`tpdmp.estimators._infer`); infinite
        entries in directions the observed part does not determine.
    sd : ndarray, shape (n_task_dims,)
        ``sqrt(diag(cov))``.
    residual_rms : ndarray, shape (n_dofs,)
        Root mean square of ``x(t_i; T_hat) - y_i`` per DOF, in the DOF's units.
    n_used : int
        Observed samples used (all of them).
    converged : bool
        The last Levenberg-Marquardt step was below :data:`XTOL` spreads, or no decrease of
        the cost was resolvable from its rounding (:data:`COST_FLOOR`), or every coordinate
        was held at a bound.
    path : str
        ``'prefix'`` (the batched rollout of the observed part) or ``'generate'`` (one
        ``generate`` per candidate, where the batched one differed from it).
    distance : float
        :meth:`~tpdmp.BaseTaskDMP.task_distance` of the estimate (0 inside the demonstrated
        hull).
    identifiable : ndarray of bool, shape (n_task_dims,)
        Whether the observed part determines the task dimension: the sd from the residual
        alone (``uncertainty='residual'``) is at most :data:`IDENTIFIABLE_SD` spreads. Along a
        direction it does not determine the estimate is the demos' mean task value.
    """

    task_params: FloatArray
    cov: FloatArray
    sd: FloatArray
    residual_rms: FloatArray
    n_used: int
    converged: bool
    path: str
    distance: float
    identifiable: Any


def check_observation(
    times: Any, positions: Any, n_dofs: int, duration: float,
) -> tuple[FloatArray, FloatArray]:
    """Validate an observed part of a motion.

    Parameters
    ----------
    times : array_like, shape (n,)
        Time stamps (seconds, or ``datetime64`` / ``timedelta64``), strictly increasing,
        :data:`MIN_SAMPLES` to :data:`MAX_SAMPLES` of them; the motion starts at ``times[0]``.
    positions : array_like, shape (n, n_dofs)
        Positions at those times (shape (n,) for one DOF); ``positions[0]`` is the start.
    n_dofs : int
    duration : float
        Duration of the whole motion; the observed part must not be longer.

    Returns
    -------
    u : ndarray, shape (n,)
        Times since the start, ``times - times[0]``.
    Y : ndarray, shape (n, n_dofs)
    """
    t = as_finite_array(as_seconds(times, "times"), "times", ndim=1)
    Y = as_finite_array(positions, "positions", ndim=(1, 2))
    if Y.ndim == 1:
        if n_dofs != 1:
            raise ValueError(f"positions must have shape (n, {n_dofs}), got {Y.shape}")
        Y = Y[:, None]
    if t.shape[0] < MIN_SAMPLES:
        raise ValueError(f"times must have at least {MIN_SAMPLES} samples, got {t.shape[0]}")
    if t.shape[0] > MAX_SAMPLES:
        raise ValueError(f"times must have at most {MAX_SAMPLES} samples (MAX_SAMPLES), got "
                         f"{t.shape[0]}: decimate the observed part (e.g. every "
                         f"{math.ceil(t.shape[0] / MAX_SAMPLES)}th sample)")
    if Y.shape != (t.shape[0], n_dofs):
        raise ValueError(f"positions must have shape (len(times), n_dofs) = "
                         f"{(t.shape[0], n_dofs)}, got {Y.shape}")
    check_max_abs(Y, "positions")
    check_max_abs(t, "times")
    if not np.all(np.diff(t) > 0):
        raise ValueError("times must be strictly increasing")
    u = t - t[0]
    if u[-1] > duration * (1.0 + 1e-9):
        raise ValueError(f"times span {u[-1]:.6g} s, longer than the motion's duration "
                         f"{duration:.6g} s: the observed part must be the beginning of one "
                         "motion (give duration= if the motion is longer)")
    return np.minimum(u, duration), Y


class _Hermite(NamedTuple):
    """Cubic Hermite weights reading a grid of spacing ``h`` at given times."""

    i: Any  # (n,) left grid index
    h00: FloatArray
    h10: FloatArray
    h01: FloatArray
    h11: FloatArray

    @classmethod
    def at(cls, u: FloatArray, h: float, m: int) -> _Hermite:
        i = np.minimum(np.floor(u / h).astype(np.int64), m - 1)
        w = np.clip(u / h - i, 0.0, 1.0)
        w2, v = w * w, 1.0 - w
        return cls(i, ((1.0 + 2.0 * w) * v * v)[:, None], (h * w * v * v)[:, None],
                   (w2 * (3.0 - 2.0 * w))[:, None], (h * w2 * (w - 1.0))[:, None])

    def __call__(self, x: FloatArray, xd: FloatArray) -> FloatArray:
        """Values at the times from grid positions and velocities (m + 1, C) -> (n, C)."""
        i = self.i
        return (self.h00 * x[i] + self.h10 * xd[i] + self.h01 * x[i + 1]
                + self.h11 * xd[i + 1])


class Frame:
    """How observed positions are compared with an estimator's motions (its own DOFs here).

    :class:`tpdmp.estimators.pose.PoseDMP` subclasses it for poses: the estimator moves in tangent
    coordinates, the observation is in poses, the start and the residual depend on the
    candidate's goal.

    Parameters
    ----------
    model : fitted estimator
    Y : ndarray, shape (n, n_dofs)
        The observed positions (validated).
    goal : ndarray, shape (n_dofs,) or None
        The goal in the estimator's DOFs if it is known.
    start : ndarray, shape (n_dofs,), optional
        Where the motions start (their start parameter); default the first observation.
    """

    def __init__(self, model: Any, Y: FloatArray, goal: FloatArray | None,
                 start: FloatArray | None = None) -> None:
        self.model, self.Y, self.goal = model, Y, goal
        self.start = Y[0] if start is None else start

    def start_goal(self, T: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Start and goal of the motions of candidate task parameters, in the estimator's DOFs.

        Parameters
        ----------
        T : ndarray, shape (G, n_task_dims)

        Returns
        -------
        starts : ndarray, shape (G, n_dofs)
            ``start`` for every candidate.
        goals : ndarray, shape (G, n_dofs)
            The given goal, or the one ``generate`` aims at for each candidate.
        """
        model, G = self.model, T.shape[0]
        if self.goal is not None:
            goal = np.tile(self.goal, (G, 1))
        elif model.learns_goal_:
            goal = np.asarray(model._predict_goal(T), dtype=float).reshape(G, -1)
        else:
            goal = np.tile(model.goal_, (G, 1))
        return np.tile(self.start, (G, 1)), goal

    def error(self, X: FloatArray, goals: FloatArray) -> FloatArray:
        """Motion minus observation in the residual's units (before the division by ranges).

        Parameters
        ----------
        X : ndarray, shape (G, n, n_dofs)
            The candidates' motions at the observed times (estimator DOFs).
        goals : ndarray, shape (G, n_dofs)
            Their goals (:meth:`start_goal`).

        Returns
        -------
        error : ndarray, shape (G, n, n_dofs)
        """
        return X - self.Y


class _Problem:
    """The observed part and the motions of candidate task parameters on it."""

    def __init__(self, model: Any, u: FloatArray, frame: Frame, tau: float, widen: float,
                 direct: Any = None) -> None:
        self.model, self.u, self.frame, self.tau, self.direct = model, u, frame, tau, direct
        self.B, self.D = model.n_dofs_, model.n_task_dims_
        X = model.positions_
        r = X.max(axis=(0, 1)) - X.min(axis=(0, 1))
        self.ranges = np.where(r > 0, r, np.maximum(np.abs(X).max(axis=(0, 1)), 1.0))
        T = model.task_params_
        self.centre = 0.5 * (T.min(axis=0) + T.max(axis=0))
        self.spread = task_spread(T)
        self.z_mean = (T.mean(axis=0) - self.centre) / self.spread
        self.z_lo = (T.min(axis=0) - self.centre) / self.spread - widen
        self.z_hi = (T.max(axis=0) - self.centre) / self.spread + widen
        self.dt = tau / (model.n_steps_ - 1)
        self.generated = False  # set when the batched prefix is not generate's
        self.weights: FloatArray | None = None  # (n, B) on the residuals, None: 1
        self.whiten: tuple[FloatArray, FloatArray] | None = None  # (Q (N, k), f (k,)): GLS

    def task(self, Z: FloatArray) -> FloatArray:
        return self.centre + Z * self.spread

    def residuals(self, Z: FloatArray, intervals: int = 0) -> FloatArray:
        """Weighted residuals of the candidates ``Z`` (G, D): (G, n * n_dofs); ``intervals``
        as in :meth:`motions`."""
        T = self.task(Z)
        X0, goals = self.frame.start_goal(T)
        X = self.motions(T, X0, goals, intervals)
        return self.weigh(self.frame.error(X, goals) / self.ranges)

    def weigh(self, R: FloatArray) -> FloatArray:
        """Residual-like arrays (G, n, B) weighted (``weights``, ``whiten``): (G, n * B)."""
        if self.weights is not None:
            R = R * self.weights
        R = R.reshape(R.shape[0], -1)
        if self.whiten is not None:
            Q, f = self.whiten
            R = R + ((R @ Q) * f) @ Q.T
        return R

    def stride(self, intervals: int) -> int:
        """Model grid steps per interval for at most ``intervals`` over the part (0: 1)."""
        m = max(1, math.ceil(self.u[-1] / self.dt - 1e-9))  # intervals covering the part
        return max(1, math.ceil(m / intervals)) if intervals else 1

    def motions(self, T: FloatArray, X0: FloatArray, goals: FloatArray,
                intervals: int = 0) -> FloatArray:
        """Positions of the candidates ``T`` (G, D) from ``X0`` to ``goals`` (G, n_dofs) at the
        observed times, (G, n, n_dofs): on the model's grid, or with ``intervals`` on a coarser
        one of at most that many over the part; an estimator's own ``direct`` computation of
        them where it has one (TP-GMM: its regression read at the times)."""
        if self.direct is not None:
            return self.direct(T, X0, goals, self.u, self.tau)
        if self.generated:
            return self._generated(T, X0)
        stride = self.stride(intervals)
        m = max(1, math.ceil(self.u[-1] / (self.dt * stride) - 1e-9))
        return self._batched(T, X0, goals, self.dt * stride, m)

    def _batched(self, T: FloatArray, X0: FloatArray, goals: FloatArray, h: float,
                 m: int) -> FloatArray:
        model, G, B = self.model, T.shape[0], self.B
        s = dmp.phase(h * np.arange(m + 1, dtype=float), self.tau, model.alpha_s)
        # predict_forcing's own computation without its checks of what is valid here by
        # construction (phases in [0, 1], finite T) and its extrapolation distance (quiet)
        Tr = model._check_task_range(np.repeat(T, m + 1, axis=0))
        F = check_finite_result(model._predict_forcing(np.tile(s, G), Tr),
                                "the predicted forcing term")
        F = F.reshape(G, m + 1, B).transpose(1, 0, 2).reshape(m + 1, G * B)
        with np.errstate(over="ignore", invalid="ignore"):
            x, xd = dmp.rollout(F[:-1], F[1:], X0.reshape(-1), goals.reshape(-1), self.tau, h,
                                model.k, model.d_, model.alpha_s, gating=model.gating)
        out = _Hermite.at(self.u, h, m)(x, xd)
        return out.reshape(-1, G, B).transpose(1, 0, 2)

    def _generated(self, T: FloatArray, X0: FloatArray) -> FloatArray:
        read = _Hermite.at(self.u, self.dt, self.model.n_steps_ - 1)
        out = []
        with quiet():
            for Ti, x0 in zip(T, X0, strict=True):
                _, x, xd = self.model.generate(Ti, start=x0, goal=self.frame.goal,
                                               duration=self.tau, return_velocities=True)
                out.append(read(x, xd))
        return np.array(out)

    def check_batched(self, z: FloatArray, r: FloatArray) -> bool:
        """Whether the batched prefix at ``z`` (residuals ``r``) equals generate's; if not,
        every later candidate is computed with generate."""
        if self.direct is not None:
            return True
        self.generated = True
        slow = self.residuals(z[None])[0]
        same = bool(np.all(np.abs(slow - r).reshape(-1, self.B) <= CHECK_RTOL))
        self.generated = not same
        return same


class _Subspace:
    """The problem on the affine subspace ``z = origin + basis a`` (clipped to the box)."""

    def __init__(self, p: _Problem, origin: FloatArray, basis: FloatArray) -> None:
        self.p, self.origin, self.basis = p, origin, basis
        self.z_lo = np.full(basis.shape[1], -np.inf)
        self.z_hi = np.full(basis.shape[1], np.inf)

    def point(self, a: FloatArray) -> FloatArray:
        return np.clip(self.origin + self.basis @ a, self.p.z_lo, self.p.z_hi)

    def residuals(self, A: FloatArray, intervals: int = 0) -> FloatArray:
        Z = np.clip(self.origin + A @ self.basis.T, self.p.z_lo, self.p.z_hi)
        return self.p.residuals(Z, intervals)


def _jacobian(p: Any, z: FloatArray, intervals: int) -> tuple[FloatArray, FloatArray]:
    """Residuals at ``z`` (N,) and their forward-difference Jacobian (N, D), one batch."""
    h = np.where(z + FD_STEP <= p.z_hi, FD_STEP, -FD_STEP)
    R = p.residuals(np.vstack([z, z + np.diag(h)]), intervals)
    return R[0], (R[1:] - R[0]).T / h


def _lm(p: Any, z: FloatArray, intervals: int = 0, lam0: float = LM_LAMBDA0,
        floor: float = COST_FLOOR, project: bool = True,
        ) -> tuple[FloatArray, FloatArray, FloatArray, bool]:
    """Levenberg-Marquardt from ``z`` (clipped to the box): z, r, J, converged; ``intervals``
    as in :meth:`_Problem.motions`; first damping ``lam0`` (:data:`LM_LAMBDA0`), the rounding
    stop ``floor`` (:data:`COST_FLOOR`; 0: none), coordinates held at a bound where the cost
    falls outwards if ``project`` (``lam0=1e-3, floor=0, project=False`` is the search before
    all three, the reference of tests/test_infer.py)."""
    r, J = _jacobian(p, z, intervals)
    cost, lam, converged = float(r @ r), lam0, False
    for _ in range(MAX_ITER):
        A = J.T @ J
        g = J.T @ r
        damp = lam * np.maximum(np.diag(A), 1e-300 + 1e-12 * float(np.trace(A)))
        # at a bound of the box with the cost falling outwards the coordinate is held (the
        # step solved on the others: a clipped coupled step would misdirect them)
        free = ~(((z <= p.z_lo) & (g > 0.0)) | ((z >= p.z_hi) & (g < 0.0))) if project \
            else np.ones(z.shape[0], dtype=bool)
        if not free.any():
            converged = True  # a corner of the box where the cost falls outwards in every dim
            break
        step = np.zeros_like(z)
        try:
            step[free] = -np.linalg.solve((A + np.diag(damp))[np.ix_(free, free)], g[free])
        except np.linalg.LinAlgError:
            break
        zn = np.clip(z + step, p.z_lo, p.z_hi)
        if float(np.max(np.abs(zn - z))) < XTOL:
            converged = True
            break
        rn, Jn = _jacobian(p, zn, intervals)
        cn = float(rn @ rn)
        if cn <= cost:
            small = float(np.max(np.abs(zn - z))) < XTOL
            z, r, J, cost, lam = zn, rn, Jn, cn, max(lam / 10.0, 1e-12)
            if small or cn == 0.0:
                converged = True
                break
        else:
            if floor and cost - float(np.sum((r + J @ step) ** 2)) <= (
                    2.0 * floor * _EPS * math.sqrt(r.size * cost)):
                converged = True  # no decrease resolvable from here: a minimum to rounding
                break
            lam *= 10.0
            if lam > 1e12:
                converged = True  # no descent from here: a minimum to the step's precision
                break
    return z, r, J, converged


class _Cov(NamedTuple):
    """The covariance of an estimate in task coordinates ``z`` (spreads)."""

    finite: FloatArray  # (D, D) on the directions the part determines (0 on the others)
    null: FloatArray  # (k, D) orthonormal directions it does not determine (J's null space)
    residual: FloatArray  # (D, D) the part of ``finite`` from the residual alone
    white: FloatArray  # (D, D) the part of ``residual`` from its white part

    def full(self) -> FloatArray:
        """``finite`` with ``inf`` wherever a null direction reaches."""
        cov = self.finite.copy()
        if self.null.shape[0]:
            reach = np.abs(self.null).max(axis=0) > 0
            cov[np.ix_(reach, reach)] = np.inf
        return cov

    def basis(self, identify: str) -> FloatArray:
        """The covariance that decides identifiability (:attr:`_Settings.identify`; 'off':
        ``residual``, unused)."""
        return self.white if identify == "white" else self.residual

    def unidentified(self, identify: str) -> FloatArray:
        """Orthonormal directions (k, D): the null space and the eigenvectors of the
        residual's covariance on the rest whose sd exceeds :data:`IDENTIFIABLE_SD` spreads
        (what the observed part determines; the model error is not a lack of data);
        ``identify`` as :attr:`_Settings.identify`."""
        D = self.finite.shape[0]
        if self.null.shape[0] == D:
            return self.null
        rest = _complement(self.null, D)  # (D - k, D)
        if identify == "off":
            return self.null
        basis = self.basis(identify)
        w, Q = np.linalg.eigh(rest @ basis @ rest.T)
        bad = (Q.T @ rest)[np.sqrt(np.maximum(w, 0.0)) > IDENTIFIABLE_SD]
        return np.vstack([self.null, bad])


    def undetermined(self, V: FloatArray, identify: str) -> bool:
        """Whether every direction of ``V`` (k, D) has a residual sd above
        :data:`IDENTIFIABLE_SD` spreads (infinite where it reaches the null space);
        ``identify`` as :attr:`_Settings.identify`."""
        if identify == "off":
            return True
        basis = self.basis(identify)
        if self.null.shape[0]:
            reach = np.abs(V @ self.null.T).max(axis=1) > RANK_RTOL
        else:
            reach = np.zeros(V.shape[0], dtype=bool)
        sd = np.sqrt(np.maximum(np.einsum("kd,de,ke->k", V, basis, V), 0.0))
        return bool(np.all(reach | (sd > IDENTIFIABLE_SD)))


def _complement(V: FloatArray, D: int) -> FloatArray:
    """Orthonormal rows spanning the orthogonal complement of the orthonormal rows ``V``."""
    if V.shape[0] == 0:
        return np.eye(D)
    _, _, Wt = np.linalg.svd(V, full_matrices=True)
    return Wt[V.shape[0]:]


def _white(R: FloatArray) -> FloatArray:
    """The white variance per DOF (B,) of residuals ``R`` (n, B), from first differences."""
    return np.sum(np.diff(R, axis=0) ** 2, axis=0) / (2.0 * (R.shape[0] - 1))


def _covariance(r: FloatArray, J: FloatArray, n: int, B: int,
                shapes: FloatArray | None = None) -> _Cov:
    """The covariance of the module docstring from the residuals ``r`` (n * B,) and their
    Jacobian ``J`` (N, D) in task coordinates, via the SVD of ``J``; with the model-error
    ``shapes`` (k, n, B), weighted like ``r``, plus ``sum_k (J^+ s_k) (J^+ s_k)^T``. On the
    null space of ``J`` (singular values below :data:`RANK_RTOL` of the largest) nothing is
    known: ``J^+`` is the pseudo-inverse on the rest."""
    R = r.reshape(n, B)
    white = _white(R)  # (B,)
    lag1 = np.sum(R[1:] * R[:-1], axis=0)
    smooth = float(np.sum(np.maximum(lag1 - 2.0 * white * math.sqrt(n - 1), 0.0)))
    U, sv, Vt = np.linalg.svd(J, full_matrices=False)
    ok = sv > RANK_RTOL * (sv[0] if sv.size and sv[0] > 0 else 1.0)
    V, inv = Vt[ok], 1.0 / sv[ok]
    A = ((V.T * inv) @ U[:, ok].T).reshape(-1, n, B)  # J^+ (D, N), by sample and DOF
    cw = np.einsum("dnb,enb,b->de", A, A, white)
    cov = cw + smooth * ((V.T * inv**2) @ V)
    resid = cov
    if shapes is not None:
        a = np.einsum("dnb,knb->dk", A, shapes)  # J^+ s_k
        cov = cov + a @ a.T
    return _Cov(cov, Vt[~ok], resid, cw)


def _starts(p: _Problem) -> FloatArray:
    """Starting points of the search, best first: the local minima of the coarse grid (no
    axis neighbour costs less) within :data:`START_RATIO` of the best, at most
    :data:`MAX_STARTS` (ties, a direction the part does not depend on, go to the point nearest
    the centre)."""
    D = p.D
    k = GRID_POINTS[D - 1] if D <= len(GRID_POINTS) else 3
    axes = [np.linspace(lo, hi, k) for lo, hi in zip(p.z_lo, p.z_hi, strict=True)]
    Z = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, D)
    per = max(1, GRID_BLOCK // (p.u.shape[0] * p.B))  # candidates per block
    cost = np.empty(Z.shape[0])
    for i in range(0, Z.shape[0], per):
        R = p.residuals(Z[i:i + per], COARSE_INTERVALS)
        cost[i:i + per] = np.einsum("gn,gn->g", R, R)
    cost = (cost + TIE_BREAK * float(cost.min()) * np.einsum("gd,gd->g", Z, Z)).reshape((k,) * D)
    pad = np.pad(cost, 1, constant_values=np.inf)
    inner = tuple(slice(1, -1) for _ in range(D))
    local = np.ones(cost.shape, dtype=bool)
    for d in range(D):
        for shift in (-1, 1):
            local &= cost <= np.roll(pad, shift, axis=d)[inner]
    flat = cost.reshape(-1)
    idx = np.flatnonzero(local.reshape(-1) & (flat <= START_RATIO * flat.min()))
    return Z[idx[np.argsort(flat[idx], kind="stable")][:MAX_STARTS]]


def _search(p: _Problem) -> tuple[FloatArray, FloatArray, FloatArray, bool]:
    """Levenberg-Marquardt from every start of :func:`_starts`; the lowest cost wins."""
    best = None
    for z0 in _starts(p):
        out = _lm(p, z0)
        if best is None or float(out[1] @ out[1]) < float(best[1] @ best[1]):
            best = out
    assert best is not None  # the grid has a minimum
    return best


def _model_shapes(p: _Problem, T: FloatArray, distance: float, shapes: str,
                  scale: float) -> FloatArray:
    """The calibrated band's model error at ``T`` on the observed part as shapes (k, n, B),
    weighted like the residuals (:func:`tpdmp.estimators._calibration.error_shapes`, times
    ``scale``); ``shapes`` as :attr:`_Settings.shapes`."""
    from ._calibration import GROWTH_POWER, calibrated_sd, error_shapes

    given = p.frame.goal is not None
    with quiet():  # the calibration's refits and generates
        if shapes == "measured":
            S = error_shapes(p.model, T, p.u, p.tau, given, outside=distance, power=GROWTH_POWER)
        else:
            m = calibrated_sd(p.model, T, p.u, p.tau, given, outside=distance, power=GROWTH_POWER)
            S = np.zeros((p.B,) + m.shape)
            S[np.arange(p.B), :, np.arange(p.B)] = m.T
    return scale * S / p.ranges


def _band(p: _Problem, T: FloatArray) -> FloatArray:
    """The calibrated band's sd at ``T`` on the observed part (n, B), weighted like ``r``."""
    from ._calibration import GROWTH_POWER, calibrated_sd

    with quiet():
        return calibrated_sd(p.model, T, p.u, p.tau, p.frame.goal is not None,
                             outside=float(p.model.task_distance(T)),
                             power=GROWTH_POWER) / p.ranges


def _fallback(p: _Problem, z: FloatArray, bad: FloatArray,
              ) -> tuple[FloatArray, FloatArray, FloatArray, bool]:
    """The estimate with its unidentified directions ``bad`` (k, D) at the demos' mean task,
    the others refitted by Levenberg-Marquardt on that subspace: z, r, J, converged."""
    origin = np.clip(z - bad.T @ (bad @ (z - p.z_mean)), p.z_lo, p.z_hi)
    good = _complement(bad, p.D)
    converged = True
    if good.shape[0]:
        sub = _Subspace(p, origin, good.T)
        a, _, _, converged = _lm(sub, np.zeros(good.shape[0]))
        origin = sub.point(a)
    r, J = _jacobian(p, origin, 0)
    return origin, r, J, converged


def infer_task(
    model: Any, times: Any, positions: Any, duration: Any = None, goal: Any = None,
    widen: Any = WIDEN, uncertainty: str = "calibrated", frame: Any = None,
    direct: Any = None, settings: Any = DEFAULT_SETTINGS,
) -> TaskEstimate:
    """The task parameters of a motion in progress (see the module docstring).

    Parameters
    ----------
    model : BaseTaskDMP or TPGMM
        A fitted estimator.
    times : array_like, shape (n,)
        Time stamps of the observed part, strictly increasing, ``MIN_SAMPLES <= n <=
        MAX_SAMPLES``; the motion starts at ``times[0]``.
    positions : array_like, shape (n, n_dofs)
        Observed positions; ``positions[0]`` is the start of the motion.
    duration : float, optional
        Duration of the whole motion; default the demonstrated one (``duration_``).
    goal : array_like, shape (n_dofs,), optional
        The goal, if known; default the one ``generate`` aims at for each candidate ``T``.
    widen : float
        The search box: the demonstrated one widened by this many spreads on each side (>= 0).
    uncertainty : {'calibrated', 'residual'}
        ``cov`` from the residual plus the calibrated band's model error at the estimate
        (default; :func:`tpdmp.estimators.uncertainty.trajectory_uncertainty`: its first call on a model
        refits it once per demo), or from the residual alone.
    frame : callable, optional
        ``frame(tau) -> (u, Frame)`` for observations that are not in the estimator's DOFs
        (:class:`tpdmp.estimators.pose.PoseDMP`): it validates ``times``, ``positions`` and ``goal``
        itself and returns the times since the start (n,) and the :class:`Frame`.
    direct : callable, optional
        ``direct(T, X0, goals, u, tau) -> (G, n, n_dofs)``: the estimator's motions at the
        observed times, for an estimator that is not a DMP (TP-GMM).
    settings : _Settings
        The tuned choices (private: the estimators' ``infer_task`` always give
        :data:`DEFAULT_SETTINGS`; benchmarks/task_inference.py's tune mode gives others).

    Returns
    -------
    TaskEstimate
    """
    from ..core.validation import check_positive

    model._check_fitted()
    tau = model.duration_ if duration is None else check_positive(duration, "duration")
    widen = check_positive(widen, "widen", strict=False)
    if widen > 1e6:
        raise ValueError(f"widen must be at most 1e6 spreads, got {widen!r}")
    if uncertainty not in UNCERTAINTIES:
        raise ValueError(f"uncertainty must be one of {UNCERTAINTIES}, got {uncertainty!r}")
    st = _check_settings(settings)
    if frame is None:
        g = None if goal is None else check_vector(goal, model.n_dofs_, "goal")
        u, Y = check_observation(times, positions, model.n_dofs_, tau)
        fr = Frame(model, Y, g)
    else:
        u, fr = frame(tau)
    p = _Problem(model, u, fr, tau, widen, direct)
    z, r, J, converged = _search(p)
    if not p.check_batched(z, r):  # the whole search again, on generate
        z, r, J, converged = _search(p)
    n = u.shape[0]

    def covariance(z: FloatArray, r: FloatArray, J: FloatArray) -> tuple[_Cov, float]:
        T = p.task(z)
        distance = float(model.task_distance(T))
        shapes = (_model_shapes(p, T, distance, st.shapes, st.scale)
                  if uncertainty == "calibrated" else None)
        if shapes is not None:
            shapes = p.weigh(shapes).reshape(shapes.shape)
        return _covariance(r, J, n, p.B, shapes), distance

    if st.weights == "band":  # refit with the residuals divided by the band (module docstring)
        R = r.reshape(n, p.B)
        white = _white(R)
        m2 = _band(p, p.task(z)) ** 2  # (n, B): the band's variance, weighted like r
        floor = (0.1 * np.sqrt(m2).mean(axis=0)) ** 2
        p.weights = 1.0 / np.sqrt(white + m2 + floor + 1e-300)
        z, r, J, converged = _lm(p, z)
    elif st.weights == "gls":  # generalized least squares with the measured model-error shapes
        from ._calibration import GROWTH_POWER, error_shapes

        R = r.reshape(n, p.B)
        T = p.task(z)
        with quiet():
            S = error_shapes(model, T, u, tau, fr.goal is not None,
                             outside=float(model.task_distance(T)), power=GROWTH_POWER) / p.ranges
        m = np.sqrt(np.sum(S**2, axis=0))
        sigma2 = _white(R) + (1e-3 * m.mean(axis=0)) ** 2 + 1e-300
        p.weights = np.broadcast_to(1.0 / np.sqrt(sigma2), (n, p.B))
        Sw = (S * p.weights).reshape(S.shape[0], -1).T  # (N, k)
        Q, d, _ = np.linalg.svd(Sw, full_matrices=False)
        p.whiten = (Q, 1.0 / np.sqrt(1.0 + d**2) - 1.0)
        z, r, J, converged = _lm(p, z)

    cov, distance = covariance(z, r, J)
    bad = cov.unidentified(st.identify)
    if bad.shape[0]:
        fb = _fallback(p, z, bad)
        cov_fb, distance_fb = covariance(*fb[:3])
        if cov_fb.undetermined(bad, st.identify):  # else the data tell the mean from the estimate: keep it
            z, r, J, converged = fb
            cov, distance = cov_fb, distance_fb
    full = cov.full() * np.outer(p.spread, p.spread)
    sd = np.sqrt(np.diag(full))
    known = (np.sqrt(np.diag(cov._replace(finite=cov.basis(st.identify)).full()))
             <= IDENTIFIABLE_SD)
    rms = np.sqrt(np.mean((r.reshape(n, p.B) * p.ranges) ** 2, axis=0))
    return TaskEstimate(p.task(z), full, sd, rms, n, converged,
                        "generate" if p.generated else "prefix", distance, known)
