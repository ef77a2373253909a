r"""Synthetic validation families with ground truth, split into a tuning and a validation half.

Why
---
The obstacle families of the paper (Sect. 6.1) are two motions of one shape; defaults chosen on
them do not carry over. Each family below is a *generator* ``x(u; T)`` of a whole trajectory as a
function of normalized time ``u = t / duration`` and the task parameters ``T``. The
demonstrations are the generator at a few ``T`` (plus sensor noise or the up-sampling of short
recordings where stated), and the **ground truth** at any other ``T`` is the generator evaluated
there: that is what makes a family a benchmark of interpolation and extrapolation, not only of
reproduction. Every motion starts and ends at rest (all terms are smooth functions of the
minimum-jerk profile ``mj(u) = 10 u^3 - 15 u^4 + 6 u^5``, whose first two derivatives vanish at
both ends), and every start is independent of ``T``.

The split (fixed before any tuning; do not move a family between halves)
-------------------------------------------------------------------------
Choose defaults on ``half == 'tune'`` only; report both halves. The split was written into this
file together with the generators, before any default was tuned on them (the only fits before
it was committed measured run time and did not change it). It is balanced so that every property below
appears in both halves (DOFs 1 / 2 / 3 / 7, task dims 1 / 2 / 3, demos 2 / 3 / 4 / 6, forcing
linear / nonlinear in ``T``, goals learned, unequal durations, 1 mm noise, up-sampled demos)::

    name         half      DOFs  T-dims  demos  forcing in T  goal learned  other
    via3d        tune      3     1       3      linear        no            (issue 7, case 1)
    joint7_goal  tune      7     1       3      linear        yes (linear)  joint space (case 3)
    wave4        tune      1     1       4      nonlinear     no            unequal durations
    box2d        tune      2     2       4      nonlinear     no            1 mm noise, 5x5 grid
    swing_up     tune      3     1       2      nonlinear     yes (T^2)     1.5 s @ 10 ms, x10
    via3t6       tune      3     3       6      linear        no
    grid2d       validate  2     2       4      nonlinear     no            5x5 grid (case 2)
    strike7      validate  7     1       2      linear        yes (linear)  1.5 s @ 10 ms, x10
    slide1       validate  1     1       3      linear        yes (goal=T)  1 mm noise
    fold         validate  2     1       4      nonlinear     no            unequal durations
    target3      validate  3     3       6      nonlinear     yes (goal=T)
    joint7_2d    validate  7     2       6      nonlinear     no            joint space, 5x5 grid
    sweeping     validate  3     2       4      nonlinear     no            robot: sweeping task
    striking     validate  7     1       2      nonlinear     yes           robot: striking, x10

Rationale: each property is represented in both halves by a family with a *different* generator,
so a default that works on the tuning half only because it fits one generator is caught by the
other. The two cases that issue 7 says "we keep for evaluation" (the 2-D task with a 5x5 grid,
the 7-DOF striking motion with learned goals) are validation families (``grid2d``, ``strike7``);
the issue's other two cases (3-DOF via-point heights 0.10 / 0.15 / 0.20, 7-DOF joint space with
goals linear in ``T``), whose numbers the issue already states, are tuning families. The
validation half has slightly more nonlinear and more goal-learning families: it is the harder
half on purpose.

The robot experiments' demonstrations joined the validation half after the split, as issue 7
planned (nothing was tuned on them): ``sweeping`` (:mod:`tpdmp.datasets.sweeping`: the teacher's
broom path ``(x, y, yaw)`` through the trash at ``T = (x, y)``, 4 demos, 5 s at 10 ms) and
``striking`` (:mod:`tpdmp.datasets.striking`: the teacher's 7-DOF strike onto the target
``x = T``, 2 demos, 1.5 s at 10 ms up-sampled 10x, goals learned; needs the ``sim`` extra,
MuJoCo, and takes a few seconds to build: the teacher's contact speed for every target is found
by root finding in the simulation). Their generators are the teachers' laws, so the ground truth
is the teacher's motion at every evaluation task, and their evaluation tasks are the robot
experiments' own (:attr:`Family.experiment`): the paper's 5x5 sweeping grid, with the sweeping
experiment's labels (interpolation = at most 2 cm outside the demonstrated box: 15 of 25), and
the paper's three striking test targets (one interpolation, two extrapolation, 41 % and 68 % of
the range beyond it). The robot experiments' own metrics (distance of the path to the trash,
where the ball lands) are reported by ``tpdmp bench sweeping`` / ``striking``, not here.

Evaluation task values
----------------------
For the synthetic families (the robot families use their experiments' tasks, see above), let
``lo, hi`` be the per-dimension minimum and maximum of the demonstrated task parameters and
``r = hi - lo``. A task value is **interpolation** if it lies in the box ``[lo, hi]`` (and, by
construction, in the demos' convex hull), **extrapolation** otherwise; extrapolation values reach
50 % of the range beyond the box (``lo - r/2`` or ``hi + r/2``) in at least one dimension.

* 1-D: 9 interior values (``linspace(lo, hi, 11)[1:-1]``) and 4 values on each side, up to
  ``r/2`` beyond.
* 2-D: the 5x5 grid ``lo + r * {-0.5, 0, 0.5, 1, 1.5}`` per dimension (like the sweeping
  evaluation): 9 interpolation values (the demos' corners included), 16 extrapolation values.
* 3-D: the demos' centroid and the midpoints of consecutive demos (interpolation), and the 8
  corners and 6 face centres of the box expanded by ``r/2`` (extrapolation).

Error metrics (:func:`evaluate`, :func:`summarize`)
---------------------------------------------------
Trajectories are compared at equal normalized time ``u``: a generated trajectory is linearly
interpolated onto the ground truth's grid (they coincide for the library's estimators, whose
default grid is the demos' resampled one). Errors are absolute, in the DOF's units (m or rad),
and also relative to the DOF's range (:attr:`Family.dof_ranges`, peak-to-peak over the noise-free
demonstrations).

* **own-demo error**: ``max_t |x(t) - x_demo(t)|`` per demo and DOF, for the model generated at
  the demo's own ``T`` from the demo's recorded start to its recorded goal (the goal predicted
  instead when goals are learned) -- what ``reproduction_errors()`` reports. The target of issue
  7 is ``<= max(1e-3, 0.005 range)`` per DOF (:attr:`Family.own_tolerance`; 1e-3 in the DOF's
  units, i.e. 1 mm or 1 mrad). In the noisy families the recorded demo contains the noise.
* **own-demo error against the noise-free demo** (``own_clean``): the same generated motion,
  but from the model's own estimate of the demo's start and goal (``starts_`` / ``goals_``,
  as ``reproduction_errors()`` does, those of the demo's group with repeated task values; the
  recorded ones if the model has none), compared with :attr:`Family.clean_demos`. A smooth
  model cannot follow 1 mm white noise: against the recording its error is at least the
  largest noise sample (about 3 sigma over 200 samples). So for a noisy family "reproduced
  within the tolerance" means ``own_clean <= own_tolerance`` (``own_ok``); ``own`` is still
  reported. Without noise the two agree up to the start/goal choice.
* **interpolation / extrapolation error**: for every evaluation task, the largest
  (``max_t max_dof``) and the mean (``mean_t mean_dof``) deviation from the ground truth over
  the motion, from the true start to the true goal (the goal predicted when goals are learned);
  summarized as the mean over the interpolation (extrapolation) tasks, and their worst case.
* **end-point error** at ``t = tau`` (the demonstrated duration): ``|x(tau) - x*(tau)|`` (the
  true goal), ``|x(tau) - g|`` with ``g`` the model's own goal (the given goal, or the goal the
  model predicts when goals are learned: whether the motion reaches the goal it aims at,
  separately from whether that goal is right), and the speed ``|xdot(tau)|`` (the truth is at
  rest), worst DOF and task.

Everything is deterministic (the noise is seeded per family); nothing prints.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
Generator = Callable[[FloatArray, FloatArray], FloatArray]

HALVES: tuple[str, str] = ("tune", "validate")
#: absolute own-demo tolerance in the DOF's units (1 mm / 1 mrad) and the relative one (0.5 %)
ABS_TOL, REL_TOL = 1e-3, 0.005
#: how far beyond the demonstrated box extrapolation reaches, as a fraction of the range
EXTRAP_REACH = 0.5
#: property tags used in :attr:`Family.properties`
PROPERTIES: tuple[str, ...] = (
    "linear", "nonlinear", "goal", "durations", "noise", "upsampled",
)


@dataclass(frozen=True, eq=False)
class Family:
    """One validation family: demonstrations, evaluation tasks and their ground truth.

    Attributes
    ----------
    name : str
    half : {'tune', 'validate'}
        Choose defaults on 'tune' only (see the module docstring).
    description : str
        What the generator does.
    properties : tuple of str
        Tags from :data:`PROPERTIES` ('linear' / 'nonlinear' refer to the trajectory, hence the
        forcing term, as a function of ``T``).
    demos : list of ndarray, each shape (n_steps_o, n_dofs)
        Recorded demonstrations (noise and up-sampling included).
    times : list of ndarray, each shape (n_steps_o,)
        Their time stamps, from 0 to each demo's duration.
    task : ndarray, shape (n_demos, n_task_dims)
        Task parameters of the demonstrations.
    goal_as_task_param : bool
        The goal moves with ``T`` and must be learned as a task variable.
    eval_task : ndarray, shape (n_eval, n_task_dims)
    eval_kind : tuple of str, length n_eval
        'interp' or 'extrap' per evaluation task.
    truth_times : ndarray, shape (n_truth,)
        ``linspace(0, duration, n_truth)`` with the mean demonstrated duration and the largest
        demo length (the grid the library's estimators reproduce on).
    truth : ndarray, shape (n_eval, n_truth, n_dofs)
        The generator at every evaluation task.
    dof_ranges : ndarray, shape (n_dofs,)
        Peak-to-peak range of each DOF over the noise-free demonstrations.
    units : str
        'm', 'rad', or 'm and rad' (sweeping: positions in m, the yaw in rad).
    noise_std : float
        Standard deviation of the added sensor noise (0 for none).
    generator : callable
        ``generator(T (n_task_dims,), u (n,)) -> (n, n_dofs)``.
    clean_demos : list of ndarray, each shape (n_steps_o, n_dofs)
        The demonstrations before the sensor noise (equal to ``demos`` without noise).
    upsample : int
        The demos were recorded every ``upsample`` samples and linearly up-sampled (1: recorded
        as given).
    experiment : str or None
        The robot experiment (``tpdmp bench NAME``) whose demonstrations and evaluation tasks
        the family uses; None for the synthetic families.
    """

    name: str
    half: str
    description: str
    properties: tuple[str, ...]
    demos: list[FloatArray]
    times: list[FloatArray]
    task: FloatArray
    goal_as_task_param: bool
    eval_task: FloatArray
    eval_kind: tuple[str, ...]
    truth_times: FloatArray
    truth: FloatArray
    dof_ranges: FloatArray
    units: str
    noise_std: float
    generator: Generator = field(repr=False)
    clean_demos: list[FloatArray] = field(repr=False)
    upsample: int = 1
    experiment: str | None = None

    @property
    def n_demos(self) -> int:
        return len(self.demos)

    @property
    def n_dofs(self) -> int:
        return int(self.demos[0].shape[1])

    @property
    def n_task_dims(self) -> int:
        return int(self.task.shape[1])

    @property
    def duration(self) -> float:
        """Mean demonstrated duration (the one the estimators reproduce by default)."""
        return float(self.truth_times[-1])

    @property
    def interp(self) -> NDArray[np.bool_]:
        """Mask of the interpolation tasks, shape (n_eval,)."""
        return np.array([k == "interp" for k in self.eval_kind])

    @property
    def extrap(self) -> NDArray[np.bool_]:
        """Mask of the extrapolation tasks, shape (n_eval,)."""
        return ~self.interp

    @property
    def own_tolerance(self) -> FloatArray:
        """Own-demo target per DOF, ``max(ABS_TOL, REL_TOL * range)``, shape (n_dofs,)."""
        return np.maximum(ABS_TOL, REL_TOL * self.dof_ranges)

    def ground_truth(self, task: Any, n_steps: int | None = None) -> FloatArray:
        """The generator at ``task`` on ``n_steps`` equally spaced normalized times.

        Parameters
        ----------
        task : array_like, shape (n_task_dims,)
        n_steps : int, optional
            Default ``len(truth_times)``.

        Returns
        -------
        x : ndarray, shape (n_steps, n_dofs)
        """
        T = np.asarray(task, dtype=float).reshape(-1)
        if T.shape != (self.n_task_dims,) or not np.all(np.isfinite(T)):
            raise ValueError(f"task must be a finite vector of length {self.n_task_dims}, "
                             f"got {np.asarray(task).shape}")
        n = len(self.truth_times) if n_steps is None else int(n_steps)
        if n < 2:
            raise ValueError(f"n_steps must be >= 2, got {n_steps}")
        return self.generator(T, np.linspace(0.0, 1.0, n))


# ------------------------------------------------------------------------------------------------
# building blocks
def minimum_jerk(u: FloatArray) -> FloatArray:
    """Minimum-jerk profile ``mj(u) = 10 u^3 - 15 u^4 + 6 u^5``.

    Parameters
    ----------
    u : ndarray
        Normalized time, 0 at the start and 1 at the end (any shape).

    Returns
    -------
    mj : ndarray, same shape as ``u``
        Rises from 0 to 1 with zero velocity and acceleration at both ends.
    """
    return 10.0 * u**3 - 15.0 * u**4 + 6.0 * u**5


def _bump(m: FloatArray) -> FloatArray:
    """``sin(pi m)^2``: 0 at both ends, peak 1 at ``m = 1/2``."""
    return np.sin(np.pi * m) ** 2


def _swing(m: FloatArray) -> FloatArray:
    """``sin(2 pi m) sin(pi m)``: a back-swing then a forward swing, 0 at both ends."""
    return np.sin(2.0 * np.pi * m) * np.sin(np.pi * m)


def label_tasks(eval_task: FloatArray, task: FloatArray) -> tuple[str, ...]:
    """'interp' for values inside the demos' box ``[min, max]`` per dimension, else 'extrap'.

    Parameters
    ----------
    eval_task : ndarray, shape (n_eval, n_task_dims)
    task : ndarray, shape (n_demos, n_task_dims)

    Returns
    -------
    kinds : tuple of str, length n_eval
    """
    lo, hi = task.min(axis=0), task.max(axis=0)
    tol = 1e-9 * (hi - lo)
    inside = np.all((eval_task >= lo - tol) & (eval_task <= hi + tol), axis=1)
    return tuple("interp" if i else "extrap" for i in inside)


def _eval_1d(task: FloatArray) -> FloatArray:
    lo, hi = float(task.min()), float(task.max())
    r = hi - lo
    side = EXTRAP_REACH * r * np.arange(1, 5) / 4
    vals = np.concatenate([np.linspace(lo, hi, 11)[1:-1], lo - side[::-1], hi + side])
    return vals[:, None]


def _eval_grid(task: FloatArray) -> FloatArray:
    lo, hi = task.min(axis=0), task.max(axis=0)
    z = np.linspace(-EXTRAP_REACH, 1 + EXTRAP_REACH, 5)
    zz = np.stack(np.meshgrid(z, z, indexing="ij"), axis=-1).reshape(-1, 2)
    return lo + zz * (hi - lo)


def _eval_3d(task: FloatArray) -> FloatArray:
    lo, hi = task.min(axis=0), task.max(axis=0)
    inner = [task.mean(axis=0)] + [0.5 * (task[i] + task[(i + 1) % len(task)])
                                   for i in range(len(task))]
    e = EXTRAP_REACH
    corners = np.array(np.meshgrid(*[[-e, 1 + e]] * 3, indexing="ij")).reshape(3, -1).T
    faces = np.full((6, 3), 0.5)
    for d in range(3):
        faces[2 * d, d], faces[2 * d + 1, d] = -e, 1 + e
    outer = lo + np.vstack([corners, faces]) * (hi - lo)
    return np.vstack([np.array(inner), outer])


def _freeze(a: FloatArray) -> FloatArray:
    a = np.ascontiguousarray(a, dtype=float)
    a.flags.writeable = False
    return a


def _record(
    gen: Generator, T: FloatArray, duration: float, dt: float, upsample: int,
) -> tuple[FloatArray, FloatArray]:
    """Sample one demo at period ``dt`` over ``duration``; up-sample ``upsample`` x linearly."""
    n = int(round(duration / dt)) + 1
    t = np.linspace(0.0, duration, n)
    x = gen(T, t / duration)
    if upsample > 1:
        tf = np.linspace(0.0, duration, (n - 1) * upsample + 1)
        x = np.stack([np.interp(tf, t, x[:, j]) for j in range(x.shape[1])], axis=1)
        t = tf
    return t, x


def _make(
    name: str, half: str, description: str, properties: Sequence[str], gen: Generator,
    task: Any, *, durations: Sequence[float] | float = 1.0, dt: float = 0.005,
    upsample: int = 1, units: str = "m", goal: bool = False, noise: float = 0.0, seed: int = 0,
    evaluation: tuple[FloatArray, tuple[str, ...]] | None = None, experiment: str | None = None,
) -> Family:
    T = np.atleast_2d(np.asarray(task, dtype=float))
    if T.shape[0] == 1:
        T = T.T
    durs = np.broadcast_to(np.asarray(durations, dtype=float), (T.shape[0],))
    rng = np.random.default_rng(seed)
    times, demos, clean = [], [], []
    for To, do in zip(T, durs, strict=True):
        t, x = _record(gen, To, float(do), dt, upsample)
        clean.append(x)
        if noise > 0:
            x = x + rng.normal(0.0, noise, size=x.shape)
        times.append(_freeze(t))
        demos.append(_freeze(x))
        clean[-1] = _freeze(clean[-1])
    n_truth = max(len(t) for t in times)
    D = T.shape[1]
    if evaluation is None:
        E = _eval_1d(T) if D == 1 else _eval_grid(T) if D == 2 else _eval_3d(T)
        kinds = label_tasks(E, T)
    else:
        E, kinds = np.asarray(evaluation[0], dtype=float), evaluation[1]
    u = np.linspace(0.0, 1.0, n_truth)
    truth = np.stack([gen(e, u) for e in E])
    ranges = np.ptp(np.vstack(clean), axis=0)
    return Family(
        name=name, half=half, description=description, properties=tuple(properties),
        demos=demos, times=times, task=_freeze(T), goal_as_task_param=goal,
        eval_task=_freeze(E), eval_kind=kinds,
        truth_times=_freeze(np.linspace(0.0, float(durs.mean()), n_truth)),
        truth=_freeze(truth), dof_ranges=_freeze(ranges), units=units, noise_std=noise,
        generator=gen, clean_demos=clean, upsample=upsample, experiment=experiment,
    )


# ------------------------------------------------------------------------------------------------
# generators: gen(T (n_task_dims,), u (n,)) -> (n, n_dofs)
def _via3d(T: FloatArray, u: FloatArray) -> FloatArray:
    m = minimum_jerk(u)
    return np.stack([0.4 * m, 0.2 * m, T[0] * _bump(m)], axis=1)


_Q0 = np.array([0.0, 0.4, 0.0, -1.2, 0.0, 0.8, 0.0])
_G0 = np.array([0.3, 0.6, -0.2, -1.0, 0.1, 1.0, 0.2])
_GSLOPE = np.array([1.6, -0.8, 1.0, 1.2, -0.6, -1.0, 1.4])
_A7 = np.array([0.10, 0.20, -0.10, 0.25, 0.05, -0.15, 0.10])
_B7 = np.array([0.05, -0.10, 0.15, 0.10, -0.20, 0.10, 0.05])


def _joint7_goal(T: FloatArray, u: FloatArray) -> FloatArray:
    m = minimum_jerk(u)[:, None]
    g = _G0 + _GSLOPE * (T[0] - 0.3)
    return _Q0 + (g - _Q0) * m + _A7 * (1.0 + 2.0 * (T[0] - 0.3)) * _bump(m)


def _wave4(T: FloatArray, u: FloatArray) -> FloatArray:
    m = minimum_jerk(u)
    return (0.3 * m + 0.04 * np.sin(2.0 * np.pi * T[0] * m) * np.sin(np.pi * m))[:, None]


def _box2d(T: FloatArray, u: FloatArray) -> FloatArray:
    m = minimum_jerk(u)
    w = m ** (np.log(0.5) / np.log(T[1]))  # w = 1/2 where mj = T[1]: the peak moves with T[1]
    return np.stack([0.5 * m, T[0] * _bump(w)], axis=1)


_Q0_SWING = np.array([0.0, 0.5, -0.5])
_A_SWING = np.array([0.0, -0.4, 0.6])


def _swing_up(T: FloatArray, u: FloatArray) -> FloatArray:
    m = minimum_jerk(u)[:, None]
    g = np.array([T[0], 0.9 + 0.5 * T[0] ** 2, -0.2 - 0.3 * T[0]])
    return _Q0_SWING + (g - _Q0_SWING) * m + _A_SWING * (1.0 + T[0]) * _swing(m)


def _via3t6(T: FloatArray, u: FloatArray) -> FloatArray:
    m = minimum_jerk(u)
    b = _bump(m)
    return np.stack([0.4 * m + T[0] * b, T[1] * b, 0.1 * m + T[2] * b], axis=1)


def _grid2d(T: FloatArray, u: FloatArray) -> FloatArray:
    m = minimum_jerk(u)
    y = T[0] * np.clip(np.sin(np.pi * m), 0.0, None) ** (2.0 + 8.0 * T[1])
    return np.stack([0.5 * m, y], axis=1)


_G0_STRIKE = np.array([0.6, 0.8, -0.3, -0.6, 0.2, 1.2, 0.4])


def _strike7(T: FloatArray, u: FloatArray) -> FloatArray:
    m = minimum_jerk(u)[:, None]
    d = T[0] - 0.5
    g = _G0_STRIKE + 2.5 * _GSLOPE * d
    return _Q0 + (g - _Q0) * m + 2.0 * _B7 * (1.0 + 2.0 * d) * _swing(m)


def _slide1(T: FloatArray, u: FloatArray) -> FloatArray:
    m = minimum_jerk(u)
    return (T[0] * m + 0.02 * np.sin(2.0 * np.pi * m))[:, None]


def _fold(T: FloatArray, u: FloatArray) -> FloatArray:
    m = minimum_jerk(u)
    y = 0.08 * np.sin(np.pi * m) * np.sin(np.pi * (1.0 + T[0]) * m)
    return np.stack([0.4 * m + 0.05 * T[0] ** 2 * _bump(m), y], axis=1)


def _target3(T: FloatArray, u: FloatArray) -> FloatArray:
    m = minimum_jerk(u)[:, None]
    lift = (0.05 + 0.5 * (T[0] ** 2 + T[1] ** 2)) * _bump(m[:, 0])
    x = T * m
    x[:, 2] += lift
    return x


_G_7 = np.array([0.5, 0.9, -0.4, -0.8, 0.3, 1.1, -0.2])


def _joint7_2d(T: FloatArray, u: FloatArray) -> FloatArray:
    m = minimum_jerk(u)[:, None]
    a, b = T
    return (_Q0 + (_G_7 - _Q0) * m + _A7 * (a + 0.5 * a**2) * _bump(m)
            + _B7 * b * (1.0 + a) * _swing(m))


def _corners(lo: Sequence[float], hi: Sequence[float], z: Sequence[Sequence[float]]) -> FloatArray:
    lo_, hi_ = np.asarray(lo), np.asarray(hi)
    return lo_ + np.asarray(z, dtype=float) * (hi_ - lo_)


# robot experiments' demonstrations (tpdmp.datasets.sweeping / .striking) as families
def _sweep(T: FloatArray, u: FloatArray) -> FloatArray:
    from .sweeping import sweep_path

    return sweep_path(T, u=u)


def _sweeping_family() -> Family:
    from . import sweeping as sw

    grid, interp = sw.sweeping_grid()
    kinds = tuple("interp" if i else "extrap" for i in interp)
    return _make(
        "sweeping", "validate", "sweeping task (Sect. 6.2.1): broom (x, y, yaw) pushing the trash at "
        "T = (x, y) to a fixed collection point; the paper's 5x5 evaluation grid", ["nonlinear"],
        _sweep, sw.DEMO_TRASH, durations=sw.DURATION, dt=sw.DURATION / (sw.N_STEPS - 1),
        units="m and rad", evaluation=(grid, kinds), experiment="sweeping")


@cache
def _strike_law(target: float) -> tuple[FloatArray, FloatArray, float]:
    """Contact pose, direction and the teacher's contact speed (Brent in MuJoCo) for a target."""
    from ..sim import striking as st
    from .striking import demonstrate, wrist_angle

    q_c, direction = st.contact_pose(st.striking_scene(), wrist_angle(target))
    return q_c, direction, demonstrate(target).speed


def _strike(T: FloatArray, u: FloatArray) -> FloatArray:
    from ..sim import striking as st

    q_c, direction, speed = _strike_law(float(T[0]))
    return st.strike_trajectory(u * st.DURATION, q_c, direction, speed)


def _striking_family() -> Family:
    from . import striking as ds

    try:
        from ..sim import striking as st
    except ImportError as exc:  # pragma: no cover - depends on the installed extras
        raise ImportError("the striking family needs MuJoCo: pip install -e '.[sim]'") from exc
    targets = np.array(list(ds.TEST_TARGETS))[:, None]
    kinds = tuple("interp" if k == "interpolation" else "extrap"
                  for k in ds.TEST_TARGETS.values())
    return _make(
        "striking", "validate", "striking task (Sect. 6.2.2): 7-DOF strike of a ball onto the "
        "target x = T in MuJoCo (wrist angle quadratic in T, contact speed found in the "
        "simulation); 1.5 s at 10 ms, up-sampled 10x; the paper's three test targets",
        ["nonlinear", "goal", "upsampled"], _strike, ds.DEMO_TARGETS, durations=st.DURATION,
        dt=ds.DEMO_DT, upsample=ds.UPSAMPLE, units="rad", goal=True,
        evaluation=(targets, kinds), experiment="striking")


_BUILDERS: dict[str, Callable[[], Family]] = {
    "via3d": lambda: _make(
        "via3d", "tune", "3-DOF reach (0.4, 0.2, 0) over a via point whose height is T",
        ["linear"], _via3d, [0.10, 0.15, 0.20]),
    "joint7_goal": lambda: _make(
        "joint7_goal", "tune", "7-DOF joint-space reach, goals linear in T (target x, m), "
        "bump amplitude linear in T", ["linear", "goal"], _joint7_goal, [0.3, 0.45, 0.6],
        durations=2.0, dt=0.01, units="rad", goal=True),
    "wave4": lambda: _make(
        "wave4", "tune", "1-DOF reach with a ripple whose frequency is T; unequal durations",
        ["nonlinear", "durations"], _wave4, [1.0, 4 / 3, 5 / 3, 2.0],
        durations=[0.8, 1.0, 1.2, 0.9]),
    "box2d": lambda: _make(
        "box2d", "tune", "planar bump of height T[0] peaking at mj = T[1]; 1 mm noise",
        ["nonlinear", "noise"], _box2d,
        _corners([0.08, 0.4], [0.16, 0.6], [[0, 0], [1, 0], [0, 1], [1, 1]]),
        noise=1e-3, seed=4),
    "swing_up": lambda: _make(
        "swing_up", "tune", "3-joint swing to a goal quadratic in T; 1.5 s at 10 ms, "
        "up-sampled 10x by linear interpolation", ["nonlinear", "goal", "upsampled"],
        _swing_up, [0.2, 0.6], durations=1.5, dt=0.01, upsample=10, units="rad", goal=True),
    "via3t6": lambda: _make(
        "via3t6", "tune", "3-DOF reach through a via-point offset T (3-D), 6 demos",
        ["linear"], _via3t6,
        _corners([-0.05, 0.05, 0.05], [0.05, 0.15, 0.15],
                 [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1], [1, 1, 0]])),
    "grid2d": lambda: _make(
        "grid2d", "validate", "planar bump of height T[0] and sharpness 2 + 8 T[1]",
        ["nonlinear"], _grid2d,
        _corners([0.10, 0.0], [0.20, 0.25], [[0, 0], [1, 0], [0, 1], [1, 1]])),
    "strike7": lambda: _make(
        "strike7", "validate", "7-DOF back-swing and strike, goals linear in T; 1.5 s at 10 ms, "
        "up-sampled 10x by linear interpolation", ["linear", "goal", "upsampled"], _strike7,
        [0.5, 0.7], durations=1.5, dt=0.01, upsample=10, units="rad", goal=True),
    "slide1": lambda: _make(
        "slide1", "validate", "1-DOF slide to the goal T with an overshoot; 1 mm noise",
        ["linear", "goal", "noise"], _slide1, [0.2, 0.3, 0.4], goal=True, noise=1e-3,
        seed=9),
    "fold": lambda: _make(
        "fold", "validate", "planar path whose lobe count grows with T; unequal durations",
        ["nonlinear", "durations"], _fold, [0.0, 1 / 3, 2 / 3, 1.0],
        durations=[1.1, 0.9, 1.0, 1.3]),
    "target3": lambda: _make(
        "target3", "validate", "3-DOF reach to the target T (3-D) with a lift quadratic in T",
        ["nonlinear", "goal"], _target3,
        _corners([0.3, -0.1, 0.0], [0.5, 0.1, 0.1],
                 [[0, 0, 0], [1, 1, 0], [1, 0, 1], [0, 1, 1], [1, 0, 0], [0, 1, 0]]),
        goal=True),
    "joint7_2d": lambda: _make(
        "joint7_2d", "validate", "7-DOF joint-space motion, bump quadratic in T[0] and swing "
        "bilinear in T", ["nonlinear"], _joint7_2d,
        _corners([0.0, 0.0], [1.0, 1.0], [[0, 0], [0.5, 0], [1, 0], [0, 1], [0.5, 1], [1, 1]]),
        durations=2.0, dt=0.01, units="rad"),
    "sweeping": _sweeping_family,
    "striking": _striking_family,
}

