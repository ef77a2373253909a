"""Coverage of the calibrated band (issue 18 item 5) on the families of tpdmp.datasets.families.

For every family (both halves, reported separately) it fits the default ``TPDMP`` and
``Linear2S`` exactly as ``benchmarks/generalization.py`` does (goals learned where the family
says so; Linear2S with 10 basis functions), and for every evaluation task generates
``trajectory_uncertainty(model, T, start=true start, goal=true goal)`` (the goal left to the
model where goals are learned: the protocol of :func:`tpdmp.datasets.families.evaluate`). It
reports, over the (sample, DOF) pairs of the interpolation tasks and of the extrapolation tasks
separately (sample 0, the given start, left out):

* **coverage**: the fraction with ``|x - x_true| <= 2 sd`` (plus ``1e-9`` of the DOF's range, so
  that the samples both pin exactly, e.g. a given goal, count as covered despite rounding);
* **sharpness**: ``median(2 sd) / median(|x - x_true|)`` (1 = as wide as the typical error);
* **own-T sd**: the largest ``sd / own_tolerance`` at the demos' own task values (target <= 1);
* the cost: the first call (the calibration: ``n_demos`` refits) and a later call in units of
  one ``generate``.

Targets (issue 18), per half, as the median over the families: coverage 80-99 % inside and
outside, sharpness <= 4 outside, own-T sd within the tolerance.

The rule for the one constant, ``tpdmp.estimators._calibration.KAPPA`` (fixed on the 'tune' half, written
here and committed before the 'validate' half was run)::

    python benchmarks/band_coverage.py --tune

evaluates the default TPDMP on the tune families for every kappa of KAPPA_GRID and picks the
smallest kappa for which the median coverage over the tune families reaches the nominal 95 % of
a Gaussian +-2 sd band both inside and outside (the largest of the grid if none does). Linear2S
and the validate half play no part in it. The chosen value is then written into ``KAPPA`` by
hand, and ``python benchmarks/band_coverage.py --half validate`` run once.

The rule for the growth exponent ``tpdmp.estimators._calibration.GROWTH_POWER`` (``p`` of
``g = (1 + h / ell)^p`` outside the demonstrated set; written here and committed before the
seed-19 sealed half existed; the validate halves were looked at while the law was explored)::

    python benchmarks/band_coverage.py --tune-growth

scores the default TPDMP, with ``KAPPA`` as committed, on two tune halves: this module's
'tune' families (fitted as above) and the 'tune' half of the seed-18 generated families
(:mod:`tpdmp.datasets.generated`, fitted as ``benchmarks/sealed.py`` does, goals 'auto'), for
every ``p`` of GROWTH_GRID, and picks the smallest ``p`` whose median coverage of ``+-2 sd``
*outside* reaches GROWTH_TARGET = 85 % on both (the issue's lower bound of 80 % plus a margin
of 5 points for the shift from tune to unseen families; the largest of the grid if none does).
Inside the demonstrated set ``g = 1``: the growth does not change the band there. ``p = 1`` is
the second-order Taylor bound (docs/trust.md); the grid goes beyond it because the generated
families' saturating and non-monotone laws bend more than their curvature at the demos says.

Every table reports both bands: the library's (``kind='calibrated'``, ``p = GROWTH_POWER``)
and the linear band before the growth law (``kind='loo'``, ``p = 0``), from the same parts.

Usage::

    python benchmarks/band_coverage.py [--half tune|validate] [--families a,b] [--tune]
    python benchmarks/band_coverage.py --tune-growth

writes ``benchmarks/results/coverage[_HALF].md`` and ``.json`` and prints the Markdown.

The coverage curve (issue 18 item 6, the figure of docs/trust.md)::

    python benchmarks/band_coverage.py --curve [--figure-only]

runs both halves with the library's kappa (nothing is tuned) and computes, per family, method
and inside / outside, the observed coverage of ``mean +- z sd`` at the nominal levels
:data:`tpdmp.estimators.uncertainty.COVERAGE_LEVELS` (50 %, 68.3 % = 1 sd, 80 %, 90 %, 95.4 % = 2 sd, 99 %;
``z`` the Gaussian quantile, the same ``1e-9`` pin as above) with
:func:`tpdmp.estimators.uncertainty.observed_coverage`. It writes ``benchmarks/results/coverage_curve.md``
and ``.json`` (the per-family values and their medians; the 2 sd column equals the tables'
coverage) and draws ``docs/images/coverage_curve.png`` (:func:`tpdmp.plot.plot_coverage`);
``--figure-only`` redraws the figure from the JSON. The other result files are left alone.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import subprocess
import sys
import time
import warnings
from pathlib import Path
from typing import Any

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
from generalization import methods  # noqa: E402  (this script's directory is on the path)

from tpdmp.datasets.families import Family, _on_grid, families, get_family  # noqa: E402
from tpdmp.estimators import _calibration  # noqa: E402
from tpdmp.estimators._distance import model_task_distance  # noqa: E402
from tpdmp.estimators.uncertainty import (  # noqa: E402
    COVERAGE_LEVELS,
    observed_coverage,
    trajectory_uncertainty,
)

RESULTS = Path(__file__).resolve().parent / "results"
METHODS = ("GMR1S", "Linear2S")  # the default TPDMP and Linear2S (generalization's names)
KAPPA_GRID = (0.25, 0.35, 0.5, 0.7, 1.0, 1.4, 2.0, 3.0)
NOMINAL = 0.95
#: exponents p of the growth rule (--tune-growth) and its target (median coverage outside)
GROWTH_GRID = (0.0, 1.0, 1.5, 2.0, 2.5, 3.0)
GROWTH_TARGET = 0.85
PIN = 1e-9  # of the DOF range: both pinned (|error| and sd at rounding level) counts as covered


def band_parts(model: Any, family: Family) -> dict[str, Any]:
    """Errors and the band's parts on every evaluation task and at the demos' own T.

    ``sd(kappa, p)^2 = kappa^2 L^2 g^(2p) + R^2`` with ``L`` the leave-one-out part at
    kappa = 1 without growth, ``g = 1 + h / ell`` the growth base of each task (``h`` its hull
    distance, ``ell`` the calibration's reach; ``g = 1`` inside) and ``R`` the rest (own
    residual, noise): from :func:`tpdmp.estimators._calibration.calibrated_sd`. ``p = GROWTH_POWER`` is the
    library's band (``kind='calibrated'``), ``p = 0`` the linear band (``kind='loo'``).
    """
    u = np.linspace(0.0, 1.0, len(family.truth_times))
    t0 = time.perf_counter()
    trajectory_uncertainty(model, family.eval_task[0])  # computes and caches the calibration
    first = time.perf_counter() - t0
    reach = _calibration.calibration(model).reach
    err, loo2, rest2, base = [], [], [], []
    for T, xs in zip(family.eval_task, family.truth, strict=True):
        goal = None if family.goal_as_task_param else xs[-1]
        t, x, sd = trajectory_uncertainty(model, T, start=xs[0], goal=goal)
        tau = float(t[-1])
        h = float(model_task_distance(model, T))
        k = _calibration.KAPPA  # the parts reproduce the public band at the library's constants
        np.testing.assert_allclose(sd, _calibration.calibrated_sd(
            model, T, t, tau, goal is not None, kappa=k, outside=h), rtol=0, atol=0)
        sd1 = _calibration.calibrated_sd(model, T, t, tau, goal is not None, kappa=1.0,
                                         power=0.0)
        sd0 = _calibration.calibrated_sd(model, T, t, tau, goal is not None, kappa=0.0)
        err.append(np.abs(_on_grid(t, x, u) - xs)[1:])
        loo2.append(_on_grid(t, np.maximum(sd1**2 - sd0**2, 0.0), u)[1:])
        rest2.append(_on_grid(t, sd0**2, u)[1:])
        base.append(1.0 + h / reach)
    own = []
    for o in range(model.n_demos_):
        goal = None if family.goal_as_task_param else model.goals_[o]
        _, _, sd = trajectory_uncertainty(model, model.task_params_[o], start=model.starts_[o],
                                          goal=goal)
        own.append(sd.max(axis=0) / family.own_tolerance)
    T = family.eval_task[0]
    cost = {}
    for name, call in (("band", lambda: trajectory_uncertainty(model, T)),
                       ("generate", lambda: model.generate(T))):
        laps = []
        for _ in range(21):  # the median of 21 single calls: robust to the shared machine's load
            t1 = time.perf_counter()
            call()
            laps.append(time.perf_counter() - t1)
        cost[name] = float(np.median(laps))
    return {"err": np.array(err), "loo2": np.array(loo2), "rest2": np.array(rest2),
            "growth": np.array(base), "reach": reach,
            "own_sd_over_tol": float(np.max(own)), "first_call_s": first,
            "call_over_generate": cost["band"] / max(cost["generate"], 1e-12),
            "basis": _calibration.calibration(model).basis}


def _sd(parts: dict[str, Any], kappa: float, power: float | None) -> Any:
    """The band of ``parts`` at ``kappa`` and growth exponent ``power`` (library's if None)."""
    p = _calibration.GROWTH_POWER if power is None else power
    g2 = parts["growth"][:, None, None] ** (2.0 * p) if "growth" in parts else 1.0
    return np.sqrt(kappa**2 * parts["loo2"] * g2 + parts["rest2"])


def scores(parts: dict[str, Any], family: Family, kappa: float,
           power: float | None = None) -> dict[str, float]:
    """Coverage and sharpness inside / outside for one kappa and growth exponent (``None``:
    :data:`tpdmp.estimators._calibration.GROWTH_POWER`; 0: the linear band, ``kind='loo'``)."""
    sd = _sd(parts, kappa, power)
    err = parts["err"]
    pin = PIN * family.dof_ranges
    out: dict[str, float] = {}
    for kind, mask in (("in", family.interp), ("out", family.extrap)):
        e, s = err[mask], sd[mask]
        out[f"coverage_{kind}"] = float(np.mean(e <= 2.0 * s + pin))
        med_e = float(np.median(e))
        out[f"median_err_{kind}"] = med_e
        out[f"median_2sd_{kind}"] = float(np.median(2.0 * s))
        out[f"sharpness_{kind}"] = float(np.median(2.0 * s) / med_e) if med_e > 0 else float("inf")
    return out


def curve(parts: dict[str, Any], family: Family, kappa: float,
          power: float | None = None) -> dict[str, list[float]]:
    """Observed coverage at every level of COVERAGE_LEVELS, inside and outside."""
    sd = _sd(parts, kappa, power)
    pin = PIN * family.dof_ranges
    return {kind: observed_coverage(parts["err"][mask], sd[mask], COVERAGE_LEVELS,
                                    atol=pin).tolist()
            for kind, mask in (("in", family.interp), ("out", family.extrap))}


def fit(family: Family, method: str, **fit_options: Any) -> tuple[Any, float]:
    """The method fitted on the family's demos (``fit_options`` added to its ``fit`` keywords,
    e.g. ``goal_as_task_param='auto'`` for benchmarks/sealed.py); returns it and the fit time."""
    m = methods(family)[method]
    if fit_options:
        m = m.with_fit_options(**fit_options)
    model = m()
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model.fit(family.demos, family.task, family.times, **dict(m.fit_kwargs))
    return model, time.perf_counter() - t0


def run(names: list[str], meths: tuple[str, ...],
        fams: list[Family] | None = None, **fit_options: Any) -> list[dict[str, Any]]:
    """Band parts of every method on the families ``names`` (or the Family objects ``fams``)."""
    rows = []
    for f in fams if fams is not None else [get_family(n) for n in names]:
        for meth in meths:
            model, fit_s = fit(f, meth, **fit_options)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                parts = band_parts(model, f)
            rows.append({"family": f.name, "half": f.half, "method": meth, "fit_s": fit_s,
                         "n_demos": f.n_demos, "parts": parts, "family_obj": f})
            print(f"# {f.name} {meth} done", file=sys.stderr, flush=True)
    return rows


def tune(rows: list[dict[str, Any]]) -> tuple[float, list[str]]:
    """The rule of the module docstring; returns kappa and the table of the grid.

    Applied (and committed) before the growth law existed: it scores the linear band
    (``power=0``), as it did then."""
    lines = ["| kappa | median coverage in | median coverage out |", "|---|---|---|"]
    chosen = None
    for k in KAPPA_GRID:
        sc = [scores(r["parts"], r["family_obj"], k, power=0.0) for r in rows
              if r["method"] == "GMR1S"]
        med_in = float(np.median([s["coverage_in"] for s in sc]))
        med_out = float(np.median([s["coverage_out"] for s in sc]))
        lines.append(f"| {k:g} | {100 * med_in:.1f} % | {100 * med_out:.1f} % |")
        if chosen is None and min(med_in, med_out) >= NOMINAL:
            chosen = k
    return KAPPA_GRID[-1] if chosen is None else chosen, lines


def tune_growth(groups: dict[str, list[dict[str, Any]]]) -> tuple[float, list[str]]:
    """The growth rule of the module docstring; returns the exponent and the table of the grid.

    ``groups`` maps each tune half's name to its rows (default TPDMP only counts)."""
    names = list(groups)
    lines = ["| p | " + " | ".join(f"{n}: median cov in / out, sharpness out" for n in names)
             + " |", "|---|" + "---|" * len(names)]
    chosen = None
    for p in GROWTH_GRID:
        meds = []
        cells = []
        for n in names:
            sc = [scores(r["parts"], r["family_obj"], _calibration.KAPPA, power=p)
                  for r in groups[n] if r["method"] == "GMR1S"]
            cin, cout, sh = (float(np.median([s[k] for s in sc]))
                             for k in ("coverage_in", "coverage_out", "sharpness_out"))
            meds.append(cout)
            cells.append(f"{100 * cin:.1f} % / {100 * cout:.1f} %, {sh:.2f}")
        lines.append(f"| {p:g} | " + " | ".join(cells) + " |")
        if chosen is None and min(meds) >= GROWTH_TARGET:
            chosen = p
    return GROWTH_GRID[-1] if chosen is None else chosen, lines


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=True, cwd=Path(__file__).parent).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def markdown(rows: list[dict[str, Any]], kappa: float, command: str, wall: float) -> str:
    unit = 1e3
    out = [f"# Coverage of the calibrated band (issue 18 item 5), kappa = {kappa:g}", "",
           f"- date: {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC",
           f"- command: `{command}`",
           f"- commit: `{_commit()}`; wall time {wall:.0f} s",
           "- protocol and rule: benchmarks/band_coverage.py docstring. *cov* = fraction of (sample, "
           "DOF) of the true motion inside mean +- 2 sd; *sharp* = median 2 sd / median |error|; "
           "*2sd* and *err* medians in mm (mrad); *own sd* = max sd / own tolerance at the demos' "
           "own T; *first s* = the first call (calibration); *call/gen* = a later call in units "
           "of one generate; *basis* = leave-one-out (>= 3 demos) or other-demo (2 demos).", ""]
    for half in ("tune", "validate"):
        hr = [r for r in rows if r["half"] == half]
        if not hr:
            continue
        out += [f"## Half: {half}", "",
                "| family | method | demos | basis | cov in | cov out | sharp in | sharp out | "
                "2sd / err in | 2sd / err out | own sd | first s | call/gen | loo: cov out | "
                "loo: sharp out |", "|" + "---|" * 15]
        for r in hr:
            s, p = r["scores"], r["parts"]
            out.append(
                f"| {r['family']} | {r['method']} | {r['n_demos']} | {p['basis']} | "
                f"{100 * s['coverage_in']:.1f} | {100 * s['coverage_out']:.1f} | "
                f"{s['sharpness_in']:.2f} | {s['sharpness_out']:.2f} | "
                f"{unit * s['median_2sd_in']:.3g} / {unit * s['median_err_in']:.3g} | "
                f"{unit * s['median_2sd_out']:.3g} / {unit * s['median_err_out']:.3g} | "
                f"{p['own_sd_over_tol']:.3g} | {p['first_call_s']:.1f} | "
                f"{p['call_over_generate']:.1f} | {100 * r['scores_loo']['coverage_out']:.1f} | "
                f"{r['scores_loo']['sharpness_out']:.2f} |")
        out += ["", "Median over the families (targets: coverage 80-99 %, sharpness out <= 4, "
                "own sd <= 1); *band* calibrated = the library's (growth p = "
                f"{_calibration.GROWTH_POWER:g}), loo = linear in the distance (p = 0):", "",
                "| method | band | cov in | cov out | sharp in | sharp out | own sd (max) | own sd "
                "(median) | call/gen (max) |", "|---|---|---|---|---|---|---|---|---|"]
        for meth in METHODS:
            mr = [r for r in hr if r["method"] == meth]
            if not mr:
                continue
            for band, key_ in (("calibrated", "scores"), ("loo", "scores_loo")):

                def med(key: str, rows_: list[dict[str, Any]] = mr, k_: str = key_) -> float:
                    return float(np.median([r[k_][key] for r in rows_]))

                own = [r["parts"]["own_sd_over_tol"] for r in mr]
                cost = max(r["parts"]["call_over_generate"] for r in mr)
                out.append(f"| {meth} | {band} | {100 * med('coverage_in'):.1f} | "
                           f"{100 * med('coverage_out'):.1f} | {med('sharpness_in'):.2f} | "
                           f"{med('sharpness_out'):.2f} | {max(own):.3g} | "
                           f"{float(np.median(own)):.3g} | {cost:.1f} |")
        out.append("")
    return "\n".join(out)


