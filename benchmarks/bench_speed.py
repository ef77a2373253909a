"""Speed benchmark of tpdmp against the issue's performance targets.

Usage::

    python benchmarks/bench_speed.py [--json PATH] [--quick] [--profile]

Prints the machine facts and a Markdown table of measured times next to their targets:

1. ``TPDMP().fit`` on the obstacle setup (2 demos x 200 samples, 2 DOFs, K = 6, W = 15, the
   paper's 10 temperatures), library defaults and ``PAPER_PROCEDURE``; target <= 0.3 s. The
   number of DAEM EM iterations (``sum(model.trace_.n_iter)``) is reported too.
2. ``model.generate([T], n_steps=500)`` for a synthetic 3-DOF, 4-demo task with K = 40;
   target <= 2 ms.
3. 500 online ``model.step(state, T_j)`` calls with ``T`` changing every step (same model);
   target <= 30 us per step.
4. GMR prediction on 500 query points: tpdmp's ``predict_forcing`` against the ``gmr`` package
   built from the same fitted mixture (outputs checked to agree to 1e-8 before timing).
5. Fit and generate time of every baseline on the obstacle setup.

Timing: ``time.perf_counter``, warm-up calls first, then the median over repeats (each repeat
the mean of ``number`` calls for the sub-millisecond cases). The machine may be shared, so read
the numbers as indicative; they are never used in tests.

Reproducibility: BLAS/OpenMP thread pools are pinned to one thread below, *before* numpy is
imported (``OMP_NUM_THREADS`` etc. = 1). ``OPENBLAS_CORETYPE``, if set, is left alone.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
             "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS", "BLIS_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import cProfile  # noqa: E402
import datetime  # noqa: E402
import io  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import pstats  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from collections.abc import Callable  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402
import scipy  # noqa: E402

from tpdmp import PAPER_PROCEDURE, TPDMP, set_backend  # noqa: E402
from tpdmp._backend import compiled_kernels  # noqa: E402
from tpdmp.experiments.obstacle import (  # noqa: E402
    OBSTACLE_TASK_VALUES,
    default_methods,
    obstacle_demos,
)

# targets of the issue (seconds)
TARGET_FIT = 0.3
TARGET_GENERATE = 2e-3
TARGET_STEP = 30e-6

# synthetic 3-DOF task of benchmarks 2-4
SYN_TASK_VALUES = (0.10, 0.15, 0.20, 0.25)
SYN_N_DEMO_STEPS = 200
SYN_K = 40
N_QUERY = 500


# ------------------------------------------------------------------------------------------------
# timing helpers
def timeit(fn: Callable[[], Any], repeat: int, number: int = 1, warmup: int = 1) -> dict[str, Any]:
    """Median (and min/max) seconds per call of ``fn`` over ``repeat`` repeats of ``number`` calls."""
    for _ in range(warmup):
        fn()
    samples = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        samples.append((time.perf_counter() - t0) / number)
    return {
        "median_s": statistics.median(samples),
        "min_s": min(samples),
        "max_s": max(samples),
        "repeat": repeat,
        "number": number,
    }


def fmt_time(seconds: float) -> str:
    if seconds >= 0.1:
        return f"{seconds:.2f} s"
    if seconds >= 1e-3:
        return f"{seconds * 1e3:.2f} ms"
    return f"{seconds * 1e6:.1f} us"


# ------------------------------------------------------------------------------------------------
# machine facts
def machine_facts() -> dict[str, Any]:
    facts: dict[str, Any] = {
        "date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "python": sys.version.split()[0],
        "cpu_count": os.cpu_count(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "thread_env": {v: os.environ.get(v) for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                                       "MKL_NUM_THREADS", "OPENBLAS_CORETYPE")},
    }
    if hasattr(os, "sched_getaffinity"):
        facts["cpus_usable"] = len(os.sched_getaffinity(0))
    if hasattr(os, "getloadavg"):
        facts["loadavg_start"] = [round(x, 2) for x in os.getloadavg()]
    for mod in ("sklearn", "gmr", "numba"):
        try:
            facts[mod] = __import__(mod).__version__
        except Exception:  # noqa: BLE001 - optional
            facts[mod] = None
    try:
        from threadpoolctl import threadpool_info

        facts["blas"] = [
            {k: d.get(k) for k in ("internal_api", "version", "num_threads", "architecture",
                                   "threading_layer")}
            for d in threadpool_info()
        ]
    except Exception:  # noqa: BLE001 - threadpoolctl is optional
        buf = io.StringIO()
        old = sys.stdout
        sys.stdout = buf
        try:
            np.show_config()
        finally:
            sys.stdout = old
        facts["blas"] = buf.getvalue()
    return facts


def print_facts(f: dict[str, Any]) -> None:
    print("## Machine\n")
    print(f"- date: {f['date']}")
    print(f"- platform: {f['platform']} ({f['processor']})")
    print(f"- CPUs: {f['cpu_count']} (usable: {f.get('cpus_usable', '?')}); "
          f"load average at start: {f.get('loadavg_start')}")
    print(f"- python {f['python']}, numpy {f['numpy']}, scipy {f['scipy']}, "
          f"scikit-learn {f['sklearn']}, gmr {f['gmr']}, numba {f['numba']}")
    if isinstance(f["blas"], list):
        for d in f["blas"]:
            print(f"- BLAS/threads: {d['internal_api']} {d['version']} "
                  f"({d.get('architecture')}, {d['num_threads']} thread(s))")
    else:
        print("- BLAS (numpy.show_config):\n\n```\n" + f["blas"] + "```")
    print(f"- thread env: {f['thread_env']}\n")


# ------------------------------------------------------------------------------------------------
# workloads
def obstacle_setup() -> tuple[list[np.ndarray], np.ndarray]:
    T = np.array(OBSTACLE_TASK_VALUES)
    return obstacle_demos("bump", T, 200), T[:, None]


def synthetic_3d_demos(task_values=SYN_TASK_VALUES, n: int = SYN_N_DEMO_STEPS):
    """3-D reach from (0, 0, 0) to (0.4, 0.2, 0) whose via-point height z(1/2) equals T."""
    u = np.linspace(0.0, 1.0, n)
    mj = 10 * u**3 - 15 * u**4 + 6 * u**5
    demos = []
    for T in task_values:
        x = 0.4 * mj
        y = 0.2 * mj + 0.3 * T * np.sin(np.pi * mj) * np.cos(np.pi * mj)
        z = T * np.sin(np.pi * mj) ** 2
        demos.append(np.stack([x, y, z], 1))
    return demos, np.array(task_values)[:, None]


def fit_synthetic() -> TPDMP:
    demos, T = synthetic_3d_demos()
    # fit settings do not matter for generation speed; keep the fit cheap
    return TPDMP(n_components=SYN_K, n_input_components=SYN_K, iters_per_beta=2).fit(demos, T)


def step_loop(model: TPDMP, tasks: list[np.ndarray]) -> Callable[[], Any]:
    def run() -> Any:
        state = model.initial_state(n_steps=len(tasks) + 1)
        for Tj in tasks:
            state = model.step(state, Tj)
        return state

    return run


def gmr_models(model: TPDMP) -> list[Any]:
    from gmr import GMM

    w, mu, S = model.mixture_.flat()
    return [GMM(n_components=w.shape[1], priors=w[b], means=mu[b], covariances=S[b])
            for b in range(w.shape[0])]


# ------------------------------------------------------------------------------------------------
def profile(fn: Callable[[], Any], title: str, calls: int = 1, top: int = 15) -> str:
    pr = cProfile.Profile()
    pr.enable()
    for _ in range(calls):
        fn()
    pr.disable()
    buf = io.StringIO()
    pstats.Stats(pr, stream=buf).sort_stats("tottime").print_stats(top)
    return f"### cProfile: {title} ({calls} call(s), sorted by tottime)\n\n```\n" \
        + buf.getvalue().strip() + "\n```\n"


def run(quick: bool, do_profile: bool) -> dict[str, Any]:
    r = 2 if quick else 1  # repeat divisor
    rows: list[dict[str, Any]] = []

    def add(bench: str, timing: dict[str, Any] | None, target: float | None, note: str = "",
            value: str | None = None, **extra: Any) -> None:
        med = None if timing is None else timing["median_s"]
        status = "" if target is None or med is None else ("yes" if med <= target else "NO")
        rows.append({"benchmark": bench, "median_s": med, "measured": value or fmt_time(med),
                     "target_s": target, "target": "" if target is None else
                     f"<= {fmt_time(target)}", "meets_target": status, "note": note,
                     "timing": timing, **extra})
        print(f"  {bench}: {rows[-1]['measured']}  {note}", file=sys.stderr, flush=True)

    profiles: list[str] = []
    demos, T_obs = obstacle_setup()

    # 1. fit, obstacle setup -------------------------------------------------------------------
    same = TPDMP().get_params() == TPDMP(**PAPER_PROCEDURE).get_params()
    fit_default: dict[str, Any] | None = None
    # the EM backend: compiled (numba, the 'fast' extra) when installed, and NumPy for comparison
    backends = ["numpy"] if compiled_kernels("auto") is None else ["numba", "numpy"]
    for backend in backends:
        set_backend(backend)
        for label, params in (("defaults", {}), ("PAPER_PROCEDURE", PAPER_PROCEDURE)):
            m = TPDMP(**params).fit(demos, T_obs)  # also compiles the kernels (cached on disk)
            n_iter = int(sum(m.trace_.n_iter))
            t = timeit(lambda p=params: TPDMP(**p).fit(demos, T_obs), repeat=max(3, 9 // r))
            fit_default = fit_default or t
            per_beta = "/".join(str(int(i)) for i in m.trace_.n_iter)
            add(f"1. fit obstacle, TPDMP({label}), {backend} EM", t, TARGET_FIT,
                f"2 demos x 200, 2 DOFs, K={m.n_components}, W={m.n_input_components}, "
                f"{len(m.trace_.n_iter)} betas; {n_iter} DAEM EM iterations ({per_beta})"
                + ("; defaults currently equal PAPER_PROCEDURE" if same else ""),
                em_iterations=n_iter, em_iterations_per_beta=list(map(int, m.trace_.n_iter)),
                backend=backend)
            if do_profile and label == "defaults":
                profiles.append(profile(lambda: TPDMP().fit(demos, T_obs),
                                        f"TPDMP().fit obstacle ({backend})", 3))
    set_backend("auto")

    # 2. generation, synthetic 3-DOF task, K = 40 --------------------------------------------
    model = fit_synthetic()
    T_query = 0.175
    t = timeit(lambda: model.generate([T_query], n_steps=500), repeat=max(5, 15 // r),
               number=20, warmup=5)
    add("2. generate fixed T, 500 steps (3 DOFs, M=4, K=40)", t, TARGET_GENERATE,
        f"{model.n_demos_ * SYN_K} mixture components per DOF")
    if do_profile:
        profiles.append(profile(lambda: model.generate([T_query], n_steps=500),
                                "generate([T], n_steps=500)", 200))

    # 3. online step, T changing every step ------------------------------------------------------
    tasks = [np.array([v]) for v in np.linspace(0.10, 0.30, 500)]
    loop = step_loop(model, tasks)
    t = timeit(loop, repeat=max(5, 11 // r), warmup=2)
    t_step = {k: (v / len(tasks) if k.endswith("_s") else v) for k, v in t.items()}
    add("3. step, T changing every step (same model)", t_step, TARGET_STEP,
        f"per step, median over loops of {len(tasks)} steps")
    if do_profile:
        profiles.append(profile(loop, "500 x step(state, T_j)", 2))

    # 4. GMR predict vs the gmr package ----------------------------------------------------------
    try:
        gmms = gmr_models(model)
    except ImportError:
        gmms = None
        add("4. GMR predict vs gmr", None, None, "gmr not installed", value="n/a")
    if gmms is not None:
        rng = np.random.default_rng(0)
        s = np.exp(-model.alpha_s * np.linspace(0.0, 1.0, N_QUERY))  # the phase of 500 steps
        cases = {
            "varying T": rng.uniform(0.10, 0.30, N_QUERY)[:, None],
            "fixed T": np.full((N_QUERY, 1), T_query),
        }
        for case, Tq in cases.items():
            X = np.column_stack([s, Tq[:, 0]])
            ours = model.predict_forcing(s, Tq)
            theirs = np.column_stack([g.predict([0, 1], X)[:, 0] for g in gmms])
            err = float(np.max(np.abs(ours - theirs) / np.maximum(1.0, np.abs(theirs))))
            if not err <= 1e-8:
                raise AssertionError(f"tpdmp and gmr disagree ({case}): max rel. error {err:.3g}")
            t_ours = timeit(lambda s=s, Tq=Tq: model.predict_forcing(s, Tq),
                            repeat=max(5, 15 // r), number=20, warmup=5)
            t_gmr1 = timeit(lambda X=X: gmms[0].predict([0, 1], X), repeat=max(5, 11 // r),
                            number=5, warmup=2)
            t_gmr = {k: (v * len(gmms) if k.endswith("_s") else v) for k, v in t_gmr1.items()}
            ratio = t_gmr["median_s"] / t_ours["median_s"]
            add(f"4. predict_forcing, {case}, {N_QUERY} pts x {len(gmms)} DOFs: tpdmp", t_ours,
                None, f"agrees with gmr to {err:.1e}; {ratio:.1f}x faster than gmr",
                max_rel_error=err, speedup_vs_gmr=ratio)
            add(f"4. predict, {case}, {N_QUERY} pts x {len(gmms)} DOFs: gmr {gmr_version()}",
                t_gmr, None, f"{len(gmms)} x GMM.predict([0, 1], X) "
                f"({fmt_time(t_gmr1['median_s'])} per DOF)")

    # 5. baselines on the obstacle setup ---------------------------------------------------------
    for name, factory in default_methods().items():
        if name.startswith("GMR1S "):
            continue  # ablations (and paper procedure, benchmark 1)
        if name == "GMR1S":  # fit timed in benchmark 1; time its generate for comparison
            m = factory().fit(demos, T_obs)
            add("5. GMR1S (TPDMP defaults): fit obstacle", fit_default, None,
                "same as benchmark 1")
            add("5. GMR1S (TPDMP defaults): generate([T], n_steps=200)",
                timeit(lambda m=m: m.generate([0.12], n_steps=200), repeat=max(5, 11 // r),
                       number=10, warmup=3), None, "")
            continue
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                t0 = time.perf_counter()
                m = factory().fit(demos, T_obs)
                once = time.perf_counter() - t0
                reps = max(3, min(9, int(3.0 / max(once, 1e-9)))) // r or 1
                t_fit = timeit(lambda f=factory: f().fit(demos, T_obs), repeat=max(reps, 1),
                               warmup=0)
                t_gen = timeit(lambda m=m: m.generate([0.12], n_steps=200), repeat=max(5, 11 // r),
                               number=10, warmup=3)
        except ImportError as exc:
            add(f"5. {name}: fit", None, None, f"skipped: {exc}", value="n/a")
            continue
        add(f"5. {name}: fit obstacle", t_fit, None, type(m).__name__)
        add(f"5. {name}: generate([T], n_steps=200)", t_gen, None, "")

    return {"rows": rows, "profiles": profiles}


def gmr_version() -> str:
    import gmr

    return gmr.__version__


def markdown_table(rows: list[dict[str, Any]]) -> str:
    lines = ["| Benchmark | Median | Target | Meets | Notes |", "|---|---:|---:|:-:|---|"]
    for row in rows:
        lines.append(f"| {row['benchmark']} | {row['measured']} | {row['target']} | "
                     f"{row['meets_target']} | {row['note']} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", metavar="PATH", help="also write the results as JSON")
    ap.add_argument("--quick", action="store_true", help="fewer repeats (noisier)")
    ap.add_argument("--profile", action="store_true",
                    help="also print cProfile summaries of fit, generate and step")
    args = ap.parse_args(argv)

    facts = machine_facts()
    print_facts(facts)
    t0 = time.perf_counter()
    res = run(args.quick, args.profile)
    if hasattr(os, "getloadavg"):
        facts["loadavg_end"] = [round(x, 2) for x in os.getloadavg()]
    print("## Results\n")
    print(markdown_table(res["rows"]))
    print(f"\nMedian of repeats; total benchmark time {time.perf_counter() - t0:.0f} s; "
          f"load average at end: {facts.get('loadavg_end')}.")
    for p in res["profiles"]:
        print("\n" + p)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"machine": facts, "rows": res["rows"]}, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
