r"""TP-GMM: task-parameterized GMM with time-driven GMR (Calinon 2016; PbDlib). Not a DMP.

Baseline of Pervez & Lee (2018) Sect. 6 ("three frames of reference ... one at the starting
point, one above the starting point with height equal to the desired height and one at the
ending point"; 4 components), specified in docs/method.rst §6.5.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from ..core import dmp, gmm
from ..core._errors import ModelFileError
from ..core._numerics import logsumexp
from ..core.validation import (
    FloatArray,
    as_finite_array,
    check_demos,
    check_finite_result,
    check_int,
    check_max_abs,
    check_positive,
    check_query_task,
    check_task_params,
    check_vector,
    task_bounds,
)
from ..estimators import _align, _infer
from ..estimators._state import (
    MAX_LEGACY_EM_WORK,
    Saveable,
    check_budget,
    check_covariances,
    data_shapes,
    dmp_state,
    new_estimator,
    read_data,
    restore_common,
    state_hook,
    take,
)
from ..estimators.base import (
    DemoChecks,
    check_state,
    demo_reproduction_errors,
    transactional,
)

FramesFn = Callable[[FloatArray, FloatArray, FloatArray], tuple[Any, Any]]


def obstacle_frames(
    task_params: FloatArray, start: FloatArray, goal: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """The three frames of the obstacle task (paper Sect. 6.1; docs/method.rst §6.5).

    Start ``(0, x0, y0)``, above the start at the desired height ``(0, x0, y0 + T)``, and end
    ``(0, xg, yg)``; all ``A_j = I``. The first entry of ``xi`` is time.

    Parameters
    ----------
    task_params : ndarray, shape (1,)
        Desired height ``T``.
    start, goal : ndarray, shape (2,)
        Planar start and goal ``(x, y)``.

    Returns
    -------
    A : ndarray, shape (3, 3, 3)
    b : ndarray, shape (3, 3)
    """
    T = np.atleast_1d(np.asarray(task_params, dtype=float))
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    if T.shape != (1,):
        raise ValueError(f"task_params must have 1 dimension for obstacle_frames, got {T.shape}")
    if start.shape != (2,) or goal.shape != (2,):
        raise ValueError(
            f"obstacle_frames needs 2 DOFs (x, y), got start {start.shape}, goal {goal.shape}"
        )
    b = np.array([
        [0.0, start[0], start[1]],
        [0.0, start[0], start[1] + T[0]],
        [0.0, goal[0], goal[1]],
    ])
    return np.broadcast_to(np.eye(3), (3, 3, 3)).copy(), b


def product_of_gaussians(
    means: FloatArray, covs: FloatArray
) -> tuple[FloatArray, FloatArray]:
    r"""Product of Gaussians over the first axis (precision form, Cholesky solves).

    ``Sigma = (sum_j Sigma_j^{-1})^{-1}``, ``mu = Sigma sum_j Sigma_j^{-1} mu_j``.

    Parameters
    ----------
    means : ndarray, shape (P, ..., D)
    covs : ndarray, shape (P, ..., D, D)

    Returns
    -------
    mean : ndarray, shape (..., D)
    cov : ndarray, shape (..., D, D)
    """
    means = np.asarray(means, dtype=float)
    covs = np.asarray(covs, dtype=float)
    D = means.shape[-1]
    eye = np.broadcast_to(np.eye(D), covs.shape)
    L = gmm.cholesky(covs, "frame covariance")
    prec = gmm.chol_solve(L, eye).sum(axis=0)  # sum_j Sigma_j^{-1}
    info = gmm.chol_solve(L, means[..., None])[..., 0].sum(axis=0)  # sum_j Sigma_j^{-1} mu_j
    Lp = gmm.cholesky(gmm.symmetrize(prec), "precision")
    cov = gmm.symmetrize(gmm.chol_solve(Lp, np.broadcast_to(np.eye(D), prec.shape)))
    mean = gmm.chol_solve(Lp, info[..., None])[..., 0]
    return mean, cov


def frame_gaussians(
    means: FloatArray, covs: FloatArray, A: FloatArray, b: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Map per-frame components to the global frame: ``A_j mu + b_j``, ``A_j Sigma A_j^T``.

    Parameters
    ----------
    means : ndarray, shape (P, K, D)
    covs : ndarray, shape (P, K, D, D)
    A : ndarray, shape (P, D, D)
    b : ndarray, shape (P, D)

    Returns
    -------
    means : ndarray, shape (P, K, D)
    covs : ndarray, shape (P, K, D, D)
    """
    mu = np.einsum("pde,pke->pkd", A, means) + b[:, None, :]
    S = np.einsum("pde,pkef,pgf->pkdg", A, covs, A)
    return mu, gmm.symmetrize(S)