CURVE = RESULTS / "coverage_curve"
FIGURE = RESULTS.parent.parent / "docs" / "images" / "coverage_curve.png"
LABELS = {"GMR1S": "default TPDMP", "Linear2S": "Linear2S"}


def curve_markdown(payload: dict[str, Any]) -> str:
    levels = payload["levels"]
    head = " | ".join(f"{100 * p:.1f} %" for p in levels)
    out = [f"# Coverage curve of the calibrated band (issue 18 item 6), kappa = "
           f"{payload['kappa']:g}", "",
           f"- date: {payload['date']}", f"- command: `{payload['command']}`",
           f"- commit: `{payload['commit']}`; wall time {payload['wall_s']:.0f} s",
           "- observed coverage (%) of mean +- z sd, z the Gaussian quantile of each nominal "
           "level (68.3 % = 1 sd, 95.4 % = 2 sd: the coverage tables' band); per family, then "
           "the median over the families of the half. Figure: docs/images/coverage_curve.png.",
           ""]
    for half in ("tune", "validate"):
        rows = [r for r in payload["rows"] if r["half"] == half]
        out += [f"## Half: {half}", "", f"| family | method | where | {head} |",
                "|---|---|---|" + "---|" * len(levels)]
        for r in rows:
            for kind in ("in", "out"):
                vals = " | ".join(f"{100 * v:.1f}" for v in r["curve"][kind])
                out.append(f"| {r['family']} | {r['method']} | {kind}side | {vals} |")
        out += ["", f"Median over the {len({r['family'] for r in rows})} families (*loo*: the "
                "linear band before the growth law, shown outside only):", "",
                f"| method | where | {head} |", "|---|---|" + "---|" * len(levels)]
        for meth in METHODS:
            for kind, key in (("in", "curve"), ("out", "curve"), ("out", "curve_loo")):
                if key not in rows[0]:
                    continue
                med = np.median([r[key][kind] for r in rows if r["method"] == meth], axis=0)
                vals = " | ".join(f"{100 * v:.1f}" for v in med)
                tag = " (loo)" if key == "curve_loo" else ""
                out.append(f"| {meth}{tag} | {kind}side | {vals} |")
        out.append("")
    return "\n".join(out)


