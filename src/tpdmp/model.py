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

from . import _prior, dmp, gmm
from ._numerics import chol_logdet, logsumexp
from ._warnings import ConvergenceWarning, ReproductionWarning
from .base import BaseTaskDMP
from .gmm import (
    GMM,
    LOG_2PI,
    conditional_terms,
    fit_em,
    gmr,
    inverse_lower,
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

#: DMP constants of the library default. alpha_s = ln 100 is the baselines' (s(tau) = 0.01); the
#: stiff spring k = 1000 (d = 2 sqrt(k), critical) follows a task parameter changed during the
#: motion within 1 mm on the obstacle task (Table 3) and costs nothing in fixed-T accuracy on the
#: tuning families with the linear prior and the demo correction (docs/sensitivity.md §5).
ALPHA_S = dmp.ALPHA_S_DEFAULT
K_SPRING = 1000.0
#: Per-temperature tolerance of the EM stopping rule (when ``iters_per_beta=None``).
TOL = 1e-3

#: Candidate numbers of components per demonstration for ``n_components='auto'``.
K_LADDER = (2, 3, 4, 6, 8, 12, 16, 24, 32)
#: ``'auto'`` tries at most this many components over all demos (``K <= budget / n_demos``):
#: the DAEM cost grows with ``M K``.
K_BUDGET = 48

#: Keyword arguments of :class:`TPDMP` for the paper's model (Sect. 3-4: the mixture of GMMs alone,
#: fitted in the demonstrations' units with the absolute eigenvalue floor ``eps``) with the paper's
#: K = 6, W = 15 for the obstacle task, EM to its stopping rule (tol 1e-3) and the DMP constants
#: alpha_s = 3, k = 100 of the sensitivity sweep (docs/sensitivity.md §1-2). This was the library's
#: default before the prior, the standardization and the demo correction were added.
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

    The paper's model (Sect. 3.1): the forcing term of each DOF is the GMR of a mixture of
    per-demonstration GMMs over ``(s, T, F)``::

        p(s, T, F) = sum_o phi_o sum_m pi_{o,m} N((s, T, F); mu_{o,m}, Sigma_{o,m})
        F(s, T)    = sum_{o,m} v_{o,m}(s, T) [mu^F + Sigma^{F,I} (Sigma^{I,I})^-1 ((s, T) - mu^I)]

    with ``mu, pi`` from the per-demo GMMs and ``phi, Sigma`` from deterministic-annealing EM over
    ``betas`` with the incomplete-data GMM (Sect. 4, Appendix; equations in :mod:`tpdmp.mixture`).
    :data:`PAPER_MODEL` / :data:`PAPER_PROCEDURE` give exactly this model.

    **Library defaults (not in the paper).** By default the mixture models only what a linear
    function of the task parameters does not, and the demos are given back exactly
    (:mod:`tpdmp._prior`)::

        F(s, T) = P(s, T) + sigma_F GMR_r(s, z(T)) + sum_o w_o(T) C_o(s)

    * ``standardize``: the mixture sees ``z = (T - mean) / std`` over the demos and the forcing
      term divided by its spread ``sigma_F`` per DOF (goals likewise), so ``eps`` is relative and
      the model does not depend on units;
    * ``prior='linear'``: ``P(s, T) = a(s) + B(s) z(T)``, least squares over the demos at each
      sample of the common phase grid (matched phase); the mixture ``GMR_r`` is fitted to the
      residual ``F_o - P(., T_o)``. Goals learned as task variables get the same linear prior;
    * ``demo_correction``: ``C_o = F_o - [P + sigma_F GMR_r](., T_o)`` on the sample grid, weighted
      by a partition of unity exact at the demos (:func:`tpdmp._prior.partition_of_unity`: hat
      functions clamped at the ends for one task dim, inverse squared distances otherwise), so
      :meth:`reproduction_errors` is at the integration error;
    * ``n_components='auto'``: the smallest ``K`` of :data:`K_LADDER` (at most
      ``K_BUDGET / n_demos``) whose per-demo GMMs, rolled out alone, reproduce every demo's
      residual within ``reproduction_tol`` of the DOF's range, else the one that comes closest
      (noisy demos); the chosen ``K`` is in ``n_components_``; ``n_input_components='auto'`` is
      ``clip(ceil(2.5 K), 10, n_steps)`` (the paper's obstacle ratio 15 / 6).

    Parameters
    ----------
    n_components : int or 'auto'
        ``K``, components per demonstration GMM (paper: 6 for the obstacle task).
    n_input_components : int or 'auto'
        ``W``, components of the IDGMM over ``s`` (paper: 15 for the obstacle task).
    betas : sequence of float, optional
        DAEM temperatures; default the paper's ``0.1, 0.2, ..., 1.0``. ``[1.0]`` is the
        "no DAEM" ablation (Fig. 7a).
    eps : float
        Eigenvalue floor after every M-step (paper: 1e-6; 1e-4 in the striking task); in the
        standardized coordinates when ``standardize`` (then relative to the data's spread).
    eps_task : float, optional
        Initial variance of the task dims in the embedded covariances (paper: equal to ``eps``,
        docs/method.rst §8, the two roles of eps).
    incomplete_data : bool
        Use the IDGMM (Sect. 4). ``False`` is the "no incomplete data" ablation (Sect. 3.1).
    idgmm_weight : float
        The IDGMM stands for ``idgmm_weight * N`` virtual points (paper: 1).
    tol, min_iter, max_iter : float, int, int
        EM at each temperature stops when the change in ``phi`` and relative change in ``Sigma``
        is below ``tol`` (docs/method.rst §3.3; default 1e-3; 1e-4 in
        :data:`PAPER_PROCEDURE`). At mid temperatures the cap ``max_iter`` is usually reached.
    iters_per_beta : int or None
        Run exactly this many EM iterations per temperature (docs/method.rst §11, not in the
        paper; default 20: on the tuning families as accurate as the stopping rule and 3x
        faster, docs/sensitivity.md §5); ``None`` uses the stopping rule (the paper).
    init : {'time', 'kmeans'}
        Initialization of the per-demo GMMs and the IDGMM's ``s``-GMM: equal time segments
        (paper Sect. 6) or k-means (docs/method.rst §11, not in the paper).
    projection : bool
        After DAEM, reset each component's ``(s, F) | T`` covariance to the per-demo one while
        keeping its task slope (docs/method.rst §11, not in the paper).
    task_gating : float
        After DAEM (and the projection), scale every component's task covariance by this factor
        while keeping its conditional ``p(s, [g], F | T)`` (:func:`tpdmp.mixture.sharpen_task`;
        *not in the paper*, default 1 = off; docs/sensitivity.md §3b).
    goal_in_idgmm : bool
        With goals as task variables: treat the goal as an observed IDGMM dim (variant B of
        docs/method.rst §4.5) instead of a missing one (variant A, the literal reading).
    prior : {'linear', 'none'}
        Linear-in-T prior at matched phase with the mixture on the residual (default, not in the
        paper) or the mixture alone (the paper).
    demo_correction : bool
        Add each demo's remaining residual, weighted by a partition of unity in T that is exact
        at the demos (default, not in the paper).
    standardize : bool
        Fit the mixture in standardized coordinates (default, not in the paper).
    reproduction_tol : float
        ``fit`` emits :class:`tpdmp.ReproductionWarning` when a demo is missed at its own task
        parameters by more than this fraction of the DOF's range (default 0.5 %); also the
        target of ``n_components='auto'``.
    gmm_tol, gmm_max_iter : float, int
        Stopping rule of the per-demo and IDGMM EM (mean log-likelihood gain).
    alpha_s, k, d : float
        DMP constants. The paper does not state them; the defaults ``alpha_s = ln 100`` and
        ``k = 1000`` (``d = 2 sqrt(k)``) were chosen on the tuning families and the obstacle
        task (docs/sensitivity.md §5); :data:`PAPER_MODEL` keeps the sweep's ``3`` and ``100``,
        :data:`PAPER_PROCEDURE` docs/method.rst's ``ln 100`` and ``156.25``.
    gating : bool
        Gradual activation ``(1 - s**10)`` of the forcing term (paper Sect. 6.2.2).
    random_state : int
        Seed (k-means only; everything else is deterministic).

    Attributes
    ----------
    n_components_, n_input_components_ : int
        The ``K`` and ``W`` used (chosen from the data when ``'auto'``).
    mixture_ : Mixture
        Fitted mixture (standardized coordinates when ``standardize``), leading axis ``n_dofs``.
    initial_mixture_ : Mixture
        The embedded per-demo GMMs before DAEM.
    idgmm_ : IDGMM or None
    trace_ : DAEMTrace
        Iterations per temperature and the log-likelihood trace.
    reproduction_errors_ : ndarray, shape (n_demos, n_dofs)
        :meth:`reproduction_errors` at the end of ``fit``.
    """

    #: fitted arrays besides the mixture that prediction needs (saved by :mod:`tpdmp.io`)
    FITTED_ARRAYS = ("task_center_", "task_scale_", "forcing_scale_", "goal_scale_",
                     "forcing_table_", "goal_table_", "n_components_", "n_input_components_")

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
        reproduction_tol: float = 0.005,
        gmm_tol: float = 1e-6,
        gmm_max_iter: int = 500,
        alpha_s: float = ALPHA_S,
        k: float = K_SPRING,
        d: float | None = None,
        gating: bool = False,
        random_state: int = 0,
    ) -> None:
        super().__init__(alpha_s=alpha_s, k=k, d=d, gating=gating)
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

    def fit(
        self, demos: Any, task_params: Any, times: Any = None, goal_as_task_param: bool = False,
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
        goal_as_task_param : bool
            Learn each DOF's goal as an extra task variable and predict it from the task
            parameters (paper Sect. 6.2.2).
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
        self._preprocess(demos, task_params, times, goals)
        self.goal_as_task_param_ = bool(goal_as_task_param)
        self._validate_params()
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
        s, F, T = self.s_, self.forcing_targets_, self.task_params_
        learn_goal = self.goal_as_task_param_
        # standardized task parameters, linear prior at matched phase, scaled residual
        self.task_center_, self.task_scale_ = (
            _prior.standardizer(T) if self.standardize else (np.zeros(T.shape[1]),
                                                             np.ones(T.shape[1])))
        Z = (T - self.task_center_) / self.task_scale_
        linear = self.prior == "linear"
        coef = _prior.fit_linear(Z, F) if linear else np.zeros((1 + Z.shape[1], n, B))
        R = F - np.einsum("mp,pnb->mnb", _prior.design(Z), coef)
        self.forcing_scale_ = _prior.spread(F.reshape(M * n, B)) if self.standardize else np.ones(B)
        Rz = R / self.forcing_scale_
        goals = None
        gcoef = np.zeros((1 + Z.shape[1], B))
        self.goal_scale_ = np.ones(B)
        if learn_goal:
            gcoef = _prior.fit_linear(Z, self.goals_) if linear else gcoef
            if self.standardize:
                self.goal_scale_ = _prior.spread(self.goals_, fallback=self.forcing_scale_)
            goals = (self.goals_ - _prior.design(Z) @ gcoef) / self.goal_scale_
        # 2. per-demo GMMs over (s, F), all demos and DOFs in one batched EM
        demo = self._per_demo_gmms(s, Rz, eps)
        K = demo.means.shape[-2]
        W = (min(n, max(10, int(np.ceil(2.5 * K)))) if self.n_input_components == "auto"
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
            sg = fit_em(s[:, None], W, eps, self.init, self.gmm_tol,
                        max_iter=self.gmm_max_iter, random_state=self.random_state)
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
        self._set_mixture(mix)
        if self.demo_correction:
            self._fit_correction(Z)
        if (self.iters_per_beta is None and trace.n_iter and trace.betas[-1] == 1.0
                and trace.n_iter[-1] >= self.max_iter):
            warnings.warn(
                f"DAEM at beta = 1 stopped at max_iter = {self.max_iter} with change "
                f"{trace.final_change[-1]:.3g} > tol = {self.tol:g}; the fit depends on where EM "
                "was stopped (docs/sensitivity.md §3): raise max_iter or set iters_per_beta",
                ConvergenceWarning, stacklevel=3)

    def _per_demo_gmms(self, s: FloatArray, Rz: FloatArray, eps: float) -> Any:
        """Per-demo GMMs over (s, residual); with ``'auto'`` the smallest K of the ladder whose
        GMMs, rolled out alone, reproduce every demo's residual within ``reproduction_tol``."""
        B, M, n = self.n_dofs_, self.n_demos_, self.n_steps_
        Xsf = np.empty((B, M, n, 2))
        Xsf[..., 0] = s
        Xsf[..., 1] = np.moveaxis(Rz, 2, 0)
        if self.n_components != "auto":
            return fit_em(Xsf, int(self.n_components), eps, self.init, self.gmm_tol,
                          max_iter=self.gmm_max_iter, random_state=self.random_state)
        k_max = max(K_LADDER[0], K_BUDGET // M)
        ladder = [K for K in K_LADDER if K <= min(n // 4, k_max)] or [min(K_LADDER[0], n)]
        limit = self.reproduction_tol * self._dof_ranges()
        dt = float(self.times_[1] - self.times_[0])
        best, best_err = None, np.inf
        for K in ladder:
            fit = fit_em(Xsf, K, eps, self.init, self.gmm_tol, max_iter=self.gmm_max_iter,
                         random_state=self.random_state)
            terms = conditional_terms(fit.weights, fit.means, fit.covariances, [0], [1])
            Fg = gmr(terms, np.broadcast_to(s[:, None], (B, M, n, 1)), return_cov=False)[0]
            dF = ((Fg[..., 0] - Xsf[..., 1]) * self.forcing_scale_[:, None, None])  # (B, M, n)
            cols = dF.reshape(B * M, n).T
            zero = np.zeros(B * M)
            x, _ = dmp.rollout(cols[:-1], cols[1:], zero, zero, self.duration_, dt, self.k,
                               self.d_, self.alpha_s, gating=self.gating)
            worst = float(np.max(np.abs(x).max(axis=0).reshape(B, M) / limit[:, None]))
            if worst < best_err:
                best, best_err = fit, worst
            if worst <= 1.0:
                break
        assert best is not None
        return best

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
        if self.learns_goal_:
            g = self._goal_full(Z, np.zeros((M, M)))
            self.goal_table_[1 + D_T :] = self.goals_ - g
        self._step_cache: tuple[Any, Any, Any] = (None, None, None)

    def _dof_ranges(self) -> FloatArray:
        """Range of every DOF over all demos, shape (n_dofs,) (positive)."""
        X = self.positions_
        r = X.max(axis=(0, 1)) - X.min(axis=(0, 1))
        return np.where(r > 0, r, np.maximum(np.abs(X).max(axis=(0, 1)), 1.0) * 1e-12)

    def _check_reproduction(self) -> None:
        errs = self.reproduction_errors()
        self.reproduction_errors_ = errs
        rel = errs / self._dof_ranges()
        o, b = np.unravel_index(int(np.argmax(rel)), rel.shape)
        if rel[o, b] > self.reproduction_tol:
            warnings.warn(
                f"demo {o} is reproduced at its own task parameters with error {errs[o, b]:.3g} "
                f"in DOF {b} ({100 * rel[o, b]:.2f} % of its range, more than reproduction_tol = "
                f"{100 * self.reproduction_tol:g} %). Try demo_correction=True (the default), "
                "prior='linear', more components (n_components='auto' or larger), or check the "
                "demos and task parameters for inconsistencies", ReproductionWarning,
                stacklevel=3)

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
        self._step_cache = (None, None, None)
        self._forcing_scale_list = np.asarray(self.forcing_scale_, dtype=float).tolist()
        B, M, K, D = mix.shape
        D_T = self.n_task_dims_
        self._f_idx = D - 1
        self._t_idx = list(range(1, 1 + D_T))
        self._g_idx = [1 + D_T] if self.learns_goal_ else []
        w, mu, S = mix.flat()
        # direct GMR (s, T) -> F, goal marginalized (Sect. 3.1, docs/method.rst §5.1)
        terms = conditional_terms(w, mu, S, [0] + self._t_idx, [self._f_idx])
        self._direct = terms
        # One matrix G maps the centered, augmented input (x - x_ref, 1) of a query to, for every
        # component k (blocks of MK columns):
        #   w_r = z_r / sqrt(2), z = L^-1 (x - mu_in)      (r < Di, whitened residuals)
        #   w_Di = sqrt(c_max - c_k)                        (c_k the log-density constant)
        #   mu_F + Sigma^{FI} (Sigma^{II})^-1 (x - mu_in)   (the regression mean)
        #   1                                               (to get the weight sum in the same op)
        # so log h_k = c_max - sum_r w_r^2 and the hot path is one matmul and a few reductions.
        # x_ref (the mean of the input means) keeps the linear expansion well conditioned.
        Di = 1 + D_T
        MK = M * K
        linv = inverse_lower(terms.chol_in) * np.sqrt(0.5)  # (B, MK, Di, Di)
        x_ref = terms.mean_in.mean(axis=(0, 1))  # (Di,)
        mu_c = terms.mean_in - x_ref  # (B, MK, Di)
        c = terms.log_w - 0.5 * (chol_logdet(terms.chol_in) + Di * LOG_2PI)  # (B, MK)
        reg = terms.regression[..., 0, :]  # (B, MK, Di)
        G = np.zeros((B, Di + 1, Di + 3, MK))  # (B, input j | constant, block, component)
        G[:, :Di, :Di] = np.moveaxis(linv, (1, 2, 3), (3, 2, 1))
        G[:, Di, :Di] = -np.swapaxes(np.sum(linv * mu_c[..., None, :], axis=-1), 1, 2)
        G[:, Di, Di] = np.sqrt(c.max(axis=-1, keepdims=True) - c)
        G[:, :Di, Di + 1] = np.swapaxes(reg, 1, 2)
        G[:, Di, Di + 1] = terms.mean_out[..., 0] - np.sum(reg * mu_c, axis=-1)
        G[:, Di, Di + 2] = 1.0
        self._direct_x_ref = x_ref
        self._direct_G = G.reshape(B, Di + 1, (Di + 3) * MK)
        # The same GMR as a quadratic polynomial in the centered input x' = x - x_ref, for the
        # online step (two query points): with P = L^-T L^-1 (from the Cholesky factors),
        #   log h_k(x') = c_k - 1/2 mu'^T P mu' + (P mu')^T x' - 1/2 x'^T P x'
        #   m_k(x')     = mu_F - R mu' + R x'
        # so both are one matmul of the features phi(x') = (1, x'_i, x'_i x'_j (i <= j)).
        P = np.swapaxes(linv, -1, -2) @ linv * 2.0  # (B, MK, Di, Di); linv carried sqrt(1/2)
        Pm = np.einsum("bkij,bkj->bki", P, mu_c)
        iu = np.triu_indices(Di)
        quad = -0.5 * P[..., iu[0], iu[1]] * np.where(iu[0] == iu[1], 1.0, 2.0)
        n_feat = 1 + Di + iu[0].size
        Q = np.zeros((n_feat, B * MK + B * MK * 2))  # (feature, logits (B, MK) | (B, MK, 2))
        QL = Q[:, : B * MK].reshape(n_feat, B, MK)
        QM = Q[:, B * MK :].reshape(n_feat, B, MK, 2)  # (mean, one) of each component
        QL[0] = (c - c.max(axis=-1, keepdims=True)) - 0.5 * np.sum(Pm * mu_c, axis=-1)
        QL[1 : 1 + Di] = np.moveaxis(Pm, -1, 0)
        QL[1 + Di :] = np.moveaxis(quad, -1, 0)
        QM[0, ..., 0] = terms.mean_out[..., 0] - np.sum(reg * mu_c, axis=-1)
        QM[1 : 1 + Di, ..., 0] = np.moveaxis(reg, -1, 0)
        QM[0, ..., 1] = 1.0  # the weight sum comes out of the same product as the weighted mean
        self._quad_pairs = list(zip(iu[0].tolist(), iu[1].tolist(), strict=True))
        self._quad_Q = Q
        self._direct_x_ref_list = x_ref.tolist()
        self._quad_floor = np.full(MK, _LOG_TINY)  # an array operand: faster than a scalar
        self._quad_split = B * MK
        # goal GMR g | T (Sect. 6.2.2): s and F marginalized
        self._goal_terms = (conditional_terms(w, mu, S, self._t_idx, self._g_idx)
                            if self.learns_goal_ else None)
        # conditional GMM p(s, [g], F | T) (Sect. 4.3): the parts that do not depend on T
        cond = conditional_terms(w, mu, S, self._t_idx, [0] + self._g_idx + [self._f_idx])
        self._cond = cond
        self._cond_linv = inverse_lower(cond.chol_in)  # (B, MK, D_T, D_T)
        self._cond_const = cond.log_w - 0.5 * (chol_logdet(cond.chol_in) + D_T * LOG_2PI)
        # 1-D GMR of F on s inside the conditional GMM; its covariances do not depend on T
        cS = cond.cond_cov
        self._fix_sig = np.sqrt(cS[..., 0, 0])  # the 1x1 Cholesky factor of Sigma^{ss|T}
        self._fix_slope = cS[..., -1, 0] / cS[..., 0, 0]
        self._fix_var = cS[..., -1, -1] - self._fix_slope * cS[..., 0, -1]
        self._fix_const = -np.log(self._fix_sig) - 0.5 * LOG_2PI

    def _conditional_log(self, T: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Log-weights (B, MK) and means (B, MK, D - D_T) of ``p(s, [g], F | T)``, T (D_T,)."""
        c = self._cond
        diff = T - c.mean_in  # (B, MK, D_T)
        z = np.sum(self._cond_linv * diff[..., None, :], axis=-1)
        lp = self._cond_const - 0.5 * np.sum(z * z, axis=-1)
        log_w = lp - logsumexp(lp, axis=-1, keepdims=True)
        mu = c.mean_out + np.sum(c.regression * diff[..., None, :], axis=-1)
        return log_w, mu

    def _conditional(self, T: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Conditional GMM ``p(s, [g], F | T)`` per DOF (Sect. 4.3). T shape (D_T,).

        Equals :func:`tpdmp.gmm.condition` on the joint mixture (to rounding), with the
        T-independent factors precomputed in :meth:`_set_mixture`.
        """
        log_w, mu = self._conditional_log(T)
        return np.exp(log_w), mu, self._cond.cond_cov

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

    def _predict_forcing(self, s: FloatArray, T: FloatArray) -> FloatArray:
        Z = self._standardized(T)
        return self._mixture_forcing(s, Z) * self.forcing_scale_ + self._outer_forcing(s, Z)

    def _forcing_fixed(
        self, s: FloatArray, T: FloatArray, return_cov: bool
    ) -> tuple[FloatArray, FloatArray | None]:
        """GMR through the conditional GMM for fixed ``T`` (Sect. 4.3): one 1-D GMR per DOF.

        The goal dim (if any) is marginalized and ``F`` regressed on ``s``. The mean uses the
        chunked kernel :func:`_gmr_1d_mean`, which skips components whose weight is provably
        negligible; the variance path evaluates every component.
        """
        log_w, cmu = self._conditional_log(T)  # dims (s, [g], F)
        c = log_w + self._fix_const
        mu_s, mu_F = cmu[..., 0], cmu[..., -1]
        if not return_cov:
            return _gmr_1d_mean(s, c, mu_s, self._fix_sig, mu_F, self._fix_slope).T, None
        mean, var = _gmr_1d(s, c, mu_s, self._fix_sig, mu_F, self._fix_slope, self._fix_var)
        return mean.T, var.T

    def _forcing_direct(self, s: FloatArray, T: FloatArray) -> FloatArray:
        """Direct GMR (s, T) -> F for per-sample task parameters (hot path of ``step``).

        One matmul with the factors of :meth:`_set_mixture` (linear in the centered input); it
        agrees with the textbook ``L^-1 (x - mu)`` form to rounding of order
        ``|z| u ||L^-1|| (||x - x_ref|| + ||mu - x_ref||)`` in the log-weights. Many queries are
        processed in chunks of rows (bounded temporaries, as :func:`tpdmp.gmm.gmr`).
        """
        Di = T.shape[1] + 1
        n = s.shape[0]
        rows = max(256, gmm.GMR_CHUNK_ELEMENTS // self._direct_G[..., 0, :].size)
        if n > rows:
            return np.concatenate([self._forcing_direct(s[i : i + rows], T[i : i + rows])
                                   for i in range(0, n, rows)])
        xa = np.empty((n, Di + 1))
        xa[:, 0] = s
        xa[:, 1:Di] = T
        xa[:, :Di] -= self._direct_x_ref
        xa[:, Di] = 1.0
        Y = xa @ self._direct_G  # (B, n, (Di + 3) MK)
        B = Y.shape[0]
        Y4 = Y.reshape(B, n, Di + 3, -1)
        W = Y4[:, :, : Di + 1]
        q = np.einsum("bnrk,bnrk->bnk", W, W)  # c_max - log h
        np.subtract(np.minimum.reduce(q, axis=-1, keepdims=True), q, out=q)
        h = np.exp(np.maximum(q, _LOG_TINY, out=q), out=q)
        r = np.einsum("bnk,bnrk->bnr", h, Y4[:, :, Di + 1 :])  # (weighted mean, weight sum)
        F = r[..., 0] / r[..., 1]
        return F.T

    def _forcing_quadratic(self, s: Any, T: Any) -> FloatArray:
        """Direct GMR (s, T) -> F as one matmul of quadratic features (hot path of ``step``).

        Evaluates the polynomial form of :meth:`_set_mixture`: ``log h_k - c_max`` and the
        regression means of every component come out of one product ``phi(x') Q``. The weights
        are ``exp`` of the log-weights shifted by the constant ``c_max >= max_k log h_k`` (no
        per-query maximum is needed for overflow safety). If for some query the weight sum is
        below ``e^-650`` (far from every component), the largest weight may be within reach of
        the ``-700`` clip and that query is recomputed by :meth:`_forcing_direct` (exact
        per-query shift). Otherwise each clipped weight is ``< e^-700`` and their sum below
        ``e^-39`` of the largest one, beneath rounding. The polynomial form equals the textbook
        ``L^-1 (x - mu)`` one to rounding of order ``u ||P|| (||x'|| + ||mu'||)^2`` in the
        log-weights (the tests compare both, also outside the demonstrated range).

        Parameters
        ----------
        s : sequence of float, length n
        T : sequence of sequences of float, shape (n, n_task_dims)
            Plain Python numbers (the features are built in Python: this is for a few points).

        Returns
        -------
        F : ndarray, shape (n, n_dofs)
        """
        xr = self._direct_x_ref_list
        rows = []
        if len(xr) == 2:  # one task dim, unrolled: (1, s, T, s^2, s T, T^2)
            for si, Ti in zip(s, T, strict=True):
                a, b = si - xr[0], Ti[0] - xr[1]
                rows.append([1.0, a, b, a * a, a * b, b * b])
        else:
            for si, Ti in zip(s, T, strict=True):
                x = [si - xr[0]] + [t - r for t, r in zip(Ti, xr[1:], strict=True)]
                rows.append([1.0, *x, *[x[i] * x[j] for i, j in self._quad_pairs]])
        n, B, cut = len(rows), self.n_dofs_, self._quad_split
        Y = np.array(rows) @ self._quad_Q
        lg = Y[:, :cut].reshape(n, B, -1)  # log h_k - c_max <= 0
        h = np.exp(np.maximum(lg, self._quad_floor), out=lg)
        r = h[:, :, None, :] @ Y[:, cut:].reshape(n, B, -1, 2)  # (n, B, 1, (sum h m, sum h))
        rl = r.ravel().tolist()  # a handful of numbers: Python beats two NumPy calls here
        num, den = rl[0::2], rl[1::2]
        if min(den) < _QUAD_MIN_SUM:
            return self._forcing_direct(np.asarray(s, dtype=float), np.asarray(T, dtype=float))
        return np.array([a / b for a, b in zip(num, den, strict=True)]).reshape(n, B)

    def _step_forcing(self, s0: float, s1: float, T: FloatArray) -> FloatArray:
        """Forcing term (2, n_dofs) of one control period (the ``step`` hot path).

        The same numbers as :meth:`_predict_forcing` (same operations, in Python floats for the
        few values involved): the mixture part by :meth:`_forcing_quadratic`, prior and demo
        correction from the four table rows the period reads (coefficients cached per task value).
        """
        Tl = T.tolist()
        key = tuple(Tl)
        cached_key, Zl, coef = self._step_cache
        if cached_key != key:  # per task value: standardized T and the table's coefficients
            Z = (T - self.task_center_) / self.task_scale_
            outer = self.prior == "linear" or self.demo_correction  # else the table is zero
            coef = self._outer_coeffs(Z[None])[0] if outer else None
            Zl = Z.tolist()
            self._step_cache = (key, Zl, coef)
        mix = self._forcing_quadratic((s0, s1), (Zl, Zl)).tolist()
        scale = self._forcing_scale_list
        last = self.n_steps_ - 1
        rate = last / self.alpha_s
        rows, fracs = [], []
        for s in (s0, s1):
            j = min(max(-math.log(max(s, _TINY)) * rate, 0.0), float(last))
            i0 = min(int(j), last - 1)
            rows += [i0, i0 + 1]
            fracs.append(j - i0)
        if coef is None:
            return np.array([[m * c for m, c in zip(row, scale, strict=True)] for row in mix])
        # only the four table rows this period reads, contracted with the coefficients
        tab = (coef @ self.forcing_table_[rows]).tolist()
        out = []
        for i, (row, f) in enumerate(zip(mix, fracs, strict=True)):
            lo, hi = tab[2 * i], tab[2 * i + 1]
            out.append([m * c + (a * (1.0 - f) + b * f)
                        for m, c, a, b in zip(row, scale, lo, hi, strict=True)])
        return np.array(out)

    # ------------------------------------------------------------------------------------------
    def predict_forcing(
        self, s: Any, task_params: Any, return_cov: bool = False
    ) -> FloatArray | tuple[FloatArray, FloatArray]:
        """GMR forcing term ``E[F | s, T]`` and optionally its variance ``Var[F | s, T]``.

        Parameters
        ----------
        s : array_like, shape (n,)
        task_params : array_like, shape (n_task_dims,) or (n, n_task_dims)
        return_cov : bool

        Returns
        -------
        mean : ndarray, shape (n, n_dofs)
        var : ndarray, shape (n, n_dofs), if ``return_cov``
        """
        self._check_fitted()
        sv = self._phases(s)
        T = self._task_matrix(task_params, sv.shape[0])
        what = "the predicted forcing term"
        if not return_cov:
            return check_finite_result(self._predict_forcing(sv, T), what)
        Z = self._standardized(T)
        if np.all(Z == Z[:1]):
            mean, var = self._forcing_fixed(sv, Z[0], return_cov=True)
            assert var is not None
        else:
            x_in = np.broadcast_to(np.concatenate([sv[:, None], Z], 1),
                                   (self.n_dofs_, sv.shape[0], 1 + self.n_task_dims_))
            m3, cov = gmr(self._direct, x_in, True)
            assert cov is not None
            mean, var = m3[..., 0].T, cov[..., 0, 0].T
        scale = self.forcing_scale_
        return (check_finite_result(mean * scale + self._outer_forcing(sv, Z), what),
                check_finite_result(var * scale**2, what))

    def _goal_mixture(self, Z: FloatArray) -> FloatArray:
        """Mixture part ``E[g | z]`` per DOF for every row of Z (n, D_T): GMR over the task
        marginal (standardized units)."""
        terms = self._goal_terms
        if terms is None:  # callers check learns_goal_ first
            raise ValueError("goals were not learned as task variables")
        x = np.broadcast_to(Z, (self.n_dofs_,) + Z.shape)
        mean, _ = gmr(terms, x, return_cov=False)  # (B, n, 1)
        return mean[..., 0].T

    def _goal_full(self, Z: FloatArray, w: FloatArray) -> FloatArray:
        """Goal ``prior + sigma_g E[g | z] + w C_g`` for rows Z (n, D_T) and weights w (n, M)."""
        D_T = self.n_task_dims_
        tab = self.goal_table_
        return (_prior.design(Z) @ tab[: 1 + D_T] + self._goal_mixture(Z) * self.goal_scale_
                + w @ tab[1 + D_T :])

    def _predict_goal(self, T: FloatArray) -> FloatArray:
        """Predicted goal per DOF for every row of T (n, D_T) (Sect. 6.2.2, with the additions)."""
        Z = self._standardized(T)
        return self._goal_full(Z, self._outer_coeffs(Z)[:, 1 + Z.shape[1] :])

    def predict_goal(self, task_params: Any) -> FloatArray:
        """Goal ``E[g | T]`` of each DOF when goals were learned as task variables (Sect. 6.2.2).

        Parameters
        ----------
        task_params : array_like, shape (n_task_dims,)

        Returns
        -------
        goal : ndarray, shape (n_dofs,)
        """
        self._check_fitted()
        if not self.learns_goal_:
            raise ValueError("goals were not learned: fit with goal_as_task_param=True")
        T = self._check_task_range(check_query_task(task_params, self.n_task_dims_))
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
        ``sigma_F GMR_r``, in the forcing term's units); the forcing term adds ``P`` and ``C``.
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

    def save(self, path: Any) -> None:
        """Save to a versioned, pickle-free ``.npz`` file (see :func:`tpdmp.load`)."""
        from .io import save_model

        save_model(self, path)


# ----------------------------------------------------------------------------------------------
# Prediction kernels (private; equivalence with the generic GMR is tested in test_fastpaths.py)
# ----------------------------------------------------------------------------------------------

#: A component is skipped on a chunk of query points only if its log-weight there is provably at
#: least ``_SKIP_MARGIN + log(K) + log1p(R_k / A)`` below the best one (see :func:`_gmr_1d_mean`).
_SKIP_MARGIN = 41.5  # e^-41.5 < 1e-18

#: Log-weights (relative to the largest, 0) are clipped here before ``exp``: ``exp`` of a value
#: whose result underflows runs ~8x slower, and the clipped weights (< 1e-304 each) change no
#: result beyond rounding.
_LOG_TINY = -700.0
#: Below this weight sum (shift ``c_max``) :meth:`TPDMP._forcing_quadratic` recomputes a query
#: with the exact per-query shift.
_QUAD_MIN_SUM = float(np.exp(-650.0))
#: smallest positive float (the phase is clamped there before its logarithm)
_TINY = float(np.finfo(float).tiny)


def _gmr_1d(
    s: FloatArray, c: FloatArray, mu_s: FloatArray, sig: FloatArray, mu_F: FloatArray,
    slope: FloatArray, var: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """1-D GMR ``E[F | s]`` and ``Var[F | s]`` over every component (reference kernel).

    Parameters
    ----------
    s : ndarray, shape (n,)
    c : ndarray, shape (B, K)
        ``log w_k - log sigma_k - log(2 pi) / 2``.
    mu_s, sig, mu_F, slope, var : ndarray, shape (B, K)
        Input mean and standard deviation, output mean, regression slope and conditional
        variance of each component.

    Returns
    -------
    mean, var : ndarray, shape (B, n)
    """
    d = s[None, :, None] - mu_s[:, None, :]  # (B, n, K)
    z = d / sig[:, None, :]
    lp = c[:, None, :] - 0.5 * (z * z)
    lp -= lp.max(axis=-1, keepdims=True)
    h = np.exp(np.maximum(lp, _LOG_TINY, out=lp))
    h /= h.sum(axis=-1, keepdims=True)
    mk = mu_F[:, None, :] + slope[:, None, :] * d
    mean = np.sum(h * mk, axis=-1)
    dev = mk - mean[..., None]
    return mean, np.sum(h * (var[:, None, :] + dev * dev), axis=-1)


def _gmr_1d_mean(
    s: FloatArray, c: FloatArray, mu_s: FloatArray, sig: FloatArray, mu_F: FloatArray,
    slope: FloatArray, chunk: int = 100,
) -> FloatArray:
    """1-D GMR mean ``E[F | s]`` (arguments as :func:`_gmr_1d`), skipping negligible components.

    The sorted query points are split into chunks ``[a, b]``. On a chunk, component ``k`` has
    log-weight ``l_k(s) = c_k - z_k(s)^2 / 2 <= U_k`` (``z`` at the point of ``[a, b]`` nearest
    ``mu_k``), and the largest log-weight is at least ``L = max_j min(l_j(a), l_j(b))`` (each
    ``l_j`` is concave). Component ``k`` is skipped there only if
    ``U_k < L - 41.5 - log(K) - log1p(R_k / A)``, where ``R_k`` bounds ``|mu^F_k + slope_k (s -
    mu_k)|`` on the chunk and ``A = max_k |mu^F_k|``. The skipped components then change the
    weighted mean by less than ``1e-18 (A + |F|)``, far below the rounding error of the sum;
    the result equals the full GMR to rounding. Log-weights are shifted per chunk by the upper
    bound ``max_k U_k`` (the exact per-point maximum only if that bound is loose by > 600) and
    clipped at -700 before ``exp`` (weights < 1e-304 of the best change nothing).

    Returns
    -------
    mean : ndarray, shape (B, n)
    """
    B, K = c.shape
    n = s.shape[0]
    order = np.argsort(s, kind="stable")
    n_chunks = -(-n // chunk)
    ss = np.empty(n_chunks * chunk)
    ss[:n] = s[order]
    ss[n:] = ss[n - 1]  # pad the last chunk with its last point (results are dropped)
    sc = ss.reshape(n_chunks, chunk)
    lo, hi = sc[:, :1], sc[:, -1:]  # (C, 1) chunk ends
    mu, sg, cc = mu_s[:, None, :], sig[:, None, :], c[:, None, :]  # (B, 1, K)
    z_lo = (lo - mu) / sg  # (B, C, K)
    z_hi = (hi - mu) / sg
    l_lo = cc - 0.5 * (z_lo * z_lo)
    l_hi = cc - 0.5 * (z_hi * z_hi)
    lower = np.max(np.minimum(l_lo, l_hi), axis=-1, keepdims=True)  # (B, C, 1)
    z_near = np.where(z_lo * z_hi <= 0.0, 0.0, np.minimum(np.abs(z_lo), np.abs(z_hi)))
    upper = cc - 0.5 * (z_near * z_near)
    a = slope[:, None, :]
    R = np.maximum(np.abs(mu_F[:, None, :] + a * (lo - mu)), np.abs(mu_F[:, None, :] + a * (hi - mu)))
    A = max(float(np.max(np.abs(mu_F))), np.finfo(float).tiny)
    keep = upper - lower >= -(_SKIP_MARGIN + np.log(K) + np.log1p(R / A))
    W = int(keep.sum(axis=-1).max())
    idx = np.argsort(~keep, axis=-1, kind="stable")[..., :W]  # kept components first (B, C, W)
    bi = np.arange(B)[:, None, None]
    valid = np.take_along_axis(keep, idx, axis=-1)
    # Shift the log-weights of each chunk by their upper bound U >= max_k l_k(s): when
    # U - L <= 600 the largest weight is >= e^-600 (no underflow of the sum) and none exceeds 1,
    # so the exact per-point maximum (a full pass over the data) is not needed.
    top = np.max(upper, axis=-1, keepdims=True)  # (B, C, 1)
    exact_max = not bool(np.all(top - lower <= 600.0))
    with np.errstate(divide="ignore"):
        cg = np.where(valid, c[bi, idx] - (0.0 if exact_max else top), -np.inf)[:, :, None, :]
    mu_g = mu_s[bi, idx]  # (B, C, W)
    d = np.subtract(sc[None, :, :, None], mu_g[:, :, None, :])  # (B, C, chunk, W)
    np.multiply(d, (np.sqrt(0.5) / sig[bi, idx])[:, :, None, :], out=d)  # z / sqrt(2)
    np.multiply(d, d, out=d)
    lp = np.subtract(cg, d, out=d)
    if exact_max:
        np.subtract(lp, lp.max(axis=-1, keepdims=True), out=lp)
    floor = np.full(lp.shape[-1], _LOG_TINY)  # an array operand: ~1.5x faster than a scalar
    h = np.exp(np.maximum(lp, floor, out=lp), out=lp)
    # sum_k h_k (mu_F + slope (s - mu_s)) with s - mu_s = (s - s_mid) + (s_mid - mu_s): one
    # matmul gives it and sum_k h_k; s_mid (the chunk middle) keeps the split well conditioned
    s_mid = 0.5 * (lo + hi)  # (C, 1)
    sl = slope[bi, idx]
    P = np.empty(sl.shape + (3,))
    P[..., 0] = mu_F[bi, idx] + sl * (s_mid - mu_g)
    P[..., 1] = sl
    P[..., 2] = 1.0
    r = h @ P  # (B, C, chunk, 3)
    F = ((r[..., 0] + (sc - s_mid) * r[..., 1]) / r[..., 2]).reshape(B, -1)
    out = np.empty((B, n))
    out[:, order] = F[:, :n]
    return out
