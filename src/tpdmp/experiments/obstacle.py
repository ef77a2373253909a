r"""Simulated variable-height obstacle avoidance (Pervez & Lee 2018, Sect. 6.1; docs/method.rst §7).

A planar point-to-point reach from ``(0, 0)`` to ``(0.5, 0)`` over an obstacle; the task parameter
``T`` is the desired maximum height of the trajectory. Two demonstrations (``T = 0.0903`` and
``0.1598``, 200 samples, 1 s) are synthesised (docs/method.rst §7.1, our choice)::

    u = t / duration,   mj(u) = 10 u^3 - 15 u^4 + 6 u^5
    x = 0.5 mj(u)
    y = T sin(pi mj(u))^p,   p = 2 ('bump') or p(T) = 2 + 10 (T - 0.0903) ('shape')

The peak is exactly ``T`` (at ``u = 1/2``) and the motion starts and ends at rest. In 'shape' the
forcing term is no longer linear in ``T``.

Evaluation [paper]: 50 heights ``linspace(0.0903, 0.0903 + 2.5 (0.1598 - 0.0903), 50)``, the first
20 interpolation and the last 30 extrapolation, error ``|T - max_t y(t)|``, mean (ME) and standard
deviation (SD, ``ddof=1``) of the errors (Table 2, whose numbers are missing from the paper). We
also report the errors at the demonstrated heights ("own-T").

Varying height [paper + ours, §7.2]: 20 runs from ``T_init = linspace(0.0903, 0.1577, 20)``; at
sample index ``floor((n - 1) / 3)`` (one third of the motion) the task parameter becomes
``1.5 T_init``; error ``|1.5 T_init - max_t y(t)|`` (Table 3, :data:`PAPER_TABLE3`).

Everything is deterministic and nothing here prints or plots; ``progress`` is an optional callback.
"""

from __future__ import annotations

import dataclasses
import math
import pickle
import time
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from functools import partial
from multiprocessing import get_all_start_methods, get_context
from typing import Any

import numpy as np

from ..validation import FloatArray, as_finite_array, check_int, check_positive

#: demonstrated heights of the paper's obstacle experiment (m)
OBSTACLE_TASK_VALUES: tuple[float, float] = (0.0903, 0.1598)
#: demo families: proportional bump (docs/method.rst §7.1) and the non-proportional shape variant
FAMILIES: tuple[str, str] = ("bump", "shape")
#: evaluation grid: number of heights, interpolation count, extent factor (paper Sect. 6.1)
N_GRID, N_INTERP, GRID_FACTOR = 50, 20, 2.5
#: varying-height experiment: number of runs, last initial height, height factor (Sect. 6.1)
N_VARYING, VARYING_LAST, VARYING_FACTOR = 20, 0.1577, 1.5
START, GOAL = (0.0, 0.0), (0.5, 0.0)

#: Table 3 of the paper (ME / SD in m), height changed during execution
PAPER_TABLE3: dict[str, dict[str, float]] = {
    "GMR1S": {"me": 0.0038, "sd": 0.0029},
    "LWR2S": {"me": 0.0329, "sd": 0.0253},
    "GPR1S": {"me": 0.0239, "sd": 0.0221},
    "GPR2S": {"me": 0.0532, "sd": 0.0342},
    "TP-GMM": {"me": 0.0129, "sd": 0.0035},
}
#: which paper column each of our method names corresponds to
PAPER_COLUMN: dict[str, str] = {
    "GMR1S": "GMR1S",
    "GMR1S (paper procedure)": "GMR1S",
    "LWR2S": "LWR2S",
    "GPR1S": "GPR1S",
    "GPR2S": "GPR2S",
    "TP-GMM": "TP-GMM",
}
#: the paper's comparison methods and our GMR1S ablations (for the extrapolation claim)
PAPER_BASELINES: tuple[str, ...] = ("LWR2S", "GPR1S", "GPR2S", "TP-GMM")
ABLATIONS: tuple[str, ...] = ("GMR1S no DAEM", "GMR1S no incomplete data")

ProgressFn = Callable[[int, int, str], None]
Factory = Callable[[], Any]


# ------------------------------------------------------------------------------------------------
# demonstrations and grids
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
    """Exponent ``p`` of ``y = T sin(pi mj)^p``: 2 ('bump') or ``2 + 10 (T - 0.0903)`` ('shape')."""
    if family == "bump":
        return 2.0
    if family == "shape":
        return 2.0 + 10.0 * (T - OBSTACLE_TASK_VALUES[0])
    raise ValueError(f"family must be one of {FAMILIES}, got {family!r}")


