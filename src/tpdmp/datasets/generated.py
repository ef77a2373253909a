r"""Seeded generator of evaluation families and their tune / validate / sealed split (issue 18).

Why
---
The hand-made families of :mod:`tpdmp.datasets.families` are few, and their validation half has
been looked at while the defaults and the calibrated band were built. An extrapolation rule
judged on them is judged on data it has seen. This module draws many more families from one
seed, with the same kind of ground truth (a generator ``x(u; T)`` of the whole motion, so the
truth is known at every task value), and splits them by a seeded hash into three halves:
*tune* and *validate* may be looked at, *sealed* is run once, by ``benchmarks/sealed.py``, after
the rule under test and the split were committed (``benchmarks/results/sealed/README.md``).

The law of a family
-------------------
With ``m = mj(u)`` the minimum-jerk profile (:func:`tpdmp.datasets.families.minimum_jerk`) and
``z = c . (T - T_c) / h + z0`` a task coordinate (``T_c`` the centre and ``h`` the half-range
per dimension of the demos' task values, ``c`` a random unit vector, ``z0`` uniform in
``[-0.5, 0.5]``; over the demos ``|z - z0| <= 1`` for one task dimension, ``<= sqrt(n_task_dims)``
otherwise)::

    x(u; T) = x0 + (g(T) - x0) m + sum_k A_k (b_k + f(z_k)) phi_k(m)
    g(T)    = g0 + G f_g(z_g)            (G = 0: the goal is fixed)

with ``phi_1(m) = sin(pi m)^2`` (a bump) and ``phi_2(m) = sin(2 pi m) sin(pi m)`` (a swing), both
0 with zero slope at both ends, so every motion starts and ends at rest and every start is
independent of ``T``. The shapes ``f`` (forcing) and ``f_g`` (goal) are one of

* ``linear``: ``z``;
* ``quadratic``: ``z + 0.6 z^2`` (monotone over the demos in 1-D, turning below ``z = -0.83``);
* ``tanh``: ``tanh(1.5 z)`` (saturating);
* ``sin``: ``sin(2.2 z)`` (non-monotone: turns at ``|z| = 0.71``, inside the demos).

The shift ``z0`` breaks a symmetry the first version of this generator had (``z0 = 0``): with
the demos placed symmetrically about their centre (a box's corners, a 3x2 grid) an odd shape
(linear, tanh, sin) satisfies ``f(z) + f(-z) = 0``, so every demo is the affine combination of the
others that a linear model predicts, and a leave-one-demo-out error is zero however nonlinear the
law is beyond the demos (found on the tune half: ``results/sealed/tune_generator_v1.md``).

A family is **nonlinear in T** (tag ``'nonlinear'``) when its forcing or its goal shape is not
linear, else ``'linear'``.

What is drawn (:func:`generated_families`)
------------------------------------------
:data:`N_FAMILIES` families, ``g00`` ... ``g35``. Family ``i`` has the (task dims, demos) pair
``LAYOUTS[i % 9]`` (1-D with 2, 3, 4, 6 demos; 2-D with 3, 4, 6; 3-D with 4, 6) and the forcing
shape ``SHAPES[i % 4]``: every pair of the two appears exactly once. Drawn from the seed: the goal
shape (fixed goal in 2 of 5, else one of the four shapes; the family then has the tag ``'goal'``
and must learn its goals), joint space (``'joint'``, rad, 2-4 DOFs of about 1 rad) or task space
(``'task-space'``, m, 1-3 DOFs of about 0.3 m), one or two forcing terms, unequal durations
(``'durations'``, 0.8-1.6 s) in 2 of 5, 1 mm (1 mrad) Gaussian sensor noise (``'noise'``) in 3
of 10, the demos' task values (1-D: the ends of a random interval and random points inside;
2-D: a triangle, the box's corners or a 3x2 grid; 3-D: a tetrahedron's corners or six of the
box's corners) and their scale. Demos are sampled every 10 ms (at most 161 samples).

Evaluation tasks: those of :mod:`tpdmp.datasets.families` for the family's task dimension
(1-D: 9 inside, 4 per side up to half the range beyond; 2-D: the 5x5 grid reaching half the
range beyond the box; 3-D: centroid, midpoints, and the box expanded by half the range),
labelled by the library's **hull** distance (:func:`tpdmp.estimators._distance.task_distance`):
``'interp'`` at distance 0, ``'extrap'`` beyond. (The hand-made families label by the box; for
a triangle or tetrahedron of demos the box's corners are not demonstrated.) Every family's
extrapolation tasks reach at least 0.5 spreads from the hull.

The split (:func:`split`)
-------------------------
The names are ranked by ``sha256(f"{seed}:{name}")``; the first third is ``'tune'``, the second
``'validate'``, the last ``'sealed'`` (12 each). :attr:`Family.half` holds it.

Seeds
-----
:data:`SEED` = 18 is the committed draw; its sealed half was spent on the linear band.
:data:`FRESH_SEED` = 19 is a second draw of the same generator (the same laws and layouts,
new random settings, its own split), committed before its sealed half was run, for the band
that grows with the distance. Any seed gives a valid draw (``generated_families(seed)``).

Everything is deterministic from the seed; nothing prints.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from functools import cache
from typing import Any, NamedTuple

import numpy as np

from ..estimators._distance import task_distance
from .families import Family, FloatArray, _eval_1d, _eval_3d, _eval_grid, _make, minimum_jerk

#: the seed of the committed families and split (its sealed half was run once, for the
#: linear band: ``benchmarks/results/sealed/``)
SEED = 18
#: a fresh draw of the same generator (new families, new split), for the sealed test of the
#: band that grows with the distance (``benchmarks/results/sealed/seed19/``); seed 18's draw is
#: unchanged by it
FRESH_SEED = 19
#: how many families :func:`generated_families` draws
N_FAMILIES = 36
#: the three halves, in order
GEN_HALVES: tuple[str, str, str] = ("tune", "validate", "sealed")
#: shapes in T of the forcing terms and goals
SHAPES: tuple[str, ...] = ("linear", "quadratic", "tanh", "sin")
#: (task dims, demos) of family ``i``: ``LAYOUTS[i % len(LAYOUTS)]``
LAYOUTS: tuple[tuple[int, int], ...] = ((1, 2), (1, 3), (1, 4), (1, 6), (2, 3), (2, 4), (2, 6),
                                        (3, 4), (3, 6))
#: sampling period of the demos (s)
DT = 0.01
#: standard deviation of the sensor noise where a family has it (m or rad)
NOISE = 1e-3


def shape(name: str, z: FloatArray) -> FloatArray:
    """The shape ``f(z)`` called ``name`` (see the module docstring).

    Parameters
    ----------
    name : {'linear', 'quadratic', 'tanh', 'sin'}
    z : ndarray
        Task coordinate (any shape).

    Returns
    -------
    f : ndarray, same shape as ``z``
    """
    if name == "linear":
        return z
    if name == "quadratic":
        return z + 0.6 * z**2
    if name == "tanh":
        return np.tanh(1.5 * z)
    if name == "sin":
        return np.sin(2.2 * z)
    raise ValueError(f"name must be one of {SHAPES}, got {name!r}")


@dataclass(frozen=True, eq=False)
class Law:
    """The generator ``x(u; T)`` of one family (picklable; see the module docstring).

    Attributes
    ----------
    x0, g0, G : ndarray, shape (n_dofs,)
        Start, goal at ``z_g = 0``, and the goal's direction of motion (zeros: fixed goal).
    goal_shape : str
        One of :data:`SHAPES`, or 'fixed'.
    goal_dir : ndarray, shape (n_task_dims,)
        Unit vector ``c`` of the goal's task coordinate.
    goal_shift : float
        ``z0`` of the goal's task coordinate.
    forcing_shape : str
        One of :data:`SHAPES`.
    amp : ndarray, shape (n_terms, n_dofs)
        ``A_k`` (term 0 the bump, term 1 the swing).
    offset : ndarray, shape (n_terms,)
        ``b_k``.
    dirs : ndarray, shape (n_terms, n_task_dims)
        Unit vectors of the forcing terms' task coordinates.
    shifts : ndarray, shape (n_terms,)
        Their ``z0``.
    centre, half_range : ndarray, shape (n_task_dims,)
        ``T_c`` and ``h``.
    """

    x0: FloatArray
    g0: FloatArray
    G: FloatArray
    goal_shape: str
    goal_dir: FloatArray
    goal_shift: float
    forcing_shape: str
    amp: FloatArray
    offset: FloatArray
    dirs: FloatArray
    shifts: FloatArray
    centre: FloatArray
    half_range: FloatArray

    def __call__(self, T: FloatArray, u: FloatArray) -> FloatArray:
        """``x(u; T)``: ``T`` shape (n_task_dims,), ``u`` shape (n,) -> shape (n, n_dofs)."""
        s = (np.asarray(T, dtype=float) - self.centre) / self.half_range
        m = minimum_jerk(np.asarray(u, dtype=float))
        g = self.g0 if self.goal_shape == "fixed" else (
            self.g0 + self.G * shape(self.goal_shape, np.asarray(self.goal_dir @ s + self.goal_shift)))
        x = self.x0 + (g - self.x0) * m[:, None]
        bases = (np.sin(np.pi * m) ** 2, np.sin(2.0 * np.pi * m) * np.sin(np.pi * m))
        for k in range(len(self.amp)):
            a = self.offset[k] + shape(self.forcing_shape,
                                            np.asarray(self.dirs[k] @ s + self.shifts[k]))
            x = x + self.amp[k] * a * bases[k][:, None]
        return x


class _Spec(NamedTuple):
    task: FloatArray
    durations: FloatArray
    units: str
    goal: bool
    noise: float
    noise_seed: int
    properties: list[str]
    description: str


def hull_labels(eval_task: FloatArray, task: FloatArray) -> tuple[str, ...]:
    """'interp' at hull distance 0 (:func:`tpdmp.estimators._distance.task_distance`), else 'extrap'.

    Parameters
    ----------
    eval_task : ndarray, shape (n_eval, n_task_dims)
    task : ndarray, shape (n_demos, n_task_dims)

    Returns
    -------
    kinds : tuple of str, length n_eval
    """
    return tuple("interp" if d == 0 else "extrap" for d in task_distance(task, eval_task))


def _unit(rng: np.random.Generator, d: int) -> FloatArray:
    v = rng.normal(size=d)
    return v / np.linalg.norm(v)


def _demo_tasks(rng: np.random.Generator, d: int, n: int) -> FloatArray:
    """Task values of ``n`` demos in ``d`` dimensions (unit-box pattern, then scaled)."""
    if d == 1:
        z = np.r_[0.0, np.sort(rng.uniform(0.1, 0.9, n - 2)), 1.0][:, None]
    elif d == 2:
        z = {3: [[0, 0], [1, 0], [0.3, 1]],
             4: [[0, 0], [1, 0], [0, 1], [1, 1]],
             6: [[0, 0], [0.5, 0], [1, 0], [0, 1], [0.5, 1], [1, 1]]}[n]
    else:
        z = {4: [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]],
             6: [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1], [1, 1, 0]]}[n]
    lo = rng.uniform(-1.0, 1.0, d)
    r = rng.uniform(0.1, 1.0, d)
    return np.round(lo + np.asarray(z, dtype=float) * r, 4)


def _draw(i: int, rng: np.random.Generator) -> tuple[_Spec, Law]:
    """Family ``i``'s settings and law (consumes ``rng`` in a fixed order)."""
    d, n = LAYOUTS[i % len(LAYOUTS)]
    forcing = SHAPES[i % len(SHAPES)]
    goal = "fixed" if rng.uniform() < 0.4 else SHAPES[int(rng.integers(len(SHAPES)))]
    joint = bool(rng.uniform() < 0.5)
    n_dofs = int(rng.integers(2, 5)) if joint else int(rng.integers(1, 4))
    scale = 1.0 if joint else 0.3
    n_terms = int(rng.integers(1, 3))
    unequal = bool(rng.uniform() < 0.4)
    noisy = bool(rng.uniform() < 0.3)
    task = _demo_tasks(rng, d, n)
    durations = (np.round(rng.uniform(0.8, 1.6, n), 2) if unequal
                 else np.full(n, float(np.round(rng.uniform(0.8, 1.6), 2))))
    lo, hi = task.min(axis=0), task.max(axis=0)
    x0 = rng.uniform(-1.0, 1.0, n_dofs) * scale
    g0 = x0 + rng.choice([-1.0, 1.0], n_dofs) * rng.uniform(0.3, 1.0, n_dofs) * scale
    G = (np.zeros(n_dofs) if goal == "fixed"
         else rng.choice([-1.0, 1.0], n_dofs) * rng.uniform(0.1, 0.3, n_dofs) * scale)
    law = Law(
        x0=x0, g0=g0, G=G, goal_shape=goal, goal_dir=_unit(rng, d), forcing_shape=forcing,
        amp=rng.choice([-1.0, 1.0], (n_terms, n_dofs)) * rng.uniform(0.1, 0.4, (n_terms, n_dofs))
        * scale, offset=rng.uniform(-0.5, 0.5, n_terms),
        dirs=np.array([_unit(rng, d) for _ in range(n_terms)]),
        goal_shift=float(rng.uniform(-0.5, 0.5)), shifts=rng.uniform(-0.5, 0.5, n_terms),
        centre=(lo + hi) / 2, half_range=(hi - lo) / 2)
    props = ["linear" if forcing == goal == "linear" or (forcing == "linear" and goal == "fixed")
             else "nonlinear", f"forcing-{forcing}", f"goal-{goal}",
             "joint" if joint else "task-space"]
    if goal != "fixed":
        props.append("goal")
    if unequal:
        props.append("durations")
    if noisy:
        props.append("noise")
    spec = _Spec(task, durations, "rad" if joint else "m", goal != "fixed",
                 NOISE if noisy else 0.0, int(rng.integers(2**31)), props,
                 f"{n_dofs}-DOF {'joint' if joint else 'task'}-space motion, {d}-D task, "
                 f"{n} demos; {n_terms} forcing term(s) {forcing} in T; goal {goal}"
                 + (" in T" if goal != "fixed" else "")
                 + ("; unequal durations" if unequal else "")
                 + ("; 1 mm/mrad noise" if noisy else ""))
    return spec, law


