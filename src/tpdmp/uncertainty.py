r"""Trajectory uncertainty: the GMR variance of the forcing term carried through the DMP.

*Not in the paper* (Pervez & Lee 2018 use only the GMR mean). GMR gives, for every phase ``s``
and task value ``T``, the predictive variance ``Var[F | s, T]`` of the forcing term (paper
Sect. 2.2; :meth:`tpdmp.TPDMP.predict_forcing` with ``return_cov=True``). This module carries it
to the positions **by linearization, which here is exact**: the rollout of
:func:`tpdmp.dmp.rollout` (first-order hold of the sampled forcing term, exact integration) is
*affine* in the forcing samples of each DOF,

.. math::

    x_b = x_b^{(0)} + J F_b, \qquad J \in \mathbb R^{n \times n},

where ``x^(0)`` is the rollout with ``F = 0`` and column ``i`` of ``J`` is the response to a
unit forcing sample at step ``i`` (:func:`forcing_response`; ``J`` depends only on the DMP
constants, the duration and the sampling, not on the DOF or the task). With the forcing covariance
``C_b`` of DOF ``b`` over the ``n`` samples the position covariance is ``J C_b J^T``, exactly, for
any distribution of ``F`` with that covariance; no sampling is needed.

GMR gives only the *marginal* variance at each sample, not the correlation between samples, so a
choice is needed (parameter ``correlation``):

``'independent'``
    ``C_b = diag(var_b)``: independent steps. The position variance is ``sum_i J_ti^2 var_bi``.
    This narrows as the sampling gets finer (the DMP averages independent noise over more
    samples), so it is a *lower* bound of the spread of a smooth forcing error.
``'full'``
    ``C_b = sd_b sd_b^T``: fully correlated steps, i.e. the whole forcing curve is off by the same
    number of standard deviations, ``F = mean + z sd`` with one ``z ~ N(0, 1)`` per DOF. The
    position standard deviation is ``|J sd_b|``; it does not depend on the sampling and is the
    *upper* bound (Cauchy-Schwarz) of every correlation structure with these marginals.

With the terminal correction of the default model (:func:`tpdmp.dmp.terminal_coefficients`,
also linear in ``F``) ``J`` includes it, and the end of the motion has no variance.

DOFs are independent (one mixture per DOF). Goal and start are held fixed (for models that learn
the goal, at its GMR mean ``E[g | T]``); their uncertainty is not included. The bands are only as
good as the forcing variance: with the library's default :class:`tpdmp.TPDMP` it is the variance
of the mixture on the residual of the linear prior (the prior and the demo correction carry none),
so it is small and does not grow outside the demonstrated range; with ``tpdmp.PAPER_MODEL`` it is
the variance of the paper's whole mixture.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import dmp
from ._shared import snapshot
from .validation import FloatArray, check_bool, check_int

CORRELATIONS = ("independent", "full")


def forcing_response(
    n_steps: int, tau: float, dt: float, k: float = dmp.K_DEFAULT, d: float | None = None,
    alpha_s: float = dmp.ALPHA_S_DEFAULT, gating: bool = False, terminal: bool = False,
) -> FloatArray:
    """Response matrix ``J`` of the positions to the forcing samples (one DOF).

    :func:`tpdmp.dmp.rollout` with ``F0 = F[:-1]``, ``F1 = F[1:]`` returns
    ``x = x(F = 0) + J F`` for every forcing sequence ``F`` of shape (n_steps,): the rollout is
    linear in ``F`` (and in start and goal). Column ``i`` is the rollout of a unit forcing sample
    at step ``i`` with start = goal = 0.

    Parameters
    ----------
    n_steps : int
        Number of samples (>= 2).
    tau, dt : float
        Temporal scaling and sample spacing.
    k, d, alpha_s : float
        DMP constants (``d`` defaults to critical damping).
    gating : bool
        Include the ``(1 - s**10)`` gating (paper Sect. 6.2.2).
    terminal : bool
        Include the terminal correction (:func:`tpdmp.dmp.terminal_coefficients`, linear in
        ``F`` too): the end position and velocity then do not depend on ``F`` (``J[-1] = 0``).

    Returns
    -------
    J : ndarray, shape (n_steps, n_steps)
        ``J[t, i] = d x_t / d F_i``; lower triangular (``x_t`` depends only on ``F_0 .. F_t``,
        with ``J[0] = 0``) without the terminal correction.
    """
    n = check_int(n_steps, "n_steps", minimum=2)
    gating, terminal = check_bool(gating, "gating"), check_bool(terminal, "terminal")
    eye = np.eye(n)
    zero = np.zeros(n)
    x, xd = dmp.rollout(eye[:-1], eye[1:], zero, zero, tau, dt, k, d, alpha_s, gating=gating)
    if terminal:
        s = dmp.phase(np.arange(n, dtype=np.float64) * dt, tau, alpha_s)
        phi = dmp.terminal_basis(s, alpha_s, dmp.terminal_span(n))
        px, _ = dmp.rollout(phi[:-1], phi[1:], np.zeros(2), np.zeros(2), tau, dt, k, d, alpha_s,
                            gating=gating)
        x = x + px @ dmp.terminal_coefficients(x[-1], xd[-1], zero, n, tau, k, d, alpha_s,
                                               gating)
    return x


def trajectory_uncertainty(
    model: Any, task_params: Any, start: Any = None, goal: Any = None, duration: Any = None,
    n_steps: Any = None, correlation: str = "independent",
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Mean trajectory and its standard deviation from the GMR forcing variance.

    See the module docstring for the propagation (exact, through the linear rollout) and the two
    ``correlation`` choices.

    Parameters
    ----------
    model : estimator
        A fitted DMP-based model whose ``predict_forcing`` supports ``return_cov=True``
        (:class:`tpdmp.TPDMP`).
    task_params : array_like, shape (n_task_dims,)
        Fixed task parameters.
    start, goal, duration, n_steps :
        As in :meth:`tpdmp.BaseTaskDMP.generate`.
    correlation : {'independent', 'full'}
        Correlation of the forcing term between samples.

    Returns
    -------
    times : ndarray, shape (n_steps,)
    mean : ndarray, shape (n_steps, n_dofs)
        Equal to ``model.generate(task_params, ...)``.
    sd : ndarray, shape (n_steps, n_dofs)
        Standard deviation of each position (zero at ``t = 0``).
    """
    if correlation not in CORRELATIONS:
        raise ValueError(f"correlation must be one of {CORRELATIONS}, got {correlation!r}")
    if not hasattr(model, "predict_forcing") or not hasattr(model, "k"):
        raise ValueError(f"model must be a DMP-based estimator, got {type(model).__name__}")
    model = snapshot(model)  # one model throughout, even if another thread re-fits it
    model._check_fitted()
    T = np.asarray(task_params, dtype=float)
    if T.ndim > 1 or callable(task_params):
        raise ValueError("task_params must be one fixed task vector of shape (n_task_dims,)")
    t, mean = model.generate(T, start=start, goal=goal, duration=duration, n_steps=n_steps)
    tau = float(model.duration_ if duration is None else duration)
    s = dmp.phase(t, tau, model.alpha_s)
    try:
        _, var = model.predict_forcing(s, T, return_cov=True)
    except ValueError as exc:
        raise ValueError(f"{type(model).__name__} gives no forcing-term variance: {exc}") from exc
    J = forcing_response(t.shape[0], tau, float(t[1] - t[0]), model.k, model.d_,
                         model.alpha_s, model.gating, model._terminal_active())
    var = np.maximum(np.asarray(var, dtype=float), 0.0)
    if correlation == "independent":
        sd = np.sqrt((J * J) @ var)
    else:
        sd = np.abs(J @ np.sqrt(var))
    return t, mean, sd
