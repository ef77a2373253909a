r"""The striking experiment (Pervez & Lee 2018, Sect. 6.2.2, Figs. 13-19) on the simulated iiwa.

Two demonstrations (targets x = -0.4891 and -0.6703 m, :mod:`tpdmp.datasets.striking`) are
learned in joint space, one DMP per joint, with the final joint configuration unknown at
reproduction: GMR1S learns ``(s, [T, g], F)`` per joint and infers the goal ``g`` from the target
``T`` (both variants of ``goal_in_idgmm``; the paper's K = W = 60, eps = 1e-4 on the paper's
model with ``paper=True``, about 150 s of CPU per fit here, and the library defaults); LWR2S and
GPR2S (100 basis functions) predict the goal in their first step; GPR1S predicts it at every step
(fitted on the 10 ms recording, :class:`OnRecording`); TP-GMM (4 components) has frames at the
start and at a GP-predicted end configuration; Linear2S (not in the paper) and a linear blend of
the two demonstrations (a reference, not a learning method) complete the table. Every DMP
method gates its forcing term by ``(1 - s^10)`` (paper).

Every generated trajectory is executed on the servoed iiwa (10 ms reference, as the
demonstrations) and the ball decides: success if it lands within 4 cm of the target along the
line and 5 cm across it, after exactly one stick-ball contact and no other robot contact with
the stand, the floor or the ball (:func:`tpdmp.sim.striking.is_success`). Targets: the paper's
-0.5663 (interpolation), -0.4146 and -0.7933 (extrapolation), the demonstrated ones, and a sweep
of :data:`N_SWEEP` targets over [-0.85, -0.35].

Nothing here prints or plots; ``tpdmp bench striking`` renders the tables and figures.
"""

from __future__ import annotations

from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from ..core.validation import FloatArray, as_finite_array, check_int
from ._harness import (
    Case,
    Experiment,
    ExperimentResult,
    Method,
    Note,
    OnRecording,
    Option,
    Plan,
    Table,
    base_methods,
    diagnostics,
    fit_jobs,
    fmt,
    method_set,
)

#: number of targets of the success-rate curve
N_SWEEP = 21
#: the paper's claim, checked by :func:`paper_claim`
CLAIM = ("GMR1S succeeds on all three paper targets and the others fail on the extrapolation "
         "targets")
#: the paper's comparison methods
PAPER_BASELINES: tuple[str, ...] = ("LWR2S", "GPR1S", "GPR2S", "TP-GMM")
#: GMR1S with the paper's settings (Sect. 6.2.2) and with the library defaults
GMR1S_PAPER = "GMR1S K=W=60"
GMR1S_PAPER_B = "GMR1S K=W=60 (goal in IDGMM)"
GMR1S_DEFAULT = "GMR1S"
#: the paper's GMR1S settings of the striking task (on top of the paper's model, PAPER_MODEL)
PAPER_GMR1S: dict[str, Any] = {"n_components": 60, "n_input_components": 60, "eps": 1e-4,
                               "gating": True}
GMR1S_DEFAULT_B = "GMR1S (goal in IDGMM)"
BLEND = "linear blend of the demos"
#: success tolerance across the line (m), as :data:`tpdmp.sim.striking.TOL_ACROSS` (no MuJoCo import)
TOL_ACROSS = 0.05
#: demonstration sampling and the execution reference (10 ms) vs the learning grid (1 ms)
SUBSAMPLE = 10


# ------------------------------------------------------------------------------------------------
# experiment-specific estimators
def start_end_frames(
    task_params: FloatArray, start: FloatArray, goal: FloatArray, t_final: float = 1.5,
) -> tuple[FloatArray, FloatArray]:
    """TP-GMM frames of the striking task: at the start and at the end configuration (Sect. 6.2.2).

    ``b_1 = (0, q_start)``, ``b_2 = (t_f, q_goal)``, ``A_1 = A_2 = I``; time first.

    Parameters
    ----------
    task_params : ndarray, shape (1,)
        Unused (the end configuration carries the target).
    start, goal : ndarray, shape (n_dofs,)
    t_final : float
        Final time ``t_f`` (s).

    Returns
    -------
    A : ndarray, shape (2, D, D)
    b : ndarray, shape (2, D)
        ``D = 1 + n_dofs``.
    """
    s = np.asarray(start, dtype=float)
    g = np.asarray(goal, dtype=float)
    D = 1 + s.shape[0]
    b = np.vstack([np.r_[0.0, s], np.r_[float(t_final), g]])
    return np.broadcast_to(np.eye(D), (2, D, D)).copy(), b


