r"""Obstacle-avoidance demonstrations and evaluation grids (Pervez & Lee 2018, Sect. 6.1).

A planar point-to-point reach from ``(0, 0)`` to ``(0.5, 0)`` over an obstacle; the task parameter
``T`` is the desired maximum height of the trajectory. Two demonstrations (``T = 0.0903`` and
``0.1598``, 200 samples, 1 s) are synthesised::

    u = t / duration,   mj(u) = 10 u^3 - 15 u^4 + 6 u^5
    x = 0.5 mj(u)
    y = T sin(pi mj(u))^p,   p = 2 ('bump') or p(T) = 2 + 10 (T - 0.0903) ('shape')

The peak is exactly ``T`` (at ``u = 1/2``) and the motion starts and ends at rest. In 'shape' the
forcing term is no longer linear in ``T``.

Evaluation grid [paper]: 50 heights ``linspace(0.0903, 0.0903 + 2.5 (0.1598 - 0.0903), 50)``, the
first 20 interpolation and the last 30 extrapolation. Varying height [paper]: 20 runs from
``T_init = linspace(0.0903, 0.1577, 20)``; at sample index ``floor((n - 1) / 3)`` the task
parameter becomes ``1.5 T_init``.

NumPy only; the experiment itself is :mod:`tpdmp.experiments.obstacle`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core.validation import FloatArray, as_finite_array, check_int, check_positive

#: demonstrated heights of the paper's obstacle experiment (m)
OBSTACLE_TASK_VALUES: tuple[float, float] = (0.0903, 0.1598)
#: demo families: proportional bump and the non-proportional shape variant
FAMILIES: tuple[str, str] = ("bump", "shape")
#: evaluation grid: number of heights, interpolation count, extent factor (paper Sect. 6.1)
N_GRID, N_INTERP, GRID_FACTOR = 50, 20, 2.5
#: varying-height experiment: number of runs, last initial height, height factor (Sect. 6.1)
N_VARYING, VARYING_LAST, VARYING_FACTOR = 20, 0.1577, 1.5
#: start and goal of every demonstration (m)
START, GOAL = (0.0, 0.0), (0.5, 0.0)


def minimum_jerk(u: FloatArray) -> FloatArray:
    """Minimum-jerk profile ``mj(u) = 10 u^3 - 15 u^4 + 6 u^5``.

    Parameters
    ----------
    u : ndarray, shape (n,)
        Normalised time in [0, 1].

    Returns
    -------
    mj : ndarray, shape (n,)
    """
    return 10.0 * u**3 - 15.0 * u**4 + 6.0 * u**5


def shape_exponent(family: str, T: float) -> float:
    """Exponent ``p`` of ``y = T sin(pi mj)^p``: 2 ('bump') or ``2 + 10 (T - 0.0903)`` ('shape').

    Parameters
    ----------
    family : {'bump', 'shape'}
    T : float
        Obstacle height (the task parameter).

    Returns
    -------
    p : float
    """
    T = float(as_finite_array(T, "T", ndim=0))
    if family == "bump":
        return 2.0
    if family == "shape":
        return 2.0 + 10.0 * (T - OBSTACLE_TASK_VALUES[0])
    raise ValueError(f"family must be one of {FAMILIES}, got {family!r}")


def obstacle_demos(
    family: str = "bump", task_values: Any = OBSTACLE_TASK_VALUES, n_steps: int = 200,
    duration: float = 1.0,
) -> list[FloatArray]:
    r"""Synthetic obstacle-avoidance demonstrations (paper Sect. 6.1).

    ``x = 0.5 mj(u)`` and ``y = T sin(pi mj(u))^p`` with ``u = t / duration``; the continuous peak
    is exactly ``T`` at ``u = 1/2`` (a sample when ``n_steps`` is odd).

    Parameters
    ----------
    family : {'bump', 'shape'}
        ``p = 2`` or ``p(T) = 2 + 10 (T - 0.0903)``.
    task_values : array_like, shape (n_demos,)
        Heights ``T`` (one demonstration each).
    n_steps : int
        Samples per demonstration (>= 2), equally spaced on ``[0, duration]``.
    duration : float
        Movement duration in seconds.

    Returns
    -------
    demos : list of ndarray, each shape (n_steps, 2)
        Positions ``(x, y)``, time on the first axis.
    """
    if family not in FAMILIES:
        raise ValueError(f"family must be one of {FAMILIES}, got {family!r}")
    Ts = np.atleast_1d(as_finite_array(task_values, "task_values", ndim=(0, 1)))
    if Ts.size == 0:
        raise ValueError("task_values must not be empty")
    n = check_int(n_steps, "n_steps", minimum=2)
    tau = check_positive(duration, "duration")
    t = np.linspace(0.0, tau, n)
    mj = minimum_jerk(t / tau)
    # sin(pi mj) >= 0 on [0, 1]; clip rounding below 0 before the (fractional) power
    sn = np.clip(np.sin(np.pi * mj), 0.0, None)
    return [np.stack([0.5 * mj, float(T) * sn ** shape_exponent(family, float(T))], axis=1)
            for T in Ts]


def obstacle_grid(
    task_values: Any = OBSTACLE_TASK_VALUES, n: int = N_GRID, factor: float = GRID_FACTOR,
) -> FloatArray:
    """The paper's evaluation heights ``linspace(min T, min T + factor (max T - min T), n)``.

    With the defaults: ``[0.0903, 0.26405]``; the first :data:`N_INTERP` values (up to 0.15767)
    are interpolation, the last 30 (from 0.16122) extrapolation.

    Parameters
    ----------
    task_values : array_like, shape (n_demos,)
    n : int
    factor : float

    Returns
    -------
    grid : ndarray, shape (n,)
    """
    Ts = np.atleast_1d(as_finite_array(task_values, "task_values", ndim=(0, 1)))
    if Ts.size < 2:
        raise ValueError("task_values needs at least two values")
    n = check_int(n, "n", minimum=2)
    factor = check_positive(factor, "factor")
    lo, hi = float(Ts.min()), float(Ts.max())
    return np.linspace(lo, lo + factor * (hi - lo), n)


def varying_initial_heights(n: int = N_VARYING, last: float = VARYING_LAST) -> FloatArray:
    """Initial heights of the varying-height runs, ``linspace(0.0903, 0.1577, 20)`` by default.

    Parameters
    ----------
    n : int
        Number of runs, ``>= 2``.
    last : float
        Largest initial height (the smallest is the lowest demonstrated height).

    Returns
    -------
    heights : ndarray, shape (n,)
    """
    last = float(as_finite_array(last, "last", ndim=0))
    return np.linspace(OBSTACLE_TASK_VALUES[0], last, check_int(n, "n", minimum=2))


def switch_index(n_steps: int) -> int:
    """Sample index ``floor((n_steps - 1) / 3)`` at which the height changes (paper Sect. 6.1).

    Parameters
    ----------
    n_steps : int
        Samples of the motion, ``>= 2``.

    Returns
    -------
    index : int
    """
    return (check_int(n_steps, "n_steps", minimum=2) - 1) // 3


def varying_task_sequence(
    T_init: float, n_steps: int, factor: float = VARYING_FACTOR
) -> FloatArray:
    """Per-step task parameters ``T_init`` before :func:`switch_index`, ``factor T_init`` after.

    Parameters
    ----------
    T_init : float
        Height before the change.
    n_steps : int
        Samples of the motion, ``>= 2``.
    factor : float
        Ratio of the new height to ``T_init``.

    Returns
    -------
    task : ndarray, shape (n_steps, 1)
    """
    T_init = float(as_finite_array(T_init, "T_init", ndim=0))
    factor = float(as_finite_array(factor, "factor", ndim=0))
    seq = np.full((check_int(n_steps, "n_steps", minimum=2), 1), T_init)
    seq[switch_index(n_steps):] *= factor
    return seq
