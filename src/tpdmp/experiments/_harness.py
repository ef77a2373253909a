r"""One harness for the paper's experiments (obstacle, sweeping, striking).

An experiment module (``tpdmp.experiments.<name>``) defines ``EXPERIMENT = Experiment(...)``;
``tpdmp bench <name>`` then runs it with the common options ``--json PATH --out DIR --no-plots
--jobs N --backend loky|dask --scheduler ADDRESS --method NAME ...`` plus the experiment's own
:class:`Option`\ s. Datasets (demos, grids) live in :mod:`tpdmp.datasets`, not here. Nothing in
this module prints or plots.

API (kept small and stable)
---------------------------
Methods
    ``Method(name, factory, fit_kwargs={}, in_paper=True, paper_name=None)``: a named, picklable
    estimator factory; ``method()`` builds an unfitted estimator, ``method.fit(est, demos, T)``
    calls ``est.fit(demos, T, **fit_kwargs)``. Per-experiment settings:
    ``method.with_params(n_basis=60)``, ``method.with_fit_options(goal_as_task_param=True)``,
    ``method.renamed("...")``. :func:`base_methods` is the registry of every method with the
    library's settings (``"GMR1S"``, ``"GMR1S (paper procedure)"``, ``"GMR1S no DAEM"``,
    ``"GMR1S no incomplete data"``, ``"LWR2S"``, ``"GPR1S"``, ``"GPR2S"``, ``"TP-GMM"``,
    ``"Linear2S"``); :func:`method_set` makes an ordered ``{name: Method}`` of an experiment.
Result schema
    ``Case(method, kind, task, metrics, group="", meta={})``: one method on one evaluation case;
    ``kind`` is ``"interp"``, ``"extrap"``, ``"own"`` (at a demonstrated task parameter) or an
    experiment's own kind (obstacle: ``"varying"``); ``metrics`` maps metric names to floats
    (NaN when not measured). ``MethodRun``: one fitted method in one group (params, fit time,
    warnings, failure). ``ExperimentResult(experiment, units, methods, groups, runs, cases,
    details, meta)``: everything, with :meth:`ExperimentResult.values` / ``stat`` accessors and
    ``to_dict()``; ``models`` and ``extra`` (experiment-specific objects) are not serialised.
    :func:`write_json` writes it (atomic, NaN -> null).
Worker function
    ``fit_and_evaluate(method, demos, task_params, evaluate, group="") -> MethodOutput``: builds
    and fits the estimator, times the fit, records warnings, turns an exception into a recorded
    failure, then calls ``evaluate(model) -> (list[Case], dict[str, ndarray])`` (a module-level
    function or ``functools.partial``; it may leave ``Case.method`` / ``group`` empty).
    :func:`fit_jobs` turns ``methods x groups`` into :class:`Job`\ s, fitting estimators with
    identical class and parameters once, and returns a ``collect(outputs)`` that maps every
    ``(group, method)`` to its :class:`MethodOutput`.
Running
    ``Job(label, fn, args, kwargs)`` and ``run_jobs(jobs, n_jobs, backend, scheduler, progress)``
    (:mod:`tpdmp.experiments._runner`): outputs in job order on any backend; ``progress(done,
    total, label)``.
Tables (data; ``tpdmp.cli`` renders them with rich)
    ``Table(title, columns, rows, notes)``, ``Note(text, level)`` with level ``"info"``, ``"ok"``,
    ``"bad"``, ``"warn"``. ``summary_table(result, title, columns, group)`` with
    ``Column(header, metric, kinds, stat, scale, digits)`` (stat: ``me``, ``sd``, ``mean``,
    ``max``, ``min``), :func:`claim_lowest` (a paper claim computed as reproduced or not) and
    :func:`diagnostics` (failures and warnings as notes).
Experiments
    ``Experiment(name, help, plan, tables, methods, options=(), figures=None)``:
    ``methods() -> {name: Method}`` (the experiment's defaults); ``plan(methods, **options) ->
    Plan(jobs, assemble)`` with ``assemble(outputs) -> ExperimentResult``; ``tables(result) ->
    list[Table]``; ``figures(result, out_dir, n_jobs) -> list[Path]``. ``Option(name, default,
    help, choices=None, type=str, multiple=False, is_flag=False)`` becomes ``--name`` on the
    command line. :data:`EXPERIMENT_MODULES` names the modules; :func:`get_experiment`,
    :func:`available_experiments`, and :func:`run_experiment` (plan, run, assemble, tables, meta).
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util
import json
import math
import os
import pickle
import tempfile
import time
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache, partial
from pathlib import Path
from typing import Any

import numpy as np

from ..core.validation import FloatArray
from ..estimators._distance import quiet
from ..estimators._state import jsonable as state_jsonable
from ._runner import BACKENDS, Job, ProgressFn, run_jobs

__all__ = [
    "BACKENDS", "EXPERIMENT_MODULES", "KINDS", "Case", "Column", "Experiment", "ExperimentResult",
    "Job", "Method", "MethodOutput", "MethodRun", "Note", "OnRecording", "Option", "Plan",
    "ProgressFn", "Table",
    "as_methods", "available_experiments", "base_methods", "claim_lowest", "diagnostics",
    "error_stats", "fit_and_evaluate", "fit_jobs", "fmt", "get_experiment", "jsonable",
    "method_set", "run_experiment", "run_jobs", "select", "summary_table", "write_json",
]

#: the standard evaluation-case kinds
KINDS: tuple[str, str, str] = ("interp", "extrap", "own")
#: experiment name -> module defining ``EXPERIMENT`` (a module that does not exist yet is skipped)
EXPERIMENT_MODULES: dict[str, str] = {
    "obstacle": "tpdmp.experiments.obstacle",
    "sweeping": "tpdmp.experiments.sweeping",
    "striking": "tpdmp.experiments.striking",
}


# ------------------------------------------------------------------------------------------------
# methods
@dataclass(frozen=True)
class Method:
    """A named, picklable factory of an unfitted estimator and how to fit it.

    Attributes
    ----------
    name : str
        Display name (the key in result tables).
    factory : callable
        ``factory() -> estimator`` with ``fit(demos, task_params, **fit_kwargs)`` and
        ``generate(task_params, n_steps=..., return_velocities=...)``.
    fit_kwargs : dict
        Extra keyword arguments of ``fit``.
    in_paper : bool
        Whether the paper reports this method.
    paper_name : str or None
        The paper's column for this method (e.g. both GMR1S variants -> ``"GMR1S"``).
    """

    name: str
    factory: Callable[[], Any]
    fit_kwargs: Mapping[str, Any] = field(default_factory=dict)
    in_paper: bool = True
    paper_name: str | None = None

    def __call__(self) -> Any:
        return self.factory()

    def fit(self, estimator: Any, demos: Any, task_params: Any) -> Any:
        """``estimator.fit(demos, task_params, **fit_kwargs)``.

        Parameters
        ----------
        estimator : estimator
            What calling the method built.
        demos : sequence of array_like, each shape (n_steps, n_dofs)
        task_params : array_like, shape (n_demos, n_task_dims)

        Returns
        -------
        estimator
            What ``estimator.fit`` returns (the fitted estimator).
        """
        return estimator.fit(demos, task_params, **dict(self.fit_kwargs))

    def with_params(self, **params: Any) -> Method:
        """The same method with constructor parameters ``params`` added or replaced.

        Parameters
        ----------
        **params
            Keyword arguments of the estimator's constructor.

        Returns
        -------
        Method
            A new method; this one is not modified.
        """
        fac = self.factory
        if isinstance(fac, partial):
            fac = partial(fac.func, *fac.args, **{**fac.keywords, **params})
        else:
            fac = partial(fac, **params)
        return dataclasses.replace(self, factory=fac)

    def with_fit_options(self, **fit_kwargs: Any) -> Method:
        """The same method with ``fit`` keyword arguments added or replaced.

        Parameters
        ----------
        **fit_kwargs
            Keyword arguments of the estimator's ``fit``.

        Returns
        -------
        Method
            A new method; this one is not modified.
        """
        return dataclasses.replace(self, fit_kwargs={**self.fit_kwargs, **fit_kwargs})

    def renamed(self, name: str, in_paper: bool | None = None) -> Method:
        """The same method under another display name.

        Parameters
        ----------
        name : str
        in_paper : bool, optional
            New :attr:`in_paper`; default unchanged.

        Returns
        -------
        Method
            A new method; this one is not modified.
        """
        return dataclasses.replace(self, name=name,
                                   in_paper=self.in_paper if in_paper is None else in_paper)


@lru_cache(maxsize=1)
class OnRecording:
    """Fit an estimator on every ``step``-th sample of each demo; generate on the full grid.

    For demonstrations recorded at a coarse period and linearly up-sampled for learning (the
    paper's striking task: 10 ms up-sampled ten times to 1 ms), the interpolated samples add no
    information, and an exact GP (GPR1S) costs ``O(N^3)`` in all ``N`` samples: fitted on every
    ``step``-th sample it sees exactly the recording, with forcing targets from the recorded
    positions. The last sample of each demo is always kept (so the goal and the duration are
    the demo's). Generation runs on the full grid (``n_steps`` default: the longest demo's
    length).

    Parameters
    ----------
    estimator : callable
        Estimator class or factory (e.g. :class:`tpdmp.baselines.GPR1S`).
    step : int
        Keep every ``step``-th sample of each demo (and its time stamp); default 10, the
        striking task's up-sampling factor.
    **params
        Constructor parameters of ``estimator``.
    """

    def __init__(self, estimator: Callable[..., Any], step: int = 10, **params: Any) -> None:
        self.estimator = estimator
        self.step = step
        self.params = params

    @property
    def learns_goal_(self) -> bool:
        return bool(getattr(self.model_, "learns_goal_", False))

    @property
    def starts_(self) -> FloatArray:
        """The wrapped model's demo starts, shape (n_demos, n_dofs)."""
        return np.asarray(self.model_.starts_)

    @property
    def goals_(self) -> FloatArray:
        """The wrapped model's demo goals, shape (n_demos, n_dofs)."""
        return np.asarray(self.model_.goals_)

    def get_params(self) -> dict[str, Any]:
        """The wrapped estimator's parameters, its class and ``step``."""
        name = getattr(self.estimator, "__name__", repr(self.estimator))
        return {"estimator": name, "step": self.step, **self.params}

    def fit(self, demos: Any, task_params: Any, times: Any = None, **kwargs: Any) -> OnRecording:
        """Fit the wrapped estimator on every ``step``-th sample (and the last) of each demo.

        Parameters
        ----------
        demos : list of array_like, each shape (n_steps_o, n_dofs)
        task_params : array_like, shape (n_demos, n_task_dims)
        times : list of array_like, each shape (n_steps_o,), optional
        **kwargs
            Passed to the wrapped estimator's ``fit``.

        Returns
        -------
        self
        """
        from ..core.validation import check_int

        k = check_int(self.step, "step")

        def keep(n: int) -> np.ndarray:
            idx = np.arange(0, n, k)
            return idx if idx[-1] == n - 1 else np.append(idx, n - 1)

        arrays = [np.asarray(d) for d in demos]
        self.n_steps_ = max(len(d) for d in arrays)
        sub = [d[keep(len(d))] for d in arrays]
        tsub = None if times is None else [np.asarray(t)[keep(len(t))] for t in times]
        self.model_ = self.estimator(**self.params).fit(sub, task_params, tsub, **kwargs)
        return self

    def _predict_goal(self, T: FloatArray) -> FloatArray:
        return self.model_._predict_goal(T)

    def generate(self, task_params: Any, start: Any = None, goal: Any = None,
                 duration: Any = None, n_steps: Any = None, **kwargs: Any,
                 ) -> tuple[FloatArray, ...]:
        """The wrapped model's ``generate`` on the full grid (``n_steps`` default: the demos')."""
        return self.model_.generate(task_params, start=start, goal=goal, duration=duration,
                                    n_steps=n_steps or self.n_steps_, **kwargs)


def _base_methods() -> tuple[Method, ...]:
    from ..core._registry import ESTIMATORS, estimator_class
    from ..estimators.model import PAPER_MODEL, PAPER_PROCEDURE

    def registered(name: str, **kwargs: Any) -> Method:
        """The estimator ``name`` of the registry under its harness name."""
        return Method(ESTIMATORS[name].harness, estimator_class(name), **kwargs)

    TPDMP = estimator_class("TPDMP")
    return (
        registered("TPDMP", paper_name="GMR1S"),
        Method("GMR1S (paper procedure)", partial(TPDMP, **PAPER_PROCEDURE), paper_name="GMR1S"),
        Method("GMR1S no DAEM", partial(TPDMP, **PAPER_MODEL, betas=[1.0]), in_paper=False),
        Method("GMR1S no incomplete data", partial(
               TPDMP, **{**PAPER_MODEL, "options": {**PAPER_MODEL["options"],
                                                   "incomplete_data": False}}),
               in_paper=False),
        registered("LWR2S", paper_name="LWR2S"),
        registered("GPR1S", paper_name="GPR1S"),
        registered("GPR2S", paper_name="GPR2S"),
        registered("TPGMM", paper_name="TP-GMM"),
        registered("Linear2S", in_paper=False),
    )


def base_methods() -> dict[str, Method]:
    """Registry of every method with the library's settings, in display order.

    ``"GMR1S"`` is :class:`tpdmp.TPDMP` with the library defaults, ``"GMR1S (paper procedure)"``
    ``TPDMP(**PAPER_PROCEDURE)``, two ablations of the paper's model (:data:`tpdmp.PAPER_MODEL`:
    without DAEM, without incomplete data; not in the paper), the paper's baselines
    and ``"Linear2S"`` (not in the paper). Experiments adapt them with :meth:`Method.with_params`.

    Returns
    -------
    dict of str -> Method
    """
    return {m.name: m for m in _base_methods()}


def method_set(*methods: Method) -> dict[str, Method]:
    """Ordered ``{name: method}`` of an experiment (names must be distinct).

    Parameters
    ----------
    *methods : Method

    Returns
    -------
    dict of str -> Method
        In the order given.
    """
    out: dict[str, Method] = {}
    for m in methods:
        if not isinstance(m, Method):
            raise ValueError(f"methods must be Method instances, got {type(m).__name__}")
        if m.name in out:
            raise ValueError(f"duplicate method name {m.name!r}")
        out[m.name] = m
    return out


def as_methods(methods: Mapping[str, Any]) -> dict[str, Method]:
    """Normalise ``{name: Method or factory}`` (plain factories: ``in_paper=False``).

    Parameters
    ----------
    methods : mapping of str -> Method or callable
        A callable returns an unfitted estimator; a Method under another name is renamed.

    Returns
    -------
    dict of str -> Method
        Not empty.
    """
    out: dict[str, Method] = {}
    for name, m in methods.items():
        if isinstance(m, Method):
            out[name] = m if m.name == name else m.renamed(name)
        elif callable(m):
            out[name] = Method(name, m, in_paper=False)
        else:
            raise ValueError(f"methods[{name!r}] must be a Method or a callable returning an "
                             "estimator")
    if not out:
        raise ValueError("methods must not be empty")
    return out


def _estimator_key(method: Method) -> bytes | None:
    """Identity of what a method fits (class, parameters, fit options), or None if unknown.

    Pickled rather than ``repr``-ed: the repr of a large array elides its middle.
    """
    try:
        est = method()
        params = est.get_params()
        return pickle.dumps((type(est).__module__, type(est).__qualname__,
                             sorted(params.items()), sorted(method.fit_kwargs.items())))
    except Exception:
        return None


def _duplicates(methods: Mapping[str, Method]) -> dict[str, str]:
    """Map each method that fits the same estimator as an earlier one to that earlier name."""
    first: dict[bytes, str] = {}
    same: dict[str, str] = {}
    for name, m in methods.items():
        key = _estimator_key(m)
        if key is None:
            continue
        if key in first:
            same[name] = first[key]
        else:
            first[key] = name
    return same


# ------------------------------------------------------------------------------------------------
# result schema
@dataclass
class Case:
    """One method evaluated on one case.

    Attributes
    ----------
    method : str
    kind : str
        ``"interp"``, ``"extrap"``, ``"own"`` or an experiment-specific kind.
    task : tuple of float
        The task parameters of the case (or its initial value when they change).
    metrics : dict of str -> float
        NaN when not measured or when the method failed.
    group : str
        Sub-experiment (obstacle: the demo family); ``""`` if there is one.
    meta : dict
        Anything else JSON-serialisable (e.g. the case's index in its grid).
    """

    method: str
    kind: str
    task: tuple[float, ...]
    metrics: dict[str, float]
    group: str = ""
    meta: dict[str, Any] = field(default_factory=dict)


@dataclass
class MethodRun:
    """One method fitted in one group: what was fitted and how it went."""

    method: str
    group: str = ""
    in_paper: bool = True
    paper_name: str | None = None
    params: dict[str, Any] = field(default_factory=dict)
    fit_time: float = float("nan")
    warnings: list[str] = field(default_factory=list)
    failure: str | None = None


@dataclass
class MethodOutput:
    """What :func:`fit_and_evaluate` returns from a worker."""

    run: MethodRun
    cases: list[Case] = field(default_factory=list)
    arrays: dict[str, FloatArray] = field(default_factory=dict)
    model: Any = None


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


_STATS: dict[str, Callable[[FloatArray], float]] = {
    "me": lambda v: error_stats(v)[0],
    "sd": lambda v: error_stats(v)[1],
    "mean": lambda v: float(np.mean(v)),
    "max": lambda v: float(np.max(v)),
    "min": lambda v: float(np.min(v)),
}


@dataclass
class ExperimentResult:
    """Every case of every method of one experiment run (the one result schema).

    Attributes
    ----------
    experiment : str
    units : str
        Units of the metrics (e.g. ``"m"``).
    methods : list of str
        Display order.
    groups : list of str
        Sub-experiments in order (``[""]`` if none).
    runs : list of MethodRun
    cases : list of Case
    details : dict
        Experiment-specific JSON-serialisable data (grids, the paper's numbers, ...).
    meta : dict
        Runtime, backend, jobs, ... (filled by :func:`run_experiment`).
    tables : list of Table
        Filled by :func:`run_experiment` (``experiment.tables(result)``).
    models : dict of (group, method) -> fitted estimator (not serialised)
    extra : any
        The experiment's own result objects, e.g. for figures (not serialised).
    """

    experiment: str
    units: str
    methods: list[str]
    groups: list[str] = field(default_factory=lambda: [""])
    runs: list[MethodRun] = field(default_factory=list)
    cases: list[Case] = field(default_factory=list)
    details: dict[str, Any] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)
    tables: list[Table] = field(default_factory=list)
    models: dict[tuple[str, str], Any] = field(default_factory=dict)
    extra: Any = None

    def run(self, method: str, group: str = "") -> MethodRun:
        """The :class:`MethodRun` of ``method`` in ``group``.

        Parameters
        ----------
        method : str
        group : str
            ``''`` for an experiment without groups.

        Returns
        -------
        MethodRun
        """
        for r in self.runs:
            if r.method == method and r.group == group:
                return r
        raise ValueError(f"no run of method {method!r} in group {group!r}")

    def values(self, method: str, metric: str, kinds: Iterable[str] | None = None,
               group: str = "") -> FloatArray:
        """Values of ``metric`` over the cases of ``method`` (optionally of some kinds), in order.

        Parameters
        ----------
        method, metric : str
        kinds : iterable of str, optional
            Case kinds to keep (e.g. ``('extrap',)``); default all.
        group : str

        Returns
        -------
        ndarray, shape (n_cases,)
        """
        ks = None if kinds is None else set(kinds)
        return np.array([c.metrics.get(metric, np.nan) for c in self.cases
                         if c.method == method and c.group == group
                         and (ks is None or c.kind in ks)], dtype=float)

    def stat(self, method: str, metric: str, kinds: Iterable[str] | None = None,
             stat: str = "me", group: str = "") -> float:
        """``stat`` (``me``, ``sd``, ``mean``, ``max``, ``min``) of :meth:`values`; NaN if empty.

        Parameters
        ----------
        method, metric : str
        kinds : iterable of str, optional
        stat : {'me', 'sd', 'mean', 'max', 'min'}
        group : str

        Returns
        -------
        float
        """
        if stat not in _STATS:
            raise ValueError(f"stat must be one of {tuple(_STATS)}, got {stat!r}")
        v = self.values(method, metric, kinds, group)
        return _STATS[stat](v) if v.size else float("nan")

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form (NaN and inf -> None); models and ``extra`` are left out.

        Returns
        -------
        dict
        """
        return jsonable({
            "experiment": self.experiment, "units": self.units, "methods": self.methods,
            "groups": self.groups, "runs": [dataclasses.asdict(r) for r in self.runs],
            "cases": [dataclasses.asdict(c) for c in self.cases], "details": self.details,
            "tables": [dataclasses.asdict(t) for t in self.tables], "meta": self.meta,
        })


def jsonable(value: Any) -> Any:
    """Plain-JSON version of numbers, arrays, containers; NaN/inf -> None; others -> str.

    Parameters
    ----------
    value : object

    Returns
    -------
    object
        Built from dict, list, bool, int, float, str and None only.
    """
    return state_jsonable(value, _plain)


def _plain(value: Any) -> Any:
    """:func:`jsonable` of a value that is no array, NumPy scalar, tuple or list."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, bool):
        return value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, (float, np.floating)):  # np.longdouble: item() keeps it
        v = float(value)
        return v if math.isfinite(v) else None
    if value is None or isinstance(value, str):
        return value
    name = getattr(value, "__qualname__", None)
    if name is not None:
        return f"{getattr(value, '__module__', '')}.{name}"
    return repr(value)


