"""Acceptance benchmark of issue 7: generalization of GMR1S and the baselines on the validation families.

For every family of :mod:`tpdmp.datasets.families` (both halves) and every method it fits the
demonstrations and reports, with the metrics defined in that module:

* own-demo error (worst demo and DOF, absolute and relative to the DOF range; target
  ``<= max(1e-3, 0.5 % range)``),
* interpolation and extrapolation error (mean over the tasks of the worst deviation from the
  ground truth over the motion),
* end-point error at ``t = tau`` (position, and the speed there),

for the library default ``TPDMP()``, ``TPDMP(**PAPER_MODEL)`` (the paper's model with the
library's DMP constants, the default before issue 7), ``TPDMP(**PAPER_PROCEDURE)``, Linear2S and the paper's
baselines LWR2S, GPR1S, GPR2S and TP-GMM, and the check of issue 7 item 3 per family: the
default's extrapolation error ``<= 1.25 x`` the best baseline's and strictly below LWR2S,
GPR1S, GPR2S and TP-GMM.

Methods that learn goals (``family.goal_as_task_param``): ``fit(..., goal_as_task_param=True)``
for TPDMP and the DMP baselines (``False`` otherwise, as before ``'auto'`` became the default).
TP-GMM does not learn goals (``goal_as_task_param=False``): it reproduces with the mean
demonstrated goal and three frames (start, goal, and a task frame at ``start + S T`` with ``S``
the least-squares slope in ``T`` of the demos' positions at mid-motion; for the obstacle task
this is the paper's frame at the desired height). The methods
come from the harness registry (``tpdmp.experiments._harness.base_methods``) with the obstacle
experiment's settings, except for GPR1S's cost (the exact GP is ``O(N^3)`` in the ``N`` samples
of all demos): its ML-II hyper-parameters are fitted on :data:`GPR1S_POINTS` evenly subsampled
points per DOF, as in the sweeping experiment (the GP is then conditioned on every sample; the
obstacle experiment's 600 points fit in GPR1S's default 1000), and on the families whose demos
were recorded at 10 ms and up-sampled ten times (``Family.upsample > 1``: swing_up, strike7,
striking) it is fitted on the recorded samples only, every 10th
(:class:`tpdmp.experiments._harness.OnRecording`, as in the striking experiment; the linear
interpolation adds no information), and generates on the full grid. Both are stated in the
table header; their effect on GPR1S's errors is measured in ``benchmarks/README.md``.
The jobs run on the harness runner (loky or Dask), the slow families first.

Usage::

    python benchmarks/generalization.py [--jobs 2] [--half tune|validate] [--families a,b]
        [--methods "GMR1S,Linear2S"] [--tag NAME]

writes ``benchmarks/results/generalization[_TAG].md`` and ``.json`` and prints the Markdown.
``make bench-accuracy`` runs it with ``nice`` and two jobs.
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import platform
import subprocess
import sys
import time
import warnings
from functools import partial
from pathlib import Path
from typing import Any

# one BLAS thread per process (set before NumPy loads; the workers inherit it): the jobs supply
# the parallelism, and oversubscribed BLAS threads make the GP baselines many times slower
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

from tpdmp import PAPER_MODEL, TPDMP  # noqa: E402
from tpdmp.datasets.families import (  # noqa: E402
    FAMILY_NAMES,
    Family,
    evaluate,
    get_family,
    summarize,
)
from tpdmp.estimators._distance import quiet  # noqa: E402
from tpdmp.experiments._harness import Method, OnRecording, base_methods  # noqa: E402
from tpdmp.experiments._runner import BACKENDS, Job, run_jobs  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
DEFAULT = "GMR1S"
#: the paper's baselines: the default must be strictly better in extrapolation than each
PAPER_BASELINES = ("LWR2S", "GPR1S", "GPR2S", "TP-GMM")
BASELINES = ("Linear2S", *PAPER_BASELINES)
#: the default's extrapolation error may be at most this factor times the best baseline's
FACTOR = 1.25
#: GPR1S's ML-II hyper-parameters are fitted on this many evenly subsampled points per DOF (its
#: default 1000 costs minutes per family here; as in the sweeping experiment)
GPR1S_POINTS = 400


class TaskFrames:
    """TP-GMM frames ``(start, start + S T, goal)``, all ``A = I`` (time is the first entry).

    Parameters
    ----------
    slope : ndarray, shape (n_dofs, n_task_dims)
    """

    def __init__(self, slope: np.ndarray) -> None:
        self.slope = np.asarray(slope, dtype=float)

    def __call__(self, task: Any, start: Any, goal: Any) -> tuple[np.ndarray, np.ndarray]:
        T = np.atleast_1d(np.asarray(task, dtype=float))
        x0, g = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
        b = np.stack([np.r_[0.0, x0], np.r_[0.0, x0 + self.slope @ T], np.r_[0.0, g]])
        D = x0.size + 1
        return np.broadcast_to(np.eye(D), (3, D, D)).copy(), b


def mid_motion_slope(family: Family) -> np.ndarray:
    """Least-squares slope (n_dofs, n_task_dims) of the demos' ``x(u = 1/2) - x(0)`` in ``T``."""
    mids = np.array([d[np.searchsorted(t / t[-1], 0.5)] - d[0]
                     for d, t in zip(family.demos, family.times, strict=True)])
    X = np.hstack([np.ones((family.n_demos, 1)), family.task])
    return np.linalg.lstsq(X, mids, rcond=None)[0][1:].T