#: family names in display order (tuning half first)
FAMILY_NAMES: tuple[str, ...] = tuple(_BUILDERS)


@cache
def get_family(name: str) -> Family:
    """The family called ``name`` (built once per process; its arrays are read-only).

    Parameters
    ----------
    name : str
        One of :data:`FAMILY_NAMES`.

    Returns
    -------
    Family
    """
    if name not in _BUILDERS:
        raise ValueError(f"name must be one of {FAMILY_NAMES}, got {name!r}")
    return _BUILDERS[name]()


def families(half: str | None = None) -> list[Family]:
    """All families, or those of one half, in :data:`FAMILY_NAMES` order.

    Parameters
    ----------
    half : {'tune', 'validate'}, optional

    Returns
    -------
    list of Family
    """
    if half is not None and half not in HALVES:
        raise ValueError(f"half must be one of {HALVES} or None, got {half!r}")
    out = [get_family(n) for n in FAMILY_NAMES]
    return out if half is None else [f for f in out if f.half == half]


# ------------------------------------------------------------------------------------------------
# metrics
def _on_grid(t: FloatArray, x: FloatArray, u: FloatArray) -> FloatArray:
    """Trajectory ``x`` (n, n_dofs) at times ``t`` linearly interpolated at normalized ``u``."""
    ut = (t - t[0]) / (t[-1] - t[0])
    if ut.shape == u.shape and np.allclose(ut, u, rtol=0, atol=1e-12):
        return x
    return np.stack([np.interp(u, ut, x[:, j]) for j in range(x.shape[1])], axis=1)


