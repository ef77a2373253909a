r"""Simulated variable-height obstacle avoidance (Pervez & Lee 2018, Sect. 6.1; Tables 2-3).

The demonstrations and grids are :mod:`tpdmp.datasets.obstacle` (re-exported here); this module
holds what is specific to the experiment, on the harness of :mod:`tpdmp.experiments._harness`.

Per demo family (``'bump'``, ``'shape'``) and method: fit on the two demonstrations, generate the
50 grid heights (the first 20 interpolation, the last 30 extrapolation) and the two demonstrated
heights ("own-T"); error ``|T - max_t y(t)|``, ME and SD (``ddof=1``) per kind (Table 2, whose
numbers are missing from the paper's text). Varying height (Table 3, :data:`PAPER_TABLE3`): 20
runs whose height becomes ``1.5 T_init`` after a third of the motion, error
``|1.5 T_init - max_t y(t)|``. Every generated motion also reports its end-point error
``|x(tau) - goal|`` and end speed ``|v(tau)|`` (not in the paper).

Cases of the harness schema: kinds ``interp``, ``extrap``, ``own`` and ``varying``; metrics
``error``, ``height``, ``endpoint_error``, ``endpoint_speed`` (and ``constant_height`` for
``varying``: the height reached when the task parameter stays at ``T_init``), all in m and m/s.

Everything is deterministic and nothing here prints or plots; ``progress`` is an optional callback.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from ..core.validation import FloatArray, check_int, check_positive
from ..datasets.obstacle import (
    FAMILIES,
    GOAL,
    GRID_FACTOR,
    N_GRID,
    N_INTERP,
    N_VARYING,
    OBSTACLE_TASK_VALUES,
    START,
    VARYING_FACTOR,
    VARYING_LAST,
    minimum_jerk,
    obstacle_demos,
    obstacle_grid,
    shape_exponent,
    switch_index,
    varying_initial_heights,
    varying_task_sequence,
)
from ._harness import (
    Case,
    Column,
    Experiment,
    ExperimentResult,
    Method,
    MethodOutput,
    Option,
    Plan,
    ProgressFn,
    Table,
    as_methods,
    base_methods,
    claim_lowest,
    error_stats,
    fit_jobs,
    fmt,
    jsonable,
    method_set,
    run_experiment,
    run_jobs,
    summary_table,
)

__all__ = [
    "ABLATIONS", "EXPERIMENT", "FAMILIES", "GOAL", "GRID_FACTOR", "N_GRID", "N_INTERP",
    "N_VARYING", "OBSTACLE_TASK_VALUES", "PAPER_BASELINES", "PAPER_COLUMN", "PAPER_TABLE3",
    "START", "VARYING_FACTOR", "VARYING_LAST", "ObstacleResult", "VaryingResult",
    "default_methods", "error_stats", "minimum_jerk", "obstacle_demos", "obstacle_grid",
    "ranking", "run_families", "run_obstacle", "shape_exponent", "switch_index",
    "varying_initial_heights", "varying_task_sequence",
]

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
GRID_KINDS: tuple[str, str] = ("interp", "extrap")


# ------------------------------------------------------------------------------------------------
# methods
def default_methods() -> dict[str, Method]:
    """The compared methods, in display order: name -> :class:`~._harness.Method`.

    A :class:`Method` is callable and returns an unfitted estimator.

    * ``"GMR1S"``: :class:`tpdmp.TPDMP` with the library defaults.
    * ``"GMR1S (paper procedure)"``: ``TPDMP(**PAPER_PROCEDURE)``.
    * ``"GMR1S no DAEM"`` (``betas=[1.0]``) and ``"GMR1S no incomplete data"`` ablations of the
      paper's model (:data:`tpdmp.PAPER_MODEL`, the library's DMP constants).
    * ``"LWR2S"`` (5 task kernels, 10 basis functions), ``"GPR1S"``, ``"GPR2S"`` (10 basis
      functions), ``"TP-GMM"`` (3 obstacle frames, 4 components): the paper's baselines.
    * ``"Linear2S (not in paper)"``: ``theta`` affine in ``T`` (10 basis functions).

    Returns
    -------
    dict of str -> Method
    """
    from ..baselines import obstacle_frames

    b = base_methods()
    return method_set(
        b["GMR1S"], b["GMR1S (paper procedure)"], b["GMR1S no DAEM"],
        b["GMR1S no incomplete data"],
        b["LWR2S"].with_params(n_basis=10, n_task_kernels=5),
        b["GPR1S"],
        b["GPR2S"].with_params(n_basis=10),
        b["TP-GMM"].with_params(n_components=4, frames=obstacle_frames),
        b["Linear2S"].with_params(n_basis=10).renamed("Linear2S (not in paper)"),
    )


# ------------------------------------------------------------------------------------------------
# results
@dataclass
class VaryingResult:
    """Height changed during execution (paper Sect. 6.1, Table 3, Fig. 9).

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
    endpoint_errors : dict of str -> ndarray, shape (n_runs,)
        ``|x(tau) - goal|``.
    trajectories : dict of str -> ndarray, shape (n_runs, n_steps, 2)
    table : dict of str -> dict
        ``{'me', 'sd', 'endpoint_me'}`` per method (m).
    """

    initial: FloatArray
    final: FloatArray
    switch_index: int
    times: FloatArray
    methods: list[str] = field(default_factory=list)
    heights: dict[str, FloatArray] = field(default_factory=dict)
    constant_heights: dict[str, FloatArray] = field(default_factory=dict)
    errors: dict[str, FloatArray] = field(default_factory=dict)
    endpoint_errors: dict[str, FloatArray] = field(default_factory=dict)
    trajectories: dict[str, FloatArray] = field(default_factory=dict)
    table: dict[str, dict[str, float]] = field(default_factory=dict)

    def paper(self, name: str) -> dict[str, float] | None:
        """The paper's Table 3 entry for method ``name``.

        Parameters
        ----------
        name : str
            Method name as in :attr:`methods`.

        Returns
        -------
        entry : dict of str -> float or None
            The paper's numbers, or None if the paper has none for this method.
        """
        col = PAPER_COLUMN.get(name)
        return None if col is None else PAPER_TABLE3[col]

    def to_dict(self, include_trajectories: bool = False) -> dict[str, Any]:
        """JSON-serialisable summary (NaN -> None).

        Parameters
        ----------
        include_trajectories : bool
            Also include the times and the generated trajectories (large).

        Returns
        -------
        summary : dict
        """
        out = {
            "initial": self.initial, "final": self.final, "switch_index": self.switch_index,
            "methods": self.methods, "table": self.table, "heights": self.heights,
            "constant_heights": self.constant_heights, "errors": self.errors,
            "endpoint_errors": self.endpoint_errors, "paper_table3": PAPER_TABLE3,
            "paper_column": {m: PAPER_COLUMN[m] for m in self.methods if m in PAPER_COLUMN},
        }
        if include_trajectories:
            out["times"] = self.times
            out["trajectories"] = self.trajectories
        return jsonable(out)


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
    endpoint_errors, endpoint_speeds : dict of str -> ndarray, shape (n_grid,)
        ``|x(tau) - goal|`` (m) and ``|v(tau)|`` (m/s) of the grid motions.
    own_errors : dict of str -> ndarray, shape (n_demos,)
        Errors at the demonstrated heights.
    trajectories : dict of str -> ndarray, shape (n_grid, n_steps, 2)
    table : dict of str -> dict
        ``interp_me, interp_sd, extrap_me, extrap_sd, own_me, own_max, endpoint_me,
        endpoint_max, endpoint_speed_max`` per method (m, m/s).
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
    endpoint_errors: dict[str, FloatArray] = field(default_factory=dict)
    endpoint_speeds: dict[str, FloatArray] = field(default_factory=dict)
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

        Returns
        -------
        summary : dict
        """
        out: dict[str, Any] = {
            "family": self.family, "task_values": self.task_values, "grid": self.grid,
            "n_interp": self.n_interp, "methods": self.methods, "table": self.table,
            "ranking": ranking(self), "heights": self.heights, "errors": self.errors,
            "endpoint_errors": self.endpoint_errors, "endpoint_speeds": self.endpoint_speeds,
            "own_errors": self.own_errors, "fit_times": self.fit_times, "params": self.params,
            "model_classes": {k: type(m).__name__ for k, m in self.models.items()},
            "warnings": self.warnings, "failures": self.failures,
            "varying": None if self.varying is None else self.varying.to_dict(include_trajectories),
        }
        if include_trajectories:
            out["times"] = self.times
            out["demos"] = self.demos
            out["trajectories"] = self.trajectories
        return jsonable(out)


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
# evaluation of one fitted model (runs in a worker)
def _rollout(model: Any, task: Any, n_steps: int) -> tuple[FloatArray, dict[str, float]]:
    """Positions (n_steps, 2) and the metrics of one generated motion (``error`` not included)."""
    _, x, v = model.generate(task, n_steps=n_steps, return_velocities=True)[:3]
    x, v = np.asarray(x, dtype=float), np.asarray(v, dtype=float)
    if x.shape != (n_steps, 2) or v.shape != (n_steps, 2):
        raise ValueError(f"generate returned positions / velocities of shapes {x.shape} / "
                         f"{v.shape}, expected ({n_steps}, 2)")
    return x, {"height": float(x[:, 1].max()),
               "endpoint_error": float(np.linalg.norm(x[-1] - np.asarray(GOAL))),
               "endpoint_speed": float(np.linalg.norm(v[-1]))}


