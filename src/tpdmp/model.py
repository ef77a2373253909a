r"""``TPDMP``: the paper's GMR1S estimator (Pervez & Lee 2018), a thin class over the pure functions.

Pipeline (paper Sects. 2-4, docs/method.rst §1-§5):

1. DMP forcing targets ``F_tar(s)`` of every demo and DOF (Sect. 2.1, :mod:`tpdmp.dmp`).
2. Per-demo GMMs over ``(s, F)`` with time-segment initialization and an eigenvalue floor
   (Sects. 2.2, 6; :func:`tpdmp.gmm.fit_em`).
3. Mixture of GMMs over ``(s, T, [g], F)`` per DOF; only ``phi`` and ``Sigma`` are learned, by DAEM
   over ``betas`` with the incomplete-data GMM (Sects. 3.1, 4; :mod:`tpdmp.mixture`).
4. Reproduction by GMR ``F = E[F | s, T]`` (Sect. 3.1); for fixed task parameters through the
   precomputed conditional GMM ``p(s, F | T)`` (Sect. 4.3); goals (and other meta-parameters)
   learned as task variables are predicted as ``E[g | T]`` (Sect. 6.2.2, docs/method.rst §5.3).

Options that are *not in the paper* are off unless stated and documented on the constructor.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

from . import _components, _predict, _prior, _step, _tpdmp_state, dmp
from ._components import K_BUDGET as K_BUDGET  # re-exported: documented constants
from ._components import K_LADDER as K_LADDER
from ._state import state_hook
from ._warnings import ConvergenceWarning
from .base import BaseTaskDMP
from .gmm import (
    GMM,
    conditional_terms,
    fit_em,
)
from .mixture import (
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
from .validation import (
    FloatArray,
    check_finite_result,
    check_int,
    check_positive,
    check_query_task,
)

PAPER_BETAS = tuple(np.round(np.linspace(0.1, 1.0, 10), 10).tolist())

#: DMP constants of the library default: the shared alpha_s = ln 100 and the explicit override
#: k = :data:`tpdmp.dmp.K_STIFF` = 1000 (d = 2 sqrt(k), critical); see :mod:`tpdmp.dmp`.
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
    "prior": "none",
    "demo_correction": False,
    "standardize": False,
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
    "task_gating": 1.0,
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
    eps_task : float, optional
        Initial variance of the task dims (default ``eps``).
    incomplete_data : bool
        Use the input-data GMM (Sect. 4).
    idgmm_weight : float
        Virtual points of the input-data GMM, as a multiple of the data points.
    tol, min_iter, max_iter : float, int, int
        EM stopping rule per temperature when ``iters_per_beta=None``.
    iters_per_beta : int or None
        Fixed EM iterations per temperature (default 20); ``None``: the stopping rule.
    init : {'time', 'kmeans'}
        Initialization of the GMMs.
    projection : bool
        Reset the ``(s, F) | T`` covariances to the per-demo ones after DAEM.
    task_gating : float
        Factor in (0, 1] on the task covariances after DAEM (1: off).
    goal_in_idgmm : bool
        With goals as task variables, the goal is observed in the input-data GMM.
    prior : {'linear', 'none'}
        Linear-in-``T`` prior with the mixture on its residual, or the mixture alone.
    demo_correction : bool
        Add each demo's remaining residual, exact at the demos.
    standardize : bool
        Fit the mixture in standardized coordinates.
    extrapolation : 'auto' or float in [0, 1]
        Weight of the model's own extrapolation beyond the demonstrated box (0: hold the
        nearest demonstrated task; ``'auto'``: chosen per DOF by leave-one-demo-out).
    reproduction_tol : float
        Fraction of a DOF's range: ``fit`` warns (:class:`tpdmp.ReproductionWarning`) when a
        demo is missed by more at its own task parameters.
    gmm_tol, gmm_max_iter : float, int
        Stopping rule of the per-demo and input-data GMM fits.
    alpha_s, k, d : float
        DMP constants (default ``ln 100``, 1000, critical damping ``2 sqrt(k)``).
    gating : bool
        Gradual activation ``(1 - s**10)`` of the forcing term.
    smoothing : {'auto', 'always', None}
        Smoothing of noisy demonstrations before the forcing targets.
    terminal_correction : bool
        End every motion at its goal at rest at ``t = tau`` (demos that end at rest only).
    random_state : int
        Seed of the k-means initialization.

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

    has_forcing_variance = True  # GMR (tpdmp.uncertainty)

    def __init__(
        self,
        n_components: int | str = "auto",
        n_input_components: int | str = "auto",
        betas: Any = None,
        eps: float = 1e-6,
        eps_task: float | None = None,
        incomplete_data: bool = True,
        idgmm_weight: float = 1.0,
        tol: float = TOL,
        min_iter: int = 5,
        max_iter: int = 200,
        iters_per_beta: int | None = 20,
        init: str = "time",
        projection: bool = False,
        task_gating: float = 1.0,
        goal_in_idgmm: bool = False,
        prior: str = "linear",
        demo_correction: bool = True,
        standardize: bool = True,
        extrapolation: float | str = "auto",
        reproduction_tol: float = 0.005,
        gmm_tol: float = 1e-6,
        gmm_max_iter: int = 500,
        alpha_s: float = ALPHA_S,
        k: float = K_SPRING,
        d: float | None = None,
        gating: bool = False,
        smoothing: str | None = "auto",
        terminal_correction: bool = True,
        random_state: int = 0,
    ) -> None:
        super().__init__(alpha_s=alpha_s, k=k, d=d, gating=gating, smoothing=smoothing)
        self.terminal_correction = terminal_correction
        self.n_components = n_components
        self.n_input_components = n_input_components
        self.betas = betas
        self.eps = eps
        self.eps_task = eps_task
        self.incomplete_data = incomplete_data
        self.idgmm_weight = idgmm_weight
        self.tol = tol
        self.min_iter = min_iter
        self.max_iter = max_iter
        self.iters_per_beta = iters_per_beta
        self.init = init
        self.projection = projection
        self.task_gating = task_gating
        self.goal_in_idgmm = goal_in_idgmm
        self.prior = prior
        self.demo_correction = demo_correction
        self.standardize = standardize
        self.extrapolation = extrapolation
        self.reproduction_tol = reproduction_tol
        self.gmm_tol = gmm_tol
        self.gmm_max_iter = gmm_max_iter
        self.random_state = random_state

    # ------------------------------------------------------------------------------------------
    def _betas(self) -> FloatArray:
        b = np.array(PAPER_BETAS if self.betas is None else self.betas, dtype=float).ravel()
        if b.size == 0 or np.any(~np.isfinite(b)) or np.any(b <= 0) or np.any(b > 1):
            raise ValueError(f"betas must be temperatures in (0, 1], got {self.betas!r}")
        if np.any(np.diff(b) < 0):
            raise ValueError("betas must be non-decreasing")
        return b

    def _validate_params(self) -> None:
        for name in ("n_components", "n_input_components"):
            value = getattr(self, name)
            if isinstance(value, str):
                if value != "auto":
                    raise ValueError(f"{name} must be a positive int or 'auto', got {value!r}")
                continue
            check_int(value, name)
            if value > self.n_steps_:
                raise ValueError(f"{name} ({value}) exceeds the samples per demo ({self.n_steps_}); "
                                 f"give longer demonstrations or a smaller {name}")
        if check_positive(self.eps, "eps", strict=False) >= 1.0:
            raise ValueError(f"eps must be < 1 (a variance floor >= 1 on the phase s in (0, 1] "
                             f"erases the time structure), got {self.eps!r}")
        check_positive(self.gmm_tol, "gmm_tol", strict=False)
        check_int(self.gmm_max_iter, "gmm_max_iter")
        check_int(self.random_state, "random_state", minimum=0)
        if self.eps_task is not None:
            check_positive(self.eps_task, "eps_task")
        check_positive(self.idgmm_weight, "idgmm_weight")
        check_positive(self.tol, "tol")
        check_positive(self.reproduction_tol, "reproduction_tol")
        check_int(self.min_iter, "min_iter")
        check_int(self.max_iter, "max_iter")
        if self.iters_per_beta is not None:
            check_int(self.iters_per_beta, "iters_per_beta")
        g = check_positive(self.task_gating, "task_gating")
        if g > 1.0:
            raise ValueError(f"task_gating must be in (0, 1], got {self.task_gating!r}")
        if self.init not in ("time", "kmeans"):
            raise ValueError(f"init must be 'time' or 'kmeans', got {self.init!r}")
        if self.prior not in ("linear", "none"):
            raise ValueError(f"prior must be 'linear' or 'none', got {self.prior!r}")
        if self.extrapolation != "auto":
            lam = check_positive(self.extrapolation, "extrapolation", strict=False)
            if lam > 1.0:
                raise ValueError(f"extrapolation must be 'auto' or a number in [0, 1], got "
                                 f"{self.extrapolation!r}")

    def fit(
        self, demos: Any, task_params: Any, times: Any = None,
        goal_as_task_param: bool | str = "auto",
        callback: Callable[[dict[str, Any]], None] | None = None, goals: Any = None,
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
            DAEM temperature (``{'stage': 'daem', 'beta', 'n_iter', 'log_likelihood',
            'change'}``).
        goals : array_like, shape (n_demos, n_dofs), optional
            Goal of each demonstration; default its last sample.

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
        self._preprocess(demos, task_params, times, goals)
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
        self._validate_params()
        betas = self._betas()
        eps = float(self.eps)
        eps_task = float(self.eps if self.eps_task is None else self.eps_task)
        B, M, n = self.n_dofs_, self.n_demos_, self.n_steps_
        s = self.s_
        # standardized task parameters, linear prior at matched phase, scaled residual
        prior = _prior.fit_prior(self.task_params_, self.forcing_targets_,
                                 self.goals_ if self.goal_as_task_param_ else None,
                                 self.prior == "linear", self.standardize)
        self.task_center_, self.task_scale_ = prior.center, prior.scale
        self.forcing_scale_, self.goal_scale_ = prior.forcing_scale, prior.goal_scale
        Z, coef, Rz, gcoef, goals = (prior.Z, prior.coef, prior.residual, prior.goal_coef,
                                     prior.goal_residual)
        # 2. per-demo GMMs over (s, F), all demos and DOFs in one batched EM
        demo = self._per_demo_gmms(s, Rz, eps)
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
        if self.incomplete_data:
            sg = fit_em(s[:, None], W, eps, **self._em_options())
            idg = build_idgmm(sg.weights, sg.means[:, 0], sg.covariances[:, 0, 0],
                              Z, B, goals if self.goal_in_idgmm else None)
        mix, trace = fit_daem(init, X, idg, betas, eps, self.tol, self.min_iter, self.max_iter,
                              self.iters_per_beta, float(self.idgmm_weight), callback)
        if self.projection:
            mix = project_to_demos(mix, init)
        mix = sharpen_task(mix, float(self.task_gating))
        self.initial_mixture_: Mixture = init
        self.idgmm_: IDGMM | None = idg
        self.trace_: DAEMTrace = trace
        # the prior (and, below, the correction) in one table over the phase grid
        self.forcing_table_ = np.concatenate([np.moveaxis(coef, 0, 1), np.zeros((n, M, B))], 1)
        self.goal_table_ = np.concatenate([gcoef, np.zeros((M, B))], 0)
        self.extrapolation_weight_ = np.ones(B)
        self._set_mixture(mix)
        if self.demo_correction:
            self._fit_correction(Z)
        self._fit_extrapolation(Z)
        if (self.iters_per_beta is None and trace.n_iter and trace.betas[-1] == 1.0
                and trace.n_iter[-1] >= self.max_iter):
            warnings.warn(
                f"DAEM at beta = 1 stopped at max_iter = {self.max_iter} with change "
                f"{trace.final_change[-1]:.3g} > tol = {self.tol:g}; the fit depends on where EM "
                "was stopped (docs/sensitivity.md §3): raise max_iter or set iters_per_beta",
                ConvergenceWarning, stacklevel=3)

    def _em_options(self) -> dict[str, Any]:
        """Keyword arguments of :func:`tpdmp.gmm.fit_em` for the per-demo GMMs and the IDGMM."""
        return {"init": self.init, "tol": self.gmm_tol, "max_iter": self.gmm_max_iter,
                "random_state": self.random_state}

    def _per_demo_gmms(self, s: FloatArray, Rz: FloatArray, eps: float) -> Any:
        """Per-demo GMMs over (s, residual); with ``'auto'`` the smallest K of the ladder whose
        GMMs, rolled out alone, reproduce every demo's residual within ``reproduction_tol``
        (:mod:`tpdmp._components`)."""
        X = _components.demo_samples(s, Rz)
        em = self._em_options()
        if self.n_components != "auto":
            return fit_em(X, int(self.n_components), eps, **em)
        return _components.smallest_sufficient_gmms(
            s, X, eps, em, self.forcing_scale_, self.reproduction_tol * self._dof_ranges(),
            self._deviation)

    def _fit_correction(self, Z: FloatArray) -> None:
        """``C_o = F_o - [P + sigma_F GMR_r](s_t, T_o)`` (and the goal's) into the tables."""
        M = self.n_demos_
        D_T = self.n_task_dims_
        s = self.s_
        for o in range(M):
            mean, _ = self._forcing_fixed(s, Z[o], return_cov=False)
            coef = self.forcing_table_[:, : 1 + D_T]
            own = (np.einsum("p,npb->nb", _prior.design(Z[o : o + 1])[0], coef)
                   + mean * self.forcing_scale_)
            self.forcing_table_[:, 1 + D_T + o] = self.forcing_targets_[o] - own
        if self.learns_goal_:  # the goal without the correction (its table rows are still 0)
            zero = [0.0] * M
            g = [self._goal_point(z, np.array([1.0, *z, *zero])) for z in Z.tolist()]
            self.goal_table_[1 + D_T :] = self.goals_ - np.array(g)
        self._step_cache: tuple[Any, Any] = (None, None)

    def _deviation(self, dF: FloatArray, dg: FloatArray | None = None) -> FloatArray:
        """Deviation of the rollout (n, C) caused by a forcing-term deviation ``dF`` (n, C) on the
        sample grid and a goal deviation ``dg`` (C,) (the DMP is linear: zero start)."""
        zero = np.zeros(dF.shape[1])
        dt = float(self.times_[1] - self.times_[0])
        x, _ = dmp.rollout(dF[:-1], dF[1:], zero, zero if dg is None else dg, self.duration_, dt,
                           self.k, self.d_, self.alpha_s, gating=self.gating)
        return x

    def _fit_extrapolation(self, Z: FloatArray) -> None:
        """``extrapolation_weight_``: the parameter, or with ``'auto'`` the leave-one-demo-out
        blend of :func:`tpdmp._prior.extrapolation_weights` (1 where there is no evidence)."""
        if self.extrapolation != "auto":
            lam = np.full(self.n_dofs_, float(self.extrapolation))
        else:
            lam = _prior.extrapolation_weights(
                Z, self.forcing_targets_, self.goals_ if self.learns_goal_ else None,
                self._deviation, 1e-9 * self._dof_ranges())
        self.extrapolation_weight_ = lam
        self._set_extrapolation()

    def _set_extrapolation(self) -> None:
        """Derived state of the blend beyond the demonstrated box (from ``extrapolation_weight_``)."""
        lam = np.asarray(self.extrapolation_weight_, dtype=float)
        self._lam_one = lam == 1.0
        self._extrap_identity = bool(np.all(self._lam_one))
        self._step_blend = (lam.tolist(), self._lam_one.tolist())
        self._step_cache = (None, None)

    def _extrapolated(self, at: Callable[[Any, FloatArray], tuple[FloatArray, ...]],
                      T: FloatArray) -> tuple[FloatArray, ...]:
        """``at(rows, Z)`` at the standardized rows of ``T`` (n, D_T), blended beyond the
        demonstrated box (:func:`tpdmp._prior.extrapolated`)."""
        return _prior.extrapolated(at, self._standardized(T), self._box_z,
                                   self.extrapolation_weight_, self._lam_one)

    def _blend(self, V: FloatArray, Vc: FloatArray) -> FloatArray:
        """:func:`tpdmp._prior.blend` with this model's weights (values (..., n_dofs))."""
        return _prior.blend(V, Vc, self.extrapolation_weight_, self._lam_one)

    def _reproduction_hint(self, err: float, o: int, b: int) -> str:
        """What to try, for the options that are not already set (measured for the terminal
        correction: the same reproduction without it)."""
        tries = [opt for opt, on in (("demo_correction=True", self.demo_correction),
                                     ("prior='linear'", self.prior == "linear")) if not on]
        tries.append("more components (n_components='auto' or larger)")
        hint = ""
        miss = abs(float(self.positions_[o, -1, b] - self.goals_[o, b]))
        if self._terminal_active() and miss > 0.5 * err:
            hint = (f"Demo {o} ends {miss:.3g} from its goal in DOF {b}, and with the terminal "
                    "correction every motion ends at its goal at t = tau: check the goals "
                    "given to fit, or use terminal_correction=False to follow the demo's end. ")
        elif self._terminal_active():
            self.terminal_correction = False
            try:
                without = float(self.reproduction_errors()[o, b])
            finally:
                self.terminal_correction = True
            if without < 0.5 * err:
                hint = (f"Without the terminal correction (which brings every motion to rest at "
                        f"its goal at t = tau) the error is {without:.3g}: the demos are sampled "
                        f"coarsely ({self.n_steps_} samples) or end slowly moving; try "
                        "terminal_correction=False or finer or at-rest demonstrations. ")
        return (hint + f"Try {', '.join(tries)}, or check the demos and task parameters for "
                "inconsistencies")

    # ------------------------------------------------------------------------------------------
    def _set_mixture(self, mix: Mixture) -> None:
        """Store the mixture and precompute everything prediction needs.

        The factors are computed here once, by Cholesky factorizations and triangular solves (no
        covariance is inverted); the prediction hot paths only broadcast and reduce over them.
        """
        self.mixture_ = mix
        self.learns_goal_ = bool(getattr(self, "goal_as_task_param_", False))
        self._demo_z = self._standardized(self.task_params_)
        self._demo_nodes = _prior.partition_nodes(self._demo_z)
        self._box_z = (self._demo_z.min(axis=0), self._demo_z.max(axis=0))
        uniq, group, count = self._demo_nodes
        self._step_consts = (self.task_center_.tolist(), self.task_scale_.tolist(),
                             self._box_z[0].tolist(), self._box_z[1].tolist(),
                             (uniq.tolist(), group.tolist(), count.tolist()))
        self._set_extrapolation()
        self._forcing_scale_list = np.asarray(self.forcing_scale_, dtype=float).tolist()
        self._goal_scale_list = np.asarray(self.goal_scale_, dtype=float).tolist()
        D_T = self.n_task_dims_
        self._f_idx = mix.shape[-1] - 1
        self._t_idx = list(range(1, 1 + D_T))
        self._g_idx = [1 + D_T] if self.learns_goal_ else []
        w, mu, S = mix.flat()
        # direct GMR (s, T) -> F, goal marginalized (Sect. 3.1, docs/method.rst §5.1)
        self._direct = conditional_terms(w, mu, S, [0] + self._t_idx, [self._f_idx])
        self._direct_f = _predict.direct_factors(self._direct)
        # goal GMR g | T (Sect. 6.2.2): s and F marginalized
        self._goal_terms = (conditional_terms(w, mu, S, self._t_idx, self._g_idx)
                            if self.learns_goal_ else None)
        self._goal_f = (_predict.direct_factors(self._goal_terms) if self._goal_terms is not None
                        else None)
        # conditional GMM p(s, [g], F | T) (Sect. 4.3): the parts that do not depend on T
        self._fixed_f = _predict.fixed_task_factors(
            conditional_terms(w, mu, S, self._t_idx, [0] + self._g_idx + [self._f_idx]))

    def _conditional_log(self, T: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Log-weights (B, MK) and means (B, MK, D - D_T) of ``p(s, [g], F | T)``, T (D_T,)."""
        return _predict.conditional_log(self._fixed_f, T)

    def _conditional(self, T: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Conditional GMM ``p(s, [g], F | T)`` per DOF (Sect. 4.3). T shape (D_T,).

        Equals :func:`tpdmp.gmm.condition` on the joint mixture (to rounding), with the
        T-independent factors precomputed in :meth:`_set_mixture`.
        """
        log_w, mu = self._conditional_log(T)
        return np.exp(log_w), mu, self._fixed_f.cond.cond_cov

    def _mixture_forcing(self, s: FloatArray, Z: FloatArray) -> FloatArray:
        """GMR of the mixture at ``s`` (n,) and standardized task parameters ``Z`` (n, D_T)."""
        if Z.shape[0] > 2 and np.all(Z == Z[:1]):
            mean, _ = self._forcing_fixed(s, Z[0], return_cov=False)
            return mean
        return self._forcing_direct(s, Z)

    def _standardized(self, T: FloatArray) -> FloatArray:
        return (T - self.task_center_) / self.task_scale_

    def _outer_coeffs(self, Z: FloatArray) -> FloatArray:
        """Coefficients ``(1, z, w(z))`` (n, 1 + D_T + M) of the rows of the forcing/goal tables."""
        w = (_prior.partition_of_unity(self._demo_z, Z, self._demo_nodes) if self.demo_correction
             else np.zeros((Z.shape[0], self.n_demos_)))
        return np.hstack([_prior.design(Z), w])

    def _outer_forcing(self, s: FloatArray, Z: FloatArray) -> FloatArray:
        """Prior plus demo correction ``P(s, T) + sum_o w_o(T) C_o(s)``, shape (n, n_dofs)."""
        i0, frac = _prior.phase_index(s, self.alpha_s, self.n_steps_)
        tab = self.forcing_table_
        if np.all(Z == Z[:1]):
            c = self._outer_coeffs(Z[:1])[0]
            return _prior.lerp_rows(np.einsum("p,npb->nb", c, tab), i0, frac)
        c = self._outer_coeffs(Z)
        return np.einsum("qp,qpb->qb", c, _prior.lerp_rows(tab, i0, frac))

    def _forcing_at(self, s: FloatArray, Z: FloatArray) -> FloatArray:
        """The three-part forcing term ``F^`` at ``s`` (n,) and standardized ``Z`` (n, D_T)."""
        return self._mixture_forcing(s, Z) * self.forcing_scale_ + self._outer_forcing(s, Z)

    def _predict_forcing(self, s: FloatArray, T: FloatArray) -> FloatArray:
        return self._extrapolated(lambda rows, Z: (self._forcing_at(s[rows], Z),), T)[0]

    def _forcing_fixed(
        self, s: FloatArray, T: FloatArray, return_cov: bool
    ) -> tuple[FloatArray, FloatArray | None]:
        """GMR through the conditional GMM for fixed ``T`` (Sect. 4.3): one 1-D GMR per DOF
        (:func:`tpdmp._predict.gmr_fixed`)."""
        return _predict.gmr_fixed(self._fixed_f, s, T, return_cov)

    def _forcing_direct(self, s: FloatArray, T: FloatArray) -> FloatArray:
        """Direct GMR (s, T) -> F for per-sample task parameters
        (:func:`tpdmp._predict.gmr_linear`)."""
        return _predict.gmr_linear(self._direct_f, s, T)

    def _step_forcing(self, s0: float, s1: float, T: FloatArray) -> FloatArray:
        """Forcing term (2, n_dofs) of one control period (the ``step`` hot path): the numbers of
        :meth:`_predict_forcing` to rounding, in Python floats (:mod:`tpdmp._step`; the points
        and coefficients cached per task value), blended beyond the demonstrated box."""
        rows, fracs = _prior.phase_rows((s0, s1), self.alpha_s, self.n_steps_)
        F = [_step.forcing_at(self._direct_f, self.forcing_table_, self._forcing_scale_list,
                              (s0, s1), z, coef, rows, fracs) for z, coef in self._step_points(T)]
        return np.array(F[0] if len(F) == 1 else _prior.blend(F[0], F[1], *self._step_blend))

    def _step_goal(self, T: FloatArray) -> FloatArray:
        """Goal (n_dofs,) at task parameters T (D_T,), blended beyond the demonstrated box: the
        model's one goal computation (``step``, and row by row :meth:`_predict_goal`, hence
        ``generate`` and :meth:`predict_goal`)."""
        if self._goal_f is None:  # callers check learns_goal_ first
            raise ValueError("goals were not learned as task variables")
        g = [self._goal_point(z, coef) for z, coef in self._step_points(T)]
        return np.array(g[0] if len(g) == 1 else _prior.blend(g[0], g[1], *self._step_blend))

    def _goal_point(self, z: list[float], coef: FloatArray | None) -> list[float]:
        """Goal ``coef . table + sigma_g E[g | z]`` (B floats) at one standardized task value
        (:func:`tpdmp._step.goal_at`; ``coef`` None: the tables are zero)."""
        assert self._goal_f is not None
        return _step.goal_at(self._goal_f, self.goal_table_, self._goal_scale_list, z, coef)

    def _step_points(self, T: FloatArray) -> _step.Points:
        """:func:`tpdmp._step.points` of ``T`` (D_T,), cached for the last task value."""
        key = T.tolist()
        cache = self._step_cache  # read once: another thread may replace it
        if cache[0] != key:
            cache = self._step_cache = (key, _step.points(
                key, self._step_consts, not self._extrap_identity,
                self.prior == "linear" or self.demo_correction, self.demo_correction,
                self.n_demos_))
        return cache[1]

    def _terminal_coeffs(
        self, T: FloatArray, x0: FloatArray, goal: FloatArray, tau: float, n: int,
    ) -> FloatArray:
        """Terminal-correction weights (2, n_dofs) of the motion with ``T`` (D_T,) held fixed
        (:meth:`BaseTaskDMP._terminal_coeffs`) without the forcing term on the grid.

        ``a = -R^-1 e`` is linear in the end state ``e`` (:func:`tpdmp.dmp.end_response`),
        which is linear in the start, the goal, the table coefficients of the prior and demo
        correction, and the grid sum of the mixture's GMR; ``-R^-1`` times each gain is cached
        per grid (:meth:`_terminal_maps`), so per task value only the weighted sum of the
        mixture's GMR over the grid is computed (:func:`tpdmp._predict.gmr_quadratic_sum`),
        blended beyond the demonstrated box as :meth:`_predict_forcing`. Where that sum
        declines (far from every component), the array path.
        """
        maps = self._terminal_maps(tau, n)
        if maps is None:  # the grid cannot resolve the shapes: no correction
            return np.zeros((2, self.n_dofs_))
        parts = []
        for z, coef in self._step_points(T):
            mix = _predict.gmr_quadratic_sum(self._direct_f, maps[1], z)
            if mix is None or not math.isfinite(float(mix.sum())):  # far from every component
                return super()._terminal_coeffs(T, x0, goal, tau, n)  # (exact per-query shift)
            a = mix.T * self.forcing_scale_
            parts.append(a if coef is None else a + (coef @ maps[2]).reshape(a.shape))
        a = parts[0] if len(parts) == 1 else self._blend(parts[0], parts[1])
        return a + maps[3][:, :1] * x0 + maps[3][:, 1:] * goal

    def _terminal_maps(self, tau: float, n: int) -> tuple[Any, ...] | None:
        """``(grid key, phase grid, table map (P, 2 n_dofs), affine map (2, 2))`` of the
        terminal weights on one grid: ``-R^-1`` times the end-state gains of
        the forcing samples (:class:`tpdmp._predict.PhaseGrid`), of the lerped table columns,
        and of (start, goal) (with the ``-g`` of ``e = (x(tau) - g, xdot(tau))``); None where
        ``R`` is singular. Cached for the last grid and fit."""
        key = (tau, n, self.k, self.d, self.alpha_s, self.gating)
        cache = getattr(self, "_terminal_maps_cache", None)
        tab = self.forcing_table_
        if cache is None or cache[0] != key or cache[4] is not tab or cache[5] is not (
                self._direct_f):
            resp = dmp.end_response(n, tau, self.k, self.d_, self.alpha_s, self.gating)
            cache = self._terminal_maps_cache = (key, *self._terminal_maps_of(resp, tau, n),
                                                 tab, self._direct_f)
        return None if cache[1] is None else cache[:4]

    def _terminal_maps_of(self, resp: dmp.EndResponse, tau: float, n: int) -> tuple[Any, ...]:
        def neg_solve(b: FloatArray) -> FloatArray | None:  # -R^-1 b, b (2, m)
            a = dmp.terminal_solve(b[0], b[1], n, tau, self.k, self.d_, self.alpha_s,
                                   self.gating)
            return None if a is None else -a

        gain = neg_solve(resp.forcing_gain.T)
        if gain is None:
            return None, None, None
        _, t = dmp.check_times_grid(tau, n)
        s = dmp.phase(t, tau, self.alpha_s)
        i0, frac = _prior.phase_index(s, self.alpha_s, self.n_steps_)
        tab = self.forcing_table_
        table = np.stack([gain @ _prior.lerp_rows(tab[:, p], i0, frac)
                          for p in range(tab.shape[1])])
        affine = neg_solve(np.stack([resp.start_gain, resp.goal_gain - [1.0, 0.0]], axis=1))
        return (_predict.phase_grid(self._direct_f, s, gain.T), table.reshape(tab.shape[1], -1),
                affine)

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
        # the variance is blended like the mean
        mean, var = self._extrapolated(lambda rows, Z: self._forcing_and_variance(sv[rows], Z), T)
        return check_finite_result(mean, what), check_finite_result(var, what)

    def _forcing_and_variance(self, s: FloatArray, Z: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``F^`` and the mixture's GMR variance (n, n_dofs) at ``s`` (n,), ``Z`` (n, D_T)."""
        if np.all(Z == Z[:1]):
            mean, var = self._forcing_fixed(s, Z[0], return_cov=True)
            assert var is not None
        else:
            mean, var = _predict.gmr_linear_var(self._direct_f, s, Z)
        scale = self.forcing_scale_
        return mean * scale + self._outer_forcing(s, Z), var * scale**2

    def _predict_goal(self, T: FloatArray) -> FloatArray:
        """Predicted goal per DOF for every row of T (n, D_T) (Sect. 6.2.2, with the additions):
        :meth:`_step_goal` of each distinct row, so ``step`` and ``generate`` aim at the same
        goal bit for bit."""
        if T.shape[0] == 1:
            return self._step_goal(T[0])[None]
        uniq, inv = np.unique(T, axis=0, return_inverse=True)
        return np.array([self._step_goal(t) for t in uniq])[np.asarray(inv).reshape(-1)]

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
        list of GMM, one per DOF, over (s, F) (goal marginalized). With ``prior='linear'`` or
        ``demo_correction`` this is the mixture part only (``F`` is then the residual
        ``sigma_F GMR_r``, in the forcing term's units); the forcing term adds ``P`` and ``C``
        (and, beyond the demonstrated box, blends with the box's nearest point: ``extrapolation``).
        """
        self._check_fitted()
        T = self._check_task_range(check_query_task(task_params, self.n_task_dims_))
        cw, cmu, cS = self._conditional(self._standardized(T))
        keep = np.array([0, cmu.shape[-1] - 1])
        out = []
        for b in range(self.n_dofs_):
            unit = np.array([1.0, self.forcing_scale_[b]])
            out.append(GMM(cw[b] / cw[b].sum(), cmu[b][:, keep] * unit,
                           cS[b][:, keep[:, None], keep] * np.outer(unit, unit)))
        return out

    # -- model files (tpdmp.io frames them) ---------------------------------------------------
    def _get_state(self) -> tuple[dict[str, Any], dict[str, np.ndarray], dict[str, Any]]:
        """Parameters, fitted arrays and metadata of a model file (:mod:`tpdmp._tpdmp_state`)."""
        return _tpdmp_state.get_state(self)

    @classmethod
    @state_hook
    def _from_state(cls, params: Any, arrays: Any, meta: dict[str, Any]) -> TPDMP:
        """A new, validated model from :meth:`_get_state`'s output (tpdmp._tpdmp_state)."""
        return _tpdmp_state.from_state(cls, params, arrays, meta)