class TPGMMState(NamedTuple):
    """State of an online TP-GMM rollout (see :meth:`TPGMM.step`); fields as ``DMPState``.

    Attributes
    ----------
    index : int
        Sample index ``j``.
    t : float
        Time ``j * dt``.
    x : ndarray, shape (n_dofs,)
        Position (the GMR output at ``t``).
    xd : ndarray, shape (n_dofs,)
        Backward-difference velocity (zero at ``j = 0``).
    start, goal : ndarray, shape (n_dofs,)
        Start and goal used to place the frames (``goal`` re-placed each step when goals are
        learned and none was given).
    duration, dt : float
        Movement duration and control period.
    fixed_goal : bool
        Whether ``goal`` stays as it is (given, or goals not learned).
    """

    index: int  # type: ignore[assignment]  # same field name as DMPState
    t: float
    x: FloatArray
    xd: FloatArray
    start: FloatArray
    goal: FloatArray
    duration: float
    dt: float
    fixed_goal: bool = True


class TPGMM(DemoChecks, Saveable):
    r"""Task-parameterized GMM with time-driven GMR (docs/method.rst §6.5; Calinon 2016).

    Data ``xi_t = (t, x_t)`` of every demo are seen from ``P`` frames ``{A_j, b_j}`` given by
    ``frames(T_o, start_o, goal_o)``: ``X^(j)_t = A_j^{-1} (xi_t - b_j)``. EM fits one shared
    mixing vector ``pi`` and per-frame Gaussians (in log space)::

        gamma_{t,k} ∝ pi_k prod_j N(X^(j)_t; mu^(j)_k, Sigma^(j)_k)
        pi_k = sum_t gamma_{t,k} / N,  mu^(j)_k = sum_t gamma X^(j)_t / sum_t gamma,
        Sigma^(j)_k = weighted scatter, then the eigenvalue floor eps

    initialized by equal time bins (PbDlib ``init_tensorGMM_timeBased``) and stopped after
    ``min_iter``..``max_iter`` iterations when the mean log-likelihood gain is below ``tol``.
    For new frames the components are the products of Gaussians

        Sigma_k = (sum_j (A_j Sigma^(j)_k A_j^T)^{-1})^{-1},
        mu_k = Sigma_k sum_j (A_j Sigma^(j)_k A_j^T)^{-1} (A_j mu^(j)_k + b_j)

    and the trajectory is the GMR ``E[x | t]``. It is the output itself (no DMP), so it may not
    start at the requested start and jumps when a frame moves during execution (§7.2).

    It shares with the DMP estimators (:class:`tpdmp.estimators.base.DemoChecks`) what means
    the same: the parameters, the goal choice, the reproduction check, the task distance and the
    arguments of ``generate`` (start, goal, duration, samples, time grid, task parameters and
    their range). Its own ``generate`` / ``step`` / ``initial_state`` do not share
    :class:`tpdmp.estimators.base.BaseTaskDMP`'s, because they mean something else: there is no
    phase ``s``, no forcing term and no transformation system to integrate. The position at
    ``t`` is the GMR of the frames' product at ``t`` (time-driven, the time rescaled to the
    demonstrated duration), the velocity a backward difference, and the state
    (:class:`TPGMMState`) carries no phase; so the base's rollout, its step kernel and its
    terminal correction do not apply.

    Parameters
    ----------
    n_components : int
        Components ``K`` (paper: 4 obstacle, 6 sweeping, 4 striking).
    frames : callable
        ``frames(task_params (n_task_dims,), start (n_dofs,), goal (n_dofs,)) -> (A, b)`` with
        ``A`` of shape (P, D, D) and ``b`` of shape (P, D), ``D = 1 + n_dofs`` (time first);
        default :func:`obstacle_frames`.
    eps : float
        Eigenvalue floor of every covariance.
    tol : float
        Tolerance on the mean log-likelihood gain.
    min_iter, max_iter : int
        EM iteration limits (PbDlib: 5 / 100).

    Attributes
    ----------
    weights_ : ndarray, shape (K,)
    means_ : ndarray, shape (P, K, D)
        Per-frame means.
    covariances_ : ndarray, shape (P, K, D, D)
        Per-frame covariances.
    log_likelihood_ : ndarray, shape (n_iter,)
        Mean log-likelihood before each M-step.
    goal_as_task_param_ : bool
        Whether the goal frame follows the task: placed at the goal affine in ``T`` (least
        squares over the demos, ``goal_coef_``) when no goal is given (``fit``'s
        ``goal_as_task_param``, as for every estimator).
    goal_coef_ : ndarray, shape (1 + n_task_dims, n_dofs)
        Intercept and slopes of that goal (learned goals only).
    """

    def __init__(
        self, n_components: int = 4, frames: FramesFn = obstacle_frames, eps: float = 1e-6,
        tol: float = 1e-5, min_iter: int = 5, max_iter: int = 100,
    ) -> None:
        self.n_components = n_components
        self.frames = frames
        self.eps = eps
        self.tol = tol
        self.min_iter = min_iter
        self.max_iter = max_iter

    # -- frames -----------------------------------------------------------------------------------
    def _frames(
        self, T: FloatArray, start: FloatArray, goal: FloatArray, D: int
    ) -> tuple[FloatArray, FloatArray]:
        try:
            out = self.frames(T, start, goal)
            A, b = out
        except (TypeError, ValueError) as exc:
            raise ValueError(f"frames(task_params, start, goal) failed: {exc}") from None
        A = as_finite_array(A, "frames(...)[0] (A)", ndim=3)
        b = as_finite_array(b, "frames(...)[1] (b)", ndim=2)
        P = A.shape[0]
        if A.shape != (P, D, D) or b.shape != (P, D):
            raise ValueError(
                f"frames must return A of shape (P, {D}, {D}) and b of shape (P, {D}), "
                f"got {A.shape} and {b.shape}"
            )
        if np.any(np.abs(np.linalg.det(A)) < 1e-12):
            raise ValueError("frames returned a singular A")
        return A, b

    # -- fitting ----------------------------------------------------------------------------------
    @transactional
    def fit(self, demos: Any, task_params: Any, times: Any = None, *, goals: Any = None,
            goal_as_task_param: bool | str = "auto", align: str | None = None) -> TPGMM:
        """Learn from demonstrations (transactional: if it raises, nothing changes).

        Parameters
        ----------
        demos : list of array_like, each shape (n_steps_o, n_dofs)
            At least two demonstrations (resampled to a common duration and length).
        task_params : array_like, shape (n_demos, n_task_dims)
            A task value may repeat: as in :meth:`tpdmp.BaseTaskDMP.fit`, the mixture is
            fitted to each group's mean motion (``groups_``, ``group_sd_``).
        times : list of array_like, each shape (n_steps_o,), optional
            Time stamps; default each demo spans one second.
        goals : array_like, shape (n_demos, n_dofs), optional
            Goal of each demonstration (placement of the goal frame); default its last sample.
        goal_as_task_param : {'auto', True, False}
            Place the goal frame, when no goal is given, at a goal learned from ``T`` (affine,
            least squares) or at the mean demonstrated goal; ``'auto'`` (default) learns it when
            the demos' goals differ by more than :data:`tpdmp.estimators.base.REPRODUCTION_TOL` of a DOF's
            range (:meth:`tpdmp.BaseTaskDMP.fit`).
        align : {None, 'dtw'}
            Temporal alignment of repeated recordings, as in :meth:`tpdmp.BaseTaskDMP.fit`
            (:mod:`tpdmp.estimators._align`); default None.

        Returns
        -------
        self

        Warns
        -----
        ReproductionWarning
            A demo is missed at its own task parameters by more than
            :data:`tpdmp.estimators.base.REPRODUCTION_TOL` of a DOF's range.
        """
        align = _align.check_align(align)
        demo_list, time_list = check_demos(demos, times)
        T = check_task_params(task_params, len(demo_list), repeats=True)
        t, X, duration = dmp.resample_demos(demo_list, time_list)
        G = None
        if goals is not None:
            G = check_max_abs(as_finite_array(goals, "goals", ndim=2), "goals")
            if G.shape != (X.shape[0], X.shape[2]):
                raise ValueError(f"goals must have shape {(X.shape[0], X.shape[2])}, got {G.shape}")
        groups = _align.aligned_groups(self, X, T, G, align)
        self._fit_resampled(groups.positions, groups.task_params, duration, groups.goals,
                            goal_as_task_param)
        self.groups_, self.group_sd_ = groups.labels, groups.sd
        self._check_reproduction()
        return self

    def _fit_resampled(
        self, X: FloatArray, T: FloatArray, duration: float, goals: FloatArray | None,
        goal_as_task_param: bool | str = False,
    ) -> TPGMM:
        """Fit on demos resampled to ``linspace(0, duration, n)`` (validated), X (M, n, B)."""
        t, K, eps, tol, min_iter, max_iter = self._set_data(X, T, duration, goals,
                                                            goal_as_task_param)
        M = X.shape[0]
        w, mu, S, trace = fit_tpgmm_em(self.frame_data_, np.tile(t, M), K, eps, tol, min_iter,
                                       max_iter)
        self._set_mixture(w, mu, S, np.array(trace))
        return self

    def _set_mixture(self, w: FloatArray, mu: FloatArray, S: FloatArray, trace: FloatArray,
                     ) -> None:
        self.weights_, self.means_, self.covariances_ = w, mu, S
        self.log_likelihood_ = trace
        self.n_iter_ = len(trace)
        self._cache: tuple[bytes, gmm.ConditionalTerms] | None = None
        if not (np.all(np.isfinite(mu)) and np.all(np.isfinite(S)) and np.all(np.isfinite(w))):
            raise ValueError("TPGMM.fit produced non-finite parameters; check eps and the data")

    def _set_data(self, X: FloatArray, T: FloatArray, duration: float, goals: FloatArray | None,
                  goal_as_task_param: bool | str = False,
                  ) -> tuple[FloatArray, int, float, float, int, int]:
        """Everything of a fit before EM: the checked hyper-parameters (returned with the
        time grid), the data, the frames of every demo and the data in them."""
        K = check_int(self.n_components, "n_components")
        eps = check_positive(self.eps, "eps")
        tol = check_positive(self.tol, "tol", strict=False)
        min_iter = check_int(self.min_iter, "min_iter", minimum=1)
        max_iter = check_int(self.max_iter, "max_iter", minimum=min_iter)
        if not callable(self.frames):
            raise ValueError(f"frames must be a callable, got {self.frames!r}")
        t = np.linspace(0.0, 1.0, X.shape[1]) * duration
        M, n, n_dofs = X.shape
        if K > n:
            raise ValueError(f"n_components ({K}) exceeds the samples per demo ({n})")
        D = 1 + n_dofs
        self.n_demos_, self.n_steps_, self.n_dofs_ = M, n, n_dofs
        self.n_task_dims_ = T.shape[1]
        self.duration_, self.times_, self.positions_, self.task_params_ = duration, t, X, T
        self.starts_ = X[:, 0].copy()
        self.goals_ = X[:, -1].copy() if goals is None else np.array(goals, dtype=float)
        self.task_bounds_ = task_bounds(T)
        self.start_, self.goal_ = self.starts_.mean(axis=0), self.goals_.mean(axis=0)
        self.goal_as_task_param_ = self._goal_choice(goal_as_task_param)
        self.learns_goal_ = self.goal_as_task_param_
        if self.learns_goal_:
            design = np.hstack([np.ones((M, 1)), T])
            self.goal_coef_ = np.linalg.lstsq(design, self.goals_, rcond=None)[0]
        frames = [self._frames(T[o], self.starts_[o], self.goals_[o], D) for o in range(M)]
        P = frames[0][0].shape[0]
        if any(f[0].shape[0] != P for f in frames):
            raise ValueError("frames must return the same number of frames for every demo")
        self.n_frames_ = P
        # data in every frame: Xf (P, N, D), demo-major
        Xf = np.empty((P, M * n, D))
        for o, (A, b) in enumerate(frames):
            xi = np.column_stack([t, X[o]])  # (n, D)
            for j in range(P):
                Xf[j, o * n:(o + 1) * n] = np.linalg.solve(A[j], (xi - b[j]).T).T
        self.frame_data_ = Xf
        return t, K, eps, tol, min_iter, max_iter

    def _reproduction_hint(self, err: float, o: int, b: int) -> str:
        return ("TPGMM does not fit these demonstrations closer; try more components "
                "(n_components) or another estimator (tpdmp.TPDMP reproduces its demos)")

    def reproduction_errors(self) -> FloatArray:
        """How far the model is from its own demonstrations at their own task parameters.

        Returns
        -------
        errors : ndarray, shape (n_demos, n_dofs)
            ``max_t |x(t) - x_demo(t)|`` per demo and DOF, each demo generated at its own task
            parameters with its own start and goal frames (with repeated task values a row per
            group, against its mean motion; the recordings' spread is ``group_sd_``).
        """
        self._check_fitted()
        return demo_reproduction_errors(self)

    # -- model files (tpdmp.io frames them; save: tpdmp.estimators._state.Saveable) -------------------------
    def _get_state(self) -> tuple[dict[str, Any], dict[str, np.ndarray], dict[str, Any]]:
        """Parameters, arrays and metadata of a model file: the data and the mixture
        (``fit.weights_``, ``fit.means_``, ``fit.covariances_``, ``fit.log_likelihood_``).
        Only the default frames (:func:`obstacle_frames`) can be saved: others are code.
        """
        self._check_fitted()
        if self.frames is not obstacle_frames:
            raise ValueError("only a TPGMM with the default frames (obstacle_frames) can be "
                             "saved; custom frame functions are code, not data")
        params, arrays, meta = dmp_state(self)
        params["frames"] = "obstacle"
        for name in ("weights_", "means_", "covariances_", "log_likelihood_"):
            arrays["fit." + name] = np.asarray(getattr(self, name), dtype=float)
        return params, arrays, meta

    @classmethod
    @state_hook
    def _from_state(cls, params: Any, arrays: Any, meta: dict[str, Any]) -> TPGMM:
        """A new, validated model from :meth:`_get_state`'s output. Format 2 (data only)
        re-runs EM: refused above :data:`tpdmp.estimators._state.MAX_LEGACY_EM_WORK`.
        """
        model, fitted = new_estimator(cls, params, meta,
                                      callables={"frames": ("obstacle", obstacle_frames)})
        M, n, B = fitted["n_demos_"], fitted["n_steps_"], fitted["n_dofs_"]
        check_budget(data_shapes(fitted))
        if meta["version"] < 3:
            work = check_int(model.max_iter, "max_iter") * M * n * (B + 1) ** 2 * 3 * \
                check_int(model.n_components, "n_components")
            if work > MAX_LEGACY_EM_WORK:
                raise ModelFileError(f"this format-2 TPGMM file re-runs EM on load ({work:.3g} "
                                     f"operations, more than {MAX_LEGACY_EM_WORK:.3g}): load it "
                                     "with the tpdmp that wrote it and save it again")
        X, T, G = read_data(arrays, fitted)
        if meta["version"] < 3:
            return restore_common(model._fit_resampled(X, T, float(fitted["duration_"]), G,
                                                       fitted["goal_as_task_param_"]),
                                  meta, fitted)
        t, K, eps, _, min_iter, max_iter = model._set_data(X, T, float(fitted["duration_"]), G,
                                                           fitted["goal_as_task_param_"])
        P, D = model.n_frames_, B + 1
        w = take(arrays, "fit.weights_", (K,))
        mu = take(arrays, "fit.means_", (P, K, D))
        S = take(arrays, "fit.covariances_", (P, K, D, D))
        n_iter = arrays["fit.log_likelihood_"].shape[0] if "fit.log_likelihood_" in arrays else 0
        trace = take(arrays, "fit.log_likelihood_", (n_iter,))
        if not 1 <= n_iter <= max_iter:
            raise ModelFileError(f"fit.log_likelihood_ must have 1 to max_iter = {max_iter} "
                                 "entries")
        if np.any(w < 0) or abs(float(np.sum(w)) - 1.0) > 1e-9:
            raise ModelFileError("fit.weights_ are not probabilities")
        check_covariances(S, "fit.covariances_")
        lo, hi = model.frame_data_.min(axis=1), model.frame_data_.max(axis=1)  # (P, D)
        tol = 1e-9 * (hi - lo + np.abs(hi) + np.abs(lo))
        if np.any(mu < (lo - tol)[:, None]) or np.any(mu > (hi + tol)[:, None]):
            raise ModelFileError("fit.means_ are not weighted means of the data in the frames "
                                 "(the file is corrupted or was edited)")
        # EM stopped right after the E-step of its last trace entry (or, at max_iter, after one
        # more M-step, which does not lower it): the mixture must explain the saved data so
        lj = tpgmm_log_joint(model.frame_data_, w, mu, S)
        ll, last = float(logsumexp(lj, axis=1).mean()), float(trace[-1])
        ok = (abs(ll - last) <= 1e-9 * (1 + abs(last)) if n_iter < max_iter
              else ll >= last - 1e-3 * (1 + abs(last)))
        if not ok:
            raise ModelFileError("fit.weights_ / means_ / covariances_ do not give the saved "
                                 "log-likelihood on the saved demonstrations (the file is "
                                 "corrupted or was edited)")
        model._set_mixture(w, mu, S, trace)
        return restore_common(model, meta, fitted, arrays)

    def _check_fitted(self) -> None:
        if not hasattr(self, "weights_"):
            raise ValueError(f"this {type(self).__name__} is not fitted; call fit() first")

    # -- reproduction -----------------------------------------------------------------------------
    def gmm_for(self, task_params: Any, start: Any = None, goal: Any = None) -> gmm.GMM:
        """The global GMM over ``(t, x)`` for new task parameters (product over frames).

        Parameters
        ----------
        task_params : array_like, shape (n_task_dims,)
        start, goal : array_like, shape (n_dofs,), optional
            Default: the mean demonstrated start / goal.

        Returns
        -------
        GMM
            ``n_components`` Gaussians over ``D = 1 + n_dofs`` dims (time first).
        """
        self._check_fitted()
        T = self._check_task_range(check_query_task(task_params, self.n_task_dims_))
        x0 = self.start_ if start is None else check_vector(start, self.n_dofs_, "start")
        g = self._goal_of(T) if goal is None else check_vector(goal, self.n_dofs_, "goal")
        mu, S = self._product(T, x0, g)
        return gmm.GMM(self.weights_, mu, S)

    def _goal_of(self, T: FloatArray) -> FloatArray:
        """The goal (n_dofs,) of the goal frame for ``T`` (n_task_dims,) when none is given."""
        if not self.learns_goal_:
            return np.asarray(self.goal_)
        return check_finite_result(self.goal_coef_[0] + T @ self.goal_coef_[1:],
                                   "the predicted goal")

    def _predict_goal(self, T: FloatArray) -> FloatArray:
        """Goal for every row of ``T`` (n, n_task_dims) -> (n, n_dofs) (as the DMP estimators)."""
        return np.array([self._goal_of(row) for row in T])

    def _product(
        self, T: FloatArray, start: FloatArray, goal: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        A, b = self._frames(T, start, goal, 1 + self.n_dofs_)
        if A.shape[0] != self.n_frames_:
            raise ValueError(
                f"frames returned {A.shape[0]} frames, the model was fitted with {self.n_frames_}"
            )
        mu, S = frame_gaussians(self.means_, self.covariances_, A, b)
        return product_of_gaussians(mu, S)

    def _terms(self, T: FloatArray, start: FloatArray, goal: FloatArray) -> gmm.ConditionalTerms:
        key = np.concatenate([T, start, goal]).tobytes()
        cache = self._cache  # read once: another thread may replace it
        if cache is not None and cache[0] == key:
            return cache[1]
        mu, S = self._product(T, start, goal)
        D = 1 + self.n_dofs_
        terms = gmm.conditional_terms(self.weights_, mu, S, [0], list(range(1, D)))
        self._cache = (key, terms)
        return terms

    def _gmr(self, terms: gmm.ConditionalTerms, t_model: FloatArray) -> FloatArray:
        return gmm.gmr(terms, np.asarray(t_model, dtype=float)[:, None], return_cov=False)[0]

    def generate(
        self, task_params: Any, start: Any = None, goal: Any = None, duration: Any = None,
        n_steps: Any = None, return_velocities: bool = False, t_end: Any = None,
    ) -> tuple[FloatArray, ...]:
        """Reproduce for new task parameters by time-driven GMR.

        Parameters
        ----------
        task_params : array_like or callable
            Shape (n_task_dims,) fixed, (n_steps, n_task_dims) per sample, or a callable
            ``t -> (n_task_dims,)``. As for the DMP estimators, the value at the start of each
            sample interval is used for the sample at its end (sample 0 uses the first value);
            when it changes the frames move and the output may jump.
        start, goal : array_like, shape (n_dofs,), optional
            Frame placement; default the mean demonstrated start, and the goal learned from
            ``T`` (``goal_as_task_param_``) or else the mean demonstrated goal.
        duration : float, optional
            Duration; the GMR time input is rescaled to the demonstrated duration.
        n_steps : int, optional
            Number of samples; default the demonstrated one.
        return_velocities : bool
            Also return backward-difference velocities (zero at the first sample, as
            :meth:`step`).
        t_end : float, optional
            End time, ``>= duration`` (default ``duration``), as for the DMP estimators: samples
            past the duration continue at the same spacing and hold the GMR output at the end of
            the demonstrated time (its regression is not extrapolated in time).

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
        Tq = np.vstack([T[:1], T[:-1]])  # sample j uses the value of interval j - 1
        self._warn_extrapolation(Tq)
        t_model = np.minimum(t, tau) * (self.duration_ / tau)
        x = np.empty((n, self.n_dofs_))
        uniq, inv = np.unique(Tq, axis=0, return_inverse=True)
        inv = np.asarray(inv).reshape(-1)
        for u in range(uniq.shape[0]):
            sel = inv == u
            gu = self._goal_of(uniq[u]) if g is None else g
            x[sel] = self._gmr(self._terms(uniq[u], x0, gu), t_model[sel])
        check_finite_result(x, "the generated trajectory")
        if not return_velocities:
            return t, x
        xd = np.vstack([np.zeros((1, self.n_dofs_)), np.diff(x, axis=0) / dt])
        return t, x, xd

    def infer_task(
        self, times: Any, positions: Any, *, duration: Any = None, goal: Any = None,
        widen: Any = _infer.WIDEN, uncertainty: str = "calibrated", start: Any = None,
    ) -> _infer.TaskEstimate:
        """The task parameters of a motion in progress, from its first part.

        As :meth:`tpdmp.BaseTaskDMP.infer_task`, on TP-GMM's own motion: for a candidate ``T``
        the frames are placed at ``start`` and at the goal (given, learned from ``T`` or the
        mean demonstrated one) and the motion is the regression ``E[x | t]`` read at the
        observed times, exactly :meth:`generate`'s output there. That output need not pass
        through its start frame: the mismatch counts in the residual, and a motion generated
        from a known start frame is explained best with that ``start``.

        Parameters
        ----------
        times : array_like, shape (n,)
        positions : array_like, shape (n, n_dofs)
        duration, goal, widen, uncertainty :
            As in :meth:`tpdmp.BaseTaskDMP.infer_task`.
        start : array_like, shape (n_dofs,), optional
            The start frame's position; default the first observed position.

        Returns
        -------
        TaskEstimate
        """
        self._check_fitted()
        x0 = None if start is None else check_vector(start, self.n_dofs_, "start")

        def frame(tau: float) -> tuple[FloatArray, _infer.Frame]:
            g = None if goal is None else check_vector(goal, self.n_dofs_, "goal")
            u, Y = _infer.check_observation(times, positions, self.n_dofs_, tau)
            return u, _infer.Frame(self, Y, g, x0)

        return _infer.infer_task(self, times, positions, duration=duration, goal=goal,
                                 widen=widen, uncertainty=uncertainty, frame=frame,
                                 direct=self._prefix)

    def _prefix(self, T: FloatArray, X0: FloatArray, goals: FloatArray, u: FloatArray,
                tau: float) -> FloatArray:
        """Motions (G, n, n_dofs) of the candidates ``T`` (G, D) from the frames at ``X0`` and
        ``goals`` (G, n_dofs) at the times ``u`` (n,) of a motion of duration ``tau``."""
        t_model = np.minimum(u, tau) * (self.duration_ / tau)
        return np.array([self._gmr(self._terms(Ti, x0, g), t_model)
                         for Ti, x0, g in zip(T, X0, goals, strict=True)])

    def initial_state(
        self, start: Any = None, goal: Any = None, duration: Any = None, n_steps: Any = None,
        task_params: Any = None,
    ) -> TPGMMState:
        """State at ``t = 0`` for online execution with :meth:`step`.

        Parameters
        ----------
        start, goal, duration, n_steps :
            As in :meth:`generate`.
        task_params : array_like, shape (n_task_dims,), optional
            If given, ``x`` is the GMR output at ``t = 0`` for these task parameters (the first
            sample of :meth:`generate`); otherwise ``x`` is ``start``.

        Returns
        -------
        TPGMMState
        """
        self._check_fitted()
        x0, g, tau, n = self._resolve(start, goal, duration, n_steps)
        dt, _ = dmp.check_times_grid(tau, n)
        x = x0.copy()
        fixed = g is not None or not self.learns_goal_
        if task_params is not None:
            T = self._check_task_range(check_query_task(task_params, self.n_task_dims_))
            g = self._goal_of(T) if g is None else g
            x = check_finite_result(self._gmr(self._terms(T, x0, g), np.zeros(1))[0],
                                    "the initial GMR output")
        g = self.goal_ if g is None else g
        # copies: editing the state must never edit the model (its start_ / goal_)
        return TPGMMState(0, 0.0, x, np.zeros(self.n_dofs_), x0.copy(), np.array(g, dtype=float),
                          tau, dt, fixed)

    def step(self, state: TPGMMState, task_params: Any) -> TPGMMState:
        """Advance one control period: ``x_{j+1} = E[x | t_{j+1}]`` for the current frames
        (after the duration ``E[x | tau]``: the output holds, as in :meth:`generate`).

        Parameters
        ----------
        state : TPGMMState
        task_params : array_like, shape (n_task_dims,)

        Returns
        -------
        TPGMMState
        """
        self._check_fitted()
        check_state(state, self.n_dofs_)
        T = self._check_task_range(check_query_task(task_params, self.n_task_dims_))
        t1 = (state.index + 1) * state.dt
        goal = state.goal if state.fixed_goal else self._goal_of(T)
        x = self._gmr(self._terms(T, state.start, goal),
                      np.array([min(t1, state.duration) * self.duration_ / state.duration]))[0]
        check_finite_result(x, "the state after this step")
        return state._replace(index=state.index + 1, t=t1, x=x, xd=(x - state.x) / state.dt,
                              goal=goal)


def init_time_bins(
    Xf: FloatArray, t: FloatArray, n_components: int, eps: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Time-based initialization (as PbDlib ``init_tensorGMM_timeBased``, eigen floor ``eps``).

    The time range is split into ``K`` equal bins; each component gets the mean and unbiased
    covariance (per frame) of the samples in its bin, and the weight ``n_k / N``.

    Parameters
    ----------
    Xf : ndarray, shape (P, N, D)
        Data in every frame.
    t : ndarray, shape (N,)
        Time of every sample.
    n_components : int
    eps : float

    Returns
    -------
    weights (K,), means (P, K, D), covariances (P, K, D, D)
    """
    edges = np.linspace(t.min(), t.max(), n_components + 1)
    lab = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, n_components - 1)
    P, _, D = Xf.shape
    w = np.empty(n_components)
    mu = np.empty((P, n_components, D))
    S = np.empty((P, n_components, D, D))
    for k in range(n_components):
        sel = lab == k
        nk = int(sel.sum())
        if nk == 0:
            raise ValueError(f"time bin {k} is empty; use fewer n_components")
        w[k] = nk / t.shape[0]
        Z = Xf[:, sel]
        mu[:, k] = Z.mean(axis=1)
        diff = Z - mu[:, k, None]
        S[:, k] = np.einsum("pnd,pne->pde", diff, diff) / max(nk - 1, 1)
    return w, mu, gmm.eigen_floor(S, eps)