def _fixed_case(model: Any, T: float, kind: str, n_steps: int, index: int) -> tuple[Case,
                                                                                       FloatArray]:
    x, m = _rollout(model, [T], n_steps)
    m["error"] = abs(T - m["height"])
    return Case("", kind, (float(T),), m, meta={"index": index}), x


def _evaluate(
    model: Any, task_values: FloatArray, grid: FloatArray, initial: FloatArray, n_steps: int,
    varying: bool,
) -> tuple[list[Case], dict[str, FloatArray]]:
    """Grid, own-T and (with ``varying``) varying-height cases of one fitted model."""
    cases, trajs = [], []
    for i, T in enumerate(grid):
        c, x = _fixed_case(model, float(T), "interp" if i < N_INTERP else "extrap", n_steps, i)
        cases.append(c)
        trajs.append(x)
    cases += [_fixed_case(model, float(T), "own", n_steps, i)[0]
              for i, T in enumerate(task_values)]
    arrays = {"trajectories": np.array(trajs)}
    if varying:
        vtrajs = []
        for i, T in enumerate(initial):
            x, m = _rollout(model, varying_task_sequence(T, n_steps), n_steps)
            m["error"] = abs(VARYING_FACTOR * T - m["height"])
            m["constant_height"] = _rollout(model, [T], n_steps)[1]["height"]
            cases.append(Case("", "varying", (float(T),), m,
                              meta={"index": i, "final": VARYING_FACTOR * float(T)}))
            vtrajs.append(x)
        arrays["varying_trajectories"] = np.array(vtrajs)
    return cases, arrays


