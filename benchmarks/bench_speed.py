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
   target <= 25 us per step. 3b / 3c: the same loop on ``TPDMP()`` (defaults) with and without
   its terminal correction.
3d-3f. Many distinct task values (``joint7_goal``, 7 DOFs, goals learned): ``generate`` with a
   T sequence of 1000 distinct rows against T fixed on the same 1000-step grid (target <= 2x),
   with and without the terminal correction, and the learned goal of the 1000 rows.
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

from tpdmp import PAPER_PROCEDURE, TPDMP, get_num_threads, set_backend, set_num_threads  # noqa: E402
from tpdmp.core._backend import PARALLEL_MIN_WORK, compiled_kernels  # noqa: E402
from tpdmp.estimators.model import PAPER_MODEL  # noqa: E402
from tpdmp.experiments.obstacle import (  # noqa: E402
    OBSTACLE_TASK_VALUES,
    default_methods,
    obstacle_demos,
)

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _workloads import joint_demos  # noqa: E402

# targets of the issue (seconds)
TARGET_FIT = 0.3
TARGET_GENERATE = 2e-3
TARGET_STEP = 25e-6  # issue 20 item 3 (the core issue's was 30 us)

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
    samples, cpu = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        c0 = time.process_time()
        for _ in range(number):
            fn()
        cpu.append((time.process_time() - c0) / number)
        samples.append((time.perf_counter() - t0) / number)
    return {
        "median_s": statistics.median(samples),
        "min_s": min(samples),
        "max_s": max(samples),
        "cpu_median_s": statistics.median(cpu),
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
    facts["tpdmp_em_threads"] = get_num_threads()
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
    print(f"- thread env: {f['thread_env']}; tpdmp EM threads (above "
          f"{PARALLEL_MIN_WORK} pairs per iteration): {f['tpdmp_em_threads']}\n")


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
    # fit settings do not matter for generation speed; keep the fit cheap. The paper's model
    # (no prior, no standardization, no demo correction): its forcing term is the GMR of the
    # mixture alone, so the gmr package can compute the same thing (benchmarks 4, 11)
    return TPDMP(**{**PAPER_MODEL, "n_components": SYN_K, "n_input_components": SYN_K,
                    "iters_per_beta": 2}).fit(demos, T)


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


def check_against_gmr(model: TPDMP, gmms: list[Any], s: np.ndarray, Tq: np.ndarray,
                      label: str) -> tuple[np.ndarray, float]:
    """Check that ``model.predict_forcing(s, Tq)`` equals the ``gmr`` package's GMR to 1e-8
    (relative); returns gmr's input ``X = [s, T]`` (for the timing) and the largest error."""
    X = np.column_stack([s, Tq[:, 0]])
    ours = model.predict_forcing(s, Tq)
    theirs = np.column_stack([g.predict([0, 1], X)[:, 0] for g in gmms])
    err = float(np.max(np.abs(ours - theirs) / np.maximum(1.0, np.abs(theirs))))
    if not err <= 1e-8:
        raise AssertionError(f"tpdmp and gmr disagree ({label}): max rel. error {err:.3g}")
    return X, err


# ------------------------------------------------------------------------------------------------
# robot-sized workloads (issue 8)
TARGET_ROBOT_FIT = 1.0
TARGET_STRIKE_FIT = 5.0
TARGET_PEAK_MIB = 400.0
TARGET_IMPORT_RATIO = 1.3
TARGET_FIRST_FIT_RATIO = 2.0
TARGET_GMR_RATIO = 3.0


ROBOT = {"n_demos": 4, "n_steps": 500, "n_dofs": 7, "n_task": 2}
STRIKE = {"n_demos": 2, "n_steps": 1500, "n_dofs": 7, "n_task": 1}
STRIKE_PARAMS = {"n_components": 60, "n_input_components": 60}
MEMORY = {"n_demos": 16, "n_steps": 1000, "n_dofs": 7, "n_task": 2}
MEMORY_PARAMS = {"n_components": 20}


def run_python(code: str, repeat: int = 1, env: dict[str, str] | None = None) -> list[dict[str, Any]]:
    """Run ``code`` in fresh interpreters (threads pinned); each prints one JSON line."""
    import subprocess

    out = []
    for _ in range(repeat):
        res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             env={**os.environ, **(env or {})}, check=True)
        out.append(json.loads(res.stdout.strip().splitlines()[-1]))
    return out