def obstacle_demos(
    family: str = "bump", task_values: Any = OBSTACLE_TASK_VALUES, n_steps: int = 200,
    duration: float = 1.0,
) -> list[FloatArray]:
    r"""Synthetic obstacle-avoidance demonstrations (docs/method.rst §7.1).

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
    """Initial heights of the varying-height runs, ``linspace(0.0903, 0.1577, 20)`` (shape (n,))."""
    return np.linspace(OBSTACLE_TASK_VALUES[0], last, check_int(n, "n", minimum=2))


def switch_index(n_steps: int) -> int:
    """Sample index ``floor((n_steps - 1) / 3)`` at which the height changes (docs/method.rst §7.2)."""
    return (check_int(n_steps, "n_steps", minimum=2) - 1) // 3


def varying_task_sequence(
    T_init: float, n_steps: int, factor: float = VARYING_FACTOR
) -> FloatArray:
    """Per-step task parameters ``T_init`` before :func:`switch_index`, ``factor T_init`` after.

    Returns
    -------
    task : ndarray, shape (n_steps, 1)
    """
    seq = np.full((check_int(n_steps, "n_steps", minimum=2), 1), float(T_init))
    seq[switch_index(n_steps):] *= factor
    return seq


def error_stats(errors: Any) -> tuple[float, float]:
    """Mean absolute error and its standard deviation (``ddof=1``, MATLAB ``std``).

    Parameters
    ----------
    errors : array_like, shape (n,)

    Returns
    -------
    me, sd : float
        NaN when an error is NaN (a failed method); ``sd`` is NaN for a single value.
    """
    e = np.abs(np.asarray(errors, dtype=float).ravel())
    if e.size == 0:
        raise ValueError("errors must not be empty")
    return float(e.mean()), (float(e.std(ddof=1)) if e.size > 1 else float("nan"))


# ------------------------------------------------------------------------------------------------
# methods
def default_methods() -> dict[str, Factory]:
    """The compared methods, in display order: name -> factory of an unfitted estimator.

    * ``"GMR1S"``: :class:`tpdmp.TPDMP` with the library defaults.
    * ``"GMR1S (paper procedure)"``: ``TPDMP(**PAPER_PROCEDURE)`` (K = 6, W = 15, EM to
      convergence per temperature, time-segment initialisation).
    * ``"GMR1S no DAEM"`` (``betas=[1.0]``) and ``"GMR1S no incomplete data"`` ablations of the
      paper's model (:data:`tpdmp.PAPER_MODEL`, the library's DMP constants).
    * ``"LWR2S"`` (5 task kernels, 10 basis functions), ``"GPR1S"``, ``"GPR2S"`` (10 basis
      functions), ``"TP-GMM"`` (3 obstacle frames, 4 components): the paper's baselines.
    * ``"Linear2S (not in paper)"``: ``theta`` affine in ``T`` (10 basis functions).

    The factories are picklable (classes and :func:`functools.partial`), so the runner can fit
    them in worker processes.

    Returns
    -------
    dict of str -> callable
    """
    from ..baselines import GPR1S, GPR2S, LWR2S, TPGMM, Linear2S, obstacle_frames
    from ..model import PAPER_MODEL, PAPER_PROCEDURE, TPDMP

    return {
        "GMR1S": TPDMP,
        "GMR1S (paper procedure)": partial(TPDMP, **PAPER_PROCEDURE),
        "GMR1S no DAEM": partial(TPDMP, **PAPER_MODEL, betas=[1.0]),
        "GMR1S no incomplete data": partial(TPDMP, **PAPER_MODEL, incomplete_data=False),
        "LWR2S": partial(LWR2S, n_basis=10, n_task_kernels=5),
        "GPR1S": GPR1S,
        "GPR2S": partial(GPR2S, n_basis=10),
        "TP-GMM": partial(TPGMM, n_components=4, frames=obstacle_frames),
        "Linear2S (not in paper)": partial(Linear2S, n_basis=10),
    }


# ------------------------------------------------------------------------------------------------
# results
def _jsonable(value: Any) -> Any:
    """Plain-JSON version of numbers, arrays, containers; NaN/inf -> None; others -> str."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else None
    if value is None or isinstance(value, str):
        return value
    name = getattr(value, "__qualname__", None)
    if name is not None:
        return f"{getattr(value, '__module__', '')}.{name}"
    return repr(value)


