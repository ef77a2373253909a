"""Extrapolation beyond the demonstrated box (issue 7, item 3): ``extrapolation='auto'``.

The default keeps the model's own (linear-trend) extrapolation where leaving an extreme demo out
says the trend predicts it, and holds the motion of the nearest demonstrated task where the task
changes non-monotonically with ``T``; the choice is per DOF.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from tpdmp import PAPER_MODEL, TPDMP, load
from tpdmp.datasets.families import minimum_jerk
from tpdmp.forcing import _prior

#: 1-D task values of the synthetic two-DOF family (unequally spaced on purpose)
T_DEMO = np.array([1.0, 1.3, 1.7, 2.0])
T_LO, T_HI = 0.5, 2.5  # 50 % of the range beyond each end


def _two_dof(T: float, n: int = 80) -> np.ndarray:
    """DOF 0: a bump whose height is linear in T; DOF 1: a ripple whose frequency is T."""
    m = minimum_jerk(np.linspace(0.0, 1.0, n))
    b = np.sin(np.pi * m) ** 2
    return np.stack([0.4 * m + 0.1 * T * b,
                     0.3 * m + 0.04 * np.sin(2 * np.pi * T * m) * np.sin(np.pi * m)], axis=1)


@pytest.fixture(scope="module")
def demos():
    return [_two_dof(T) for T in T_DEMO]


@pytest.fixture(scope="module")
def auto(demos):
    return TPDMP().fit(demos, T_DEMO[:, None])


@pytest.fixture(scope="module")
def trend(demos):
    return TPDMP(extrapolation=1.0).fit(demos, T_DEMO[:, None])


@pytest.fixture(scope="module")
def held(demos):
    return TPDMP(extrapolation=0.0).fit(demos, T_DEMO[:, None])


@pytest.fixture(scope="module")
def half(demos):
    return TPDMP(extrapolation=0.5).fit(demos, T_DEMO[:, None])


# -- the pure functions -------------------------------------------------------------------------
def test_blend_one_rule_for_arrays_and_floats():
    rng = np.random.default_rng(3)
    V, Vc = rng.normal(size=(2, 5, 3))
    lam = np.array([0.25, 1.0, 0.0])
    out = _prior.blend(V, Vc, lam, lam == 1.0)
    np.testing.assert_array_equal(out[:, 1], V[:, 1])  # lambda = 1: exactly the own value
    np.testing.assert_array_equal(out[:, 2], Vc[:, 2])  # lambda = 0: the box point's value
    np.testing.assert_allclose(out[:, 0], 0.75 * Vc[:, 0] + 0.25 * V[:, 0], rtol=1e-14)
    # the step path's Python floats (nested and flat lists) give the same bits
    assert _prior.blend(V.tolist(), Vc.tolist(), lam.tolist(), (lam == 1).tolist()) == out.tolist()
    assert _prior.blend(V[0].tolist(), Vc[0].tolist(), lam.tolist(),
                        (lam == 1).tolist()) == out[0].tolist()


def test_extrapolated_evaluates_box_points_of_outside_rows_only():
    Z = np.array([[0.5, 0.0], [2.0, 0.0], [-1.0, 3.0], [1.0, 1.0]])
    box = (np.zeros(2), np.ones(2))
    calls = []

    def at(rows, Zr):  # a value (r, 2) that identifies the point it was evaluated at
        calls.append((rows, Zr.copy()))
        return (Zr @ np.array([[1.0, 2.0], [10.0, 20.0]]),)

    lam = np.array([0.5, 0.0])
    (out,) = _prior.extrapolated(at, Z, box, lam, lam == 1.0)
    assert len(calls) == 2 and isinstance(calls[0][0], slice)
    np.testing.assert_array_equal(calls[1][0], [1, 2])
    np.testing.assert_array_equal(calls[1][1], [[1.0, 0.0], [0.0, 1.0]])  # nearest box points
    own, held_ = at(slice(None), Z)[0], at(None, np.clip(Z, 0.0, 1.0))[0]
    np.testing.assert_array_equal(out[[0, 3]], own[[0, 3]])  # inside: unchanged
    np.testing.assert_allclose(out[1:3, 0], 0.5 * (own[1:3, 0] + held_[1:3, 0]), rtol=1e-14)
    np.testing.assert_array_equal(out[1:3, 1], held_[1:3, 1])
    calls.clear()
    _prior.extrapolated(at, Z, box, np.ones(2), np.ones(2, bool))  # every lambda = 1
    assert len(calls) == 1


def test_fit_prior_leaves_no_residual_on_linear_data():
    rng = np.random.default_rng(5)
    T = np.array([[1.0, 5.0], [2.0, 4.0], [4.0, 9.0], [3.0, 6.0]])
    a, b = rng.normal(size=(30, 2)), rng.normal(size=(2, 30, 2))  # F_o = a + T_o b
    F = a + np.einsum("md,dnb->mnb", T, b)
    goals = np.array([0.2, -1.0]) + T @ np.array([[1.0, 0.5], [-2.0, 0.1]])
    p = _prior.fit_prior(T, F, goals, linear=True, standardize=True)
    np.testing.assert_allclose(p.Z.mean(axis=0), 0.0, atol=1e-14)
    np.testing.assert_allclose(p.Z.std(axis=0), 1.0, rtol=1e-14)
    np.testing.assert_allclose(p.forcing_scale, F.reshape(-1, 2).std(axis=0), rtol=1e-14)
    np.testing.assert_allclose(p.residual, 0.0, atol=1e-12)
    np.testing.assert_allclose(p.goal_residual, 0.0, atol=1e-12)
    # the slopes in z units: b times the task parameters' spread
    np.testing.assert_allclose(p.coef[1:], b * T.std(axis=0)[:, None, None], rtol=1e-10)
    raw = _prior.fit_prior(T, F, None, linear=False, standardize=False)
    np.testing.assert_array_equal(raw.Z, T)
    np.testing.assert_array_equal(raw.residual, F)
    assert raw.goal_residual is None and not raw.coef.any()


def test_extrapolation_weights_keep_a_linear_trend_and_hold_a_saturation():
    T = np.array([[0.0], [1.0], [2.0], [3.0]])
    u = np.linspace(0.0, 1.0, 25)[:, None]
    F = np.stack([np.hstack([u * t, np.sin(3 * u) * np.clip(t, 1.0, 2.0)]) for t in T[:, 0]])

    def deviation(dF, dg):  # a linear map of the errors, as the DMP rollout
        return np.cumsum(dF, axis=0) + dg

    lam = _prior.extrapolation_weights(T, F, None, deviation, np.full(2, 1e-12))
    np.testing.assert_array_equal(lam, [1.0, 0.0])
    # two demos: nobody outside the others' box with a trend -> the model's own extrapolation
    np.testing.assert_array_equal(
        _prior.extrapolation_weights(T[:2], F[:2], None, deviation, np.full(2, 1e-12)), [1, 1])


def test_shrink_factor_is_the_least_squares_blend():
    rng = np.random.default_rng(0)
    x_held, x_trend = rng.normal(size=(2, 3, 50, 4))
    x_trend[..., 1] = 0.3 * x_held[..., 1]  # both rules err the same way: trend less (lam = 1)
    x_trend[..., 2] = -x_held[..., 2]  # opposite errors of equal size: the midpoint
    lam = _prior.shrink_factor(x_trend, x_held, np.zeros(4))
    for b in range(4):
        def sse(g, b=b):
            return np.sum((x_held[..., b] + g * (x_trend[..., b] - x_held[..., b])) ** 2)
        best = minimize_scalar(sse, bounds=(0.0, 1.0), method="bounded",
                               options={"xatol": 1e-10})
        assert abs(lam[b] - best.x) <= 1e-6
    assert lam[1] == 1.0
    assert lam[2] == pytest.approx(0.5, abs=1e-12)


def test_shrink_factor_without_evidence_keeps_the_trend():
    x = np.random.default_rng(1).normal(size=(2, 40, 3))
    lam = _prior.shrink_factor(x + 1e-12, x, np.full(3, 1e-9))
    np.testing.assert_array_equal(lam, 1.0)
    assert _prior.shrink_factor(x[:0], x[:0], np.zeros(3)).tolist() == [1.0, 1.0, 1.0]


def test_leave_one_out_on_linear_data_the_trend_is_exact():
    """F linear in z: the trend predicts the held-out end demos exactly, holding does not;
    interior demos carry no evidence and are skipped."""
    rng = np.random.default_rng(2)
    a, b = rng.normal(size=(2, 30, 2))
    z = np.array([-1.2, -0.3, 0.4, 1.1])
    F = a + z[:, None, None] * b
    g = 0.5 + 2.0 * z[:, None] * np.array([1.0, -1.0])
    used, e_trend, e_held = _prior.leave_one_out_extrapolation(z[:, None], F, g)
    assert used == [0, 3]
    np.testing.assert_allclose(e_trend, 0.0, atol=1e-12)
    # held at the nearest remaining demo: the error is the slope times the gap
    np.testing.assert_allclose(e_held[0, 1:], b * (z[1] - z[0]), atol=1e-12)
    np.testing.assert_allclose(e_held[1, 0], g[2] - g[3], atol=1e-12)


@pytest.mark.parametrize("Z", [np.array([[0.0], [1.0]]),
                               np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])])
def test_leave_one_out_has_no_evidence_from_two_demos_or_grid_corners(Z):
    F = np.random.default_rng(3).normal(size=(Z.shape[0], 10, 1))
    used, e_trend, e_held = _prior.leave_one_out_extrapolation(Z, F)
    assert used == [] and e_trend.shape == e_held.shape == (0, 11, 1)


# -- the model ----------------------------------------------------------------------------------
def test_auto_keeps_the_linear_trend_and_holds_the_ripple(auto):
    assert auto.extrapolation_weight_[0] == 1.0
    assert auto.extrapolation_weight_[1] == 0.0


def test_held_dof_beyond_the_range_is_the_nearest_demo(auto, trend):
    """lambda = 0: the forcing term beyond the range is the one at the end demo (both sides);
    lambda = 1: exactly the model's own extrapolation; inside the range nothing changes."""
    s = auto.s_
    for T_out, T_end in ((T_LO, T_DEMO[0]), (T_HI, T_DEMO[-1]), (2.2, T_DEMO[-1])):
        F = auto.predict_forcing(s, [T_out])
        np.testing.assert_array_equal(F[:, 1], auto.predict_forcing(s, [T_end])[:, 1])
        np.testing.assert_array_equal(F[:, 0], trend.predict_forcing(s, [T_out])[:, 0])
    for T in (1.0, 1.5, 2.0):
        np.testing.assert_array_equal(auto.predict_forcing(s, [T]), trend.predict_forcing(s, [T]))