def import_times(repeat: int, env: dict[str, str] | None = None) -> dict[str, float]:
    """Median wall time of ``import numpy, scipy.linalg`` and of ``import tpdmp`` (fresh
    interpreters, alternating; ``env`` added to the environment)."""
    base = ("import time, json; t0 = time.perf_counter(); import numpy, scipy.linalg; "
            "print(json.dumps({'t': time.perf_counter() - t0}))")
    ours = ("import time, json; t0 = time.perf_counter(); import tpdmp; "
            "print(json.dumps({'t': time.perf_counter() - t0, "
            "'signal': __import__('sys').modules.get('scipy.signal') is not None}))")
    a, b = [], []
    signal = False
    for _ in range(repeat):
        a.append(run_python(base, env=env)[0]["t"])
        r = run_python(ours, env=env)[0]
        b.append(r["t"])
        signal = signal or r["signal"]
    return {"numpy_scipy": statistics.median(a), "tpdmp": statistics.median(b),
            "scipy_signal_loaded": signal}


def import_times_cached(repeat: int) -> dict[str, float]:
    """:func:`import_times` with every module's bytecode cached (as after ``pip install``): in a
    fresh ``PYTHONPYCACHEPREFIX`` written by one warm-up import. The plain measurement compiles
    tpdmp's sources at every import when Python may not write bytecode
    (``PYTHONDONTWRITEBYTECODE``, editable install)."""
    import tempfile

    with tempfile.TemporaryDirectory() as prefix:
        env = {"PYTHONPYCACHEPREFIX": prefix, "PYTHONDONTWRITEBYTECODE": ""}
        run_python("import json, numpy, scipy.linalg, tpdmp; print(json.dumps({}))", env=env)
        return import_times(repeat, env)


_FIT_CODE = """
import json, resource, sys, time
sys.path.insert(0, {bench_dir!r})
from _workloads import joint_demos
from tpdmp import TPDMP
demos, T = joint_demos(**{setup!r})
t0 = time.perf_counter()
m = TPDMP(**{params!r}).fit(demos, T, goal_as_task_param=True)
first = time.perf_counter() - t0
t0 = time.perf_counter()
TPDMP(**{params!r}).fit(demos, T, goal_as_task_param=True)
second = time.perf_counter() - t0
print(json.dumps({{"first": first, "second": second,
                   "maxrss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}}))
"""


_FIRST_CALLS_CODE = """
import json, sys, time
import numpy as np
sys.path.insert(0, {bench_dir!r})
from _workloads import joint_demos
t0 = time.perf_counter()
import tpdmp
t1 = time.perf_counter()
import tpdmp.core._daem_numba as dn  # imports numba
t2 = time.perf_counter()
z = np.zeros(1)
dn.change_statistic(z, z, np.ones((1, 1, 1)), np.ones((1, 1, 1)))  # numba's first call
t3 = time.perf_counter()
first = {{}}
def timed(name, f):
    def g(*a):
        if name in first:
            return f(*a)
        t = time.perf_counter()
        r = f(*a)
        first[name] = time.perf_counter() - t
        return r
    return g
for name in ("gmm_em_iteration", "daem_iteration"):
    setattr(dn, name, timed(name, getattr(dn, name)))
demos, T = joint_demos(**{setup!r})
t4 = time.perf_counter()
tpdmp.TPDMP().fit(demos, T, goal_as_task_param=True)
t5 = time.perf_counter()
tpdmp.TPDMP().fit(demos, T, goal_as_task_param=True)
t6 = time.perf_counter()
print(json.dumps({{"import_tpdmp": t1 - t0, "import_numba": t2 - t1, "numba_first_call": t3 - t2,
                   "first_call": first, "first_fit": t5 - t4, "second_fit": t6 - t5}}))
"""


def first_call_costs(setup: dict[str, int]) -> dict[str, Any]:
    """Where the first fit's extra time goes, in a fresh interpreter: importing numba, numba's
    first compiled call (its typing and target contexts; the tiny ``change_statistic``), and
    the first call of each kernel during the first fit (loading it from the cache + one
    iteration)."""
    code = _FIRST_CALLS_CODE.format(bench_dir=os.path.dirname(os.path.abspath(__file__)),
                                    setup=setup)
    return run_python(code)[0]


def fresh_process_fit(setup: dict[str, int], params: dict[str, Any],
                      empty_cache: bool = False) -> dict[str, float]:
    """First and second fit in a fresh interpreter (the first loads the compiled kernels, or
    compiles them with ``empty_cache``: a fresh install) and the process's peak RSS."""
    import tempfile

    code = _FIT_CODE.format(bench_dir=os.path.dirname(os.path.abspath(__file__)), setup=setup,
                            params=params)
    if not empty_cache:
        return run_python(code)[0]
    with tempfile.TemporaryDirectory() as tmp:
        return run_python(code, env={"NUMBA_CACHE_DIR": tmp})[0]