# ------------------------------------------------------------------------------------------------
# assembling
def _metric(out: MethodOutput, metric: str, kinds: Iterable[str], n: int) -> FloatArray:
    ks = set(kinds)
    v = np.array([c.metrics[metric] for c in out.cases if c.kind in ks], dtype=float)
    return v if v.size == n else np.full(n, np.nan)


def _family_result(
    family: str, outputs: Mapping[str, MethodOutput], task_values: FloatArray, grid: FloatArray,
    initial: FloatArray, n_steps: int, duration: float, varying: bool,
) -> ObstacleResult:
    """The :class:`ObstacleResult` view of one family's method outputs."""
    times = np.linspace(0.0, duration, n_steps)
    names = list(outputs)
    res = ObstacleResult(family=family, task_values=task_values,
                         demos=obstacle_demos(family, task_values, n_steps, duration),
                         grid=grid, n_interp=N_INTERP, times=times, methods=names)
    vres = (VaryingResult(initial=initial, final=VARYING_FACTOR * initial,
                          switch_index=switch_index(n_steps), times=times, methods=names)
            if varying else None)
    for name, out in outputs.items():
        run = out.run
        if run.failure is not None:
            res.failures[name] = run.failure
        res.heights[name] = _metric(out, "height", GRID_KINDS, grid.size)
        res.errors[name] = np.abs(grid - res.heights[name])
        res.endpoint_errors[name] = _metric(out, "endpoint_error", GRID_KINDS, grid.size)
        res.endpoint_speeds[name] = _metric(out, "endpoint_speed", GRID_KINDS, grid.size)
        res.own_errors[name] = _metric(out, "error", ["own"], task_values.size)
        res.trajectories[name] = out.arrays.get("trajectories",
                                                np.full((grid.size, n_steps, 2), np.nan))
        res.fit_times[name] = float(run.fit_time)
        res.warnings[name] = list(run.warnings)
        if out.model is not None:
            res.models[name] = out.model
            res.params[name] = dict(run.params)
        e, oe = res.errors[name], res.own_errors[name]
        i_me, i_sd = error_stats(e[:N_INTERP])
        x_me, x_sd = error_stats(e[N_INTERP:])
        ee = res.endpoint_errors[name]
        res.table[name] = {"interp_me": i_me, "interp_sd": i_sd, "extrap_me": x_me,
                           "extrap_sd": x_sd, "own_me": float(oe.mean()),
                           "own_max": float(oe.max()), "endpoint_me": float(ee.mean()),
                           "endpoint_max": float(ee.max()),
                           "endpoint_speed_max": float(res.endpoint_speeds[name].max())}
        if vres is not None:
            vres.heights[name] = _metric(out, "height", ["varying"], initial.size)
            vres.constant_heights[name] = _metric(out, "constant_height", ["varying"],
                                                  initial.size)
            vres.errors[name] = np.abs(vres.final - vres.heights[name])
            vres.endpoint_errors[name] = _metric(out, "endpoint_error", ["varying"],
                                                 initial.size)
            vres.trajectories[name] = out.arrays.get(
                "varying_trajectories", np.full((initial.size, n_steps, 2), np.nan))
            me, sd = error_stats(vres.errors[name])
            vres.table[name] = {"me": me, "sd": sd,
                                "endpoint_me": float(vres.endpoint_errors[name].mean())}
    res.varying = vres
    return res


