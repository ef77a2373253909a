"""Cost of a fit as the number of demos grows, at fixed samples per demo (issue 20 item 1).

Usage::

    nice -n 5 python benchmarks/fit_scaling.py [--demos 12,25,50] [--samples 2000]
                                               [--out benchmarks/results/fit_scaling]

For each number of demos ``M`` a fresh interpreter (BLAS threads pinned to one, as in
``bench_speed.py``; the compiled EM on its default threads) builds ``M`` synthetic 7-DOF
demonstrations of ``--samples`` samples with 2 task parameters (``_workloads.joint_demos``,
seed 0) and fits ``TPDMP()`` (library defaults, ``goal_as_task_param=True``) once, reporting
wall time, CPU time of the process (all threads, ``getrusage``), the peak RSS, the number of
mixture components and DAEM iterations; the model is saved, and a second fresh interpreter
times ``tpdmp.load`` of it (after one ``import tpdmp``). The exponent is the least-squares
slope of log(time) on log(M). After the timings, a census of the responsibilities of the
fitted mixture (the reference ``e_step`` of ``tests/daem_reference.py`` on every
``--stride``-th complete-data point, at beta = 0.1 and 1): how many of the ``M K`` components
a point keeps under the compiled kernel's skip (``beta (l - max) > -80``) and above q = 1e-6 /
1e-3, and the components' task-dim variances (why no pair is pruned: the docstring of
:mod:`tpdmp.core.mixture`). Measurement only: the fit's code is unchanged. Writes
``OUT.md`` / ``OUT.json``; never used in tests.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
             "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS", "BLIS_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402
from _report import load_text, loadavg, run_facts, write_results  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
TESTS = os.path.join(os.path.dirname(HERE), "tests")  # the reference e_step (daem_reference)

_FIT = """
import json, resource, sys, time
sys.path.insert(0, {here!r})
from _workloads import joint_demos
import tpdmp
demos, T = joint_demos(n_demos={M}, n_steps={n}, n_dofs=7, n_task=2)
base = resource.getrusage(resource.RUSAGE_SELF)
rss0 = base.ru_maxrss / 1024
t0 = time.perf_counter()
m = tpdmp.TPDMP().fit(demos, T, goal_as_task_param=True)
wall = time.perf_counter() - t0
ru = resource.getrusage(resource.RUSAGE_SELF)
cpu = (ru.ru_utime - base.ru_utime) + (ru.ru_stime - base.ru_stime)
tpdmp.save(m, {path!r})
import numpy as np
from tpdmp.forcing import _prior
from tpdmp.core.mixture import complete_data
sys.path.insert(0, {tests!r})
from daem_reference import e_step  # the literal E-step (test-only code)
# where the responsibilities of the fitted mixture sit (after the timings and the peak RSS):
# the complete data as fit builds them, every {stride}th point
pr = _prior.fit_prior(m.task_params_, m.forcing_targets_,
                      m.goals_ if m.goal_as_task_param_ else None, m.prior == "linear",
                      m.standardize)
X = complete_data(m.s_, pr.Z, pr.residual, pr.goal_residual)[:, ::{stride}]
mix = m.mixture_
MK = mix.shape[1] * mix.shape[2]
spread = {{"points_sampled": int(X.shape[1]), "components_total": MK}}
for beta in (0.1, 1.0):
    lq = e_step(mix, X, beta).log_q  # (B, n, MK)
    top = lq.max(axis=-1, keepdims=True)
    # the kernel's skip (weight below e^-80 of the point's largest), and q >= 1e-6, 1e-3
    spread[f"kept_skip80_beta{{beta}}"] = float(np.mean(np.sum(lq - top > -80.0, -1)) / MK)
    for tol in (1e-6, 1e-3):
        spread[f"above_{{tol:g}}_beta{{beta}}"] = float(np.mean(np.sum(lq > np.log(tol), -1)) / MK)
t = mix.task_idx[: m.n_task_dims_]
S = mix.covariances[..., t, t]
spread["sigma_tt_diag_median"] = float(np.median(S))
spread["sigma_tt_diag_min"] = float(np.min(S))
print(json.dumps({{"wall_s": wall, "cpu_s": cpu, "peak_rss_mib": ru.ru_maxrss / 1024,
                   "rss_before_mib": rss0, "n_components": int(m.n_components_),
                   "daem_iterations": int(sum(m.trace_.n_iter)),
                   "threads": tpdmp.get_num_threads(), **spread}}))
