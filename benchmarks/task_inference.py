"""Task inference from a motion in progress (issue 19 item 4): accuracy, coverage and cost.

Protocol. For every family of the *validation* halves (``--half tune``: the tune halves) --
the hand-made ones of :mod:`tpdmp.datasets.families` (``--set hand``) and the generated ones of
:mod:`tpdmp.datasets.generated` (``--set generated``; ``--set both``, the default, runs both) --
the method is fitted exactly as ``benchmarks/generalization.py`` and ``band_coverage.py`` fit it
(goals learned where the family says so). For every *interpolation* evaluation task ``T*`` (the
family's own labels) the observed motion is the family's ground truth at ``T*`` on its
``truth_times`` (plus the family's sensor noise, seeded, where it has some); its first 30 % and
60 % (samples ``0 .. round(f (n - 1))``) are given to ``model.infer_task(times, positions)``
with nothing else (no goal, the demonstrated duration, the default uncertainty). Reported per
family and fraction:

* **error**: ``|T_hat - T*|`` in demonstrated spreads (per dimension divided by the demos' range
  in it; for several task dims the Euclidean norm), median over the family's tasks, in %;
  overall: the median over all (family, task) cases of the set, and separately over the cases
  whose every task dim the estimate reports as identifiable (clearly labelled; the targets are
  judged on all cases). Targets (issue 19): <= 5 % at 30 %, <= 2 % at 60 %;
* **coverage**: the fraction of (task, dimension) pairs with ``|T_hat - T*| <= 2 sd`` (nominal
  95.4 % for a Gaussian error), of all pairs, of the identifiable ones, and with
  ``uncertainty='residual'``, pooled over the pairs of the set. The pairs are not independent:
  a family's cases share its model and its misfit, and miss together (target3 misses 7 of 21
  pairs at once). So each pooled coverage comes with a 95 % **family-cluster bootstrap
  interval** (:func:`coverage_interval`: the set's families resampled with replacement,
  :data:`BOOT_DRAWS` draws, seed :data:`BOOT_SEED`, the pooled coverage of each draw, its 2.5 and
  97.5 % quantiles). *This interval is the one to judge "covers the truth at the stated rate"
  against*: the nominal 95.4 % inside it is consistent with the stated rate given how few
  families there are; the pooled point value alone is not. Also reported, clearly labelled:
  the pooled coverage of all pairs over all families but the worst one (the family of the
  lowest coverage at that fraction), to show how much one family carries;
* **sd**: the median stated sd in % of the spread;
* **cost**: the median CPU time of one default call after the model's calibration (its
  leave-one-out refits, once per model, are done before the first timed call; target < 10 ms
  for a 1-D task, the median over the 1-D calls), and how often the ``generate`` path was
  needed.

**The rule that chose the default uncertainty** (written before the validation half was run
with it; decided on the *tune* halves only, ``families('tune')`` and ``generated('tune')`` of
the committed seed-18 draw, GMR1S, the same cases and fractions as above): the candidates
(:data:`CANDIDATES`) are ``'residual'`` (no model error) and the calibrated band's model error
(``uncertainty='calibrated'``) correlated as ``'same-sign'`` (the band's sd per DOF, one error
of one sign over the part) or ``'measured'`` (the band's signed leave-one-out error shapes,
:func:`tpdmp.estimators._calibration.error_shapes`), each times a scale in 1, 1.5, 2, 3, 4 (the
settings ``shapes`` and ``scale``, :func:`tpdmp.estimators._infer.make_settings`). The
coverage of a candidate is the fraction of the *identifiable* (task, dim) pairs (``sd <= 0.5``
spreads, :data:`tpdmp.estimators._infer.IDENTIFIABLE_SD`; a dim reported as not determined makes no claim)
with ``|T_hat - T*| <= 2 sd``, pooled over the two fractions, per set. Chosen: among the
candidates whose coverage is at least 95 % on both tune sets, the smallest scale, then the
smaller median sd; if none reaches it, the one with the highest coverage on its worse set. It
becomes the default (``'residual'`` stays available). ``--tune uncertainty`` runs this on
``--half`` (``results/task_inference_tune_uncertainty.md``).

**Weighting** (item 3 of the lane; decided on the tune halves only, before the validation run):
``weights='band'`` (the residual of DOF ``b`` at ``t_i`` divided by ``sqrt(sigma_b^2 +
m_b(t_i)^2)``, ``m`` the calibrated band at the unweighted estimate, ``sigma_b^2`` the white
part of its residual) replaces the unweighted fit if it lowers the median error at 60 % on
both tune sets and raises it at 30 % on neither; the error on the validation half is reported
either way. (First tune run: 'band' raised the 60 % error on both sets, not chosen. Added
after it, before any validation run: ``'gls'``, generalized least squares with the covariance
``diag(sigma_b^2) + sum_k s_k s_k^T`` of the measured model-error shapes ``s_k``
(:func:`tpdmp.estimators._calibration.error_shapes` at the unweighted estimate; ``sigma_b^2`` the white part
plus ``(1e-3 mean_t m_b)^2``), the residual whitened by its inverse square root; under the same
condition, the lower 60 % sum of the two if both qualify.)

**Identifiability** (item 2; decided on the tune halves before the validation run, after the
first tune run showed the fallback at work on them): a direction of ``T`` counts as not
determined when its sd exceeds 0.5 spreads (:data:`tpdmp.estimators._infer.IDENTIFIABLE_SD`, fixed a
priori) in the covariance named by the setting ``identify`` (default
:data:`tpdmp.estimators._infer.IDENTIFY`): ``'residual'`` (white and
smooth parts), ``'white'`` (the white part alone: the data's sensitivity to ``T`` against the
sensor noise) or ``'off'`` (only the exact null space of the Jacobian). Chosen: the one with the
lowest median error at 60 %, then at 30 %, summed over the two tune sets (scratch run, results
in ``results/task_inference_tune_identify.md``, ``--tune identify``).

**After the first validation run** (not a tuned choice, reported as such): on ``g05`` of the
validation half the fallback had moved estimates to the demos' mean along a direction whose
sd, at the new point, was below 0.5 spreads (reported identifiable, and 3 -> 7 % off). The
fallback is now kept only if its directions are still undetermined at its point
(:meth:`tpdmp.estimators._infer._Cov.undetermined`). The tune halves were re-run with it
(``--tune identify``), then the validation half once more; both validation runs are in
``results/`` (``task_inference_first.md``: before this change).

Usage::

    python benchmarks/task_inference.py [--set hand|generated|both] [--methods GMR1S,Linear2S]
        [--families a,b] [--half tune|validate] [--tune uncertainty|weights|identify]

The tune mode passes each candidate as explicit settings (:class:`tpdmp.estimators._infer._Settings`,
the private ``settings`` of :func:`tpdmp.estimators._infer.infer_task`); it changes no module state.

writes ``benchmarks/results/task_inference.md`` and ``.json`` and prints the Markdown. The
methods are fitted one after another in this process (timings are of single calls, on a shared
2-core machine: see the load average in the header).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import sys
import time
import warnings
from pathlib import Path
from typing import Any

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
from band_coverage import _commit, fit  # noqa: E402  (this script's directory is on the path)

from tpdmp.datasets.families import Family, families  # noqa: E402
from tpdmp.datasets.generated import SEED, generated  # noqa: E402
from tpdmp.estimators import _infer  # noqa: E402
from tpdmp.estimators._calibration import calibration  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
FRACTIONS = (0.3, 0.6)
TARGETS = {0.3: 0.05, 0.6: 0.02}


#: the candidates of the tune rule (docstring): (shapes, scale) of
#: :func:`tpdmp.estimators._infer.make_settings`; scale 0 is 'residual'
CANDIDATES = [("residual", 0.0)] + [(v, c) for v in ("same-sign", "measured")
                                    for c in (1.0, 1.5, 2.0, 3.0, 4.0)]
NOMINAL = 0.95
#: the family-cluster bootstrap of the coverage intervals (docstring)
BOOT_DRAWS = 2000
BOOT_SEED = 19
WEIGHT_VALUES = ("none", "band", "gls")  # the order of the tables
IDENTIFY_VALUES = ("off", "white", "residual")
assert set(WEIGHT_VALUES) == set(_infer.WEIGHTS_CHOICES)
assert set(IDENTIFY_VALUES) == set(_infer.IDENTIFY_CHOICES)


def family_set(which: str, half: str = "validate", seed: int = SEED) -> list[Family]:
    """The families of one half: hand-made and/or generated (the draw ``seed``)."""
    out: list[Family] = []
    if which in ("hand", "both"):
        try:
            out += families(half)
        except ImportError as exc:  # striking needs MuJoCo
            print(f"# hand-made families skipped: {exc}", file=sys.stderr)
    if which in ("generated", "both"):
        out += generated(half, seed=seed)
    return out


def _observed(family: Family) -> Any:
    """(T*, truth, n, observed part) of every interpolation task and fraction, seeded."""
    u = family.truth_times
    rng = np.random.default_rng(sum(map(ord, family.name)))  # the same in every process
    for i in np.flatnonzero(family.interp):
        T, xs = family.eval_task[i], family.truth[i]
        for frac in FRACTIONS:
            n = int(round(frac * (len(u) - 1))) + 1
            y = xs[:n] + (rng.normal(0.0, family.noise_std, xs[:n].shape)
                          if family.noise_std > 0 else 0.0)
            yield T, xs, frac, n, y


def _infer_with(model: Any, times: Any, y: Any, st: Any, uncertainty: str) -> Any:
    """``model.infer_task(times, y, uncertainty=uncertainty)`` with the settings ``st``
    (:class:`tpdmp.estimators._infer._Settings`) instead of the defaults: the estimators'
    ``infer_task`` (GMR1S: :meth:`tpdmp.BaseTaskDMP.infer_task`) is ``_infer.infer_task(self,
    ...)`` with :data:`~tpdmp.estimators._infer.DEFAULT_SETTINGS`; nothing global is changed."""
    from tpdmp.estimators.base import BaseTaskDMP

    if type(model).infer_task is not BaseTaskDMP.infer_task:
        raise ValueError(f"{type(model).__name__}.infer_task is not BaseTaskDMP's")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return _infer.infer_task(model, times, y, uncertainty=uncertainty, settings=st)


def tune_rows(fams: list[Family], method: str) -> list[dict[str, Any]]:
    """Every candidate of :data:`CANDIDATES` on every case: errors, sd, identifiable flags."""
    rows = []
    for family in fams:
        model, _ = fit(family, method)
        spread = np.ptp(family.task, axis=0)
        cases = []
        for T, _, frac, n, y in _observed(family):
            out = {}
            for shapes, c in CANDIDATES:  # 'residual': no model error, the defaults unused
                st = (_infer.DEFAULT_SETTINGS if c == 0
                      else _infer.make_settings(shapes=shapes, scale=c))
                est = _infer_with(model, family.truth_times[:n], y, st,
                                  "residual" if c == 0 else "calibrated")
                e = (est.task_params - T) / spread
                out[f"{shapes}:{c:g}"] = {"err": float(np.linalg.norm(e)),
                                          "z": (np.abs(e) / (est.sd / spread)).tolist(),
                                          "sd": (est.sd / spread).tolist(),
                                          "ident": est.identifiable.tolist()}
            cases.append({"fraction": frac, "out": out})
        rows.append({"family": family.name, "set": _set_of(family), "cases": cases})
        print(f"# {family.name} {method} done", file=sys.stderr, flush=True)
    return rows


def knob_rows(fams: list[Family], method: str, knob: str,
              values: tuple[str, ...]) -> list[dict[str, Any]]:
    """The error (and identifiable flags) of every case for every value of one setting
    ``knob`` (``'weights'``, ``'identify'``: the weighting and identifiability rules; the
    others at their defaults, :func:`tpdmp.estimators._infer.make_settings`),
    ``uncertainty='residual'``."""
    rows = []
    for family in fams:
        model, _ = fit(family, method)
        spread = np.ptp(family.task, axis=0)
        cases = []
        for T, _, frac, n, y in _observed(family):
            err, ident = {}, {}
            for v in values:
                est = _infer_with(model, family.truth_times[:n], y,
                                  _infer.make_settings(**{knob: v}), "residual")
                err[v] = float(np.linalg.norm((est.task_params - T) / spread))
                ident[v] = est.identifiable.tolist()
            cases.append({"fraction": frac, "err": err, "ident": ident})
        rows.append({"family": family.name, "set": _set_of(family), "cases": cases})
        print(f"# {family.name} {method} done", file=sys.stderr, flush=True)
    return rows


def _medians(rows: list[dict[str, Any]], values: tuple[str, ...],
             ) -> tuple[dict[str, dict[str, list[float]]], list[str]]:
    """Median errors per set, value and fraction, and their table."""
    lines = ["| set | cases | " + " | ".join(f"{v} 30 / 60 %" for v in values) + " |",
             "|---|---|" + "---|" * len(values)]
    out: dict[str, dict[str, list[float]]] = {}
    for st in ("hand", "generated"):
        cs = [cc for r in rows if r["set"] == st for cc in r["cases"]]
        if not cs:
            continue
        out[st] = {v: [float(np.median([cc["err"][v] for cc in cs if cc["fraction"] == f]))
                       for f in FRACTIONS] for v in values}
        lines.append(f"| {st} | {len(cs)} | " + " | ".join(
            f"{_pct(out[st][v][0])} / {_pct(out[st][v][1])}" for v in values) + " |")
    return out, lines


def identify_choice(rows: list[dict[str, Any]]) -> tuple[str, list[str]]:
    """The identifiability rule of the docstring."""
    values = IDENTIFY_VALUES
    med, lines = _medians(rows, values)
    chosen = min(values, key=lambda v: (sum(m[v][1] for m in med.values()),
                                        sum(m[v][0] for m in med.values())))
    return chosen, lines + ["", f"Chosen by the identifiability rule: **{chosen}**."]


def weight_choice(rows: list[dict[str, Any]]) -> tuple[str, list[str]]:
    """The weighting rule of the docstring on the rows of :func:`knob_rows`."""
    med, lines = _medians(rows, WEIGHT_VALUES)
    good = [w for w in WEIGHT_VALUES[1:] if all(m[w][1] < m["none"][1] and m[w][0] <= m["none"][0]
                                                 for m in med.values())]
    chosen = min(good, key=lambda w: sum(m[w][1] for m in med.values())) if good else "none"
    return chosen, lines + ["", f"Chosen by the weighting rule: **{chosen}**."]


def tune_choice(rows: list[dict[str, Any]]) -> tuple[str, list[str]]:
    """The rule of the docstring on the tune rows: the chosen candidate and a table."""
    lines = ["| candidate | set | cases | err 30 / 60 % | cov (ident.) 30 / 60 / pooled % | "
             "identifiable dims % |", "|---|---|---|---|---|---|"]
    cover: dict[str, dict[str, float]] = {}
    sds: dict[str, float] = {}
    for shapes, c in CANDIDATES:
        key = f"{shapes}:{c:g}"
        for st in ("hand", "generated"):
            cs = [cc for r in rows if r["set"] == st for cc in r["cases"]]
            if not cs:
                continue

            def cov(sel: list[dict[str, Any]], key: str = key) -> float:
                z = [zi for cc in sel for zi, ok in zip(cc["out"][key]["z"],
                                                        cc["out"][key]["ident"],
                                                        strict=True) if ok]
                return float(np.mean(np.array(z) <= 2.0)) if z else float("nan")

            by = [[cc for cc in cs if cc["fraction"] == f] for f in FRACTIONS]
            err = [float(np.median([cc["out"][key]["err"] for cc in b])) for b in by]
            ident = float(np.mean([v for cc in cs for v in cc["out"][key]["ident"]]))
            cover.setdefault(key, {})[st] = cov(cs)
            sds[key] = float(np.median([v for r in rows for cc in r["cases"]
                                        for v, ok in zip(cc["out"][key]["sd"],
                                                         cc["out"][key]["ident"], strict=True)
                                        if ok]))
            lines.append(f"| {key} | {st} | {len(cs)} | {_pct(err[0])} / {_pct(err[1])} | "
                         f"{100 * cov(by[0]):.1f} / {100 * cov(by[1]):.1f} / "
                         f"{100 * cov(cs):.1f} | {100 * ident:.0f} |")
    ok = [k for k, v in cover.items() if min(v.values()) >= NOMINAL]
    if ok:  # the smallest scale, then the smaller median sd
        chosen = min(ok, key=lambda k: (float(k.split(":")[1]), sds[k]))
    else:
        chosen = max(cover, key=lambda k: min(cover[k].values()))
    lines += ["", f"Chosen by the rule: **{chosen}** (median sd of the identifiable pairs "
              f"{_pct(sds[chosen])} % of the spread)."]
    return chosen, lines


def _set_of(family: Family) -> str:
    return "generated" if family.name.startswith("g") and family.name[1:].isdigit() else "hand"


def run_family(family: Family, method: str) -> dict[str, Any]:
    model, fit_s = fit(family, method)
    spread = np.ptp(family.task, axis=0)
    u = family.truth_times
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        calibration(model)  # the band's refits, once per model: not part of a call's cost
    cases = []
    for T, xs, frac, n, y in _observed(family):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            t0, c0 = time.perf_counter(), time.process_time()
            est = model.infer_task(u[:n], y)
            cost, cpu = time.perf_counter() - t0, time.process_time() - c0
            res = model.infer_task(u[:n], y, uncertainty="residual")
            t_g, x_g = model.generate(T, start=xs[0])
            n_g = int(round(frac * (len(t_g) - 1))) + 1
            own = model.infer_task(t_g[:n_g], x_g[:n_g])
        e = (est.task_params - T) / spread
        e_own = (own.task_params - T) / spread
        cases.append({"task": T.tolist(), "fraction": frac, "n": n,
                      "estimate": est.task_params.tolist(), "err_dims": e.tolist(),
                      "err": float(np.linalg.norm(e)), "sd": (est.sd / spread).tolist(),
                      "covered": (np.abs(e) <= 2.0 * est.sd / spread).tolist(),
                      "ident": est.identifiable.tolist(),
                      "sd_res": (res.sd / spread).tolist(),
                      "covered_res": (np.abs(e) <= 2.0 * res.sd / spread).tolist(),
                      "err_own": float(np.linalg.norm(e_own)),
                      "cost_s": cost, "cpu_s": cpu, "path": est.path,
                      "converged": est.converged})
    return {"family": family.name, "method": method, "n_task_dims": family.n_task_dims,
            "n_demos": family.n_demos, "n_dofs": family.n_dofs,
            "properties": list(family.properties), "fit_s": fit_s, "cases": cases}


def summary(rows: list[dict[str, Any]], frac: float) -> dict[str, float]:
    cs = [c for r in rows for c in r["cases"] if c["fraction"] == frac]
    if not cs:
        return {}
    known = [c for c in cs if all(c["ident"])]
    pairs = [(v, ok) for c in cs for v, ok in zip(c["covered"], c["ident"], strict=True)]
    return {"median_err": float(np.median([c["err"] for c in cs])),
            "median_err_ident": (float(np.median([c["err"] for c in known])) if known
                                 else float("nan")),
            "ident_cases": len(known) / len(cs),
            "median_err_own": float(np.median([c["err_own"] for c in cs])),
            "coverage": float(np.mean([v for v, _ in pairs])),
            "coverage_ident": (float(np.mean([v for v, ok in pairs if ok]))
                               if any(ok for _, ok in pairs) else float("nan")),
            "median_sd": float(np.median([v for c in cs for v in c["sd"]])),
            "coverage_res": float(np.mean([v for c in cs for v in c["covered_res"]])),
            "median_sd_res": float(np.median([v for c in cs for v in c["sd_res"]])),
            "median_cost_s": float(np.median([c["cost_s"] for c in cs])),
            "median_cpu_s": float(np.median([c["cpu_s"] for c in cs])),
            "generate_path": float(np.mean([c["path"] == "generate" for c in cs])),
            "n": len(cs)}


def _family_counts(rows: list[dict[str, Any]], frac: float, key: str,
                   ident: bool) -> tuple[Any, Any]:
    """Covered and total (task, dim) pairs per row (family) at ``frac``: arrays (F,), of the
    pairs of ``key`` ('covered' or 'covered_res'), only the identifiable ones if ``ident``."""
    k, n = [], []
    for r in rows:
        v = [c_ for c in r["cases"] if c["fraction"] == frac
             for c_, ok in zip(c[key], c["ident"], strict=True) if ok or not ident]
        k.append(sum(v))
        n.append(len(v))
    return np.array(k, dtype=float), np.array(n, dtype=float)


def coverage_interval(rows: list[dict[str, Any]], frac: float, key: str = "covered",
                      ident: bool = False, draws: int = BOOT_DRAWS,
                      seed: int = BOOT_SEED) -> tuple[float, float]:
    """95 % family-cluster bootstrap interval of the pooled coverage (docstring): the rows
    (one family each) resampled with replacement ``draws`` times, the pooled coverage
    ``sum covered / sum pairs`` of each draw (draws without a pair left out), its 2.5 and
    97.5 % quantiles; (nan, nan) without pairs."""
    k, n = _family_counts(rows, frac, key, ident)
    if n.sum() == 0:
        return float("nan"), float("nan")
    idx = np.random.default_rng(seed).integers(0, len(rows), (draws, len(rows)))
    ks, ns = k[idx].sum(axis=1), n[idx].sum(axis=1)
    lo, hi = np.quantile(ks[ns > 0] / ns[ns > 0], [0.025, 0.975])
    return float(lo), float(hi)


def coverage_without_worst(rows: list[dict[str, Any]], frac: float) -> tuple[float, str]:
    """The pooled coverage of all pairs without the family of the lowest coverage at
    ``frac`` (the first of equal ones), and that family's name."""
    k, n = _family_counts(rows, frac, "covered", False)
    share = np.where(n > 0, k / np.maximum(n, 1.0), np.inf)
    w = int(np.argmin(share))
    keep = np.arange(len(rows)) != w
    rest = float(k[keep].sum() / n[keep].sum()) if n[keep].sum() else float("nan")
    return rest, rows[w]["family"]


