r"""Dynamic movement primitives in the goal-change-safe form of Pastor et al. (2009), paper Sect. 2.1.

Canonical system (shared by all DOFs) and transformation system (one per DOF)::

    tau * ds/dt = -alpha_s * s                          ->  s(t) = exp(-alpha_s t / tau)
    tau * dv/dt = k (g - x) - d v - k (g - x0) s + s k F(s)
    tau * dx/dt = v

so ``v = tau * xdot``. The forcing target of a demonstration (paper Sect. 2.1, docs/method.rst §1.2)::

    F_tar(s_t) = (tau^2 xdd_t + d tau xd_t - k (g - x_t) + k (g - x0) s_t) / (k s_t)

Integration is *exact* for a forcing term that is linear in time between samples (first-order
hold; zero-order hold as an option): the system is linear in (x, v) and driven by
``s(t) c(t)`` with ``c = k (F - (g - x0))`` and by the constant goal, so one step is
``z_{j+1} = E z_j + u_j`` with ``E = expm(A h)`` and input columns from one augmented matrix
exponential (Van Loan). A rollout is then the linear recurrence ``z_{j+1} = E z_j + u_j``, evaluated
as a scan in ``log2(n)`` vectorized steps (:func:`linear_scan`), stable at any ``dt``, needing no
sub-steps and vectorized over DOFs. A plain semi-implicit Euler integrator and the step-by-step
loop of :func:`step` are the tests' references (tests/dmp_reference.py, docs/method.rst §1.4).

All functions are pure functions of arrays; time is the first axis of every trajectory.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from scipy.linalg import expm

from ._numerics import TINY
from .validation import FloatArray, as_finite_array, check_int, check_positive

# DMP constants, all in one place (docs/method.rst §1.3; the paper states none). Every DMP
# estimator defaults to ALPHA_S_DEFAULT, K_DEFAULT and critical damping d = 2 sqrt(k) (the
# baselines, tpdmp.PAPER_PROCEDURE); tpdmp.TPDMP overrides k explicitly with K_STIFF, and
# tpdmp.PAPER_MODEL sets the sensitivity sweep's alpha_s = 3, k = 100.

#: alpha_s = ln(100): s(tau) = 0.01 (docs/method.rst §1.3).
ALPHA_S_DEFAULT = float(np.log(100.0))
#: spring constant k (docs/method.rst §1.3); the damping default is critical, d = 2 sqrt(k).
K_DEFAULT = 156.25
#: The stiff spring of the library's default GMR1S (:class:`tpdmp.TPDMP`, its explicit override
#: of K_DEFAULT): it follows a task parameter changed during the motion closely and, with the
#: linear prior and the demo correction, costs nothing in fixed-T accuracy; the baselines keep
#: K_DEFAULT, whose fixed-T extrapolation a stiffer spring makes worse (README, Table 3; docs
#: sensitivity.md §5).
K_STIFF = 1000.0


def critical_damping(k: float) -> float:
    """Damping ``d = 2 sqrt(k)`` that makes the unit-mass system critically damped.

    Parameters
    ----------
    k : float
        Stiffness of the transformation system, ``>= 0``.

    Returns
    -------
    d : float
        The damping gain.
    """
    if not k >= 0:
        raise ValueError(f"k must be >= 0, got {k!r}")
    return 2.0 * float(np.sqrt(k))


def phase(t: FloatArray | float, tau: float, alpha_s: float = ALPHA_S_DEFAULT) -> FloatArray:
    """Canonical-system phase ``s(t) = exp(-alpha_s t / tau)`` (paper Eq. 1).

    Parameters
    ----------
    t : float or ndarray, shape (n_steps,)
        Times.
    tau : float
        Temporal scaling (the movement duration).
    alpha_s : float
        Decay constant.

    Returns
    -------
    s : ndarray, shape like ``t``
    """
    if not tau > 0:
        raise ValueError(f"tau must be > 0, got {tau!r}")
    return np.exp(-alpha_s * np.asarray(t, dtype=float) / tau)


# ----------------------------------------------------------------------------------------------
# Preprocessing (paper Sect. 3): common duration, linear resampling, derivatives
# ----------------------------------------------------------------------------------------------


def resample_demos(
    demos: Sequence[FloatArray],
    times: Sequence[FloatArray] | None = None,
    n_steps: int | None = None,
    duration: float | None = None,
) -> tuple[FloatArray, FloatArray, float]:
    """Give all demonstrations one duration and one sample count (paper Sect. 3, steps 1-2).

    Each demo's own time axis is mapped linearly onto ``[0, duration]`` and its positions are
    linearly interpolated at ``n_steps`` equally spaced samples.

    Parameters
    ----------
    demos : sequence of ndarray, each shape (n_steps_o, n_dofs)
        Demonstrated positions (already validated).
    times : sequence of ndarray, each shape (n_steps_o,), optional
        Time stamps. ``None`` means every demo is sampled uniformly over one second.
    n_steps : int, optional
        Common number of samples; default the largest demo length.
    duration : float, optional
        Common duration; default the mean demo duration.

    Returns
    -------
    t : ndarray, shape (n_steps,)
        Common time grid ``linspace(0, duration, n_steps)``.
    positions : ndarray, shape (n_demos, n_steps, n_dofs)
        Resampled demonstrations.
    duration : float
    """
    if times is None:
        times = [np.linspace(0.0, 1.0, d.shape[0]) for d in demos]
    if n_steps is None:
        n_steps = max(d.shape[0] for d in demos)
    if duration is None:
        duration = float(np.mean([t[-1] - t[0] for t in times]))
    duration = check_positive(duration, "duration")
    u = np.linspace(0.0, 1.0, n_steps)
    out = np.empty((len(demos), n_steps, demos[0].shape[1]))
    for o, (d, t) in enumerate(zip(demos, times, strict=True)):
        span = t[-1] - t[0]
        if span <= 0:
            raise ValueError(f"times[{o}] has zero duration")
        uo = (t - t[0]) / span
        for j in range(d.shape[1]):
            out[o, :, j] = np.interp(u, uo, d[:, j])
    return u * duration, out, duration


#: ``smoothing='auto'`` smooths a DOF when its estimated sensor noise exceeds this fraction of
#: the DOF's range (noise-free recordings, also resampled or up-sampled ones, stay below 3e-5).
NOISE_THRESHOLD = 1e-4


def noise_std(positions: FloatArray) -> FloatArray:
    r"""Robust estimate of white sensor noise per demo and DOF, from fourth differences.

    For white noise of standard deviation ``sigma`` the fourth difference ``Delta^4 x`` has
    standard deviation ``sqrt(70) sigma``, while for a smooth motion sampled at ``dt`` it is of
    order ``dt^4 x''''``. The estimate is ``median |Delta^4 x| / (0.6745 sqrt(70))`` (the median
    absolute value of a normal variable is ``0.6745 sigma``), insensitive to a few kinks such as
    those of linear up-sampling.

    Parameters
    ----------
    positions : ndarray, shape (..., n_steps, n_dofs)
        Equally spaced samples, ``n_steps >= 5``.

    Returns
    -------
    sigma : ndarray, shape (..., n_dofs)
    """
    x = np.asarray(positions, dtype=float)
    if x.ndim < 2:
        raise ValueError(f"positions must have shape (..., n_steps, n_dofs), got {x.shape}")
    if x.shape[-2] < 5:
        return np.zeros(x.shape[:-2] + x.shape[-1:])
    d4 = np.diff(x, n=4, axis=-2)
    return np.median(np.abs(d4), axis=-2) / (0.6745 * np.sqrt(70.0))


def _smooth_at_rest(y: FloatArray, dt: float) -> FloatArray:
    """Cubic smoothing spline of one signal (n,), its smoothing chosen by generalized
    cross-validation, with a quarter of the signal mirrored at each end first (at rest there)."""
    from scipy.interpolate import make_smoothing_spline

    n = y.shape[0]
    m = min(n - 1, max(4, n // 4))
    padded = np.concatenate([y[m:0:-1], y, y[-2 : -m - 2 : -1]])
    spline = make_smoothing_spline(dt * np.arange(-m, n + m), padded)
    return np.asarray(spline(dt * np.arange(n)), dtype=float)


def smooth_demos(
    positions: FloatArray, dt: float, smoothing: str | None = "auto",
) -> tuple[FloatArray, FloatArray, np.ndarray]:
    r"""Remove sensor noise from resampled demonstrations before their forcing targets.

    The forcing target (:func:`forcing_targets`) holds the second derivative of the recording
    divided by ``k s``; finite differences of white noise of standard deviation ``sigma`` at
    spacing ``dt`` give accelerations of order ``sigma / dt^2`` that grow a further ``1 / s``
    towards the end of the motion, and the rollout does not undo the differentiation. With
    ``'auto'`` the noise of each DOF is estimated (:func:`noise_std`, the largest over the
    demos); where it exceeds :data:`NOISE_THRESHOLD` times the DOF's range every demo of that
    DOF is replaced by a cubic smoothing spline (``scipy.interpolate.make_smoothing_spline``),
    its smoothing chosen by generalized cross-validation. A quarter of each signal is mirrored
    about each end before smoothing, so the smoothed demo is at rest at its start and end as a DMP is
    (zero velocity). Noise-free DOFs are returned unchanged (bit for bit).

    Parameters
    ----------
    positions : ndarray, shape (n_demos, n_steps, n_dofs)
        Resampled demonstrations (a common uniform grid of spacing ``dt``).
    dt : float
        Sample spacing.
    smoothing : {'auto', 'always', None}
        ``'auto'``: smooth the DOFs where noise is detected; ``'always'``: smooth every DOF;
        ``None`` (or ``'none'``): no smoothing (the paper).

    Returns
    -------
    smoothed : ndarray, shape like ``positions``
    sigma : ndarray, shape (n_dofs,)
        Estimated noise standard deviation of each DOF (the largest over the demos).
    applied : ndarray of bool, shape (n_dofs,)
        Which DOFs were smoothed.
    """
    if smoothing not in ("auto", "always", "none", None):
        raise ValueError(f"smoothing must be 'auto', 'always' or None, got {smoothing!r}")
    x = np.asarray(positions, dtype=float)
    sigma = noise_std(x).max(axis=0)
    span = np.ptp(x, axis=(0, 1))
    if smoothing in ("none", None) or x.shape[1] < 5:
        applied = np.zeros(x.shape[2], dtype=bool)
    elif smoothing == "always":
        applied = np.ones(x.shape[2], dtype=bool)
    else:
        applied = sigma > NOISE_THRESHOLD * span
    if not applied.any():
        return x, sigma, applied
    out = x.copy()
    for j in np.flatnonzero(applied):
        for o in range(x.shape[0]):
            out[o, :, j] = _smooth_at_rest(x[o, :, j], dt)
    return out, sigma, applied


def derivatives(positions: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
    """First and second time derivatives by second-order finite differences (docs/method.rst §1.2).

    Parameters
    ----------
    positions : ndarray, shape (..., n_steps, n_dofs)
    dt : float

    Returns
    -------
    velocities, accelerations : ndarray, shape like ``positions``
    """
    if not dt > 0:
        raise ValueError(f"dt must be > 0, got {dt!r}")
    xd = np.gradient(positions, dt, axis=-2, edge_order=2)
    xdd = np.gradient(xd, dt, axis=-2, edge_order=2)
    return xd, xdd


def forcing_targets(
    positions: FloatArray,
    dt: float,
    tau: float | None = None,
    alpha_s: float = ALPHA_S_DEFAULT,
    k: float = K_DEFAULT,
    d: float | None = None,
    velocities: FloatArray | None = None,
    accelerations: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray]:
    r"""Forcing-term targets ``F_tar`` of demonstrations (paper Sect. 2.1, docs/method.rst §1.2).

    ``F_tar = (tau^2 xdd + d tau xd) / (k s) - (g - x) / s + (g - x0)`` with ``g`` the last and
    ``x0`` the first sample. Derivatives are finite differences unless given.

    Parameters
    ----------
    positions : ndarray, shape (n_steps, n_dofs) or (n_demos, n_steps, n_dofs)
    dt : float
        Sample spacing.
    tau : float, optional
        Temporal scaling; default the duration ``(n_steps - 1) dt``.
    alpha_s, k, d : float
        DMP constants (``d`` defaults to critical damping).
    velocities, accelerations : ndarray, optional
        Analytic derivatives, same shape as ``positions``.

    Returns
    -------
    s : ndarray, shape (n_steps,)
        Phase at the samples.
    F : ndarray, shape like ``positions``
        Forcing targets.
    """
    x = np.asarray(positions, dtype=float)
    n = x.shape[-2]
    if tau is None:
        tau = (n - 1) * dt
    if d is None:
        d = critical_damping(k)
    if velocities is None or accelerations is None:
        xd, xdd = derivatives(x, dt)
    else:
        xd, xdd = velocities, accelerations
    s = phase(np.arange(n, dtype=float) * dt, tau, alpha_s)
    g = x[..., -1:, :]
    x0 = x[..., :1, :]
    sc = s[:, None]
    F = (tau**2 * xdd + d * tau * xd) / (k * sc) - (g - x) / sc + (g - x0)
    return s, F


# ----------------------------------------------------------------------------------------------
# Exact discretization and rollout
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Discretization:
    """Exact one-step map of the transformation system for a sample spacing ``h``.

    ``z_{j+1} = E z_j + k g e_goal + s_j (c_j e_s + (c_{j+1} - c_j) e_p)`` with ``z = (x, v)``,
    ``c = k (F - (g - x0))`` held linearly between samples, and ``s_{j+1} = decay * s_j``.
    """

    E: FloatArray  # (2, 2)
    e_goal: FloatArray  # (2,)
    e_s: FloatArray  # (2,)
    e_p: FloatArray  # (2,)
    decay: float
    h: float
    tau: float


@lru_cache(maxsize=64)
def _discretize_cached(h: float, tau: float, k: float, d: float, alpha_s: float) -> Discretization:
    for name, value in (("dt", h), ("tau", tau), ("k", k), ("alpha_s", alpha_s)):
        if not (value > 0 and np.isfinite(value)):  # checked once per cached key
            raise ValueError(f"{name} must be > 0 and finite, got {value!r}")
    if not (d >= 0 and np.isfinite(d)):
        raise ValueError(f"d must be >= 0 and finite, got {d!r}")
    # Augmented state (x, v, s, p, 1) with p = s * (t - t_j) / h; three Van Loan exponentials,
    # one per input coupling, because the coupling columns interact through p.
    base = np.zeros((5, 5))
    base[0, 1] = 1.0 / tau
    base[1, 0] = -k / tau
    base[1, 1] = -d / tau
    base[2, 2] = -alpha_s / tau
    base[3, 3] = -alpha_s / tau
    base[3, 2] = 1.0 / h
    cols = []
    for src in (2, 3, 4):  # s, p, constant one
        a = base.copy()
        a[1, src] = 1.0 / tau
        phi = expm(a * h)
        cols.append(phi)
    E = cols[0][:2, :2].copy()
    e_s = cols[0][:2, 2].copy()
    e_p = cols[1][:2, 2].copy()
    e_goal = cols[2][:2, 4].copy()
    return Discretization(E, e_goal, e_s, e_p, float(np.exp(-alpha_s * h / tau)), h, tau)


def discretize(
    h: float, tau: float, k: float = K_DEFAULT, d: float | None = None,
    alpha_s: float = ALPHA_S_DEFAULT,
) -> Discretization:
    """Exact discretization of the DMP for sample spacing ``h`` and temporal scaling ``tau``.

    Parameters
    ----------
    h : float
        Sample spacing (s).
    tau : float
        Temporal scaling.
    k, d, alpha_s : float
        DMP constants (``d`` defaults to critical damping).

    Returns
    -------
    Discretization
    """
    if d is None:
        d = critical_damping(k)
    return _discretize_cached(float(h), float(tau), float(k), float(d), float(alpha_s))


def gate(F: FloatArray, s: FloatArray) -> FloatArray:
    """Gradual activation ``(1 - s**10) F`` of paper Sect. 6.2.2; ``s`` broadcasts on axis 0.

    Parameters
    ----------
    F : ndarray, shape (n_steps, n_dofs)
        Forcing term, one row per sample (any trailing shape broadcasts).
    s : ndarray, shape (n_steps,)
        Phase at the same samples.

    Returns
    -------
    F_gated : ndarray, same shape as ``F``
        The forcing term scaled by ``1 - s**10``: zero at ``s = 1``, unchanged as ``s -> 0``.
    """
    s = np.asarray(s, dtype=float)
    return gating_factor(s).reshape(s.shape + (1,) * (F.ndim - s.ndim)) * F


def gating_factor(s: Any) -> Any:
    """``1 - s**10``, the gradual activation of paper Sect. 6.2.2 (the one place it is written).

    Parameters
    ----------
    s : float or ndarray
        Phase.

    Returns
    -------
    float or ndarray, as ``s``
    """
    return 1.0 - s**10


def _inputs(
    disc: Discretization, F0: FloatArray, F1: FloatArray, s0: FloatArray,
    start: FloatArray, goal: FloatArray, k: float,
) -> tuple[FloatArray, FloatArray]:
    """Input sequence u_j (two components) of the recurrence for F held linearly."""
    c0 = k * (F0 - (goal - start))
    c1 = k * (F1 - (goal - start))
    sc = s0[:, None]
    u = (
        k * goal[..., None] * disc.e_goal
        + (sc * c0)[..., None] * disc.e_s
        + (sc * (c1 - c0))[..., None] * disc.e_p
    )
    return u[..., 0], u[..., 1]


def linear_scan(E: FloatArray, c: FloatArray) -> FloatArray:
    """All states of the recurrence ``z_0 = c_0``, ``z_j = E z_{j-1} + c_j``.

    ``z_j = sum_{i <= j} E^(j - i) c_i``, computed by recursive doubling (Hillis & Steele):
    after the step with shift ``m`` each ``z_j`` holds the terms ``i > j - 2m``, so ``ceil(log2
    n)`` steps of whole-array products (``E``, ``E^2``, ``E^4``, ...) replace ``n`` dependent ones.

    Parameters
    ----------
    E : ndarray, shape (2, 2)
    c : ndarray, shape (n, ..., 2)

    Returns
    -------
    z : ndarray, shape like ``c``
    """
    z = np.array(c, dtype=float)
    x, v = z[..., 0], z[..., 1]
    (a, b), (c_, d) = np.asarray(E, dtype=float).tolist()
    m = 1
    while m < z.shape[0]:
        x0, v0 = x[:-m].copy(), v[:-m]
        x[m:] += a * x0 + b * v0
        v[m:] += c_ * x0 + d * v0
        a, b, c_, d = a * a + b * c_, a * b + b * d, c_ * a + d * c_, c_ * b + d * d  # P <- P^2
        m *= 2
    return z


def rollout(
    F0: FloatArray,
    F1: FloatArray,
    start: FloatArray,
    goal: FloatArray,
    tau: float,
    dt: float,
    k: float = K_DEFAULT,
    d: float | None = None,
    alpha_s: float = ALPHA_S_DEFAULT,
    v0: FloatArray | None = None,
    s_init: float = 1.0,
    gating: bool = False,
) -> tuple[FloatArray, FloatArray]:
    """Exact rollout for a forcing term given at the ends of each sample interval.

    On interval ``j`` (from ``t_j`` to ``t_j + dt``) the forcing term is linear in time from
    ``F0[j]`` to ``F1[j]``; with ``F1[j] == F0[j + 1]`` this is a first-order hold of a sampled
    forcing term, with ``F1 == F0`` a zero-order hold. The phase is integrated exactly.

    Parameters
    ----------
    F0, F1 : ndarray, shape (n_steps - 1, n_dofs)
        Forcing term at the start and end of each interval.
    start : ndarray, shape (n_dofs,)
        Start position ``x0`` (also the DMP's ``x0`` term).
    goal : ndarray, shape (n_dofs,) or (n_steps - 1, n_dofs)
        Goal, constant or held per interval.
    tau, dt : float
        Temporal scaling and sample spacing.
    k, d, alpha_s : float
        DMP constants.
    v0 : ndarray, shape (n_dofs,), optional
        Initial scaled velocity ``v = tau xdot`` (default rest).
    s_init : float
        Phase at the first sample.
    gating : bool
        Multiply the forcing term by ``(1 - s**10)`` (paper Sect. 6.2.2).

    Returns
    -------
    positions : ndarray, shape (n_steps, n_dofs)
    velocities : ndarray, shape (n_steps, n_dofs)
        Time derivatives ``xdot = v / tau``.
    """
    if d is None:
        d = critical_damping(k)
    F0 = np.asarray(F0, dtype=float)
    F1 = np.asarray(F1, dtype=float)
    m, n_dofs = F0.shape
    n = m + 1
    disc = discretize(dt, tau, k, d, alpha_s)
    s = s_init * disc.decay ** np.arange(n)
    if gating:
        F0 = gate(F0, s[:-1])
        F1 = gate(F1, s[1:])
    start = np.asarray(start, dtype=float)
    goal_arr = np.broadcast_to(np.asarray(goal, dtype=float), (m, n_dofs))
    v_init = np.zeros(n_dofs) if v0 is None else np.asarray(v0, dtype=float)
    u0, u1 = _inputs(disc, F0, F1, s[:-1], start, goal_arr, k)
    # z_0 = (start, v0), z_{j+1} = E z_j + u_j: an affine scan over the intervals
    c = np.empty((n, n_dofs, 2))
    c[0, :, 0] = start
    c[0, :, 1] = v_init
    c[1:, :, 0] = u0
    c[1:, :, 1] = u1
    z = linear_scan(disc.E, c)
    x, v = z[..., 0], z[..., 1]
    return x, v / tau


def step(
    x: FloatArray, v: FloatArray, s: float, F0: FloatArray, F1: FloatArray,
    start: FloatArray, goal: FloatArray, disc: Discretization, k: float = K_DEFAULT,
    gating: bool = False,
) -> tuple[FloatArray, FloatArray, float]:
    """One exact step of the recurrence, term by term (the readable form; the estimators'
    online ``step`` runs it as one matrix product, :func:`tpdmp.estimators.base._step_kernel`,
    equal to rounding).

    Parameters
    ----------
    x, v : ndarray, shape (n_dofs,)
        Position and scaled velocity ``v = tau xdot`` at ``t_j``.
    s : float
        Phase at ``t_j``.
    F0, F1 : ndarray, shape (n_dofs,)
        Forcing term at ``s_j`` and at ``s_{j+1} = decay * s_j``.
    start, goal : ndarray, shape (n_dofs,)
    disc : Discretization
    k : float
    gating : bool

    Returns
    -------
    x, v : ndarray, shape (n_dofs,)
    s : float
    """
    s1 = s * disc.decay
    if gating:
        F0 = gating_factor(s) * F0
        F1 = gating_factor(s1) * F1
    c0 = k * (F0 - (goal - start))
    c1 = k * (F1 - (goal - start))
    w_s = s * c0
    w_p = s * (c1 - c0)
    E = disc.E
    kg = k * goal
    xn = E[0, 0] * x + E[0, 1] * v + disc.e_goal[0] * kg + disc.e_s[0] * w_s + disc.e_p[0] * w_p
    vn = E[1, 0] * x + E[1, 1] * v + disc.e_goal[1] * kg + disc.e_s[1] * w_s + disc.e_p[1] * w_p
    return xn, vn, s1


# ----------------------------------------------------------------------------------------------
# Terminal correction: reach the goal at rest at t = tau (not in the paper)
# ----------------------------------------------------------------------------------------------

#: The terminal correction acts on this last fraction of the duration (on the obstacle task and
#: the families 0.1 costs nothing measurable elsewhere in the motion; 0.3 added up to 0.4 mrad
#: to exact own-demo reproductions, docs/sensitivity.md §5b).
TERMINAL_SPAN = 0.1


def terminal_span(n: int) -> float:
    """Fraction of the duration the terminal correction acts on for ``n`` samples over ``tau``:
    :data:`TERMINAL_SPAN`, widened to at least five sample intervals on coarse grids."""
    return min(1.0, max(TERMINAL_SPAN, 5.0 / max(n - 1, 1)))


def terminal_shapes(w: FloatArray | float) -> tuple[FloatArray | float, FloatArray | float]:
    """The two shapes of the terminal correction at window coordinates ``w`` in ``(0, 1)``:
    ``16 w^2 (1 - w)^2`` and ``16 w^2 (1 - w)^2 (2 w - 1)`` (the one definition, for arrays in
    :func:`terminal_basis` and for Python floats in ``step``; the same arithmetic either way).

    Parameters
    ----------
    w : float or ndarray, shape (n,)

    Returns
    -------
    phi_1, phi_2 : float or ndarray, shape like ``w``
    """
    b = 16.0 * w * w * (1.0 - w) ** 2
    return b, b * (2.0 * w - 1.0)


def terminal_basis(s: FloatArray, alpha_s: float, span: float | None = None) -> FloatArray:
    r"""Two late-phase forcing shapes of the terminal correction, shape (n, 2).

    With ``u = -ln(s) / alpha_s`` (the time ``t / tau`` of phase ``s``) and ``w = (u - 1 +
    span) / span``, the shapes are :func:`terminal_shapes` ``(w)`` on ``0 < w < 1`` and zero
    elsewhere: they vanish, with their slope, before the last ``span`` of the motion and at
    ``t = tau`` (nothing changes after it).

    Parameters
    ----------
    s : ndarray, shape (n,)
    alpha_s : float
    span : float, optional
        Default :data:`TERMINAL_SPAN`.

    Returns
    -------
    phi : ndarray, shape (n, 2)
    """
    span = TERMINAL_SPAN if span is None else span
    with np.errstate(divide="ignore"):
        u = -np.log(np.maximum(np.asarray(s, dtype=float), TINY)) / alpha_s
    w = (u - 1.0 + span) / span
    inside = (w > 0.0) & (w < 1.0)
    return np.where(inside[..., None], np.stack(terminal_shapes(w), axis=-1), 0.0)


@lru_cache(maxsize=64)
def terminal_trajectories(
    n: int, tau: float, k: float, d: float, alpha_s: float, gating: bool = False,
) -> tuple[FloatArray, FloatArray]:
    """Positions and velocities of the two :func:`terminal_basis` shapes rolled out from rest
    (zero start and goal) on ``n`` samples over ``tau`` (cached, read-only).

    A rollout is linear in its forcing term, so adding ``Phi(s) a`` (``a`` (2, n_dofs)) to the
    forcing term adds ``X a`` and ``Xd a`` to its positions and velocities.

    Parameters
    ----------
    n : int
        Samples from 0 to ``tau``.
    tau, k, d, alpha_s, gating :
        As in :func:`rollout`.

    Returns
    -------
    X, Xd : ndarray, shape (n, 2)
    """
    t = np.linspace(0.0, tau, n)
    phi = terminal_basis(phase(t, tau, alpha_s), alpha_s, terminal_span(n))
    zero = np.zeros(2)
    x, xd = rollout(phi[:-1], phi[1:], zero, zero, tau, float(t[1] - t[0]), k, d, alpha_s,
                    gating=gating)
    x.flags.writeable = False
    xd.flags.writeable = False
    return x, xd


def ends_at_rest(positions: FloatArray, duration: float, tol: FloatArray) -> bool:
    """Whether demonstrations end at rest, as far as the terminal correction is concerned.

    The correction brings a motion to rest over the last :func:`terminal_span` of its
    duration. A demo that still moves at speed ``v`` at its end travels about ``|v| span tau``
    over that window, and forcing it to stop costs about that much of its reproduction. The
    demos end at rest when, for every demo and DOF, ``|v_end| span tau <= tol`` (``v_end``
    the end velocity by the second-order one-sided difference of :func:`derivatives`).

    Parameters
    ----------
    positions : ndarray, shape (n_demos, n_steps, n_dofs)
        Demonstrations on a common grid of ``n_steps >= 3`` samples over ``duration``.
    duration : float
        Their duration ``tau``.
    tol : ndarray, shape (n_dofs,)
        Allowed travel over the window per DOF (the reproduction tolerance, absolute).

    Returns
    -------
    bool
    """
    X = np.asarray(positions, dtype=float)
    n = X.shape[1]
    if n < 3:
        raise ValueError(f"positions must have >= 3 samples, got {n}")
    v_end = derivatives(X[:, -3:, :], duration / (n - 1))[0][:, -1, :]
    travel = np.abs(v_end) * (terminal_span(n) * duration)
    return bool(np.all(travel <= np.asarray(tol, dtype=float)))


#: The terminal correction is skipped on grids where it would move the motion by more than this
#: many times the end position error it removes (coarse grids for a stiff spring: the shapes,
#: tracked closely, barely move the end state, so their weights and excursions grow; on fine
#: grids the factor is 1.0, see :func:`terminal_coefficients`).
TERMINAL_MAX_GAIN = 2.0


@lru_cache(maxsize=64)
def _terminal_response(
    n: int, tau: float, k: float, d: float, alpha_s: float, gating: bool,
) -> FloatArray:
    x, xd = terminal_trajectories(n, tau, k, d, alpha_s, gating)
    R = np.stack([x[-1], xd[-1]])  # rows (x, xd) at tau, columns the two shapes
    # else too few samples in the span for the shapes; the velocity row scales as 1 / tau, so
    # the condition number is taken of (x, tau xd): independent of the duration (unscaled, a
    # duration of 1e-12 s or 1e12 s skipped the correction on every grid)
    usable = bool(np.linalg.cond(R * np.array([[1.0], [tau]])) < 1e8)
    if usable:  # position change per unit end position error: x (R^-1)[:, 0]
        usable = float(np.abs(x @ np.linalg.solve(R, [1.0, 0.0])).max()) <= TERMINAL_MAX_GAIN
    if not usable:
        R = np.zeros((2, 2))
    R.flags.writeable = False
    return R


def terminal_coefficients(
    x_end: FloatArray, xd_end: FloatArray, goal: FloatArray, n: int, tau: float,
    k: float = K_DEFAULT, d: float | None = None, alpha_s: float = ALPHA_S_DEFAULT,
    gating: bool = False,
) -> FloatArray:
    r"""Weights of :func:`terminal_basis` that bring a rollout to its goal at rest at ``tau``.

    The rollout is linear in the forcing term, so adding ``Phi(s) a`` to the forcing term
    changes the state at ``t = tau`` by ``R a`` (shapes over :func:`terminal_span` ``(n)``;
    ``R``, 2 x 2, the end position and velocity of
    the two shapes rolled out from rest, the same for every DOF). ``a = -R^-1 (x(tau) - g,
    xdot(tau))`` makes the corrected rollout end exactly at ``g`` with zero velocity (to
    rounding) on the same grid. The weights are zero (no correction) on a grid too coarse to
    resolve the shapes in the span (``R`` numerically singular, e.g. a handful of samples) and
    where the correction would move the motion by more than :data:`TERMINAL_MAX_GAIN` times
    the end position error it removes (``max_t |X(t) R^-1 e_1|``, :func:`terminal_trajectories`;
    1.0 on fine grids, above 2 below 26 samples at ``k = 1000``: 5.9 at 20, 163 at 10).

    Parameters
    ----------
    x_end, xd_end, goal : ndarray, shape (n_dofs,)
        Position and velocity of the uncorrected rollout at ``t = tau``, and its goal.
    n : int
        Samples from 0 to ``tau`` of the rollout grid.
    tau, k, d, alpha_s, gating :
        As in :func:`rollout`.

    Returns
    -------
    a : ndarray, shape (2, n_dofs)
    """
    b0 = np.asarray(goal, dtype=float) - np.asarray(x_end, dtype=float)  # -e: R a = -e
    a = terminal_solve(b0, -np.asarray(xd_end, dtype=float), n, tau, k, d, alpha_s, gating)
    return np.zeros((2, b0.shape[-1])) if a is None else a


def terminal_solve(
    b0: FloatArray, b1: FloatArray, n: int, tau: float, k: float = K_DEFAULT,
    d: float | None = None, alpha_s: float = ALPHA_S_DEFAULT, gating: bool = False,
) -> FloatArray | None:
    """``R^-1 (b0, b1)`` for the 2 x 2 end response ``R`` of :func:`terminal_coefficients`
    (partial-pivoting LU factors cached per grid, forward and back substitution), or None
    where ``R`` is numerically singular (no correction).

    Parameters
    ----------
    b0, b1 : ndarray, shape (m,)
        The position and velocity rows of the right-hand side.
    n, tau, k, d, alpha_s, gating :
        As in :func:`terminal_coefficients`.

    Returns
    -------
    a : ndarray, shape (2, m), or None
    """
    if d is None:
        d = critical_damping(k)
    lu = _terminal_lu(int(n), float(tau), float(k), float(d), float(alpha_s), bool(gating))
    if lu is None:
        return None
    swap, l21, u11, u12, u22 = lu
    if swap:
        b0, b1 = b1, b0
    a = np.empty((2,) + np.shape(b0))
    np.subtract(b1, np.multiply(b0, l21, out=a[1]), out=a[1])
    a[1] /= u22
    np.subtract(b0, np.multiply(a[1], u12, out=a[0]), out=a[0])
    a[0] /= u11
    return a


@lru_cache(maxsize=64)
def _terminal_lu(n: int, tau: float, k: float, d: float, alpha_s: float,
                 gating: bool) -> tuple[bool, float, float, float, float] | None:
    """LU factors with partial pivoting of :func:`_terminal_response` (None if it is zero):
    row swap, ``l21``, ``u11``, ``u12``, ``u22`` as Python floats (the 2 x 2 solve of
    :func:`terminal_coefficients` without a LAPACK call per task value)."""
    R = _terminal_response(n, tau, k, d, alpha_s, gating)
    if not R.any():
        return None
    (r00, r01), (r10, r11) = R.tolist()
    swap = abs(r10) > abs(r00)
    if swap:
        (r00, r01), (r10, r11) = (r10, r11), (r00, r01)
    l21 = r10 / r00
    return swap, l21, r00, r01, r11 - l21 * r01


@dataclass(frozen=True)
class EndResponse:
    """State at ``t = tau`` of a rollout (:func:`rollout`, from rest) as a linear function of
    its inputs, the same for every DOF (from :func:`end_response`)::

        (x(tau), xdot(tau)) = start_gain x0 + goal_gain g + forcing_gain^T F

    with ``F`` (n, n_dofs) the forcing term at the ``n`` samples (first-order hold:
    ``F0 = F[:-1]``, ``F1 = F[1:]``). Arrays are read-only.
    """

    forcing_gain: FloatArray  # (n, 2)
    start_gain: FloatArray  # (2,)
    goal_gain: FloatArray  # (2,)

    def end_state(self, forcing_end: FloatArray, start: FloatArray, goal: FloatArray) -> FloatArray:
        """End position and velocity (2, n_dofs) from ``forcing_end = forcing_gain^T F``."""
        return (self.start_gain[:, None] * start + self.goal_gain[:, None] * goal) + forcing_end


@lru_cache(maxsize=16)
def _end_response(n: int, tau: float, k: float, d: float, alpha_s: float,
                  gating: bool) -> EndResponse:
    # z_m = E^m z_0 + sum_j E^(m-1-j) u_j (m = n - 1 intervals) with u_j of :func:`_inputs`:
    #   u_j = k g e_goal - s_j k (g - x0) e_s + s_j k (F0_j (e_s - e_p) + F1_j e_p);
    # the powers E^l w of the five vectors w below by one scan.
    dt = float(np.linspace(0.0, tau, n)[1])  # the spacing of check_times_grid / rollout's grid
    disc = discretize(dt, tau, k, d, alpha_s)
    m = n - 1
    s: FloatArray = np.asarray(disc.decay ** np.arange(n), dtype=float)
    c = np.zeros((m + 1, 5, 2))
    c[0] = np.stack([disc.e_s - disc.e_p, disc.e_p, disc.e_s, disc.e_goal, np.array([1.0, 0.0])])
    P = linear_scan(disc.E, c)  # P[l, i] = E^l w_i
    back = P[m - 1 :: -1]  # E^(m-1-j) w, j = 0 .. m-1
    ks: FloatArray = k * s[:-1, None]
    H = np.zeros((n, 2))
    H[:-1] += (gate(ks, s[:-1]) if gating else ks) * back[:, 0]
    H[1:] += (gate(ks, s[1:]) if gating else ks) * back[:, 1]
    goal = k * back[:, 3].sum(axis=0) - (ks * back[:, 2]).sum(axis=0)
    start = P[m, 4] + (ks * back[:, 2]).sum(axis=0)
    scale = np.array([1.0, 1.0 / tau])  # v = tau xdot
    out = [H * scale, start * scale, goal * scale]
    for a in out:
        a.flags.writeable = False
    return EndResponse(*out)


def end_response(
    n: int, tau: float, k: float = K_DEFAULT, d: float | None = None,
    alpha_s: float = ALPHA_S_DEFAULT, gating: bool = False,
) -> EndResponse:
    """The end state of a rollout on ``n`` samples over ``tau`` as a linear map (cached).

    By linearity of the recurrence (``z_{j+1} = E z_j + u_j``, :func:`rollout`) the state at
    ``tau`` is ``sum_j E^(m-1-j) u_j`` plus the start's free response; the gains come out of
    one scan of the powers of ``E`` (no rollout per forcing term). Equals the last sample of
    :func:`rollout` (``v0 = 0``, ``s_init = 1``) to rounding.

    Parameters
    ----------
    n : int
        Samples from 0 to ``tau`` (>= 2).
    tau, k, d, alpha_s, gating :
        As in :func:`rollout`.

    Returns
    -------
    EndResponse
    """
    if d is None:
        d = critical_damping(k)
    return _end_response(int(n), float(tau), float(k), float(d), float(alpha_s), bool(gating))


# ----------------------------------------------------------------------------------------------
# RBF forcing terms (used by the two-step baselines, docs/method.rst §6.1)
# ----------------------------------------------------------------------------------------------


def rbf_centers_widths(n_basis: int, alpha_s: float = ALPHA_S_DEFAULT) -> tuple[FloatArray, FloatArray]:
    """Centres equally spaced in time, ``c_i = exp(-alpha_s (i-1)/(n_basis-1))``, and widths
    ``h_i = 4 ln 2 / (c_i - c_{i+1})^2`` (neighbours cross at 0.5), docs/method.rst §6.1.

    Parameters
    ----------
    n_basis : int
        Number of basis functions, ``>= 2``.
    alpha_s : float
        Decay rate of the canonical system.

    Returns
    -------
    centers, widths : ndarray, shape (n_basis,)
    """
    n_basis = check_int(n_basis, "n_basis", minimum=2)
    c = np.exp(-alpha_s * np.arange(n_basis) / (n_basis - 1))
    h = 4.0 * np.log(2.0) / np.diff(c) ** 2
    return c, np.append(h, h[-1])


def rbf_features(s: FloatArray, centers: FloatArray, widths: FloatArray) -> FloatArray:
    """Normalized basis activations ``Phi_i(s) = psi_i(s) / sum_j psi_j(s)``.

    Parameters
    ----------
    s : ndarray, shape (n_steps,)
    centers, widths : ndarray, shape (n_basis,)

    Returns
    -------
    Phi : ndarray, shape (n_steps, n_basis)
    """
    logpsi = -widths * (np.asarray(s, dtype=float)[:, None] - centers) ** 2
    logpsi -= logpsi.max(axis=1, keepdims=True)
    psi = np.exp(logpsi)
    return psi / psi.sum(axis=1, keepdims=True)


def fit_rbf_weights(Phi: FloatArray, F: FloatArray, ridge: float = 1e-8) -> FloatArray:
    """Least-squares weights minimizing ``J = sum_t (F_tar(s_t) - Phi(s_t) w)^2`` (§6.1).

    A tiny ridge ``ridge * tr(Phi^T Phi) / n_basis`` keeps the system well posed.

    Parameters
    ----------
    Phi : ndarray, shape (n_steps, n_basis)
    F : ndarray, shape (n_steps, n_outputs)

    Returns
    -------
    weights : ndarray, shape (n_basis, n_outputs)
    """
    G = Phi.T @ Phi
    lam = ridge * np.trace(G) / G.shape[0]
    G = G + lam * np.eye(G.shape[0])
    L = np.linalg.cholesky(G)
    from scipy.linalg import cho_solve

    return cho_solve((L, True), Phi.T @ F)


def check_times_grid(duration: float, n_steps: int) -> tuple[float, FloatArray]:
    """Validated ``dt`` and time grid for a rollout of ``n_steps`` samples over ``duration``.

    Parameters
    ----------
    duration : float
        Length of the rollout, ``> 0``.
    n_steps : int
        Number of samples, ``>= 2`` (both ends included).

    Returns
    -------
    dt : float
        Sample spacing.
    t : ndarray, shape (n_steps,)
        Time stamps from 0 to ``duration``.
    """
    duration = check_positive(duration, "duration")
    n_steps = check_int(n_steps, "n_steps", minimum=2)
    t = np.linspace(0.0, duration, n_steps)
    return float(t[1] - t[0]), t


__all__ = [
    "ALPHA_S_DEFAULT",
    "K_DEFAULT",
    "K_STIFF",
    "NOISE_THRESHOLD",
    "TERMINAL_MAX_GAIN",
    "TERMINAL_SPAN",
    "Discretization",
    "EndResponse",
    "as_finite_array",
    "critical_damping",
    "derivatives",
    "discretize",
    "end_response",
    "ends_at_rest",
    "fit_rbf_weights",
    "forcing_targets",
    "gate",
    "gating_factor",
    "noise_std",
    "phase",
    "rbf_centers_widths",
    "rbf_features",
    "resample_demos",
    "rollout",
    "smooth_demos",
    "step",
    "terminal_basis",
    "terminal_coefficients",
    "terminal_shapes",
    "terminal_solve",
    "terminal_span",
    "terminal_trajectories",
]
