"""Synthetic workloads of ``bench_speed.py`` (numpy only: a fresh process that imports this
module and tpdmp measures the fit's memory, not the benchmark's imports)."""

from __future__ import annotations

import numpy as np


def joint_demos(n_demos: int, n_steps: int, n_dofs: int, n_task: int, seed: int = 0):
    """Synthetic joint-space demonstrations: a minimum-jerk reach per DOF whose amplitude, via
    bump and end point depend smoothly on a task parameter in [-1, 1]^n_task (seeded)."""
    rng = np.random.default_rng(seed)
    u = np.linspace(0.0, 1.0, n_steps)
    mj = 10 * u**3 - 15 * u**4 + 6 * u**5
    T = rng.uniform(-1.0, 1.0, (n_demos, n_task))
    demos = []
    for o in range(n_demos):
        cols = []
        for j in range(n_dofs):
            t0, t1 = T[o, j % n_task], T[o, (j + 1) % n_task]
            cols.append((0.3 + 0.1 * j + 0.2 * t0) * mj + 0.1 * t1 * np.sin(np.pi * mj * (1 + j % 3))
                        + 0.05 * t0 * np.sin(2 * np.pi * mj))
        demos.append(np.stack(cols, 1))
    return demos, T
