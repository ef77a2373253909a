r"""Shared machinery of every DMP-based task-parameterized estimator.

Subclasses (``TPDMP`` and the DMP baselines) only learn a forcing term ``F(s, T)`` (and optionally a
goal ``g(T)``); this base class does the rest the same way for all of them, so comparisons are fair:

* ``fit``: validation, paper Sect. 3 preprocessing (common duration, linear resampling to equal
  sample counts), forcing targets ``F_tar`` (Sect. 2.1), then ``_fit_forcing``.
* ``generate``: task parameters fixed, per step, or a callable of time (Sect. 6.1, Fig. 9); the
  forcing term is evaluated at both ends of every sample interval with that interval's task
  parameters and the DMP is integrated exactly (:func:`tpdmp.dmp.rollout`).
* ``initial_state`` / ``step``: the same recurrence one control step at a time; repeated calls
  with the same task parameters reproduce ``generate`` exactly.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from . import dmp
from .validation import (
    FloatArray,
    as_finite_array,
    check_demos,
    check_int,
    check_positive,
    check_query_task,
    check_task_params,
    check_vector,
)

TaskInput = Any  # (n_task_dims,) | (n_steps, n_task_dims) | Callable[[float], array]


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


class BaseTaskDMP:
    """Base class: DMP constants, preprocessing, generation and online stepping.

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
    """

    #: whether ``_predict_goal`` is learned (set by subclasses at fit time)
    learns_goal_: bool = False

    def __init__(
        self, alpha_s: float = dmp.ALPHA_S_DEFAULT, k: float = dmp.K_DEFAULT,
        d: float | None = None, gating: bool = False,
    ) -> None:
        self.alpha_s = alpha_s
        self.k = k
        self.d = d
        self.gating = gating

    # -- sklearn-style parameter access ---------------------------------------------------------
    def get_params(self) -> dict[str, Any]:
        """Constructor parameters (hyper-parameters) as a dict."""
        import inspect

        names = [
            p for p in inspect.signature(type(self).__init__).parameters if p != "self"
        ]
        return {n: getattr(self, n) for n in names}

    def set_params(self, **params: Any) -> BaseTaskDMP:
        """Set constructor parameters; unknown names raise ``ValueError``."""
        valid = self.get_params()
        for key, value in params.items():
            if key not in valid:
                raise ValueError(f"unknown parameter {key!r} for {type(self).__name__}")
            setattr(self, key, value)
        return self

    @property
    def d_(self) -> float:
        return dmp.critical_damping(self.k) if self.d is None else float(self.d)

    # -- fitting ----------------------------------------------------------------------------------
    def _preprocess(self, demos: Any, task_params: Any, times: Any) -> None:
        check_positive(self.alpha_s, "alpha_s")
        check_positive(self.k, "k")
        if self.d is not None:
            check_positive(self.d, "d")
        demo_list, time_list = check_demos(demos, times)
        T = check_task_params(task_params, len(demo_list))
        t, X, duration = dmp.resample_demos(demo_list, time_list)
        dt = float(t[1] - t[0])
        s, F = dmp.forcing_targets(X, dt, duration, self.alpha_s, self.k, self.d_)
        self.n_demos_ = X.shape[0]
        self.n_dofs_ = X.shape[2]
        self.n_task_dims_ = T.shape[1]
        self.n_steps_ = X.shape[1]
        self.duration_ = duration
        self.times_ = t
        self.s_ = s
        self.positions_ = X
        self.forcing_targets_ = F
        self.task_params_ = T
        self.starts_ = X[:, 0, :].copy()
        self.goals_ = X[:, -1, :].copy()
        self.start_ = self.starts_.mean(axis=0)
        self.goal_ = self.goals_.mean(axis=0)

    def fit(self, demos: Any, task_params: Any, times: Any = None) -> BaseTaskDMP:
        """Learn from demonstrations.

        Parameters
        ----------
        demos : list of array_like, each shape (n_steps_o, n_dofs)
            At least two demonstrations; lengths may differ (they are resampled).
        task_params : array_like, shape (n_demos, n_task_dims)
            Task parameters of each demonstration.
        times : list of array_like, each shape (n_steps_o,), optional
            Time stamps; default: each demo spans one second.

        Returns
        -------
        self
        """
        self._preprocess(demos, task_params, times)
        self._fit_forcing()
        return self

    def _fit_forcing(self) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _check_fitted(self) -> None:
        if not hasattr(self, "forcing_targets_"):
            raise ValueError(f"this {type(self).__name__} is not fitted; call fit() first")

    # -- prediction -------------------------------------------------------------------------------
    def _predict_forcing(self, s: FloatArray, T: FloatArray) -> FloatArray:  # pragma: no cover
        """Forcing term, ``s`` (n,), ``T`` (n, n_task_dims) -> (n, n_dofs). Inputs validated."""
        raise NotImplementedError

    def _predict_goal(self, T: FloatArray) -> FloatArray:
        """Goal for task parameters ``T`` (n, n_task_dims) -> (n, n_dofs); default: mean demo goal."""
        return np.broadcast_to(self.goal_, (T.shape[0], self.n_dofs_))

    def _step_forcing(self, s0: float, s1: float, T: FloatArray) -> FloatArray:
        """Forcing term (2, n_dofs) at the phases ``s0, s1`` of one control period, ``T`` (D_T,)."""
        return self._predict_forcing(np.array([s0, s1]), np.vstack([T, T]))

    def _task_matrix(self, task_params: Any, n: int, name: str = "task_params") -> FloatArray:
        arr = as_finite_array(task_params, name, ndim=(0, 1, 2))
        if arr.ndim < 2:
            return np.broadcast_to(check_query_task(arr, self.n_task_dims_, name),
                                   (n, self.n_task_dims_))
        if arr.shape != (n, self.n_task_dims_):
            raise ValueError(
                f"{name} must have shape ({n}, {self.n_task_dims_}), got {arr.shape}"
            )
        return arr

    def predict_forcing(
        self, s: Any, task_params: Any, return_cov: bool = False
    ) -> FloatArray | tuple[FloatArray, FloatArray]:
        """Predicted forcing term.

        Parameters
        ----------
        s : array_like, shape (n,)
            Phase values.
        task_params : array_like, shape (n_task_dims,) or (n, n_task_dims)
        return_cov : bool
            Also return the predictive variance (models that have one override this).

        Returns
        -------
        F : ndarray, shape (n, n_dofs)
        """
        self._check_fitted()
        if return_cov:
            raise ValueError(f"{type(self).__name__} does not provide a forcing-term variance")
        sv = np.atleast_1d(as_finite_array(s, "s", ndim=(0, 1)))
        return self._predict_forcing(sv, self._task_matrix(task_params, sv.shape[0]))

    # -- generation -------------------------------------------------------------------------------
    def _resolve(
        self, start: Any, goal: Any, duration: Any, n_steps: Any
    ) -> tuple[FloatArray, FloatArray | None, float, int]:
        x0 = self.start_ if start is None else check_vector(start, self.n_dofs_, "start")
        g = None if goal is None else check_vector(goal, self.n_dofs_, "goal")
        tau = self.duration_ if duration is None else check_positive(duration, "duration")
        n = self.n_steps_ if n_steps is None else check_int(n_steps, "n_steps", minimum=2)
        return x0, g, tau, n

    def _task_sequence(self, task_params: TaskInput, t: FloatArray) -> FloatArray:
        if callable(task_params):
            fn: Callable[[float], Any] = task_params
            vals = [check_query_task(fn(float(ti)), self.n_task_dims_, "task_params(t)")
                    for ti in t]
            return np.array(vals)
        return self._task_matrix(task_params, t.shape[0])

    @staticmethod
    def _time_grid(tau: float, n: int, t_end: Any = None) -> tuple[float, FloatArray]:
        """Sample spacing and times: ``n`` samples over ``tau``, continued up to ``t_end``."""
        dt, t = dmp.check_times_grid(tau, n)
        if t_end is not None:
            t_stop = check_positive(t_end, "t_end")
            if t_stop < tau * (1 - 1e-12):
                raise ValueError(f"t_end ({t_stop}) must be >= the duration ({tau})")
            extra = int(np.ceil((t_stop - tau) / dt - 1e-9))
            t = np.concatenate([t, tau + dt * np.arange(1, extra + 1)])
        return dt, t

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
            the goal (the returned arrays then have more than ``n_steps`` rows).

        Returns
        -------
        times : ndarray, shape (n_steps,)
        positions : ndarray, shape (n_steps, n_dofs)
        velocities : ndarray, shape (n_steps, n_dofs), if ``return_velocities``
        """
        self._check_fitted()
        x0, g, tau, n = self._resolve(start, goal, duration, n_steps)
        dt, t = self._time_grid(tau, n, t_end)
        n = t.shape[0]
        T = self._task_sequence(task_params, t)
        s = dmp.phase(t, tau, self.alpha_s)
        Ti = T[:-1]
        fixed = bool(np.all(Ti == Ti[:1]))
        if fixed:
            F = self._predict_forcing(s, np.broadcast_to(Ti[0], (n, self.n_task_dims_)))
            F0, F1 = F[:-1], F[1:]
        else:
            F01 = self._predict_forcing(np.concatenate([s[:-1], s[1:]]), np.vstack([Ti, Ti]))
            F0, F1 = F01[: n - 1], F01[n - 1 :]
        if g is not None:
            goal_arr: FloatArray = g
        elif self.learns_goal_:
            goal_arr = self._predict_goal(Ti[:1])[0] if fixed else self._predict_goal(Ti)
        else:
            goal_arr = self.goal_
        x, xd = dmp.rollout(F0, F1, x0, goal_arr, tau, dt, self.k, self.d_, self.alpha_s,
                            gating=self.gating)
        return (t, x, xd) if return_velocities else (t, x)

    def reproduction_errors(self) -> FloatArray:
        """How far the model is from its own demonstrations at their own task parameters.

        GMR1S does not reproduce its demonstrations exactly (docs/sensitivity.md); check this
        before trusting a model elsewhere.

        Returns
        -------
        errors : ndarray, shape (n_demos, n_dofs)
            ``max_t |x(t) - x_demo(t)|`` per demo and DOF, for ``generate(task_params_[o],
            start=starts_[o], goal=goals_[o])`` on the resampled demonstration grid (for models
            that learn goals, the goal is predicted instead).
        """
        self._check_fitted()
        out = np.empty((self.n_demos_, self.n_dofs_))
        for o in range(self.n_demos_):
            goal = None if self.learns_goal_ else self.goals_[o]
            _, x = self.generate(self.task_params_[o], start=self.starts_[o], goal=goal)
            out[o] = np.abs(x - self.positions_[o]).max(axis=0)
        return out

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
        return DMPState(0, 0.0, 1.0, x0.copy(), np.zeros_like(x0), x0, goal_arr, tau, dt,
                        g is not None or not self.learns_goal_)

    def step(self, state: DMPState, task_params: Any) -> DMPState:
        """Advance one control period with the current task parameters (pure function).

        Parameters
        ----------
        state : DMPState
            From :meth:`initial_state` or a previous :meth:`step`.
        task_params : array_like, shape (n_task_dims,)
            Task parameters now; they may change at every step.

        Returns
        -------
        DMPState
            The state one period later.
        """
        T = _fast_query_task(task_params, self.n_task_dims_)
        if T is None:  # anything but a finite float64 vector of the right shape: full validation
            T = check_query_task(task_params, self.n_task_dims_)
        disc = dmp.discretize(state.dt, state.duration, self.k, self.d_, self.alpha_s)
        s0 = state.s
        s1 = s0 * disc.decay
        F = self._step_forcing(s0, s1, T)
        goal = state.goal if state.fixed_goal else self._predict_goal(T[None])[0]
        x, xd = _step_kernel(disc, self.k, s0, s1, state.x, state.xd, state.start, goal, F,
                             self.gating)
        return DMPState(state.index + 1, state.t + state.dt, s1, x, xd, state.start, goal,
                        state.duration, state.dt, state.fixed_goal)