class TPGMMPredictedEnd:
    """TP-GMM whose end frame sits at a GP-predicted final configuration (paper Sect. 6.2.2).

    The final joint configuration is unknown for a new target; as in the paper it is predicted
    by a Gaussian process ``T -> g`` (zero mean, Matern 3/2, ML-II; the goal GP of
    :class:`tpdmp.baselines.GPR2S`) and the second frame is placed there.

    Parameters
    ----------
    n_components : int
        TP-GMM components (paper: 4).
    eps : float
        Eigenvalue floor of the TP-GMM covariances.
    """

    learns_goal_ = True

    def __init__(self, n_components: int = 4, eps: float = 1e-6) -> None:
        self.n_components = n_components
        self.eps = eps

    def get_params(self) -> dict[str, Any]:
        """Constructor parameters.

        Returns
        -------
        params : dict of str -> object
        """
        return {"n_components": self.n_components, "eps": self.eps}

    def fit(self, demos: Any, task_params: Any, times: Any = None) -> TPGMMPredictedEnd:
        """Fit the TP-GMM (frames at the demos' starts and ends) and the goal GP.

        Parameters
        ----------
        demos : sequence of array_like, each shape (n_steps, n_dofs)
            Demonstrated joint trajectories.
        task_params : array_like, shape (n_demos, n_task_dims) or (n_demos,)
        times : sequence of array_like, each shape (n_steps,), optional
            Time stamps of each demo (default uniform over 1 s).

        Returns
        -------
        self
        """
        from ..baselines import TPGMM
        from ..baselines.gpr2s import GPR2S

        T = np.atleast_2d(as_finite_array(task_params, "task_params", ndim=(1, 2)))
        if T.shape[0] == 1 and T.shape[1] != 1:
            T = T.T
        ends = [np.asarray(d, dtype=float)[-1] for d in demos]
        duration = 1.0 if times is None else float(np.asarray(times[0])[-1] - times[0][0])
        self.tpgmm_ = TPGMM(n_components=self.n_components, eps=self.eps,
                            frames=partial(start_end_frames, t_final=duration))
        self.tpgmm_.fit(demos, T, times)
        # the goal GP of GPR2S (one implementation): fitted on the demos' final configurations
        self.goal_model_ = GPR2S(n_basis=2).fit(demos, T, times, goal_as_task_param=True)
        self.goals_ = np.array(ends)
        return self

    def _predict_goal(self, T: FloatArray) -> FloatArray:
        return self.goal_model_._predict_goal(np.atleast_2d(T))

    def generate(self, task_params: Any, n_steps: Any = None) -> tuple[FloatArray, FloatArray]:
        """Trajectory for a target: TP-GMM with the end frame at the predicted goal.

        Parameters
        ----------
        task_params : array_like, shape (n_task_dims,)
        n_steps : int, optional
            Samples (default the demonstrated number).

        Returns
        -------
        times : ndarray, shape (n_steps,)
        positions : ndarray, shape (n_steps, n_dofs)
        """
        T = np.atleast_1d(as_finite_array(task_params, "task_params", ndim=(0, 1)))
        goal = self._predict_goal(T[None])[0]
        t, x = self.tpgmm_.generate(T, goal=goal, n_steps=n_steps)[:2]
        return t, x


