r"""Shared machinery of every DMP-based task-parameterized estimator.

Subclasses (``TPDMP`` and the DMP baselines) only learn a forcing term ``F(s, T)`` (and optionally a
goal ``g(T)``); this base class does the rest the same way for all of them, so comparisons are fair:

* ``fit``: validation, paper Sect. 3 preprocessing (common duration, linear resampling to equal
  sample counts), forcing targets ``F_tar`` (Sect. 2.1), then ``_fit_forcing``.
* ``generate``: task parameters fixed, per step, or a callable of time (Sect. 6.1, Fig. 9); the
  forcing term is evaluated at both ends of every sample interval with that interval's task
  parameters and the DMP is integrated exactly (:func:`tpdmp.core.dmp.rollout`).
* ``initial_state`` / ``step``: the same recurrence one control step at a time; repeated calls
  with the same task parameters reproduce ``generate`` exactly.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, NamedTuple, TypeVar

import numpy as np

from ..core import dmp
from ..core._numerics import TINY
from ..core._warnings import ReproductionWarning
from ..core.validation import (
    MAX_SAMPLES,
    FloatArray,
    OutOfRangeError,
    as_finite_array,
    check_bool,
    check_demos,
    check_finite_result,
    check_flags,
    check_max_abs,
    check_n_steps,
    check_positive,
    check_query_task,
    check_task_params,
    check_task_range,
    check_vector,
    task_bounds,
)
from . import _align, _distance, _infer
from ._shared import SharedModel, swap_params
from ._shared import transactional as transactional  # re-exported: estimators import it here
from ._state import Saveable

_Est = TypeVar("_Est", bound="DemoChecks")
TaskInput = Any  # (n_task_dims,) | (n_steps, n_task_dims) | Callable[[float], array]
#: ``fit`` warns (:class:`tpdmp.ReproductionWarning`) when a demo is missed by more than this
#: fraction of the DOF's range; ``goal_as_task_param='auto'`` learns goals that differ by more
#: (:class:`tpdmp.TPDMP` has it as the constructor parameter ``reproduction_tol``)
REPRODUCTION_TOL = 0.005
#: accepted values of ``fit(..., goal_as_task_param=)``
GOAL_CHOICES = ("auto", True, False)

class DMPState(NamedTuple):
    """State of an online rollout (see :meth:`BaseTaskDMP.step`).

    Attributes
    ----------
    index : int
        Sample index ``j``.
    t : float
        Time ``j * dt``.
    s : float
        Phase at ``t``.
    x : ndarray, shape (n_dofs,)
        Position.
    xd : ndarray, shape (n_dofs,)
        Velocity ``dx/dt``.
    start, goal : ndarray, shape (n_dofs,)
        Start and (current) goal; ``goal`` is re-predicted each step when goals are learned.
    duration, dt : float
        Temporal scaling ``tau`` and control period.
    """

    index: int  # type: ignore[assignment]  # shadows tuple.index on purpose: the sample index
    t: float
    s: float
    x: FloatArray
    xd: FloatArray
    start: FloatArray
    goal: FloatArray
    duration: float
    dt: float
    fixed_goal: bool


class DemoChecks(SharedModel):
    """What every estimator (:class:`BaseTaskDMP` and :class:`tpdmp.baselines.TPGMM`) decides
    and checks the same way: its hyper-parameters (:meth:`get_params` / :meth:`set_params`, the
    constructor's parameters), whether the goals are learned (``goal_as_task_param``), the
    reproduction check of ``fit``, the distance of a query from the demonstrated set, and the
    arguments of ``generate`` (start, goal, duration, samples, the time grid, the task
    parameters and their accepted range). Needs the fitted ``positions_``, ``goals_``,
    ``task_params_``, ``n_task_dims_``, ``task_bounds_``, ``start_``, ``duration_``,
    ``n_steps_``, ``n_dofs_``, :meth:`reproduction_errors` and :meth:`_check_fitted`.
    """

    #: whether ``_predict_goal`` is learned (set by subclasses at fit time)
    learns_goal_: bool = False
    #: how messages name each DOF (label, unit text), set by a wrapper on its own copy
    #: (:class:`tpdmp.estimators.pose.PoseDMP`: columns and rotation-vector components in rad);
    #: None: ``DOF b``
    _dof_labels: tuple[tuple[str, str], ...] | None = None
    #: see :data:`REPRODUCTION_TOL` (a constructor parameter of :class:`tpdmp.TPDMP`)
    reproduction_tol: float = REPRODUCTION_TOL
    #: fitted: whether the goals are learned from the task parameters (``fit``'s
    #: ``goal_as_task_param``, ``'auto'`` decided from the demos); False for old model files
    goal_as_task_param_: bool = False
    #: fitted: ``fit``'s ``align`` (:mod:`tpdmp.estimators._align`) and the time map of every recording
    #: (n_recordings, n_steps), None without alignment (and for older model files)
    align_: str | None = None
    time_maps_: FloatArray | None = None
    positions_: FloatArray
    goals_: FloatArray
    task_params_: FloatArray
    n_task_dims_: int
    task_bounds_: tuple[FloatArray, FloatArray]
    start_: FloatArray
    duration_: float
    n_steps_: int
    n_dofs_: int

    if TYPE_CHECKING:  # defined by the estimators
        def reproduction_errors(self) -> FloatArray: ...
        def _check_fitted(self) -> None: ...

    # -- sklearn-style parameter access ---------------------------------------------------------
    def get_params(self) -> dict[str, Any]:
        """Constructor parameters (hyper-parameters) as a dict.

        Returns
        -------
        params : dict of str -> object
            ``name: value`` for every constructor parameter.
        """
        import inspect

        names = [
            p for p in inspect.signature(type(self).__init__).parameters if p != "self"
        ]
        return {n: getattr(self, n) for n in names}

    def set_params(self: _Est, **params: Any) -> _Est:
        """Set constructor parameters; unknown names raise ``ValueError``.

        Values are checked by the next :meth:`fit` (as in scikit-learn).

        Parameters
        ----------
        **params
            ``name=value`` for constructor parameters (see :meth:`get_params`).

        Returns
        -------
        self
        """
        return set_params(self, params)

    def _goal_choice(self, goal_as_task_param: Any) -> bool:
        """``fit``'s ``goal_as_task_param`` resolved to a bool (after ``_preprocess``).

        ``'auto'``: True when the demos' goals differ by more than ``reproduction_tol`` of the
        DOF's range (:meth:`_dof_ranges`) in some DOF. A constructor parameter
        ``predict_goal`` that is not None is the deprecated spelling (``DeprecationWarning``);
        it must not contradict an explicit ``goal_as_task_param``.
        """
        if isinstance(goal_as_task_param, str):
            if goal_as_task_param != "auto":
                raise ValueError(f"goal_as_task_param must be 'auto', True or False, got "
                                 f"{goal_as_task_param!r}")
        else:
            try:
                goal_as_task_param = check_bool(goal_as_task_param, "goal_as_task_param")
            except ValueError:
                raise ValueError(f"goal_as_task_param must be 'auto', True or False, got "
                                 f"{goal_as_task_param!r}") from None
        alias = self.get_params().get("predict_goal")  # the baselines' old spelling
        if alias is not None:
            alias = check_bool(alias, "predict_goal")
            warnings.warn(f"{type(self).__name__}(predict_goal=...) is deprecated and will be "
                          "removed in the next release; use fit(..., goal_as_task_param=True / "
                          "False / 'auto') as for every estimator", DeprecationWarning,
                          stacklevel=4)
            if goal_as_task_param != "auto" and goal_as_task_param != alias:
                raise ValueError(f"predict_goal={alias} contradicts goal_as_task_param="
                                 f"{goal_as_task_param}; give only goal_as_task_param")
            goal_as_task_param = alias
        if goal_as_task_param == "auto":
            return bool(np.any(self._goal_spread() > self.reproduction_tol * self._dof_ranges()))
        return bool(goal_as_task_param)

    def _dof_name(self, b: int) -> str:
        """Name of DOF ``b`` in warnings and errors: ``DOF b``, or the wrapper's label."""
        return f"DOF {b}" if self._dof_labels is None else self._dof_labels[b][0]

    def _dof_value(self, value: float, b: int) -> str:
        """``value`` of DOF ``b`` in messages (3 digits; the wrapper's unit when it set one)."""
        return f"{value:.3g}" + ("" if self._dof_labels is None else self._dof_labels[b][1])

    def _goal_spread(self) -> FloatArray:
        """How much the demos' goals differ, per DOF: ``max - min``, shape (n_dofs,)."""
        return np.ptp(self.goals_, axis=0)

    def _dof_ranges(self) -> FloatArray:
        """Range of every DOF over all demos, shape (n_dofs,) (positive)."""
        X = self.positions_
        r = X.max(axis=(0, 1)) - X.min(axis=(0, 1))
        return np.where(r > 0, r, np.maximum(np.abs(X).max(axis=(0, 1)), 1.0) * 1e-12)

    def _check_reproduction(self) -> None:
        """``reproduction_errors_``, and :class:`tpdmp.ReproductionWarning` for the worst demo and
        DOF beyond ``reproduction_tol`` of the DOF's range."""
        errs = self.reproduction_errors()
        self.reproduction_errors_ = errs
        rel = errs / self._dof_ranges()
        o, b = np.unravel_index(int(np.argmax(rel)), rel.shape)
        if rel[o, b] > self.reproduction_tol:
            hint = self._goal_hint() + self._reproduction_hint(float(errs[o, b]), int(o), int(b))
            labels = getattr(self, "groups_", None)
            n_rec = 1 if labels is None else int(np.count_nonzero(labels == o))
            which = f"demo {o}" + (f" (the mean of its {n_rec} recordings)" if n_rec > 1 else "")
            warnings.warn(
                f"{which} is reproduced at its own task parameters with error "
                f"{self._dof_value(float(errs[o, b]), int(b))} in {self._dof_name(int(b))} "
                f"({100 * rel[o, b]:.2f} % of its range, more than reproduction_tol = "
                f"{100 * self.reproduction_tol:g} %). {hint}", ReproductionWarning, stacklevel=4)

    def _goal_hint(self) -> str:
        """What to say when the goal is fixed but the demos' goals differ (the DOF where they
        differ most, relative to its range)."""
        rel = self._goal_spread() / self._dof_ranges()
        b = int(np.argmax(rel))
        if self.learns_goal_ or rel[b] <= self.reproduction_tol:
            return ""
        return (f"The demos' goals differ by {self._dof_value(float(self._goal_spread()[b]), b)} "
                f"in {self._dof_name(b)} and every "
                "motion aims at their mean: fit with goal_as_task_param=True (or the default "
                "'auto'). ")

    def _reproduction_hint(self, err: float, o: int, b: int) -> str:
        """What to try when the demos are missed (estimators override this)."""
        return (f"{type(self).__name__} does not fit these demonstrations closer; try more basis "
                "functions or another estimator (tpdmp.TPDMP reproduces its demos)")

    def task_distance(self, task_params: Any) -> float | FloatArray:
        """Distance of task parameters from the demonstrated set, in demonstrated spreads.

        0 inside the convex hull of the demos' task parameters (for one task dimension: their
        interval), else the Euclidean distance to it with every task dimension divided by the
        demos' range in it (:mod:`tpdmp.estimators._distance`). Beyond
        :data:`tpdmp.estimators._distance.EXTRAPOLATION_THRESHOLD` ``generate`` and the ``predict_*``
        methods emit :class:`tpdmp.ExtrapolationWarning`; ``step`` never does, so a control
        loop checks this once instead.

        Parameters
        ----------
        task_params : array_like, shape (n_task_dims,) or (n, n_task_dims)

        Returns
        -------
        distance : float, or ndarray of shape (n,) for rows
        """
        self._check_fitted()
        return _distance.model_task_distance(self, task_params)

    def infer_task(
        self, times: Any, positions: Any, *, duration: Any = None, goal: Any = None,
        widen: Any = _infer.WIDEN, uncertainty: str = "calibrated",
    ) -> _infer.TaskEstimate:
        """The task parameters of a motion in progress, from its first part.

        Least squares over ``T`` of the observed positions against this model's motion from the
        same start (``generate(T, start=positions[0], goal=goal, duration=duration)``), every
        DOF relative to its demonstrated range: a coarse grid over the demonstrated box widened
        by ``widen`` spreads, then Levenberg-Marquardt. The covariance counts the residual's
        white part as sensor noise, its smooth part (the model's misfit) as one sample and, by
        default, the calibrated band's model error at the estimate (:mod:`tpdmp.estimators._infer`).
        Along a direction of ``T`` the observed part does not determine, the estimate is the
        demos' mean (``identifiable``). Never warns about extrapolation (see ``distance``).

        Parameters
        ----------
        times : array_like, shape (n,)
            Time stamps of the observed part (s), strictly increasing, at least
            :data:`tpdmp.estimators._infer.MIN_SAMPLES` and at most
            :data:`tpdmp.estimators._infer.MAX_SAMPLES`; the motion starts at ``times[0]``, and
            the part is at most ``duration`` long.
        positions : array_like, shape (n, n_dofs)
            Observed positions (shape (n,) for one DOF); ``positions[0]`` is the start.
        duration : float, optional
            Duration of the whole motion; default the demonstrated one.
        goal : array_like, shape (n_dofs,), optional
            The goal if it is known; default the one ``generate`` aims at for each ``T``.
        widen : float
            Search box: the demonstrated one widened by this many spreads per side (default
            0.5); the estimate is clipped to it.
        uncertainty : {'calibrated', 'residual'}
            ``cov`` from the residual plus the model error of the calibrated band at the
            estimate (default; :mod:`tpdmp.estimators.uncertainty`; the first call on a model refits it
            once per demo, later calls are as cheap), or from the residual alone.

        Returns
        -------
        TaskEstimate
            ``task_params`` (n_task_dims,), ``cov`` (n_task_dims, n_task_dims), ``sd``
            (n_task_dims,), ``residual_rms`` (n_dofs,), ``n_used``, ``converged``, ``path``,
            ``distance``, ``identifiable`` (n_task_dims,).

        Raises
        ------
        ValueError
            Unfitted model; ``times``, ``positions``, ``duration``, ``goal`` or ``widen``
            invalid (named).
        """
        return _infer.infer_task(self, times, positions, duration=duration, goal=goal,
                                 widen=widen, uncertainty=uncertainty)

    def _warn_extrapolation(self, T: FloatArray) -> None:
        """One :class:`tpdmp.ExtrapolationWarning` if a row of ``T`` (n, n_task_dims) is beyond
        the threshold (attributed to the caller outside tpdmp)."""
        _distance.warn_extrapolation(_distance.worst_distance(self.task_params_, T))

    # -- the arguments of generate and step, checked the same way for every estimator ---------
    def _check_task_range(self, T: FloatArray, name: str = "task_params") -> FloatArray:
        """:func:`tpdmp.core.validation.check_task_range` against the fitted ``task_bounds_``."""
        lo, hi = self.task_bounds_
        return check_task_range(T, lo, hi, name)

    def _task_matrix(self, task_params: Any, n: int, name: str = "task_params") -> FloatArray:
        arr = as_finite_array(task_params, name, ndim=(0, 1, 2))
        if arr.ndim < 2:
            v = self._check_task_range(check_query_task(arr, self.n_task_dims_, name), name)
            return np.broadcast_to(v, (n, self.n_task_dims_))
        if arr.shape != (n, self.n_task_dims_):
            raise ValueError(
                f"{name} must have shape ({n}, {self.n_task_dims_}), got {arr.shape}"
            )
        return self._check_task_range(arr, name)

    def _resolve(
        self, start: Any, goal: Any, duration: Any, n_steps: Any
    ) -> tuple[FloatArray, FloatArray | None, float, int]:
        """``generate``'s start, goal (None: the estimator's own), duration and samples."""
        x0 = self.start_ if start is None else check_vector(start, self.n_dofs_, "start")
        g = None if goal is None else check_vector(goal, self.n_dofs_, "goal")
        tau = self.duration_ if duration is None else check_positive(duration, "duration")
        n = self.n_steps_ if n_steps is None else check_n_steps(n_steps)
        return x0, g, tau, n

    def _task_sequence(self, task_params: TaskInput, t: FloatArray) -> FloatArray:
        if callable(task_params):
            fn: Callable[[float], Any] = task_params
            vals = [check_query_task(fn(float(ti)), self.n_task_dims_, "task_params(t)")
                    for ti in t]
            return self._check_task_range(np.array(vals), "task_params(t)")
        return self._task_matrix(task_params, t.shape[0])

    @staticmethod
    def _time_grid(tau: float, n: int, t_end: Any = None) -> tuple[float, FloatArray]:
        """Sample spacing and times: ``n`` samples over ``tau``, continued up to ``t_end``."""
        if n > MAX_SAMPLES:
            raise ValueError(f"n_steps ({n}) exceeds the limit of {MAX_SAMPLES} samples")
        dt, t = dmp.check_times_grid(tau, n)
        if t_end is not None:
            t_stop = check_positive(t_end, "t_end")
            if t_stop < tau * (1 - 1e-12):
                raise ValueError(f"t_end ({t_stop}) must be >= the duration ({tau})")
            extra = math.ceil((t_stop - tau) / dt - 1e-9)
            if n + extra > MAX_SAMPLES:
                raise ValueError(
                    f"t_end = {t_stop:g} gives {n + extra} samples at dt = {dt:g}, more than the "
                    f"limit of {MAX_SAMPLES}; choose a smaller t_end or fewer n_steps"
                )
            t = np.concatenate([t, tau + dt * np.arange(1, extra + 1)])
        return dt, t


class BaseTaskDMP(DemoChecks, Saveable):
    """Base class: DMP constants, preprocessing, generation and online stepping.

    A fitted estimator may be shared by threads (:mod:`tpdmp.estimators._shared`): ``fit`` and
    ``set_params`` build the new model whole and swap it in at once, and every public reader
    (``generate``, ``step``, ``predict_*``, ``save``, ...) reads one model from start to end.

    Parameters
    ----------
    alpha_s : float
        Canonical-system decay (paper Eq. 1).
    k : float
        Spring constant of the transformation system.
    d : float, optional
        Damping; default critical, ``2 sqrt(k)``.
    gating : bool
        Multiply the forcing term by ``(1 - s**10)`` at reproduction (paper Sect. 6.2.2).
    smoothing : {'auto', 'always', None}
        Smoothing of the resampled demonstrations before their forcing targets
        (:func:`tpdmp.core.dmp.smooth_demos`; *not in the paper*): ``'auto'`` (default) smooths the
        DOFs whose estimated sensor noise exceeds :data:`tpdmp.core.dmp.NOISE_THRESHOLD` of their
        range (noise-free demonstrations are used unchanged), ``'always'`` every DOF, ``None``
        none (the paper).

    Attributes
    ----------
    positions_ : ndarray, shape (n_demos, n_steps, n_dofs)
        The demonstrations the forcing term is fitted to: resampled, and smoothed where
        ``smoothing`` applied; :meth:`reproduction_errors` compares against them. Demos
        recorded several times at one task value are one row here, their group's mean motion
        (:mod:`tpdmp.estimators._groups`); ``n_demos_`` and every per-demo attribute (``task_params_``,
        ``starts_``, ``goals_``, ...) count groups then.
    groups_ : ndarray of int, shape (n_recordings,)
        The row of ``positions_`` (the group) of every demonstration given to ``fit``
        (``arange(n_demos_)`` with one demo per task value).
    group_sd_ : ndarray, shape (n_demos, n_steps, n_dofs)
        Sample standard deviation of every group's resampled recordings about their mean, per
        sample and DOF (0 for a group of one): the spread the model cannot reproduce, the
        aleatoric floor of :func:`tpdmp.estimators.uncertainty.trajectory_uncertainty`.
    noise_std_ : ndarray, shape (n_dofs,)
        Estimated sensor noise of each DOF (:func:`tpdmp.core.dmp.noise_std`, largest over the
        demos), set by ``fit``.
    smoothed_dofs_ : ndarray of bool, shape (n_dofs,)
        The DOFs that were smoothed, set by ``fit``.
    """

    #: add the terminal correction (:func:`tpdmp.core.dmp.terminal_coefficients`) in ``generate``
    #: and ``step``; a constructor parameter of :class:`tpdmp.TPDMP`, off for the baselines
    terminal_correction: bool = False
    #: fitted: whether the terminal correction applies to this fit (:class:`tpdmp.TPDMP` sets it
    #: from :func:`tpdmp.core.dmp.ends_at_rest`); True for model files written before it existed
    terminal_correction_: bool = True
    #: ``predict_forcing(..., return_cov=True)`` gives a variance (:mod:`tpdmp.estimators.uncertainty`)
    has_forcing_variance: bool = False

    def __init__(
        self, alpha_s: float = dmp.ALPHA_S_DEFAULT, k: float = dmp.K_DEFAULT,
        d: float | None = None, gating: bool = False, smoothing: str | None = "auto",
    ) -> None:
        self.alpha_s = alpha_s
        self.k = k
        self.d = d
        self.gating = gating
        self.smoothing = smoothing

    @property
    def d_(self) -> float:
        return dmp.critical_damping(self.k) if self.d is None else float(self.d)

    # -- fitting ----------------------------------------------------------------------------------
    def _check_dmp_constants(self) -> None:
        check_flags(self)
        check_positive(self.alpha_s, "alpha_s")
        check_positive(self.k, "k")
        if self.d is not None:
            check_positive(self.d, "d")

    def _preprocess(self, demos: Any, task_params: Any, times: Any, goals: Any = None,
                    align: Any = None) -> None:
        self._check_dmp_constants()
        align = _align.check_align(align)
        demo_list, time_list = check_demos(demos, times)
        T = check_task_params(task_params, len(demo_list), repeats=True)
        G = None
        if goals is not None:
            G = as_finite_array(goals, "goals", ndim=(1, 2))
            G = G[:, None] if G.ndim == 1 else G
            if G.shape != (len(demo_list), demo_list[0].shape[1]):
                raise ValueError(f"goals must have shape (n_demos, n_dofs) = "
                                 f"{(len(demo_list), demo_list[0].shape[1])}, got {G.shape}")
            check_max_abs(G, "goals")
        t, X, duration = dmp.resample_demos(demo_list, time_list)
        groups = _align.aligned_groups(self, X, T, G, align)
        X, sigma, applied = dmp.smooth_demos(groups.positions, float(t[1] - t[0]),
                                             self.smoothing)
        self._set_training_data(X, groups.task_params, duration, groups.goals)
        self.noise_std_, self.smoothed_dofs_ = sigma, applied
        self.groups_, self.group_sd_ = groups.labels, groups.sd

    def _set_training_data(
        self, X: FloatArray, T: FloatArray, duration: float, goals: FloatArray | None = None,
    ) -> None:
        """Store the resampled demos (M, n, B) and everything derived from them (validated).

        With ``goals`` (M, B) the forcing targets use them instead of the last samples:
        ``F_tar`` depends on the goal as ``(g - x0) - (g - x) / s``, so a goal ``g'`` shifts it
        by ``(g' - g) (1 - 1 / s)`` (paper Sect. 2.1).
        """
        n = X.shape[1]
        t = np.linspace(0.0, 1.0, n) * duration  # the grid of dmp.resample_demos
        dt = float(t[1] - t[0])
        s, F = dmp.forcing_targets(X, dt, duration, self.alpha_s, self.k, self.d_)
        last = X[:, -1, :]
        G = last.copy() if goals is None else np.array(goals, dtype=float)
        if goals is not None:
            F = F + (G - last)[:, None, :] * (1.0 - 1.0 / s)[None, :, None]
        check_finite_result(F, "the forcing targets of the demonstrations")
        self.n_demos_ = X.shape[0]
        self.n_dofs_ = X.shape[2]
        self.n_task_dims_ = T.shape[1]
        self.n_steps_ = n
        self.duration_ = duration
        self.times_ = t
        self.s_ = s
        self.positions_ = X
        self.forcing_targets_ = F
        self.task_params_ = T
        self.task_bounds_ = task_bounds(T)
        self._task_bounds_list = tuple(v.tolist() for v in self.task_bounds_)
        self.starts_ = X[:, 0, :].copy()
        self.goals_ = G
        self.start_ = self.starts_.mean(axis=0)
        self.goal_ = self.goals_.mean(axis=0)

    def _check_fit_result(self) -> None:
        """After fitting: the forcing term at the demonstrations must be finite."""
        M, n = self.n_demos_, self.n_steps_
        F = self._predict_forcing(np.tile(self.s_, M), np.repeat(self.task_params_, n, axis=0))
        try:
            check_finite_result(F, "the fitted forcing term at the demonstrations")
        except OutOfRangeError as exc:
            raise ValueError(f"{type(self).__name__}.fit produced a model that is not finite "
                             f"({exc}); check the hyper-parameters (e.g. eps)") from None

    @transactional
    def fit(self, demos: Any, task_params: Any, times: Any = None, *, goals: Any = None,
            goal_as_task_param: bool | str = "auto", align: str | None = None) -> BaseTaskDMP:
        """Learn from demonstrations.

        Transactional: if it raises, the estimator is exactly as before the call. Fitting one
        object from two threads at the same time is not supported.

        Parameters
        ----------
        demos : list of array_like, each shape (n_steps_o, n_dofs)
            At least two demonstrations; lengths may differ (they are resampled).
        task_params : array_like, shape (n_demos, n_task_dims)
            Task parameters of each demonstration. A task value may repeat (several
            recordings of one situation, equal within :data:`tpdmp.estimators._groups.GROUP_TOL` of the
            range): the model is fitted to each group's mean motion and keeps its spread
            (``groups_``, ``group_sd_``); at least two distinct task values.
        times : list of array_like, each shape (n_steps_o,), optional
            Time stamps; default: each demo spans one second.
        goals : array_like, shape (n_demos, n_dofs), optional
            Goal of each demonstration; default its last sample.
        goal_as_task_param : {'auto', True, False}
            Learn the goal from the task parameters (True), use the mean demonstrated goal
            (False), or decide from the demos (``'auto'``, default: learned when the demos'
            goals differ by more than :data:`REPRODUCTION_TOL` of a DOF's range). The
            decision is in ``goal_as_task_param_``.
        align : {None, 'dtw'}
            Temporal alignment of repeated recordings (:mod:`tpdmp.estimators._align`, not in the paper):
            None (default) takes each group's mean at equal normalized time; ``'dtw'``
            re-times every group's recordings onto their mean timing law (smooth monotone
            warps from dynamic time warping) before their mean. Kept in ``align_`` and
            ``time_maps_``.

        Returns
        -------
        self

        Warns
        -----
        ReproductionWarning
            A demo is missed at its own task parameters by more than :data:`REPRODUCTION_TOL`
            of a DOF's range (:meth:`reproduction_errors`).
        """
        self._preprocess(demos, task_params, times, goals, align)
        self.goal_as_task_param_ = self._goal_choice(goal_as_task_param)
        self._fit_forcing()
        self._check_reproduction()
        return self

    def _fit_forcing(self) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _check_fitted(self) -> None:
        if not hasattr(self, "forcing_targets_"):
            raise ValueError(f"this {type(self).__name__} is not fitted; call fit() first")

    def _phases(self, s: Any) -> FloatArray:
        """Validate query phases: a non-empty vector in ``[0, 1]``, shape (n,).

        The phase decays from 1 at ``t = 0`` towards 0 and never leaves ``[0, 1]``; outside it
        the estimators' answers are meaningless (most are constant there, some overflow), so
        every phase outside is :class:`OutOfRangeError`.
        """
        sv = np.atleast_1d(as_finite_array(s, "s", ndim=(0, 1)))
        if sv.size == 0:
            raise ValueError("s must contain at least one phase value")
        if not np.all((sv >= 0.0) & (sv <= 1.0)):
            bad = sv[(sv < 0.0) | (sv > 1.0)][0]
            raise OutOfRangeError(f"s = {float(bad)!r} is outside [0, 1]: the phase decays from 1 at "
                                  "t = 0 towards 0")
        return sv

    # -- prediction -------------------------------------------------------------------------------
    def _predict_forcing(self, s: FloatArray, T: FloatArray) -> FloatArray:  # pragma: no cover
        """Forcing term, ``s`` (n,), ``T`` (n, n_task_dims) -> (n, n_dofs). Inputs validated."""
        raise NotImplementedError

    def _predict_goal(self, T: FloatArray) -> FloatArray:
        """Goal for task parameters ``T`` (n, n_task_dims) -> (n, n_dofs); default: mean demo goal."""
        return np.broadcast_to(self.goal_, (T.shape[0], self.n_dofs_))

    def _generate_goal(self, s: FloatArray, Ti: FloatArray, fixed: bool) -> FloatArray:
        """Learned goal of :meth:`generate`: (n_dofs,) if the task parameters are ``fixed``, else
        one per sample interval (n - 1, n_dofs); ``s`` (n - 1,) the phases at the intervals'
        starts, ``Ti`` (n - 1, n_task_dims) their task parameters."""
        return self._predict_goal(Ti[:1])[0] if fixed else self._predict_goal(Ti)

    def _step_forcing(self, s0: float, s1: float, T: FloatArray) -> FloatArray:
        """Forcing term (2, n_dofs) at the phases ``s0, s1`` of one control period, ``T`` (D_T,)."""
        return self._predict_forcing(np.array([s0, s1]), np.vstack([T, T]))

    def _step_goal(self, T: FloatArray, s0: float) -> FloatArray:
        """Goal (n_dofs,) of one control period for ``T`` (D_T,) starting at the phase ``s0``,
        after :meth:`_step_forcing` (a goal that moves with the phase: GPR1S)."""
        return self._predict_goal(T[None])[0]

    def predict_forcing(
        self, s: Any, task_params: Any, return_cov: bool = False
    ) -> FloatArray | tuple[FloatArray, FloatArray]:
        """Predicted forcing term.

        Parameters
        ----------
        s : array_like, shape (n,)
            Phase values, in ``[0, 1]`` (:class:`OutOfRangeError` otherwise).
        task_params : array_like, shape (n_task_dims,) or (n, n_task_dims)
        return_cov : bool
            Also return the predictive variance (models that have one override this).

        Returns
        -------
        F : ndarray, shape (n, n_dofs)

        Warns
        -----
        ExtrapolationWarning
            Once per call beyond the threshold of :meth:`task_distance`.
        """
        self._check_fitted()
        if return_cov:
            raise ValueError(f"{type(self).__name__} does not provide a forcing-term variance")
        sv = self._phases(s)
        T = self._task_matrix(task_params, sv.shape[0])
        self._warn_extrapolation(T)
        F = self._predict_forcing(sv, T)
        return check_finite_result(F, "the predicted forcing term")

    # -- generation -------------------------------------------------------------------------------
    def generate(
        self, task_params: TaskInput, start: Any = None, goal: Any = None,
        duration: Any = None, n_steps: Any = None, return_velocities: bool = False,
        t_end: Any = None,
    ) -> tuple[FloatArray, ...]:
        """Generate a trajectory for new task parameters.

        Parameters
        ----------
        task_params : array_like or callable
            Shape (n_task_dims,) for fixed task parameters, (n_steps, n_task_dims) for one value
            per sample, or a callable ``t -> (n_task_dims,)`` for parameters that change while
            the motion runs. On each sample interval the value at its start is used.
        start : array_like, shape (n_dofs,), optional
            Start position; default the mean demonstrated start.
        goal : array_like, shape (n_dofs,), optional
            Goal; default the learned goal (if goals are learned) or the mean demonstrated goal.
        duration : float, optional
            Movement duration (temporal scaling tau); default the demonstrated one.
        n_steps : int, optional
            Number of samples; default the demonstrated one.
        return_velocities : bool
            Also return velocities.
        t_end : float, optional
            End time of the rollout, ``>= duration`` (default ``duration``). Samples past the
            duration continue at the same spacing; there ``s k F -> 0`` and the system settles at
            the goal (with the terminal correction it rests there from ``t = duration`` on; the
            returned arrays then have more than ``n_steps`` rows).

        Returns
        -------
        times : ndarray, shape (n_steps,)
        positions : ndarray, shape (n_steps, n_dofs)
        velocities : ndarray, shape (n_steps, n_dofs), if ``return_velocities``

        Warns
        -----
        ExtrapolationWarning
            Once per call beyond the threshold of :meth:`task_distance`.
        """
        self._check_fitted()
        x0, g, tau, n = self._resolve(start, goal, duration, n_steps)
        dt, t = self._time_grid(tau, n, t_end)
        n_tau, n = n, t.shape[0]
        T = self._task_sequence(task_params, t)
        s = dmp.phase(t, tau, self.alpha_s)
        Ti = T[:-1]
        fixed = bool(np.all(Ti == Ti[:1]))
        self._warn_extrapolation(Ti[:1] if fixed else Ti)
        if g is not None:
            goal_arr: FloatArray = g
        elif self.learns_goal_:
            goal_arr = self._generate_goal(s[:-1], Ti, fixed)
        else:
            goal_arr = self.goal_
        # a goal per interval (GPR1S: the goal GP at each phase) takes the per-interval path
        fixed = fixed and goal_arr.ndim == 1
        if fixed:
            F = self._predict_forcing(s, np.broadcast_to(Ti[0], (n, self.n_task_dims_)))
            F0, F1 = F[:-1], F[1:]
        else:
            F01 = self._predict_forcing(np.concatenate([s[:-1], s[1:]]), np.vstack([Ti, Ti]))
            F0, F1 = F01[: n - 1], F01[n - 1 :]
        check_finite_result(F0, "the forcing term for these task parameters")
        check_finite_result(F1, "the forcing term for these task parameters")
        check_finite_result(goal_arr, "the predicted goal for these task parameters")
        corrected = self._terminal_active()
        if corrected and fixed:
            x, xd = self._terminal_fixed(F0, F1, x0, goal_arr, tau, dt, n_tau)
        elif corrected:  # each interval the weights of its own T held fixed
            phi = dmp.terminal_basis(s, self.alpha_s, dmp.terminal_span(n_tau))
            dF0, dF1 = self._terminal_varying(phi, Ti, x0, goal_arr, tau, n_tau)
            F0, F1 = F0 + dF0, F1 + dF1
            if n > n_tau:  # after tau the forcing is g - x0: the motion rests at its goal
                rest = np.broadcast_to(goal_arr - x0, F0.shape)[n_tau - 1 :]
                F0[n_tau - 1 :] = rest
                F1[n_tau - 1 :] = rest
            x, xd = self._rollout(F0, F1, x0, goal_arr, tau, dt)
        else:
            x, xd = self._rollout(F0, F1, x0, goal_arr, tau, dt)
        return (t, x, xd) if return_velocities else (t, x)

    def _terminal_active(self) -> bool:
        """Whether ``generate`` and ``step`` add the terminal correction: the parameter
        ``terminal_correction`` and the fitted ``terminal_correction_`` (demos that end at
        rest)."""
        return bool(self.terminal_correction and self.terminal_correction_)

    def _terminal_fixed(
        self, F0: FloatArray, F1: FloatArray, x0: FloatArray, goal: FloatArray, tau: float,
        dt: float, n_tau: int,
    ) -> tuple[FloatArray, FloatArray]:
        """Rollout with the terminal correction for fixed task parameters, with one rollout:
        the uncorrected one to ``tau`` plus the shapes' responses from rest
        (:func:`tpdmp.core.dmp.terminal_trajectories`) times their weights (the rollout is linear in
        the forcing term); after ``tau`` (``F0`` longer than ``n_tau - 1`` intervals) the forcing
        is ``g - x0`` and the motion continues from its corrected state at ``tau``."""
        m = n_tau - 1
        x, xd = self._rollout(F0[:m], F1[:m], x0, goal, tau, dt)
        a = dmp.terminal_coefficients(x[-1], xd[-1], goal, n_tau, tau, self.k, self.d_,
                                      self.alpha_s, self.gating)
        X, Xd = dmp.terminal_trajectories(n_tau, tau, self.k, self.d_, self.alpha_s, self.gating)
        x, xd = x + X @ a, xd + Xd @ a
        if F0.shape[0] > m:  # c = k (F - (g - x)) = 0 from here on: the spring alone
            rest = np.broadcast_to(goal - x[-1], F0[m:].shape)
            with np.errstate(over="ignore", invalid="ignore"):
                xa, xda = dmp.rollout(rest, rest, x[-1], goal, tau, dt, self.k, self.d_,
                                      self.alpha_s, v0=tau * xd[-1],
                                      s_init=dmp.discretize(dt, tau, self.k, self.d_,
                                                            self.alpha_s).decay ** m,
                                      gating=self.gating)
            x, xd = np.concatenate([x, xa[1:]]), np.concatenate([xd, xda[1:]])
        check_finite_result(x, "the generated trajectory")
        check_finite_result(xd, "the generated velocities")
        return x, xd

    def _rollout(
        self, F0: FloatArray, F1: FloatArray, x0: FloatArray, goal: FloatArray, tau: float,
        dt: float,
    ) -> tuple[FloatArray, FloatArray]:
        """:func:`tpdmp.core.dmp.rollout` with this model's constants, checked for finite results."""
        with np.errstate(over="ignore", invalid="ignore"):  # reported just below instead
            x, xd = dmp.rollout(F0, F1, x0, goal, tau, dt, self.k, self.d_, self.alpha_s,
                                gating=self.gating)
        check_finite_result(x, "the generated trajectory")
        check_finite_result(xd, "the generated velocities")
        return x, xd

    def _terminal_coeffs(
        self, T: FloatArray, x0: FloatArray, goal: FloatArray, tau: float, n: int,
    ) -> FloatArray:
        """Terminal-correction weights (2, n_dofs) of the motion with the task parameters ``T``
        (D_T,) held fixed, from ``x0`` to ``goal``, ``n`` samples over ``tau``: its end state by
        linearity (:func:`tpdmp.core.dmp.end_response`, no rollout)."""
        resp = dmp.end_response(n, tau, self.k, self.d_, self.alpha_s, self.gating)
        e = resp.end_state(self._forcing_end(T, tau, n, resp.forcing_gain), x0, goal)
        check_finite_result(e, "the forcing term for these task parameters")
        return dmp.terminal_coefficients(e[0], e[1], goal, n, tau, self.k, self.d_,
                                         self.alpha_s, self.gating)

    def _forcing_end(self, T: FloatArray, tau: float, n: int, gain: FloatArray) -> FloatArray:
        """``gain^T F`` (2, n_dofs) of the forcing term ``F`` (n, n_dofs) with ``T`` (D_T,) held
        fixed on ``n`` samples over ``tau`` (``gain`` (n, 2): :class:`tpdmp.core.dmp.EndResponse`)."""
        _, t = dmp.check_times_grid(tau, n)
        F = self._predict_forcing(dmp.phase(t, tau, self.alpha_s),
                                  np.broadcast_to(T, (n, self.n_task_dims_)))
        check_finite_result(F, "the forcing term for these task parameters")
        return gain.T @ F

    def _terminal_varying(
        self, phi: FloatArray, Ti: FloatArray, x0: FloatArray, goal: FloatArray,
        tau: float, n_tau: int,
    ) -> tuple[FloatArray, FloatArray]:
        """Terminal correction (two arrays (n - 1, n_dofs)) for task parameters per interval:
        on interval ``j`` the weights of the motion with ``Ti[j]`` held fixed (as :meth:`step`),
        towards that interval's goal (``goal`` (n_dofs,) or (n - 1, n_dofs), as generate
        computed it)."""
        goals = np.broadcast_to(goal, (Ti.shape[0], self.n_dofs_))
        dF0 = np.zeros((Ti.shape[0], self.n_dofs_))
        dF1 = np.zeros_like(dF0)
        active = np.flatnonzero(np.any(phi[:-1] != 0, axis=1) | np.any(phi[1:] != 0, axis=1))
        if active.size == 0:
            return dF0, dF1
        uniq, inv = np.unique(Ti[active], axis=0, return_inverse=True)
        inv = np.asarray(inv).reshape(-1)
        for u, Tu in enumerate(uniq):
            rows = active[inv == u]
            a = self._terminal_coeffs(Tu, x0, goals[rows[0]], tau, n_tau)
            dF0[rows] = phi[rows] @ a
            dF1[rows] = phi[rows + 1] @ a
        return dF0, dF1

    def reproduction_errors(self) -> FloatArray:
        """How far the model is from its own demonstrations at their own task parameters.

        GMR1S does not reproduce its demonstrations exactly (docs/sensitivity.md); check this
        before trusting a model elsewhere.

        Returns
        -------
        errors : ndarray, shape (n_demos, n_dofs)
            ``max_t |x(t) - x_demo(t)|`` per demo and DOF, for ``generate(task_params_[o],
            start=starts_[o])`` on the resampled demonstration grid: the goal is the model's
            default (learned, or the mean demonstrated goal when the goals are not learned), as
            ``generate`` gives it for the demo's task parameters. With repeated task values
            a row per group, against the group's mean motion (``positions_``); how far the
            recordings scatter about it is ``group_sd_`` (per sample and DOF), which no model
            can reproduce.
        """
        self._check_fitted()
        return demo_reproduction_errors(self)

    def initial_state(
        self, start: Any = None, goal: Any = None, duration: Any = None, n_steps: Any = None,
    ) -> DMPState:
        """State at ``t = 0`` for online execution with :meth:`step`.

        Parameters
        ----------
        start, goal, duration, n_steps :
            As in :meth:`generate`; the control period is ``duration / (n_steps - 1)``. A given
            ``goal`` stays fixed; otherwise it is (re-)predicted from the task parameters.

        Returns
        -------
        DMPState
        """
        self._check_fitted()
        x0, g, tau, n = self._resolve(start, goal, duration, n_steps)
        dt, _ = dmp.check_times_grid(tau, n)
        goal_arr = self.goal_ if g is None else g
        # copies: editing the state must never edit the model (its start_ / goal_)
        return DMPState(0, 0.0, 1.0, x0.copy(), np.zeros_like(x0), x0.copy(), goal_arr.copy(),
                        tau, dt, g is not None or not self.learns_goal_)

    def _step_task(self, state: Any, task_params: Any) -> FloatArray:
        """Checks of :meth:`step`: fitted, valid state, task parameters (n_task_dims,) in range.

        A cheap path for the usual case (a DMPState from this model, a float64 vector in range:
        well under a microsecond); anything else goes through the full checks, which raise.
        """
        bounds = getattr(self, "_task_bounds_list", None)
        if bounds is None:
            self._check_fitted()
            lo, hi = self.task_bounds_  # a model restored without the cached lists
            bounds = self._task_bounds_list = (lo.tolist(), hi.tolist())
        shape = (self.n_dofs_,)
        if not (type(state) is DMPState and 0.0 < state.dt < math.inf
                and 0.0 < state.duration < math.inf and 0.0 <= state.s <= 1.0
                and type(state.x) is np.ndarray and state.x.shape == shape
                and type(state.xd) is np.ndarray and state.xd.shape == shape
                and type(state.start) is np.ndarray and state.start.shape == shape
                and type(state.goal) is np.ndarray and state.goal.shape == shape):
            check_state(state, self.n_dofs_)
            if not isinstance(state, DMPState):  # e.g. a TPGMMState: it has no phase
                raise ValueError(f"state must be a DMPState from initial_state() or step() of "
                                 f"this model, got {type(state).__name__}")
        T = _fast_query_task(task_params, self.n_task_dims_)
        if T is not None:
            if all(a <= v <= b for a, v, b in zip(bounds[0], T.tolist(), bounds[1],
                                                   strict=True)):
                return T
        T = check_query_task(task_params, self.n_task_dims_)
        return self._check_task_range(T)

    def step(self, state: DMPState, task_params: Any) -> DMPState:
        """Advance one control period with the current task parameters (pure function).

        Parameters
        ----------
        state : DMPState
            From :meth:`initial_state` or a previous :meth:`step`.
        task_params : array_like, shape (n_task_dims,)
            Task parameters now; they may change at every step. Never warns about extrapolation (a
            control loop): check :meth:`task_distance` once where it matters.

        Returns
        -------
        DMPState
            The state one period later.

        Raises
        ------
        ValueError
            Unfitted model, invalid ``state`` or ``task_params``; :class:`OutOfRangeError`
            if they are too extreme for finite numbers.
        """
        T = self._step_task(state, task_params)
        disc = dmp.discretize(state.dt, state.duration, self.k, self.d_, self.alpha_s)
        s0 = state.s
        s1 = s0 * disc.decay
        F = self._step_forcing(s0, s1, T)
        # the state's goal unless it follows the task (a state of a model that learns goals
        # stepped by one that does not keeps its goal)
        goal = state.goal if state.fixed_goal or not self.learns_goal_ else self._step_goal(T, s0)
        if self.terminal_correction and self.terminal_correction_:  # _terminal_active, inline
            F = self._step_terminal(state, T, goal, s0, s1, F)
        x, xd = _step_kernel(disc, self.k, s0, s1, state.x, state.xd, state.start, goal, F,
                             self.gating)
        if not all(map(math.isfinite, x.tolist() + xd.tolist())):
            raise OutOfRangeError("step gave a non-finite state: the task parameters or the "
                                  "state are too extreme for this model")
        return DMPState(state.index + 1, state.t + state.dt, s1, x, xd, state.start, goal,
                        state.duration, state.dt, state.fixed_goal)

    def _step_terminal(
        self, state: DMPState, T: FloatArray, goal: FloatArray, s0: float, s1: float,
        F: FloatArray,
    ) -> FloatArray:
        """Forcing term ``F`` (2, n_dofs) of one control period with the terminal correction:
        its weights are those of the motion with ``T`` held fixed (cached per task value, start,
        goal, time grid, DMP constants and fit); from ``t = tau`` on, ``g - x0`` (the motion
        rests at its goal)."""
        win = getattr(self, "_terminal_window", None)  # phases where the shapes live, per grid
        if win is None or win[0] != (state.duration, state.dt, self.alpha_s):
            n = int(round(state.duration / state.dt)) + 1
            span = dmp.terminal_span(n)
            win = self._terminal_window = ((state.duration, state.dt, self.alpha_s), n, span,
                                           math.exp(-self.alpha_s * (1.0 - span)),
                                           math.exp(-self.alpha_s))
        _, n, span, s_on, s_off = win
        if state.index >= n - 1:
            return np.broadcast_to(goal - state.start, F.shape)
        if s1 >= s_on or s0 <= s_off:  # the period lies before or after the shapes
            return F
        w = [(-math.log(max(s, TINY)) / self.alpha_s - 1.0 + span) / span for s in (s0, s1)]
        # the weights depend on the fit (new arrays at every fit) and the DMP constants too
        key = (T.tobytes(), state.start.tobytes(), goal.tobytes(), state.duration, state.dt,
               self.k, self.d, self.alpha_s, self.gating)
        fitted = getattr(self, "positions_", None)
        cache = getattr(self, "_terminal_cache", None)
        if cache is None or cache[0] != key or cache[1] is not fitted:
            cache = self._terminal_cache = (
                key, fitted, self._terminal_coeffs(T, state.start, goal, state.duration, n))
        # dmp.terminal_basis at (s0, s1), in Python floats (two points)
        phi = [dmp.terminal_shapes(v) if 0.0 < v < 1.0 else (0.0, 0.0) for v in w]
        return F + np.array(phi) @ cache[2]


def demo_reproduction_errors(model: Any) -> FloatArray:
    """``max_t |x(t) - x_demo(t)|`` of a fitted estimator on its own demonstrations.

    Each demo is generated as ``generate(task_params_[o], start=starts_[o])`` on its resampled
    time grid: the goal is the model's default (learned from ``T``, or the mean demonstrated
    goal), what a user gets for the demo's own task; the start is the demo's own (a motion
    starts where the robot is).

    Parameters
    ----------
    model : fitted estimator
        Has ``generate`` and the fitted ``task_params_``, ``starts_``, ``goals_`` and
        ``positions_``.

    Returns
    -------
    errors : ndarray, shape (n_demos, n_dofs)
    """
    out = np.empty((model.n_demos_, model.n_dofs_))
    for o in range(model.n_demos_):
        _, x = model.generate(model.task_params_[o], start=model.starts_[o])
        out[o] = np.abs(x - model.positions_[o]).max(axis=0)
    return out


def set_params(estimator: Any, params: dict[str, Any]) -> Any:
    """Set constructor parameters of ``estimator`` (unknown names raise ``ValueError``).

    Parameters
    ----------
    estimator : estimator
        Anything with ``get_params()``.
    params : dict of str -> object
        New values; all names are checked before any is set.

    Returns
    -------
    estimator
        The same object.
    """
    valid = estimator.get_params()
    unknown = [k for k in params if k not in valid]
    if unknown:
        raise ValueError(f"unknown parameter {', '.join(map(repr, unknown))} for "
                         f"{type(estimator).__name__}; valid: {sorted(valid)}")
    swap_params(estimator, params)  # one statement: concurrent readers see old or new
    return estimator


def check_state(state: Any, n_dofs: int) -> None:
    """Validate an online state (cheap: this runs every control step).

    ``dt`` and ``duration`` must be finite and > 0, ``s`` in ``[0, 1]``, and ``x``, ``xd``,
    ``start``, ``goal`` vectors of length ``n_dofs`` (``dt = 0`` used to divide by zero,
    ``dt < 0`` to run away).

    Parameters
    ----------
    state : DMPState
        The state passed to ``step``.
    n_dofs : int
        Number of DOFs of the model.
    """
    try:
        dt, tau = float(state.dt), float(state.duration)
        s = float(getattr(state, "s", 1.0))  # TPGMMState has no phase
        vecs = (state.x, state.xd, state.start, state.goal)
    except (AttributeError, TypeError, ValueError):
        raise ValueError(f"state must be a DMPState from initial_state() or step(), got "
                         f"{type(state).__name__}") from None
    if not (0.0 < dt < math.inf and 0.0 < tau < math.inf and 0.0 <= s <= 1.0):
        raise ValueError(f"state has an invalid time base (dt = {dt!r}, duration = {tau!r}, "
                         f"s = {s!r}): dt and duration must be > 0 and finite, s in [0, 1]")
    for name, v in zip(("x", "xd", "start", "goal"), vecs, strict=True):
        # finiteness is checked on the result (a NaN here gives a NaN there)
        if type(v) is np.ndarray and v.ndim == 1 and v.shape != (n_dofs,):
            raise ValueError(f"state.{name} has shape {v.shape}: {v.shape[0]} DOFs, but this "
                             f"model has {n_dofs}; a state from another model? (use this "
                             "model's initial_state())")
        if type(v) is not np.ndarray or v.shape != (n_dofs,):
            raise ValueError(f"state.{name} must be a float array of shape ({n_dofs},)")


def _fast_query_task(task_params: Any, n_task_dims: int) -> FloatArray | None:
    """``task_params`` itself if it is already a finite float64 vector of length ``n_task_dims``.

    The cheap check of the :meth:`BaseTaskDMP.step` hot path; ``None`` means "validate fully"
    (:func:`tpdmp.core.validation.check_query_task` then raises the ``ValueError``, or converts).
    """
    if (type(task_params) is np.ndarray and task_params.dtype == np.float64
            and task_params.shape == (n_task_dims,)
            and all(map(math.isfinite, task_params.tolist()))):
        return task_params
    return None


#: (disc, k, A0, As) of the last call; replaced as a whole, so concurrent readers stay consistent
_STEP_CACHE: tuple[Any, ...] = (None, None, None, None)


def _step_matrices(disc: dmp.Discretization, k: float) -> tuple[FloatArray, FloatArray]:
    """The step matrix of :func:`_step_kernel` is ``A0 + s0 As`` (columns x, xd, g, x0, F0, F1).

    :func:`tpdmp.core.dmp.step` maps ``(x, v = tau xdot)``; here the velocity column is scaled by
    ``tau`` and the velocity row by ``1 / tau``, so the kernel maps ``(x, xdot)`` directly.
    """
    global _STEP_CACHE
    c = _STEP_CACHE
    if c[0] is disc and c[1] == k:
        return c[2], c[3]
    E, eg, es, ep = disc.E, disc.e_goal, disc.e_s, disc.e_p
    A0 = np.zeros((2, 6))
    A0[:, :2] = E
    A0[:, 2] = k * eg
    As = np.zeros((2, 6))
    As[:, 2] = -k * es  # goal
    As[:, 3] = k * es  # start
    As[:, 4] = k * (es - ep)  # F0
    As[:, 5] = k * ep  # F1
    for A in (A0, As):
        A[:, 1] *= disc.tau
        A[1] /= disc.tau
    _STEP_CACHE = (disc, k, A0, As)
    return A0, As


def _step_kernel(
    disc: dmp.Discretization, k: float, s0: float, s1: float, x: FloatArray, xd: FloatArray,
    start: FloatArray, goal: FloatArray, F: FloatArray, gating: bool,
) -> tuple[FloatArray, FloatArray]:
    """:func:`tpdmp.core.dmp.step` as one 2 x 6 matmul (equal to rounding; checked in the tests).

    ``z_{j+1} = E z_j + k g e_goal + s0 (c0 e_s + (c1 - c0) e_p)`` with ``c = k (F - (g - x0))``
    is linear in ``(x, v, g, x0, F0, F1)``; ``F`` has shape (2, n_dofs) (rows ``F0``, ``F1``).
    Takes and returns the position and the velocity ``xd`` (not the scaled ``tau xd``).
    """
    A0, As = _step_matrices(disc, k)
    if gating:
        A = A0 + As * (s0 * np.array([1.0, 1.0, 1.0, 1.0, dmp.gating_factor(s0),
                                      dmp.gating_factor(s1)]))
    else:
        A = A0 + s0 * As
    z = A @ np.concatenate((x, xd, goal, start, F.ravel())).reshape(6, x.shape[0])
    return z[0], z[1]