def methods(family: Family) -> dict[str, Method]:
    """The compared methods for ``family``, from the harness registry (display order).

    :func:`tpdmp.experiments._harness.base_methods` with the family's settings: goals learned
    where the family says so, GPR1S with ML-II on :data:`GPR1S_POINTS` points (and on the
    recorded samples of up-sampled demos, :class:`OnRecording`), TP-GMM with
    :class:`TaskFrames`; plus ``TPDMP(**PAPER_MODEL)``.
    """
    reg = base_methods()
    goal = {"goal_as_task_param": family.goal_as_task_param}  # fit option of every DMP method
    gpr1s = reg["GPR1S"].with_params(max_fit_points=GPR1S_POINTS)
    if family.upsample > 1:
        gpr1s = Method("GPR1S", partial(OnRecording, reg["GPR1S"].factory, step=family.upsample,
                                        max_fit_points=GPR1S_POINTS), paper_name="GPR1S")
    out = [
        reg[DEFAULT].with_fit_options(**goal),
        Method("GMR1S (paper model)", partial(TPDMP, **PAPER_MODEL), in_paper=False)
        .with_fit_options(**goal),
        reg["GMR1S (paper procedure)"].with_fit_options(**goal),
        reg["Linear2S"].with_params(n_basis=10).with_fit_options(**goal),
        reg["LWR2S"].with_params(n_basis=10, n_task_kernels=5).with_fit_options(**goal),
        gpr1s.with_fit_options(**goal),
        reg["GPR2S"].with_params(n_basis=10).with_fit_options(**goal),
        # TP-GMM keeps the mean demonstrated goal (its frames are the family's, see above)
        reg["TP-GMM"].with_params(n_components=4, frames=TaskFrames(mid_motion_slope(family)))
        .with_fit_options(goal_as_task_param=False),
    ]
    return {m.name: m for m in out}


def run_one(family_name: str, method: str, log: Path | None = None,
            fps: dict[str, str | None] | None = None) -> dict[str, Any]:
    """Fit one method on one family and summarize its errors (never raises).

    With ``log``, the row (with the code fingerprints ``fps``) is also appended to that
    JSON-lines file as soon as it is done.
    """
    f = get_family(family_name)
    out: dict[str, Any] = {"family": family_name, "method": method, "fingerprint": fps}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            m = methods(f)[method]
            model = m()
            t0, c0 = time.perf_counter(), time.process_time()
            model.fit(f.demos, f.task, f.times, **dict(m.fit_kwargs))
            out["fit_time"] = time.perf_counter() - t0
            t1 = time.perf_counter()
            with quiet():  # the families extrapolate on purpose: no ExtrapolationWarning
                out.update(summarize(evaluate(model, f), f))
            out["eval_time"] = time.perf_counter() - t1
            out["cpu_time"] = time.process_time() - c0  # fit + evaluation, this process
            for attr in ("n_components_", "n_input_components_"):  # K, W chosen from the data
                if hasattr(model, attr):
                    out[attr] = int(np.asarray(getattr(model, attr)).max())
            if hasattr(model, "extrapolation_weight_"):  # lambda per DOF, chosen from the data
                out["extrapolation_weight_"] = [round(float(v), 3)
                                                for v in model.extrapolation_weight_]
        except Exception as exc:  # reported in the table, not fatal
            out["failure"] = f"{type(exc).__name__}: {exc}"
    out["warnings"] = sorted({f"{w.category.__name__}: {str(w.message)[:160]}" for w in caught})
    if log is not None:
        with log.open("a") as fh:  # one short append per row
            fh.write(json.dumps(_clean(out)) + "\n")
    return out