def curve_figure(payload: dict[str, Any], path: Path = FIGURE) -> None:
    """docs/images/coverage_curve.png from the curve JSON (tpdmp.plot.plot_coverage)."""
    import matplotlib

    matplotlib.use("Agg")
    from tpdmp.plot import plot_coverage

    styles = {}
    observed: dict[str, dict[str, Any]] = {}
    for half in ("tune", "validate"):
        rows = [r for r in payload["rows"] if r["half"] == half]
        n = len({r["family"] for r in rows})
        panel = observed.setdefault(f"{half} half ({n} families)", {})
        for meth in METHODS:
            for kind, color in (("in", "tab:blue"), ("out", "tab:orange")):
                label = f"{LABELS[meth]}, {kind}side"
                values = np.array([r["curve"][kind] for r in rows if r["method"] == meth])
                if meth == "GMR1S":  # all families: the median line and the quartiles shaded
                    panel[label] = values
                    styles[label] = {"color": color}
                else:  # the baseline's median only, thin and dashed
                    panel[label] = np.median(values, axis=0)
                    styles[label] = {"color": color, "ls": "--", "lw": 1.0, "marker": "s",
                                     "ms": 3}
            if meth == "GMR1S" and "curve_loo" in rows[0]:  # the band before the growth law
                label = "default TPDMP, outside, linear band (kind='loo')"
                panel[label] = np.median([r["curve_loo"]["out"] for r in rows
                                          if r["method"] == meth], axis=0)
                styles[label] = {"color": "tab:red", "ls": "-.", "lw": 1.2, "marker": "v",
                                 "ms": 3}
    fig = plot_coverage(payload["levels"], observed, styles=styles, title=(
        f"Calibrated band (kappa = {payload['kappa']:g}, growth p = "
        f"{payload.get('growth_power', 0.0):g}): observed against nominal coverage\n"
        "median over the families (shaded: the default's quartiles over the families)"))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    print(f"figure -> {path}")