def write_json(result: ExperimentResult | Mapping[str, Any], path: str | os.PathLike[str]) -> Path:
    """Write a result (or a plain mapping) as JSON, atomically (a failure leaves no file).

    Parameters
    ----------
    result : ExperimentResult or mapping
    path : path-like
        Parent directories are created.

    Returns
    -------
    Path
    """
    data = result.to_dict() if isinstance(result, ExperimentResult) else jsonable(dict(result))
    text = json.dumps(data, indent=1, allow_nan=False)
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return p


# ------------------------------------------------------------------------------------------------
# fitting and evaluating one method (runs in a worker)
def _params(model: Any) -> dict[str, Any]:
    try:
        return dict(model.get_params())
    except Exception:  # estimators without get_params
        return {}


def fit_and_evaluate(
    method: Method, demos: Sequence[Any], task_params: Any,
    evaluate: Callable[[Any], tuple[list[Case], dict[str, FloatArray]]], group: str = "",
) -> MethodOutput:
    """Fit ``method`` on the demos and evaluate it; a failure is recorded, not raised.

    Parameters
    ----------
    method : Method
    demos : sequence of ndarray, each shape (n_steps_o, n_dofs)
    task_params : ndarray, shape (n_demos, n_task_dims)
    evaluate : callable
        ``evaluate(model) -> (cases, arrays)``; picklable for the process backends.
    group : str

    Returns
    -------
    MethodOutput
        ``cases`` empty and ``run.failure`` set if building, fitting or evaluating raised.
    """
    run = MethodRun(method.name, group, method.in_paper, method.paper_name)
    out = MethodOutput(run)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            model = method()
            t0 = time.perf_counter()
            method.fit(model, demos, task_params)
            run.fit_time = time.perf_counter() - t0
            out.model = model
            run.params = _params(model)
            with quiet():  # the experiments extrapolate on purpose: no ExtrapolationWarning
                cases, arrays = evaluate(model)
            out.cases = [dataclasses.replace(c, method=method.name, group=group) for c in cases]
            out.arrays = dict(arrays)
        except Exception as exc:  # a failing method is reported, not fatal for the experiment
            run.failure = f"{type(exc).__name__}: {exc}"
            out.cases, out.arrays = [], {}
    seen: dict[str, None] = {}
    for w in caught:
        seen.setdefault(f"{w.category.__name__}: {w.message}", None)
    run.warnings = list(seen)[:20]
    return out


