"""sha256 of every public output of every estimator, to show a refactoring changes none of them.

Fits the default ``TPDMP()``, ``TPDMP(**PAPER_MODEL)`` and every baseline on a few families of
:mod:`tpdmp.datasets.families` (1-, 2- and 3-D task parameters, goals fixed and learned, task and
joint space, noise) and on the obstacle demonstrations of the tests, loads the format-2 model
files of ``tests/data/format2``, and prints one sha256 per (estimator, data, output):

* ``generate`` at a demo's own T, an interior T, a far extrapolated T (the edge of the accepted
  range) and a T sequence; with velocities;
* 20 ``step`` calls with T changing every step (states' x, xd, goal);
* ``predict_forcing`` (and ``return_cov=True`` where the model has a variance), ``predict_goal``;
* ``trajectory_uncertainty`` (``kind='gmr'`` where supported; ``'calibrated'`` on one family);
* ``reproduction_errors`` and the ``generate`` of a save / load round trip.

An output that raises hashes its exception type (so "raises the same way" is also checked).
Hashes are of the bytes, shape and dtype: equal means bit-identical on this machine and backend.

Usage::

    python benchmarks/output_hashes.py                 # print
    python benchmarks/output_hashes.py --save FILE     # also write JSON
    python benchmarks/output_hashes.py --check FILE    # compare with FILE, list differences

Set ``TPDMP_BACKEND=numpy`` for the NumPy backend (the default is numba where installed).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tempfile
import time
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

import tpdmp
from tpdmp import PAPER_MODEL, TPDMP
from tpdmp.baselines import GPR1S, GPR2S, LWR2S, TPGMM, Linear2S
from tpdmp.datasets.families import get_family

ROOT = Path(__file__).resolve().parents[1]
FAMILIES = ("via3d", "slide1", "box2d", "target3", "joint7_goal")
#: name -> factory; the GP baselines small (as in tests/conftest.py) to keep the run short
ESTIMATORS: dict[str, Callable[[], Any]] = {
    "TPDMP": TPDMP,
    "PAPER_MODEL": lambda: TPDMP(**PAPER_MODEL),
    "Linear2S": Linear2S,
    "LWR2S": LWR2S,
    "GPR2S": lambda: GPR2S(n_restarts=0),
    "GPR1S": lambda: GPR1S(max_fit_points=60, n_restarts=0),
    "TPGMM": TPGMM,
}


def digest(value: Any) -> str:
    """sha256 of a (nested) output: arrays by bytes, shape and dtype; floats by their repr."""
    h = hashlib.sha256()

    def feed(v: Any) -> None:
        if isinstance(v, (tuple, list)):
            h.update(f"seq{len(v)}".encode())
            for x in v:
                feed(x)
        elif isinstance(v, np.ndarray) or isinstance(v, (float, np.floating)):
            a = np.ascontiguousarray(np.asarray(v))
            h.update(f"{a.shape}{a.dtype}".encode())
            h.update(a.tobytes())
        else:
            h.update(repr(v).encode())

    feed(value)
    return h.hexdigest()


def guarded(fn: Callable[[], Any]) -> Any:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return fn()
    except Exception as exc:  # the type is the output
        return f"raises {type(exc).__name__}"


def queries(model: Any) -> dict[str, np.ndarray]:
    """Task values: a demo's own, an interior one, the edge of the accepted range."""
    T = np.asarray(model.task_params_)
    lo, hi = model.task_bounds_
    return {"own": T[0], "interior": 0.37 * T.min(axis=0) + 0.63 * T.max(axis=0),
            "far": lo + 0.97 * (hi - lo)}


