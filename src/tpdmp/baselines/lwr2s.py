r"""LWR2S: two-step DMP with locally weighted (constant) regression over the task space.

Ude et al. (2010), in the variant of Pervez & Lee (2018) Sect. 6.1 ("Gaussian kernel with 5
equally spaced kernels placed along the task space"), as specified in docs/method.rst §6.2.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core import dmp
from ..core._errors import ModelFileError
from ..core._numerics import logsumexp
from ..core.validation import FloatArray, check_int
from ..estimators._state import MAX_FILE_BYTES, take
from ._twostep import TwoStepDMP


def task_kernel_grid(
    task_params: FloatArray, n_kernels: int
) -> tuple[FloatArray, FloatArray]:
    """Kernel centres and widths on the task space (docs/method.rst §6.2).

    ``n_kernels`` centres per task dimension, equally spaced on ``[min_o T^d_o, max_o T^d_o]``
    with spacing ``Delta_d`` and width ``h_d = 4 ln 2 / Delta_d^2`` (neighbours cross at 0.5);
    for several task dimensions the tensor grid of all combinations.

    Parameters
    ----------
    task_params : ndarray, shape (n_demos, n_task_dims)
    n_kernels : int
        Kernels per task dimension (>= 2).

    Returns
    -------
    centers : ndarray, shape (n_kernels ** n_task_dims, n_task_dims)
    widths : ndarray, shape (n_task_dims,)
    """
    lo, hi = task_params.min(axis=0), task_params.max(axis=0)
    axes = [np.linspace(a, b, n_kernels) for a, b in zip(lo, hi, strict=True)]
    delta = (hi - lo) / (n_kernels - 1)
    grid = np.meshgrid(*axes, indexing="ij")
    centers = np.stack([g.ravel() for g in grid], axis=1)
    return centers, 4.0 * np.log(2.0) / delta**2


def log_task_kernels(T: FloatArray, centers: FloatArray, widths: FloatArray) -> FloatArray:
    """``log psi_e(T) = -sum_d h_d (T^d - c_e^d)^2`` for every query and kernel.

    Parameters
    ----------
    T : ndarray, shape (n, n_task_dims)
    centers : ndarray, shape (n_kernels, n_task_dims)
    widths : ndarray, shape (n_task_dims,)

    Returns
    -------
    log_psi : ndarray, shape (n, n_kernels)
    """
    return -np.einsum("ned,d->ne", (T[:, None, :] - centers[None]) ** 2, widths)


class LWR2S(TwoStepDMP):
    r"""Two-step DMP: RBF weights per demo, then LWR with local constant models ``T -> theta``.

    Step 1 (docs/method.rst §6.1): per-demo weights ``theta_o`` (see
    :class:`~tpdmp.baselines._twostep.TwoStepDMP`). Step 2 (docs/method.rst §6.2), with Gaussian task
    kernels ``psi_e(T) = prod_d exp(-h_d (T^d - c_e^d)^2)`` on a grid of ``n_task_kernels``
    equally spaced centres per task dimension over the demonstrated range::

        beta_e   = sum_o psi_e(T_o) theta_o / sum_o psi_e(T_o)          (local constant model)
        theta(T) = sum_e psi_e(T) beta_e / sum_e psi_e(T)

    Both normalizations are done in log space (log-sum-exp), so far kernels cannot underflow
    to 0/0. Local *constant* models are our reading (docs/method.rst §6.2): local linear models with
    two demos would make LWR a global line and contradict the paper's report that LWR2S
    extrapolations resemble the demonstrations. Consequently ``theta(T)`` saturates at the
    nearest edge kernel outside the demonstrated range.

    Parameters
    ----------
    n_basis : int
        RBF basis functions per DOF (paper: 10 obstacle, 60 sweeping, 100 striking).
    n_task_kernels : int
        Task kernels per task dimension (paper: 5); ``n_task_kernels ** n_task_dims`` in all.
    predict_goal : bool or None
        Deprecated (removed in the next release): use ``fit(..., goal_as_task_param=...)``,
        the keyword of every estimator (default ``'auto'``). True / False are that keyword's
        True / False: regress the goals, or not.
    weight_fit : {'ls', 'lwr'}
        Step-1 weight estimator.
    alpha_s, k, d, gating, smoothing :
        DMP constants and the demonstrations' smoothing, see :class:`tpdmp.estimators.base.BaseTaskDMP`.

    Attributes
    ----------
    kernel_centers_ : ndarray, shape (n_kernels, n_task_dims)
    kernel_widths_ : ndarray, shape (n_task_dims,)
    local_params_ : ndarray, shape (n_kernels, n_params)
        The local constant models ``beta_e``.
    """

    def __init__(
        self, n_basis: int = 10, n_task_kernels: int = 5, predict_goal: bool | None = None,
        weight_fit: str = "ls", alpha_s: float = dmp.ALPHA_S_DEFAULT,
        k: float = dmp.K_DEFAULT, d: float | None = None, gating: bool = False,
        smoothing: str | None = "auto",
    ) -> None:
        super().__init__(n_basis=n_basis, predict_goal=predict_goal, weight_fit=weight_fit,
                         alpha_s=alpha_s, k=k, d=d, gating=gating,
                         smoothing=smoothing)
        self.n_task_kernels = n_task_kernels

    def _check_hyperparameters(self) -> None:
        E = check_int(self.n_task_kernels, "n_task_kernels", minimum=2)
        D_T = getattr(self, "n_task_dims_", 1)
        if 8 * E**D_T * (D_T + 1) > MAX_FILE_BYTES:
            raise ValueError(f"n_task_kernels ** n_task_dims = {E}**{D_T} task kernels do not "
                             f"fit in {MAX_FILE_BYTES} bytes")

    def _fit_regressor(self, T: FloatArray, Theta: FloatArray) -> None:
        c, h = task_kernel_grid(T, self.n_task_kernels)
        self.kernel_centers_, self.kernel_widths_ = c, h
        lp = log_task_kernels(T, c, h)  # (M, E)
        w = np.exp(lp - logsumexp(lp, axis=0, keepdims=True))  # normalized over demos
        self.local_params_ = w.T @ Theta  # (E, P)

    def _predict_theta(self, T: FloatArray) -> FloatArray:
        lp = log_task_kernels(T, self.kernel_centers_, self.kernel_widths_)  # (n, E)
        w = np.exp(lp - logsumexp(lp, axis=1, keepdims=True))
        return w @ self.local_params_

    def _regressor_state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        return {"local_params_": self.local_params_}, {}

    def _restore_regressor(self, arrays: Any, meta: dict[str, Any]) -> None:
        """The kernel grid from the task parameters; ``local_params_`` must be the kernel-
        weighted means of the demos' ``theta`` (an ``O(n_demos n_kernels n_params)`` check)."""
        T, Theta = self.task_params_, self.demo_params_
        c, h = task_kernel_grid(T, self.n_task_kernels)
        beta = take(arrays, "fit.local_params_", (c.shape[0], Theta.shape[1]))
        lp = log_task_kernels(T, c, h)
        w = np.exp(lp - logsumexp(lp, axis=0, keepdims=True))
        if not np.all(np.abs(beta - w.T @ Theta) <= 1e-9 * (w.T @ np.abs(Theta)) + 1e-300):
            raise ModelFileError("fit.local_params_ are not the weighted means of the demos' "
                                 "parameters (the file is corrupted or was edited)")
        self.kernel_centers_, self.kernel_widths_, self.local_params_ = c, h, beta