def coverage_table(rows: list[dict[str, Any]]) -> tuple[list[str], list[dict[str, Any]]]:
    """The coverage of every set and method with its bootstrap intervals (docstring)."""
    lines = ["Coverage with its sampling uncertainty: the pooled coverage and its 95 % "
             f"family-cluster bootstrap interval ({BOOT_DRAWS} draws of the set's families with "
             f"replacement, seed {BOOT_SEED}; judge the nominal 95.4 % against the interval); "
             "*w/o worst*: all pairs, all families but the one of the lowest coverage at that "
             "fraction (named, its coverage):", "",
             "| set | method | fraction | families | cov [95 % CI] | cov ident. [95 % CI] | "
             "cov res. [95 % CI] | w/o worst family: cov (family, its cov) |",
             "|---|---|---|---|---|---|---|---|"]
    out = []
    for st in ("hand", "generated"):
        for meth in dict.fromkeys(r["method"] for r in rows):
            rs = [r for r in rows if r["set"] == st and r["method"] == meth]
            if not rs:
                continue
            for f in FRACTIONS:
                sm = summary(rs, f)
                cells, rec = [], {"set": st, "method": meth, "fraction": f}
                for name, key, ident in (("coverage", "covered", False),
                                         ("coverage_ident", "covered", True),
                                         ("coverage_res", "covered_res", False)):
                    lo, hi = coverage_interval(rs, f, key, ident)
                    rec[name] = [sm[name], lo, hi]
                    cells.append("-" if not np.isfinite(sm[name]) else
                                 f"{100 * sm[name]:.1f} [{100 * lo:.1f}, {100 * hi:.1f}]")
                rest, worst = coverage_without_worst(rs, f)
                k, n = _family_counts([r for r in rs if r["family"] == worst], f, "covered",
                                      False)
                rec["without_worst"] = [rest, worst]
                out.append(rec)
                lines.append(f"| {st} | {meth} | {100 * f:.0f} % | {len(rs)} | "
                             + " | ".join(cells) + f" | {100 * rest:.1f} ({worst}, "
                             f"{100 * k.sum() / max(n.sum(), 1.0):.0f} %) |")
    return lines, out


