"""Sensitivity sweep of GMR1S (TPDMP) on obstacle demo families (issue: robust defaults).

Families ``bump`` and ``shape`` (docs/method.rst §7.1) are the *tuning* families; ``warp`` and
``shift`` (defined below, never used to choose defaults) are *validation* families. For every
configuration it fits TPDMP on the two demos T = 0.0903, 0.1598 and reports, in mm,
interpolation / extrapolation mean error |T - max y| over the paper's 50-value grid, the worst
error on the grid, the worst own-T error, and whether the achieved height rises monotonically.

Usage::

    python benchmarks/sensitivity.py [--quick] [--out benchmarks/results/sensitivity.json]
                                     [--jobs N] [--backend loky|dask] [--scheduler ADDRESS]

Writes JSON and prints a Markdown table (the one in docs/sensitivity.md).
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import time

import numpy as np

from tpdmp import TPDMP
from tpdmp.experiments._runner import BACKENDS, Job, run_jobs

T_DEMO = (0.0903, 0.1598)
GRID = np.linspace(0.0903, 0.0903 + 2.5 * (0.1598 - 0.0903), 50)


def family_demos(family: str, task_values=T_DEMO, n: int = 200) -> list[np.ndarray]:
    """Demonstrations (n, 2) of an obstacle family; every family peaks exactly at height T."""
    u = np.linspace(0.0, 1.0, n)
    mj = 10 * u**3 - 15 * u**4 + 6 * u**5
    out = []
    for T in task_values:
        x = 0.5 * mj
        if family == "bump":  # docs/method.rst §7.1: F_y linear in T
            y = T * np.sin(np.pi * mj) ** 2
        elif family == "shape":  # docs/method.rst §7.1: exponent grows with T
            y = T * np.sin(np.pi * mj) ** (2 + 10 * (T - 0.0903))
        elif family == "warp":  # validation: skewed bump, peak at u = 4/7, x timing warped
            b = u**4 * (1 - u) ** 3
            y = T * b / b.max()
            w = u**0.9
            x = 0.5 * (10 * w**3 - 15 * w**4 + 6 * w**5)
        elif family == "shift":  # validation: the peak moves later as T grows
            q = 1.0 + 8.0 * (T - 0.0903)
            y = T * np.sin(np.pi * mj**q) ** 2
        else:
            raise ValueError(f"unknown family {family!r}")
        out.append(np.stack([x, y], 1))
    return out


def evaluate(model: TPDMP) -> dict[str, float]:
    heights = np.array([model.generate([T])[1][:, 1].max() for T in GRID])
    err = np.abs(GRID - heights) * 1000
    own = [abs(T - model.generate([T])[1][:, 1].max()) * 1000 for T in T_DEMO]
    return {
        "interp": float(err[:20].mean()),
        "extrap": float(err[20:].mean()),
        "max": float(err.max()),
        "own": float(max(own)),
        "monotone": bool(np.all(np.diff(heights) > 0)),
    }


PROCEDURES = {
    "paper": dict(iters_per_beta=None, projection=False, init="time", tol=1e-4),
    "fixed20": dict(iters_per_beta=20, projection=False, init="time"),
    "fixed20+proj": dict(iters_per_beta=20, projection=True, init="time"),
    "fixed20+proj+kmeans": dict(iters_per_beta=20, projection=True, init="kmeans"),
}


def run_one(args):
    family, proc, k, alpha, W = args
    kw = dict(PROCEDURES[proc], k=k, alpha_s=alpha, n_input_components=W)
    t0 = time.perf_counter()
    m = TPDMP(**kw).fit(family_demos(family), np.array(T_DEMO)[:, None])
    fit_time = time.perf_counter() - t0
    r = evaluate(m)
    r.update(family=family, procedure=proc, k=k, alpha_s=alpha, W=W, fit_time=fit_time,
             em_iterations=int(sum(m.trace_.n_iter)))
    return r


def summarize(rows, key_fields=("family", "procedure")):
    groups: dict[tuple, list] = {}
    for r in rows:
        groups.setdefault(tuple(r[f] for f in key_fields), []).append(r)
    lines = ["| family | procedure | interp median [max] | extrap median [max] | own-T median [max] "
             "| grid max (worst config) | monotone configs |", "|---|---|---|---|---|---|---|"]
    for key, rs in groups.items():
        def stat(name, rs=rs):
            v = np.array([r[name] for r in rs])
            return f"{np.median(v):.1f} [{v.max():.1f}]"
        mono = sum(r["monotone"] for r in rs)
        worst = max(r["max"] for r in rs)
        lines.append(f"| {key[0]} | {key[1]} | {stat('interp')} | {stat('extrap')} | "
                     f"{stat('own')} | {worst:.1f} | {mono}/{len(rs)} |")
    return "\n".join(lines)


def varying_height_error(model: TPDMP) -> float:
    """Table 3 ME in mm: height x1.5 after a third of the motion, error against the new height."""
    from tpdmp.experiments.obstacle import varying_initial_heights, varying_task_sequence

    errs = []
    for T0 in varying_initial_heights():
        _, x = model.generate(varying_task_sequence(T0, model.n_steps_))
        errs.append(abs(1.5 * T0 - x[:, 1].max()))
    return float(np.mean(errs) * 1000)


def spring_tradeoff(ks=(100.0, 125.0, 156.25, 200.0, 250.0)) -> None:
    """Fixed-height extrapolation vs. the varying-height error as the spring constant k grows."""
    print("| k | family | interp | extrap | own-T | monotone | Table 3 ME |")
    print("|---|---|---|---|---|---|---|")
    for k in ks:
        for fam in ("bump", "shape", "warp", "shift"):
            m = TPDMP(k=k).fit(family_demos(fam), np.array(T_DEMO)[:, None])
            r = evaluate(m)
            print(f"| {k:g} | {fam} | {r['interp']:.1f} | {r['extrap']:.1f} | {r['own']:.1f} | "
                  f"{'yes' if r['monotone'] else 'no'} | {varying_height_error(m):.1f} |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spring-tradeoff", action="store_true",
                    help="only the k study: fixed-height errors vs. the Table 3 error")
    ap.add_argument("--quick", action="store_true", help="a small grid")
    ap.add_argument("--families", default="bump,shape,warp,shift")
    ap.add_argument("--procedures", default=",".join(PROCEDURES))
    ap.add_argument("--k", default="100,156.25,300,500")
    ap.add_argument("--alpha", default="3,4.60517,6")
    ap.add_argument("--W", default="15,30")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--backend", choices=BACKENDS, default="loky")
    ap.add_argument("--scheduler", default=None, help="Dask scheduler address (--backend dask)")
    ap.add_argument("--out", default="benchmarks/results/sensitivity.json")
    a = ap.parse_args()
    if a.spring_tradeoff:
        spring_tradeoff()
        return
    fams = a.families.split(",")
    procs = a.procedures.split(",")
    ks = [float(v) for v in a.k.split(",")]
    alphas = [float(v) for v in a.alpha.split(",")]
    Ws = [int(v) for v in a.W.split(",")]
    if a.quick:
        ks, alphas, Ws = ks[1:3], alphas[1:2], Ws[:1]
    configs = list(itertools.product(fams, procs, ks, alphas, Ws))
    rows = run_jobs([Job(str(c), run_one, (c,)) for c in configs], n_jobs=a.jobs,
                    backend=a.backend, scheduler=a.scheduler)
    os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
    with open(a.out, "w") as fh:
        json.dump(rows, fh, indent=1)
    print(summarize(rows))


if __name__ == "__main__":
    main()
