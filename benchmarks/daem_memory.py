"""Peak memory of one NumPy DAEM iteration (issue 8 item 2: linear in the number of demos).

Usage::

    python benchmarks/daem_memory.py [--demos 16] [--dofs 7] [--samples 1000] [--components 20]
                                     [--task-dims 2] [--input-components 50]

Builds a synthetic mixture of per-demo GMMs (``K`` components per demo, time-segment means),
its complete data and IDGMM, then measures with :mod:`tracemalloc` the peak of the NumPy
fallback's DAEM kernel: its construction and one iteration (``backend='numpy'``). Prints the
peak in MB and the size of one (B, MK, N) array for scale. Memory only, no timing.
"""

from __future__ import annotations

import argparse
import tracemalloc

import numpy as np

from tpdmp.core import mixture as mx


def problem(M: int, B: int, n: int, K: int, D_T: int, W: int):
    """Synthetic mixture (B DOFs, M demos, K components), complete data and IDGMM."""
    rng = np.random.default_rng(0)
    s = np.exp(-np.log(100.0) * np.linspace(0.0, 1.0, n))
    T = rng.uniform(-1.0, 1.0, (M, D_T))
    F = np.sin(6 * s[None, :, None] + T[:, :1, None]) + 0.1 * rng.standard_normal((M, n, B))
    centers = np.linspace(s.min(), s.max(), K)
    means = np.stack([np.broadcast_to(centers, (B, M, K)),
                      rng.standard_normal((B, M, K))], -1)
    covs = np.zeros((B, M, K, 2, 2))
    covs[..., 0, 0] = (s.max() - s.min()) / K
    covs[..., 1, 1] = 0.5
    covs[..., 0, 1] = covs[..., 1, 0] = 0.01 * (s.max() - s.min()) / K
    init = mx.build_mixture(np.full((B, M, K), 1.0 / K), means, covs, T, None, 1e-2)
    X = mx.complete_data(s, T, F)
    wc = np.linspace(s.min(), s.max(), W)
    idg = mx.build_idgmm(np.full(W, 1.0 / W), wc, np.full(W, 0.01), T, B)
    return init, X, idg


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--demos", type=int, default=16)
    p.add_argument("--dofs", type=int, default=7)
    p.add_argument("--samples", type=int, default=1000)
    p.add_argument("--components", type=int, default=20)
    p.add_argument("--task-dims", type=int, default=2)
    p.add_argument("--input-components", type=int, default=50)
    a = p.parse_args()
    init, X, idg = problem(a.demos, a.dofs, a.samples, a.components, a.task_dims,
                           a.input_components)
    tracemalloc.start()
    base = tracemalloc.get_traced_memory()[0]
    kernel = mx._DAEMKernel(init, X, idg, 1.0, backend="numpy")
    kernel.iterate(init, 0.5, 1e-6)
    peak = tracemalloc.get_traced_memory()[1] - base
    tracemalloc.stop()
    B, N = X.shape[:2]
    MK = a.demos * a.components
    print(f"demos {a.demos}, dofs {B}, samples {a.samples}, K {a.components}, "
          f"task dims {a.task_dims}, W {a.input_components}: N = {N}, MK = {MK}")
    print(f"peak (kernel + one NumPy iteration): {peak / 2**20:.1f} MB; "
          f"one (B, MK, N) float array: {B * MK * N * 8 / 2**20:.1f} MB")


if __name__ == "__main__":
    main()