_RSS_CODE = """
import json, resource, sys
sys.path.insert(0, {bench_dir!r})
from _workloads import joint_demos
import tpdmp
demos, T = joint_demos(**{setup!r})
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
tpdmp.set_backend({backend!r})
tpdmp.TPDMP(**{params!r}).fit(demos, T, goal_as_task_param=True)
print(json.dumps({{"base_mib": base,
                   "peak_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}}))
"""


def peak_memory(setup: dict[str, int], params: dict[str, Any], backend: str) -> dict[str, float]:
    """Peak RSS of a fresh process fitting ``setup`` (and its RSS before the fit)."""
    code = _RSS_CODE.format(bench_dir=os.path.dirname(os.path.abspath(__file__)), setup=setup,
                            params=params, backend=backend)
    return run_python(code)[0]


def daem_iteration_time(setup: dict[str, int], params: dict[str, Any], repeat: int = 5,
                        number: int = 3, beta: float = 0.5, copies: int = 1) -> dict[str, Any]:
    """Seconds per DAEM iteration (compiled kernel) at ``beta`` from a briefly fitted mixture,
    and CPU nanoseconds per (point, component) pair (all pairs, evaluated or skipped). With
    ``copies > 1`` every demo's points are repeated that many times (same mixture: the
    per-component work stays, the pair work grows)."""
    from tpdmp.core import mixture as mx

    demos, T = joint_demos(**setup)
    m = TPDMP(**{**params, "iters_per_beta": 1}).fit(demos, T, goal_as_task_param=True)
    X = mx.complete_data(m.s_, m.task_params_, m.forcing_targets_, m.goals_)
    B, N, D = X.shape
    M = m.mixture_.shape[1]
    X = np.tile(X.reshape(B, M, N // M, D), (1, 1, copies, 1)).reshape(B, copies * N, D)
    kernel = mx._DAEMKernel(m.mixture_, X, m.idgmm_, 1.0)
    t = timeit(lambda: kernel.iterate(m.mixture_, beta, float(m.eps)), repeat=repeat,
               number=number)
    B, M, K, _ = m.mixture_.shape
    pairs = B * X.shape[1] * M * K
    return {**t, "pairs": pairs, "ns_per_pair": t["cpu_median_s"] / pairs * 1e9}


def fitted_exponent(x: list[float], y: list[float]) -> float:
    """Least-squares slope of log y on log x."""
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


#: the paper's model (no prior, no standardization): the kernel alone
SCALING_PARAMS: dict[str, Any] = {**PAPER_MODEL, "n_components": 6, "n_input_components": 15}
#: per-pair cost over task dims where the pair loop dominates (many points per component), at
#: a temperature where no pair is skipped (beta = 0.01: the cut is 8000 nats below the best)
SCALING_LARGE_N = {"n_demos": 4, "n_steps": 1000}
BETA_ALL_PAIRS = 0.01
SCALING = {
    "n_demos": [2, 4, 8, 16],
    "n_dofs": [1, 3, 7],
    "n_components": [5, 10, 20, 40],
    "n_steps": [250, 500, 1000, 2000],
    "n_task": [1, 2, 3, 5],
}


def scaling_table(quick: bool) -> list[dict[str, Any]]:
    """DAEM iteration time over one factor at a time (base: the robot-sized case, K = 6; one
    thread, CPU time, so that the per-pair cost is the kernel's)."""
    rows = []
    set_num_threads(1)
    for factor, values in SCALING.items():
        times, per_pair = [], []
        for v in values:
            setup = dict(ROBOT)
            params = dict(SCALING_PARAMS)
            if factor == "n_components":
                params["n_components"] = v
            else:
                setup[factor] = v
            r = daem_iteration_time(setup, params, repeat=3 if quick else 5)
            times.append(r["cpu_median_s"])
            per_pair.append(r["ns_per_pair"])
            print(f"  scaling {factor}={v}: {fmt_time(r['cpu_median_s'])} CPU per DAEM iteration "
                  f"({r['ns_per_pair']:.2f} ns/pair)", file=sys.stderr, flush=True)
        rows.append({"factor": factor, "values": values, "seconds": times,
                     "ns_per_pair": per_pair, "exponent": fitted_exponent(values, times)})
    set_num_threads(None)
    return rows


def task_dim_pair_cost(quick: bool) -> list[dict[str, Any]]:
    """Marginal cost per (point, component) pair and fixed cost per iteration over task dims:
    the DAEM iteration (one thread, CPU) of a mixture fitted to 4 demos x 1000 samples, on its
    data and on the data repeated twice (same mixture), at a temperature where no pair is
    skipped (:data:`BETA_ALL_PAIRS`); the slope over the pair count is the pair loop's cost,
    the intercept the per-component work (factorizations, eigenvalue floor, IDGMM terms, which
    grow with the dims)."""
    rows = []
    set_num_threads(1)
    for n_task in SCALING["n_task"]:
        r = [daem_iteration_time({**ROBOT, **SCALING_LARGE_N, "n_task": n_task}, SCALING_PARAMS,
                                 repeat=3 if quick else 5, beta=BETA_ALL_PAIRS, copies=c)
             for c in (1, 2)]
        slope = (r[1]["cpu_median_s"] - r[0]["cpu_median_s"]) / (r[1]["pairs"] - r[0]["pairs"])
        fixed = r[1]["cpu_median_s"] - slope * r[1]["pairs"]
        rows.append({"n_task": n_task, "ns_per_pair": slope * 1e9, "fixed_s": fixed,
                     "seconds": [x["cpu_median_s"] for x in r], "pairs": [x["pairs"] for x in r]})
        print(f"  task dims {n_task}: {slope * 1e9:.2f} ns per pair + {fmt_time(fixed)} per "
              "iteration", file=sys.stderr, flush=True)
    set_num_threads(None)
    return rows


def gmr_sizes(quick: bool) -> list[dict[str, Any]]:
    """GMR of the synthetic 3-DOF model at 100 .. 100k queries (T varying): tpdmp's
    ``predict_forcing`` vs one ``gmr.GMM.predict`` per DOF; time and traced peak memory."""
    import tracemalloc

    model = fit_synthetic()
    gmms = gmr_models(model)
    rng = np.random.default_rng(0)
    out = []
    for n in (100, 1_000, 10_000, 100_000):
        s = np.exp(-model.alpha_s * rng.uniform(0.0, 1.0, n))
        Tq = rng.uniform(0.10, 0.30, (n, 1))
        X, err = check_against_gmr(model, gmms, s, Tq, f"n={n}")
        rep = 3 if n >= 10_000 or quick else 7
        t_ours = timeit(lambda s=s, Tq=Tq: model.predict_forcing(s, Tq), repeat=rep,
                        number=1 if n >= 10_000 else 10)
        t_gmr = timeit(lambda X=X: [g.predict([0, 1], X) for g in gmms], repeat=1 if n >= 10_000
                       else rep, warmup=0 if n >= 10_000 else 1)
        peaks = []
        for fn in (lambda s=s, Tq=Tq: model.predict_forcing(s, Tq),
                   lambda X=X: [g.predict([0, 1], X) for g in gmms]):
            tracemalloc.start()
            fn()
            peaks.append(tracemalloc.get_traced_memory()[1] / 2**20)
            tracemalloc.stop()
        out.append({"n": n, "tpdmp_s": t_ours["median_s"], "gmr_s": t_gmr["median_s"],
                    "ratio": t_gmr["median_s"] / t_ours["median_s"], "tpdmp_peak_mib": peaks[0],
                    "gmr_peak_mib": peaks[1], "max_rel_error": err})
        print(f"  GMR n={n}: tpdmp {fmt_time(t_ours['median_s'])} ({peaks[0]:.0f} MiB), gmr "
              f"{fmt_time(t_gmr['median_s'])} ({peaks[1]:.0f} MiB)", file=sys.stderr, flush=True)
    return out


def rollout_vs_movement_primitives(quick: bool) -> dict[str, Any] | None:
    """DMP rollout of 500 steps x 7 DOFs: ``dmp.rollout`` vs movement_primitives' ``DMP.open_loop``
    (its own discretization and integrator; a speed comparison, not an equivalence)."""
    try:
        from movement_primitives.dmp import DMP
    except ImportError:
        return None
    from tpdmp.core import dmp

    n, dofs = 500, 7
    rng = np.random.default_rng(0)
    F = rng.normal(size=(n, dofs))
    theirs = DMP(n_dims=dofs, execution_time=1.0, dt=1.0 / (n - 1), n_weights_per_dim=10)
    Y = np.cumsum(rng.normal(size=(n, dofs)), axis=0) * 0.01
    theirs.imitate(np.linspace(0.0, 1.0, n), Y)
    t_ours = timeit(lambda: dmp.rollout(F[:-1], F[1:], Y[0], Y[-1], 1.0, 1.0 / (n - 1)),
                    repeat=5 if quick else 11, number=20)
    t_theirs = timeit(lambda: theirs.open_loop(), repeat=3 if quick else 5)
    return {"tpdmp_s": t_ours["median_s"], "mp_s": t_theirs["median_s"],
            "ratio": t_theirs["median_s"] / t_ours["median_s"]}


def run_robot_targets(add: Callable[..., None], quick: bool) -> dict[str, Any]:
    """Benchmarks 6-12: the robot-sized targets of issue 8 (see the module docstring)."""
    extra: dict[str, Any] = {}
    rep = 2 if quick else 3
    # 6-7. robot-sized and striking-sized fits, warm
    for key, label, setup, params, target in (
        ("robot", "6. fit 7 DOFs, 4 demos x 500, 2 task dims, goals, TPDMP()", ROBOT, {},
         TARGET_ROBOT_FIT),
        ("robot_paper", "6. same, TPDMP(**PAPER_MODEL) (EM to convergence per temperature)",
         ROBOT, PAPER_MODEL, None),
        ("strike", "7. fit 7 DOFs, 2 demos x 1500, K = W = 60, goals, TPDMP(K, W)", STRIKE,
         STRIKE_PARAMS, TARGET_STRIKE_FIT),
        ("strike_1", "7b. same on one thread (tpdmp.set_num_threads(1))", STRIKE,
         STRIKE_PARAMS, None),
    ):
        if key.endswith("_1"):
            set_num_threads(1)
        demos, T = joint_demos(**setup)
        with warnings.catch_warnings():  # the paper's model misses the demos (ReproductionWarning)
            warnings.simplefilter("ignore")
            m = TPDMP(**params).fit(demos, T, goal_as_task_param=True)
        t = timeit(lambda d=demos, T=T, p=params: TPDMP(**p).fit(d, T, goal_as_task_param=True),
                   repeat=1 if key == "robot_paper" else rep, warmup=0)
        n_iter = int(sum(m.trace_.n_iter))
        add(label, t, target, f"K={int(m.n_components_)}, W={int(m.n_input_components_)}, "
            f"{n_iter} DAEM EM iterations, {get_num_threads()} EM thread(s); CPU time "
            f"{fmt_time(t['cpu_median_s'])} (the machine is shared: wall time includes waiting "
            "for a core)", em_iterations=n_iter, em_threads=get_num_threads())
        set_num_threads(None)
    # 8. peak memory, 16 demos x 7 DOFs x 1000 samples, K = 20, 2 task dims (one iteration
    #    per temperature: the iterations reuse the same buffers)
    mem = []
    for n_demos in (2, 4, 8, 16):
        setup = {**MEMORY, "n_demos": n_demos}
        params = {**MEMORY_PARAMS, "iters_per_beta": 1}
        r = peak_memory(setup, params, "auto")
        mem.append({"n_demos": n_demos, **r})
        print(f"  peak RSS, {n_demos} demos: {r['peak_mib']:.0f} MiB (before fit "
              f"{r['base_mib']:.0f})", file=sys.stderr, flush=True)
    extra["memory"] = mem
    top = mem[-1]
    growth = [r["peak_mib"] - r["base_mib"] for r in mem]
    grows = (f"exponent in n_demos {fitted_exponent([r['n_demos'] for r in mem], growth):.2f} "
             "(of the growth)" if min(growth) > 0 else "the fit adds nothing measurable")
    add("8. peak RSS of a fit: 16 demos x 7 DOFs x 1000, K = 20, 2 task dims", None,
        None, f"process before the fit: {top['base_mib']:.0f} MiB; {grows}",
        value=f"{top['peak_mib']:.0f} MiB", target_text="<= 400 MiB",
        meets=top["peak_mib"] <= TARGET_PEAK_MIB, peak_mib=top["peak_mib"])
    # 9. import time
    it = import_times(3 if quick else 7)
    ratio = it["tpdmp"] / it["numpy_scipy"]
    cached = import_times_cached(3 if quick else 7)
    c_ratio = cached["tpdmp"] / cached["numpy_scipy"]
    add("9. import tpdmp vs import numpy, scipy.linalg (fresh interpreters)", None, None,
        f"{fmt_time(it['tpdmp'])} vs {fmt_time(it['numpy_scipy'])}; with all bytecode cached "
        f"{c_ratio:.2f}x ({fmt_time(cached['tpdmp'])} vs {fmt_time(cached['numpy_scipy'])}); "
        f"scipy.signal loaded: {it['scipy_signal_loaded']}", value=f"{ratio:.2f}x",
        target_text="<= 1.3x", meets=ratio <= TARGET_IMPORT_RATIO, **it,
        cached_numpy_scipy=cached["numpy_scipy"], cached_tpdmp=cached["tpdmp"])
    # 10. first fit in a fresh process vs the second
    for label, setup in (("obstacle", None), ("robot-sized", ROBOT)):
        if setup is None:
            code = _FIT_CODE.replace("from _workloads import joint_demos\n", "").replace(
                "demos, T = joint_demos(**{setup!r})",
                "from bench_speed import obstacle_setup; demos, T = obstacle_setup()").replace(
                ", goal_as_task_param=True", "")
            r = run_python(code.format(bench_dir=os.path.dirname(os.path.abspath(__file__)),
                                       params={}, setup=None))[0]
        else:
            r = fresh_process_fit(setup, {})
        ratio = r["first"] / r["second"]
        add(f"10. first fit in a fresh process / second fit, {label}", None, None,
            f"first {fmt_time(r['first'])}, second {fmt_time(r['second'])} (the first loads "
            "the compiled kernels from numba's cache)", value=f"{ratio:.2f}x",
            target_text="<= 2x", meets=ratio <= TARGET_FIRST_FIT_RATIO, **r)
    fc = first_call_costs(ROBOT)
    extra["first_calls"] = fc
    add("10c. where the first fit's extra time goes (fresh process, robot-sized)", None, None,
        f"import numba {fmt_time(fc['import_numba'])}, numba's first compiled call "
        f"{fmt_time(fc['numba_first_call'])}, then first calls "
        + ", ".join(f"{k} {fmt_time(v)}" for k, v in fc["first_call"].items())
        + f"; first fit {fmt_time(fc['first_fit'])} after these, second "
        f"{fmt_time(fc['second_fit'])}",
        value=fmt_time(fc["import_numba"] + fc["numba_first_call"]
                       + sum(fc["first_call"].values())), **fc)
    r = fresh_process_fit(ROBOT, {}, empty_cache=True)
    add("10b. first fit with an empty numba cache (a fresh install), robot-sized", None, None,
        f"first {fmt_time(r['first'])} (compiles the kernels, then caches them), second "
        f"{fmt_time(r['second'])}", value=fmt_time(r["first"] - r["second"]) + " compile",
        **r)
    # 11. GMR vs gmr over sizes
    try:
        sizes = gmr_sizes(quick)
    except ImportError:
        sizes = []
    extra["gmr_sizes"] = sizes
    if sizes:
        worst = min(r["ratio"] for r in sizes)
        add("11. GMR vs gmr, 100 .. 100k queries (T varying, 3 DOFs x 160 components)", None,
            None, "; ".join(f"{r['n']}: {r['ratio']:.1f}x ({r['tpdmp_peak_mib']:.0f} vs "
                            f"{r['gmr_peak_mib']:.0f} MiB)" for r in sizes),
            value=f"{worst:.1f}x (worst)", target_text=">= 3x", meets=worst >= TARGET_GMR_RATIO)
    mp = rollout_vs_movement_primitives(quick)
    if mp is not None:
        add("11b. DMP rollout 500 steps x 7 DOFs vs movement_primitives open_loop", None, None,
            f"tpdmp {fmt_time(mp['tpdmp_s'])}, movement_primitives {fmt_time(mp['mp_s'])}",
            value=f"{mp['ratio']:.0f}x faster", **mp)
    # 12. scaling and per-pair cost over task dims
    scal = scaling_table(quick)
    extra["scaling"] = scal
    per_pair = next(r for r in scal if r["factor"] == "n_task")["ns_per_pair"]
    spread = max(per_pair) / min(per_pair)
    add("12. DAEM iteration cost per (point, component) pair, task dims 1, 2, 3, 5 (all pairs "
        "counted, 4 demos x 500, beta = 0.5)", None, None, " / ".join(f"{v:.2f}" for v in per_pair)
        + " ns (7 DOFs, K = 6, goals, one thread; includes the per-component work)",
        value=f"{spread:.2f}x spread", target_text="same", meets=spread <= 1.3)
    marg = task_dim_pair_cost(quick)
    extra["task_dim_pair_cost"] = marg
    per_pair = [r["ns_per_pair"] for r in marg]
    spread = max(per_pair) / min(per_pair)
    add("12b. marginal cost per pair, task dims 1, 2, 3, 5 (4 demos x 1000, points x 1 -> x 2, "
        "beta = 0.01: no pair skipped)", None, None, " / ".join(f"{v:.2f}" for v in per_pair)
        + " ns per pair; fixed " + " / ".join(fmt_time(r["fixed_s"]) for r in marg)
        + " per iteration (per-component work)", value=f"{spread:.2f}x spread",
        target_text="same", meets=spread <= 1.3)
    return extra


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


def run(quick: bool, do_profile: bool, robot: bool = True, basic: bool = True) -> dict[str, Any]:
    r = 2 if quick else 1  # repeat divisor
    rows: list[dict[str, Any]] = []

    def add(bench: str, timing: dict[str, Any] | None, target: float | None, note: str = "",
            value: str | None = None, target_text: str | None = None, meets: bool | None = None,
            **extra: Any) -> None:
        med = None if timing is None else timing["median_s"]
        status = "" if target is None or med is None else ("yes" if med <= target else "NO")
        if meets is not None:
            status = "yes" if meets else "NO"
        text = target_text or ("" if target is None else f"<= {fmt_time(target)}")
        rows.append({"benchmark": bench, "median_s": med, "measured": value or fmt_time(med),
                     "target_s": target, "target": text, "meets_target": status, "note": note,
                     "timing": timing, **extra})
        print(f"  {bench}: {rows[-1]['measured']}  {note}", file=sys.stderr, flush=True)

    profiles: list[str] = []
    if not basic:
        return {"rows": rows, "profiles": profiles, **run_robot_targets(add, quick)}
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
    # 3b. the same on the library's default model (prior + mixture + demo correction) ----------
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        default = TPDMP().fit(*synthetic_3d_demos())
    t = timeit(step_loop(default, tasks), repeat=max(5, 11 // r), warmup=2)
    t_step = {k: (v / len(tasks) if k.endswith("_s") else v) for k, v in t.items()}
    add("3b. step, T changing every step, TPDMP() defaults", t_step, TARGET_STEP,
        f"same demos and loop, K={int(default.n_components_)} per demo; terminal correction on "
        "(a new T in the last 10 % costs one sum of the mixture's GMR over the grid)")
    default.set_params(terminal_correction=False)
    t = timeit(step_loop(default, tasks), repeat=max(5, 11 // r), warmup=2)
    t_step = {k: (v / len(tasks) if k.endswith("_s") else v) for k, v in t.items()}
    add("3c. step, same, TPDMP(terminal_correction=False)", t_step, TARGET_STEP,
        "the same fitted model without the terminal correction")

    # 3d-3f. many distinct task values: generate with a T sequence, the goal of many rows ------
    distinct_rows(add, r)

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
            X, err = check_against_gmr(model, gmms, s, Tq, case)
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

    extra = run_robot_targets(add, quick) if robot else {}
    return {"rows": rows, "profiles": profiles, **extra}


#: target of issue 20 item 4: 1000 distinct task rows within this factor of the fixed-T cost
TARGET_DISTINCT_RATIO = 2.0
N_DISTINCT = 1000


def distinct_rows(add: Callable[..., None], r: int) -> None:
    """Rows 3d-3f: ``generate`` with a T sequence of :data:`N_DISTINCT` distinct rows against
    ``generate`` with T fixed on the same grid (``n_steps = N_DISTINCT``), with and without the
    terminal correction, and the learned goal of the distinct rows (``_predict_goal``, what
    ``generate`` computes) against the fixed-T generate per row; ``TPDMP()`` on the
    ``joint7_goal`` family (7 DOFs, goals learned)."""
    from tpdmp.datasets.families import get_family

    fam = get_family("joint7_goal")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = TPDMP().fit(list(fam.demos), fam.task)
    lo, hi = m.task_params_.min(axis=0), m.task_params_.max(axis=0)
    T_seq = np.linspace(lo, hi, N_DISTINCT)
    rep = max(5, 11 // r)
    for label, corr in (("terminal correction on", True), ("terminal_correction=False", False)):
        m.set_params(terminal_correction=corr)
        fixed = timeit(lambda: m.generate(T_seq[N_DISTINCT // 2], n_steps=N_DISTINCT),
                       repeat=rep, number=5, warmup=2)
        seq = timeit(lambda: m.generate(T_seq, n_steps=N_DISTINCT), repeat=rep, warmup=1)
        ratio = seq["median_s"] / fixed["median_s"]
        add(f"3d. generate, T fixed, {N_DISTINCT} steps, joint7_goal ({label})", fixed, None,
            f"7 DOFs, goals learned, K={int(m.n_components_)} per demo")
        add(f"3e. generate, T sequence of {N_DISTINCT} distinct rows ({label})", seq,
            TARGET_DISTINCT_RATIO * fixed["median_s"],
            f"{ratio:.1f}x the fixed-T generate (target <= {TARGET_DISTINCT_RATIO:g}x)",
            target_text=f"<= {TARGET_DISTINCT_RATIO:g}x fixed T", ratio_to_fixed=ratio,
            meets=ratio <= TARGET_DISTINCT_RATIO)
    m.set_params(terminal_correction=True)
    goal = timeit(lambda: m._predict_goal(T_seq), repeat=rep, number=5, warmup=2)
    add(f"3f. learned goal of {N_DISTINCT} distinct rows (as generate computes it)", goal, None,
        f"{goal['median_s'] / N_DISTINCT * 1e9:.0f} ns per row; bit-equal to step's goal")


def gmr_version() -> str:
    import gmr

    return gmr.__version__


def markdown_table(rows: list[dict[str, Any]]) -> str:
    lines = ["| Benchmark | Median | Target | Meets | Notes |", "|---|---:|---:|:-:|---|"]
    for row in rows:
        lines.append(f"| {row['benchmark']} | {row['measured']} | {row['target']} | "
                     f"{row['meets_target']} | {row['note']} |")
    return "\n".join(lines)


def extra_tables(res: dict[str, Any]) -> list[tuple[str, str]]:
    """Markdown tables of the scaling, GMR-size and memory measurements (if run)."""
    out = []
    if res.get("scaling"):
        lines = ["| factor | values | CPU per DAEM iteration | ns per pair | fitted exponent |",
                 "|---|---|---|---|---:|"]
        for r in res["scaling"]:
            lines.append(f"| {r['factor']} | {', '.join(map(str, r['values']))} | "
                         f"{', '.join(fmt_time(t) for t in r['seconds'])} | "
                         f"{', '.join(f'{v:.2f}' for v in r['ns_per_pair'])} | "
                         f"{r['exponent']:.2f} |")
        out.append(("Scaling of one DAEM iteration (one thread, CPU time; base: 7 DOFs, 4 demos "
                    "x 500, 2 task dims, goals, K = 6, W = 15; one factor varied at a time)",
                    "\n".join(lines)))
    if res.get("task_dim_pair_cost"):
        lines = ["| task dims | CPU per iteration, points x 1 / x 2 | marginal ns per pair | "
                 "fixed per iteration |", "|---:|---|---:|---:|"]
        for r in res["task_dim_pair_cost"]:
            lines.append(f"| {r['n_task']} | {' / '.join(fmt_time(t) for t in r['seconds'])} | "
                         f"{r['ns_per_pair']:.2f} | {fmt_time(r['fixed_s'])} |")
        out.append(("DAEM iteration over task dims where every pair is evaluated (7 DOFs, 4 demos "
                    "x 1000, K = 6, W = 15, goals, beta = 0.01, one thread; the same mixture on "
                    "its points and on them repeated twice)", "\n".join(lines)))
    if res.get("gmr_sizes"):
        lines = ["| queries | tpdmp | gmr | ratio | tpdmp peak | gmr peak |",
                 "|---:|---:|---:|---:|---:|---:|"]
        for r in res["gmr_sizes"]:
            lines.append(f"| {r['n']} | {fmt_time(r['tpdmp_s'])} | {fmt_time(r['gmr_s'])} | "
                         f"{r['ratio']:.1f}x | {r['tpdmp_peak_mib']:.1f} MiB | "
                         f"{r['gmr_peak_mib']:.1f} MiB |")
        out.append(("GMR over the number of queries (3 DOFs x 160 components, T varying; peak "
                    "memory traced by tracemalloc)", "\n".join(lines)))
    if res.get("memory"):
        lines = ["| demos | RSS before the fit | peak RSS |", "|---:|---:|---:|"]
        for r in res["memory"]:
            lines.append(f"| {r['n_demos']} | {r['base_mib']:.0f} MiB | {r['peak_mib']:.0f} MiB |")
        out.append(("Peak RSS of a fresh process fitting 7 DOFs x 1000 samples per demo, K = 20, "
                    "2 task dims, goals (compiled backend)", "\n".join(lines)))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", metavar="PATH", help="also write the results as JSON")
    ap.add_argument("--quick", action="store_true", help="fewer repeats (noisier)")
    ap.add_argument("--profile", action="store_true",
                    help="also print cProfile summaries of fit, generate and step")
    ap.add_argument("--only", choices=("basic", "robot"),
                    help="only benchmarks 1-5 (basic) or 6-12 (robot-sized, issue 8)")
    args = ap.parse_args(argv)

    facts = machine_facts()
    print_facts(facts)
    t0 = time.perf_counter()
    res = run(args.quick, args.profile, robot=args.only != "basic", basic=args.only != "robot")
    if hasattr(os, "getloadavg"):
        facts["loadavg_end"] = [round(x, 2) for x in os.getloadavg()]
    print("## Results\n")
    print(markdown_table(res["rows"]))
    for title, text in extra_tables(res):
        print(f"\n### {title}\n\n{text}")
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
