r"""GPR1S: one-step DMP whose forcing term is a GP over ``(s, T)`` (Stulp et al. 2013).

Pervez & Lee (2018) Sect. 6 (the GPR1S baseline), specified in docs/method.rst §6.4.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial.distance import cdist

from ..core import dmp
from ..core._errors import ModelFileError
from ..core.validation import FloatArray, check_finite_result, check_int
from ..estimators._state import (
    MAX_LEGACY_GP_POINTS,
    check_budget,
    data_shapes,
    dmp_state,
    new_estimator,
    read_data,
    restore_common,
    state_hook,
    take,
)
from ..estimators.base import BaseTaskDMP
from .gpr2s import (
    GPHyperparameters,
    GPPosterior,
    _import_sklearn,
    check_nu,
    fit_gp_hyperparameters,
    hyperparameters_meta,
    matern,
    restored_or_fitted,
    restored_posterior,
    saved_hyperparameters,
)


def even_subsample(n: int, m: int) -> np.ndarray:
    """Indices of at most ``m`` points spread evenly over ``range(n)`` (all if ``n <= m``).

    Parameters
    ----------
    n : int
        Number of points.
    m : int
        Maximum number to keep.

    Returns
    -------
    idx : ndarray of int, shape (min(n, m),) at most
    """
    if n <= m:
        return np.arange(n)
    return np.unique(np.round(np.linspace(0, n - 1, m)).astype(int))


class GPR1S(BaseTaskDMP):
    r"""One-step DMP with a zero-mean GP forcing term ``F_j(s, T)`` per DOF (docs/method.rst §6.4).

    Training data of DOF ``j``: all ``N = M n`` complete points ``x_i = (s_t, T_o)`` with targets
    ``F_tar,o,j(s_t)``. Kernel (isotropic over the *raw* concatenated input, one length scale
    for ``s`` and ``T`` alike, as in the paper; ``s`` spans ~1 and ``T`` far less, which is part of
    why GPR1S extrapolates poorly)::

        k(x, x') = sigma_f^2 (1 + sqrt3 r / ell) exp(-sqrt3 r / ell) + sigma_n^2 [x = x'],
        r = |x - x'|                                                   (Matern nu = 3/2)

    ``(ell, sigma_f, sigma_n)`` by type-II maximum likelihood (scikit-learn, L-BFGS-B with
    restarts) on at most ``max_fit_points`` evenly subsampled points, with
    ``ell in [1e-2 min_d range_d, 1e2 max_d range_d]`` over the input columns and
    ``sigma_n >= 1e-6 std(F)``; then the GP is conditioned on all ``N`` points,
    ``alpha = (K + sigma_n^2 I)^{-1} y``, and the forcing term is the posterior mean
    ``F(x*) = k(x*, X) alpha`` (cheap enough for the online ``step``).

    With learned goals (``fit(..., goal_as_task_param=True)``, or ``'auto'``; striking task,
    paper Sect. 6.2.2) a separate GP per DOF maps ``(s, T)`` to the (constant-per-demo) goal and
    is evaluated at every step: the goal is time-varying, held on each sample interval at its
    value at the interval's start.

    Parameters
    ----------
    nu : float
        Matern smoothness, one of 0.5, 1.5, 2.5, inf (ours: 1.5).
    max_fit_points : int
        Maximum number of points for the hyper-parameter fit. The sweeping experiment and the
        generalization benchmark (``benchmarks/generalization.py``) use 400; the obstacle
        experiment's 600 points fit in the default. For demos recorded coarsely and up-sampled
        for learning (the striking task), the striking experiment and the benchmark fit GPR1S
        on the recorded samples only (:class:`tpdmp.experiments._harness.OnRecording`): the
        exact GP costs ``O(N^3)`` in all ``N`` samples, and interpolated samples add no
        information.
    n_restarts : int
        Optimizer restarts (default 1: each ML-II evaluation costs O(n^3) for up to 1000
        points; on the obstacle task 0 and 5 restarts reached the same optimum).
    random_state : int
        Seed of the restarts.
    standardize_inputs : bool
        Variant beyond the paper (clearly not the literal baseline): z-score ``s`` and each task
        dimension before the isotropic kernel.
    predict_goal : bool or None
        Deprecated (removed in the next release): use ``fit(..., goal_as_task_param=...)``,
        the keyword of every estimator (default ``'auto'``). True / False are that keyword's
        True / False: learn the time-varying goal GP, or not.
    alpha_s, k, d, gating, smoothing :
        DMP constants and the demonstrations' smoothing, see :class:`tpdmp.estimators.base.BaseTaskDMP`.

    Attributes
    ----------
    gps_ : list of GPPosterior
        Forcing-term GP of each DOF (inputs in the possibly standardized space).
    goal_gps_ : list of GPPosterior
        Goal GP of each DOF (empty unless the goals are learned).
    hyperparameters_ : list of GPHyperparameters
        Forcing GPs' hyper-parameters, then the goal GPs'.
    input_mean_, input_scale_ : ndarray, shape (1 + n_task_dims,)
        Input standardization (zeros and ones for the literal baseline).
    """

    def __init__(
        self, nu: float = 1.5, max_fit_points: int = 1000, n_restarts: int = 1,
        random_state: int = 0, standardize_inputs: bool = False, predict_goal: bool | None = None,
        alpha_s: float = dmp.ALPHA_S_DEFAULT, k: float = dmp.K_DEFAULT,
        d: float | None = None, gating: bool = False,
        smoothing: str | None = "auto",
    ) -> None:
        super().__init__(alpha_s=alpha_s, k=k, d=d, gating=gating, smoothing=smoothing)
        self.nu = nu
        self.max_fit_points = max_fit_points
        self.n_restarts = n_restarts
        self.random_state = random_state
        self.standardize_inputs = standardize_inputs
        self.predict_goal = predict_goal

    # -- fitting ----------------------------------------------------------------------------------
    def _fit_forcing(self) -> None:
        nu, Xs, bounds, idx = self._training_inputs()
        _import_sklearn()

        def fit_one(i: int, y: FloatArray) -> GPPosterior:
            hyper = restored_or_fitted(self, i, lambda: fit_gp_hyperparameters(
                Xs[idx], y[idx, None], nu, bounds, self.n_restarts, self.random_state))
            return GPPosterior.fit(Xs, y[:, None], hyper)

        Y = self._targets()
        self._set_posteriors([fit_one(i, Y[:, i]) for i in range(Y.shape[1])])

    def _targets(self) -> FloatArray:
        """Training targets (N, n_gps): each DOF's forcing targets, then (learned goals)
        each DOF's goal repeated over the samples of its demo."""
        B, n = self.n_dofs_, self.n_steps_
        cols = [self.forcing_targets_[:, :, j].ravel() for j in range(B)]
        if self.goal_as_task_param_:
            cols += [np.repeat(self.goals_[:, j], n) for j in range(B)]
        return np.column_stack(cols)

    def _set_posteriors(self, gps: list[GPPosterior]) -> None:
        B = self.n_dofs_
        self.gps_ = gps[:B]
        self.goal_gps_: list[GPPosterior] = gps[B:]
        self.hyperparameters_: list[GPHyperparameters] = [gp.hyper for gp in gps]
        self.learns_goal_ = bool(self.goal_as_task_param_)

    def _training_inputs(self) -> tuple[float, FloatArray, tuple[float, float], np.ndarray]:
        """Checked ``nu``, the (standardized) training inputs (N, 1 + n_task_dims), the
        length-scale bounds and the indices of the hyper-parameter fit."""
        nu = check_nu(self.nu)
        m = check_int(self.max_fit_points, "max_fit_points", minimum=2)
        check_int(self.n_restarts, "n_restarts", minimum=0)
        check_int(self.random_state, "random_state", minimum=0)
        M, n = self.n_demos_, self.n_steps_
        X = np.column_stack([np.tile(self.s_, M), np.repeat(self.task_params_, n, axis=0)])
        if self.standardize_inputs:
            self.input_mean_ = X.mean(axis=0)
            self.input_scale_ = X.std(axis=0)
        else:
            self.input_mean_ = np.zeros(X.shape[1])
            self.input_scale_ = np.ones(X.shape[1])
        Xs = (X - self.input_mean_) / self.input_scale_
        span = np.ptp(Xs, axis=0)
        bounds = (1e-2 * float(span.min()), 1e2 * float(span.max()))
        idx = even_subsample(X.shape[0], m)
        self.fit_indices_ = idx
        return nu, Xs, bounds, idx

    # -- model files (tpdmp.io frames them) -------------------------------------------------------
    def _get_state(self) -> tuple[dict[str, Any], dict[str, np.ndarray], dict[str, Any]]:
        """Parameters, arrays and metadata of a model file: the data, the GPs' posterior
        weights ``fit.alpha_`` (n_gps, N) and hyper-parameters (so load does not re-fit).
        """
        params, arrays, meta = dmp_state(self)
        arrays["fit.alpha_"] = np.stack([gp.alpha[:, 0] for gp in self.gps_ + self.goal_gps_])
        meta["gp_hyperparameters"] = hyperparameters_meta(self.hyperparameters_)
        return params, arrays, meta

    @classmethod
    @state_hook
    def _from_state(cls, params: Any, arrays: Any, meta: dict[str, Any]) -> GPR1S:
        """A new, validated model from :meth:`_get_state`'s output. Format 2 (data and
        hyper-parameters only) conditions the GPs again, ``O(N^3)``: refused above
        :data:`tpdmp.estimators._state.MAX_LEGACY_GP_POINTS` points.
        """
        model, fitted = new_estimator(cls, params, meta, ("gp_hyperparameters",))
        N = fitted["n_demos_"] * fitted["n_steps_"]
        n_gps = fitted["n_dofs_"] * (1 + bool(model.goal_as_task_param_))
        shapes = data_shapes(fitted)
        if meta["version"] >= 3:
            shapes["fit.alpha_"] = (n_gps, N)
        elif N > MAX_LEGACY_GP_POINTS:
            raise ModelFileError(
                f"this format-2 GPR1S file needs its GP conditioned on {N} points on load "
                f"(O(N^3) time, ~{5 * 8 * N * N >> 20} MB); the limit is {MAX_LEGACY_GP_POINTS}: "
                "load it with the tpdmp that wrote it and save it again")
        check_budget(shapes)
        X, T, G = read_data(arrays, fitted)
        model._set_training_data(X, T, float(fitted["duration_"]), G)
        hypers = saved_hyperparameters(meta, check_nu(model.nu), n_gps)
        if meta["version"] < 3:
            model._restored_hyperparameters = hypers  # type: ignore[attr-defined]
            try:
                model._fit_forcing()
            finally:
                model.__dict__.pop("_restored_hyperparameters", None)
        else:
            _, Xs, _, _ = model._training_inputs()
            alpha = take(arrays, "fit.alpha_", (n_gps, N))
            Y = model._targets()
            model._set_posteriors([restored_posterior(Xs, alpha[i][:, None], Y[:, i:i + 1], h,
                                                      "fit.alpha_")
                                   for i, h in enumerate(hypers)])
            # |F(x)| <= signal_var * sum |alpha| (the Matern correlation is <= 1): finite
            # everywhere, checked in O(N) instead of evaluating the N x N kernel at the demos
            bound = [h.signal_var * float(np.sum(np.abs(a))) for h, a in zip(hypers, alpha,
                                                                              strict=True)]
            if not all(np.isfinite(bound)):
                raise ModelFileError("the GP posterior weights are too large for finite numbers")
            return restore_common(model, meta, fitted, arrays)
        model._check_fit_result()
        return restore_common(model, meta, fitted, arrays)

    # -- prediction -------------------------------------------------------------------------------
    def _eval(self, gps: list[GPPosterior], s: FloatArray, T: FloatArray) -> FloatArray:
        Xq = (np.column_stack([s, T]) - self.input_mean_) / self.input_scale_
        D = cdist(Xq, gps[0].X)  # all GPs share the training inputs
        out = np.empty((Xq.shape[0], len(gps)))
        for j, gp in enumerate(gps):
            h = gp.hyper
            out[:, j] = (h.signal_var * matern(D / h.length_scale, h.nu)) @ gp.alpha[:, 0]
        return out

    def _predict_forcing(self, s: FloatArray, T: FloatArray) -> FloatArray:
        return self._eval(self.gps_, s, T)

    def goal_at(self, s: Any, task_params: Any) -> FloatArray:
        """Time-varying goal ``g(s, T)`` of the goal GPs (goals learned only: ``fit(...,
        goal_as_task_param=True)``, or ``'auto'`` where the demos' goals differ).

        Parameters
        ----------
        s : array_like, shape (n,)
            Phase values, in ``[0, 1]`` (:class:`~tpdmp.OutOfRangeError` otherwise).
        task_params : array_like, shape (n_task_dims,) or (n, n_task_dims)

        Returns
        -------
        goal : ndarray, shape (n, n_dofs)

        Warns
        -----
        ExtrapolationWarning
            Once, beyond :data:`tpdmp.estimators._distance.EXTRAPOLATION_THRESHOLD` (:meth:`task_distance`).
        """
        self._check_fitted()
        if not self.learns_goal_:
            raise ValueError("goal_at needs a model fitted with goal_as_task_param=True")
        sv = self._phases(s)
        T = self._task_matrix(task_params, sv.shape[0])
        self._warn_extrapolation(T)
        G = self._eval(self.goal_gps_, sv, T)
        return check_finite_result(G, "the predicted goal")

    def _predict_goal(self, T: FloatArray) -> FloatArray:
        if not self.learns_goal_:
            return super()._predict_goal(T)
        # the goal at the end of the demonstrated phase range
        return self._eval(self.goal_gps_, np.full(T.shape[0], self.s_[-1]), T)

    def _generate_goal(self, s: FloatArray, Ti: FloatArray, fixed: bool) -> FloatArray:
        """The time-varying goal of :meth:`generate` (docs/method.rst §6.4): the goal GP at
        ``(s_j, T_j)`` on every sample interval, (n - 1, n_dofs), fixed task parameters or not."""
        return self._eval(self.goal_gps_, s, Ti)

    def _step_goal(self, T: FloatArray, s0: float) -> FloatArray:
        """The goal of :meth:`step` (learned goals): ``g(s_j, T)`` at the phase of the period's
        start, as :meth:`generate` holds it on each sample interval."""
        return self._eval(self.goal_gps_, np.array([s0]), T[None])[0]