def _rename(out: MethodOutput, method: Method) -> MethodOutput:
    run = dataclasses.replace(out.run, method=method.name, in_paper=method.in_paper,
                              paper_name=method.paper_name)
    cases = [dataclasses.replace(c, method=method.name) for c in out.cases]
    return MethodOutput(run, cases, out.arrays, out.model)


def fit_jobs(
    methods: Mapping[str, Method],
    groups: Mapping[str, tuple[Sequence[Any], Any, Callable[[Any], Any]]],
) -> tuple[list[Job], Callable[[Sequence[Any]], dict[tuple[str, str], MethodOutput]]]:
    """Jobs fitting every method in every group, identical estimators fitted once per group.

    Parameters
    ----------
    methods : mapping of str -> Method
    groups : mapping of str -> (demos, task_params, evaluate)
        The data and the evaluation of each group (``{"": ...}`` for a single one).

    Returns
    -------
    jobs : list of Job
        Labelled ``"group: method"`` (``"method"`` for the group ``""``).
    collect : callable
        ``collect(outputs) -> {(group, method): MethodOutput}`` for the outputs of
        :func:`run_jobs` (duplicates get a copy of the first method's output under their name).
    """
    same = _duplicates(methods)
    keys = [(g, name) for g in groups for name in methods if name not in same]
    jobs = [Job(f"{g}: {name}" if g else name, fit_and_evaluate,
                (methods[name], groups[g][0], groups[g][1], groups[g][2], g)) for g, name in keys]

    def collect(outputs: Sequence[Any]) -> dict[tuple[str, str], MethodOutput]:
        done = dict(zip(keys, outputs, strict=True))
        return {(g, name): (done[(g, name)] if name not in same
                            else _rename(done[(g, same[name])], methods[name]))
                for g in groups for name in methods}

    return jobs, collect


