"""The choice of K and W from the data (:mod:`tpdmp.estimators._components`)."""

import numpy as np

from tpdmp.core.gmm import fit_em
from tpdmp.estimators import _components as comp

EM = {"init": "time", "tol": 1e-6, "max_iter": 200, "random_state": 0}


def test_input_components_follow_the_papers_ratio_within_bounds():
    assert comp.input_components(6, 200) == 15  # the obstacle task's 6 / 15
    assert comp.input_components(2, 200) == 10  # at least 10
    assert comp.input_components(8, 200) == 20
    assert comp.input_components(32, 50) == 50  # at most the samples per demo


def test_k_candidates_respect_budget_and_samples():
    assert comp.k_candidates(2, 200) == [2, 3, 4, 6, 8, 12, 16, 24]  # 48 // 2
    assert comp.k_candidates(6, 200) == [2, 3, 4, 6, 8]
    assert comp.k_candidates(2, 40) == [2, 3, 4, 6, 8]  # n // 4 = 10
    assert comp.k_candidates(2, 4) == [2]  # nothing fits: the smallest rung


def test_demo_samples_layout():
    s = np.linspace(1.0, 0.1, 5)
    R = np.arange(2 * 5 * 3, dtype=float).reshape(2, 5, 3)
    X = comp.demo_samples(s, R)
    assert X.shape == (3, 2, 5, 2)
    assert np.all(X[..., 0] == s)
    assert X[2, 1, 4, 1] == R[1, 4, 2]


def _ripple():
    s = np.exp(-np.linspace(0.0, 4.0, 40))
    R = np.stack([np.sin(6 * s) * a for a in (1.0, 1.5)])[:, :, None]  # (2, 40, 1)
    return s, R, comp.demo_samples(s, R)


def test_smallest_sufficient_stops_at_the_first_k_within_the_limit():
    s, _, X = _ripple()
    one = np.ones(1)
    fit = comp.smallest_sufficient_gmms(s, X, 1e-6, EM, one, np.full(1, 1e9), lambda d: d)
    assert fit.means.shape[-2] == comp.k_candidates(2, 40)[0]


def test_smallest_sufficient_falls_back_to_the_closest_fit():
    s, _, X = _ripple()
    one = np.ones(1)
    ks = comp.k_candidates(2, 40)
    misfit = [comp.rollout_misfit(fit_em(X, K, 1e-6, **EM), s, X, one, one, lambda d: d)
              for K in ks]
    assert misfit[-1] < misfit[0]  # more components fit the ripple better
    fit = comp.smallest_sufficient_gmms(s, X, 1e-6, EM, one, np.full(1, 1e-30), lambda d: d)
    assert fit.means.shape[-2] == ks[int(np.argmin(misfit))]


def test_smallest_sufficient_is_the_first_k_whose_misfit_is_within_the_limit():
    """Against the ladder computed K by K: the first K with misfit <= limit, for every limit that
    selects a different rung (a limit of 1e9 would accept any K)."""
    s, _, X = _ripple()
    one = np.ones(1)
    ks = comp.k_candidates(2, 40)
    misfit = np.array([comp.rollout_misfit(fit_em(X, K, 1e-6, **EM), s, X, one, one,
                                           lambda d: d) for K in ks])
    chosen = set()
    # each rung that fits better than every smaller one is the answer for a limit just above it
    firsts = [i for i in range(len(ks)) if misfit[i] < misfit[:i].min(initial=np.inf)]
    for limit in 1.01 * misfit[firsts]:
        expect = ks[int(np.argmax(misfit <= limit))]
        fit = comp.smallest_sufficient_gmms(s, X, 1e-6, EM, one, np.full(1, limit), lambda d: d)
        assert fit.means.shape[-2] == expect
        chosen.add(expect)
    assert len(chosen) >= 3  # the limits did select different rungs