def _families(family: str | Sequence[str]) -> list[str]:
    fams = list(FAMILIES) if family == "both" else [family] if isinstance(family, str) \
        else list(family)
    if not fams:
        raise ValueError("family must not be empty")
    for f in fams:
        if f not in FAMILIES:
            raise ValueError(f"family must be drawn from {FAMILIES} (or 'both'), got {f!r}")
    if len(set(fams)) != len(fams):
        raise ValueError(f"families must be distinct, got {fams}")
    return fams


def plan(
    methods: Mapping[str, Method], family: str | Sequence[str] = "both", varying: bool = True,
    n_steps: int = 200, duration: float = 1.0,
) -> Plan:
    """Jobs and assembly of the obstacle experiment (see :func:`run_families`).

    Parameters
    ----------
    methods : mapping of str -> Method
    family : {'bump', 'shape', 'both'} or sequence of them
        Synthetic demo families, each fitted and evaluated separately.
    varying : bool
        Also run the varying-height runs (Table 3).
    n_steps : int
        Samples per demonstration, ``>= 3``.
    duration : float
        Demonstration duration (s), ``> 0``.

    Returns
    -------
    Plan
        One fit job per method and family, and how to assemble their outputs.
    """
    fams = _families(family)
    n_steps = check_int(n_steps, "n_steps", minimum=3)
    duration = check_positive(duration, "duration")
    task_values = np.asarray(OBSTACLE_TASK_VALUES, dtype=float)
    grid, initial = obstacle_grid(task_values), varying_initial_heights()
    evaluate = partial(_evaluate, task_values=task_values, grid=grid, initial=initial,
                       n_steps=n_steps, varying=bool(varying))
    groups = {f: (obstacle_demos(f, task_values, n_steps, duration), task_values[:, None],
                  evaluate) for f in fams}
    jobs, collect = fit_jobs(methods, groups)

    def assemble(outputs: list[Any]) -> ExperimentResult:
        done = collect(outputs)
        result = ExperimentResult("obstacle", "m", list(methods), groups=fams)
        families: dict[str, ObstacleResult] = {}
        for f in fams:
            outs = {m: done[(f, m)] for m in methods}
            for out in outs.values():
                result.runs.append(out.run)
                result.cases += out.cases
                if out.model is not None:
                    result.models[(f, out.run.method)] = out.model
            families[f] = _family_result(f, outs, task_values, grid, initial, n_steps,
                                         duration, bool(varying))
        result.extra = families
        result.details = {
            "paper_table3": PAPER_TABLE3, "goal": GOAL,
            "families": {f: {"task_values": task_values, "grid": grid, "n_interp": N_INTERP,
                             "ranking": ranking(r), "varying_initial": initial if varying
                             else None, "switch_index": switch_index(n_steps)}
                         for f, r in families.items()},
        }
        return result

    return Plan(jobs, assemble)


