"""Temporal alignment of repeated recordings (issue 21 item 2, :mod:`tpdmp.estimators._align`): the warps,
a known time warp undone, the group means, the identity without it, model files."""

from __future__ import annotations

import zipfile

import numpy as np
import pytest

import tpdmp
from default_estimators import IDS, estimators, fit
from tpdmp import TPDMP
from tpdmp.baselines import TPGMM, Linear2S
from tpdmp.datasets.repeated import warp
from tpdmp.estimators._align import (
    BAND,
    align_groups,
    check_align,
    dtw_path,
    group_time_maps,
    smooth_warp,
)

N = 150
U = np.linspace(0.0, 1.0, N)
TASKS = (0.0, 0.5, 1.0)
#: (a, b) of :func:`tpdmp.datasets.repeated.warp` for the 3 recordings of every task value
WARPS = ((0.25, -0.1), (0.0, 0.0), (-0.2, 0.12))


def min_jerk(u: np.ndarray) -> np.ndarray:
    return 10 * u**3 - 15 * u**4 + 6 * u**5


def shape(T: float, u: np.ndarray) -> np.ndarray:
    """2 DOFs at rest at both ends, changing with ``T``."""
    m = min_jerk(u)
    bump, swing = np.sin(np.pi * m) ** 2, np.sin(2 * np.pi * m) * np.sin(np.pi * m)
    return np.column_stack([0.4 * m + (0.1 + 0.2 * T) * bump, -0.3 * m + 0.2 * swing])


def recordings() -> tuple[list[np.ndarray], np.ndarray]:
    demos = [shape(T, warp(U, a, b)) for T in TASKS for a, b in WARPS]
    return demos, np.repeat(TASKS, len(WARPS))


@pytest.mark.parametrize("seed", range(6))
def test_warps_monotone_ends_to_ends(seed):
    rng = np.random.default_rng(seed)
    a, b = rng.uniform(-0.3, 0.3), rng.uniform(-0.15, 0.15)
    X = np.stack([shape(0.3, U), shape(0.3, warp(U, a, b)) + rng.normal(0, 1e-3, (N, 2))])
    maps = group_time_maps(X)
    assert np.all(maps[:, 0] == 0.0) and np.all(maps[:, -1] == 1.0)
    assert np.all(np.diff(maps, axis=1) > 0)
    # the maps average to the identity: m(m^-1(u)) on the grid, with piecewise-linear
    # interpolation of both exact up to rounding
    np.testing.assert_allclose(maps.mean(axis=0), U, rtol=0, atol=1e-12)
    # a raw DTW path runs from (0, 0) to (N - 1, N - 1) inside the band, non-decreasing; its
    # smooth warp strictly increasing
    idx, _ = dtw_path(X[1], X[0])
    w = np.ceil(BAND * N)
    assert np.all(np.diff(idx) >= 0) and np.all(np.abs(idx - np.arange(N)) <= w)
    assert idx[0] <= w and idx[-1] >= N - 1 - w
    phi = smooth_warp(idx)
    assert phi[0] == 0.0 and phi[-1] == 1.0 and np.all(np.diff(phi) > 0)


def test_known_time_warp_is_undone():
    """y = x o w: the maps satisfy c_x = w o c_y, and the re-timed recordings coincide."""
    a, b = 0.3, -0.1
    x, y = shape(0.5, U), shape(0.5, warp(U, a, b))
    maps = group_time_maps(np.stack([x, y]))
    # the time shift to undo is up to max|w - u| = 0.058; the 10-interval monotone cubic
    # fitted by least squares leaves 2.5e-3 (measured); 1e-2 is 1/6 of the shift
    assert np.max(np.abs(warp(U, a, b) - U)) > 0.05
    np.testing.assert_allclose(maps[0], warp(maps[1], a, b), rtol=0, atol=1e-2)
    A, _ = align_groups(np.stack([x, y]), np.array([0, 0]), "dtw")
    raw = np.abs(x - y).max()
    # positions differ by at most the speed max |dx/du| times the time error of 1e-2 (to first
    # order); measured 5.1e-3, a fifteenth of the difference before
    speed = np.abs(np.gradient(x, U, axis=0)).max()
    assert np.abs(A[0] - A[1]).max() <= min(speed * 1e-2, raw / 5)


