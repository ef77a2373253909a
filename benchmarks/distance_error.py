"""Error against the distance from the demonstrated set (issue 18 item 2: the extrapolation
warning's threshold, ``tpdmp.estimators._distance.EXTRAPOLATION_THRESHOLD``).

For every family of the tune and validate halves (:func:`tpdmp.datasets.families.families`;
never a sealed one) it fits the default ``TPDMP()`` and ``Linear2S()`` (goals learned where the
family says so), evaluates them at the family's evaluation tasks
(:func:`tpdmp.datasets.families.evaluate`) and prints, per family and method, the median over
the tasks at each distance (``tpdmp.estimators._distance.task_distance``, in demonstrated spreads, 0
inside the convex hull) of the worst DOF's error over the motion in percent of that DOF's range.

Usage::

    python benchmarks/distance_error.py [--families a,b] [--out benchmarks/results/distance_error.md]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from tpdmp import TPDMP  # noqa: E402
from tpdmp.baselines import Linear2S  # noqa: E402
from tpdmp.datasets.families import evaluate, families  # noqa: E402
from tpdmp.estimators._distance import EXTRAPOLATION_THRESHOLD, quiet, task_distance  # noqa: E402

METHODS = {"default": TPDMP, "Linear2S": Linear2S}


def rows_of(family) -> dict[str, dict[float, float]]:
    """Per method: distance (rounded to 0.01) -> median worst-DOF error in % of the range."""
    d = np.round(task_distance(family.task, family.eval_task), 2)
    out = {}
    for name, cls in METHODS.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            model = cls().fit(family.demos, family.task, family.times,
                              goal_as_task_param=family.goal_as_task_param)
            with quiet():
                e = evaluate(model, family)
        rel = 100 * (e["eval_max"] / family.dof_ranges).max(axis=1)
        out[name] = {float(v): float(np.median(rel[d == v])) for v in np.unique(d)}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--families", help="comma-separated names (default: all)")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "distance_error.md"))
    args = ap.parse_args(argv)
    names = None if args.families is None else set(args.families.split(","))
    t0 = time.perf_counter()
    lines = [
        "# Error against the distance from the demonstrated set",
        "",
        f"`python benchmarks/distance_error.py` (threshold {EXTRAPOLATION_THRESHOLD:g}). Cell "
        "`d: e`: at distance `d` (demonstrated spreads, 0 inside the hull) the median over the "
        "evaluation tasks of the worst DOF's error over the motion, in % of that DOF's range.",
        "",
        "| family | properties | method | error at each distance |",
        "|---|---|---|---|",
    ]
    # the tune and validate halves only: never a sealed family (issue 18 item 4)
    for fam in families("tune") + families("validate"):
        if names is not None and fam.name not in names:
            continue
        res = rows_of(fam)
        for name, cells in res.items():
            text = " · ".join(f"{d:g}: {e:.2f}" for d, e in cells.items())
            lines.append(f"| {fam.name} | {', '.join(fam.properties)} | {name} | {text} |")
        print(f"{fam.name}: done", file=sys.stderr, flush=True)
    lines += ["", f"{time.perf_counter() - t0:.0f} s."]
    text = "\n".join(lines) + "\n"
    Path(args.out).write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