@dataclass
class VaryingResult:
    """Height changed during execution (paper Sect. 6.1, Table 3, Fig. 9; docs/method.rst §7.2).

    Attributes
    ----------
    initial : ndarray, shape (n_runs,)
        Initial heights ``T_init``.
    final : ndarray, shape (n_runs,)
        Desired heights after the switch, ``1.5 T_init``.
    switch_index : int
        First sample index with the new height.
    times : ndarray, shape (n_steps,)
    methods : list of str
    heights : dict of str -> ndarray, shape (n_runs,)
        Achieved ``max_t y(t)`` with the switch.
    constant_heights : dict of str -> ndarray, shape (n_runs,)
        Achieved height when the task parameter stays at ``T_init`` (reference for the rise).
    errors : dict of str -> ndarray, shape (n_runs,)
        ``|final - heights|``.
    trajectories : dict of str -> ndarray, shape (n_runs, n_steps, 2)
    table : dict of str -> dict
        ``{'me': ..., 'sd': ...}`` per method (m).
    """

    initial: FloatArray
    final: FloatArray
    switch_index: int
    times: FloatArray
    methods: list[str] = field(default_factory=list)
    heights: dict[str, FloatArray] = field(default_factory=dict)
    constant_heights: dict[str, FloatArray] = field(default_factory=dict)
    errors: dict[str, FloatArray] = field(default_factory=dict)
    trajectories: dict[str, FloatArray] = field(default_factory=dict)
    table: dict[str, dict[str, float]] = field(default_factory=dict)

    def paper(self, name: str) -> dict[str, float] | None:
        """The paper's Table 3 entry for method ``name`` (or None if the paper has none)."""
        col = PAPER_COLUMN.get(name)
        return None if col is None else PAPER_TABLE3[col]

    def to_dict(self, include_trajectories: bool = False) -> dict[str, Any]:
        """JSON-serialisable summary (NaN -> None)."""
        out = {
            "initial": self.initial, "final": self.final, "switch_index": self.switch_index,
            "methods": self.methods, "table": self.table, "heights": self.heights,
            "constant_heights": self.constant_heights, "errors": self.errors,
            "paper_table3": PAPER_TABLE3,
            "paper_column": {m: PAPER_COLUMN[m] for m in self.methods if m in PAPER_COLUMN},
        }
        if include_trajectories:
            out["times"] = self.times
            out["trajectories"] = self.trajectories
        return _jsonable(out)


@dataclass
class ObstacleResult:
    """Results of the obstacle experiment for one demo family (paper Table 2, Figs. 6-8).

    Attributes
    ----------
    family : str
    task_values : ndarray, shape (n_demos,)
        Demonstrated heights.
    demos : list of ndarray, each shape (n_steps, 2)
    grid : ndarray, shape (n_grid,)
        Evaluation heights; the first ``n_interp`` are interpolation.
    n_interp : int
    times : ndarray, shape (n_steps,)
    methods : list of str
        In the order they were given.
    heights, errors : dict of str -> ndarray, shape (n_grid,)
        Achieved ``max_t y(t)`` and ``|T - max_t y(t)|``.
    own_errors : dict of str -> ndarray, shape (n_demos,)
        Errors at the demonstrated heights.
    trajectories : dict of str -> ndarray, shape (n_grid, n_steps, 2)
    table : dict of str -> dict
        ``interp_me, interp_sd, extrap_me, extrap_sd, own_me, own_max`` per method (m).
    fit_times : dict of str -> float
        Seconds spent in ``fit`` (wall clock, in the process that fitted it).
    models : dict of str -> fitted estimator
    params : dict of str -> dict
        Hyper-parameters of each model.
    warnings : dict of str -> list of str
        Warnings raised while fitting / generating (deduplicated).
    failures : dict of str -> str
        Methods that raised; their errors are NaN.
    varying : VaryingResult or None
    """

    family: str
    task_values: FloatArray
    demos: list[FloatArray]
    grid: FloatArray
    n_interp: int
    times: FloatArray
    methods: list[str] = field(default_factory=list)
    heights: dict[str, FloatArray] = field(default_factory=dict)
    errors: dict[str, FloatArray] = field(default_factory=dict)
    own_errors: dict[str, FloatArray] = field(default_factory=dict)
    trajectories: dict[str, FloatArray] = field(default_factory=dict)
    table: dict[str, dict[str, float]] = field(default_factory=dict)
    fit_times: dict[str, float] = field(default_factory=dict)
    models: dict[str, Any] = field(default_factory=dict)
    params: dict[str, dict[str, Any]] = field(default_factory=dict)
    warnings: dict[str, list[str]] = field(default_factory=dict)
    failures: dict[str, str] = field(default_factory=dict)
    varying: VaryingResult | None = None

    @property
    def interp_grid(self) -> FloatArray:
        """Interpolation heights, shape (n_interp,)."""
        return self.grid[: self.n_interp]

    @property
    def extrap_grid(self) -> FloatArray:
        """Extrapolation heights, shape (n_grid - n_interp,)."""
        return self.grid[self.n_interp:]

    def to_dict(self, include_trajectories: bool = False) -> dict[str, Any]:
        """JSON-serialisable summary (NaN -> None); models are summarised by their parameters.

        Parameters
        ----------
        include_trajectories : bool
            Also include the demos, times and all generated trajectories (large).
        """
        out: dict[str, Any] = {
            "family": self.family,
            "task_values": self.task_values,
            "grid": self.grid,
            "n_interp": self.n_interp,
            "methods": self.methods,
            "table": self.table,
            "ranking": ranking(self),
            "heights": self.heights,
            "errors": self.errors,
            "own_errors": self.own_errors,
            "fit_times": self.fit_times,
            "params": self.params,
            "model_classes": {k: type(m).__name__ for k, m in self.models.items()},
            "warnings": self.warnings,
            "failures": self.failures,
            "varying": None if self.varying is None else self.varying.to_dict(include_trajectories),
        }
        if include_trajectories:
            out["times"] = self.times
            out["demos"] = self.demos
            out["trajectories"] = self.trajectories
        return _jsonable(out)