#: code a result depends on besides TPDMP itself; a stored row is reused only if these match
FINGERPRINT_PATHS = ("src/tpdmp/baselines", "src/tpdmp/estimators/base.py", "src/tpdmp/core/dmp.py",
                     "src/tpdmp/core/gmm.py", "src/tpdmp/core/validation.py",
                     "src/tpdmp/core/_numerics.py", "src/tpdmp/core/_backend.py",
                     "src/tpdmp/core/_daem_numba.py", "src/tpdmp/datasets",
                     "src/tpdmp/sim", "src/tpdmp/experiments/_harness.py",
                     "benchmarks/generalization.py")


def fingerprint(paths: tuple[str, ...] = FINGERPRINT_PATHS) -> str | None:
    """Git object ids of ``paths`` at HEAD, or None if unknown or changed in the worktree."""
    root = Path(__file__).resolve().parent.parent
    try:
        dirty = subprocess.run(["git", "diff", "--quiet", "HEAD", "--", *paths], cwd=root)
        if dirty.returncode != 0:
            return None
        ids = subprocess.run(["git", "rev-parse", *[f"HEAD:{p}" for p in paths]], cwd=root,
                             capture_output=True, text=True, check=True).stdout.split()
    except Exception:
        return None
    return ",".join(i[:12] for i in ids)


def fingerprints() -> dict[str, str | None]:
    """``base``: what the baselines depend on; ``all``: the whole package (for GMR1S rows)."""
    return {"base": fingerprint(), "all": fingerprint(("src/tpdmp",))}


def _reusable(r: dict[str, Any], fps: dict[str, str | None]) -> bool:
    key = "base" if r.get("method") in BASELINES else "all"
    have = (r.get("fingerprint") or {}).get(key)
    return have is not None and have == fps[key] and "failure" not in r


def load_reusable(path: Path, meths: list[str], fps: dict[str, str | None]
                  ) -> dict[tuple[str, str], Any]:
    """Rows of ``meths`` from a previous result file (JSON or JSON lines) whose code is unchanged.

    Baseline rows need the same :data:`FINGERPRINT_PATHS`, GMR1S rows the same package tree.
    """
    if not path.exists():
        return {}
    text = path.read_text()
    rows = (json.loads(text)["results"] if path.suffix == ".json"
            else [json.loads(line) for line in text.splitlines() if line.strip()])
    return {(r["family"], r["method"]): {**r, "reused_from": r.get("reused_from", path.name)}
            for r in rows if r.get("method") in meths and _reusable(r, fps)}


def previous_costs(path: Path = RESULTS / "generalization.json") -> dict[tuple[str, str], float]:
    """CPU (else fit wall) time of every (family, method) in the last committed result."""
    try:
        rows = json.loads(path.read_text())["results"]
    except (OSError, ValueError, KeyError):
        return {}
    return {(r["family"], r["method"]): float(r.get("cpu_time") or r.get("fit_time") or 0.0)
            for r in rows}


