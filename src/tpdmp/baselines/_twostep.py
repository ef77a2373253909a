r"""Common machinery of the two-step ("2S") DMP baselines (docs/method.rst §6.1).

Step 1 fits, for every demonstration ``o`` and DOF ``j``, the weights ``omega_{o,j}`` of a
normalized-RBF forcing term (paper Sect. 6.1; docs/method.rst §1.1, §6.1)::

    F_j(s) = Phi(s)^T omega_j,   Phi_i(s) = psi_i(s) / sum_l psi_l(s),
    psi_i(s) = exp(-h_i (s - c_i)^2)

with centres equally spaced in time, ``c_i = exp(-alpha_s (i-1)/(K_bf-1))``, widths
``h_i = 4 ln 2 / (c_i - c_{i+1})^2`` (neighbours cross at 0.5, ``h_K = h_{K-1}``), and weights
minimizing ``J = sum_t (F_tar(s_t) - Phi(s_t)^T omega)^2`` by least squares with the tiny ridge
``1e-8 tr(Phi^T Phi) / K_bf``. The per-demo parameter vector is
``theta_o = (omega_{o,1}, ..., omega_{o,n_dofs}[, g_o])``; the goals ``g_o`` are appended when
they are learned (``fit(..., goal_as_task_param=True)``, or the default ``'auto'`` where they
differ; striking task, paper Sect. 6.2.2: "goal positions predicted in the first step along
with the DMP parameters").

Step 2 learns a regressor ``T -> theta`` (subclasses: LWR, GP, linear). Reproduction runs the DMP
of :class:`tpdmp.estimators.base.BaseTaskDMP` with ``F(s, T) = Phi(s)^T omega(T)`` and, with
learned goals, the goal ``g(T)``. When ``T`` changes during execution, ``theta`` is
recomputed immediately (docs/method.rst §6.2, §7.2); the DMP state stays continuous.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core import dmp
from ..core._errors import ModelFileError
from ..core._numerics import FLOOR
from ..core.validation import FloatArray, as_finite_array, check_finite_result, check_int
from ..estimators._state import (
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

WEIGHT_FITS = ("ls", "lwr")


def fit_demo_weights(
    s: FloatArray, forcing: FloatArray, centers: FloatArray, widths: FloatArray,
    method: str = "ls", ridge: float = 1e-8,
) -> FloatArray:
    """Step 1: RBF weights of every demonstration and DOF (docs/method.rst §6.1).

    Parameters
    ----------
    s : ndarray, shape (n_steps,)
        Phase at the samples (shared by all demos).
    forcing : ndarray, shape (n_demos, n_steps, n_dofs)
        Forcing targets ``F_tar``.
    centers, widths : ndarray, shape (n_basis,)
        From :func:`tpdmp.core.dmp.rbf_centers_widths`.
    method : {'ls', 'lwr'}
        ``'ls'``: global least squares on ``J`` with a tiny ridge (default, the paper's ``J``);
        ``'lwr'``: per-kernel locally weighted means ``omega_i = sum_t psi_i F / sum_t psi_i``
        (the paper's "weighted least squares" wording).
    ridge : float
        Relative ridge of the least-squares fit.

    Returns
    -------
    weights : ndarray, shape (n_demos, n_dofs, n_basis)
    """
    if method not in WEIGHT_FITS:
        raise ValueError(f"weight_fit must be one of {WEIGHT_FITS}, got {method!r}")
    M, n, n_dofs = forcing.shape
    Fm = np.moveaxis(forcing, 1, 0).reshape(n, M * n_dofs)  # (n, M * n_dofs)
    if method == "ls":
        Phi = dmp.rbf_features(s, centers, widths)
        W = dmp.fit_rbf_weights(Phi, Fm, ridge)  # (n_basis, M * n_dofs)
    else:
        psi = np.exp(-widths * (s[:, None] - centers) ** 2)  # (n, n_basis)
        W = (psi.T @ Fm) / np.maximum(psi.sum(axis=0), FLOOR)[:, None]
    return np.moveaxis(W.reshape(-1, M, n_dofs), 0, -1)


class TwoStepDMP(BaseTaskDMP):
    """Base class of the two-step baselines: per-demo RBF weights, then a regressor ``T -> theta``.

    Subclasses implement ``_fit_regressor(T, Theta)`` and ``_predict_theta(T) -> Theta`` with
    ``T`` of shape (n, n_task_dims) and ``Theta`` of shape (n, n_params); ``output_groups_``
    lists the column slices of ``Theta`` belonging to one DOF's weights (and, last, the goals),
    for regressors that share hyper-parameters within a group.

    Parameters
    ----------
    n_basis : int
        RBF basis functions per DOF (``K_bf``: 10 obstacle, 60 sweeping, 100 striking).
    predict_goal : bool or None
        Deprecated (removed in the next release): use ``fit(..., goal_as_task_param=...)``,
        the keyword of every estimator (default ``'auto'``). True / False are that keyword's
        True / False: append the demo goals to ``theta`` and predict the goal from ``T``, or not.
    weight_fit : {'ls', 'lwr'}
        Step-1 weight estimator, see :func:`fit_demo_weights`.
    alpha_s, k, d, gating, smoothing :
        DMP constants and the demonstrations' smoothing, see :class:`tpdmp.estimators.base.BaseTaskDMP`.

    Attributes
    ----------
    centers_, widths_ : ndarray, shape (n_basis,)
        RBF centres and widths in phase.
    demo_weights_ : ndarray, shape (n_demos, n_dofs, n_basis)
        Step-1 weights ``omega_o``.
    demo_params_ : ndarray, shape (n_demos, n_params)
        ``theta_o``: flattened weights (DOF-major) and, with learned goals, the goals.
    """

    def __init__(
        self, n_basis: int = 10, predict_goal: bool | None = None, weight_fit: str = "ls",
        alpha_s: float = dmp.ALPHA_S_DEFAULT, k: float = dmp.K_DEFAULT,
        d: float | None = None, gating: bool = False,
        smoothing: str | None = "auto",
    ) -> None:
        super().__init__(alpha_s=alpha_s, k=k, d=d, gating=gating, smoothing=smoothing)
        self.n_basis = n_basis
        self.predict_goal = predict_goal
        self.weight_fit = weight_fit

    # -- fitting ----------------------------------------------------------------------------------
    def _fit_forcing(self) -> None:
        self._set_demo_weights(None)
        self._fit_regressor(self.task_params_, self.demo_params_)

    def _set_demo_weights(self, W: FloatArray | None) -> None:
        """Step 1: the per-demo weights (fitted if ``W`` is None) and everything derived."""
        n_basis = check_int(self.n_basis, "n_basis", minimum=2)
        if self.weight_fit not in WEIGHT_FITS:
            raise ValueError(f"weight_fit must be one of {WEIGHT_FITS}, got {self.weight_fit!r}")
        self._check_hyperparameters()
        self.centers_, self.widths_ = dmp.rbf_centers_widths(n_basis, self.alpha_s)
        if W is None:
            W = fit_demo_weights(self.s_, self.forcing_targets_, self.centers_, self.widths_,
                                 self.weight_fit)
        self.demo_weights_ = W
        M, n_dofs = W.shape[0], W.shape[1]
        parts = [W.reshape(M, n_dofs * n_basis)]
        groups = [slice(j * n_basis, (j + 1) * n_basis) for j in range(n_dofs)]
        if self.goal_as_task_param_:
            parts.append(self.goals_)
            groups.append(slice(n_dofs * n_basis, n_dofs * (n_basis + 1)))
        self.demo_params_ = np.hstack(parts)
        self.output_groups_ = groups
        self.learns_goal_ = bool(self.goal_as_task_param_)
        self._cache: tuple[bytes, FloatArray] | None = None

    # -- model files (tpdmp.io frames them) -------------------------------------------------------
    #: metadata keys of the subclass's state besides :data:`tpdmp.estimators._state.COMMON_META`
    _STATE_META: tuple[str, ...] = ()

    def _get_state(self) -> tuple[dict[str, Any], dict[str, np.ndarray], dict[str, Any]]:
        """Parameters, arrays and metadata of a model file: the data, the step-1 weights
        (``fit.demo_weights_``) and the regressor (:meth:`_regressor_state`).
        """
        params, arrays, meta = dmp_state(self)
        arrays["fit.demo_weights_"] = np.asarray(self.demo_weights_, dtype=float)
        reg, own = self._regressor_state()
        arrays.update({"fit." + k: v for k, v in reg.items()})
        meta.update(own)
        return params, arrays, meta

    @classmethod
    @state_hook
    def _from_state(cls, params: Any, arrays: Any, meta: dict[str, Any]) -> Any:
        """A new, validated model from :meth:`_get_state`'s output; a format-2 file (data and
        hyper-parameters only) re-runs the deterministic fit without ML-II.
        """
        model, fitted = new_estimator(cls, params, meta, cls._STATE_META)
        n_basis = check_int(model.n_basis, "n_basis", minimum=2)
        M, B = fitted["n_demos_"], fitted["n_dofs_"]
        shapes = data_shapes(fitted)
        if meta["version"] >= 3:
            shapes["fit.demo_weights_"] = (M, B, n_basis)
        check_budget(shapes)
        X, T, G = read_data(arrays, fitted)
        model._set_training_data(X, T, float(fitted["duration_"]), G)
        if meta["version"] < 3:
            model._legacy_fit(meta)
        else:
            W = take(arrays, "fit.demo_weights_", (M, B, n_basis))
            model._check_demo_weights(W)
            model._set_demo_weights(W)
            model._restore_regressor(arrays, meta)
        model._check_fit_result()
        return restore_common(model, meta, fitted, arrays)

    def _legacy_fit(self, meta: dict[str, Any]) -> None:
        """Format 2: the fit from the saved data (linear in their size for every two-step
        baseline; GPR2S restores its saved hyper-parameters instead of running ML-II)."""
        self._fit_forcing()

    def _check_demo_weights(self, W: FloatArray) -> None:
        """Saved step-1 weights against the demonstrations, by the condition their fit solves
        (checked, not solved again; linear in the data): ``'lwr'`` weights are the weighted
        means ``sum_t psi F / sum_t psi``; ``'ls'`` ones satisfy the normal equations
        ``(Phi^T Phi + lam I) w = Phi^T F`` to the rounding of a backward-stable solve."""
        F = self.forcing_targets_  # (M, n, B)
        M, n, B = F.shape
        Fm = np.moveaxis(F, 1, 0).reshape(n, M * B)
        Wm = np.moveaxis(W, -1, 0).reshape(W.shape[-1], M * B)  # (n_basis, M * B)
        centers, widths = dmp.rbf_centers_widths(W.shape[-1], self.alpha_s)
        if self.weight_fit == "lwr":
            psi = np.exp(-widths * (self.s_[:, None] - centers) ** 2)
            total = np.maximum(psi.sum(axis=0), FLOOR)[:, None]
            resid = Wm * total - psi.T @ Fm
            scale = psi.T @ np.abs(Fm)
        else:
            Phi = dmp.rbf_features(self.s_, centers, widths)
            G = Phi.T @ Phi
            lam = 1e-8 * np.trace(G) / G.shape[0]
            rhs = Phi.T @ Fm
            resid = G @ Wm + lam * Wm - rhs
            scale = np.abs(G) @ np.abs(Wm) + lam * np.abs(Wm) + np.abs(rhs)
        if not np.all(np.abs(resid) <= 1e-8 * scale.max(axis=0) + 1e-300):
            raise ModelFileError("fit.demo_weights_ are not the weights fit gives for the saved "
                                 "demonstrations (the file is corrupted or was edited)")

    def _regressor_state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Step 2 in a model file: arrays (saved as ``fit.<name>``) and metadata."""
        raise NotImplementedError  # pragma: no cover - every subclass saves its regressor

    def _restore_regressor(self, arrays: Any, meta: dict[str, Any]) -> None:
        """Step 2 from a model file, validated (after :meth:`_set_demo_weights`)."""
        raise NotImplementedError  # pragma: no cover

    def _check_hyperparameters(self) -> None:
        """Validate subclass hyper-parameters (called at the start of ``fit``)."""

    def _fit_regressor(self, T: FloatArray, Theta: FloatArray) -> None:  # pragma: no cover
        raise NotImplementedError

    def _predict_theta(self, T: FloatArray) -> FloatArray:  # pragma: no cover
        raise NotImplementedError

    # -- step 2 evaluation ------------------------------------------------------------------------
    def _theta_one(self, T: FloatArray) -> FloatArray:
        """``theta`` for one task vector, cached for the last one seen (cheap online ``step``)."""
        key = np.ascontiguousarray(T, dtype=float).tobytes()
        cache = self._cache  # read once: another thread may replace it
        if cache is not None and cache[0] == key:
            return cache[1]
        theta = self._predict_theta(np.asarray(T, dtype=float)[None, :])[0]
        self._cache = (key, theta)
        return theta

    def _theta_rows(self, T: FloatArray) -> tuple[FloatArray, np.ndarray]:
        """``theta`` of the unique rows of ``T`` (n, n_task_dims) and each row's index into them."""
        if np.all(T == T[:1]):
            return self._theta_one(T[0])[None, :], np.zeros(T.shape[0], dtype=int)
        uniq, inv = np.unique(T, axis=0, return_inverse=True)
        return self._predict_theta(uniq), np.asarray(inv).reshape(-1)

    def _predict_forcing(self, s: FloatArray, T: FloatArray) -> FloatArray:
        theta, inv = self._theta_rows(T)
        n_dofs, B = self.n_dofs_, self.centers_.shape[0]
        W = theta[:, : n_dofs * B].reshape(-1, n_dofs, B)
        Phi = dmp.rbf_features(s, self.centers_, self.widths_)  # (n, B)
        if W.shape[0] == 1:
            return Phi @ W[0].T
        return np.einsum("nb,ndb->nd", Phi, W[inv])

    def _predict_goal(self, T: FloatArray) -> FloatArray:
        if not self.learns_goal_:
            return super()._predict_goal(T)
        theta, inv = self._theta_rows(T)
        return theta[inv, -self.n_dofs_ :]

    # -- public accessors -------------------------------------------------------------------------
    def predict_params(self, task_params: Any) -> FloatArray:
        """Step-2 prediction of the parameter vector ``theta(T)``.

        Parameters
        ----------
        task_params : array_like, shape (n_task_dims,) or (n, n_task_dims)

        Returns
        -------
        theta : ndarray, shape (n, n_params)
            Flattened weights (DOF-major, ``n_dofs * n_basis``) and, with learned goals,
            the ``n_dofs`` goals.
        """
        self._check_fitted()
        T = self._query_rows(task_params)
        return check_finite_result(self._predict_theta(T), "the predicted parameters")

    def predict_weights(self, task_params: Any) -> FloatArray:
        """Predicted RBF weights ``omega(T)``.

        Parameters
        ----------
        task_params : array_like, shape (n_task_dims,) or (n, n_task_dims)

        Returns
        -------
        weights : ndarray, shape (n, n_dofs, n_basis)
        """
        theta = self.predict_params(task_params)
        B = self.centers_.shape[0]
        return theta[:, : self.n_dofs_ * B].reshape(-1, self.n_dofs_, B)

    def _query_rows(self, task_params: Any) -> FloatArray:
        if callable(task_params):
            raise ValueError("task_params must be an array here, not a callable")
        arr = as_finite_array(task_params, "task_params", ndim=(0, 1, 2))
        n = arr.shape[0] if arr.ndim == 2 else 1
        return np.ascontiguousarray(self._task_matrix(arr, n))