# ------------------------------------------------------------------------------------------------
# tables and figures
TABLE2_COLUMNS: tuple[Column, ...] = (
    Column("interp ME", "error", ("interp",), "me"),
    Column("interp SD", "error", ("interp",), "sd"),
    Column("extrap ME", "error", ("extrap",), "me"),
    Column("extrap SD", "error", ("extrap",), "sd"),
    Column("own-T ME", "error", ("own",), "mean"),
    Column("own-T max", "error", ("own",), "max"),
    Column("end ME", "endpoint_error", GRID_KINDS, "mean"),
    Column("end max", "endpoint_error", GRID_KINDS, "max"),
    Column("end |v| max", "endpoint_speed", GRID_KINDS, "max"),
)
TABLE3_COLUMNS: tuple[Column, ...] = (
    Column("ME ours", "error", ("varying",), "me"),
    Column("SD ours", "error", ("varying",), "sd"),
    Column("end ME", "endpoint_error", ("varying",), "mean"),
)


def _table3(result: ExperimentResult, family: str) -> Table:
    details = result.details["families"][family]
    t = summary_table(result, f"Table 3 ({family} demos): height x1.5 at sample "
                      f"{details['switch_index']}, |1.5 T_init - max y| in mm",
                      TABLE3_COLUMNS, family, fit_time=False)
    t.columns += ["ME paper", "SD paper"]
    for row in t.rows:
        col = result.run(row[0], family).paper_name
        p = PAPER_TABLE3.get(col) if col is not None else None
        row += [fmt(p["me"], 1e3), fmt(p["sd"], 1e3)] if p else ["", ""]
    gmr = [m for m in ("GMR1S", "GMR1S (paper procedure)") if m in result.methods]
    t.notes += [claim_lowest(result, "GMR1S has the lowest error when the height changes", m,
                             PAPER_BASELINES, kinds=("varying",), group=family) for m in gmr]
    return t


