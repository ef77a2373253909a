"""Repeated and time-varying recordings (issue 21): every estimator on the families of
:mod:`tpdmp.datasets.repeated` (3 task values x 3 recordings, durations +-20 %, time warps).

For every family of one half and every estimator (the settings of
``benchmarks/generalization.py``; ``fit(demos, task, times)`` with the recordings' own time
stamps and ``goal_as_task_param='auto'``, TP-GMM with its task frames and the mean goal):

* ``own_rel``: at each of the 3 task values, ``max_t |x(t) - m(t)|`` per DOF over the range of
  ``m``, the group's mean recording (the clean recordings, before sensor noise, resampled to the
  model's grid by the library's rule and averaged); the model generates from the group's mean
  start with its own goal. Worst group and DOF. Target (issue 21): ``<= 0.5 %``.
* ``cover_new``: the band ``trajectory_uncertainty(model, T_g, start=starts_[g])`` against
  :data:`N_NEW` *new* recordings at each group's task value (drawn by the family's
  :class:`tpdmp.datasets.repeated.Recorder`, seeded; resampled to the model's normalized grid):
  the fraction of (recording, sample, DOF) with ``|x - mean| <= 2 sd``, every sample but the
  first (the start is given). Stated rate: 95 %. ``cover_own``: the same for the 9 recordings
  the model was fitted to.
* ``timed`` / ``path``: at the family's evaluation tasks, from the true start (goal given unless
  the family learns goals), the mean over the motion of the Euclidean deviation from the ground
  truth (the nominal motion) at equal normalized time (``timed``) and of the distance of every
  generated point to the truth's curve (``path``, nearest of 20x densified truth samples); the
  family's value is the mean over its tasks, and ``ratio = timed / path``.
* ``timed_mean`` / ``path_mean``: at each of the 3 task values, from the group's mean start,
  the timed and path error (as above) of the generated motion against the group's **aligned
  mean recording**: the clean recordings re-timed onto their mean timing law
  (:func:`tpdmp.estimators._align.align_groups` of the fitted recordings, whether or not the
  fit aligns) and averaged, the motion an aligned fit is asked to reproduce; mean over the
  groups. This is the timing the model could learn from its data.
* ``timed_new`` / ``path_new``: the same against the :data:`N_NEW` held-out clean recordings
  per task value of ``cover_new`` (mean over them and the groups): the timing of one random
  recording. ``floor_new``: the timed error of the aligned mean recording itself against those
  recordings (what a model that reproduced its aligned group mean exactly would score).
  Path errors here are exact distances to the polyline (``_polyline_distance``), so
  ``path <= timed`` holds for every motion.
* ``fit_s``: fit time (s, one process, niced; a cost indication only).

Printed (and only this): the two summaries over the half (medians over families per estimator).
Written: ``benchmarks/results/repeated/HALF.md`` and ``HALF.json``.

Usage::

    nice python benchmarks/repeated.py --half tune|validate|sealed [--align dtw] [--force]

With ``--align dtw`` every fit is ``fit(..., align='dtw')`` (:mod:`tpdmp.estimators._align`; ``own_rel``
is then against the mean of the re-timed clean recordings, the group mean the model is fitted
to) and the results go to ``HALF_dtw.md`` / ``.json``. ``oracle``: the timed error left after
the best smooth monotone re-timing of each generated motion onto the truth (a perfect timing
law with the generated shape).

The sealed half is run once: the script refuses to overwrite ``results/repeated/sealed*.json``
without ``--force``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
from generalization import GPR1S_POINTS, TaskFrames, mid_motion_slope  # noqa: E402

from tpdmp import PAPER_MODEL, TPDMP  # noqa: E402
from tpdmp.baselines import GPR1S, GPR2S, LWR2S, TPGMM, Linear2S  # noqa: E402
from tpdmp.core import dmp  # noqa: E402
from tpdmp.datasets.families import Family  # noqa: E402
from tpdmp.datasets.generated import GEN_HALVES  # noqa: E402
from tpdmp.datasets.repeated import REPEAT_SEED, recorder, repeated  # noqa: E402
from tpdmp.estimators import _align  # noqa: E402
from tpdmp.estimators._distance import quiet  # noqa: E402
from tpdmp.estimators.uncertainty import trajectory_uncertainty  # noqa: E402

_HERE = Path(__file__).resolve().parent
RESULTS = _HERE / "results" / "repeated"
#: new recordings per task value for the coverage
N_NEW = 50
OWN_TARGET, COVER_RATE = 0.005, 0.95
#: the columns at the demonstrated task values (``run_family``)
GROUP_KEYS = ("timed_mean", "path_mean", "timed_new", "path_new", "floor_new")
#: the estimators, with the settings of benchmarks/generalization.py (TP-GMM: its task frames,
#: the mean demonstrated goal)
METHODS: dict[str, Callable[[Family], Any]] = {
    "GMR1S": lambda f: TPDMP(),
    "PAPER_MODEL": lambda f: TPDMP(**PAPER_MODEL),
    "Linear2S": lambda f: Linear2S(n_basis=10),
    "LWR2S": lambda f: LWR2S(n_basis=10, n_task_kernels=5),
    "GPR1S": lambda f: GPR1S(max_fit_points=GPR1S_POINTS),
    "GPR2S": lambda f: GPR2S(n_basis=10),
    "TP-GMM": lambda f: TPGMM(n_components=4, frames=TaskFrames(mid_motion_slope(f))),
}


def _on_u(t: np.ndarray, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    ut = (t - t[0]) / (t[-1] - t[0])
    return np.stack([np.interp(u, ut, x[:, j]) for j in range(x.shape[1])], axis=1)


def _path_distance(x: np.ndarray, truth: np.ndarray) -> float:
    """Mean over the rows of ``x`` of the distance to the curve ``truth`` (densified 20x)."""
    u = np.linspace(0.0, 1.0, truth.shape[0])
    dense = _on_u(u, truth, np.linspace(0.0, 1.0, 20 * truth.shape[0]))
    d2 = ((x[:, None, :] - dense[None, :, :]) ** 2).sum(axis=2)
    return float(np.sqrt(d2.min(axis=1)).mean())


def _oracle(x: np.ndarray, truth: np.ndarray) -> float:
    """The timed error of ``x`` after the best smooth monotone re-timing onto ``truth``
    (:func:`tpdmp.estimators._align.refine_warp` from a DTW start, same grid): what a perfect timing law
    would leave of the timed error given the generated shape."""
    u = np.linspace(0.0, 1.0, truth.shape[0])
    a = _on_u(np.linspace(0.0, 1.0, x.shape[0]), x, u)
    phi = _align.refine_warp(a, truth, _align.smooth_warp(_align.dtw_path(a, truth)[0]),
                             knots=2 * _align.KNOTS)
    return float(np.sqrt(((_on_u(u, a, phi) - truth) ** 2).sum(axis=1)).mean())


_ALIGNED_MEANS: dict[str, np.ndarray] = {}


def aligned_means(fam: Family) -> np.ndarray:
    """The group means of the clean recordings re-timed onto each group's mean timing law,
    shape (n_groups, n, n_dofs) on the fit's grid: the time maps of ``fit(..., align='dtw')``
    (:func:`tpdmp.estimators._align.align_groups` of the resampled recordings as fitted, noise
    included) applied to the clean recordings, as ``own_rel`` does for an aligned fit."""
    if fam.name not in _ALIGNED_MEANS:
        from tpdmp.estimators._groups import group_labels

        _, X, _ = dmp.resample_demos(list(fam.demos), list(fam.times))
        _, Xc, _ = dmp.resample_demos(list(fam.clean_demos), list(fam.times))
        labels = group_labels(np.asarray(fam.task, dtype=float))
        _, maps = _align.align_groups(X, labels, "dtw")
        assert maps is not None
        Xa = _align.retime(Xc, maps)
        _ALIGNED_MEANS[fam.name] = np.stack([Xa[labels == g].mean(axis=0)
                                             for g in range(int(labels.max()) + 1)])
    return _ALIGNED_MEANS[fam.name]


def _polyline_distance(x: np.ndarray, curve: np.ndarray) -> float:
    """Mean over the rows of ``x`` of the exact distance to the polyline through ``curve``'s
    rows (nearest point of the nearest segment). Used for the errors at the demonstrated task
    values, which are small enough (0.1 mm) for the grid of :func:`_path_distance` (points
    1/20 of a sample apart, not on the samples) to matter."""
    a, d = curve[:-1], np.diff(curve, axis=0)  # segments a + s d, s in [0, 1]
    dd = np.maximum((d * d).sum(axis=1), 1e-300)
    s = np.clip(((x[:, None, :] - a[None]) * d[None]).sum(axis=2) / dd, 0.0, 1.0)
    r = x[:, None, :] - (a[None] + s[..., None] * d[None])
    return float(np.sqrt((r * r).sum(axis=2).min(axis=1)).mean())


def _timed(x: np.ndarray, y: np.ndarray) -> float:
    """Mean over the samples of the Euclidean deviation at equal index (one grid)."""
    return float(np.sqrt(((x - y) ** 2).sum(axis=1)).mean())


def run_family(fam: Family, name: str, align: str | None = None) -> dict[str, float]:
    model = METHODS[name](fam)
    fit_goal: Any = False if name == "TP-GMM" else "auto"
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model.fit(list(fam.demos), np.asarray(fam.task), list(fam.times),
                  goal_as_task_param=fit_goal, align=align)
    fit_s = time.perf_counter() - t0
    _, Xc, _ = dmp.resample_demos(list(fam.clean_demos), list(fam.times))
    if model.time_maps_ is not None:  # aligned: the group mean of the re-timed recordings
        Xc = _align.retime(Xc, model.time_maps_)
    labels = model.groups_
    u = model.times_ / model.duration_
    rec = recorder(fam.name)
    rng = np.random.default_rng([REPEAT_SEED, int(fam.name[1:])])
    Ma = aligned_means(fam)
    own, inside_new, inside_own = 0.0, [], []
    vs_mean: list[tuple[float, float]] = []
    vs_new: list[tuple[float, float, float]] = []
    with quiet():
        for g in range(model.n_demos_):
            m = Xc[labels == g].mean(axis=0)
            T = model.task_params_[g]
            _, x = model.generate(T, start=model.starts_[g])
            own = max(own, float((np.abs(x - m).max(axis=0) / np.ptp(m, axis=0)).max()))
            vs_mean.append((_timed(x, Ma[g]), _polyline_distance(x, Ma[g])))
            _, mean, sd = trajectory_uncertainty(model, T, start=model.starts_[g])
            for _ in range(N_NEW):
                tn, xn, cn = rec.record(T, rng)
                inside_new.append(np.abs(_on_u(tn, xn, u) - mean)[1:] <= 2 * sd[1:])
                cu = _on_u(tn, cn, u)
                vs_new.append((_timed(x, cu), _polyline_distance(x, cu), _timed(Ma[g], cu)))
            for o in np.flatnonzero(labels == g):
                xo = _on_u(fam.times[o], fam.demos[o], u)
                inside_own.append(np.abs(xo - mean)[1:] <= 2 * sd[1:])
        timed, path, oracle = [], [], []
        for T, xs in zip(fam.eval_task, fam.truth, strict=True):
            goal = None if fam.goal_as_task_param else xs[-1]
            t, x = model.generate(T, start=xs[0], goal=goal)
            xg = _on_u(t, x, np.linspace(0.0, 1.0, xs.shape[0]))
            timed.append(float(np.sqrt(((xg - xs) ** 2).sum(axis=1)).mean()))
            path.append(_path_distance(x, xs))
            oracle.append(_oracle(x, xs))
    tm, pm = float(np.mean(timed)), float(np.mean(path))
    return {"own_rel": own, "cover_new": float(np.mean(inside_new)),
            "cover_own": float(np.mean(inside_own)), "timed": tm, "path": pm,
            "ratio": tm / pm, "oracle": float(np.mean(oracle)), "fit_s": fit_s,
            "timed_mean": float(np.mean([v[0] for v in vs_mean])),
            "path_mean": float(np.mean([v[1] for v in vs_mean])),
            "timed_new": float(np.mean([v[0] for v in vs_new])),
            "path_new": float(np.mean([v[1] for v in vs_new])),
            "floor_new": float(np.mean([v[2] for v in vs_new]))}


def _row(cells: list[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def _pct(v: float, digits: int) -> str:
    return f"{100 * v:.{digits}f} %"


def report(half: str, align: str | None, n_families: int,
           rows: dict[str, dict[str, dict[str, float]]], summary: dict[str, dict[str, float]],
           methods: list[str]) -> tuple[list[str], int]:
    """The markdown of one run (its lines) and where its second summary starts."""
    def per_family(cells: Callable[[dict[str, float]], list[str]]) -> list[str]:
        return [_row([f, m, *cells(r)]) for f, per in rows.items() for m, r in per.items()]

    def eval_cells(r: dict[str, float]) -> list[str]:
        return [_pct(r["own_rel"], 3), _pct(r["cover_new"], 1), _pct(r["cover_own"], 1),
                f"{r['timed']:.4g}", f"{r['path']:.4g}", f"{r['ratio']:.2f}",
                f"{r['oracle']:.4g}"]

    def group_cells(r: dict[str, float]) -> list[str]:
        return [f"{r[k]:.4g}" for k in GROUP_KEYS]

    lines = [f"# Repeated recordings, half '{half}' (seed {REPEAT_SEED}, "
             f"{n_families} families: {', '.join(rows)})", "",
             f"Command: `nice python benchmarks/repeated.py --half {half}"
             + (f" --align {align}" if align else "") + "`; "
             f"numpy {np.__version__}, python {sys.version.split()[0]}.", "",
             "Medians over the families (own_ok: share of families with own_rel <= 0.5 %; "
             "cover_*: share inside +-2 sd, stated 95 %; timed / path / oracle in m or rad; "
             "oracle: the timed error after the best smooth monotone re-timing of the generated "
             "motion onto the truth).", "",
             "| method | own_rel | own_ok | cover_new | cover_own | timed | path | ratio | "
             "oracle | fit_s |", "|---|---|---|---|---|---|---|---|---|---|"]
    for m in methods:
        c = eval_cells(summary[m])
        lines.append(_row([m, c[0], f"{summary[m]['own_ok']:.2f}", *c[1:],
                           f"{summary[m]['fit_s']:.2f}"]))
    lines += ["", "Per family:", "", "| family | method | own_rel | cover_new | cover_own | "
              "timed | path | ratio | oracle |", "|---|---|---|---|---|---|---|---|---|"]
    lines += per_family(eval_cells)
    at_values = len(lines)
    lines += ["", "At the 3 demonstrated task values (medians over the families; timed / path "
              "against the group's aligned mean recording, the motion the model could learn, "
              "and against held-out recordings, one random timing each; floor_new: the aligned "
              "mean recording itself against the held-out ones):", "",
              "| method | timed_mean | path_mean | timed_mean / path_mean | timed_new | "
              "path_new | timed_new / path_new | floor_new |",
              "|---|---|---|---|---|---|---|---|"]
    for m in methods:
        s = summary[m]
        lines.append(_row([m, f"{s['timed_mean']:.4g}", f"{s['path_mean']:.4g}",
                           f"{s['timed_mean'] / s['path_mean']:.2f}", f"{s['timed_new']:.4g}",
                           f"{s['path_new']:.4g}", f"{s['timed_new'] / s['path_new']:.2f}",
                           f"{s['floor_new']:.4g}"]))
    lines += ["", "Per family, at the demonstrated task values:", "",
              "| family | method | timed_mean | path_mean | timed_new | path_new | floor_new |",
              "|---|---|---|---|---|---|---|"]
    lines += per_family(group_cells)
    return lines, at_values


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--half", required=True, choices=GEN_HALVES)
    ap.add_argument("--force", action="store_true")
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--align", default="none", choices=("none", "dtw"),
                    help="fit(..., align=): none (default) or dtw; results in HALF_dtw.*")
    args = ap.parse_args(argv)
    align = None if args.align == "none" else args.align
    RESULTS.mkdir(parents=True, exist_ok=True)
    stem = args.half if align is None else f"{args.half}_{align}"
    out_json = RESULTS / f"{stem}.json"
    if args.half == "sealed" and out_json.exists() and not args.force:
        print(f"{out_json} exists: the sealed half is run once (--force to overwrite)")
        return 1
    methods = args.methods.split(",")
    fams = repeated(args.half)
    rows: dict[str, dict[str, dict[str, float]]] = {}
    for fam in fams:
        rows[fam.name] = {m: run_family(fam, m, align) for m in methods}
    keys = ("own_rel", "cover_new", "cover_own", "timed", "path", "ratio", "oracle", "fit_s",
            *GROUP_KEYS)
    summary = {m: {k: float(np.median([rows[f][m][k] for f in rows])) for k in keys}
               for m in methods}
    for m in methods:
        summary[m]["own_ok"] = float(np.mean([rows[f][m]["own_rel"] <= OWN_TARGET
                                              for f in rows]))
    lines, at_values = report(args.half, align, len(fams), rows, summary, methods)
    (RESULTS / f"{stem}.md").write_text("\n".join(lines) + "\n")
    out_json.write_text(json.dumps({"summary": summary, "families": rows}, indent=1) + "\n")
    print("\n".join(lines[:len(methods) + 8] + lines[at_values:at_values + len(methods) + 5]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
