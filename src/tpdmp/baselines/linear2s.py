r"""Linear2S: two-step DMP whose parameters are affine in the task parameters.

**Beyond the paper.** This baseline is not in Pervez & Lee (2018); it is the simplest
two-step model and a useful reference: with two demos and one task dimension it is the line
through both demos, i.e. what local *linear* LWR would reduce to (docs/method.rst §6.2).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core import dmp
from ..core._errors import ModelFileError
from ..core.validation import FloatArray
from ..estimators._state import take
from ._twostep import TwoStepDMP


class Linear2S(TwoStepDMP):
    r"""Two-step DMP with ``theta(T) = b + B T`` fitted by least squares (beyond the paper).

    Step 1 (docs/method.rst §6.1): per-demo RBF weights (and goals) ``theta_o``. Step 2::

        [b, B] = argmin sum_o || theta_o - b - B T_o ||^2

    solved with :func:`numpy.linalg.lstsq` (the minimum-norm solution when there are fewer
    demos than ``n_task_dims + 1``). With two demos and one task dimension the fit is the exact
    line through both. Because the DMP rollout is linear in the forcing term, the reproduced
    trajectory is then also affine in ``T`` (with start and goal fixed): it extrapolates
    linearly.

    Parameters
    ----------
    n_basis : int
        RBF basis functions per DOF.
    predict_goal : bool or None
        Deprecated (removed in the next release): use ``fit(..., goal_as_task_param=...)``,
        the keyword of every estimator (default ``'auto'``). True / False are that keyword's
        True / False: regress the goals (affine in ``T``), or not.
    weight_fit : {'ls', 'lwr'}
        Step-1 weight estimator.
    alpha_s, k, d, gating, smoothing :
        DMP constants and the demonstrations' smoothing, see :class:`tpdmp.estimators.base.BaseTaskDMP`.

    Attributes
    ----------
    coef_ : ndarray, shape (1 + n_task_dims, n_params)
        Intercept row ``b`` then slopes ``B^T``.
    """

    def __init__(
        self, n_basis: int = 10, predict_goal: bool | None = None, weight_fit: str = "ls",
        alpha_s: float = dmp.ALPHA_S_DEFAULT, k: float = dmp.K_DEFAULT,
        d: float | None = None, gating: bool = False,
        smoothing: str | None = "auto",
    ) -> None:
        super().__init__(n_basis=n_basis, predict_goal=predict_goal, weight_fit=weight_fit,
                         alpha_s=alpha_s, k=k, d=d, gating=gating,
                         smoothing=smoothing)

    def _fit_regressor(self, T: FloatArray, Theta: FloatArray) -> None:
        X = np.hstack([np.ones((T.shape[0], 1)), T])
        self.coef_ = np.linalg.lstsq(X, Theta, rcond=None)[0]

    def _predict_theta(self, T: FloatArray) -> FloatArray:
        return self.coef_[0] + T @ self.coef_[1:]

    def _regressor_state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        return {"coef_": self.coef_}, {}

    def _restore_regressor(self, arrays: Any, meta: dict[str, Any]) -> None:
        """``coef_`` solves the least-squares normal equations ``X^T X coef = X^T Theta`` with
        ``X = [1, T]`` (checked to the rounding of the solve, not solved again)."""
        T, Theta = self.task_params_, self.demo_params_
        coef = take(arrays, "fit.coef_", (1 + T.shape[1], Theta.shape[1]))
        X = np.hstack([np.ones((T.shape[0], 1)), T])
        G, rhs = X.T @ X, X.T @ Theta
        resid = G @ coef - rhs
        scale = (np.abs(G) @ np.abs(coef) + np.abs(rhs)).max(axis=0)
        if not np.all(np.abs(resid) <= 1e-8 * scale + 1e-300):
            raise ModelFileError("fit.coef_ is not the least-squares fit of the saved "
                                 "demonstrations (the file is corrupted or was edited)")
        self.coef_ = coef