def _pct(v: float) -> str:
    return f"{100 * v:.2f}"


def markdown(rows: list[dict[str, Any]], command: str, wall: float,
             load: tuple[float, ...]) -> str:
    out = ["# Task inference from a motion in progress (issue 19 item 4)", "",
           f"- date: {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC",
           f"- command: `{command}`",
           f"- commit: `{_commit()}`; wall time {wall:.0f} s; load average at the start "
           f"{', '.join(f'{v:.1f}' for v in load)} (2 cores, shared)",
           "- protocol: benchmarks/task_inference.py docstring. Interpolation tasks; the "
           "observed part is the ground truth's first 30 % / 60 % (plus the family's noise), "
           "nothing else given; the default `infer_task` (uncertainty='calibrated'). *err*: "
           "median |T_hat - T*| in % of the demonstrated spread (Euclidean over task dims), "
           "over all cases; *err ident.*: over the cases whose every dim is identifiable "
           "(*ident.*: their share); *own*: all cases, the observed part being the model's own "
           "motion at T* (the search alone, no model error); *cov*: fraction of (task, dim) "
           "with |error| <= 2 sd, all pairs, *cov ident.*: identifiable pairs, *cov res.*: "
           "with uncertainty='residual' (all pairs); *sd*: median stated sd, % of spread; "
           "*ms*: median CPU time of one call (process time, after the model's calibration; "
           "the wall time is in the JSON). Targets (issue 19): err <= 5 % at 30 %, <= 2 % at "
           "60 %, < 10 ms per call for a 1-D T, coverage at the stated rate (95.4 % for 2 sd).",
           "", "| set | family | method | T dims | demos | tasks | err 30 / 60 % | "
           "err ident. 30 / 60 % | ident. % | own 30 / 60 % | cov 30 / 60 % | "
           "cov ident. 30 / 60 % | cov res. 30 / 60 % | sd 30 / 60 % | ms 30 / 60 % | "
           "gen path |", "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]

    def pair(rs: list[dict[str, Any]], key: str, scale: float = 100.0, fmt: str = ".2f") -> str:
        vals = [scale * summary(rs, f)[key] for f in FRACTIONS]  # huge sd: unidentified T dims
        return " / ".join("-" if not np.isfinite(v) else f"{v:{fmt}}" if abs(v) < 1e4
                          else f"{v:.1e}" for v in vals)

    for r in rows:
        gen = np.mean([c["path"] == "generate" for c in r["cases"]])
        out.append(
            f"| {r['set']} | {r['family']} | {r['method']} | {r['n_task_dims']} | "
            f"{r['n_demos']} | {summary([r], 0.3)['n']} | {pair([r], 'median_err')} | "
            f"{pair([r], 'median_err_ident')} | {pair([r], 'ident_cases', fmt='.0f')} | "
            f"{pair([r], 'median_err_own')} | {pair([r], 'coverage', fmt='.0f')} | "
            f"{pair([r], 'coverage_ident', fmt='.0f')} | {pair([r], 'coverage_res', fmt='.0f')} "
            f"| {pair([r], 'median_sd')} | {pair([r], 'median_cpu_s', 1e3, '.1f')} | "
            f"{100 * gen:.0f} % |")
    out += ["", "Overall: medians over all cases of the set (and the median of the family "
            "medians), coverage pooled over the (task, dim) pairs, CPU ms over the 1-D-task "
            "calls and over all calls; targets judged on all cases:", "",
            "| set | method | cases | err 30 / 60 % | err ident. 30 / 60 % | ident. % | "
            "family medians 30 / 60 % | own 30 / 60 % | cov 30 / 60 % | cov ident. 30 / 60 % | "
            "cov res. 30 / 60 % | ms (1-D T) | ms (all) | targets |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for st in ("hand", "generated"):
        for meth in dict.fromkeys(r["method"] for r in rows):
            rs = [r for r in rows if r["set"] == st and r["method"] == meth]
            if not rs:
                continue
            fam = " / ".join(_pct(float(np.median([summary([r], f)["median_err"] for r in rs])))
                             for f in FRACTIONS)
            one = [c["cpu_s"] for r in rs if r["n_task_dims"] == 1 for c in r["cases"]]
            allc = [c["cpu_s"] for r in rs for c in r["cases"]]
            ms1 = float(np.median(one)) if one else float("nan")
            ok = {f"{100 * f:.0f} %": summary(rs, f)["median_err"] <= TARGETS[f]
                  for f in FRACTIONS}
            ok["cost"] = not one or ms1 < 0.010
            missed = [k for k, v in ok.items() if not v]
            out.append(
                f"| {st} | {meth} | {summary(rs, 0.3)['n']} | {pair(rs, 'median_err')} | "
                f"{pair(rs, 'median_err_ident')} | {pair(rs, 'ident_cases', fmt='.0f')} | "
                f"{fam} | {pair(rs, 'median_err_own')} | {pair(rs, 'coverage', fmt='.1f')} | "
                f"{pair(rs, 'coverage_ident', fmt='.1f')} | "
                f"{pair(rs, 'coverage_res', fmt='.1f')} | {1e3 * ms1:.1f} | "
                f"{1e3 * float(np.median(allc)):.1f} | "
                f"{'met' if not missed else 'missed: ' + ', '.join(missed)} |")
    out += ["", *coverage_table(rows)[0], ""]
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--set", dest="sets", choices=("hand", "generated", "both"), default="both")
    ap.add_argument("--methods", default="GMR1S,Linear2S")
    ap.add_argument("--families", default=None, help="comma-separated names (default all)")
    ap.add_argument("--tag", default=None)
    ap.add_argument("--half", choices=("tune", "validate", "sealed"), default="validate",
                    help="'sealed': generated families only (the hand-made ones have two halves)")
    ap.add_argument("--seed", type=int, default=SEED,
                    help="the draw of the generated families (default the committed one, 18; "
                         "another draw names its result files with the half)")
    ap.add_argument("--tune", choices=("uncertainty", "weights", "identify"), default=None,
                    help="evaluate the candidates of one rule on the families (GMR1S)")
    args = ap.parse_args(argv)
    command = " ".join(["python benchmarks/task_inference.py",
                        *(argv if argv is not None else sys.argv[1:])])
    load = os.getloadavg()
    t0 = time.perf_counter()
    if args.half == "sealed" and args.sets != "generated":
        ap.error("--half sealed needs --set generated")
    fams = family_set(args.sets, args.half, args.seed)
    if args.families:
        keep = set(args.families.split(","))
        fams = [f for f in fams if f.name in keep]
    if args.tune is not None:
        if args.tune == "uncertainty":
            trows = tune_rows(fams, "GMR1S")
            chosen, lines = tune_choice(trows)
        else:
            knob, values, choose = {"weights": ("weights", WEIGHT_VALUES, weight_choice),
                                    "identify": ("identify", IDENTIFY_VALUES,
                                                 identify_choice)}[args.tune]
            trows = knob_rows(fams, "GMR1S", knob, values)
            chosen, lines = choose(trows)
        md = "\n".join([f"# Task inference: the tune rule on the {args.half} half", "",
                        f"- date: {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} "
                        "UTC", f"- command: `{command}`",
                        f"- commit: `{_commit()}`; wall time {time.perf_counter() - t0:.0f} s; "
                        f"load average at the start {', '.join(f'{v:.1f}' for v in load)}",
                        "- rule and candidates: benchmarks/task_inference.py docstring; *cov*: "
                        "fraction of the identifiable (task, dim) pairs with |error| <= 2 sd.",
                        "", *lines, ""])
        stem = "task_inference_" + (args.tag or f"{args.half}_{args.tune}")
        (RESULTS / f"{stem}.md").write_text(md)
        (RESULTS / f"{stem}.json").write_text(json.dumps(
            {"command": command, "commit": _commit(), "load": load, "chosen": chosen,
             "rows": trows}, separators=(",", ":")) + "\n")
        print(md)
        return 0
    rows = []
    for f in fams:
        for meth in args.methods.split(","):
            row = run_family(f, meth)
            row["set"] = _set_of(f)
            rows.append(row)
            print(f"# {f.name} {meth} done", file=sys.stderr, flush=True)
    wall = time.perf_counter() - t0
    md = markdown(rows, command, wall, load)
    stem = "task_inference" + (f"_{args.tag}" if args.tag else "") + (
        f"_{args.half}" if args.seed != SEED else "_tune" if args.half == "tune" else "")
    (RESULTS / f"{stem}.md").write_text(md)
    (RESULTS / f"{stem}.json").write_text(json.dumps(
        {"command": command, "commit": _commit(), "wall_s": wall, "load": load, "rows": rows,
         "coverage": coverage_table(rows)[1]}, separators=(",", ":")) + "\n")
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