class DemoBlend:
    """Reference, not a learning method: the two demos blended (or extrapolated) linearly in T.

    ``q(t; T) = q_1(t) + (T - T_1) / (T_2 - T_1) (q_2(t) - q_1(t))``.
    """

    learns_goal_ = True

    def get_params(self) -> dict[str, Any]:
        """No parameters.

        Returns
        -------
        params : dict
            Empty.
        """
        return {}

    def fit(self, demos: Any, task_params: Any, times: Any = None) -> DemoBlend:
        """Keep the two demos (same length) and their task parameters.

        Parameters
        ----------
        demos : sequence of two array_like, each shape (n_steps, n_dofs)
        task_params : array_like, shape (2,) or (2, 1)
            One task value per demo.
        times : ignored
            Accepted for the common ``fit`` signature.

        Returns
        -------
        self
        """
        if len(demos) != 2:
            raise ValueError(f"DemoBlend needs exactly two demos, got {len(demos)}")
        self.demos_ = [np.asarray(d, dtype=float) for d in demos]
        self.task_ = np.asarray(task_params, dtype=float).ravel()
        if self.demos_[0].shape != self.demos_[1].shape or self.task_.shape != (2,):
            raise ValueError("DemoBlend needs two demos of equal shape and one task value each")
        return self

    def _weight(self, T: Any) -> float:
        x = float(np.asarray(T, dtype=float).ravel()[0])
        return (x - self.task_[0]) / (self.task_[1] - self.task_[0])

    def _predict_goal(self, T: FloatArray) -> FloatArray:
        a, b = self.demos_[0][-1], self.demos_[1][-1]
        return np.array([a + self._weight(t) * (b - a) for t in np.atleast_2d(T)])

    def generate(self, task_params: Any, n_steps: Any = None) -> tuple[FloatArray, FloatArray]:
        """The blended trajectory on the demos' grid.

        Parameters
        ----------
        task_params : float or array_like, shape (1,)
        n_steps : ignored
            The demos' grid is always used.

        Returns
        -------
        index : ndarray, shape (n_steps,)
            Sample indices ``0, 1, ...`` (not seconds).
        positions : ndarray, shape (n_steps, n_dofs)
        """
        a, b = self.demos_
        return np.arange(a.shape[0], dtype=float), a + self._weight(task_params) * (b - a)


# ------------------------------------------------------------------------------------------------
# methods
def striking_methods(paper: bool = False) -> dict[str, Method]:
    """The methods of the striking experiment.

    Parameters
    ----------
    paper : bool
        Include GMR1S with the paper's K = W = 60, eps = 1e-4 (both ``goal_in_idgmm`` variants).

    Returns
    -------
    dict of str -> Method
    """
    base = base_methods()
    goal = {"goal_as_task_param": True}
    gmr = base["GMR1S"].with_params(gating=True).with_fit_options(**goal)
    out = []
    if paper:
        from ..estimators.model import PAPER_MODEL, TPDMP

        gp = Method(GMR1S_PAPER, partial(TPDMP, **{**PAPER_MODEL, **PAPER_GMR1S}), goal,
                    paper_name="GMR1S")
        in_idgmm = {**PAPER_MODEL["options"], "goal_in_idgmm": True}
        out += [gp, gp.with_params(options=in_idgmm).renamed(GMR1S_PAPER_B)]
    out += [gmr.renamed(GMR1S_DEFAULT),
            gmr.with_params(options={"goal_in_idgmm": True}).renamed(GMR1S_DEFAULT_B)]
    two = {"n_basis": 100, "gating": True}
    out += [
        base["LWR2S"].with_params(**two).with_fit_options(**goal),
        Method("GPR1S", partial(OnRecording, base["GPR1S"].factory, gating=True), goal,
               paper_name="GPR1S"),
        base["GPR2S"].with_params(**two).with_fit_options(**goal),
        Method("TP-GMM", partial(TPGMMPredictedEnd, n_components=4), paper_name="TP-GMM"),
        base["Linear2S"].with_params(**two).with_fit_options(**goal),
        Method(BLEND, DemoBlend, in_paper=False),
    ]
    return method_set(*out)


def _gmr1s_name(methods: list[str]) -> str:
    return GMR1S_PAPER if GMR1S_PAPER in methods else GMR1S_DEFAULT


# ------------------------------------------------------------------------------------------------
# evaluation (runs in a worker)
def evaluation_targets(n_sweep: int = N_SWEEP) -> list[tuple[float, str]]:
    """``(target, kind)`` of every case: paper targets, demonstrated ones, then the sweep.

    Parameters
    ----------
    n_sweep : int
        Targets of the sweep, ``>= 21``.

    Returns
    -------
    cases : list of (float, str)
        Target x (m) and kind: ``'interp'``, ``'extrap'``, ``'own'`` or ``'sweep'``.
    """
    from ..datasets import striking as ds

    kinds = {"interpolation": "interp", "extrapolation": "extrap"}
    out = [(x, kinds[k]) for x, k in ds.TEST_TARGETS.items()]
    out += [(x, "own") for x in ds.DEMO_TARGETS]
    out += [(float(x), "sweep") for x in ds.sweep_targets(check_int(n_sweep, "n_sweep",
                                                                     minimum=21))]
    return out


