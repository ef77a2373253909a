"""Noisy demonstrations (issue 7, item 2): sensor noise is smoothed away before the forcing
targets, by every DMP estimator, and noise-free recordings are used exactly as they are."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from tpdmp import TPDMP, load
from tpdmp.baselines import Linear2S
from tpdmp.core import dmp
from tpdmp.datasets.families import FAMILY_NAMES, evaluate, get_family, summarize
from tpdmp.experiments.obstacle import obstacle_demos


def _smooth_signal(n: int) -> np.ndarray:
    u = np.linspace(0.0, 1.0, n)
    m = 10 * u**3 - 15 * u**4 + 6 * u**5
    return np.stack([0.4 * m, 0.1 * np.sin(np.pi * m) ** 2], axis=1)


def test_noise_estimate_recovers_white_noise_and_is_tiny_without():
    x = _smooth_signal(401)
    sigma = np.array([1e-3, 3e-4])
    noisy = x + np.random.default_rng(0).normal(size=x.shape) * sigma
    np.testing.assert_allclose(dmp.noise_std(noisy), sigma, rtol=0.15)
    assert np.all(dmp.noise_std(x) < 1e-3 * dmp.NOISE_THRESHOLD * np.ptp(x, axis=0))


def test_auto_smooths_exactly_the_dofs_whose_noise_exceeds_the_threshold():
    """Noise at 3x NOISE_THRESHOLD of the range is smoothed, at 0.3x it is left alone (the
    estimate is within 15 %, test above), per DOF."""
    x = _smooth_signal(401)
    span = np.ptp(x, axis=0)
    sigma = np.array([3.0, 0.3]) * dmp.NOISE_THRESHOLD * span
    rng = np.random.default_rng(1)
    X = np.stack([x + rng.normal(size=x.shape) * sigma for _ in range(2)])
    Y, est, applied = dmp.smooth_demos(X, 1.0 / 400)
    assert applied.tolist() == [True, False]
    assert np.array_equal(Y[..., 1], X[..., 1]) and not np.array_equal(Y[..., 0], X[..., 0])
    np.testing.assert_allclose(est, sigma, rtol=0.15)

@pytest.mark.parametrize("name", [n for n in FAMILY_NAMES if get_family(n).noise_std == 0])
def test_noise_free_recordings_are_used_unchanged(name):
    """Resampled (unequal durations) and linearly up-sampled demos included: bit for bit."""
    fam = get_family(name)
    t, X, _ = dmp.resample_demos(fam.demos, fam.times)
    Y, _, applied = dmp.smooth_demos(X, float(t[1] - t[0]))
    assert not applied.any()
    assert np.array_equal(X, Y)


def test_obstacle_demos_are_used_unchanged():
    X = np.stack(obstacle_demos("shape"))
    Y, _, applied = dmp.smooth_demos(X, 1.0 / (X.shape[1] - 1))
    assert not applied.any() and np.array_equal(X, Y)


@pytest.mark.parametrize("name", ["box2d", "slide1"])
def test_smoothed_noisy_demos_are_near_the_noise_free_ones_and_at_rest(name):
    fam = get_family(name)
    t, X, _ = dmp.resample_demos(fam.demos, fam.times)
    _, C, _ = dmp.resample_demos(fam.clean_demos, fam.times)
    dt = float(t[1] - t[0])
    Y, sigma, applied = dmp.smooth_demos(X, dt)
    assert applied.all()
    np.testing.assert_allclose(sigma, fam.noise_std, rtol=0.25)
    err = np.abs(Y - C).max(axis=(0, 1))
    np.testing.assert_array_less(err, fam.own_tolerance)
    assert np.all(err < 0.4 * np.abs(X - C).max(axis=(0, 1)))  # the noise is mostly gone
    ends = [np.abs(dmp.derivatives(Z, dt)[0][:, [0, -1]]).max(axis=(0, 1)) for Z in (Y, X)]
    speed = np.ptp(C, axis=(0, 1)) / fam.duration  # what the forcing targets see at the ends:
    np.testing.assert_array_less(ends[0], 0.01 * speed)  # at rest, smoothed
    np.testing.assert_array_less(0.1 * speed, ends[1])  # far from it, raw


@pytest.fixture(scope="module")
def slide1_fits():
    fam = get_family("slide1")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return {
            (cls.__name__, sm): cls(smoothing=sm).fit(fam.demos, fam.task, fam.times,
                                                     goal_as_task_param=True)
            for cls in (TPDMP, Linear2S) for sm in ("auto", None)
        }


@pytest.mark.parametrize("cls", ["TPDMP", "Linear2S"])
def test_noisy_demos_reproduced_near_the_noise_free_ones(slide1_fits, cls):
    """The default reproduces the noise-free demos within max(1 mm, 0.5 % range) (Linear2S is
    limited by its own fit, not the noise), both end at rest and extrapolate better than
    without the smoothing (1 mm noise, 3 demos)."""
    fam = get_family("slide1")
    s = summarize(evaluate(slide1_fits[cls, "auto"], fam), fam)
    raw = summarize(evaluate(slide1_fits[cls, None], fam), fam)
    tol = float(fam.own_tolerance.min())
    if cls == "TPDMP":
        assert s["own_ok"] == 1.0 and s["own_clean"] <= tol
        # against the recording the error is about the largest noise sample, a few sigma
        assert s["own"] < 6 * fam.noise_std
    assert raw["own_clean"] > max(5 * s["own_clean"], 2 * tol)
    slow = 0.01 * float(fam.dof_ranges[0]) / fam.duration
    assert s["end_vel"] < slow
    if cls == "Linear2S":  # (TPDMP's terminal correction stops it at tau even without smoothing)
        assert raw["end_vel"] > slow
    assert s["extrap"] < raw["extrap"]


def test_smoothed_model_saves_and_loads_to_the_same_motion(slide1_fits, tmp_path):
    m = slide1_fits["Linear2S", "auto"]
    assert m.smoothed_dofs_.all()
    m.save(tmp_path / "m.npz")
    m2 = load(tmp_path / "m.npz")
    np.testing.assert_allclose(m2.generate([0.35])[1], m.generate([0.35])[1], rtol=0, atol=1e-12)
    # what fit found about the recordings survives the file
    np.testing.assert_array_equal(m2.noise_std_, m.noise_std_)
    np.testing.assert_array_equal(m2.smoothed_dofs_, m.smoothed_dofs_)
    assert m2.smoothed_dofs_.dtype == bool


def test_smoothing_changes_nothing_without_noise():
    fam = get_family("via3d")
    a = Linear2S().fit(fam.demos, fam.task, fam.times)
    b = Linear2S(smoothing=None).fit(fam.demos, fam.task, fam.times)
    assert not a.smoothed_dofs_.any()
    assert np.array_equal(a.forcing_targets_, b.forcing_targets_)
    assert np.array_equal(a.generate([0.3])[1], b.generate([0.3])[1])


def test_unknown_smoothing_raises_and_leaves_the_model_unfitted():
    fam = get_family("via3d")
    m = TPDMP(smoothing="spline")
    with pytest.raises(ValueError, match="smoothing"):
        m.fit(fam.demos, fam.task, fam.times)
    assert not hasattr(m, "forcing_targets_")