def outputs(model: Any, calibrated: bool = False) -> Iterator[tuple[str, Any]]:
    """(output name, value) of every public output of a fitted model."""
    q = queries(model)
    for name, T in q.items():
        yield f"generate/{name}", guarded(lambda T=T: model.generate(T, return_velocities=True))
    n = int(model.n_steps_)
    seq = np.linspace(q["own"], q["far"], n)
    yield "generate/sequence", guarded(lambda: model.generate(seq, return_velocities=True))
    yield "generate/callable", guarded(
        lambda: model.generate(lambda t: q["own"] + (q["interior"] - q["own"]) * min(t, 1.0),
                               duration=1.3, n_steps=97))

    def steps() -> list[Any]:
        state = model.initial_state(duration=0.8, n_steps=60)
        out = []
        for j in range(20):
            w = j / 19
            state = model.step(state, (1 - w) * q["own"] + w * q["far"] if j % 5 else q["interior"])
            out += [state.x, state.xd, state.goal]
        return out

    yield "step/20", guarded(steps)
    s = np.linspace(1.0, 0.0, 41) ** 1.5
    for name, T in q.items():
        yield f"predict_forcing/{name}", guarded(lambda T=T: model.predict_forcing(s, T))
        yield f"predict_forcing_cov/{name}", guarded(
            lambda T=T: model.predict_forcing(s, T, return_cov=True))
        yield f"predict_goal/{name}", guarded(lambda T=T: model.predict_goal(T))
    rows = np.linspace(q["own"], q["far"], s.size)
    yield "predict_forcing/rows", guarded(lambda: model.predict_forcing(s, rows))
    yield "predict_forcing_cov/rows", guarded(
        lambda: model.predict_forcing(s, rows, return_cov=True))
    from tpdmp.estimators.uncertainty import trajectory_uncertainty

    yield "uncertainty_gmr/interior", guarded(
        lambda: trajectory_uncertainty(model, q["interior"], kind="gmr"))
    yield "uncertainty_gmr/far", guarded(lambda: trajectory_uncertainty(model, q["far"],
                                                                       kind="gmr"))
    if calibrated:
        yield "uncertainty_cal/interior", guarded(
            lambda: trajectory_uncertainty(model, q["interior"]))
    yield "reproduction_errors", guarded(model.reproduction_errors)

    def round_trip() -> Any:
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / "m.npz"
            model.save(path)
            loaded = tpdmp.load(path)
        return [loaded.generate(T, return_velocities=True) for T in q.values()]

    yield "save_load/generate", guarded(round_trip)


def obstacle_data() -> tuple[list[np.ndarray], np.ndarray]:
    sys.path.insert(0, str(ROOT / "tests"))
    from conftest import obstacle_demos  # the tests' fixture data

    _, X = obstacle_demos("shape", [0.0903, 0.12, 0.1598])
    return list(X), np.array([[0.0903], [0.12], [0.1598]])


def fitted_models() -> Iterator[tuple[str, str, Any, bool]]:
    data: dict[str, tuple[Any, ...]] = {}
    for name in FAMILIES:
        f = get_family(name)
        data[name] = (f.demos, f.task, f.times, f.goal_as_task_param)
    X, T = obstacle_data()
    data["obstacle"] = (X, T, None, "auto")
    data["obstacle_goal"] = (X, T, None, True)
    for est, make in ESTIMATORS.items():
        for dname, (demos, task, times, goal) in data.items():
            model = guarded(lambda make=make, demos=demos, task=task, times=times, goal=goal:
                            make().fit(demos, task, times, goal_as_task_param=goal))
            if isinstance(model, str):  # e.g. TP-GMM's obstacle frames need 2 DOFs
                print(f"  {est} {dname}: fit {model}", file=sys.stderr)
                continue
            yield est, dname, model, est == "TPDMP" and dname == "slide1"
    for path in sorted((ROOT / "tests" / "data" / "format2").glob("*.npz")):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield "file", path.stem, tpdmp.load(path), False


def collect() -> dict[str, str]:
    out: dict[str, str] = {}
    for est, dname, model, calibrated in fitted_models():
        t0 = time.perf_counter()
        for oname, value in outputs(model, calibrated):
            out[f"{est}|{dname}|{oname}"] = digest(value)
        print(f"  {est} {dname}: {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--save", type=Path)
    ap.add_argument("--check", type=Path)
    args = ap.parse_args()
    t0 = time.perf_counter()
    hashes = collect()
    print(f"{len(hashes)} outputs, backend {tpdmp.get_backend()}, "
          f"{time.perf_counter() - t0:.0f} s; combined {digest(sorted(hashes.items()))[:16]}",
          file=sys.stderr)
    if args.save:
        args.save.write_text(json.dumps(hashes, indent=1, sort_keys=True))
    if args.check:
        old = json.loads(args.check.read_text())
        diff = sorted(k for k in set(old) | set(hashes) if old.get(k) != hashes.get(k))
        for k in diff:
            print(f"DIFF {k}: {old.get(k, '-')[:12]} -> {hashes.get(k, '-')[:12]}")
        print(f"{len(diff)} of {len(hashes)} outputs differ")
        return 1 if diff else 0
    if not args.save:
        for k, v in sorted(hashes.items()):
            print(k, v)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
