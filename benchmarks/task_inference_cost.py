"""Cost of one ``infer_task`` call for a 1-D task (issue 19 item 4: under 10 ms), by itself.

The cases of ``benchmarks/task_inference.py`` (validation halves, both sets, interpolation
tasks, the first 30 % and 60 % of the ground truth plus the family's noise) of the families
with a 1-D task, GMR1S fitted as there, the calibration's refits done before the first timed
call. Every case's default call (``model.infer_task(times, positions)``) is timed ``--rounds``
times (CPU time, ``time.process_time``); reported: the median over all timed calls, the median
of each round (the spread says how much the machine's load moved), and the load average.
With ``--profile`` a cProfile of one round (cumulative time, the top entries) is printed.

Usage::

    python benchmarks/task_inference_cost.py [--rounds 3] [--families a,b] [--profile]

prints the result (nothing is written: the committed numbers are those of
``task_inference.py``; before/after comparisons alternate runs of this script on the two
versions, ``PYTHONPATH`` naming each one's ``src``).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
from band_coverage import fit  # noqa: E402  (this script's directory is on the path)
from task_inference import _observed, family_set  # noqa: E402

import tpdmp  # noqa: E402
from tpdmp.estimators._calibration import calibration  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--families", default=None, help="comma-separated names (default all 1-D)")
    ap.add_argument("--profile", action="store_true")
    args = ap.parse_args(argv)
    fams = [f for f in family_set("both") if f.n_task_dims == 1]
    if args.families:
        keep = set(args.families.split(","))
        fams = [f for f in fams if f.name in keep]
    cases = []
    for f in fams:
        model, _ = fit(f, "GMR1S")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            calibration(model)
            for _, _, _, n, y in _observed(f):
                cases.append((model, f.truth_times[:n], y))
                model.infer_task(f.truth_times[:n], y)  # warm: first-call costs not timed
    load = os.getloadavg()
    rounds = []
    for _ in range(args.rounds):
        ts = []
        for model, t, y in cases:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                c0 = time.process_time()
                model.infer_task(t, y)
                ts.append(time.process_time() - c0)
        rounds.append(ts)
    allc = np.concatenate(rounds)
    print(f"tpdmp {tpdmp.__file__}")
    print(f"families {','.join(f.name for f in fams)}; {len(cases)} cases x {args.rounds} "
          f"rounds; load average at the start {', '.join(f'{v:.1f}' for v in load)}, "
          f"at the end {', '.join(f'{v:.1f}' for v in os.getloadavg())}")
    print(f"median CPU ms per 1-D call: {1e3 * float(np.median(allc)):.2f} (rounds: "
          + ", ".join(f"{1e3 * float(np.median(r)):.2f}" for r in rounds)
          + f"); mean {1e3 * float(np.mean(allc)):.2f}")
    if args.profile:
        import cProfile
        import pstats

        prof = cProfile.Profile()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            prof.enable()
            for model, t, y in cases:
                model.infer_task(t, y)
            prof.disable()
        pstats.Stats(prof).sort_stats("cumulative").print_stats(40)
    return 0


if __name__ == "__main__":
    sys.exit(main())