def _fast_query_task(task_params: Any, n_task_dims: int) -> FloatArray | None:
    """``task_params`` itself if it is already a finite float64 vector of length ``n_task_dims``.

    The cheap check of the :meth:`BaseTaskDMP.step` hot path; ``None`` means "validate fully"
    (:func:`tpdmp.validation.check_query_task` then raises the ``ValueError``, or converts).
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

    :func:`tpdmp.dmp.step` maps ``(x, v = tau xdot)``; here the velocity column is scaled by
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
    """:func:`tpdmp.dmp.step` as one 2 x 6 matmul (equal to rounding; checked in the tests).

    ``z_{j+1} = E z_j + k g e_goal + s0 (c0 e_s + (c1 - c0) e_p)`` with ``c = k (F - (g - x0))``
    is linear in ``(x, v, g, x0, F0, F1)``; ``F`` has shape (2, n_dofs) (rows ``F0``, ``F1``).
    Takes and returns the position and the velocity ``xd`` (not the scaled ``tau xd``).
    """
    A0, As = _step_matrices(disc, k)
    if gating:
        A = A0 + As * (s0 * np.array([1.0, 1.0, 1.0, 1.0, 1.0 - s0**10, 1.0 - s1**10]))
    else:
        A = A0 + s0 * As
    U = np.empty((6, x.shape[0]))
    U[0] = x
    U[1] = xd
    U[2] = goal
    U[3] = start
    U[4:] = F
    z = A @ U
    return z[0], z[1]