def execution_reference(model: Any, target: float) -> FloatArray:
    """The model's joint trajectory for a target, at the 10 ms execution rate.

    Parameters
    ----------
    model : fitted estimator
        Generates on the 1 ms learning grid.
    target : float
        Target x (m).

    Returns
    -------
    q : ndarray, shape (151, 7)
        Joint angles (rad), every tenth sample.
    """
    _, q = model.generate([float(target)])
    return np.asarray(q)[::SUBSAMPLE]


def strike_metrics(q10: FloatArray, target: float, true_goal: FloatArray | None,
                   goal: FloatArray | None) -> tuple[dict[str, float], Any]:
    """Execute a 10 ms trajectory and measure the strike.

    Parameters
    ----------
    q10 : ndarray, shape (n_steps, 7)
        Joint angles (rad) every 10 ms.
    target : float
        Target x (m).
    true_goal : ndarray, shape (7,) or None
        Final configuration of a demonstration to this target, if known.
    goal : ndarray, shape (7,) or None
        The goal the model predicted (compared with ``true_goal``).

    Returns
    -------
    metrics : dict
        ``success`` (0/1), ``error_x`` / ``error_y`` (signed landing error, m; NaN if no landing),
        ``abs_error_x``, ``ball_hits``, ``forbidden``, ``tracking`` (rad), ``saturation``, and
        with a true goal ``goal_error`` (max over joints, rad) and ``goal_error_j1..7``.
    outcome : StrikeOutcome
    """
    from ..sim import striking as st

    out = st.run_strike(st.striking_scene(), q10, 0.01)
    ex, ey = out.error(target)
    m = {"success": float(out.success(target)), "error_x": float(ex), "error_y": float(ey),
         "abs_error_x": float(abs(ex)), "ball_hits": float(out.ball_hits),
         "forbidden": float(len(out.forbidden)), "tracking": out.tracking_error,
         "saturation": out.saturation}
    if true_goal is not None and goal is not None:
        dg = np.abs(np.asarray(goal) - np.asarray(true_goal))
        m["goal_error"] = float(dg.max())
        m.update({f"goal_error_j{j + 1}": float(v) for j, v in enumerate(dg)})
    return m, out


def evaluate_striking(
    model: Any, targets: list[tuple[float, str]], true_goals: dict[float, FloatArray],
    keep: tuple[float, ...],
) -> tuple[list[Case], dict[str, FloatArray]]:
    """Every target of :func:`evaluation_targets`: execute and measure (worker function).

    ``keep`` lists the targets whose trajectories (1 ms), and ball and stick paths, are kept
    in the arrays for the figures.

    Parameters
    ----------
    model : fitted estimator
    targets : list of (float, str)
        As :func:`evaluation_targets` returns them.
    true_goals : dict of float -> ndarray, shape (7,)
        Demonstrated final configurations of the targets that have one.
    keep : tuple of float
        Targets whose arrays are kept.

    Returns
    -------
    cases : list of Case
        One per target, metrics as :func:`strike_metrics`.
    arrays : dict of str -> ndarray
        ``q_<x>``, ``ball_<x>``, ``tip_<x>`` and ``qexec_<x>`` for the kept targets.
    """
    cases, arrays = [], {}
    for i, (x, kind) in enumerate(targets):
        q10 = execution_reference(model, x)
        goal = model._predict_goal(np.array([[x]]))[0] if x in true_goals else None
        metrics, out = strike_metrics(q10, x, true_goals.get(x), goal)
        cases.append(Case("", kind, (x,), metrics, meta={"index": i}))
        if x in keep and kind != "sweep":
            arrays[f"q_{x:.4f}"] = model.generate([x])[1]
            arrays[f"ball_{x:.4f}"] = out.ball
            arrays[f"tip_{x:.4f}"] = out.tip
            arrays[f"qexec_{x:.4f}"] = out.q
    return cases, arrays