def test_auto_extrapolates_the_ripple_better_than_the_trend(auto, trend):
    """On the non-monotone DOF the held motion is nearer the truth than the linear trend."""
    err = {}
    for name, m in (("auto", auto), ("trend", trend)):
        err[name] = [np.abs(m.generate([T], start=_two_dof(T)[0], goal=_two_dof(T)[-1])[1]
                            - _two_dof(T))[:, 1].max() for T in (T_LO, 0.75, 2.25, T_HI)]
    assert np.mean(err["auto"]) < 0.8 * np.mean(err["trend"])


def test_fixed_weight_blends_linearly(auto, trend, held, half):
    np.testing.assert_array_equal(held.extrapolation_weight_, [0.0, 0.0])
    s = auto.s_
    for T in ([T_LO], [2.3]):
        mid = 0.5 * (held.predict_forcing(s, T) + trend.predict_forcing(s, T))
        np.testing.assert_allclose(half.predict_forcing(s, T), mid, rtol=0,
                                   atol=1e-12 * np.abs(mid).max())
        mean, var = half.predict_forcing(s, T, return_cov=True)
        np.testing.assert_allclose(mean, half.predict_forcing(s, T), rtol=1e-12, atol=1e-12)
        _, v0 = held.predict_forcing(s, T, return_cov=True)
        _, v1 = trend.predict_forcing(s, T, return_cov=True)
        np.testing.assert_allclose(var, 0.5 * (v0 + v1), rtol=1e-12, atol=0)