def run_all(names: list[str], meths: list[str], n_jobs: int, done: dict[tuple[str, str], Any],
            log: Path | None, fps: dict[str, str | None], backend: str = "loky",
            ) -> list[dict[str, Any]]:
    """Run every (family, method) not in ``done`` on the harness runner; progress on stderr.

    Rows are appended to ``log`` as they finish (reused rows first), so an interrupted run can
    be resumed with ``--reuse LOG``.
    """
    tasks = [(f, m) for f in names for m in meths]
    todo = [fm for fm in tasks if fm not in done]
    # the slow jobs first (by their cost in the last committed result, else the families'
    # length), so the workers finish together
    cost = previous_costs()
    todo.sort(key=lambda fm: (-cost.get(fm, math.inf), -len(get_family(fm[0]).truth_times)))
    if log is not None:
        with log.open("a") as fh:
            for fm in tasks:
                if fm in done:
                    fh.write(json.dumps(_clean(done[fm])) + "\n")
    t0 = time.perf_counter()

    def progress(i: int, total: int, label: str) -> None:
        print(f"[{i}/{total} {time.perf_counter() - t0:6.0f} s] {label}", file=sys.stderr,
              flush=True)

    jobs = [Job(f"{f}: {m}", run_one, (f, m, log, fps)) for f, m in todo]
    res = dict(done)
    for r in run_jobs(jobs, n_jobs=n_jobs, backend=backend, progress=progress):
        res[(r["family"], r["method"])] = r
    return [res[fm] for fm in tasks]