def model_goal(model: Any, task: Any) -> FloatArray:
    """The goal a fitted estimator aims at for ``task`` when none is given, shape (n_dofs,).

    ``_predict_goal`` of the library's estimators (the learned goal, or the mean demonstrated
    goal), else the ``goal_`` attribute (TP-GMM: the mean demonstrated goal); NaN if neither.

    Parameters
    ----------
    model : fitted estimator
    task : array_like, shape (n_task_dims,)
        One query of task parameters.

    Returns
    -------
    goal : ndarray, shape (n_dofs,)
    """
    T = np.atleast_2d(np.asarray(task, dtype=float))
    if hasattr(model, "_predict_goal"):
        return np.asarray(model._predict_goal(T), dtype=float)[0]
    return np.asarray(getattr(model, "goal_", np.nan), dtype=float)


def evaluate(model: Any, family: Family) -> dict[str, FloatArray]:
    """Errors of a fitted estimator on a family (see the module docstring).

    Parameters
    ----------
    model : fitted estimator
        Anything with ``generate(task, start=, goal=, return_velocities=True)`` returning
        ``(times, positions, velocities)`` (every tpdmp estimator and baseline).
    family : Family

    Returns
    -------
    dict of str -> ndarray
        ``own`` and ``own_clean`` (n_demos, n_dofs); ``eval_max``, ``eval_mean``, ``end_pos``,
        ``end_goal`` (against the model's own goal, :func:`model_goal`), ``end_vel``
        (n_eval, n_dofs). Absolute, in the DOF's units (per second for ``end_vel``).
    """
    goal_learned = family.goal_as_task_param
    own = np.empty((family.n_demos, family.n_dofs))
    own_clean = np.empty((family.n_demos, family.n_dofs))
    starts, goals = getattr(model, "starts_", None), getattr(model, "goals_", None)
    rows = getattr(model, "groups_", np.arange(family.n_demos))  # repeated T: one row a group
    for o, (d, td) in enumerate(zip(family.demos, family.times, strict=True)):
        goal = None if goal_learned else d[-1]
        u_o = (td - td[0]) / (td[-1] - td[0])
        t, x, _ = model.generate(family.task[o], start=d[0], goal=goal, return_velocities=True)
        own[o] = np.abs(_on_grid(t, x, u_o) - d).max(axis=0)
        if starts is not None and goals is not None:
            goal = None if goal_learned else goals[rows[o]]
            t, x = model.generate(family.task[o], start=starts[rows[o]], goal=goal)
        own_clean[o] = np.abs(_on_grid(t, x, u_o) - family.clean_demos[o]).max(axis=0)
    n_eval = len(family.eval_task)
    u = np.linspace(0.0, 1.0, len(family.truth_times))
    out = {k: np.empty((n_eval, family.n_dofs)) for k in ("eval_max", "eval_mean", "end_pos",
                                                          "end_goal", "end_vel")}
    for i, (T, xs) in enumerate(zip(family.eval_task, family.truth, strict=True)):
        goal = None if goal_learned else xs[-1]
        t, x, xd = model.generate(T, start=xs[0], goal=goal, return_velocities=True)
        dev = np.abs(_on_grid(t, x, u) - xs)
        out["eval_max"][i] = dev.max(axis=0)
        out["eval_mean"][i] = dev.mean(axis=0)
        out["end_pos"][i] = np.abs(x[-1] - xs[-1])
        out["end_goal"][i] = np.abs(x[-1] - (xs[-1] if goal is not None else model_goal(model, T)))
        out["end_vel"][i] = np.abs(xd[-1])
    out["own"] = own
    out["own_clean"] = own_clean
    return out


