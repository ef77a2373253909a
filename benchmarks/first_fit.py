"""The first fit in a fresh process against a warm one (issue 20 item 5).

Usage::

    nice -n 5 python benchmarks/first_fit.py [--repeat 5] [--out benchmarks/results/first_fit]

Every measurement runs in fresh interpreters (``subprocess``, BLAS threads pinned to one as in
``bench_speed.py``); each child builds its demos, then times ``TPDMP().fit`` three times (the
first, the second, the third: warm). Setups: ``obstacle`` (2 demos x 200 samples, 2 DOFs, the
README's fit row) and ``robot`` (7 DOFs, 4 demos x 500 samples, 2 task dims,
``goal_as_task_param=True``; bench_speed's ROBOT). Cases:

* ``numba, cache``: the default backend with numba's on-disk cache of the compiled kernels
  populated (every run after the first one on a machine);
* ``numpy``: ``TPDMP_BACKEND=numpy`` (no numba at all) for comparison;
* ``numba, empty cache``: ``NUMBA_CACHE_DIR`` an empty directory and the in-tree cache
  unreachable (a fresh install whose source directory is not writable): compiles every kernel;
* ``numba, no writable cache``: no directory numba tries is writable (the package's
  ``__pycache__``, the user cache directory, no ``NUMBA_CACHE_DIR``): what a read-only
  site-packages under a user without a writable home gives. Simulated in the child by making
  numba's ``_CacheLocator.ensure_cache_path`` raise ``PermissionError`` (what ``os.makedirs``
  / ``tempfile`` raise there) for every directory outside the temp dir (``TMPDIR``, a fresh
  one) before tpdmp's kernels are imported; run twice (the second run shows whether the first
  left a usable cache).

``bench_speed.first_call_costs`` (fresh children) measures where the first fit's extra time
goes: ``import numba``, numba's first compiled call (its typing and target contexts, on the
tiny ``change_statistic``), and the first call of each kernel in the first fit (loading it
from the cache). Medians over
``--repeat`` children; the load average is recorded. Writes ``OUT.md`` / ``OUT.json``.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
             "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS", "BLIS_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import shutil  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
from typing import Any  # noqa: E402

from _report import load_text, loadavg, run_facts, write_results  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))

_NO_WRITABLE_CACHE = """
import tempfile, numba.core.caching as _c
_ensure = _c._CacheLocator.ensure_cache_path
def _refuse(self):
    if not self.get_cache_path().startswith(tempfile.gettempdir()):
        raise PermissionError(13, "read-only file system", self.get_cache_path())
    return _ensure(self)
_c._CacheLocator.ensure_cache_path = _refuse
"""

_CHILD = """{prelude}
import json, sys, time
t0 = time.perf_counter()
import numpy as np
import tpdmp
t_import = time.perf_counter() - t0
sys.path.insert(0, {here!r})
setup = {setup!r}
if setup == "obstacle":
    from tpdmp.experiments.obstacle import OBSTACLE_TASK_VALUES, obstacle_demos
    T = np.array(OBSTACLE_TASK_VALUES)
    demos, T, kw = obstacle_demos("bump", T, 200), T[:, None], {{}}
else:
    from _workloads import joint_demos
    demos, T = joint_demos(n_demos=4, n_steps=500, n_dofs=7, n_task=2)
    kw = {{"goal_as_task_param": True}}
fits = []
for _ in range(3):
    t0 = time.perf_counter()
    tpdmp.TPDMP().fit(demos, T, **kw)
    fits.append(time.perf_counter() - t0)
print(json.dumps({{"import": t_import, "fits": fits, "backend": tpdmp.get_backend(),
                   "numba_loaded": "numba" in sys.modules}}))