def run_curve(command: str) -> int:
    t0 = time.perf_counter()
    names = [f.name for f in families("tune")] + [f.name for f in families("validate")]
    rows = run(names, METHODS)
    kappa = _calibration.KAPPA
    out = []
    for r in rows:
        f = get_family(r["family"])
        out.append({"family": r["family"], "half": r["half"], "method": r["method"],
                    "curve": curve(r["parts"], f, kappa),
                    "curve_loo": curve(r["parts"], f, kappa, power=0.0),
                    "coverage_2sd": {k: scores(r["parts"], f, kappa)[f"coverage_{k}"]
                                     for k in ("in", "out")}})
    payload = {"kappa": kappa, "growth_power": _calibration.GROWTH_POWER,
               "levels": list(COVERAGE_LEVELS), "command": command,
               "commit": _commit(), "wall_s": time.perf_counter() - t0,
               "date": f"{datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC",
               "rows": out}
    RESULTS.mkdir(exist_ok=True)
    CURVE.with_suffix(".json").write_text(json.dumps(payload, indent=1))
    text = curve_markdown(payload)
    CURVE.with_suffix(".md").write_text(text + "\n")
    print(text)
    curve_figure(payload)
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--half", choices=("tune", "validate"))
    ap.add_argument("--families", help="comma-separated subset")
    ap.add_argument("--tune", action="store_true", help="apply the kappa rule on the tune half")
    ap.add_argument("--tune-growth", action="store_true",
                    help="apply the growth rule on the two tune halves")
    ap.add_argument("--curve", action="store_true",
                    help="the coverage curve of both halves and its figure")
    ap.add_argument("--figure-only", action="store_true",
                    help="with --curve: redraw the figure from the curve JSON")
    args = ap.parse_args(argv)
    command = "python benchmarks/band_coverage.py " + " ".join(argv if argv is not None
                                                          else sys.argv[1:])
    if args.figure_only and not args.curve:
        ap.error("--figure-only applies with --curve")
    if args.curve:
        if args.half or args.families or args.tune:
            ap.error("--curve runs both halves: no --half, --families or --tune")
        if args.figure_only:
            curve_figure(json.loads(CURVE.with_suffix(".json").read_text()))
            return 0
        return run_curve(command)
    t0 = time.perf_counter()
    if args.tune_growth:
        from tpdmp.datasets.generated import generated

        groups = {"hand-made tune": run([f.name for f in families("tune")], ("GMR1S",)),
                  "generated tune (seed 18)": run([], ("GMR1S",), generated("tune", seed=18),
                                                  goal_as_task_param="auto")}
        p, lines = tune_growth(groups)
        print("\n".join(lines))
        print(f"rule picks p = {p:g} (GROWTH_POWER in tpdmp.estimators._calibration is "
              f"{_calibration.GROWTH_POWER:g})")
        return 0
    if args.tune:
        names = [f.name for f in families("tune")]
        rows = run(names, ("GMR1S",))
        kappa, lines = tune(rows)
        print("\n".join(lines))
        print(f"rule picks kappa = {kappa:g} (KAPPA in tpdmp.estimators._calibration is "
              f"{_calibration.KAPPA:g})")
        return 0
    if args.families:
        names = args.families.split(",")
    else:
        names = [f.name for f in families(args.half)]
    rows = run(names, METHODS)
    kappa = _calibration.KAPPA
    for r in rows:
        r["scores"] = scores(r["parts"], r["family_obj"], kappa)
        r["scores_loo"] = scores(r["parts"], r["family_obj"], kappa, power=0.0)
    text = markdown(rows, kappa, command, time.perf_counter() - t0)
    tag = f"_{args.half}" if args.half else ""
    if args.families:
        tag += "_subset"
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / f"coverage{tag}.md").write_text(text + "\n")
    payload = [{k: v for k, v in r.items() if k not in ("parts", "family_obj")}
               | {k: v for k, v in r["parts"].items()
                  if k not in ("err", "loo2", "rest2", "growth")}
               for r in rows]
    (RESULTS / f"coverage{tag}.json").write_text(json.dumps(
        {"kappa": kappa, "growth_power": _calibration.GROWTH_POWER, "command": command,
         "commit": _commit(), "rows": payload}, indent=1))
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