def summarize(errors: dict[str, FloatArray], family: Family) -> dict[str, float]:
    """Scalar summary of :func:`evaluate` (absolute in the DOF's units; ``*_rel`` per range).

    Parameters
    ----------
    errors : dict of str -> ndarray
        What :func:`evaluate` returns for ``family``.
    family : Family
        Gives the DOF ranges, the noise level and the own-demo tolerance.

    Returns
    -------
    dict of str -> float
        ``own`` (worst demo and DOF), ``own_rel`` (worst of ``own / range``), ``own_clean``
        and ``own_clean_rel`` (the same against the noise-free demos), ``own_ok`` (1.0 if
        every DOF is within :attr:`Family.own_tolerance`: ``own_clean`` for the noisy families,
        ``own`` otherwise), ``interp`` / ``extrap``
        (mean over the tasks of the worst deviation over time and DOFs), ``interp_worst`` /
        ``extrap_worst`` (their maximum), ``interp_mean`` / ``extrap_mean`` (mean deviation
        over time, DOFs and tasks), ``interp_rel`` / ``extrap_rel`` (like ``interp`` with the
        deviation divided by the DOF range first), ``end_pos``, ``end_pos_rel``, ``end_goal``,
        ``end_goal_rel`` and ``end_vel`` (worst task and DOF at ``t = tau``).
    """
    r = family.dof_ranges
    own = errors["own"]
    clean = errors.get("own_clean", own)
    judged = clean if family.noise_std > 0 else own
    out = {
        "own": float(own.max()),
        "own_rel": float((own / r).max()),
        "own_clean": float(clean.max()),
        "own_clean_rel": float((clean / r).max()),
        "own_ok": float(np.all(judged <= family.own_tolerance)),
        "end_pos": float(errors["end_pos"].max()),
        "end_pos_rel": float((errors["end_pos"] / r).max()),
        "end_vel": float(errors["end_vel"].max()),
    }
    if "end_goal" in errors:
        out["end_goal"] = float(errors["end_goal"].max())
        out["end_goal_rel"] = float((errors["end_goal"] / r).max())
    for kind, mask in (("interp", family.interp), ("extrap", family.extrap)):
        em = errors["eval_max"][mask]
        out[kind] = float(em.max(axis=1).mean())
        out[f"{kind}_worst"] = float(em.max())
        out[f"{kind}_mean"] = float(errors["eval_mean"][mask].mean())
        out[f"{kind}_rel"] = float((em / r).max(axis=1).mean())
    return out