# ------------------------------------------------------------------------------------------------
# plan, tables, claim
def plan_striking(methods: dict[str, Method], n_sweep: int = N_SWEEP, paper: bool = False,
                  render: bool = False) -> Plan:
    """Demos (root finding in the simulation), then one job per method.

    Parameters
    ----------
    methods : dict of str -> Method
    n_sweep : int
        Targets of the success curve (>= 21).
    paper : bool
        Add GMR1S with the paper's K = W = 60 (slow) to the selected methods.
    render : bool
        Render the strikes of the extrapolation targets (figures only).

    Returns
    -------
    Plan
        The jobs and how to assemble their outputs into an ``ExperimentResult``.
    """
    from ..datasets import striking as ds

    if paper:
        methods = {**{k: v for k, v in striking_methods(paper=True).items()
                      if k in (GMR1S_PAPER, GMR1S_PAPER_B)}, **methods}
    demos = ds.striking_demos()
    truth = {x: ds.demonstrate(x) for x in ds.TEST_TARGETS}
    truth.update({d.target: d for d in demos})
    targets = evaluation_targets(n_sweep)
    keep = tuple(ds.TEST_TARGETS) + tuple(ds.DEMO_TARGETS)
    evaluate = partial(evaluate_striking, targets=targets,
                       true_goals={x: d.q[-1] for x, d in truth.items()}, keep=keep)
    X = [d.q_learn for d in demos]
    times = [d.times_learn for d in demos]
    T = np.array([[d.target] for d in demos])
    methods = {k: m.with_fit_options(times=times) for k, m in methods.items()}
    jobs, collect = fit_jobs(methods, {"": (X, T, evaluate)})

    def assemble(outputs: list[Any]) -> ExperimentResult:
        done = collect(outputs)
        res = ExperimentResult("striking", "m", list(methods))
        for name in methods:
            o = done[("", name)]
            res.runs.append(o.run)
            res.cases += o.cases
            res.models[("", name)] = o.model
        res.details = {
            "demos": [{"target": d.target, "psi": d.psi, "speed": d.speed,
                       "landing": d.landing.tolist(), "final_q": d.q[-1].tolist()}
                      for d in demos],
            "test_truth": {f"{x:.4f}": {"psi": d.psi, "speed": d.speed,
                                        "landing": d.landing.tolist()}
                           for x, d in truth.items()},
            "targets": [[x, k] for x, k in targets], "claim": paper_claim(res).text,
            "render": bool(render),
        }
        res.extra = {"demos": demos, "arrays": {name: done[("", name)].arrays
                                                for name in methods}}
        return res

    return Plan(jobs, assemble)


def outcome_label(result: ExperimentResult, method: str, target: float) -> str:
    """``'hit +12'`` / ``'miss -85 (...)'`` (signed error along the line, mm; why) for one case.

    Parameters
    ----------
    result : ExperimentResult
    method : str
    target : float
        Target x (m) of a non-sweep case.

    Returns
    -------
    label : str
        ``'-'`` if there is no such case.
    """
    for c in result.cases:
        if c.method == method and c.kind != "sweep" and abs(c.task[0] - target) < 1e-9:
            m = c.metrics
            ex = m.get("error_x", np.nan)
            tag = "hit" if m.get("success") == 1.0 else "miss"
            why = []
            if m.get("ball_hits", 1) != 1:
                why.append(f"{int(m['ball_hits'])} contacts")
            if m.get("forbidden", 0) > 0:
                why.append("robot contact")
            ey = m.get("error_y", np.nan)
            if np.isfinite(ey) and abs(ey) > TOL_ACROSS:
                why.append(f"{1e3 * ey:+.0f} across")
            err = "no landing" if not np.isfinite(ex) else f"{1e3 * ex:+.0f}"
            return f"{tag} {err}" + (f" ({', '.join(why)})" if why else "")
    return "-"


def _succeeded(result: ExperimentResult, method: str, target: float) -> bool:
    return any(c.method == method and c.kind != "sweep" and abs(c.task[0] - target) < 1e-9
               and c.metrics.get("success") == 1.0 for c in result.cases)


def paper_claim(result: ExperimentResult) -> Note:
    """The paper's claim computed: GMR1S hits all three targets, the others miss extrapolation.

    Parameters
    ----------
    result : ExperimentResult
        What the plan's ``assemble`` returned.

    Returns
    -------
    Note
        ``'ok'`` if the claim holds in ``result``, ``'bad'`` if not, ``'warn'`` if GMR1S
        was not run.
    """
    from ..datasets import striking as ds

    gmr = _gmr1s_name(result.methods)
    if gmr not in result.methods:
        return Note(f"Paper claim '{CLAIM}': not evaluated (GMR1S was not run)", "warn")
    extrap = [x for x, k in ds.TEST_TARGETS.items() if k == "extrapolation"]
    missed = [f"{x:+.4f}" for x in ds.TEST_TARGETS if not _succeeded(result, gmr, x)]
    others = [m for m in PAPER_BASELINES if m in result.methods]
    hitting = [f"{m} hits {x:+.4f}" for m in others for x in extrap if _succeeded(result, m, x)]
    if not missed and not hitting:
        return Note(f"Paper claim '{CLAIM}' ({gmr} vs {', '.join(others)}): reproduced", "ok")
    why = ([f"{gmr} misses {', '.join(missed)}"] if missed else []) + hitting
    return Note(f"Paper claim '{CLAIM}' ({gmr} vs {', '.join(others)}): not reproduced "
                f"({'; '.join(why)})", "bad")


