"""Speed of the public GMR, ``tpdmp.core.gmm.GMM.predict``, against ``gmr.GMM.predict`` (issue 20).

Usage::

    nice -n 5 python benchmarks/gmr_speed.py [--repeat 5] [--out benchmarks/results/gmr_speed]

For every case (K components, D features, n query rows, the first ``Di`` features as inputs)
one random GMM (weights Dirichlet(2), means N(0, 2^2), covariances with condition number <= 100
and a random scale) is built, and the same weights, means and covariances are given to both
libraries. Queries are drawn around the means (a random component's input mean plus N(0, 1)).
Before timing, tpdmp's mean is checked to agree with gmr's to 1e-8 (relative to the largest
output). Times are the minimum of ``--repeat`` calls after one warm-up call (the compiled
kernel is loaded or compiled there), for:

* ``gmr``: ``gmr.GMM(K, priors, means, covariances).predict(in_idx, X)`` (mean only);
* ``tpdmp 1 thr`` / ``tpdmp``: ``tpdmp.core.gmm.GMM(w, m, C).predict(in_idx, X)`` with one thread
  and with the default number (:func:`tpdmp.get_num_threads`); ``+cov``: with
  ``return_cov=True`` (default threads);
* ``numpy ref``: the NumPy reference path (``set_backend('numpy')``, :func:`tpdmp.core.gmm.gmr`).

The ratios are gmr's time over tpdmp's, side by side, from the same run. BLAS thread pools
are pinned to one thread (as in ``bench_speed.py``). The machine's load (``os.getloadavg``)
is printed before and after: the machine may be shared, and a loaded core slows every column.
Writes ``OUT.md`` and ``OUT.json``; never used in tests.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
             "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS", "BLIS_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402
from _report import load_text, loadavg, run_facts, write_results  # noqa: E402

from tpdmp import get_num_threads, set_backend, set_num_threads  # noqa: E402
from tpdmp.core import gmm as tg  # noqa: E402

#: (K, D, n, Di): the issue's four sizes, K = 160 with D = 3 (acceptance), and other splits
CASES = [(6, 3, 1_000, 2), (60, 3, 1_000, 2), (60, 3, 100_000, 2), (160, 4, 100_000, 3),
         (160, 3, 100_000, 2), (60, 4, 10_000, 1), (20, 6, 10_000, 3)]


def random_gmm(rng: np.random.Generator, K: int, D: int) -> tuple[np.ndarray, ...]:
    """Weights, means and covariances (condition number <= 100, random scale)."""
    w = rng.dirichlet(np.full(K, 2.0))
    m = rng.normal(scale=2.0, size=(K, D))
    Q, _ = np.linalg.qr(rng.normal(size=(K, D, D)))
    lam = np.exp(rng.uniform(-np.log(100.0), 0.0, size=(K, D)))
    C = np.exp(rng.uniform(-1.0, 1.0, size=(K, 1, 1))) * (Q * lam[:, None, :]) @ np.swapaxes(Q, 1, 2)
    return w, m, 0.5 * (C + np.swapaxes(C, 1, 2))


def best_of(fn: Callable[[], Any], repeat: int) -> float:
    """Minimum wall time of ``repeat`` calls of ``fn`` after one warm-up call."""
    fn()
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return float(best)


def fmt(seconds: float) -> str:
    return f"{seconds * 1e3:.2f} ms" if seconds < 1.0 else f"{seconds:.2f} s"


def run_case(K: int, D: int, n: int, Di: int, repeat: int) -> dict[str, Any]:
    from gmr import GMM as RefGMM

    rng = np.random.default_rng(K * 1000 + D * 10 + Di)
    w, m, C = random_gmm(rng, K, D)
    idx = list(range(Di))
    X = m[rng.integers(K, size=n)][:, idx] + rng.normal(size=(n, Di))
    ours, ref = tg.GMM(w, m, C), RefGMM(K, priors=w, means=m, covariances=C)
    ii = np.array(idx)
    want = ref.predict(ii, X)
    err = float(np.max(np.abs(ours.predict(idx, X) - want)) / np.max(np.abs(want)))
    if err > 1e-8:
        raise AssertionError(f"tpdmp and gmr disagree (K={K}, D={D}, n={n}): {err:.3g}")
    r = repeat if n < 100_000 else max(3, repeat)
    row: dict[str, Any] = {"K": K, "D": D, "n": n, "Di": Di, "max_rel_error_vs_gmr": err}
    row["gmr_s"] = best_of(lambda: ref.predict(ii, X), r)
    set_num_threads(1)
    row["tpdmp_1thread_s"] = best_of(lambda: ours.predict(idx, X), r)
    set_num_threads(None)
    row["threads"] = get_num_threads()
    row["tpdmp_s"] = best_of(lambda: ours.predict(idx, X), r)
    row["tpdmp_cov_s"] = best_of(lambda: ours.predict(idx, X, return_cov=True), r)
    set_backend("numpy")
    try:
        row["numpy_ref_s"] = best_of(lambda: ours.predict(idx, X), r)
    finally:
        set_backend("auto")
    row["ratio_1thread"] = row["gmr_s"] / row["tpdmp_1thread_s"]
    row["ratio"] = row["gmr_s"] / row["tpdmp_s"]
    row["ratio_numpy_ref"] = row["gmr_s"] / row["numpy_ref_s"]
    print(f"K={K} D={D} n={n} Di={Di}: gmr {fmt(row['gmr_s'])}, tpdmp {fmt(row['tpdmp_s'])} "
          f"({row['ratio']:.1f}x; 1 thread {row['ratio_1thread']:.1f}x), numpy ref "
          f"{row['ratio_numpy_ref']:.1f}x", file=sys.stderr, flush=True)
    return row


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--out", default="benchmarks/results/gmr_speed")
    a = p.parse_args()
    import gmr
    import numba

    load0 = loadavg()
    t0 = time.time()
    rows = [run_case(*c, a.repeat) for c in CASES]
    date, commit, cmd = run_facts("gmr_speed.py")
    load1 = loadavg()
    facts = {"date": date, "commit": commit, "command": cmd, "python": platform.python_version(),
             "numpy": np.__version__, "numba": numba.__version__, "gmr": gmr.__version__,
             "cpus": os.cpu_count(), "load_before": load0, "load_after": load1,
             "elapsed_s": time.time() - t0}
    lines = [
        "# tpdmp.core.gmm.GMM.predict vs gmr.GMM.predict",
        "",
        f"{facts['date']}, commit {commit}, `{facts['command']}`; Python {facts['python']}, "
        f"numpy {facts['numpy']}, numba {facts['numba']}, gmr {facts['gmr']}, "
        f"{facts['cpus']} CPUs (shared); {load_text(load0, load1)}.",
        "",
        f"Minimum of {a.repeat} calls (3 at n = 100k if fewer were asked) after a warm-up; mean "
        "only unless `+cov`; the first `Di` features are the inputs, the rest the outputs. "
        "Ratio = gmr's time / tpdmp's. Target (issue 20): >= 5x gmr at every size.",
        "",
        "| K | D | Di | n | gmr | tpdmp 1 thread | tpdmp (threads) | tpdmp +cov | numpy ref "
        "| ratio 1 thread | ratio | numpy ref ratio | max rel. err vs gmr |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['K']} | {r['D']} | {r['Di']} | {r['n']:,} | {fmt(r['gmr_s'])} | "
            f"{fmt(r['tpdmp_1thread_s'])} | {fmt(r['tpdmp_s'])} ({r['threads']}) | "
            f"{fmt(r['tpdmp_cov_s'])} | {fmt(r['numpy_ref_s'])} | {r['ratio_1thread']:.1f}x | "
            f"**{r['ratio']:.1f}x** | {r['ratio_numpy_ref']:.1f}x | {r['max_rel_error_vs_gmr']:.1e} |")
    write_results(a.out, lines, {"facts": facts, "rows": rows})


if __name__ == "__main__":
    main()