def check(rows: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """Issue 7 item 3 for one family: ratio to the best baseline and the strict comparisons."""
    d = rows.get(DEFAULT, {}).get("extrap", math.nan)
    base = {m: rows[m].get("extrap", math.nan) for m in BASELINES if m in rows}
    finite = {m: v for m, v in base.items() if math.isfinite(v)}
    best = min(finite, key=finite.get) if finite else None  # type: ignore[arg-type]
    ratio = d / finite[best] if best is not None and finite[best] > 0 else math.nan
    beaten = [m for m in PAPER_BASELINES if m in base and not d < base[m]]
    return {"default_extrap": d, "best": best, "ratio": ratio,
            "not_strictly_below": beaten,
            "pass": bool(ratio <= FACTOR and not beaten) if math.isfinite(ratio) else False,
            "own_ok": bool(rows.get(DEFAULT, {}).get("own_ok", 0.0) == 1.0),
            "end_ok": bool(rows.get(DEFAULT, {}).get("end_pos_rel", math.inf) <= 1e-3),
            "end_goal_ok": bool(rows.get(DEFAULT, {}).get("end_goal_rel", math.inf) <= 1e-3)}


def _fmt(v: Any, scale: float = 1e3) -> str:
    if v is None or not isinstance(v, (int, float)) or not math.isfinite(v):
        return "—"
    x = v * scale
    return f"{x:.2f}" if abs(x) < 10 else f"{x:.1f}" if abs(x) < 1000 else f"{x:.3g}"


def _kw(r: dict[str, Any]) -> str:
    k, w = r.get("n_components_"), r.get("n_input_components_")
    lam = r.get("extrapolation_weight_")
    shown = "" if lam is None or all(v == 1.0 for v in lam) else (
        f"; λ {'/'.join(f'{v:g}' for v in lam[:3])}{'/…' if len(lam) > 3 else ''}")
    return "" if k is None else f"{k}/{w}{shown}"


def _row(n: str, m: str, r: dict[str, Any], clean: bool) -> str:
    if "failure" in r:
        return f"| {n} | {m} | failed: {r['failure'][:80]} |" + "|" * (10 + clean) + " |"
    star = "†" if "merged_from" in r else "*" if "reused_from" in r else ""
    own = f"{_fmt(r['own'])}" + (f" | {_fmt(r.get('own_clean'))}" if clean else "")
    return (f"| {n} | {m}{star} | {own} | {_fmt(r['own_rel'], 100)} | "
            f"{_fmt(r['interp'])} ({_fmt(r['interp_worst'])}) | "
            f"{_fmt(r['extrap'])} ({_fmt(r['extrap_worst'])}) | {_fmt(r['end_pos'])} | "
            f"{_fmt(r.get('end_goal'))} | {_fmt(r['end_vel'])} | {r['fit_time']:.1f} | "
            f"{_fmt(r.get('cpu_time'), 1)} | {_kw(r)} |")


def _check_lines(fams: list[str], half: str, checks: dict[str, Any]) -> list[str]:
    lines = ["", f"### Checks of the default ({DEFAULT}) on the {half} half", "",
             "| family | extrap | best baseline | ratio (<= 1.25) | not strictly below |"
             " item 3 | own <= tol | end <= 0.1 % (true goal) | end <= 0.1 % (own goal) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for n in fams:
        c = checks[n]
        lines.append(
            f"| {n} | {_fmt(c['default_extrap'])} | {c['best']} | "
            f"{_fmt(c['ratio'], 1)} | {', '.join(c['not_strictly_below']) or 'none'} | "
            f"{'pass' if c['pass'] else 'FAIL'} | {'yes' if c['own_ok'] else 'no'} | "
            f"{'yes' if c['end_ok'] else 'no'} | {'yes' if c.get('end_goal_ok') else 'no'} |")
    cs = [checks[n] for n in fams]
    ratios = [c["ratio"] for c in cs if math.isfinite(c["ratio"])]
    med = f"{np.median(ratios):.2f}" if ratios else "—"
    lines += ["", f"{half}: item 3 passes on {sum(c['pass'] for c in cs)} of {len(fams)} "
              f"families (median ratio {med}); own-demo within tolerance on "
              f"{sum(c['own_ok'] for c in cs)}, end point within 0.1 % of the range of the true "
              f"goal on {sum(c['end_ok'] for c in cs)} and of the model's own goal on "
              f"{sum(bool(c.get('end_goal_ok')) for c in cs)}.", ""]
    return lines


def markdown(results: list[dict[str, Any]], names: list[str], meths: list[str],
             header: dict[str, Any]) -> str:
    by = {(r["family"], r["method"]): r for r in results}
    clean = any("own_clean" in r for r in results)
    lines = [
        "# Generalization benchmark (issue 7 acceptance)", "",
        f"- date: {header['date']}", f"- command: `{header['command']}`",
        f"- commit: `{header['commit']}`; wall time {header['wall_time']:.0f} s with "
        f"{header['jobs']} jobs on {header['machine']}",
        *([f"- rows marked * were reused from {', '.join(header['reused'])} (same code "
           "fingerprint of the baselines, DMP core, kernels, families and this script)"]
          if header["reused"] else []),
        *([f"- rows marked † were not re-run: taken from {header['merged']}"]
          if header.get("merged") else []),
        f"- GPR1S (cost of the exact GP): ML-II hyper-parameters on {GPR1S_POINTS} evenly "
        "subsampled points per DOF, conditioned on every sample; on the up-sampled families "
        "(demos recorded at 10 ms, up-sampled 10x: swing_up, strike7, striking) fitted on the "
        "recorded samples (every 10th), generated on the full grid.",
        "",
        "Families and metrics: `tpdmp.datasets.families` (docstring). Errors in mm (families in m)"
        " or mrad (families in rad): *own* = worst own-demo deviation from the recording"
        + (" (*own clean*: from the noise-free demo)" if clean else "")
        + " (and in % of the DOF range); *interp* / *extrap* = mean over the evaluation tasks "
        "of the worst deviation from the ground truth over the motion (worst task in brackets); "
        "*end* = worst |x(tau) - true goal|; *end own* = worst |x(tau) - the model's own goal| "
        "(given, or predicted when goals are learned); *v_end* = worst speed at tau (mm/s or "
        "mrad/s). *fit s* = fit wall time, *cpu s* = CPU time of fit + evaluation (one process)."
        " *K/W; λ* = the components chosen and, when not all 1, the extrapolation weight per"
        " DOF beyond the demonstrated box (`extrapolation_weight_`). `—` = failed.", "",
    ]
    for half in ("tune", "validate"):
        fams = [n for n in names if get_family(n).half == half]
        if not fams:
            continue
        lines += [f"## Half: {half}", ""]
        heads = ["family", "method", "own", *(["own clean"] if clean else []), "own %", "interp",
                 "extrap", "end", "end own", "v_end", "fit s", "cpu s", "K/W; λ"]
        lines += ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
        lines += [_row(n, m, by[(n, m)], clean) for n in fams for m in meths]
        lines += _check_lines(fams, half, header["checks"])
    warned = sorted({(r["method"], w) for r in results for w in r.get("warnings", [])})
    if warned:
        lines += ["## Warnings raised (method: warning)", ""]
        lines += [f"- {m}: {w}" for m, w in warned[:40]]
        lines.append("")
    return "\n".join(lines)


def summary(payload: dict[str, Any]) -> str:
    """One row per family (README / docs table) from a result file's payload (Markdown).

    The default's own / interp / extrap error and its end-point error against the true goal and
    its own goal, the best baseline's extrapolation, Linear2S's and ``PAPER_PROCEDURE``'s, and
    the item-3 check, in mm or mrad.
    """
    rows: dict[str, dict[str, Any]] = {}
    for r in payload["results"]:
        if "failure" not in r:
            rows.setdefault(r["family"], {})[r["method"]] = r
    lines = ["| family (half) | default own / interp / extrap | end: true / own goal | "
             "best baseline extrap | Linear2S extrap | paper procedure extrap | item 3 |",
             "|---|---|---|---|---|---|---|"]
    for n, half in payload["families"].items():
        d, c = rows.get(n, {}).get(DEFAULT, {}), payload["checks"][n]
        best = rows.get(n, {}).get(c["best"] or "", {})
        lin = rows.get(n, {}).get("Linear2S", {})
        pp = rows.get(n, {}).get("GMR1S (paper procedure)", {})
        noisy = get_family(n).noise_std > 0
        own = (f"{_fmt(d.get('own_clean'))} (clean)" if noisy and "own_clean" in d
               else _fmt(d.get("own")))
        verdict = "pass" if c["pass"] else (
            f"**FAIL** (ratio {_fmt(c['ratio'], 1)}"
            + (f"; not below {', '.join(c['not_strictly_below'])}"
               if c["not_strictly_below"] else "") + ")")
        lines.append(
            f"| {n} ({half}) | {own} / {_fmt(d.get('interp'))} / {_fmt(d.get('extrap'))} | "
            f"{_fmt(d.get('end_pos'))} / {_fmt(d.get('end_goal'))} | "
            f"{_fmt(best.get('extrap'))} ({c['best']}) | {_fmt(lin.get('extrap'))} | "
            f"{_fmt(pp.get('extrap'))} | {verdict} |")
    lines += ["", "Where Linear2S is better than the default (family: metric default / Linear2S):"]
    for n in payload["families"]:
        d, lin = rows.get(n, {}).get(DEFAULT, {}), rows.get(n, {}).get("Linear2S", {})
        worse = [f"{k} {_fmt(d[k])} / {_fmt(lin[k])}" for k in
                 ("own", "interp", "extrap", "end_pos", "end_goal")
                 if isinstance(d.get(k), float) and isinstance(lin.get(k), float)
                 and lin[k] < d[k]]
        if worse:
            lines.append(f"- {n}: {', '.join(worse)}")
    return "\n".join(lines)


MARK_START, MARK_END = "<!-- generalization-summary:start -->", "<!-- generalization-summary:end -->"


def update_table(doc: Path, table: str) -> None:
    """Replace the text between :data:`MARK_START` and :data:`MARK_END` in ``doc`` by ``table``."""
    text = doc.read_text()
    i, j = text.index(MARK_START) + len(MARK_START), text.index(MARK_END)
    doc.write_text(text[:i] + "\n" + table + "\n" + text[j:])


class LoadSampler:
    """The machine's 1-minute load average, sampled every ``period`` s in a daemon thread."""

    def __init__(self, period: float = 10.0) -> None:
        import threading

        self.samples = [os.getloadavg()[0]]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(period,), daemon=True)
        self._thread.start()

    def _run(self, period: float) -> None:
        while not self._stop.wait(period):
            self.samples.append(os.getloadavg()[0])

    def stop(self) -> None:
        self._stop.set()
        self.samples.append(os.getloadavg()[0])

    def summary(self) -> str:
        x = np.array(self.samples)
        return (f"load average (1 min) {x[0]:.1f} at the start, {x[-1]:.1f} at the end, mean "
                f"{x.mean():.1f}, max {x.max():.1f} during the run")


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, cwd=Path(__file__).parent, check=True).stdout.strip()
    except Exception:
        return "unknown"