def tpgmm_log_joint(
    Xf: FloatArray, weights: FloatArray, means: FloatArray, covs: FloatArray
) -> FloatArray:
    """Log joint of sample and component, ``log pi_k + sum_j log N(X^(j)_t; mu^(j)_k, Sigma^(j)_k)``.

    Parameters
    ----------
    Xf : ndarray, shape (P, N, D)
        Data in every frame.
    weights : ndarray, shape (K,)
    means : ndarray, shape (P, K, D)
    covs : ndarray, shape (P, K, D, D)

    Returns
    -------
    log_joint : ndarray, shape (N, K)
    """
    lp = gmm.log_gaussian(Xf, means, gmm.cholesky(covs))  # (P, N, K)
    return lp.sum(axis=0) + np.log(weights)


def fit_tpgmm_em(
    Xf: FloatArray, t: FloatArray, n_components: int, eps: float = 1e-6, tol: float = 1e-5,
    min_iter: int = 5, max_iter: int = 100,
) -> tuple[FloatArray, FloatArray, FloatArray, list[float]]:
    """EM of a TP-GMM (shared ``pi``, per-frame ``mu``/``Sigma``) in log space (§6.5).

    The E-step multiplies the frames' likelihoods; the M-step is the GMM one
    (:func:`tpdmp.core.gmm.m_step`) in every frame with the shared responsibilities; the loop is
    :func:`tpdmp.core.gmm.em_loop`.

    Parameters
    ----------
    Xf : ndarray, shape (P, N, D)
        Data in every frame.
    t : ndarray, shape (N,)
        Sample times (for the initialization).
    n_components : int
    eps : float
        Eigenvalue floor after initialization and every M-step.
    tol, min_iter, max_iter :
        Stop after ``min_iter`` iterations once the mean log-likelihood gain is below ``tol``,
        at most ``max_iter`` iterations.

    Returns
    -------
    weights (K,), means (P, K, D), covariances (P, K, D, D), log_likelihood trace (list)
    """
    P = Xf.shape[0]

    def e_step(p: tuple[FloatArray, ...], active: Any, trace: Any) -> tuple[Any, float]:
        """The log joint at ``p`` and its mean log-likelihood."""
        lj = tpgmm_log_joint(Xf, *p)
        norm = logsumexp(lj, axis=1, keepdims=True)
        return (lj, norm), float(norm.mean())

    def m_step(p: tuple[FloatArray, ...], stats: Any, active: Any) -> tuple[FloatArray, ...]:
        """The GMM M-step in every frame with the shared responsibilities."""
        lj, norm = stats
        resp = np.exp(lj - norm)  # (N, K), shared by the frames
        w_p, mu, S = gmm.m_step(Xf, np.broadcast_to(resp, (P,) + resp.shape), eps, p[1], p[2])
        return w_p[0], mu, S

    # as fit_em: the first stop is tested after min_iter gains, at iteration min_iter + 1
    run = gmm.em_loop(init_time_bins(Xf, t, n_components, eps), e_step, m_step,
                      gmm.log_likelihood_gain, tol, min_iter + 1, max_iter)
    w, mu, S = run.params
    return w, mu, S, run.log_likelihood
