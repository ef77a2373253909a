"""Warnings that tpdmp emits (exported as ``tpdmp.ReproductionWarning`` etc.)."""

from __future__ import annotations


class ReproductionWarning(UserWarning):
    """A fitted model misses one of its own demonstrations at that demo's task parameters by
    more than the model's ``reproduction_tol`` (a fraction of the DOF's range)."""


class ConvergenceWarning(UserWarning):
    """An iterative fit stopped at its iteration cap before its stopping rule was met, in a place
    where that changes the result (like scikit-learn's ``ConvergenceWarning``)."""


class ExtrapolationWarning(UserWarning):
    """Task parameters lie farther from the demonstrated set than
    :data:`tpdmp.estimators._distance.EXTRAPOLATION_THRESHOLD` (in demonstrated spreads,
    ``model.task_distance``): the motion is an extrapolation. Emitted once per call by
    ``generate``, ``predict_goal``, ``predict_forcing`` and
    :func:`tpdmp.estimators.uncertainty.trajectory_uncertainty`, never by ``step``; silence it with
    ``warnings.filterwarnings('ignore', category=tpdmp.ExtrapolationWarning)``."""