def _clean(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_clean(x) for x in v]
    return v


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--backend", choices=BACKENDS, default="loky")
    ap.add_argument("--half", choices=("tune", "validate"))
    ap.add_argument("--families", help="comma-separated family names (default: all)")
    ap.add_argument("--methods", help="comma-separated method names (default: all)")
    ap.add_argument("--tag", help="write generalization_TAG.md/.json instead")
    ap.add_argument("--no-write", action="store_true", help="only print")
    ap.add_argument("--reuse", action="append", default=[], metavar="FILE",
                    help="take rows of --reuse-methods from this earlier result (.json, or the "
                         ".jsonl log of an interrupted run) when the code they depend on is "
                         "unchanged (FINGERPRINT_PATHS); repeatable")
    ap.add_argument("--reuse-methods", default=",".join(BASELINES),
                    help="methods whose rows may be reused (default: the baselines; GMR1S rows "
                         "only if the whole package is unchanged)")
    ap.add_argument("--merge", metavar="FILE",
                    help="with --methods: the table also shows every other method, its rows "
                         "taken unchanged from this earlier result (.json; marked †, with that "
                         "file's commit), e.g. to re-run only the GMR1S rows on a newer commit")
    ap.add_argument("--summary", metavar="FILE",
                    help="only print the one-row-per-family table of an earlier result (.json)")
    ap.add_argument("--update", nargs="+", metavar="DOC",
                    help="with --summary: replace the table between the markers "
                         f"{MARK_START!r} and {MARK_END!r} in these files")
    args = ap.parse_args(argv)
    if args.summary:
        text = summary(json.loads(Path(args.summary).read_text()))
        print(text)
        for doc in args.update or []:
            update_table(Path(doc), text.split("\n\n")[0])
        return 0
    names = list(FAMILY_NAMES) if not args.families else args.families.split(",")
    for n in names:
        get_family(n)  # ValueError on unknown names
    if args.half:
        names = [n for n in names if get_family(n).half == args.half]
    all_methods = list(methods(get_family(names[0])))
    meths = all_methods if not args.methods else args.methods.split(",")
    unknown = set(meths) - set(all_methods)
    if unknown:
        ap.error(f"unknown methods {sorted(unknown)}; choose from {all_methods}")
    stem = "generalization" + (f"_{args.tag}" if args.tag else "")
    fps = fingerprints()
    reuse_meths = [m for m in args.reuse_methods.split(",") if m in meths]
    done: dict[tuple[str, str], Any] = {}
    for path in args.reuse:
        done.update(load_reusable(Path(path), reuse_meths, fps))
    merged = ""
    table_meths = meths
    if args.merge:
        prev = json.loads(Path(args.merge).read_text())
        merged = f"{Path(args.merge).name} (commit {prev['commit']}, {prev['date']})"
        table_meths = [m for m in all_methods if m in meths or any(
            r["method"] == m for r in prev["results"])]
        for r in prev["results"]:
            if r["method"] not in meths and r["family"] in names:
                done[(r["family"], r["method"])] = {**r, "merged_from": merged}
    done = {k: v for k, v in done.items() if k[0] in names}
    log = None if args.no_write else RESULTS / f"{stem}.jsonl"
    if log is not None:
        RESULTS.mkdir(exist_ok=True)
        log.write_text("")
    t0 = time.perf_counter()
    load = LoadSampler()
    results = run_all(names, table_meths, args.jobs, done, log, fps, args.backend)
    load.stop()
    rows = {n: {r["method"]: r for r in results if r["family"] == n and "failure" not in r}
            for n in names}
    header = {
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "command": "python benchmarks/generalization.py " + " ".join(
            argv if argv is not None else sys.argv[1:]),
        "commit": _commit(), "wall_time": time.perf_counter() - t0, "jobs": args.jobs,
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, Python "
                   f"{platform.python_version()}, {load.summary()}",
        "checks": {n: check(rows[n]) for n in names},
        "fingerprint": fps,
        "reused": sorted({r["reused_from"] for r in results if "reused_from" in r}),
        "merged": merged,
    }
    md = markdown(results, names, table_meths, header)
    print(md)
    if log is not None:
        (RESULTS / f"{stem}.md").write_text(md + "\n")
        payload = {**header, "families": {n: get_family(n).half for n in names},
                   "results": results}
        (RESULTS / f"{stem}.json").write_text(json.dumps(_clean(payload), indent=1) + "\n")
        log.unlink()  # the run completed: the JSON holds every row
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