def test_step_equals_generate_beyond_the_range(half):
    m = half
    _, x = m.generate([T_HI])
    st = m.initial_state()
    xs = [st.x]
    for _ in range(len(x) - 1):
        st = m.step(st, [T_HI])
        xs.append(st.x)
    np.testing.assert_allclose(np.array(xs), x, rtol=0, atol=1e-9)


def test_learned_goal_is_held_with_its_dof(demos):
    m = TPDMP().fit(demos, T_DEMO[:, None], goal_as_task_param=True)
    g_end = m.predict_goal([T_DEMO[-1]])
    g_out = m.predict_goal([T_HI])
    lam = m.extrapolation_weight_
    assert lam[1] == 0.0
    assert g_out[1] == g_end[1]
    np.testing.assert_allclose(g_out, m.goals_[-1], atol=1e-9)  # every goal is 0.4 / 0.3


def test_weights_do_not_depend_on_units(demos, auto):
    m = TPDMP().fit([d * 1e3 for d in demos], T_DEMO[:, None] * 1e-3)
    np.testing.assert_array_equal(m.extrapolation_weight_, auto.extrapolation_weight_)
    _, x = auto.generate([T_HI])
    _, x2 = m.generate([T_HI * 1e-3])
    np.testing.assert_allclose(x2 * 1e-3, x, rtol=0, atol=1e-9 * np.ptp(x))


def test_saved_model_keeps_the_weights(auto, tmp_path):
    path = tmp_path / "m.npz"
    auto.save(path)
    m = load(path)
    np.testing.assert_array_equal(m.extrapolation_weight_, auto.extrapolation_weight_)
    np.testing.assert_array_equal(m.generate([T_HI])[1], auto.generate([T_HI])[1])


def test_paper_model_extrapolates_on_its_own():
    assert PAPER_MODEL["extrapolation"] == 1.0


@pytest.mark.parametrize("bad", [-0.1, 1.5, "trend", np.nan])
def test_extrapolation_parameter_is_validated(demos, bad):
    with pytest.raises(ValueError, match="extrapolation"):
        TPDMP(extrapolation=bad).fit(demos, T_DEMO[:, None])