# ------------------------------------------------------------------------------------------------
# tables (data only)
@dataclass
class Note:
    """A line under a table; ``level``: ``"info"``, ``"ok"``, ``"bad"`` or ``"warn"``."""

    text: str
    level: str = "info"


@dataclass
class Table:
    """A table as strings: ``rows[i][j]`` is the cell of ``columns[j]``."""

    title: str
    columns: list[str]
    rows: list[list[str]] = field(default_factory=list)
    notes: list[Note] = field(default_factory=list)


@dataclass(frozen=True)
class Column:
    """A summary column: ``stat`` of ``metric`` over the cases of ``kinds``, times ``scale``."""

    header: str
    metric: str
    kinds: tuple[str, ...] | None
    stat: str = "me"
    scale: float = 1e3
    digits: int = 2


def fmt(value: float | None, scale: float = 1.0, digits: int = 2) -> str:
    """``value * scale`` with ``digits`` decimals, ``"-"`` for None / NaN.

    Parameters
    ----------
    value : float or None
    scale : float
        E.g. ``1e3`` for m -> mm.
    digits : int

    Returns
    -------
    str
    """
    if value is None or not math.isfinite(value):
        return "-"
    return f"{scale * value:.{digits}f}"


def summary_table(
    result: ExperimentResult, title: str, columns: Sequence[Column], group: str = "",
    methods: Sequence[str] | None = None, fit_time: bool = True,
) -> Table:
    """One row per method: the given summary columns (and the fit time in seconds).

    Parameters
    ----------
    result : ExperimentResult
    title : str
    columns : sequence of Column
    group : str
    methods : sequence of str, optional
        Default ``result.methods``.
    fit_time : bool
        Add a ``fit (s)`` column.

    Returns
    -------
    Table
    """
    names = list(result.methods if methods is None else methods)
    t = Table(title, ["method"] + [c.header for c in columns] + (["fit (s)"] if fit_time else []))
    for m in names:
        row = [m] + [fmt(result.stat(m, c.metric, c.kinds, c.stat, group), c.scale, c.digits)
                     for c in columns]
        if fit_time:
            row.append(fmt(result.run(m, group).fit_time))
        t.rows.append(row)
    return t


