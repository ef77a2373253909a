r"""Sweeping with a (simulated) KUKA iiwa (Pervez & Lee 2018, Sect. 6.2.1, Table 4, Figs. 11-12).

The task parameter is the planar trash position ``T = (x, y)``; three DOFs ``(x, y, theta)`` of
the broom are learned from four demonstrations (:mod:`tpdmp.datasets.sweeping`), and every method
generates a sweep for each of the 25 positions of the paper's grid. Two kinds of result:

* the paper's error: the minimum distance between the trash position and the generated planar
  path, mean (ME) and standard deviation (SD, ``ddof=1``) over the 15 interpolation and the 10
  extrapolation positions (Table 4, whose numbers are missing from the paper's text);
* executed on the simulated iiwa (:mod:`tpdmp.sim.sweeping`): the IK residual and joint-limit
  margin of the path, the servo's tracking error, and the physical outcome: did the trash end in
  the dustpan, and its final distance to the collection point.

Methods (paper settings): GMR1S with ``K = W = 40`` (the paper's model) and with the library
defaults, LWR2S and GPR2S with 60 basis functions (LWR2S: 5 x 5 task kernels), GPR1S, TP-GMM with
frames at the start, the end and the trash (6 components), and Linear2S (not in the paper).

Nothing here prints or plots; ``progress`` is an optional callback.
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from ..core.validation import FloatArray
from ..datasets.sweeping import (
    COLLECTION,
    DURATION,
    N_STEPS,
    path_distance,
    sweeping_demos,
    sweeping_grid,
)
from ._harness import (
    Case,
    Column,
    Experiment,
    ExperimentResult,
    Method,
    Note,
    Option,
    Plan,
    Table,
    base_methods,
    claim_lowest,
    diagnostics,
    fit_jobs,
    method_set,
    summary_table,
)

#: the paper's comparison methods (for the claim "GMR1S has the lowest errors")
PAPER_BASELINES: tuple[str, ...] = ("LWR2S", "GPR1S", "GPR2S", "TP-GMM")
#: the GMR1S variants: the paper's model with the paper's K = W = 40, and the library defaults
GMR1S_PAPER, GMR1S_DEFAULT = "GMR1S (paper model, K = W = 40)", "GMR1S"
#: GPR1S: ML-II of the hyper-parameters on this many of the 2004 points (the posterior uses all)
GPR1S_FIT_POINTS = 400
#: physical outcome metrics of every case (NaN without physics)
PHYSICS_METRICS: tuple[str, ...] = ("success", "touched", "distance", "ik_pos_error",
                                    "ik_rot_error", "limit_margin", "tracking_error")


def sweeping_frames(
    task_params: FloatArray, start: FloatArray, goal: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """TP-GMM frames of the sweeping task (paper Sect. 6.2.1; algorithm.md §6.5).

    Start ``(0, p_s, theta_s)``, end ``(0, p_c, theta_c)`` and trash ``(0, p_trash, 0)``, all with
    ``A = I`` (the first entry of ``xi`` is time; the trash frame's yaw entry is constant over the
    demos and so irrelevant).

    Parameters
    ----------
    task_params : ndarray, shape (2,)
        Trash position.
    start, goal : ndarray, shape (3,)
        ``(x, y, theta)`` at the start and at the end.

    Returns
    -------
    A : ndarray, shape (3, 4, 4)
    b : ndarray, shape (3, 4)
    """
    T = np.asarray(task_params, dtype=float).ravel()
    s, g = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    if T.shape != (2,) or s.shape != (3,) or g.shape != (3,):
        raise ValueError(f"sweeping_frames needs T (2,), start and goal (3,); got {T.shape}, "
                         f"{s.shape}, {g.shape}")
    b = np.array([[0.0, *s], [0.0, *g], [0.0, T[0], T[1], 0.0]])
    return np.broadcast_to(np.eye(4), (3, 4, 4)).copy(), b


def default_methods() -> dict[str, Method]:
    """The compared methods with the paper's settings, in display order.

    Returns
    -------
    dict of str -> Method
    """
    from ..estimators.model import PAPER_MODEL, TPDMP

    base = base_methods()
    return method_set(
        Method(GMR1S_PAPER, partial(TPDMP, **{**PAPER_MODEL, "n_components": 40,
                                              "n_input_components": 40}), paper_name="GMR1S"),
        base["GMR1S"],
        base["LWR2S"].with_params(n_basis=60, n_task_kernels=5),
        base["GPR1S"].with_params(max_fit_points=GPR1S_FIT_POINTS),
        base["GPR2S"].with_params(n_basis=60),
        base["TP-GMM"].with_params(n_components=6, frames=sweeping_frames),
        base["Linear2S"].with_params(n_basis=60),
    )


# ------------------------------------------------------------------------------------------------
# evaluation of one fitted model (runs in a worker)
def _generate(model: Any, T: FloatArray) -> FloatArray:
    x = np.asarray(model.generate(T, n_steps=N_STEPS)[1], dtype=float)
    if x.shape != (N_STEPS, 3):
        raise ValueError(f"generate returned shape {x.shape}, expected ({N_STEPS}, 3)")
    return x


def execute_paths(paths: Any, trash: Any) -> dict[str, FloatArray]:
    """Execute sweeps on the simulated iiwa and collect the outcomes.

    Parameters
    ----------
    paths : array_like, shape (n, n_steps, 3)
        ``(x, y, theta)`` every ``DURATION / (n_steps - 1)`` seconds.
    trash : array_like, shape (n, 2)
        Initial trash positions.

    Returns
    -------
    physics : dict of str -> ndarray
        :data:`PHYSICS_METRICS` (shape (n,); success and touched as 0 / 1), ``final_trash``
        (n, 2) and ``trash_path`` (n, n_rec, 2). A non-finite path is not executed (NaN).
    """
    from ..sim.sweeping import run_sweep

    P, T = np.asarray(paths, dtype=float), np.asarray(trash, dtype=float)
    out = {k: np.full(len(T), np.nan) for k in PHYSICS_METRICS}
    out["final_trash"] = np.full((len(T), 2), np.nan)
    dt = DURATION / (P.shape[1] - 1)
    tracks: list[FloatArray | None] = []
    for i, (p, t) in enumerate(zip(P, T, strict=True)):
        if not np.all(np.isfinite(p)):
            tracks.append(None)
            continue
        o = run_sweep(p, t, dt=dt)
        for k in PHYSICS_METRICS:
            out[k][i] = float(getattr(o, k))
        out["final_trash"][i] = o.final_trash
        tracks.append(o.execution.body_pos["trash"][:, :2])
    n_rec = max((len(x) for x in tracks if x is not None), default=0)
    out["trash_path"] = np.stack([np.full((n_rec, 2), np.nan) if x is None else x
                                  for x in tracks]) if n_rec else np.zeros((len(T), 0, 2))
    return out


def _evaluate(model: Any, grid: FloatArray, interp: np.ndarray, task: FloatArray,
              physics: bool) -> tuple[list[Case], dict[str, FloatArray]]:
    """Grid and own cases of one fitted model, with the physical outcome of the grid sweeps."""
    paths = np.stack([_generate(model, T) for T in grid])
    own = [_generate(model, T) for T in task]
    ph = execute_paths(paths, grid) if physics else {}
    cases = []
    for i, (T, p) in enumerate(zip(grid, paths, strict=True)):
        m = {"error": path_distance(p, T),
             "end_distance": float(np.linalg.norm(p[-1, :2] - np.asarray(COLLECTION)))}
        m.update({k: float(ph[k][i]) if ph else float("nan") for k in PHYSICS_METRICS})
        cases.append(Case("", "interp" if interp[i] else "extrap", tuple(map(float, T)), m,
                          meta={"index": i}))
    cases += [Case("", "own", tuple(map(float, T)), {"error": path_distance(p, T)},
                   meta={"index": i}) for i, (T, p) in enumerate(zip(task, own, strict=True))]
    arrays = {"paths": paths}
    if ph:
        arrays.update(final_trash=ph["final_trash"], trash_path=ph["trash_path"])
    return cases, arrays


def plan(methods: Mapping[str, Method], no_physics: bool = False, render: bool = False) -> Plan:
    """Jobs (one per method: fit, generate, execute) and assembly of the sweeping experiment.

    Parameters
    ----------
    methods : mapping of str -> Method
    no_physics : bool
        Skip the MuJoCo executions (only the paper's error).
    render : bool
        Figures also include rendered frames of the robot (needs EGL or another GL).

    Returns
    -------
    Plan
        The jobs and how to assemble their outputs into an ``ExperimentResult``.
    """
    demos, task = sweeping_demos()
    grid, interp = sweeping_grid()
    evaluate = partial(_evaluate, grid=grid, interp=interp, task=task, physics=not no_physics)
    jobs, collect = fit_jobs(methods, {"": (demos, task, evaluate)})

    def assemble(outputs: list[Any]) -> ExperimentResult:
        done = collect(outputs)
        result = ExperimentResult("sweeping", "m", list(methods))
        arrays = {}
        for name in methods:
            out = done[("", name)]
            result.runs.append(out.run)
            result.cases += out.cases
            arrays[name] = out.arrays
            if out.model is not None:
                result.models[("", name)] = out.model
        result.extra = {"arrays": arrays, "demos": demos}
        result.details = {
            "demo_trash": task, "grid": grid, "interp": interp, "collection": COLLECTION,
            "duration": DURATION, "n_steps": N_STEPS, "physics": not no_physics,
            "render": bool(render), "paper_table4": None,
            "final_trash": {m: a.get("final_trash") for m, a in arrays.items()},
        }
        return result

    return Plan(jobs, assemble)


# ------------------------------------------------------------------------------------------------
# tables and figures
TABLE4_COLUMNS: tuple[Column, ...] = (
    Column("interp ME", "error", ("interp",), "me"),
    Column("interp SD", "error", ("interp",), "sd"),
    Column("extrap ME", "error", ("extrap",), "me"),
    Column("extrap SD", "error", ("extrap",), "sd"),
    Column("own max", "error", ("own",), "max"),
    Column("end ME", "end_distance", ("interp", "extrap"), "mean"),
)
PHYSICS_COLUMNS: tuple[Column, ...] = (
    Column("in dustpan interp %", "success", ("interp",), "mean", 100.0, 0),
    Column("in dustpan extrap %", "success", ("extrap",), "mean", 100.0, 0),
    Column("touched %", "touched", ("interp", "extrap"), "mean", 100.0, 0),
    Column("trash to collection ME (mm)", "distance", ("interp", "extrap"), "mean", 1e3, 1),
    Column("IK residual max (mm)", "ik_pos_error", ("interp", "extrap"), "max", 1e3, 2),
    Column("limit margin min (rad)", "limit_margin", ("interp", "extrap"), "min", 1.0, 3),
    Column("tracking max (mrad)", "tracking_error", ("interp", "extrap"), "max", 1e3, 2),
)
CLAIM = "GMR1S has the lowest interpolation and extrapolation errors"


def tables(result: ExperimentResult) -> list[Table]:
    """Table 4 (the paper's error, mm) and the physical outcome on the simulated iiwa.

    Parameters
    ----------
    result : ExperimentResult
        What the plan's ``assemble`` returned.

    Returns
    -------
    tables : list of Table
    """
    t4 = summary_table(result, "Table 4 (sweeping): min distance trash - generated path in mm; "
                       "interp = 15 grid points <= 2 cm outside the demos' box, extrap = the 10 of "
                       "the outer rows; end: |path end - collection point| (mm)", TABLE4_COLUMNS)
    t4.notes.append(Note("The paper's text does not contain Table 4's numbers: nothing to put "
                         "beside ours.", "info"))
    gmr = [m for m in (GMR1S_PAPER, GMR1S_DEFAULT) if m in result.methods]
    t4.notes += [claim_lowest(result, CLAIM, m, PAPER_BASELINES, kinds=("interp", "extrap"))
                 for m in gmr]
    out = [t4]
    if result.details.get("physics"):
        tp = summary_table(result, "Executed on the simulated iiwa (MuJoCo, 1 ms, servo + "
                           "inverse-dynamics feed-forward): trash in the dustpan after 0.5 s of rest",
                           PHYSICS_COLUMNS, fit_time=False)
        out.append(tp)
    out[-1].notes += diagnostics(result)
    return out


def figures(result: ExperimentResult, out_dir: str, n_jobs: int = 1) -> list[Path]:
    """Fig. 12-like panels, the trash's final positions and (with ``render``) robot frames.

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
    from ..plot import save_sweeping_figures

    paths = save_sweeping_figures(result, out_dir)
    if result.details.get("render"):
        paths += _render_frames(result, out_dir)
    return paths


def _render_frames(result: ExperimentResult, out_dir: str) -> list[Path]:
    """Frames of the robot sweeping an extrapolation position with the first GMR1S method,
    with their times (:func:`tpdmp.plot.plot_sweep_frames`)."""
    from ..plot import plot_sweep_frames
    from ..sim import RenderingUnavailable
    from ..sim.sweeping import sweep_frames

    grid = np.asarray(result.details["grid"])
    name = next((m for m in result.methods if m.startswith("GMR1S")), result.methods[0])
    paths = result.extra["arrays"][name].get("paths")
    if paths is None:
        return []
    i = int(np.argmax(grid[:, 1]))          # the row nearest the robot, never demonstrated
    try:
        frames, outcome = sweep_frames(paths[i], grid[i])
    except RenderingUnavailable:
        return []
    motion = float(DURATION)
    captions = ["start"] + [""] * (len(frames) - 2) + [
        "at rest, trash " + ("in the dustpan" if outcome.success else "not in the dustpan")]
    title = (f"{name} sweeps the trash at ({grid[i][0]:.3f}, {grid[i][1]:.3f}) m, nearer the "
             f"robot than any demonstration (extrapolation): {motion:.2f} s of motion, then rest"
             "\n(red puck: the trash; blue: the dustpan; the broom is held by the arm)")
    fig = plot_sweep_frames(frames, title, captions[: len(frames)])
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    p = out / "sweeping_frame.png"
    fig.savefig(p, dpi=110)
    return [p]


EXPERIMENT = Experiment(
    name="sweeping",
    help="Sweeping with a simulated KUKA iiwa (Sect. 6.2.1, Table 4, Fig. 12).",
    plan=plan, tables=tables, methods=default_methods, figures=figures,
    options=(Option("no_physics", False, "Skip the MuJoCo executions.", is_flag=True),
             Option("render", False, "Also render frames of the robot (needs GL, e.g. EGL).",
                    is_flag=True)),
)