"""

def child(code: str, env: dict[str, str] | None = None, cwd: str | None = None) -> dict[str, Any]:
    """Run ``code`` in a fresh interpreter; its last stdout line is JSON (or the error)."""
    cmd = [sys.executable, "-c", code]
    res = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, **(env or {})},
                         cwd=cwd, check=False)
    if res.returncode != 0:
        tail = res.stderr.strip().splitlines()
        return {"error": tail[-1] if tail else f"exit {res.returncode}"}
    out = json.loads(res.stdout.strip().splitlines()[-1])
    warn = [ln for ln in res.stderr.splitlines() if "Warning" in ln]
    if warn:
        out["warnings"] = sorted(set(warn))[:3]
    return out


def fits(setup: str, repeat: int, env: dict[str, str] | None = None, prelude: str = "",
         **kw: Any) -> dict[str, Any]:
    runs = [child(_CHILD.format(here=HERE, setup=setup, prelude=prelude), env, **kw)
            for _ in range(repeat)]
    ok = [r for r in runs if "error" not in r]
    if not ok:
        return {"error": runs[0]["error"]}
    first = statistics.median(r["fits"][0] for r in ok)
    warm = statistics.median(min(r["fits"][1:]) for r in ok)
    return {"first_s": first, "warm_s": warm, "ratio": first / warm,
            "import_s": statistics.median(r["import"] for r in ok),
            "backend": ok[0]["backend"], "numba_loaded": ok[0]["numba_loaded"],
            "warnings": ok[0].get("warnings", []), "runs": runs}


def package_copy(tmp: str) -> str:
    """A copy of the package without its numba cache (a fresh install); returns the directory
    to put on ``PYTHONPATH``."""
    import tpdmp

    src = os.path.dirname(os.path.abspath(tpdmp.__file__))
    shutil.copytree(src, os.path.join(tmp, "site", "tpdmp"),
                    ignore=shutil.ignore_patterns("*.nbi", "*.nbc"))
    return os.path.join(tmp, "site")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--out", default="benchmarks/results/first_fit")
    p.add_argument("--skip-compile", action="store_true", help="skip the empty-cache cases")
    a = p.parse_args()
    load0 = loadavg()
    res: dict[str, Any] = {}
    for setup in ("obstacle", "robot"):
        child(_CHILD.format(here=HERE, setup=setup, prelude=""))  # populate the cache if needed
        res[f"{setup}, numba, cache"] = fits(setup, a.repeat)
        res[f"{setup}, numpy"] = fits(setup, a.repeat, {"TPDMP_BACKEND": "numpy"})
        print(setup, {k: (v.get("ratio"), v.get("error")) for k, v in res.items()},
              file=sys.stderr, flush=True)
    from bench_speed import ROBOT, first_call_costs

    bd = [first_call_costs(ROBOT) for _ in range(a.repeat)]
    breakdown = {k: statistics.median(b[k] for b in bd) for k in
                 ("import_numba", "numba_first_call", "first_fit", "second_fit")}
    breakdown["first_call"] = {k: statistics.median(b["first_call"][k] for b in bd)
                               for k in bd[0]["first_call"]}
    if not a.skip_compile:
        with tempfile.TemporaryDirectory() as tmp:
            site = package_copy(tmp)
            cache = os.path.join(tmp, "cache")
            os.mkdir(cache)
            env = {"PYTHONPATH": site, "NUMBA_CACHE_DIR": cache}
            res["robot, numba, empty cache"] = fits("robot", 1, env, cwd=tmp)
            res["robot, numba, cache written by the previous"] = fits("robot", 1, env, cwd=tmp)
            private_tmp = os.path.join(tmp, "tmp")
            os.mkdir(private_tmp)
            env = {"PYTHONPATH": site, "NUMBA_CACHE_DIR": "", "TMPDIR": private_tmp}
            for run in ("1st", "2nd"):
                res[f"robot, numba, no writable cache ({run} process)"] = fits(
                    "robot", 1, env, prelude=_NO_WRITABLE_CACHE, cwd=tmp)
    date, commit, cmd = run_facts("first_fit.py")
    load1 = loadavg()
    lines = ["# First fit in a fresh process vs a warm one", "",
             f"{date}, commit {commit}, `{cmd}`; {load_text(load0, load1)}.",
             "", f"Medians over {a.repeat} fresh processes (1 for the cache cases); warm = the "
             "faster of the 2nd and 3rd fit in the same process. Target (issue 20): first <= 2x "
             "warm.", "",
             "| case | import tpdmp | first fit | warm fit | first / warm | note |",
             "|---|---|---|---|---|---|"]
    for k, v in res.items():
        if "error" in v:
            lines.append(f"| {k} | | | | | fails: `{v['error']}` |")
            continue
        note = "; ".join(v["warnings"]) if v["warnings"] else ""
        lines.append(f"| {k} | {v['import_s']:.2f} s | {v['first_s']:.2f} s | {v['warm_s']:.2f} s"
                     f" | **{v['ratio']:.2f}x** | {note} |")
    lines += ["", "Where the robot-sized first fit's extra time goes (medians): import numba "
              f"{breakdown['import_numba']:.3f} s, numba's first compiled call "
              f"{breakdown['numba_first_call']:.3f} s, first calls "
              + ", ".join(f"{k} {v:.3f} s" for k, v in breakdown["first_call"].items())
              + f"; the first fit after these {breakdown['first_fit']:.2f} s, the second "
              f"{breakdown['second_fit']:.2f} s."]
    write_results(a.out, lines, {"date": date, "commit": commit, "command": cmd,
                                 "load_before": load0, "load_after": load1, "cases": res,
                                 "breakdown": breakdown, "breakdown_runs": bd})


if __name__ == "__main__":
    main()
