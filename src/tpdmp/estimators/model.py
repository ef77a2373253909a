r"""``TPDMP``: the paper's GMR1S estimator (Pervez & Lee 2018), a thin class over the pure functions.

Pipeline (paper Sects. 2-4, docs/method.rst §1-§5):

1. DMP forcing targets ``F_tar(s)`` of every demo and DOF (Sect. 2.1, :mod:`tpdmp.core.dmp`).
2. Per-demo GMMs over ``(s, F)`` with time-segment initialization and an eigenvalue floor
   (Sects. 2.2, 6; :func:`tpdmp.core.gmm.fit_em`).
3. Mixture of GMMs over ``(s, T, [g], F)`` per DOF; only ``phi`` and ``Sigma`` are learned, by DAEM
   over ``betas`` with the incomplete-data GMM (Sects. 3.1, 4; :mod:`tpdmp.core.mixture`).
4. Reproduction by GMR ``F = E[F | s, T]`` (Sect. 3.1); for fixed task parameters through the
   precomputed conditional GMM ``p(s, F | T)`` (Sect. 4.3); goals (and other meta-parameters)
   learned as task variables are predicted as ``E[g | T]`` (Sect. 6.2.2, docs/method.rst §5.3).

Options that are *not in the paper* are off unless stated and documented on the constructor.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ..core import dmp
from ..core.gmm import GMM, fit_em
from ..core.mixture import (
    IDGMM,
    DAEMTrace,
    Mixture,
    build_idgmm,
    build_mixture,
    complete_data,
    fit_daem,
    project_to_demos,
    sharpen_task,
)
from ..core.validation import (
    FloatArray,
    check_finite_result,
    check_query_task,
)
from ..forcing import _prior
from ..forcing._term import ForcingTerm, MixtureGMR, demo_correction, mixture_gmr
from . import _components, _options, _tpdmp_state
from ._components import K_BUDGET as K_BUDGET  # re-exported: documented constants
from ._components import K_LADDER as K_LADDER
from ._options import OPTIONS as OPTIONS  # re-exported: documented
from ._options import PAPER_BETAS as PAPER_BETAS
from ._state import state_hook
from ._tpdmp_fit import em_options, per_demo_gmms, reproduction_hint, warn_if_stopped
from .base import BaseTaskDMP

#: DMP constants of the library default: the shared alpha_s = ln 100 and the explicit override
#: k = :data:`tpdmp.core.dmp.K_STIFF` = 1000 (d = 2 sqrt(k), critical); see :mod:`tpdmp.core.dmp`.
ALPHA_S = dmp.ALPHA_S_DEFAULT
K_SPRING = dmp.K_STIFF
#: Per-temperature tolerance of the EM stopping rule (when ``iters_per_beta=None``).
TOL = 1e-3

#: Keyword arguments of :class:`TPDMP` for the paper's model (Sect. 3-4: the mixture of GMMs alone,
#: fitted in the demonstrations' units with the absolute eigenvalue floor ``eps``) with the paper's
#: K = 6, W = 15 for the obstacle task, EM to its stopping rule (tol 1e-3) and the DMP constants
#: alpha_s = 3, k = 100 of the sensitivity sweep (docs/sensitivity.md §1-2), and the recordings
#: used as they are (no smoothing). This was the library's default before the prior, the
#: standardization, the demo correction and the smoothing were added.
PAPER_MODEL: dict[str, Any] = {
    "n_components": 6,
    "n_input_components": 15,
    "iters_per_beta": None,
    "tol": 1e-3,
    "alpha_s": 3.0,
    "k": 100.0,
    "options": {"prior": "none", "demo_correction": False, "standardize": False},
    "smoothing": None,
    "extrapolation": 1.0,
    "terminal_correction": False,
}

#: Keyword arguments of :class:`TPDMP` that follow the paper's procedure with the constants of
#: the method page ``docs/method.rst`` (§1.3: alpha_s = ln 100, k = 156.25; §3.3: tol = 1e-4): the
#: paper's model (:data:`PAPER_MODEL`), K = 6, W = 15, EM to convergence at every temperature,
#: time-segment initialization, no projection.
PAPER_PROCEDURE: dict[str, Any] = {
    **PAPER_MODEL,
    "betas": PAPER_BETAS,
    "iters_per_beta": None,
    "init": "time",
    "projection": False,
    "options": {**PAPER_MODEL["options"], "task_gating": 1.0},
    "alpha_s": dmp.ALPHA_S_DEFAULT,
    "k": dmp.K_DEFAULT,
    "tol": 1e-4,
}


class TPDMP(BaseTaskDMP):
    r"""Task-parameterized DMP with a mixture of GMMs, DAEM and incomplete data (GMR1S).

    One DMP per DOF (docs/method.rst §1)::

        tau s' = -alpha_s s
        tau v' = k (g - x) - d v - k (g - x0) s + s k F(s, T),   tau x' = v

    The paper's model (Sect. 3.1, :data:`PAPER_MODEL`): the forcing term is the GMR of a
    mixture of per-demonstration GMMs over ``(s, T, F)``::

        p(s, T, F) = sum_o phi_o sum_m pi_{o,m} N((s, T, F); mu_{o,m}, Sigma_{o,m})
        F(s, T)    = E[F | s, T]

    with ``mu, pi`` from the per-demo GMMs and ``phi, Sigma`` from deterministic-annealing EM
    over ``betas`` with the incomplete-data GMM (Sect. 4).

    The library default (not in the paper; docs/method.rst §11.1) adds a linear prior ``P`` and
    a demo correction ``C_o``, so that every demonstration is given back exactly::

        F(s, T) = P(s, T) + sigma_F GMR_r(s, z(T)) + sum_o w_o(T) C_o(s)

    with ``z`` the standardized task parameters and the mixture fitted to the residual; beyond
    the demonstrated box the forcing term is blended towards the nearest demonstrated task
    (``extrapolation``), and every motion ends at its goal at rest (``terminal_correction``).
    Each parameter is explained, with when to change it, in the parameter guide
    (docs/parameters.rst); the warnings in docs/troubleshooting.rst.

    Parameters
    ----------
    n_components : int or 'auto'
        ``K``, components per demonstration GMM; ``'auto'``: the smallest of :data:`K_LADDER`
        that reproduces the demos within ``reproduction_tol``.
    n_input_components : int or 'auto'
        ``W``, components of the input-data GMM over ``s``; ``'auto'``: ``clip(ceil(2.5 K),
        10, n_steps)``.
    betas : sequence of float, optional
        DAEM temperatures in (0, 1]; default ``0.1, 0.2, ..., 1.0``.
    eps : float
        Eigenvalue floor of the covariances (relative when ``standardize``).
    tol : float
        EM stopping rule per temperature when ``iters_per_beta=None``.
    iters_per_beta : int or None
        Fixed EM iterations per temperature (default 20); ``None``: the stopping rule.
    init : {'time', 'kmeans'}
        Initialization of the GMMs.
    projection : bool
        Reset the ``(s, F) | T`` covariances to the per-demo ones after DAEM.
    extrapolation : 'auto' or float in [0, 1]
        Weight of the model's own extrapolation beyond the demonstrated box (0: hold the
        nearest demonstrated task; ``'auto'``: chosen per DOF by leave-one-demo-out).
    alpha_s, k, d : float
        DMP constants (default ``ln 100``, 1000, critical damping ``2 sqrt(k)``).
    gating : bool
        Gradual activation ``(1 - s**10)`` of the forcing term.
    smoothing : {'auto', 'always', None}
        Smoothing of noisy demonstrations before the forcing targets.
    terminal_correction : bool
        End every motion at its goal at rest at ``t = tau`` (demos that end at rest only).
    options : dict, optional
        The advanced switches, a key not given at its default (:data:`OPTIONS`,
        docs/parameters.rst "Options"): ``prior`` ('linear' or 'none'), ``demo_correction``,
        ``standardize``, ``incomplete_data`` (Sect. 4), ``idgmm_weight``, ``goal_in_idgmm``,
        ``task_gating``, ``eps_task``, ``min_iter`` / ``max_iter`` (EM per temperature),
        ``gmm_tol`` / ``gmm_max_iter`` (per-demo GMMs), ``reproduction_tol`` (fraction of a
        DOF's range beyond which ``fit`` warns, :class:`tpdmp.ReproductionWarning`),
        ``random_state`` (seed of ``init='kmeans'``).

    Attributes
    ----------
    n_components_, n_input_components_ : int
        The ``K`` and ``W`` used.
    mixture_, initial_mixture_ : Mixture
        The mixture after and before DAEM, leading axis ``n_dofs``.
    idgmm_ : IDGMM or None
    trace_ : DAEMTrace
        Iterations and log-likelihood per temperature.
    reproduction_errors_ : ndarray, shape (n_demos, n_dofs)
        :meth:`reproduction_errors` at the end of ``fit``.
    extrapolation_weight_ : ndarray, shape (n_dofs,)
        The extrapolation weight of each DOF.
    terminal_correction_ : bool
        Whether the demos end at rest, so that the terminal correction applies.
    """

    #: fitted arrays besides the mixture that prediction needs (saved by :mod:`tpdmp.io`)
    FITTED_ARRAYS = ("task_center_", "task_scale_", "forcing_scale_", "goal_scale_",
                     "forcing_table_", "goal_table_", "n_components_", "n_input_components_",
                     "extrapolation_weight_")

    has_forcing_variance = True  # GMR (tpdmp.estimators.uncertainty)

    def __init__(
        self,
        n_components: int | str = "auto",
        n_input_components: int | str = "auto",
        betas: Any = None,
        eps: float = 1e-6,
        tol: float = TOL,
        iters_per_beta: int | None = 20,
        init: str = "time",
        projection: bool = False,
        extrapolation: float | str = "auto",
        alpha_s: float = ALPHA_S,
        k: float = K_SPRING,
        d: float | None = None,
        gating: bool = False,
        smoothing: str | None = "auto",
        terminal_correction: bool = True,
        options: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(alpha_s=alpha_s, k=k, d=d, gating=gating, smoothing=smoothing)
        self.terminal_correction = terminal_correction
        self.n_components = n_components
        self.n_input_components = n_input_components
        self.betas = betas
        self.eps = eps
        self.tol = tol
        self.iters_per_beta = iters_per_beta
        self.init = init
        self.projection = projection
        self.extrapolation = extrapolation
        self.options = options

    @property
    def reproduction_tol(self) -> float:  # type: ignore[override]
        """``options['reproduction_tol']`` (see :data:`tpdmp.estimators.base.REPRODUCTION_TOL`)."""
        return float(_options.resolve(self.options)["reproduction_tol"])

    # ------------------------------------------------------------------------------------------
    def _validate_params(self) -> dict[str, Any]:
        """Check the hyper-parameters (:func:`tpdmp.estimators._options.check`); the resolved options."""
        return _options.check(self.get_params(), self.n_steps_)

    def fit(
        self, demos: Any, task_params: Any, times: Any = None,
        goal_as_task_param: bool | str = "auto",
        callback: Callable[[dict[str, Any]], None] | None = None, goals: Any = None,
        align: str | None = None,
    ) -> TPDMP:
        """Learn the skill from demonstrations.

        Transactional: if it raises, the model is exactly as before the call.

        Parameters
        ----------
        demos : list of array_like, each shape (n_steps_o, n_dofs)
            At least two demonstrations (resampled to a common duration and length).
        task_params : array_like, shape (n_demos, n_task_dims)
        times : list of array_like, each shape (n_steps_o,), optional
            Time stamps; default each demo spans one second.
        goal_as_task_param : {'auto', True, False}
            Learn each DOF's goal as an extra task variable and predict it from the task
            parameters (True, paper Sect. 6.2.2), use the mean demonstrated goal (False), or
            decide from the demos (``'auto'``, default, not in the paper: learned when the demos'
            goals differ by more than ``reproduction_tol`` of a DOF's range). The decision is in
            ``goal_as_task_param_``.
        callback : callable, optional
            Progress report, called with a dict after the component selection
            (``{'stage': 'components', 'n_components', 'n_input_components'}``) and after each
            DAEM temperature (``{'stage': 'daem', 'beta', 'n_iter', 'log_likelihood', 'change'}``).
        goals : array_like, shape (n_demos, n_dofs), optional
            Goal of each demonstration; default its last sample.
        align : {None, 'dtw'}
            Temporal alignment of repeated recordings (default None): :meth:`tpdmp.BaseTaskDMP.fit`.

        Returns
        -------
        self

        Warns
        -----
        ReproductionWarning
            A demo is missed at its own task parameters by more than ``reproduction_tol``.
        ConvergenceWarning
            EM at the last temperature (``beta = 1``) stopped at ``max_iter``.
        """
        if callback is not None and not callable(callback):
            raise ValueError(f"callback must be callable or None, got {type(callback).__name__}")
        self._preprocess(demos, task_params, times, goals, align)
        self._validate_params()
        self.goal_as_task_param_ = self._goal_choice(goal_as_task_param)
        self.terminal_correction_ = dmp.ends_at_rest(
            self.positions_, self.duration_, self.reproduction_tol * self._dof_ranges())
        self._fit_forcing(callback)
        self._check_reproduction()
        return self

    def _fit_forcing(self, callback: Callable[[dict[str, Any]], None] | None = None) -> None:
        if not hasattr(self, "goal_as_task_param_"):
            self.goal_as_task_param_ = False
        o = self._validate_params()
        betas = _options.betas(self.betas)
        eps = float(self.eps)
        eps_task = float(self.eps if o["eps_task"] is None else o["eps_task"])
        B, M, n = self.n_dofs_, self.n_demos_, self.n_steps_
        s = self.s_
        # standardized task parameters, linear prior at matched phase, scaled residual
        prior = _prior.fit_prior(self.task_params_, self.forcing_targets_,
                                 self.goals_ if self.goal_as_task_param_ else None,
                                 o["prior"] == "linear", o["standardize"])
        self.task_center_, self.task_scale_ = prior.center, prior.scale
        self.forcing_scale_, self.goal_scale_ = prior.forcing_scale, prior.goal_scale
        Z, coef, Rz, gcoef, goals = (prior.Z, prior.coef, prior.residual, prior.goal_coef,
                                     prior.goal_residual)
        # 2. per-demo GMMs over (s, F), all demos and DOFs in one batched EM
        em = em_options(self.init, o)
        demo = per_demo_gmms(s, Rz, eps, self.n_components, em, self.forcing_scale_,
                             o["reproduction_tol"] * self._dof_ranges(), self._deviation)
        K = demo.means.shape[-2]
        W = (_components.input_components(K, n) if self.n_input_components == "auto"
             else int(self.n_input_components))
        self.n_components_, self.n_input_components_ = np.array(K), np.array(W)
        if callback is not None:
            callback({"stage": "components", "n_components": K, "n_input_components": W})
        self.demo_gmms_ = (demo.weights, demo.means, demo.covariances)
        # 3. mixture of GMMs and complete data
        init = build_mixture(demo.weights, demo.means, demo.covariances, Z, goals, eps_task)
        X = complete_data(s, Z, Rz, goals)
        # 4. IDGMM: one s-GMM shared by all DOFs
        idg = None
        if o["incomplete_data"]:
            sg = fit_em(s[:, None], W, eps, **em)
            idg = build_idgmm(sg.weights, sg.means[:, 0], sg.covariances[:, 0, 0],
                              Z, B, goals if o["goal_in_idgmm"] else None)
        mix, trace = fit_daem(init, X, idg, betas, eps, self.tol, o["min_iter"], o["max_iter"],
                              self.iters_per_beta, float(o["idgmm_weight"]), callback)
        if self.projection:
            mix = project_to_demos(mix, init)
        mix = sharpen_task(mix, float(o["task_gating"]))
        self.initial_mixture_: Mixture = init
        self.idgmm_: IDGMM | None = idg
        self.trace_: DAEMTrace = trace
        self.learns_goal_ = bool(self.goal_as_task_param_)
        gmr = mixture_gmr(mix, self.n_task_dims_, self.learns_goal_)
        # the prior and the demo correction in one table over the phase grid
        table = np.concatenate([np.moveaxis(coef, 0, 1), np.zeros((n, M, B))], 1)
        gtable = np.concatenate([gcoef, np.zeros((M, B))], 0)
        if o["demo_correction"]:
            table, gtable = demo_correction(
                gmr, table, gtable, Z, s, self.forcing_targets_,
                self.goals_ if self.learns_goal_ else None, self.forcing_scale_, self.goal_scale_)
        self.forcing_table_, self.goal_table_ = table, gtable
        self.extrapolation_weight_ = self._extrapolation_weights(Z)
        self._set_mixture(mix, gmr)
        warn_if_stopped(trace, self.iters_per_beta, o["max_iter"], self.tol)

    def _deviation(self, dF: FloatArray, dg: FloatArray | None = None) -> FloatArray:
        """Deviation of the rollout (n, C) caused by a forcing-term deviation ``dF`` (n, C) on the
        sample grid and a goal deviation ``dg`` (C,) (the DMP is linear: zero start)."""
        zero = np.zeros(dF.shape[1])
        dt = float(self.times_[1] - self.times_[0])
        x, _ = dmp.rollout(dF[:-1], dF[1:], zero, zero if dg is None else dg, self.duration_, dt,
                           self.k, self.d_, self.alpha_s, gating=self.gating)
        return x

    def _extrapolation_weights(self, Z: FloatArray) -> FloatArray:
        """``extrapolation_weight_``: the parameter, or with ``'auto'`` the leave-one-demo-out
        blend of :func:`tpdmp.forcing._prior.extrapolation_weights` (1 where there is no evidence)."""
        if self.extrapolation != "auto":
            return np.full(self.n_dofs_, float(self.extrapolation))
        return _prior.extrapolation_weights(
            Z, self.forcing_targets_, self.goals_ if self.learns_goal_ else None,
            self._deviation, 1e-9 * self._dof_ranges())

    def _reproduction_hint(self, err: float, o: int, b: int) -> str:
        return reproduction_hint(self, _options.resolve(self.options), err, o, b)

    # ------------------------------------------------------------------------------------------
    def _set_mixture(self, mix: Mixture, gmr: MixtureGMR | None = None) -> None:
        """Store the mixture and build the fitted forcing term ``forcing_``
        (:class:`tpdmp.forcing._term.ForcingTerm`) from it and the fitted tables.

        The GMR factors (:func:`tpdmp.forcing._term.mixture_gmr`, unless given) are computed here once,
        by Cholesky factorizations and triangular solves (no covariance is inverted).
        """
        self.mixture_ = mix
        self.learns_goal_ = bool(getattr(self, "goal_as_task_param_", False))
        o = _options.resolve(self.options)
        if gmr is None:
            gmr = mixture_gmr(mix, self.n_task_dims_, self.learns_goal_)
        self.forcing_ = ForcingTerm(
            gmr, self.task_center_, self.task_scale_, self.task_params_, self.forcing_table_,
            self.goal_table_, self.forcing_scale_, self.goal_scale_, self.extrapolation_weight_,
            self.alpha_s, self.n_steps_, o["prior"] == "linear" or o["demo_correction"],
            o["demo_correction"])

    @property
    def _forcing(self) -> ForcingTerm:
        """``forcing_`` on the phase grid of the current ``alpha_s``."""
        ft: ForcingTerm = self.forcing_
        return ft if ft.alpha_s == self.alpha_s else ft.with_alpha_s(self.alpha_s)

    def _predict_forcing(self, s: FloatArray, T: FloatArray) -> FloatArray:
        return self._forcing.grid(s, T)

    def _predict_goal(self, T: FloatArray) -> FloatArray:
        return self._forcing.goal(T)

    def _step_forcing(self, s0: float, s1: float, T: FloatArray) -> FloatArray:
        return self._forcing.point(s0, s1, T)

    def _step_goal(self, T: FloatArray, s0: float) -> FloatArray:
        return self._forcing.goal_point(T)

    def _terminal_coeffs(
        self, T: FloatArray, x0: FloatArray, goal: FloatArray, tau: float, n: int,
    ) -> FloatArray:
        """:meth:`tpdmp.forcing._term.ForcingTerm.terminal_coeffs`; where it declines, the array path
        of :meth:`BaseTaskDMP._terminal_coeffs` (exact per-query shift)."""
        a = self._forcing.terminal_coeffs(T, x0, goal, tau, n,
                                          (self.k, self.d_, self.alpha_s, bool(self.gating)))
        return super()._terminal_coeffs(T, x0, goal, tau, n) if a is None else a

    # ------------------------------------------------------------------------------------------
    def predict_forcing(
        self, s: Any, task_params: Any, return_cov: bool = False
    ) -> FloatArray | tuple[FloatArray, FloatArray]:
        """GMR forcing term ``E[F | s, T]`` and optionally its variance ``Var[F | s, T]``.

        Parameters
        ----------
        s : array_like, shape (n,)
            Phase values, in ``[0, 1]`` (:class:`~tpdmp.OutOfRangeError` otherwise).
        task_params : array_like, shape (n_task_dims,) or (n, n_task_dims)
        return_cov : bool

        Returns
        -------
        mean : ndarray, shape (n, n_dofs)
        var : ndarray, shape (n, n_dofs), if ``return_cov``

        Warns
        -----
        ExtrapolationWarning
            Once per call beyond the threshold of :meth:`task_distance`.
        """
        self._check_fitted()
        sv = self._phases(s)
        T = self._task_matrix(task_params, sv.shape[0])
        self._warn_extrapolation(T)
        what = "the predicted forcing term"
        if not return_cov:
            return check_finite_result(self._predict_forcing(sv, T), what)
        mean, var = self._forcing.variance(sv, T)  # the variance is blended like the mean
        return check_finite_result(mean, what), check_finite_result(var, what)

    def predict_goal(self, task_params: Any) -> FloatArray:
        """Goal ``E[g | T]`` of each DOF when goals were learned as task variables (Sect. 6.2.2).

        Parameters
        ----------
        task_params : array_like, shape (n_task_dims,)

        Returns
        -------
        goal : ndarray, shape (n_dofs,)

        Warns
        -----
        ExtrapolationWarning
            Once per call beyond the threshold of :meth:`task_distance`.
        """
        self._check_fitted()
        if not self.learns_goal_:
            raise ValueError("goals were not learned: fit with goal_as_task_param=True")
        T = self._check_task_range(check_query_task(task_params, self.n_task_dims_))
        self._warn_extrapolation(T[None])
        return check_finite_result(self._predict_goal(T[None])[0], "the predicted goal")

    def conditional_gmms(self, task_params: Any) -> list[GMM]:
        """The conditional GMM ``p(s, F | T)`` of each DOF for fixed task parameters (Sect. 4.3).

        Parameters
        ----------
        task_params : array_like, shape (n_task_dims,)

        Returns
        -------
        list of GMM, one per DOF, over (s, F) (goal marginalized). With the options ``prior='linear'``
        or ``demo_correction`` this is the mixture part only (``F`` is then the residual
        ``sigma_F GMR_r``, in the forcing term's units); the forcing term adds ``P`` and ``C``
        (and, beyond the demonstrated box, blends with the box's nearest point: ``extrapolation``).
        """
        self._check_fitted()
        T = self._check_task_range(check_query_task(task_params, self.n_task_dims_))
        ft = self._forcing
        return ft.conditional_gmms(ft.standardized(T))

    # -- model files (tpdmp.io frames them) ---------------------------------------------------
    def _get_state(self) -> tuple[dict[str, Any], dict[str, np.ndarray], dict[str, Any]]:
        """Parameters, fitted arrays and metadata of a model file (:mod:`tpdmp.estimators._tpdmp_state`)."""
        return _tpdmp_state.get_state(self)

    @classmethod
    @state_hook
    def _from_state(cls, params: Any, arrays: Any, meta: dict[str, Any]) -> TPDMP:
        """A new, validated model from :meth:`_get_state`'s output (tpdmp.estimators._tpdmp_state)."""
        return _tpdmp_state.from_state(cls, params, arrays, meta)
