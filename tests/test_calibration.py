"""The calibrated predictive band (tpdmp.estimators.uncertainty.trajectory_uncertainty,
tpdmp.estimators._calibration)."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import pytest

from tpdmp import TPDMP
from tpdmp.baselines import GPR1S, GPR2S, LWR2S, TPGMM, Linear2S
from tpdmp.core import dmp
from tpdmp.estimators import _calibration as cal
from tpdmp.estimators.uncertainty import forcing_response, forcing_variance_band, trajectory_uncertainty

N = 61
U = np.linspace(0.0, 1.0, N)
MJ = 10 * U**3 - 15 * U**4 + 6 * U**5
BUMP = np.sin(np.pi * MJ) ** 2


class LinearInT:
    """Test estimator: every sample of every DOF least-squares affine in T (start/goal ignored).

    Its leave-one-out errors on a family quadratic in T have a closed form.
    """

    def __init__(self, ridge: float = 0.0) -> None:
        self.ridge = ridge

    def get_params(self) -> dict[str, Any]:
        return {"ridge": self.ridge}

    def fit(self, demos: Any, task_params: Any, times: Any = None, goals: Any = None,
            ) -> LinearInT:
        X = np.array(demos, dtype=float)
        T = np.asarray(task_params, dtype=float)
        A = np.hstack([np.ones((len(T), 1)), T])
        coef = np.linalg.lstsq(A, X.reshape(len(T), -1), rcond=None)[0]
        self.coef_ = coef.reshape((A.shape[1],) + X.shape[1:])
        self.positions_, self.task_params_ = X, T
        self.n_demos_, self.n_dofs_ = X.shape[0], X.shape[2]
        self.times_ = np.linspace(0.0, 1.0, X.shape[1])
        self.duration_ = 1.0
        self.starts_, self.goals_ = X[:, 0].copy(), X[:, -1].copy()
        return self

    def _check_fitted(self) -> None:
        if not hasattr(self, "coef_"):
            raise ValueError("not fitted")

    def generate(self, task_params: Any, start: Any = None, goal: Any = None,
                 duration: Any = None, n_steps: Any = None) -> tuple[np.ndarray, np.ndarray]:
        T = np.atleast_1d(np.asarray(task_params, dtype=float))
        return self.times_, self.coef_[0] + np.tensordot(T, self.coef_[1:], axes=(0, 0))


def quadratic_family(gamma: float, T: float) -> np.ndarray:
    return np.stack([0.1 * MJ + gamma * T**2 * BUMP], axis=1)


def test_leave_one_out_scale_has_its_closed_form_on_a_quadratic_family():
    # demos T = 0, 1/2, 1 of x = gamma T^2 bump: leaving out 0 (or 1) the line through the other
    # two misses by gamma / 2 at distance 1/2, leaving out 1/2 by gamma / 4 at distance 1/2;
    # a = sqrt((1 + 1/4 + 1) / 3) |gamma| bump. The fit on all three is gamma (T - 1/12): its
    # own errors -1/12, 1/6, -1/12 (times gamma bump), RMS sqrt(1/72) |gamma| bump.
    gamma = -0.3
    T = np.array([[0.0], [0.5], [1.0]])
    model = LinearInT().fit([quadratic_family(gamma, t) for t in T[:, 0]], T)
    c = cal.calibration(model)
    assert c.basis == "leave-one-out"
    for j in (0, 1):  # the test estimator ignores the goal: both modes agree
        np.testing.assert_allclose(c.scale[j, :, 0], np.sqrt(0.75) * abs(gamma) * BUMP,
                                   rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(c.residual[j, :, 0], np.sqrt(1 / 72) * abs(gamma) * BUMP,
                                   rtol=1e-10, atol=1e-14)
    np.testing.assert_array_equal(c.noise, 0.0)
    assert c.reach == pytest.approx(0.5, rel=1e-12)  # every demo 1/2 spread from the others
    # d = 1/2 beyond the last demo, growth (1 + 0.5 / 0.5)^2 = 4 (the linear band: 1)
    t, mean, sd_loo = trajectory_uncertainty(model, [1.5], kind="loo")
    expect = np.sqrt((cal.KAPPA * 0.5 * np.sqrt(0.75) * BUMP) ** 2 + BUMP**2 / 72) * abs(gamma)
    np.testing.assert_allclose(sd_loo[:, 0], expect, rtol=1e-10, atol=1e-14)
    _, _, sd = trajectory_uncertainty(model, [1.5])
    expect = np.sqrt((cal.KAPPA * 0.5 * 4 * np.sqrt(0.75) * BUMP) ** 2 + BUMP**2 / 72) * abs(gamma)
    np.testing.assert_allclose(sd[:, 0], expect, rtol=1e-10, atol=1e-14)
    # the truth at 1.5 misses the fitted line by |gamma| (2.25 - 1.5 + 1/12) = 0.833 |gamma|:
    # outside the linear band's +-2 sd = 0.57 |gamma| (a quadratic error beyond its linear
    # growth), inside the growing band's +-2 sd = 1.74 |gamma|
    miss = np.abs(mean - quadratic_family(gamma, 1.5))[:, 0]
    np.testing.assert_allclose(miss, abs(gamma) * (2.25 - 1.5 + 1 / 12) * BUMP, atol=1e-12)
    peak = int(np.argmax(BUMP))
    assert 2 * sd_loo[peak, 0] < miss[peak] < 2 * sd[peak, 0]
    # inside the demonstrated set the two bands are the same computation: bit-identical
    for v in ([0.25], [0.7]):
        np.testing.assert_array_equal(trajectory_uncertainty(model, v)[2],
                                      trajectory_uncertainty(model, v, kind="loo")[2])


def test_two_demos_band_is_the_difference_of_the_demos_per_spread():
    # no estimator fits on one demo: the error of holding the other demo, at distance 1
    T = np.array([[0.2], [0.6]])
    demos = [quadratic_family(1.0, t) for t in T[:, 0]]
    model = LinearInT().fit(demos, T)
    c = cal.calibration(model)
    assert c.basis == "other-demo"
    np.testing.assert_allclose(c.scale[0, :, 0], np.abs(demos[1] - demos[0])[:, 0],
                               rtol=1e-12, atol=1e-15)
    assert c.reach == pytest.approx(1.0, rel=1e-12)
    # half a spread beyond the last demo: growth (1 + 0.5 / 1)^2 = 2.25 (the linear band: 1)
    for kind, g in (("loo", 1.0), ("calibrated", 2.25)):
        _, _, sd = trajectory_uncertainty(model, [0.8], kind=kind)
        np.testing.assert_allclose(sd[:, 0], cal.KAPPA * 0.5 * g * c.scale[0, :, 0], rtol=1e-9,
                                   atol=1e-15)


def test_band_covers_random_linear_families_at_the_stated_rate():
    # Monte Carlo over 40 seeded families linear in T whose demos carry an independent random
    # amplitude error each (sd 1 cm on bumps of up to ~10 cm): Linear2S, 5 demos, 10 random
    # tasks from half a range below to half a range above. Target of issue 18: 80-99 % of the
    # (sample, DOF) of the true motion inside +-2 sd, inside and outside the demonstrated range.
    # The two fractions are means over ~200 tasks of 40 families (standard error ~1 %).
    rng = np.random.default_rng(0)
    cover: dict[bool, list[float]] = {True: [], False: []}
    for _ in range(40):
        c = rng.normal(0.0, 0.05, 2)
        T = np.sort(rng.uniform(0.0, 1.0, 5))[:, None]
        T = (T - T.min()) / (T.max() - T.min())

        def truth(v: float, c: np.ndarray = c) -> np.ndarray:
            return np.stack([0.3 * MJ + c[0] * v * BUMP, 0.2 * MJ + c[1] * v * BUMP], 1)

        demos = [truth(T[o, 0]) + rng.normal(0.0, 0.01, 2) * BUMP[:, None] for o in range(5)]
        m = Linear2S(n_basis=15).fit(demos, T)
        for v in rng.uniform(-0.5, 1.5, 10):
            x = truth(v)
            _, mean, sd = trajectory_uncertainty(m, [v], start=x[0], goal=x[-1])
            inside = bool(0.0 <= v <= 1.0)
            cover[inside].append(float(np.mean(np.abs(mean - x)[1:-1] <= 2 * sd[1:-1])))
    for inside in (True, False):
        assert 0.80 <= np.mean(cover[inside]) <= 0.99, (inside, np.mean(cover[inside]))


def test_growing_band_covers_a_quadratic_family_where_the_linear_band_does_not():
    # Monte Carlo over 10 seeded families quadratic in T (x = c v + q v^2 on a bump per DOF,
    # c, q ~ N(0, 0.05)), 4 noise-free demos spanning [0, 1], the default TPDMP, 10 random tasks
    # in [-0.5, 1.5]. Outside the demonstrated range the error is quadratic in the distance:
    # the linear band (kind='loo') holds ~48 % of the (sample, DOF) there, the growing band
    # ~96 %; the target of issue 18 is 80-99 %. Inside the two are the same band. The means are
    # over ~50 tasks per side (a task's coverage is mostly 0 or 1: standard error <= 7 %).
    rng = np.random.default_rng(0)
    cover: dict[tuple[str, bool], list[float]] = {}
    for _ in range(10):
        c, q = rng.normal(0.0, 0.05, 2), rng.normal(0.0, 0.05, 2)
        T = np.sort(rng.uniform(0.0, 1.0, 4))[:, None]
        T = (T - T.min()) / (T.max() - T.min())

        def truth(v: float, c: np.ndarray = c, q: np.ndarray = q) -> np.ndarray:
            return np.stack([0.3 * MJ + (c[0] * v + q[0] * v**2) * BUMP,
                             0.2 * MJ + (c[1] * v + q[1] * v**2) * BUMP], 1)

        m = TPDMP().fit([truth(T[o, 0]) for o in range(4)], T)
        for v in rng.uniform(-0.5, 1.5, 10):
            x = truth(v)
            for kind in ("calibrated", "loo"):
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    _, mean, sd = trajectory_uncertainty(m, [v], start=x[0], goal=x[-1],
                                                         kind=kind)
                inside = bool(0.0 <= v <= 1.0)
                cover.setdefault((kind, inside), []).append(
                    float(np.mean(np.abs(mean - x)[1:-1] <= 2 * sd[1:-1])))
    rate = {k: float(np.mean(v)) for k, v in cover.items()}
    assert rate["calibrated", True] == rate["loo", True] and rate["loo", True] >= 0.80, rate
    assert 0.80 <= rate["calibrated", False] <= 0.99, rate
    assert rate["loo", False] < 0.70, rate  # the linear band under-covers outside


def synthetic(n_demos: int = 3, goal_curve: float = 0.0) -> tuple[list[np.ndarray], np.ndarray]:
    T = np.linspace(0.1, 0.3, n_demos)[:, None]
    demos = [np.stack([(0.4 + goal_curve * t**2) * MJ + t * BUMP, 0.2 * MJ + t**2 * 3 * BUMP], 1)
             for t in T[:, 0]]
    return demos, T


def test_sd_is_zero_at_the_demos_own_task_values():
    demos, T = synthetic(4)
    m = TPDMP().fit(demos, T)
    tol = m.reproduction_tol * np.ptp(m.positions_, axis=(0, 1))
    for o in range(m.n_demos_):
        _, _, sd = trajectory_uncertainty(m, T[o], start=m.starts_[o], goal=m.goals_[o])
        assert np.all(sd.max(axis=0) <= tol)
    _, _, sd_mid = trajectory_uncertainty(m, [0.5 * (T[0, 0] + T[1, 0])])
    assert sd_mid.max() > 10 * sd.max()  # and not merely small everywhere


def test_gmr_band_is_bit_identical_under_its_new_name():
    demos, T = synthetic(3)
    m = TPDMP(n_components=3, n_input_components=4).fit(demos, T)
    for corr in ("independent", "full"):
        for v in ([0.2], [0.45]):
            # the computation trajectory_uncertainty made before the calibrated band
            t, mean = m.generate(v)
            s = dmp.phase(t, m.duration_, m.alpha_s)
            _, var = m.predict_forcing(s, v, return_cov=True)
            J = forcing_response(t.shape[0], m.duration_, float(t[1] - t[0]), m.k, m.d_,
                                 m.alpha_s, m.gating, m._terminal_active())
            var = np.maximum(np.asarray(var, dtype=float), 0.0)
            ref = np.sqrt((J * J) @ var) if corr == "independent" else np.abs(J @ np.sqrt(var))
            for out in (forcing_variance_band(m, v, correlation=corr),
                        trajectory_uncertainty(m, v, correlation=corr, kind="gmr")):
                np.testing.assert_array_equal(out[0], t)
                np.testing.assert_array_equal(out[1], mean)
                np.testing.assert_array_equal(out[2], ref)


ESTIMATORS = {
    "TPDMP": lambda: TPDMP(n_components=3, n_input_components=4),
    "Linear2S": lambda: Linear2S(n_basis=10),
    "LWR2S": lambda: LWR2S(n_basis=10),
    "GPR1S": lambda: GPR1S(max_fit_points=100, n_restarts=0),
    "GPR2S": lambda: GPR2S(n_basis=10, n_restarts=0),
    "TPGMM": lambda: TPGMM(n_components=3),
}


@pytest.mark.parametrize("name", list(ESTIMATORS))
def test_every_estimator_gets_a_band_growing_with_the_distance(name):
    demos, T = synthetic(3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = ESTIMATORS[name]().fit(demos, T)
    near, far = [0.35], [0.5]  # 1/4 and 1 spread beyond the last demo
    t, mean, sd_near = trajectory_uncertainty(m, near)
    _, x = m.generate(near)
    np.testing.assert_array_equal(mean, x)
    assert sd_near.shape == x.shape and np.all(np.isfinite(sd_near)) and np.all(sd_near >= 0)
    _, _, sd_far = trajectory_uncertainty(m, far)
    c = cal.calibration(m)
    assert c.basis == "leave-one-out" and np.all(c.scale >= 0) and c.scale.max() > 0
    assert c.reach == pytest.approx(0.5, rel=1e-12)  # demos 0.1, 0.2, 0.3: 1/2 spread apart
    # sd^2 = (kappa a d g)^2 + r^2 + nu^2 with d = 0.25 and 1, g = (1 + d / 0.5)^2 = 2.25 and 9
    # (the goal left to the model; linear band kind='loo': g = 1): the difference is
    # kappa^2 a^2 ((1 g_far)^2 - (0.25 g_near)^2); rounding of squares of numbers <= max sd^2
    for kind, g_near, g_far in (("calibrated", 2.25, 9.0), ("loo", 1.0, 1.0)):
        sd_n = trajectory_uncertainty(m, near, kind=kind)[2]
        sd_f = trajectory_uncertainty(m, far, kind=kind)[2]
        np.testing.assert_allclose(sd_f**2 - sd_n**2, cal.KAPPA**2 * c.scale[1] ** 2
                                   * (g_far**2 - (0.25 * g_near) ** 2), rtol=1e-9,
                                   atol=1e-12 * sd_f.max() ** 2)
        assert np.all(sd_f >= sd_n)
    np.testing.assert_array_equal(sd_far, trajectory_uncertainty(m, far, kind="calibrated")[2])


def test_the_learned_goal_error_is_part_of_the_band_without_a_goal():
    demos, T = synthetic(3, goal_curve=2.0)  # goals 0.42, 0.48, 0.58: quadratic in T
    m = TPDMP(n_components=3, n_input_components=4).fit(demos, T, goal_as_task_param=True)
    far = [0.5]
    _, _, sd_free = trajectory_uncertainty(m, far)
    _, x = m.generate(far)
    _, _, sd_given = trajectory_uncertainty(m, far, goal=x[-1])
    # with the goal given the end is pinned (terminal correction); left to the model, its
    # leave-one-out goal error is there: the line through two of the three goals misses the
    # third by 0.02 (the middle one) or 0.04 (an end), at distance 1/2 spread: a(end) is the
    # RMS of 0.04, 0.08, 0.08 and far is 1 spread out, growth (1 + 1 / 0.5)^2 = 9:
    # sd(end) = KAPPA * 1 * 9 * RMS (the goal model, a linear prior plus a mixture on its
    # residual, is exact through 2 or 3 goals; 1e-6 covers the mixture's eps-regularized
    # residual)
    assert sd_given[-1, 0] <= 1e-9
    np.testing.assert_allclose(sd_free[-1, 0],
                               cal.KAPPA * 9 * np.sqrt((0.04**2 + 2 * 0.08**2) / 3), rtol=1e-6)


def test_calibration_is_cached_once_per_fitted_model():
    demos, T = synthetic(3)
    m = Linear2S(n_basis=10).fit(demos, T)
    trajectory_uncertainty(m, [0.4])
    first = m._band_calibration[1]
    trajectory_uncertainty(m, [0.45])
    assert m._band_calibration[1] is first
    m.set_params(n_basis=8)  # another model from the next generate on: recomputed
    trajectory_uncertainty(m, [0.45])
    assert m._band_calibration[1] is not first
    m.fit(demos, T)
    assert "_band_calibration" not in m.__dict__ or m._band_calibration[1] is not first


def test_bad_input_is_refused_and_leaves_the_model_unchanged():
    demos, T = synthetic(3)
    m = Linear2S(n_basis=10).fit(demos, T)
    before = dict(m.__dict__)
    with pytest.raises(ValueError, match="kind"):
        trajectory_uncertainty(m, [0.2], kind="bayes")
    with pytest.raises(ValueError, match="correlation applies to kind='gmr'"):
        trajectory_uncertainty(m, [0.2], correlation="full")
    with pytest.raises(ValueError, match="task_params"):
        trajectory_uncertainty(m, [[0.2], [0.3]])
    with pytest.raises(ValueError, match="model must be a tpdmp estimator"):
        trajectory_uncertainty(object(), [0.2])
    with pytest.raises(ValueError, match="not fitted"):
        trajectory_uncertainty(Linear2S(), [0.2])
    assert m.__dict__.keys() == before.keys()
    assert all(m.__dict__[k] is v for k, v in before.items())


@pytest.mark.parametrize("name", ["TPDMP", "Linear2S", "TPGMM"])
def test_a_loaded_model_gives_the_same_band(name, tmp_path):
    # the calibration is not saved: the loaded model refits on the same saved data, so the
    # same operations on the same inputs give the same band, bit for bit
    from tpdmp import load

    demos, T = synthetic(3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = ESTIMATORS[name]().fit(demos, T)
    _, _, sd = trajectory_uncertainty(m, [0.45])
    m.save(tmp_path / "m.npz")
    _, _, sd_loaded = trajectory_uncertainty(load(tmp_path / "m.npz"), [0.45])
    np.testing.assert_array_equal(sd_loaded, sd)
