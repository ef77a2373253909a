"""The extrapolation rule and the calibrated band judged on the generated families (issue 18 items 4, 5).

For every family of one half of :mod:`tpdmp.datasets.generated` it fits the rule under test and
the reference, both with the library's defaults and ``goal_as_task_param='auto'`` (the default of
``fit``; nothing is tuned here):

* ``GMR1S``: ``TPDMP()`` (the registry's ``"GMR1S"``), the band
  ``tpdmp.estimators.uncertainty.trajectory_uncertainty`` with ``tpdmp.estimators._calibration.KAPPA`` and
  ``GROWTH_POWER`` as committed (``kind='calibrated'``); the linear band before the growth law
  (``kind='loo'``, growth exponent 0) is reported beside it from the same parts;
* ``Linear2S``: ``Linear2S(n_basis=10)``, as in ``benchmarks/generalization.py``.

Errors come from :func:`tpdmp.datasets.families.evaluate` / ``summarize`` (own-demo, interpolation
and extrapolation error: the mean over the tasks of the worst deviation over the motion), the
coverage, sharpness and own-T sd from ``benchmarks/band_coverage.py`` (``band_parts`` and ``scores``).
The families' interp / extrap labels are the hull distance (:mod:`tpdmp.datasets.generated`).

Printed (and only this): the summary over the half's families, with the targets of issue 18 and
whether each is met. Written: ``benchmarks/results/sealed/HALF.md`` (the summary and one row per
family) and ``HALF.json`` (every number).

Usage::

    nice python benchmarks/sealed.py --half tune|validate|sealed [--seed 18|19] [--force]

``--rerun-spent`` re-runs a sealed half that was already run and writes
``sealed_rerun.*`` beside it, marked as not a sealed test (the seed-18 half with the band of
today). Seed 18 (the default) writes ``results/sealed/HALF.*``, seed 19 (a fresh draw of the same
generator, :data:`tpdmp.datasets.generated.FRESH_SEED`) ``results/sealed/seed19/HALF.*``. The
sealed half of each seed is run once: the script refuses to overwrite its ``sealed.json``
without ``--force`` (see ``benchmarks/results/sealed/README.md`` and
``benchmarks/results/sealed/seed19/README.md`` for the protocols).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import subprocess
import sys
import time
import warnings
from pathlib import Path
from typing import Any

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import band_coverage as _coverage  # noqa: E402  (this script's directory is on the path)
import numpy as np  # noqa: E402

from tpdmp.datasets.families import Family, evaluate, summarize  # noqa: E402
from tpdmp.datasets.generated import FRESH_SEED, GEN_HALVES, SEED, generated  # noqa: E402
from tpdmp.estimators import _calibration  # noqa: E402
from tpdmp.estimators._distance import quiet  # noqa: E402

_HERE = Path(__file__).resolve().parent
RESULTS = _HERE / "results" / "sealed"
RULE, REFERENCE = "GMR1S", "Linear2S"
#: issue 18's targets (item 4 for the errors, item 5 for the band)
EXTRAP_MEDIAN, EXTRAP_EVERY, NONLINEAR_MEDIAN, INTERP_MEDIAN = 1.0, 1.25, 0.8, 1.0
COVERAGE = (0.80, 0.99)
SHARPNESS_OUT = 4.0


def fit(family: Family, method: str) -> tuple[Any, float]:
    """The method fitted on the family's demos with the defaults (``goal_as_task_param='auto'``)."""
    return _coverage.fit(family, method, goal_as_task_param="auto")