def split(names: list[str] | tuple[str, ...], seed: int = SEED) -> dict[str, str]:
    """The seeded-hash split of ``names`` into :data:`GEN_HALVES` (thirds by hash rank).

    Parameters
    ----------
    names : sequence of str
    seed : int

    Returns
    -------
    dict of str -> str
        ``{name: half}``; the halves differ in size by at most one.
    """
    ranked = sorted(names, key=lambda s: hashlib.sha256(f"{seed}:{s}".encode()).hexdigest())
    n = len(ranked)
    return {s: GEN_HALVES[min(3 * k // n, 2)] for k, s in enumerate(ranked)}


@cache
def generated_families(seed: int = SEED, n_families: int = N_FAMILIES) -> tuple[Family, ...]:
    """Draw the families (built once per seed and process; their arrays are read-only).

    Parameters
    ----------
    seed : int
        Seeds the draw and the split.
    n_families : int
        At least 1; :data:`N_FAMILIES` for the committed set.

    Returns
    -------
    tuple of Family
        In name order ``g00``, ``g01``, ...; :attr:`Family.half` from :func:`split`.
    """
    if int(n_families) != n_families or n_families < 1:
        raise ValueError(f"n_families must be a positive integer, got {n_families!r}")
    rng = np.random.default_rng(seed)
    names = [f"g{i:02d}" for i in range(int(n_families))]
    halves = split(names, seed)
    out = []
    for i, name in enumerate(names):
        spec, law = _draw(i, rng)
        E = {1: _eval_1d, 2: _eval_grid, 3: _eval_3d}[spec.task.shape[1]](spec.task)
        out.append(_make(
            name, halves[name], spec.description, spec.properties, law, spec.task,
            durations=list(spec.durations), dt=DT, units=spec.units, goal=spec.goal,
            noise=spec.noise, seed=spec.noise_seed,
            evaluation=(E, hull_labels(E, spec.task))))
    return tuple(out)


def generated(half: str | None = None, seed: int = SEED) -> list[Family]:
    """The families of one half (or all) of the committed draw.

    Parameters
    ----------
    half : {'tune', 'validate', 'sealed'}, optional
    seed : int

    Returns
    -------
    list of Family
    """
    return of_half(generated_families(seed), half)


def of_half(families: Any, half: str | None) -> list[Family]:
    """The families of one half of a draw, in their order.

    Parameters
    ----------
    families : iterable of Family
    half : {'tune', 'validate', 'sealed'} or None
        None: all of them.

    Returns
    -------
    list of Family
    """
    if half is not None and half not in GEN_HALVES:
        raise ValueError(f"half must be one of {GEN_HALVES} or None, got {half!r}")
    return [f for f in families if half is None or f.half == half]