def ranking(result: ObstacleResult) -> list[tuple[str, float]]:
    """Methods sorted by extrapolation ME (best first; failed methods last).

    Parameters
    ----------
    result : ObstacleResult

    Returns
    -------
    list of (name, extrapolation ME in m)
    """
    rows = [(m, float(result.table[m]["extrap_me"])) for m in result.methods]
    return sorted(rows, key=lambda r: (not math.isfinite(r[1]), r[1]))


# ------------------------------------------------------------------------------------------------
# running
@dataclass
class _MethodRun:
    """Everything measured for one method on one family (returned from worker processes)."""

    family: str
    name: str
    model: Any = None
    fit_time: float = float("nan")
    heights: FloatArray | None = None
    own_heights: FloatArray | None = None
    trajectories: FloatArray | None = None
    varying_heights: FloatArray | None = None
    constant_heights: FloatArray | None = None
    varying_trajectories: FloatArray | None = None
    warnings: list[str] = field(default_factory=list)
    failure: str | None = None


def _max_height(model: Any, task: Any, n_steps: int) -> tuple[float, FloatArray]:
    _, x = model.generate(task, n_steps=n_steps)[:2]
    x = np.asarray(x, dtype=float)
    if x.shape != (n_steps, 2):
        raise ValueError(f"generate returned positions of shape {x.shape}, expected ({n_steps}, 2)")
    return float(x[:, 1].max()), x


def _run_method(
    family: str, name: str, factory: Factory, task_values: FloatArray, grid: FloatArray,
    initial: FloatArray, n_steps: int, duration: float, varying: bool,
) -> _MethodRun:
    """Fit one method on one family and evaluate it on the grid (and the varying runs)."""
    run = _MethodRun(family, name)
    demos = obstacle_demos(family, task_values, n_steps, duration)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            model = factory()
            t0 = time.perf_counter()
            model.fit(demos, task_values[:, None])
            run.fit_time = time.perf_counter() - t0
            run.model = model
            hs, trajs = zip(*(_max_height(model, [T], n_steps) for T in grid), strict=True)
            run.heights = np.array(hs)
            run.trajectories = np.array(trajs)
            run.own_heights = np.array([_max_height(model, [T], n_steps)[0] for T in task_values])
            if varying:
                vh, vt, ch = [], [], []
                for T in initial:
                    h, x = _max_height(model, varying_task_sequence(T, n_steps), n_steps)
                    vh.append(h)
                    vt.append(x)
                    ch.append(_max_height(model, [T], n_steps)[0])
                run.varying_heights = np.array(vh)
                run.varying_trajectories = np.array(vt)
                run.constant_heights = np.array(ch)
        except Exception as exc:  # a failing method is reported, not fatal for the benchmark
            run.failure = f"{type(exc).__name__}: {exc}"
    seen: dict[str, None] = {}
    for w in caught:
        seen.setdefault(f"{w.category.__name__}: {w.message}", None)
    run.warnings = list(seen)[:20]
    return run