# ------------------------------------------------------------------------------------------------
# pose families: positions and unit-quaternion orientations (tpdmp.estimators.pose.PoseDMP)
#
# Kept out of FAMILY_NAMES (the benchmarks there compare every column as a plain DOF); they
# joined after the split, nothing was tuned on them (half 'validate'). Columns x, y, z (m) and
# qw, qx, qy, qz.
_P0 = np.array([0.45, -0.25, 0.35])
#: the tool's start orientation: 90 degrees about x (pointing sideways), independent of T
_Q_TOOL = np.array([np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0])


def _qexp(v: FloatArray) -> FloatArray:
    from ..core import _quaternion as qt

    return qt.exp(v)


def _pour_pose(goal: FloatArray, u: FloatArray) -> FloatArray:
    """Carry a jug from ``_P0`` to above the cup at ``goal = (x, y)``, turning to face it (yaw
    ``atan2(y, x)``, linear in ``mj``) and tilting to pour late (``beta mj^2`` about the tool's
    x axis, ``beta = 0.6 + 1.8 |goal|``), with a roll wobble ``0.15 sin(pi mj)^2`` about its y
    axis; lift ``0.08 sin(pi mj)^2``."""
    from ..core import _quaternion as qt

    m = minimum_jerk(u)
    pg = np.array([goal[0], goal[1], 0.25])
    pos = _P0 + (pg - _P0) * m[:, None]
    pos[:, 2] += 0.08 * _bump(m)
    yaw = np.arctan2(goal[1], goal[0])
    beta = 0.6 + 1.8 * float(np.hypot(goal[0], goal[1]))
    z = np.zeros_like(m)
    q_yaw = _qexp(np.stack([z, z, 0.5 * yaw * m], axis=1))
    q_local = _qexp(np.stack([0.5 * beta * m**2, 0.075 * _bump(m), z], axis=1))
    q = qt.mul(qt.mul(q_yaw, _Q_TOOL), q_local)
    return np.hstack([pos, q])


