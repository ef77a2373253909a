"""Steps of :meth:`tpdmp.TPDMP.fit` as functions: the per-demo GMMs and the fit's diagnostics.

The estimator's ``fit`` runs the pipeline (docs/method.rst §1-§5); what here needs only its
arguments: the per-demo GMMs with the ``'auto'`` choice of ``K``, the convergence warning of
DAEM, and the hint of the reproduction warning.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

from ..core._warnings import ConvergenceWarning
from ..core.gmm import fit_em
from ..core.mixture import DAEMTrace
from ..core.validation import FloatArray
from . import _components


def em_options(init: str, o: dict[str, Any]) -> dict[str, Any]:
    """Keyword arguments of :func:`tpdmp.core.gmm.fit_em` for the per-demo GMMs and the IDGMM.

    Parameters
    ----------
    init : {'time', 'kmeans'}
    o : dict
        The resolved options (:func:`tpdmp.estimators._options.resolve`).

    Returns
    -------
    dict
    """
    return {"init": init, "tol": o["gmm_tol"], "max_iter": o["gmm_max_iter"],
            "random_state": o["random_state"]}


def per_demo_gmms(
    s: FloatArray, Rz: FloatArray, eps: float, n_components: int | str, em: dict[str, Any],
    forcing_scale: FloatArray, atol: FloatArray,
    deviation: Callable[[FloatArray], FloatArray],
) -> Any:
    """Per-demo GMMs over (s, residual), all demos and DOFs in one batched EM; with
    ``n_components='auto'`` the smallest K of the ladder whose GMMs, rolled out alone, reproduce
    every demo's residual within ``atol`` (:mod:`tpdmp.estimators._components`).

    Parameters
    ----------
    s : ndarray, shape (n,)
        The phase grid.
    Rz : ndarray, shape (M, n, B)
        The standardized residual of the prior.
    eps : float
        Eigenvalue floor.
    n_components : int or 'auto'
    em : dict
        :func:`em_options`.
    forcing_scale, atol : ndarray, shape (B,)
        ``sigma_F`` and the reproduction tolerance per DOF (trajectory units).
    deviation : callable
        The rollout's deviation of a forcing-term deviation (``TPDMP._deviation``).

    Returns
    -------
    GMMBatch
        Leading axes (B, M).
    """
    X = _components.demo_samples(s, Rz)
    if n_components != "auto":
        return fit_em(X, int(n_components), eps, **em)
    return _components.smallest_sufficient_gmms(s, X, eps, em, forcing_scale, atol, deviation)


def warn_if_stopped(trace: DAEMTrace, iters_per_beta: int | None, max_iter: int,
                    tol: float) -> None:
    """:class:`tpdmp.ConvergenceWarning` when EM at ``beta = 1`` ran into ``max_iter`` (the
    stopping rule, ``iters_per_beta=None``), attributed to the caller of ``fit``."""
    if (iters_per_beta is None and trace.n_iter and trace.betas[-1] == 1.0
            and trace.n_iter[-1] >= max_iter):
        warnings.warn(
            f"DAEM at beta = 1 stopped at max_iter = {max_iter} with change "
            f"{trace.final_change[-1]:.3g} > tol = {tol:g}; the fit depends on where EM "
            "was stopped (docs/sensitivity.md §3): raise options['max_iter'] or set "
            "iters_per_beta", ConvergenceWarning, stacklevel=4)


def reproduction_hint(model: Any, o: dict[str, Any], err: float, demo: int, b: int) -> str:
    """What to try when ``demo`` is missed by ``err`` in DOF ``b``: the options that are not
    already set, and what the terminal correction costs (measured: the same reproduction
    without it).

    Parameters
    ----------
    model : TPDMP
        Fitted.
    o : dict
        Its resolved options.
    err : float
    demo, b : int

    Returns
    -------
    str
    """
    tries = [opt for opt, on in (("options['demo_correction'] = True", o["demo_correction"]),
                                 ("options['prior'] = 'linear'", o["prior"] == "linear"))
             if not on]
    tries.append("more components (n_components='auto' or larger)")
    hint = ""
    miss = abs(float(model.positions_[demo, -1, b] - model.goals_[demo, b]))
    if model._terminal_active() and miss > 0.5 * err:
        hint = (f"Demo {demo} ends {model._dof_value(miss, b)} from its goal in "
                f"{model._dof_name(b)}, and with the terminal "
                "correction every motion ends at its goal at t = tau: check the goals "
                "given to fit, or use terminal_correction=False to follow the demo's end. ")
    elif model._terminal_active():
        model.terminal_correction = False
        try:
            without = float(model.reproduction_errors()[demo, b])
        finally:
            model.terminal_correction = True
        if without < 0.5 * err:
            hint = (f"Without the terminal correction (which brings every motion to rest at "
                    f"its goal at t = tau) the error is {without:.3g}: the demos are sampled "
                    f"coarsely ({model.n_steps_} samples) or end slowly moving; try "
                    "terminal_correction=False or finer or at-rest demonstrations. ")
    return (hint + f"Try {', '.join(tries)}, or check the demos and task parameters for "
            "inconsistencies")