def claim_lowest(
    result: ExperimentResult, claim: str, method: str, others: Sequence[str],
    metric: str = "error", kinds: Sequence[str] = ("extrap",), group: str = "",
) -> Note:
    """Check a paper claim "``method`` has the lowest ME of ``metric``" against ``others``.

    Each kind in ``kinds`` is checked separately; methods not in the result are ignored.

    Parameters
    ----------
    result : ExperimentResult
    claim : str
        The claim's text, for the note.
    method : str
        The method the paper says is best.
    others : sequence of str
        The methods it must beat.
    metric : str
    kinds : sequence of str
    group : str

    Returns
    -------
    Note
        ``level="ok"`` if reproduced, ``"bad"`` with the methods it does not beat otherwise,
        ``"info"`` (not checked) if ``method`` or all of ``others`` were not run.
    """
    wanted = list(others)
    others = [m for m in wanted if m in result.methods and m != method]
    if method not in result.methods or not others:
        return Note(f"Paper claim '{claim}': not checked ({method} and at least one of "
                    f"{', '.join(wanted)} must be run)", "info")
    beaten: list[str] = []
    for k in kinds:
        g = result.stat(method, metric, (k,), "me", group)
        beaten += [f"{m} ({k})" for m in others
                   if not g < result.stat(m, metric, (k,), "me", group)]
    vs = ", ".join(others)
    if not beaten:
        return Note(f"Paper claim '{claim}' ({method} vs {vs}): reproduced", "ok")
    return Note(f"Paper claim '{claim}' ({method} vs {vs}): not reproduced "
                f"(not better than: {', '.join(beaten)})", "bad")