def _pour1(T: FloatArray, u: FloatArray) -> FloatArray:
    return _pour_pose(np.array([T[0], 0.25]), u)


def _pour2(T: FloatArray, u: FloatArray) -> FloatArray:
    return _pour_pose(np.array([T[0], T[1]]), u)


_POSE_BUILDERS: dict[str, Callable[[], Family]] = {
    "pour1": lambda: _make(
        "pour1", "validate", "pose (x, y, z, qw, qx, qy, qz): carry a jug to the cup at x = T, "
        "turn to face it and tilt to pour, tilt growing with the distance", ["nonlinear", "goal"],
        _pour1, [0.30, 0.45, 0.60], durations=2.0, dt=0.01, units="m and rad", goal=True),
    "pour2": lambda: _make(
        "pour2", "validate", "pose: carry a jug to the cup at (x, y) = T, turn to face it and "
        "tilt to pour", ["nonlinear", "goal"], _pour2,
        _corners([0.30, 0.10], [0.60, 0.40], [[0, 0], [1, 0], [0, 1], [1, 1]]),
        durations=2.0, dt=0.01, units="m and rad", goal=True),
}

#: names of the pose families (:func:`get_pose_family`), not in :data:`FAMILY_NAMES`
POSE_FAMILY_NAMES: tuple[str, ...] = tuple(_POSE_BUILDERS)