def _estimator_key(factory: Factory) -> str | None:
    """Identity of the estimator a factory builds (class and hyper-parameters), or None."""
    try:
        est = factory()
        params = est.get_params()
        return f"{type(est).__module__}.{type(est).__qualname__}{sorted(params.items())!r}"
    except Exception:
        return None


def _duplicates(methods: Mapping[str, Factory]) -> dict[str, str]:
    """Map each method that builds the same estimator as an earlier one to that earlier name."""
    first: dict[str, str] = {}
    same: dict[str, str] = {}
    for name, fac in methods.items():
        key = _estimator_key(fac)
        if key is None:
            continue
        if key in first:
            same[name] = first[key]
        else:
            first[key] = name
    return same


def _picklable(obj: Any) -> bool:
    try:
        pickle.dumps(obj)
    except Exception:
        return False
    return True


def _limit_threads() -> None:  # pragma: no cover - runs in worker processes
    """Worker initializer: one BLAS thread per process (the pool supplies the parallelism)."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return
    threadpool_limits(1)


def _nan(n: int) -> FloatArray:
    return np.full(n, np.nan)


def _assemble(
    family: str, names: Sequence[str], runs: Mapping[str, _MethodRun], task_values: FloatArray,
    grid: FloatArray, initial: FloatArray, n_steps: int, duration: float, varying: bool,
) -> ObstacleResult:
    times = np.linspace(0.0, duration, n_steps)
    res = ObstacleResult(family=family, task_values=task_values,
                         demos=obstacle_demos(family, task_values, n_steps, duration),
                         grid=grid, n_interp=N_INTERP, times=times, methods=list(names))
    vres = (VaryingResult(initial=initial, final=VARYING_FACTOR * initial,
                          switch_index=switch_index(n_steps), times=times, methods=list(names))
            if varying else None)
    nan_traj = np.full((grid.size, n_steps, 2), np.nan)
    for name in names:
        run = runs[name]
        ok = run.failure is None
        if not ok:
            res.failures[name] = str(run.failure)
        h = run.heights if ok and run.heights is not None else _nan(grid.size)
        own = (run.own_heights if ok and run.own_heights is not None
               else _nan(task_values.size))
        res.heights[name] = h
        res.errors[name] = np.abs(grid - h)
        res.own_errors[name] = np.abs(task_values - own)
        res.trajectories[name] = run.trajectories if ok and run.trajectories is not None \
            else nan_traj
        res.fit_times[name] = float(run.fit_time)
        res.warnings[name] = list(run.warnings)
        if run.model is not None:
            res.models[name] = run.model
            try:
                res.params[name] = dict(run.model.get_params())
            except Exception:  # pragma: no cover - estimators without get_params
                res.params[name] = {}
        e = res.errors[name]
        i_me, i_sd = error_stats(e[:N_INTERP])
        x_me, x_sd = error_stats(e[N_INTERP:])
        oe = res.own_errors[name]
        res.table[name] = {"interp_me": i_me, "interp_sd": i_sd, "extrap_me": x_me,
                           "extrap_sd": x_sd, "own_me": float(oe.mean()),
                           "own_max": float(oe.max())}
        if vres is not None:
            vh = run.varying_heights if ok and run.varying_heights is not None \
                else _nan(initial.size)
            vres.heights[name] = vh
            vres.constant_heights[name] = (run.constant_heights if ok and run.constant_heights
                                           is not None else _nan(initial.size))
            vres.errors[name] = np.abs(vres.final - vh)
            vres.trajectories[name] = (run.varying_trajectories if ok and run.varying_trajectories
                                       is not None else np.full((initial.size, n_steps, 2),
                                                                np.nan))
            me, sd = error_stats(vres.errors[name])
            vres.table[name] = {"me": me, "sd": sd}
    res.varying = vres
    return res


def run_families(
    families: Iterable[str] = FAMILIES, methods: Mapping[str, Factory] | None = None,
    progress: ProgressFn | None = None, n_jobs: int = 1, varying: bool = True,
    n_steps: int = 200, duration: float = 1.0,
) -> dict[str, ObstacleResult]:
    """Run the obstacle experiment for several demo families, optionally in worker processes.

    Every (family, method) pair is one task: fit on the two demonstrations, generate the 50
    grid heights and the demonstrated heights, and (with ``varying``) the 20 varying-height runs.

    Parameters
    ----------
    families : iterable of {'bump', 'shape'}
    methods : mapping of str -> callable, optional
        Name -> factory of an unfitted estimator (``fit(demos, task_params)``,
        ``generate(task_params, n_steps=...) -> (times, positions)``); default
        :func:`default_methods`.
    progress : callable, optional
        ``progress(done, total, label)`` after each task (``label = 'family: method'``).
    n_jobs : int
        Worker processes (1: run in this process). Needs picklable factories; otherwise the
        tasks run in this process. Results do not depend on ``n_jobs`` (up to floating-point
        summation order in BLAS); fit times do (the workers share the CPU). Methods whose
        factories build the same class with the same hyper-parameters are fitted once and
        share the fitted model.
    varying : bool
        Also run the varying-height experiment (Table 3).
    n_steps : int
        Samples per demonstration and per generated trajectory.
    duration : float
        Movement duration in seconds.

    Returns
    -------
    dict of str -> ObstacleResult
        One per family, in the given order.
    """
    fams = list(families)
    if not fams:
        raise ValueError("families must not be empty")
    for f in fams:
        if f not in FAMILIES:
            raise ValueError(f"families must be drawn from {FAMILIES}, got {f!r}")
    if len(set(fams)) != len(fams):
        raise ValueError(f"families must be distinct, got {fams}")
    meths = dict(default_methods() if methods is None else methods)
    if not meths:
        raise ValueError("methods must not be empty")
    for name, fac in meths.items():
        if not callable(fac):
            raise ValueError(f"methods[{name!r}] must be a callable returning an estimator")
    n_jobs = check_int(n_jobs, "n_jobs")
    n_steps = check_int(n_steps, "n_steps", minimum=3)
    duration = check_positive(duration, "duration")
    if progress is not None and not callable(progress):
        raise ValueError("progress must be a callable progress(done, total, label) or None")
    task_values = np.asarray(OBSTACLE_TASK_VALUES, dtype=float)
    grid = obstacle_grid(task_values)
    initial = varying_initial_heights()
    # methods with identical estimators (e.g. library defaults == paper procedure) are fitted once
    same = _duplicates(meths)
    tasks = [(f, name) for f in fams for name in meths if name not in same]
    total = len(fams) * len(meths)
    args = (task_values, grid, initial, n_steps, duration, varying)
    runs: dict[tuple[str, str], _MethodRun] = {}

    def report(run: _MethodRun) -> None:
        for name in [run.name] + [d for d, src in same.items() if src == run.name]:
            runs[(run.family, name)] = dataclasses.replace(run, name=name)
            if progress is not None:
                progress(len(runs), total, f"{run.family}: {name}")

    if n_jobs > 1 and total > 1 and _picklable(meths):
        # fork (POSIX): no re-import of the caller's __main__, so scripts need no main guard
        ctx = get_context("fork" if "fork" in get_all_start_methods() else "spawn")
        with ProcessPoolExecutor(max_workers=min(n_jobs, total), mp_context=ctx,
                                 initializer=_limit_threads) as pool:
            futures = [pool.submit(_run_method, f, name, meths[name], *args)
                       for f, name in tasks]
            for fut in as_completed(futures):
                report(fut.result())
    else:
        for f, name in tasks:
            report(_run_method(f, name, meths[name], *args))
    return {f: _assemble(f, list(meths), {n: runs[(f, n)] for n in meths}, *args)
            for f in fams}


def run_obstacle(
    family: str = "bump", methods: Mapping[str, Factory] | None = None,
    progress: ProgressFn | None = None, n_jobs: int = 1, varying: bool = True,
    n_steps: int = 200, duration: float = 1.0,
) -> ObstacleResult:
    """Run the obstacle experiment (Table 2 and, with ``varying``, Table 3) for one family.

    Parameters
    ----------
    family : {'bump', 'shape'}
    methods, progress, n_jobs, varying, n_steps, duration :
        See :func:`run_families`.

    Returns
    -------
    ObstacleResult
    """
    if family not in FAMILIES:
        raise ValueError(f"family must be one of {FAMILIES}, got {family!r}")
    return run_families([family], methods, progress, n_jobs, varying, n_steps, duration)[family]