def tables(result: ExperimentResult) -> list[Table]:
    """Table 2, the ranking by extrapolation ME and (if run) Table 3, per family, in mm.

    Parameters
    ----------
    result : ExperimentResult
        What the plan's ``assemble`` returned.

    Returns
    -------
    tables : list of Table
    """
    out: list[Table] = []
    for fam in result.groups:
        d = result.details["families"][fam]
        grid, n = np.asarray(d["grid"]), int(d["n_interp"])
        t2 = summary_table(result, f"Table 2 ({fam} demos): |T - max y| in mm; interpolation T <= "
                           f"{grid[n - 1]:.5f}, extrapolation T >= {grid[n]:.5f}; end: |x(tau) - goal| "
                           "in mm, |v(tau)| in mm/s (not in the paper)", TABLE2_COLUMNS, fam)
        if "GMR1S" in result.methods:
            t2.notes.append(claim_lowest(result, "GMR1S is best in extrapolation", "GMR1S",
                                         PAPER_BASELINES + ABLATIONS, group=fam))
        out.append(t2)
        rk = Table(f"Ranking by extrapolation ME ({fam})", ["#", "method", "extrap ME (mm)"])
        rk.rows = [[str(i), m, fmt(v, 1e3)] for i, (m, v) in enumerate(d["ranking"], 1)]
        out.append(rk)
        if any(c.kind == "varying" for c in result.cases if c.group == fam):
            out.append(_table3(result, fam))
    return out


def figures(result: ExperimentResult, out_dir: str, n_jobs: int = 1) -> list[Path]:
    """Write the figures of every family (:func:`tpdmp.plot.save_obstacle_figures`).

    Parameters
    ----------
    result : ExperimentResult
    out_dir : str
        Directory the files are written to.
    n_jobs : int
        Parallel workers.

    Returns
    -------
    paths : list of Path
        The files written.
    """
    from ..plot import save_obstacle_figures
    from ._runner import Job

    jobs = [Job(f"figures: {f}", save_obstacle_figures, (r, out_dir))
            for f, r in result.extra.items()]
    return [p for m in run_jobs(jobs, n_jobs=n_jobs) for p in m.values()]


EXPERIMENT = Experiment(
    name="obstacle",
    help="Variable-height obstacle avoidance (Sect. 6.1, Tables 2-3).",
    plan=plan, tables=tables, methods=default_methods, figures=figures,
    options=(Option("family", "both", "Synthetic demo family.", choices=(*FAMILIES, "both")),),
)


# ------------------------------------------------------------------------------------------------
# functional entry points
def run_families(
    families: Iterable[str] = FAMILIES, methods: Mapping[str, Any] | None = None,
    progress: ProgressFn | None = None, n_jobs: int = 1, varying: bool = True,
    n_steps: int = 200, duration: float = 1.0, backend: str = "loky", scheduler: Any = None,
) -> dict[str, ObstacleResult]:
    """Run the obstacle experiment for several demo families, optionally in worker processes.

    Every (family, method) pair is one job: fit on the two demonstrations, generate the 50
    grid heights and the demonstrated heights, and (with ``varying``) the 20 varying-height runs.

    Parameters
    ----------
    families : iterable of {'bump', 'shape'}
    methods : mapping of str -> Method or callable, optional
        Name -> factory of an unfitted estimator (``fit(demos, task_params)``,
        ``generate(task_params, n_steps=..., return_velocities=True) -> (times, positions,
        velocities)``); default :func:`default_methods`.
    progress : callable, optional
        ``progress(done, total, label)`` after each job (``label = 'family: method'``).
    n_jobs : int
        Worker processes (1: run in this process). Results do not depend on ``n_jobs`` or the
        backend (up to floating-point summation order in BLAS); fit times do. Methods that build
        the same class with the same hyper-parameters are fitted once and share the model.
    varying : bool
        Also run the varying-height experiment (Table 3).
    n_steps : int
        Samples per demonstration and per generated trajectory.
    duration : float
        Movement duration in seconds.
    backend, scheduler :
        See :func:`tpdmp.experiments._runner.run_jobs` (``'loky'`` or ``'dask'``).

    Returns
    -------
    dict of str -> ObstacleResult
        One per family, in the given order.
    """
    meths = default_methods() if methods is None else as_methods(methods)
    res = run_experiment(EXPERIMENT, meths, {"family": _families(list(families)),
                                             "varying": varying, "n_steps": n_steps,
                                             "duration": duration},
                         n_jobs=n_jobs, backend=backend, scheduler=scheduler, progress=progress)
    return dict(res.extra)


def run_obstacle(
    family: str = "bump", methods: Mapping[str, Any] | None = None,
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