@cache
def get_pose_family(name: str) -> Family:
    """The pose family ``name`` (positions and unit quaternions, 7 columns), built once.

    Parameters
    ----------
    name : str
        One of :data:`POSE_FAMILY_NAMES`.

    Returns
    -------
    Family
        Its ``demos`` and ``truth`` have the columns ``x, y, z, qw, qx, qy, qz``; evaluate it
        with :func:`evaluate_pose`.
    """
    if name not in _POSE_BUILDERS:
        raise ValueError(f"name must be one of {POSE_FAMILY_NAMES}, got {name!r}")
    return _POSE_BUILDERS[name]()


def evaluate_pose(model: Any, family: Family) -> dict[str, float]:
    """Position (m) and rotation-angle (rad) errors of a fitted pose model on a pose family.

    Like :func:`evaluate` / :func:`summarize` (own demos at their own ``T`` from their recorded
    start, the goal predicted; evaluation tasks from the true start), with the orientation
    error the rotation angle between the generated and the true quaternion.

    Parameters
    ----------
    model : tpdmp.estimators.pose.PoseDMP
        Fitted, layout ``'pose'``.
    family : Family
        From :func:`get_pose_family`.

    Returns
    -------
    dict of str -> float
        ``own_pos`` / ``own_rot`` (worst demo and sample), ``interp_pos`` / ``interp_rot`` /
        ``extrap_pos`` / ``extrap_rot`` (mean over the tasks of the worst sample), and the
        ``*_worst`` of the last four.
    """
    from ..core import _quaternion as qt

    def errs(start: FloatArray, T: FloatArray, ref: FloatArray, u: FloatArray
             ) -> tuple[float, float]:
        t, x = model.generate(T, start=start)
        x = _on_grid(t, x, u)
        return (float(np.abs(x[:, :3] - ref[:, :3]).max()),
                float(qt.angle(qt.normalize(x[:, 3:]), ref[:, 3:]).max()))

    out: dict[str, float] = {}
    own = [errs(d[0], family.task[o], d, (td - td[0]) / (td[-1] - td[0]))
           for o, (d, td) in enumerate(zip(family.demos, family.times, strict=True))]
    out["own_pos"], out["own_rot"] = (float(v) for v in np.max(own, axis=0))
    u = np.linspace(0.0, 1.0, len(family.truth_times))
    ev = np.array([errs(xs[0], T, xs, u) for T, xs in zip(family.eval_task, family.truth,
                                                         strict=True)])
    for kind, mask in (("interp", family.interp), ("extrap", family.extrap)):
        for j, what in enumerate(("pos", "rot")):
            out[f"{kind}_{what}"] = float(ev[mask, j].mean())
            out[f"{kind}_{what}_worst"] = float(ev[mask, j].max())
    return out
