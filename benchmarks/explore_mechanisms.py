"""Exploratory variants of GMR1S used to find out *why* it is fragile (docs/sensitivity.md §3).

Each variant changes one mechanism of the fitted model by wrapping a library function; none but
``gating`` became a library option, because none made the method robust. Usage::

    python benchmarks/explore_mechanisms.py [--variant NAME ...]

Variants: ``fixed-phi`` (phi kept at 1/M), ``observed-q`` (complete-data responsibilities from the
(s, T) marginal only), ``task-only-idgmm`` (IDGMM over the task dims only, no s), and
``decompose`` (own-T error of all components vs. the demo's own components only), and ``gating``
(the task-dim covariances shrunk by a factor g after fitting, keeping every component's conditional
``p(s, F | T)``: sharper weighting of the demos in T, over K x W x projection; since adopted as the
option ``TPDMP(options={"task_gating": g})``), and ``floor``
(each demo reproduced by its own per-demo GMM alone, the model the mixture starts from).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
sys.path.insert(1, str(Path(__file__).resolve().parents[1] / "tests"))  # the reference DAEM step
from sensitivity import T_DEMO, evaluate, family_demos  # noqa: E402

import daem_reference as ref  # noqa: E402
import tpdmp.core.mixture as mx  # noqa: E402
import tpdmp.estimators.model as tm  # noqa: E402
from tpdmp import TPDMP  # noqa: E402
from tpdmp.core import dmp  # noqa: E402
from tpdmp.core._numerics import logsumexp  # noqa: E402
from tpdmp.core.gmm import (  # noqa: E402
    cholesky,
    condition,
    conditional_terms,
    gmr,
    log_gaussian,
)

FAMILIES = ("bump", "shape", "warp", "shift")
CONFIGS = (dict(), dict(projection=True), dict(k=300.0), dict(n_input_components=30))


def _row(kw):
    cells = []
    for fam in FAMILIES:
        m = TPDMP(**kw).fit(family_demos(fam), np.array(T_DEMO)[:, None])
        r = evaluate(m)
        cells.append(f"{r['interp']:.1f} / {r['extrap']:.1f} / {r['own']:.1f}"
                     f"{'' if r['monotone'] else ' (not monotone)'}")
    return cells


class _ReferenceKernel:
    """The DAEM iteration by the reference ``ref.e_step`` + ``ref.m_step``
    (tests/daem_reference.py; any IDGMM layout), looked up at call time, so that a variant's
    wrapped step takes effect in ``fit_daem`` (the library's kernel computes the same iteration
    without calling them)."""

    def __init__(self, mix, X, idg, idgmm_weight, backend=None, chunk_elements=None):
        self.X, self.idg, self.weight = X, idg, idgmm_weight

    def iterate(self, mix, beta, eps):
        est = ref.e_step(mix, self.X, beta, self.idg, self.weight)
        return ref.m_step(mix, self.X, est, self.idg, eps, self.weight), est.log_likelihood

    def change(self, old, new):
        return mx.change(old, new)


def run_variant(name: str) -> None:
    orig_m, orig_e, orig_b, orig_k = ref.m_step, ref.e_step, tm.build_idgmm, mx._DAEMKernel
    if name == "fixed-phi":
        def m_step(mix, X, est, idg, eps, w=1.0):
            new = orig_m(mix, X, est, idg, eps, w)
            return mx.Mixture(mix.log_phi, new.log_pi, new.means, new.covariances, new.task_idx)
        ref.m_step = m_step
    elif name == "observed-q":
        def e_step(mix, X, beta, idg=None, w=1.0):
            est = orig_e(mix, X, beta, idg, w)
            B, M, K, D = mix.shape
            o = np.arange(D - 1)
            lw = (mix.log_phi[..., None] + mix.log_pi).reshape(B, M * K)
            means = mix.means.reshape(B, M * K, D)[..., o]
            covs = mix.covariances.reshape(B, M * K, D, D)[..., o[:, None], o]
            bl = beta * (log_gaussian(X[..., o], means, cholesky(covs)) + lw[:, None, :])
            est.log_q = bl - logsumexp(bl, axis=-1, keepdims=True)
            return est
        ref.e_step = e_step
    elif name == "task-only-idgmm":
        def build(s_w, s_m, s_v, T, n_dofs, goals=None):
            idg = orig_b(s_w, s_m, s_v, T, n_dofs, goals)
            return mx.IDGMM(np.zeros(1), idg.means[:, :1, 1:], idg.variances[:, :1, 1:],
                            idg.obs_idx[1:])
        tm.build_idgmm = build
    elif name == "decompose":
        decompose()
        return
    elif name == "gating":
        gating()
        return
    elif name == "floor":
        own_floor()
        return
    elif name == "gating-neighbourhood":
        gating_neighbourhood()
        return
    else:
        raise SystemExit(f"unknown variant {name}")
    mx._DAEMKernel = _ReferenceKernel
    try:
        print(f"\n### {name} (interp / extrap / own-T, mm)\n")
        print("| config | " + " | ".join(FAMILIES) + " |\n|---|" + "---|" * len(FAMILIES))
        for kw in CONFIGS:
            print(f"| {kw or 'defaults'} | " + " | ".join(_row(kw)) + " |", flush=True)
    finally:
        ref.m_step, ref.e_step, tm.build_idgmm, mx._DAEMKernel = orig_m, orig_e, orig_b, orig_k


def decompose(configs=(dict(), dict(projection=True))) -> None:
    """Own-T error with all components vs. with the demo's own components only (y DOF)."""
    print("\n### own-T decomposition\n")
    print("| config | family | T_o | other-demo weight | own-T error, all (mm) | own components only (mm) |")
    print("|---|---|---|---|---|---|")
    for kw in configs:
        for fam in FAMILIES:
            m = TPDMP(**kw).fit(family_demos(fam), np.array(T_DEMO)[:, None])
            w, mu, S = m.mixture_.flat()
            for o, T in enumerate(T_DEMO):
                cw, cmu, cS = condition(w, mu, S, [1], np.full((m.n_dofs_, 1), T))
                B, MK = cw.shape
                K = MK // m.n_demos_
                other = cw.reshape(B, m.n_demos_, K).sum(-1)[1, 1 - o]
                errs = []
                for own_only in (False, True):
                    ww = cw.copy()
                    if own_only:
                        ww.reshape(B, m.n_demos_, K)[:, 1 - o] = 0.0
                        ww /= ww.sum(-1, keepdims=True)
                    t = conditional_terms(np.maximum(ww, 1e-300), cmu, cS, [0], [1])
                    F = gmr(t, np.broadcast_to(m.s_[None, :, None], (B, m.n_steps_, 1)), False)[0]
                    F = F[..., 0].T
                    x, _ = dmp.rollout(F[:-1], F[1:], m.start_, m.goal_, m.duration_, m.times_[1],
                                       m.k, m.d_, m.alpha_s)
                    errs.append(1e3 * abs(x[:, 1].max() - T))
                print(f"| {kw or 'defaults'} | {fam} | {T} | {other:.2f} | {errs[0]:.1f} | {errs[1]:.1f} |",
                      flush=True)