def sweep_rates(result: ExperimentResult, method: str) -> tuple[float, float, float]:
    """Success rate over the sweep: all, inside the demonstrated range, outside it.

    Parameters
    ----------
    result : ExperimentResult
    method : str

    Returns
    -------
    all, inside, outside : float
        Fractions in ``[0, 1]``; NaN where there is no sweep case.
    """
    from ..datasets import striking as ds

    lo, hi = min(ds.DEMO_TARGETS), max(ds.DEMO_TARGETS)
    sw = [c for c in result.cases if c.method == method and c.kind == "sweep"]
    if not sw:
        return (np.nan, np.nan, np.nan)
    ok = np.array([c.metrics.get("success", 0.0) for c in sw])
    inside = np.array([lo <= c.task[0] <= hi for c in sw])
    rate = lambda mask: float(ok[mask].mean()) if mask.any() else np.nan  # noqa: E731
    return rate(np.ones_like(inside)), rate(inside), rate(~inside)


def striking_tables(result: ExperimentResult) -> list[Table]:
    """Success per paper target, the success curve, and the goal-inference error.

    Parameters
    ----------
    result : ExperimentResult
        What the plan's ``assemble`` returned.

    Returns
    -------
    tables : list of Table
    """
    from ..datasets import striking as ds

    paper_t = list(ds.TEST_TARGETS)
    heads = [f"{x:+.4f} ({'interp' if k == 'interpolation' else 'extrap'})"
             for x, k in ds.TEST_TARGETS.items()]
    t1 = Table("Striking (paper Sect. 6.2.2): outcome per target, signed landing error along "
               "the line (mm)", ["method"] + heads + [f"demo {x:+.4f}" for x in ds.DEMO_TARGETS]
               + ["sweep success", "inside / outside", "fit (s)"])
    for m in result.methods:
        allr, inr, outr = sweep_rates(result, m)
        t1.rows.append([m] + [outcome_label(result, m, x) for x in paper_t]
                       + [outcome_label(result, m, x) for x in ds.DEMO_TARGETS]
                       + [fmt(allr, 100, 0) + " %", f"{fmt(inr, 100, 0)} / {fmt(outr, 100, 0)} %",
                          fmt(result.run(m).fit_time)])
    t1.notes.append(paper_claim(result))
    t1.notes.append(Note("Paper: GMR1S 'always yields success in the extended range'; LWR2S, "
                         "GPR1S, GPR2S and TP-GMM fail on the extrapolation targets (their "
                         "numbers are not given).", "info"))
    t1.notes += diagnostics(result)
    t2 = Table("Predicted goal (final joint configuration) error at the paper targets, "
               "mean over the three targets (mrad)",
               ["method"] + [f"j{j}" for j in range(1, 8)] + ["max"])
    for m in result.methods:
        row = [m] + [fmt(result.stat(m, f"goal_error_j{j}", ("interp", "extrap"), "mean"),
                         1e3, 0) for j in range(1, 8)]
        row.append(fmt(result.stat(m, "goal_error", ("interp", "extrap"), "max"), 1e3, 0))
        t2.rows.append(row)
    return [t1, t2]


def _tip_path(q: FloatArray, every: int = SUBSAMPLE) -> FloatArray:
    """Stick-end positions by forward kinematics at every ``every``-th sample, shape (m, 3)."""
    from ..sim import striking as st

    scene = st.striking_scene()
    return np.array([scene.site_pose(qi, "tip")[0] for qi in q[::every]])