def diagnostics(result: ExperimentResult, max_warnings: int = 3) -> list[Note]:
    """Failures (``"bad"``) and the first warnings of every run (``"warn"``) as notes.

    Parameters
    ----------
    result : ExperimentResult
    max_warnings : int
        Warnings listed per run.

    Returns
    -------
    list of Note
    """
    notes: list[Note] = []
    for r in result.runs:
        where = f"{r.group}: {r.method}" if r.group else r.method
        if r.failure is not None:
            notes.append(Note(f"FAILED {where}: {r.failure}", "bad"))
        notes += [Note(f"warning {where}: {w}", "warn") for w in r.warnings[:max_warnings]]
    return notes


# ------------------------------------------------------------------------------------------------
# experiments
@dataclass(frozen=True)
class Option:
    """An experiment-specific option (``--name`` on the command line; ``_`` becomes ``-``)."""

    name: str
    default: Any = None
    help: str = ""
    choices: tuple[str, ...] | None = None
    type: type = str
    multiple: bool = False
    is_flag: bool = False


@dataclass
class Plan:
    """The jobs of an experiment run and how to assemble their outputs."""

    jobs: list[Job]
    assemble: Callable[[list[Any]], ExperimentResult]


@dataclass(frozen=True)
class Experiment:
    """An experiment that ``tpdmp bench <name>`` can run (see the module docstring)."""

    name: str
    help: str
    plan: Callable[..., Plan]
    tables: Callable[[ExperimentResult], list[Table]]
    methods: Callable[[], dict[str, Method]]
    options: tuple[Option, ...] = ()
    figures: Callable[[ExperimentResult, str, int], list[Path]] | None = None