sharpen = mx.sharpen_task  # the library option TPDMP(options={"task_gating": g}), applied to a fitted model


def own_path(m: TPDMP, demos) -> tuple[float, float]:
    """Worst own-T peak error and worst own-T path deviation over the demos (mm)."""
    peak, path = [], []
    for o, T in enumerate(T_DEMO):
        x = m.generate([T])[1]
        peak.append(abs(x[:, 1].max() - T) * 1e3)
        path.append(np.abs(x - demos[o]).max() * 1e3)
    return max(peak), max(path)


def gating(Ks=(6, 10, 15), Ws=(15, 30), gs=(1.0, 0.5, 0.25, 0.1)) -> None:
    """Can sharper demo weighting in T reproduce each demo at its own T (the 2 mm target)?"""
    print("\n### gating: task covariances x g after fitting "
          "(interp / extrap / own-T peak / own-T path, mm)\n")
    print("| K | W | projection | g | " + " | ".join(FAMILIES) + " |\n|---|---|---|---|"
          + "---|" * len(FAMILIES))
    for K in Ks:
        for W in Ws:
            for proj in (False, True):
                fits = {}
                for fam in FAMILIES:
                    d = family_demos(fam)
                    fits[fam] = (d, TPDMP(n_components=K, n_input_components=W,
                                          projection=proj).fit(d, np.array(T_DEMO)[:, None]))
                for g in gs if (K, W) == (Ks[0], Ws[0]) else (1.0, 0.25):
                    cells = []
                    for fam in FAMILIES:
                        d, m = fits[fam]
                        mix0 = m.mixture_
                        m._set_mixture(sharpen(mix0, g))
                        r = evaluate(m)
                        peak, path = own_path(m, d)
                        m._set_mixture(mix0)
                        cells.append(f"{r['interp']:.1f} / {r['extrap']:.1f} / {peak:.1f} / "
                                     f"{path:.1f}{'' if r['monotone'] else ' (NM)'}")
                    print(f"| {K} | {W} | {proj} | {g} | " + " | ".join(cells) + " |", flush=True)


