r"""Demonstrations and targets of the striking task (Pervez & Lee 2018, Sect. 6.2.2).

The task parameter is the x-coordinate of the target on the floor line (m). The paper's teacher
demonstrated strikes onto x = -0.4891 and -0.6703 m; 1.5 s at 10 ms, up-sampled ten times by
linear interpolation for learning. Here a synthetic teacher strikes in the MuJoCo scene of
:mod:`tpdmp.sim.striking`:

* the wrist angle grows **quadratically** with the distance to the target,
  ``psi(x) = PSI_NEAR + PSI_CURVATURE (x - X_NEAR)^2`` (a teacher turns the stick more for far
  targets; not linear in ``x`` on purpose: with a wrist angle linear in the target, a linear blend
  of two demonstrations already hits every test target and the experiment would test nothing);
* the contact speed is found by root finding (Brent) in the same simulation so that the ball
  truly lands on the target; landing is monotone in the speed.

Each demo thus ends in a different joint configuration (``q_c(psi) + v Lambda_end u(psi)``).
This module needs the optional extra ``sim`` (MuJoCo).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from ..core.validation import FloatArray, as_finite_array, check_int

#: the paper's demonstrated targets (m)
DEMO_TARGETS: tuple[float, ...] = (-0.4891, -0.6703)
#: the paper's evaluation targets (m) and their kind
TEST_TARGETS: dict[float, str] = {-0.5663: "interpolation", -0.4146: "extrapolation",
                                  -0.7933: "extrapolation"}
#: range of the success-rate curve (m)
SWEEP_RANGE: tuple[float, float] = (-0.85, -0.35)
#: wrist-angle law ``psi(x) = PSI_NEAR + PSI_CURVATURE (x - X_NEAR)^2`` (rad, rad/m^2, m)
PSI_NEAR = -0.55
PSI_CURVATURE = 2.8
X_NEAR = -0.35
#: sampling of the demonstrations (s) and the up-sampling factor for learning (paper)
DEMO_DT = 0.01
UPSAMPLE = 10
#: targets the teacher can demonstrate (m); the wrist-angle law is defined there
TARGET_RANGE: tuple[float, float] = (-0.9, -0.3)
#: bracket of the contact speed for the root finding (m/s)
SPEED_BRACKET: tuple[float, float] = (0.5, 2.2)


def wrist_angle(target_x: float) -> float:
    """The teacher's wrist angle ``psi(x)`` for a target in :data:`TARGET_RANGE`.

    Parameters
    ----------
    target_x : float
        Target x (m), inside :data:`TARGET_RANGE`.

    Returns
    -------
    psi : float
        Wrist angle (rad).
    """
    x = float(as_finite_array(target_x, "target_x", ndim=0))
    if not TARGET_RANGE[0] <= x <= TARGET_RANGE[1]:
        raise ValueError(f"target_x must be in {TARGET_RANGE} m, got {x}")
    return PSI_NEAR + PSI_CURVATURE * (x - X_NEAR) ** 2


def sweep_targets(n: int = 21) -> FloatArray:
    """``n`` targets evenly over :data:`SWEEP_RANGE`.

    Parameters
    ----------
    n : int
        Number of targets, ``>= 2``.

    Returns
    -------
    targets : ndarray, shape (n,)
        Target x (m), both ends of the range included.
    """
    return np.linspace(*SWEEP_RANGE, check_int(n, "n", minimum=2))


def upsample_linear(q: object, factor: int = UPSAMPLE) -> FloatArray:
    """Insert ``factor - 1`` linearly interpolated samples between neighbours (paper Sect. 6.2.2).

    Parameters
    ----------
    q : array_like, shape (n_steps, n_dofs)
    factor : int

    Returns
    -------
    q_up : ndarray, shape ((n_steps - 1) * factor + 1, n_dofs)
    """
    Q = as_finite_array(q, "q", ndim=2)
    k = check_int(factor, "factor")
    n = Q.shape[0]
    fine = np.linspace(0.0, n - 1.0, (n - 1) * k + 1)
    return np.column_stack([np.interp(fine, np.arange(n), Q[:, j]) for j in range(Q.shape[1])])


@dataclass
class StrikeDemo:
    """One synthetic demonstration.

    Attributes
    ----------
    target : float
        Target x (m), the task parameter.
    psi, speed : float
        Wrist angle (rad) and contact speed (m/s) of the strike.
    q : ndarray, shape (151, 7)
        Joint angles every :data:`DEMO_DT` s (what the teacher recorded).
    landing : ndarray, shape (2,)
        Where the ball landed when ``q`` was executed (x, y).
    """

    target: float
    psi: float
    speed: float
    q: FloatArray
    landing: FloatArray

    @property
    def q_learn(self) -> FloatArray:
        """The demo up-sampled ten times for learning, shape (1501, 7)."""
        return upsample_linear(self.q)

    @property
    def times_learn(self) -> FloatArray:
        """Times of :attr:`q_learn` (s), shape (1501,)."""
        return np.arange(self.q_learn.shape[0], dtype=np.float64) * np.float64(DEMO_DT / UPSAMPLE)


def teacher_strike(target_x: float, speed: float, pose: tuple | None = None) -> FloatArray:
    """The teacher's joint trajectory for a target and a contact speed, shape (151, 7).

    Parameters
    ----------
    target_x : float
        Target x (m), inside :data:`TARGET_RANGE`.
    speed : float
        Contact speed of the bat (m/s).
    pose : tuple, optional
        ``contact_pose(scene, wrist_angle(target_x))`` if already known (saves the IK solve).

    Returns
    -------
    q : ndarray, shape (151, 7)
        Joint angles (rad) every 10 ms, time on the first axis.
    """
    from ..sim import striking as st

    q_c, u = pose or st.contact_pose(st.striking_scene(), wrist_angle(target_x))
    t = np.arange(int(round(st.DURATION / DEMO_DT)) + 1) * DEMO_DT
    return st.strike_trajectory(t, q_c, u, speed)


def landing_x(q: FloatArray) -> float:
    """x where the ball lands when the 10 ms trajectory ``q`` is executed in the simulator.

    Parameters
    ----------
    q : ndarray, shape (n_steps, 7)
        Joint angles (rad) sampled every 10 ms.

    Returns
    -------
    x : float
        Landing x (m); NaN if the ball does not land.
    """
    from ..sim import striking as st

    out = st.run_strike(st.striking_scene(), q, DEMO_DT)
    return float("nan") if out.landing is None else float(out.landing[0])


def demonstrate(target_x: float, xtol: float = 2e-4) -> StrikeDemo:
    """A demonstration that lands on ``target_x``: contact speed by Brent's method.

    Parameters
    ----------
    target_x : float
        Target x (m).
    xtol : float
        Tolerance on the speed (m/s).

    Returns
    -------
    StrikeDemo

    Raises
    ------
    ValueError
        If the target cannot be reached with a speed in :data:`SPEED_BRACKET`.
    """
    from ..sim import striking as st

    x = float(as_finite_array(target_x, "target_x", ndim=0))
    pose = st.contact_pose(st.striking_scene(), wrist_angle(x))

    def miss(v: float) -> float:
        lx = landing_x(teacher_strike(x, v, pose))
        return (x - 10.0) if np.isnan(lx) else lx - x  # no landing: treat as far too long

    lo, hi = SPEED_BRACKET
    f_lo, f_hi = miss(lo), miss(hi)
    if not (f_lo > 0 > f_hi):
        raise ValueError(f"target_x={x} is not reachable with a contact speed in {SPEED_BRACKET}")
    v = brentq(miss, lo, hi, xtol=xtol)
    q = teacher_strike(x, v, pose)
    out = st.run_strike(st.striking_scene(), q, DEMO_DT)
    landing = np.full(2, np.nan) if out.landing is None else out.landing
    return StrikeDemo(x, wrist_angle(x), float(v), q, landing)


def striking_demos(targets: tuple[float, ...] = DEMO_TARGETS) -> list[StrikeDemo]:
    """The demonstrations for the paper's targets (deterministic).

    Parameters
    ----------
    targets : tuple of float
        Target x of each demonstration (m).

    Returns
    -------
    demos : list of StrikeDemo
        One per target, in the order given (see :func:`demonstrate`).
    """
    return [demonstrate(x) for x in targets]


def linear_blend(demos: list[StrikeDemo], target_x: float) -> FloatArray:
    """Linear blend (or extrapolation) in the target of two demos' joint trajectories.

    Parameters
    ----------
    demos : list of StrikeDemo
        Exactly two demonstrations with different targets.
    target_x : float
        Target x (m).

    Returns
    -------
    q : ndarray, shape (151, 7)
        Joint angles (rad) every 10 ms.
    """
    if len(demos) != 2:
        raise ValueError(f"linear_blend needs exactly two demos, got {len(demos)}")
    a, b = demos
    if a.target == b.target:
        raise ValueError(f"demos must have different targets, got {a.target} twice")
    x = float(as_finite_array(target_x, "target_x", ndim=0))
    w = (x - a.target) / (b.target - a.target)
    return a.q + w * (b.q - a.q)