def test_check_align():
    assert check_align(None) is None and check_align("dtw") == "dtw"
    for bad in ("DTW", "yes", 1, True):
        with pytest.raises(ValueError, match="align"):
            check_align(bad)


@pytest.mark.parametrize("est", estimators(), ids=IDS)
def test_every_estimator_fits_the_retimed_group_means(est):
    demos, T = recordings()
    fit(est, demos, T, align="dtw")
    assert est.align_ == "dtw" and est.time_maps_.shape == (9, N)
    X = np.stack(demos)
    for g in range(3):
        rows = np.flatnonzero(est.groups_ == g)
        retimed = np.stack([np.column_stack([np.interp(est.time_maps_[o], U, X[o, :, k])
                                             for k in range(2)]) for o in rows])
        # noise-free recordings are not smoothed: positions_ is the mean of the re-timed ones
        np.testing.assert_allclose(est.positions_[g], retimed.mean(axis=0), rtol=0,
                                   atol=1e-12)
        # the shapes of one task value are equal: aligned, their spread shrinks
        assert retimed.std(axis=0).max() < 0.2 * X[rows].std(axis=0).max()


def test_align_none_is_the_default_bit_identical():
    demos, T = recordings()
    a, b = fit(TPDMP(), demos, T), fit(TPDMP(), demos, T, align=None)
    assert "align_" not in vars(a) and a.align_ is None and a.time_maps_ is None
    np.testing.assert_array_equal(a.positions_, b.positions_)
    np.testing.assert_array_equal(a.generate(0.25)[1], b.generate(0.25)[1])
    # a refit without alignment forgets the one before
    c = fit(fit(TPDMP(), demos, T, align="dtw"), demos, T)
    assert "align_" not in vars(c) and "time_maps_" not in vars(c)
    np.testing.assert_array_equal(a.generate(0.25)[1], c.generate(0.25)[1])


def test_one_demo_per_task_value_is_unchanged_by_align():
    demos = [shape(T, warp(U, a, b)) for T, (a, b) in zip(TASKS, WARPS, strict=True)]
    a, b = fit(TPDMP(), demos, list(TASKS)), fit(TPDMP(), demos, list(TASKS), align="dtw")
    np.testing.assert_array_equal(a.positions_, b.positions_)
    np.testing.assert_array_equal(b.time_maps_, np.tile(U, (3, 1)))
    np.testing.assert_array_equal(a.generate(0.25)[1], b.generate(0.25)[1])


def test_bad_align_leaves_the_model_unchanged():
    demos, T = recordings()
    est = fit(TPDMP(), demos, T, align="dtw")
    before = est.positions_.copy(), est.time_maps_.copy()
    with pytest.raises(ValueError, match="align"):
        est.fit(demos, T, align="fast")
    np.testing.assert_array_equal(est.positions_, before[0])
    np.testing.assert_array_equal(est.time_maps_, before[1])


@pytest.mark.parametrize("est", [TPDMP(), Linear2S(), TPGMM()], ids=["TPDMP", "Linear2S",
                                                                      "TPGMM"])
def test_saved_aligned_model_is_identical(tmp_path, est):
    demos, T = recordings()
    fit(est, demos, T, align="dtw")
    est.save(tmp_path / "m.npz")
    back = tpdmp.load(tmp_path / "m.npz")
    assert back.align_ == "dtw"
    np.testing.assert_array_equal(back.time_maps_, est.time_maps_)
    np.testing.assert_array_equal(back.generate(0.25)[1], est.generate(0.25)[1])
    # a fit without alignment writes no alignment: its file is as before
    plain = fit(type(est)(), demos, T)
    plain.save(tmp_path / "p.npz")
    with zipfile.ZipFile(tmp_path / "p.npz") as z:
        assert not any("time_maps_" in n for n in z.namelist())
    assert tpdmp.load(tmp_path / "p.npz").align_ is None


def test_step_reproduces_generate_with_alignment():
    demos, T = recordings()
    est = fit(TPDMP(), demos, T, align="dtw")
    t, x = est.generate(0.25)
    state = est.initial_state()
    xs = [state.x]
    for _ in range(len(t) - 1):
        state = est.step(state, np.array([0.25]))
        xs.append(state.x)
    # the same recurrence as generate (tests/test_base.py's tolerance: rounding of one matmul
    # per step, positions of order 1)
    np.testing.assert_allclose(np.array(xs), x, rtol=0, atol=1e-12)