def gating_neighbourhood(ks=(80.0, 100.0, 125.0), alphas=(2.7, 3.0, 3.3),
                         gs=(0.2, 0.25, 0.3)) -> None:
    """``TPDMP(projection=True, options={"task_gating": g})`` around its suggested point (k, alpha_s, g)."""
    print("\n### gating-neighbourhood: projection + task_gating "
          "(interp / extrap / own-T peak / own-T path, mm)\n")
    print("| k | alpha_s | g | " + " | ".join(FAMILIES) + " |\n|---|---|---|"
          + "---|" * len(FAMILIES))
    data = {fam: family_demos(fam) for fam in FAMILIES}
    for k in ks:
        for a in alphas:
            fits = {fam: TPDMP(projection=True, k=k, alpha_s=a).fit(data[fam],
                                                                   np.array(T_DEMO)[:, None])
                    for fam in FAMILIES}
            for g in gs:
                cells = []
                for fam in FAMILIES:
                    m = fits[fam]
                    mix0 = m.mixture_
                    m._set_mixture(sharpen(mix0, g))  # == fitting with options={"task_gating": g}
                    r = evaluate(m)
                    peak, path = own_path(m, data[fam])
                    m._set_mixture(mix0)
                    cells.append(f"{r['interp']:.1f} / {r['extrap']:.1f} / {peak:.1f} / "
                                 f"{path:.1f}{'' if r['monotone'] else ' (NM)'}")
                print(f"| {k} | {a} | {g} | " + " | ".join(cells) + " |", flush=True)


def own_floor(Ks=(6, 8, 10)) -> None:
    """Own-T error of the per-demo GMMs alone (GMR of demo o's (s, F) GMM, rolled out)."""
    print("\n### floor: each demo by its own per-demo GMM alone "
          "(own-T peak T1 / T2, own-T path T1 / T2, mm)\n")
    print("| K | " + " | ".join(FAMILIES) + " |\n|---|" + "---|" * len(FAMILIES))
    for K in Ks:
        cells = []
        for fam in FAMILIES:
            d = family_demos(fam)
            m = TPDMP(n_components=K, iters_per_beta=1).fit(d, np.array(T_DEMO)[:, None])
            w, mu, S = m.demo_gmms_  # (B, M, K, ...)
            peak, path = [], []
            for o, T in enumerate(T_DEMO):
                t = conditional_terms(w[:, o], mu[:, o], S[:, o], [0], [1])
                s = np.broadcast_to(m.s_[None, :, None], (m.n_dofs_, m.n_steps_, 1))
                F = gmr(t, s, False)[0][..., 0].T
                x, _ = dmp.rollout(F[:-1], F[1:], m.starts_[o], m.goals_[o], m.duration_,
                                   m.times_[1], m.k, m.d_, m.alpha_s)
                peak.append(abs(x[:, 1].max() - T) * 1e3)
                path.append(np.abs(x - d[o]).max() * 1e3)
            cells.append(f"{peak[0]:.1f} / {peak[1]:.1f}, {path[0]:.1f} / {path[1]:.1f}")
        print(f"| {K} | " + " | ".join(cells) + " |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variant", action="append",
                    default=None, help="fixed-phi, observed-q, task-only-idgmm, decompose, gating, "
                    "gating-neighbourhood, floor")
    a = ap.parse_args()
    for v in a.variant or ["decompose", "fixed-phi", "observed-q", "task-only-idgmm", "gating",
                             "gating-neighbourhood", "floor"]:
        run_variant(v)


if __name__ == "__main__":
    main()
