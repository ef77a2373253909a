"""Shared fixtures: the synthetic obstacle-avoidance demonstrations of docs/method.rst §7.1.

Duration 1 s, start (0, 0), goal (0.5, 0), ``u = t`` and ``mj(u) = 10u^3 - 15u^4 + 6u^5``::

    x = 0.5 mj(u)
    y = T sin(pi mj(u))^p      p = 2 (family 'prop') or p(T) = 2 + 10 (T - 0.0903) ('shape')

The peak height is exactly ``T`` (at ``u = 0.5``) and the motion starts and ends at rest.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

# MuJoCo picks its GL backend when first imported: offscreen EGL (no display needed)
os.environ.setdefault("MUJOCO_GL", "egl")

from tpdmp import TPDMP  # noqa: E402
from tpdmp.baselines import GPR1S, GPR2S, LWR2S, TPGMM, Linear2S  # noqa: E402

#: small, fast settings of every estimator (name -> factory of an unfitted estimator)
FACTORIES = {
    "TPDMP": lambda: TPDMP(n_components=3, n_input_components=5, betas=[0.5, 1.0]),
    "Linear2S": lambda: Linear2S(),
    "LWR2S": lambda: LWR2S(),
    "GPR2S": lambda: GPR2S(n_restarts=0),
    "GPR1S": lambda: GPR1S(max_fit_points=60, n_restarts=0),
    "TPGMM": lambda: TPGMM(),
}
#: demonstrated heights of the paper's obstacle experiment
OBSTACLE_T = (0.0903, 0.1598)
DURATION = 1.0
START = np.array([0.0, 0.0])
GOAL = np.array([0.5, 0.0])


def _exponent(family: str, T: float) -> float:
    if family == "prop":
        return 2.0
    if family == "shape":
        return 2.0 + 10.0 * (T - 0.0903)
    raise ValueError(f"unknown obstacle family {family!r}")


def obstacle_demos(
    family: str, task_values, n_steps: int = 200, with_derivatives: bool = False
):
    """Obstacle demonstrations, one per task value.

    Returns
    -------
    t : ndarray, shape (n_steps,)
    X : ndarray, shape (n_demos, n_steps, 2)
        Positions (x, y).
    Xd, Xdd : ndarray, shape (n_demos, n_steps, 2)
        Analytic velocities and accelerations, only if ``with_derivatives``.
    """
    t = np.linspace(0.0, DURATION, n_steps)
    u = t / DURATION
    mj = 10 * u**3 - 15 * u**4 + 6 * u**5
    mjd = (30 * u**2 - 60 * u**3 + 30 * u**4) / DURATION
    mjdd = (60 * u - 180 * u**2 + 120 * u**3) / DURATION**2
    sn, cs = np.sin(np.pi * mj), np.cos(np.pi * mj)
    sn = np.abs(sn)  # sin(pi mj) >= 0 on [0, 1]; removes -0 / rounding signs before the power
    X, Xd, Xdd = [], [], []
    for T in np.atleast_1d(np.asarray(task_values, dtype=float)):
        p = _exponent(family, float(T))
        y = T * sn**p
        # d/dt sin^p = p sin^(p-1) cos pi mj'
        yd = T * p * sn ** (p - 1) * cs * np.pi * mjd
        ydd = T * p * np.pi * (
            (p - 1) * sn ** (p - 2) * cs**2 * np.pi * mjd**2
            - sn**p * np.pi * mjd**2
            + sn ** (p - 1) * cs * mjdd
        )
        X.append(np.stack([0.5 * mj, y], axis=1))
        Xd.append(np.stack([0.5 * mjd, yd], axis=1))
        Xdd.append(np.stack([0.5 * mjdd, ydd], axis=1))
    if with_derivatives:
        return t, np.array(X), np.array(Xd), np.array(Xdd)
    return t, np.array(X)


@pytest.fixture(params=["prop", "shape"])
def obstacle_family(request) -> str:
    """Both obstacle families."""
    return request.param


@pytest.fixture
def obstacle(obstacle_family):
    """``(t, X, Xd, Xdd)`` of the two demonstrations of one family (analytic derivatives)."""
    return obstacle_demos(obstacle_family, OBSTACLE_T, with_derivatives=True)