"""

_LOAD = """
import json, time
import tpdmp
t0 = time.perf_counter()
tpdmp.load({path!r})
print(json.dumps({{"load_s": time.perf_counter() - t0}}))
"""


def child(code: str) -> dict[str, Any]:
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def slope(x: list[float], y: list[float]) -> float:
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--demos", default="12,25,50")
    p.add_argument("--samples", type=int, default=2000)
    p.add_argument("--out", default="benchmarks/results/fit_scaling")
    p.add_argument("--stride", type=int, default=50,
                   help="every STRIDE-th complete-data point enters the responsibility census")
    a = p.parse_args()
    Ms = [int(v) for v in a.demos.split(",")]
    load0 = loadavg()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for M in Ms:
            path = os.path.join(tmp, f"m{M}.npz")
            r = {"demos": M, **child(_FIT.format(here=HERE, tests=TESTS, M=M, n=a.samples,
                                                   path=path, stride=a.stride))}
            r.update(child(_LOAD.format(path=path)))
            r["file_mib"] = os.path.getsize(path) / 2**20
            rows.append(r)
            print(r, file=sys.stderr, flush=True)
    date, commit, cmd = run_facts("fit_scaling.py")
    load1 = loadavg()
    lines = ["# Fit cost against the number of demos", "",
             f"{date}, commit {commit}, `{cmd}`; 7 DOFs x {a.samples} samples per demo, 2 task "
             f"dims, `TPDMP()` with `goal_as_task_param=True`; {load_text(load0, load1)}.",
             "", "| demos | wall | CPU (all threads) | peak RSS | components | DAEM iterations | "
             "load | file |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['demos']} | {r['wall_s']:.1f} s | {r['cpu_s']:.1f} s | "
                     f"{r['peak_rss_mib']:.0f} MiB | {r['n_components']} | {r['daem_iterations']} | "
                     f"{r['load_s']:.2f} s | {r['file_mib']:.1f} MiB |")
    if len(rows) > 1:
        x = [float(r["demos"]) for r in rows]
        lines += ["", "Fitted exponent of time ~ demos^p: wall "
                  f"{slope(x, [r['wall_s'] for r in rows]):.2f}, CPU "
                  f"{slope(x, [r['cpu_s'] for r in rows]):.2f}, load "
                  f"{slope(x, [r['load_s'] for r in rows]):.2f}; peak RSS "
                  f"{slope(x, [r['peak_rss_mib'] for r in rows]):.2f}. Ratio of the last to the "
                  f"previous: wall {rows[-1]['wall_s'] / rows[-2]['wall_s']:.2f}x (target <= 2.5x "
                  f"for 50 vs 25 demos, and <= 30 s wall)."]
    lines += ["", "Where the responsibilities of the fitted mixture sit (every "
              f"{a.stride}th complete-data point, the reference `e_step` at the fitted mixture): "
              "the share of all M K components a point keeps under the compiled kernel's skip "
              "(weight >= e^-80 of its largest), and the share with responsibility q >= 1e-6 / "
              ">= 1e-3, at beta = 0.1 (the first temperature) and 1; the task-dim variances of "
              "the components (standardized task parameters: the demos' own variance is 1).", "",
              "| demos | components | kept (skip), beta 0.1 / 1 | q >= 1e-6, beta 0.1 / 1 | "
              "q >= 1e-3, beta 0.1 / 1 | Sigma^TT diagonal, median (min) |",
              "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| {r['demos']} | {r['components_total']} | {r['kept_skip80_beta0.1']:.1%} / "
            f"{r['kept_skip80_beta1.0']:.1%} | {r['above_1e-06_beta0.1']:.1%} / "
            f"{r['above_1e-06_beta1.0']:.1%} | {r['above_0.001_beta0.1']:.1%} / "
            f"{r['above_0.001_beta1.0']:.1%} | {r['sigma_tt_diag_median']:.2f} "
            f"({r['sigma_tt_diag_min']:.2f}) |")
    write_results(a.out, lines, {"date": date, "commit": commit, "command": cmd,
                                 "load_before": load0, "load_after": load1, "rows": rows})


if __name__ == "__main__":
    main()