def _render_strike(arrays: dict[str, FloatArray], x: float) -> list[tuple[str, Any]]:
    """Frames of one executed strike: start, contact, and the ball in flight."""
    from ..sim import place_free_body, render
    from ..sim import striking as st
    from ..sim._mujoco import import_mujoco

    scene = st.striking_scene()
    q, ball = arrays[f"qexec_{x:.4f}"], arrays[f"ball_{x:.4f}"]
    dt = 0.005  # run_strike records every 5 physics steps
    out = []
    for caption, time_s in (("start", 0.0), ("contact", st.T_CONTACT), ("flight", 1.05)):
        k = min(int(round(time_s / dt)), len(q) - 1)
        data = scene.new_data(q[k])
        place_free_body(scene, data, "ball", ball[k])
        import_mujoco().mj_forward(scene.model, data)
        img = render(scene, data, width=480, height=360, lookat=(-0.3, 0.45, 0.25),
                     distance=2.0, azimuth=-90.0, elevation=-15.0)
        out.append((f"{caption} (t = {k * dt:.2f} s)", img))
    return out


def striking_figures(result: ExperimentResult, out_dir: str, n_jobs: int = 1) -> list[Path]:
    """Figures: joints and end-effector paths per method (Figs. 13-18), landing error vs target,
    and with ``--render`` the executed strikes of the extrapolation targets (Fig. 19).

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
    from .. import plot
    from ..datasets import striking as ds
    from ..sim import RenderingUnavailable
    from ..sim import striking as st

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    demos = result.extra["demos"]
    t = demos[0].times_learn[::SUBSAMPLE]
    dq = [d.q for d in demos]
    dp = [_tip_path(d.q_learn) for d in demos]
    paths: list[Path] = []

    def save(fig: Any, name: str) -> None:
        p = out / f"striking_{name}.png"
        fig.savefig(p, dpi=110)
        paths.append(p)

    save(plot.plot_striking_motions(t, dq, dp, {}, "Demonstrations (Fig. 13): joint angles and "
                                    "stick-end path"), "demos")
    for name in result.methods:
        arr = result.extra["arrays"].get(name, {})
        motions = {f"x = {x:+.4f}": (arr[f"q_{x:.4f}"][::SUBSAMPLE], _tip_path(arr[f"q_{x:.4f}"]))
                   for x in ds.TEST_TARGETS if f"q_{x:.4f}" in arr}
        if motions:
            save(plot.plot_striking_motions(t, dq, dp, motions, f"{name} (Figs. 14-18)"),
                 plot._slug(name))
    sweep = {m: [c for c in result.cases if c.method == m and c.kind == "sweep"]
             for m in result.methods}
    sweep = {m: v for m, v in sweep.items() if v}
    save(plot.plot_landing_errors(
        {m: [c.task[0] for c in v] for m, v in sweep.items()},
        {m: [c.metrics["error_x"] for c in v] for m, v in sweep.items()},
        {m: [c.metrics["success"] == 1.0 for c in v] for m, v in sweep.items()},
        ds.DEMO_TARGETS, st.TOL_ALONG, "Striking: landing error against the target"),
        "landing_errors")
    gmr = _gmr1s_name(result.methods)
    if result.details.get("render") and gmr in result.methods:
        arr = result.extra["arrays"].get(gmr, {})
        extrap = [x for x, k in ds.TEST_TARGETS.items() if k == "extrapolation"]
        try:
            frames = {f"x = {x:+.4f}": _render_strike(arr, x) for x in extrap}
        except RenderingUnavailable:
            frames = {}
        if frames:
            save(plot.plot_strike_frames(
                frames, {f"x = {x:+.4f}": arr[f"ball_{x:.4f}"] for x in extrap},
                {f"x = {x:+.4f}": x for x in extrap}, st.ball_centre(),
                f"{gmr}: executed strikes for the extrapolation targets (Fig. 19)"), "render")
    return paths


EXPERIMENT = Experiment(
    name="striking",
    help="Striking a ball onto a target with the simulated iiwa (paper Sect. 6.2.2).",
    plan=plan_striking,
    tables=striking_tables,
    methods=striking_methods,
    options=(
        Option("n_sweep", N_SWEEP, "targets of the success curve over [-0.85, -0.35] (>= 21)",
               type=int),
        Option("paper", False, "also fit GMR1S with the paper's K = W = 60, eps = 1e-4 (slow)",
               type=bool, is_flag=True),
        Option("render", False, "render the strikes of the extrapolation targets (needs GL)",
               type=bool, is_flag=True),
    ),
    figures=striking_figures,
)