def available_experiments() -> list[str]:
    """Names in :data:`EXPERIMENT_MODULES` whose module exists (not imported).

    Returns
    -------
    list of str
    """
    out = []
    for name, mod in EXPERIMENT_MODULES.items():
        try:
            found = importlib.util.find_spec(mod) is not None
        except ModuleNotFoundError:
            found = False
        if found:
            out.append(name)
    return out


def get_experiment(name: str) -> Experiment:
    """Import the experiment's module and return its ``EXPERIMENT``.

    Parameters
    ----------
    name : str
        A key of :data:`EXPERIMENT_MODULES`.

    Returns
    -------
    Experiment
    """
    if name not in EXPERIMENT_MODULES:
        raise ValueError(f"experiment must be one of {list(EXPERIMENT_MODULES)}, got {name!r}")
    mod = importlib.import_module(EXPERIMENT_MODULES[name])
    exp = getattr(mod, "EXPERIMENT", None)
    if not isinstance(exp, Experiment):
        raise ValueError(f"{EXPERIMENT_MODULES[name]} defines no EXPERIMENT")
    return exp


def select(methods: Mapping[str, Method], names: Sequence[str] | None) -> dict[str, Method]:
    """The methods named in ``names`` (all if None or empty), in the experiment's order.

    Parameters
    ----------
    methods : mapping of str -> Method
    names : sequence of str or None

    Returns
    -------
    dict of str -> Method
    """
    if not names:
        return dict(methods)
    unknown = [n for n in names if n not in methods]
    if unknown:
        raise ValueError(f"unknown method(s) {unknown}; choose from {list(methods)}")
    return {n: m for n, m in methods.items() if n in names}


