"""Orientation DOFs (issue 19 items 1-2): accuracy on the pose families, rollout speed against
movement_primitives' Cartesian DMP.

Usage::

    nice -n 5 python benchmarks/pose_orientation.py [--repeat 20] [--out benchmarks/results/pose_orientation]

1. **Accuracy** on ``pour1`` (1-D T) and ``pour2`` (2-D T) of
   :func:`tpdmp.datasets.families.get_pose_family`, with :func:`evaluate_pose` (position error
   in mm, rotation angle in mrad; own demos, interpolation and extrapolation tasks as in the
   families benchmark), goals learned, for ``PoseDMP(TPDMP())``, ``PoseDMP(Linear2S())`` and,
   for contrast, ``TPDMP()`` on the 7 raw columns (the quaternion components as 4 plain DOFs;
   its output normalized before the angle is taken).
2. **Rollout speed** on one demo (``pour1``'s at T = 0.45: 2 s, 201 samples at 10 ms):
   ``movement_primitives.dmp.CartesianDMP`` (Ude et al. 2014 quaternion DMP, 10 weights per
   dimension, its default Euler integration at ``int_dt = 1 ms``, its compiled step functions
   where installed) ``imitate`` + ``configure`` once, then ``open_loop()`` timed, against
   ``PoseDMP(...).generate(T)`` of the models fitted on the three ``pour1`` demos, on the same
   201-sample grid, and the per-step cost of the control loops (``CartesianDMP.step`` against
   ``PoseDMP.step``). Minimum of ``--repeat`` calls after a warm-up. movement_primitives is not
   a dependency: the speed section is skipped with a message if it is missing. Also its error
   reproducing the demo it imitated (it is not task-parameterized: it has one demo).

3. **On the simulated iiwa** (extra ``sim``; skipped without MuJoCo): ``PoseDMP(TPDMP)``'s
   motion for every ``pour1`` evaluation task, and the ground truth's, through the full-pose IK
   of the flange (:func:`tpdmp.sim.pose.run_pose_path`, not strict) and the servoed execution:
   the largest IK residual and executed pose error (mm, mrad).

BLAS pools pinned to one thread. Writes ``OUT.md`` and ``OUT.json``; never used in tests.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402
from _report import load_text, loadavg, run_facts, write_results  # noqa: E402

from tpdmp import TPDMP  # noqa: E402
from tpdmp.baselines import Linear2S  # noqa: E402
from tpdmp.core import _quaternion as qt  # noqa: E402
from tpdmp.datasets.families import (  # noqa: E402
    POSE_FAMILY_NAMES,
    evaluate_pose,
    get_pose_family,
)
from tpdmp.estimators.pose import PoseDMP  # noqa: E402


class _Raw:
    """A TPDMP on the 7 raw columns, its quaternions normalized on output (for the angle)."""

    def __init__(self, model: Any) -> None:
        self.model = model

    def generate(self, T: Any, start: Any = None) -> tuple[np.ndarray, np.ndarray]:
        t, x = self.model.generate(T, start=start)
        x = x.copy()
        x[:, 3:] = qt.normalize(x[:, 3:])
        return t, x


def accuracy() -> tuple[list[str], dict[str, Any]]:
    lines = ["## Accuracy (position mm, rotation angle mrad; mean over tasks of the worst sample)",
             "", "| family | method | fit s | own pos | own rot | interp pos | interp rot | "
             "extrap pos | extrap rot | extrap rot worst |", "|---|---|---|---|---|---|---|---|---|---|"]
    out: dict[str, Any] = {}
    for name in POSE_FAMILY_NAMES:
        f = get_pose_family(name)
        for label, make in (("PoseDMP(TPDMP)", lambda: PoseDMP(TPDMP())),
                            ("PoseDMP(Linear2S)", lambda: PoseDMP(Linear2S())),
                            ("TPDMP, 4 plain quaternion DOFs", None)):
            t0 = time.process_time()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                if make is None:
                    m: Any = _Raw(TPDMP().fit(f.demos, f.task, f.times, goal_as_task_param=True))
                else:
                    m = make().fit(f.demos, f.task, f.times, goal_as_task_param=True)
                fit_s = time.process_time() - t0
                r = evaluate_pose(m, f)
            out[f"{name}/{label}"] = dict(r, fit_cpu_s=fit_s)
            lines.append(f"| {name} | {label} | {fit_s:.2f} | {1e3 * r['own_pos']:.3f} | "
                         f"{1e3 * r['own_rot']:.3f} | {1e3 * r['interp_pos']:.3f} | "
                         f"{1e3 * r['interp_rot']:.2f} | {1e3 * r['extrap_pos']:.3f} | "
                         f"{1e3 * r['extrap_rot']:.1f} | {1e3 * r['extrap_rot_worst']:.1f} |")
    return lines, out


def _best(fn: Any, repeat: int) -> float:
    fn()
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def speed(repeat: int) -> tuple[list[str], dict[str, Any]]:
    try:
        from movement_primitives.dmp import CartesianDMP
    except ImportError:
        msg = "movement_primitives is not installed: speed comparison skipped"
        print(msg)
        return ["## Rollout speed", "", msg], {"skipped": msg}
    f = get_pose_family("pour1")
    o = 1  # T = 0.45
    t_demo, Y = f.times[o].copy(), f.demos[o].copy()  # (family arrays are read-only)
    T = f.task[o]
    mp = CartesianDMP(execution_time=float(t_demo[-1]), dt=float(t_demo[1] - t_demo[0]),
                      n_weights_per_dim=10)
    mp.imitate(t_demo, Y)
    mp.configure(start_y=Y[0], goal_y=Y[-1])
    _, Ymp = mp.open_loop()
    mp_err = (float(np.abs(Ymp[:, :3] - Y[: len(Ymp), :3]).max()),
              float(qt.angle(qt.normalize(Ymp[:, 3:]), Y[: len(Ymp), 3:]).max()))
    t_mp = _best(mp.open_loop, repeat)

    def mp_steps() -> None:
        mp.reset()
        y, yd = Y[0].copy(), np.zeros(6)
        for _ in range(len(t_demo) - 1):
            y, yd = mp.step(y, yd)

    t_mp_step = _best(mp_steps, max(3, repeat // 4)) / (len(t_demo) - 1)
    lines = ["## Rollout speed (one pour1 demo, T = 0.45: 201 samples over 2 s)", "",
             f"movement_primitives CartesianDMP (Ude 2014, one demo, 10 weights/dim, Euler at "
             f"1 ms): open_loop {1e3 * t_mp:.2f} ms, step {1e6 * t_mp_step:.1f} us; reproduces "
             f"its demo within {1e3 * mp_err[0]:.2f} mm / {1e3 * mp_err[1]:.2f} mrad", "",
             "| tpdmp model (fitted on the 3 pour1 demos) | generate ms | ratio mp/tpdmp | "
             "step us | ratio mp/tpdmp | own pos mm | own rot mrad |", "|---|---|---|---|---|---|---|"]
    out: dict[str, Any] = {"mp_open_loop_s": t_mp, "mp_step_s": t_mp_step, "mp_own": mp_err}
    for label, est in (("PoseDMP(TPDMP)", TPDMP()), ("PoseDMP(Linear2S)", Linear2S())):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            m = PoseDMP(est).fit(f.demos, f.task, f.times, goal_as_task_param=True)
        _, P = m.generate(T, start=Y[0])
        own = (float(np.abs(P[:, :3] - Y[:, :3]).max()), float(qt.angle(P[:, 3:], Y[:, 3:]).max()))
        t_gen = _best(lambda m=m: m.generate(T, start=Y[0]), repeat)

        def steps(m: Any = m) -> None:
            s = m.initial_state(T, start=Y[0])
            for _ in range(len(t_demo) - 1):
                s = m.step(s, T)

        t_step = _best(steps, max(3, repeat // 4)) / (len(t_demo) - 1)
        out[label] = {"generate_s": t_gen, "step_s": t_step, "own": own}
        lines.append(f"| {label} | {1e3 * t_gen:.2f} | {t_mp / t_gen:.1f} | {1e6 * t_step:.1f} | "
                     f"{t_mp_step / t_step:.2f} | {1e3 * own[0]:.3f} | {1e3 * own[1]:.3f} |")
    return lines, out


def on_robot() -> tuple[list[str], dict[str, Any]]:
    try:
        from tpdmp.sim.pose import run_pose_path
    except ImportError as exc:
        msg = f"tpdmp.sim is not available ({exc}): robot section skipped"
        print(msg)
        return ["## On the simulated iiwa", "", msg], {"skipped": msg}
    f = get_pose_family("pour1")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = PoseDMP(TPDMP()).fit(f.demos, f.task, f.times, goal_as_task_param=True)
    lines = ["## On the simulated iiwa: pour1, full-pose IK of the flange + servo", "",
             "| T | kind | IK pos mm | IK rot mrad | executed pos mm | executed rot mrad | "
             "truth's IK pos mm |", "|---|---|---|---|---|---|---|"]
    rows = []
    for T, kind in zip(f.eval_task[:, 0], f.eval_kind, strict=True):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            t, P = m.generate([T])
        dt = float(t[1] - t[0])
        r = run_pose_path(P, dt, strict=False)
        rt = run_pose_path(f.ground_truth([T], len(t)), dt, strict=False)
        row = [float(T), kind, r.ik.max_pos_error, r.ik.max_rot_error, float(r.pos_error.max()),
               float(r.rot_error.max()), rt.ik.max_pos_error]
        rows.append(row)
        lines.append(f"| {T:.4f} | {kind} | {1e3 * row[2]:.2f} | {1e3 * row[3]:.2f} | "
                     f"{1e3 * row[4]:.2f} | {1e3 * row[5]:.2f} | {1e3 * row[6]:.2f} |")
    ok = sum(1 for r in rows if r[2] <= 1e-3 and r[3] <= 1e-2)
    lines += ["", f"{ok} of {len(rows)} tasks reachable within ik_path's acceptance (1 mm, "
              "10 mrad); the ground truth's IK residual shows where the pose itself is out of "
              "reach with this tool orientation and posture."]
    return lines, {"rows": rows, "reachable": ok}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--out", default="benchmarks/results/pose_orientation")
    args = ap.parse_args()
    before = loadavg()
    date, commit, cmd = run_facts("pose_orientation.py")
    acc_lines, acc = accuracy()
    sp_lines, sp = speed(args.repeat)
    rb_lines, rb = on_robot()
    after = loadavg()
    lines = [f"# Orientation DOFs: accuracy and rollout speed ({date}, {commit})", "",
             f"`{cmd}`; {load_text(before, after)}", "", *acc_lines, "", *sp_lines, "",
             *rb_lines]
    write_results(args.out, lines, {"date": date, "commit": commit, "accuracy": acc,
                                    "speed": sp, "robot": rb, "load": [before, after]})


if __name__ == "__main__":
    main()
