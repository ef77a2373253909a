r"""``TPDMP``: the paper's GMR1S estimator (Pervez & Lee 2018), a thin class over the pure functions.

Pipeline (paper Sects. 2-4, algorithm.md §1-§5):

1. DMP forcing targets ``F_tar(s)`` of every demo and DOF (Sect. 2.1, :mod:`tpdmp.dmp`).
2. Per-demo GMMs over ``(s, F)`` with time-segment initialization and an eigenvalue floor
   (Sects. 2.2, 6; :func:`tpdmp.gmm.fit_em`).
3. Mixture of GMMs over ``(s, T, [g], F)`` per DOF; only ``phi`` and ``Sigma`` are learned, by DAEM
   over ``betas`` with the incomplete-data GMM (Sects. 3.1, 4; :mod:`tpdmp.mixture`).
4. Reproduction by GMR ``F = E[F | s, T]`` (Sect. 3.1); for fixed task parameters through the
   precomputed conditional GMM ``p(s, F | T)`` (Sect. 4.3); goals (and other meta-parameters)
   learned as task variables are predicted as ``E[g | T]`` (Sect. 6.2.2, algorithm.md §5.3).

Options that are *not in the paper* are off unless stated and documented on the constructor.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import dmp
from .base import BaseTaskDMP
from .gmm import (
    GMM,
    LOG_2PI,
    condition,
    conditional_terms,
    fit_em,
    gmr,
    solve_lower,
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
)
from .validation import (
    FloatArray,
    as_finite_array,
    check_int,
    check_positive,
    check_query_task,
)

PAPER_BETAS = tuple(np.round(np.linspace(0.1, 1.0, 10), 10).tolist())

#: Library defaults of the DMP constants and the per-temperature tolerance. The paper states none
#: of them; they were chosen by the sensitivity sweep of ``benchmarks/sensitivity.py`` on the
#: ``bump`` and ``shape`` obstacle families (docs/sensitivity.md), and judged on two others.
ALPHA_S = 3.0
K_SPRING = 100.0
TOL = 1e-3

#: Keyword arguments of :class:`TPDMP` that follow the paper's procedure with the constants of
#: ``shared/design/algorithm.md`` (§1.3: alpha_s = ln 100, k = 156.25; §3.3: tol = 1e-4): K = 6,
#: W = 15, EM to convergence at every temperature, time-segment initialization, no projection.
PAPER_PROCEDURE: dict[str, Any] = {
    "n_components": 6,
    "n_input_components": 15,
    "betas": PAPER_BETAS,
    "iters_per_beta": None,
    "init": "time",
    "projection": False,
    "alpha_s": dmp.ALPHA_S_DEFAULT,
    "k": dmp.K_DEFAULT,
    "tol": 1e-4,
}


class TPDMP(BaseTaskDMP):
    r"""Task-parameterized DMP with a mixture of GMMs, DAEM and incomplete data (GMR1S).

    The forcing term of each DOF is the GMR of a mixture of per-demonstration GMMs over
    ``(s, T, F)`` (paper Sect. 3.1)::

        p(s, T, F) = sum_o phi_o sum_m pi_{o,m} N((s, T, F); mu_{o,m}, Sigma_{o,m})
        F(s, T)    = sum_{o,m} v_{o,m}(s, T) [mu^F + Sigma^{F,I} (Sigma^{I,I})^-1 ((s, T) - mu^I)]

    with ``mu, pi`` from the per-demo GMMs and ``phi, Sigma`` from deterministic-annealing EM over
    ``betas`` with the incomplete-data GMM (Sect. 4, Appendix; equations in :mod:`tpdmp.mixture`).

    Parameters
    ----------
    n_components : int
        ``K``, components per demonstration GMM (paper: 6 for the obstacle task).
    n_input_components : int
        ``W``, components of the IDGMM over ``s`` (paper: 15 for the obstacle task).
    betas : sequence of float, optional
        DAEM temperatures; default the paper's ``0.1, 0.2, ..., 1.0``. ``[1.0]`` is the
        "no DAEM" ablation (Fig. 7a).
    eps : float
        Eigenvalue floor after every M-step (paper: 1e-6; 1e-4 in the striking task).
    eps_task : float, optional
        Initial variance of the task dims in the embedded covariances (paper: equal to ``eps``,
        algorithm.md §8.33).
    incomplete_data : bool
        Use the IDGMM (Sect. 4). ``False`` is the "no incomplete data" ablation (Sect. 3.1).
    idgmm_weight : float
        The IDGMM stands for ``idgmm_weight * N`` virtual points (paper: 1).
    tol, min_iter, max_iter : float, int, int
        EM at each temperature stops when the change in ``phi`` and relative change in ``Sigma``
        is below ``tol`` (algorithm.md §3.3; default 1e-3, the spec's 1e-4 is in
        :data:`PAPER_PROCEDURE`). At mid temperatures the cap ``max_iter`` is usually reached.
    iters_per_beta : int, optional
        If given, run exactly this many EM iterations per temperature instead (algorithm.md
        §11 change 1, not in the paper).
    init : {'time', 'kmeans'}
        Initialization of the per-demo GMMs and the IDGMM's ``s``-GMM: equal time segments
        (paper Sect. 6) or k-means (algorithm.md §11 change 3, not in the paper).
    projection : bool
        After DAEM, reset each component's ``(s, F) | T`` covariance to the per-demo one while
        keeping its task slope (algorithm.md §11 change 2, not in the paper). Each demo is then
        reproduced at its own task parameters by its own GMM's components.
    goal_in_idgmm : bool
        With goals as task variables: treat the goal as an observed IDGMM dim (variant B of
        algorithm.md §4.5) instead of a missing one (variant A, the literal reading).
    gmm_tol, gmm_max_iter : float, int
        Stopping rule of the per-demo and IDGMM EM (mean log-likelihood gain).
    alpha_s, k, d : float
        DMP constants. The paper does not state them; the defaults ``alpha_s = 3`` and
        ``k = 100`` (``d = 2 sqrt(k)``) come from the sensitivity sweep (docs/sensitivity.md);
        algorithm.md §1.3 suggests ``ln 100`` and ``156.25``.
    gating : bool
        Gradual activation ``(1 - s**10)`` of the forcing term (paper Sect. 6.2.2).
    random_state : int
        Seed (k-means only; everything else is deterministic).

    Attributes
    ----------
    mixture_ : Mixture
        Fitted mixture, arrays with leading axis ``n_dofs``.
    initial_mixture_ : Mixture
        The embedded per-demo GMMs before DAEM.
    idgmm_ : IDGMM or None
    trace_ : DAEMTrace
        Iterations per temperature and the log-likelihood trace.
    """

    def __init__(
        self,
        n_components: int = 6,
        n_input_components: int = 15,
        betas: Any = None,
        eps: float = 1e-6,
        eps_task: float | None = None,
        incomplete_data: bool = True,
        idgmm_weight: float = 1.0,
        tol: float = TOL,
        min_iter: int = 5,
        max_iter: int = 200,
        iters_per_beta: int | None = None,
        init: str = "time",
        projection: bool = False,
        goal_in_idgmm: bool = False,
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
        self.goal_in_idgmm = goal_in_idgmm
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
        K = check_int(self.n_components, "n_components")
        check_int(self.n_input_components, "n_input_components")
        check_positive(self.eps, "eps", strict=False)
        if self.eps_task is not None:
            check_positive(self.eps_task, "eps_task")
        check_positive(self.idgmm_weight, "idgmm_weight")
        check_positive(self.tol, "tol")
        check_int(self.min_iter, "min_iter")
        check_int(self.max_iter, "max_iter")
        if self.iters_per_beta is not None:
            check_int(self.iters_per_beta, "iters_per_beta")
        if self.init not in ("time", "kmeans"):
            raise ValueError(f"init must be 'time' or 'kmeans', got {self.init!r}")
        if K > self.n_steps_:
            raise ValueError(f"n_components ({K}) exceeds the samples per demo ({self.n_steps_})")
        if self.n_input_components > self.n_steps_:
            raise ValueError("n_input_components exceeds the samples per demo")

    def fit(
        self, demos: Any, task_params: Any, times: Any = None, goal_as_task_param: bool = False,
    ) -> TPDMP:
        """Learn the skill from demonstrations.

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

        Returns
        -------
        self
        """
        self._preprocess(demos, task_params, times)
        self.goal_as_task_param_ = bool(goal_as_task_param)
        self._validate_params()
        self._fit_forcing()
        return self

    def _fit_forcing(self) -> None:
        if not hasattr(self, "goal_as_task_param_"):
            self.goal_as_task_param_ = False
        self._validate_params()
        betas = self._betas()
        K, W, eps = self.n_components, self.n_input_components, float(self.eps)
        eps_task = float(self.eps if self.eps_task is None else self.eps_task)
        B, M, n = self.n_dofs_, self.n_demos_, self.n_steps_
        s, F = self.s_, self.forcing_targets_
        # 2. per-demo GMMs over (s, F), all demos and DOFs in one batched EM
        Xsf = np.empty((B, M, n, 2))
        Xsf[..., 0] = s
        Xsf[..., 1] = np.moveaxis(F, 2, 0)
        demo = fit_em(Xsf, K, eps, self.init, self.gmm_tol, max_iter=self.gmm_max_iter,
                      random_state=self.random_state)
        self.demo_gmms_ = (demo.weights, demo.means, demo.covariances)
        goals = self.goals_ if self.goal_as_task_param_ else None
        # 3. mixture of GMMs and complete data
        init = build_mixture(demo.weights, demo.means, demo.covariances, self.task_params_,
                             goals, eps_task)
        X = complete_data(s, self.task_params_, F, goals)
        # 4. IDGMM: one s-GMM shared by all DOFs
        idg = None
        if self.incomplete_data:
            sg = fit_em(s[:, None], W, eps, self.init, self.gmm_tol,
                        max_iter=self.gmm_max_iter, random_state=self.random_state)
            idg = build_idgmm(sg.weights, sg.means[:, 0], sg.covariances[:, 0, 0],
                              self.task_params_, B, goals if self.goal_in_idgmm else None)
        mix, trace = fit_daem(init, X, idg, betas, eps, self.tol, self.min_iter, self.max_iter,
                              self.iters_per_beta, float(self.idgmm_weight))
        if self.projection:
            mix = project_to_demos(mix, init)
        self.initial_mixture_: Mixture = init
        self.idgmm_: IDGMM | None = idg
        self.trace_: DAEMTrace = trace
        self._set_mixture(mix)

    # ------------------------------------------------------------------------------------------
    def _set_mixture(self, mix: Mixture) -> None:
        """Store the mixture and precompute everything prediction needs."""
        self.mixture_ = mix
        self.learns_goal_ = bool(getattr(self, "goal_as_task_param_", False))
        B, M, K, D = mix.shape
        D_T = self.n_task_dims_
        self._f_idx = D - 1
        self._t_idx = list(range(1, 1 + D_T))
        self._g_idx = [1 + D_T] if self.learns_goal_ else []
        w, mu, S = mix.flat()
        self._flat = (w, mu, S)
        # direct GMR (s, T) -> F, goal marginalized (Sect. 3.1, algorithm.md §5.1)
        terms = conditional_terms(w, mu, S, [0] + self._t_idx, [self._f_idx])
        self._direct = terms
        eye = np.broadcast_to(np.eye(1 + D_T), terms.chol_in.shape)
        # inverse Cholesky factors (triangular solves, once) and constants for the hot path
        self._direct_linv = np.swapaxes(solve_lower(terms.chol_in[..., None, :, :],
                                                    np.swapaxes(eye, -1, -2)), -1, -2)
        logdet = 2.0 * np.sum(np.log(np.diagonal(terms.chol_in, axis1=-2, axis2=-1)), axis=-1)
        self._direct_const = terms.log_w - 0.5 * (logdet + (1 + D_T) * LOG_2PI)
        self._direct_reg = terms.regression[..., 0, :]  # (B, MK, Di)
        self._direct_mean_out = terms.mean_out[..., 0]  # (B, MK)

    def _conditional(self, T: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Conditional GMM ``p(s, [g], F | T)`` per DOF (Sect. 4.3). T shape (D_T,)."""
        w, mu, S = self._flat
        Tq = np.broadcast_to(T, (w.shape[0], T.shape[0]))
        return condition(w, mu, S, self._t_idx, Tq)

    def _predict_forcing(self, s: FloatArray, T: FloatArray) -> FloatArray:
        if T.shape[0] > 2 and np.all(T == T[:1]):
            mean, _ = self._forcing_fixed(s, T[0], return_cov=False)
            return mean
        return self._forcing_direct(s, T)

    def _forcing_fixed(
        self, s: FloatArray, T: FloatArray, return_cov: bool
    ) -> tuple[FloatArray, FloatArray | None]:
        """GMR through the conditional GMM for fixed ``T`` (Sect. 4.3): one 1-D GMR per DOF."""
        cw, cmu, cS = self._conditional(T)  # dims (s, [g], F)
        # drop g (marginalize) and regress F on s
        out = cmu.shape[-1] - 1
        terms = conditional_terms(cw, cmu, cS, [0], [out])
        x_in = np.broadcast_to(s[None, :, None], (cw.shape[0], s.shape[0], 1))
        mean, cov = gmr(terms, x_in, return_cov)
        F = mean[..., 0].T
        return F, (None if cov is None else cov[..., 0, 0].T)

    def _forcing_direct(self, s: FloatArray, T: FloatArray) -> FloatArray:
        """Direct GMR (s, T) -> F for per-sample task parameters (hot path of ``step``)."""
        x_in = np.concatenate([s[:, None], T], axis=1)  # (n, Di)
        diff = x_in[None, :, None, :] - self._direct.mean_in[:, None]  # (B, n, MK, Di)
        z = np.einsum("bkij,bnkj->bnki", self._direct_linv, diff)
        lp = self._direct_const[:, None, :] - 0.5 * np.einsum("bnki,bnki->bnk", z, z)
        lp -= lp.max(axis=-1, keepdims=True)
        h = np.exp(lp)
        mk = self._direct_mean_out[:, None, :] + np.einsum("bki,bnki->bnk", self._direct_reg, diff)
        F = np.einsum("bnk,bnk->bn", h, mk) / h.sum(axis=-1)
        return F.T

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
        sv = np.atleast_1d(as_finite_array(s, "s", ndim=(0, 1)))
        T = self._task_matrix(task_params, sv.shape[0])
        if not return_cov:
            return self._predict_forcing(sv, T)
        if np.all(T == T[:1]):
            mean, var = self._forcing_fixed(sv, T[0], return_cov=True)
            assert var is not None
            return mean, var
        x_in = np.broadcast_to(np.concatenate([sv[:, None], T], 1),
                               (self.n_dofs_, sv.shape[0], 1 + self.n_task_dims_))
        mean, cov = gmr(self._direct, x_in, True)
        assert cov is not None
        return mean[..., 0].T, cov[..., 0, 0].T

    def _predict_goal(self, T: FloatArray) -> FloatArray:
        out = np.empty((T.shape[0], self.n_dofs_))
        for i, Ti in enumerate(T):
            cw, cmu, _ = self._conditional(Ti)
            out[i] = np.einsum("bk,bk->b", cw, cmu[..., 1])  # g is right after s
        return out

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
        T = check_query_task(task_params, self.n_task_dims_)
        return self._predict_goal(T[None])[0]

    def conditional_gmms(self, task_params: Any) -> list[GMM]:
        """The conditional GMM ``p(s, F | T)`` of each DOF for fixed task parameters (Sect. 4.3).

        Parameters
        ----------
        task_params : array_like, shape (n_task_dims,)

        Returns
        -------
        list of GMM, one per DOF, over (s, F) (goal marginalized).
        """
        self._check_fitted()
        T = check_query_task(task_params, self.n_task_dims_)
        cw, cmu, cS = self._conditional(T)
        keep = np.array([0, cmu.shape[-1] - 1])
        return [GMM(cw[b] / cw[b].sum(), cmu[b][:, keep], cS[b][:, keep[:, None], keep])
                for b in range(self.n_dofs_)]

    def save(self, path: Any) -> None:
        """Save to a versioned, pickle-free ``.npz`` file (see :func:`tpdmp.load`)."""
        from .io import save_model

        save_model(self, path)