def run_family(family: Family) -> dict[str, Any]:
    """Errors of both methods and the band's scores on one family."""
    out: dict[str, Any] = {"family": family.name, "half": family.half,
                           "description": family.description,
                           "nonlinear": "nonlinear" in family.properties,
                           "n_demos": family.n_demos, "n_task_dims": family.n_task_dims}
    for meth in (RULE, REFERENCE):
        model, fit_s = fit(family, meth)
        with quiet(), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            e = evaluate(model, family)
            parts = _coverage.band_parts(model, family)
        err = summarize(e, family)
        sc = _coverage.scores(parts, family, _calibration.KAPPA)
        loo = _coverage.scores(parts, family, _calibration.KAPPA, power=0.0)
        sc.update({f"{k}_loo": loo[k] for k in ("coverage_in", "coverage_out", "sharpness_in",
                                                 "sharpness_out")})
        # own-demo error per demo and DOF over the DOF's tolerance (noise-free demo if noisy)
        own = e["own_clean"] if family.noise_std > 0 else e["own"]
        own_over_tol = float(np.max(own / family.own_tolerance))
        out[meth] = {**err, **sc, "fit_s": fit_s, "own_over_tol": own_over_tol,
                     "own_sd_over_tol": parts["own_sd_over_tol"],
                     "call_over_generate": parts["call_over_generate"],
                     "learns_goal": bool(getattr(model, "goal_as_task_param_", False)),
                     "basis": parts["basis"]}
    r, b = out[RULE], out[REFERENCE]
    out["extrap_ratio"] = r["extrap"] / b["extrap"]
    out["interp_ratio"] = r["interp"] / b["interp"]
    return out


def summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The medians and worst cases over the families, and the targets met."""
    ratio = np.array([r["extrap_ratio"] for r in rows])
    nonlin = np.array([r["extrap_ratio"] for r in rows if r["nonlinear"]])
    interp = np.array([r["interp_ratio"] for r in rows])
    worst = int(np.argmax(ratio))
    rule = [r[RULE] for r in rows]

    def med(key: str, which: list[dict[str, Any]] = rule) -> float:
        return float(np.median([x[key] for x in which]))

    s: dict[str, Any] = {
        "n_families": len(rows),
        "extrap_ratio_median": float(np.median(ratio)),
        "extrap_ratio_worst": float(ratio[worst]), "extrap_ratio_worst_family": rows[worst]["family"],
        "families_above_1.25": int(np.sum(ratio > EXTRAP_EVERY)),
        "n_nonlinear": int(nonlin.size),
        "extrap_ratio_nonlinear_median": float(np.median(nonlin)) if nonlin.size else float("nan"),
        "interp_ratio_median": float(np.median(interp)),
        "own_ok_families": int(sum(x["own_ok"] == 1.0 for x in rule)),
        "own_over_tol_worst": float(max(x["own_over_tol"] for x in rule)),
        "coverage_in_median": med("coverage_in"), "coverage_out_median": med("coverage_out"),
        "sharpness_in_median": med("sharpness_in"), "sharpness_out_median": med("sharpness_out"),
        "own_sd_over_tol_median": med("own_sd_over_tol"),
        "loo_coverage_in_median": med("coverage_in_loo"),
        "loo_coverage_out_median": med("coverage_out_loo"),
        "loo_sharpness_out_median": med("sharpness_out_loo"),
        "call_over_generate_worst": float(max(x["call_over_generate"] for x in rule)),
        "own_sd_over_tol_worst": float(max(x["own_sd_over_tol"] for x in rule)),
        "reference_coverage_in_median": med("coverage_in", [r[REFERENCE] for r in rows]),
        "reference_coverage_out_median": med("coverage_out", [r[REFERENCE] for r in rows]),
        "reference_sharpness_out_median": med("sharpness_out", [r[REFERENCE] for r in rows]),
    }
    lo, hi = COVERAGE
    s["targets"] = {
        "extrap median <= 1.0x Linear2S": s["extrap_ratio_median"] <= EXTRAP_MEDIAN,
        "extrap <= 1.25x Linear2S on every family": s["extrap_ratio_worst"] <= EXTRAP_EVERY,
        "extrap median on nonlinear-in-T families >= 20 % below Linear2S":
            s["extrap_ratio_nonlinear_median"] <= NONLINEAR_MEDIAN,
        "interp median <= Linear2S": s["interp_ratio_median"] <= INTERP_MEDIAN,
        "own demos within tolerance on every family": s["own_ok_families"] == len(rows),
        "coverage inside 80-99 % (median)": lo <= s["coverage_in_median"] <= hi,
        "coverage outside 80-99 % (median)": lo <= s["coverage_out_median"] <= hi,
        "sharpness outside <= 4 (median)": s["sharpness_out_median"] <= SHARPNESS_OUT,
        "own-T sd within tolerance (median)": s["own_sd_over_tol_median"] <= 1.0,
        "band cost <= 5x generate (every family)": s["call_over_generate_worst"] <= 5.0,
    }
    return s


def summary_text(half: str, s: dict[str, Any], seed: int = SEED) -> str:
    lines = [
        f"Seed {seed}, half '{half}': {s['n_families']} families ({s['n_nonlinear']} nonlinear "
        f"in T); rule TPDMP() + band (KAPPA = {_calibration.KAPPA:g}, GROWTH_POWER = "
        f"{_calibration.GROWTH_POWER:g}) vs Linear2S(n_basis=10), goal_as_task_param='auto'", "",
        "| quantity | value | target | met |", "|---|---|---|---|"]
    t = s["targets"]

    def row(name: str, value: str, target: str, key: str) -> None:
        lines.append(f"| {name} | {value} | {target} | {'yes' if t[key] else '**no**'} |")

    row("extrap error / Linear2S, median", f"{s['extrap_ratio_median']:.3f}", "<= 1.0",
        "extrap median <= 1.0x Linear2S")
    row("extrap error / Linear2S, worst family",
        f"{s['extrap_ratio_worst']:.3f} ({s['extrap_ratio_worst_family']}; "
        f"{s['families_above_1.25']} families above 1.25)", "<= 1.25",
        "extrap <= 1.25x Linear2S on every family")
    row("extrap error / Linear2S, median over the nonlinear-in-T families",
        f"{s['extrap_ratio_nonlinear_median']:.3f}", "<= 0.8",
        "extrap median on nonlinear-in-T families >= 20 % below Linear2S")
    row("interp error / Linear2S, median", f"{s['interp_ratio_median']:.3f}", "<= 1.0",
        "interp median <= Linear2S")
    row("own demos within tolerance", f"{s['own_ok_families']} of {s['n_families']} families "
        f"(worst {s['own_over_tol_worst']:.3g}x the tolerance)", "all",
        "own demos within tolerance on every family")
    row("coverage inside, median", f"{100 * s['coverage_in_median']:.1f} %", "80-99 %",
        "coverage inside 80-99 % (median)")
    row("coverage outside, median", f"{100 * s['coverage_out_median']:.1f} %", "80-99 %",
        "coverage outside 80-99 % (median)")
    row("sharpness outside, median", f"{s['sharpness_out_median']:.2f} (inside "
        f"{s['sharpness_in_median']:.2f})", "<= 4", "sharpness outside <= 4 (median)")
    row("own-T sd / tolerance, median", f"{s['own_sd_over_tol_median']:.3g} (worst "
        f"{s['own_sd_over_tol_worst']:.3g})", "<= 1", "own-T sd within tolerance (median)")
    row("band call / generate, worst family", f"{s['call_over_generate_worst']:.2f}", "<= 5",
        "band cost <= 5x generate (every family)")
    lines += ["", f"The linear band before the growth law (kind='loo', same parts): coverage "
              f"inside / outside {100 * s['loo_coverage_in_median']:.1f} / "
              f"{100 * s['loo_coverage_out_median']:.1f} %, sharpness outside "
              f"{s['loo_sharpness_out_median']:.2f} (medians)."]
    lines += ["", f"Linear2S's own band for reference: coverage inside / outside "
              f"{100 * s['reference_coverage_in_median']:.1f} / "
              f"{100 * s['reference_coverage_out_median']:.1f} %, sharpness outside "
              f"{s['reference_sharpness_out_median']:.2f} (medians)."]
    return "\n".join(lines)


def family_table(rows: list[dict[str, Any]]) -> str:
    lines = ["| family | T-dims | demos | nonlinear | extrap mm: rule / Linear2S (ratio) | "
             "interp mm: rule / Linear2S (ratio) | own / tol | cov in | cov out | sharp out | "
             "loo: cov out | loo: sharp out | own sd / tol | learns goal | basis |",
             "|" + "---|" * 15]
    for r in rows:
        a, b = r[RULE], r[REFERENCE]
        lines.append(
            f"| {r['family']} | {r['n_task_dims']} | {r['n_demos']} | "
            f"{'yes' if r['nonlinear'] else 'no'} | {1e3 * a['extrap']:.3g} / "
            f"{1e3 * b['extrap']:.3g} ({r['extrap_ratio']:.2f}) | {1e3 * a['interp']:.3g} / "
            f"{1e3 * b['interp']:.3g} ({r['interp_ratio']:.2f}) | {a['own_over_tol']:.2g} | "
            f"{100 * a['coverage_in']:.1f} | {100 * a['coverage_out']:.1f} | "
            f"{a['sharpness_out']:.2f} | {100 * a['coverage_out_loo']:.1f} | "
            f"{a['sharpness_out_loo']:.2f} | {a['own_sd_over_tol']:.2g} | "
            f"{'yes' if a['learns_goal'] else 'no'} | {a['basis']} |")
    return "\n".join(lines)


def _git(*args: str) -> str:
    try:
        return subprocess.run(["git", *args], capture_output=True, text=True, check=True,
                              cwd=_HERE).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--half", choices=GEN_HALVES, required=True)
    ap.add_argument("--seed", type=int, choices=(SEED, FRESH_SEED), default=SEED,
                    help="the generator's draw (default %(default)s)")
    ap.add_argument("--force", action="store_true", help="overwrite a sealed result")
    ap.add_argument("--rerun-spent", action="store_true",
                    help="re-run a sealed half already run, to sealed_rerun.* (not a sealed test)")
    args = ap.parse_args(argv)
    results = RESULTS if args.seed == SEED else RESULTS / f"seed{args.seed}"
    out_json = results / f"{args.half}.json"
    stem = args.half
    if args.rerun_spent:
        if args.half != "sealed" or not out_json.exists():
            ap.error("--rerun-spent applies to a sealed half that was already run")
        stem = "sealed_rerun"
        out_json = results / f"{stem}.json"
    elif args.half == "sealed" and out_json.exists() and not args.force:
        print(f"{out_json} exists: the sealed half is run once (use --force to overwrite)",
              file=sys.stderr)
        return 1
    command = "python benchmarks/sealed.py " + " ".join(argv if argv is not None
                                                        else sys.argv[1:])
    commit = _git("rev-parse", "--short", "HEAD")
    dirty = _git("status", "--porcelain", "--", "src", "benchmarks/sealed.py",
                 "benchmarks/band_coverage.py", "benchmarks/generalization.py")
    t0 = time.perf_counter()
    rows = []
    for f in generated(args.half, seed=args.seed):
        rows.append(run_family(f))
        print(f"# {f.name} done ({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)
    s = summary(rows)
    text = summary_text(args.half, s, args.seed)
    header = [f"# Generated families, half '{args.half}' (issue 18 items 4 and 5)", "",
              f"- date: {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC",
              f"- command: `{command}`",
              f"- commit: `{commit}`" + (" (worktree changes in the rule's code!)" if dirty
                                         else " (rule's code unchanged in the worktree)"),
              f"- seed {args.seed}; wall time {time.perf_counter() - t0:.0f} s; "
              f"{platform.machine()}, Python {platform.python_version()}",
              f"- protocol: {results.relative_to(_HERE.parent)}/README.md; metrics: "
              "benchmarks/sealed.py "
              "docstring. Errors in mm (mrad for the joint-space families)."]
    if args.rerun_spent:
        header.append(f"- **a re-run of the spent sealed half of seed {args.seed}** (its sealed "
                      f"result, {args.half}.md, was seen before this code was written): "
                      "informative, not a sealed test")
    header += ["", ""]
    results.mkdir(parents=True, exist_ok=True)
    (results / f"{stem}.md").write_text("\n".join(header) + text + "\n\n## Per family\n\n"
                                             + family_table(rows) + "\n")
    out_json.write_text(json.dumps({"half": args.half, "seed": args.seed, "command": command,
                                    "commit": commit, "dirty": dirty,
                                    "kappa": _calibration.KAPPA,
                                    "growth_power": _calibration.GROWTH_POWER, "summary": s,
                                    "rows": rows},
                                   indent=1, default=float) + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