def run_experiment(
    experiment: str | Experiment, methods: Sequence[str] | Mapping[str, Any] | None = None,
    options: Mapping[str, Any] | None = None, n_jobs: int = 1, backend: str = "loky",
    scheduler: Any = None, progress: ProgressFn | None = None,
) -> ExperimentResult:
    """Plan, run (:func:`run_jobs`) and assemble an experiment, then build its tables.

    Parameters
    ----------
    experiment : str or Experiment
    methods : sequence of str or mapping of str -> Method / factory, optional
        Names among ``experiment.methods()`` or the methods themselves; default all.
    options : mapping, optional
        The experiment's own options (keyword arguments of its ``plan``).
    n_jobs, backend, scheduler, progress :
        See :func:`run_jobs`.

    Returns
    -------
    ExperimentResult
        With ``tables`` and ``meta`` (``runtime_s``, ``n_jobs``, ``backend``) filled in.
    """
    exp = get_experiment(experiment) if isinstance(experiment, str) else experiment
    if isinstance(methods, Mapping):
        meths = as_methods(methods)
    else:
        meths = select(exp.methods(), None if methods is None else list(methods))
    t0 = time.perf_counter()
    plan = exp.plan(meths, **dict(options or {}))
    outputs = run_jobs(plan.jobs, n_jobs=n_jobs, backend=backend, scheduler=scheduler,
                       progress=progress)
    result = plan.assemble(outputs)
    result.meta.update(runtime_s=time.perf_counter() - t0, n_jobs=n_jobs, backend=backend,
                       n_fits=len(plan.jobs))
    result.tables = exp.tables(result)
    return result
