"""Reference DMP integrators the tests compare :mod:`tpdmp.core.dmp` against (test-only code).

* :func:`rollout_loop`: the exact recurrence of :func:`tpdmp.core.dmp.rollout`, one
  :func:`tpdmp.core.dmp.step` at a time (a Python loop);
* :func:`integrate_reference`: plain semi-implicit Euler with sub-steps (docs/method.rst §1.4),
  which converges to the exact rollout as the sub-steps shrink.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from tpdmp.core.dmp import (
    ALPHA_S_DEFAULT,
    K_DEFAULT,
    critical_damping,
    discretize,
    step,
)
from tpdmp.core.validation import FloatArray


def rollout_loop(
    F0: FloatArray, F1: FloatArray, start: FloatArray, goal: FloatArray, tau: float, dt: float,
    k: float = K_DEFAULT, d: float | None = None, alpha_s: float = ALPHA_S_DEFAULT,
    v0: FloatArray | None = None, s_init: float = 1.0, gating: bool = False,
) -> tuple[FloatArray, FloatArray]:
    """Reference for :func:`tpdmp.core.dmp.rollout`: the same exact recurrence, one
    :func:`tpdmp.core.dmp.step` at a time.

    The arguments mean what they mean in :func:`rollout` (goal constant or held per interval).

    Parameters
    ----------
    F0, F1 : ndarray, shape (n_steps - 1, n_dofs)
        Forcing term at the start and at the end of each interval.
    start : ndarray, shape (n_dofs,)
    goal : ndarray, shape (n_dofs,) or (n_steps - 1, n_dofs)
    tau, dt, k, d, alpha_s : float
    v0 : ndarray, shape (n_dofs,), optional
        Initial velocity (zero by default).
    s_init : float
    gating : bool

    Returns
    -------
    x, v : ndarray, shape (n_steps, n_dofs)
        Positions and velocities, first row the initial state.
    """
    disc = discretize(dt, tau, k, d, alpha_s)
    F0 = np.asarray(F0, dtype=float)
    F1 = np.asarray(F1, dtype=float)
    m, n_dofs = F0.shape
    start = np.asarray(start, dtype=float)
    goal_arr = np.broadcast_to(np.asarray(goal, dtype=float), (m, n_dofs))
    x = np.empty((m + 1, n_dofs))
    v = np.empty((m + 1, n_dofs))
    x[0] = start
    v[0] = 0.0 if v0 is None else np.asarray(v0, dtype=float)
    s = float(s_init)
    for j in range(m):
        x[j + 1], v[j + 1], s = step(
            x[j], v[j], s, F0[j], F1[j], start, goal_arr[j], disc, k, gating
        )
    return x, v / tau




def integrate_reference(
    forcing: Callable[[float], FloatArray],
    start: FloatArray,
    goal: FloatArray,
    tau: float,
    times: FloatArray,
    k: float = K_DEFAULT,
    d: float | None = None,
    alpha_s: float = ALPHA_S_DEFAULT,
    n_sub: int = 10,
) -> FloatArray:
    """Plain semi-implicit Euler integration with sub-steps (docs/method.rst §1.4), for tests.

    Parameters
    ----------
    forcing : callable
        ``forcing(s) -> ndarray, shape (n_dofs,)``, evaluated at every sub-step.
    start, goal : ndarray, shape (n_dofs,)
    tau : float
    times : ndarray, shape (n_steps,)
        Output times (uniform).
    k, d, alpha_s : float
    n_sub : int
        Sub-steps per sample.

    Returns
    -------
    positions : ndarray, shape (n_steps, n_dofs)
    """
    if d is None:
        d = critical_damping(k)
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    x = start.copy()
    v = np.zeros_like(x)
    out = [x.copy()]
    t = float(times[0])
    for t_next in times[1:]:
        h = (t_next - t) / n_sub
        for _ in range(n_sub):
            s = float(np.exp(-alpha_s * t / tau))
            vdot = (k * (goal - x) - d * v - k * (goal - start) * s + s * k * forcing(s)) / tau
            v = v + h * vdot
            x = x + h * v / tau
            t += h
        t = float(t_next)
        out.append(x.copy())
    return np.array(out)
