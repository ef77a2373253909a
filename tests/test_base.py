"""Tests of tpdmp.estimators.base.BaseTaskDMP through a tiny oracle subclass.

The oracle's forcing term interpolates the demonstrations' own F_tar: linearly in s within a demo
and linearly in the (single) task parameter between the two demos, so generation at a
demonstrated T reproduces that demo, and the forcing term genuinely depends on T.
"""

from __future__ import annotations

import numpy as np
import pytest

from conftest import OBSTACLE_T, obstacle_demos
from tpdmp.core import dmp
from tpdmp.estimators.base import BaseTaskDMP


class OracleDMP(BaseTaskDMP):
    def _fit_forcing(self):
        T = self.task_params_[:, 0]
        self.order_ = np.argsort(T)[[0, -1]]

    def _demo_forcing(self, o, s):
        F = self.forcing_targets_[o]
        return np.stack([np.interp(s, self.s_[::-1], F[::-1, j]) for j in range(self.n_dofs_)],
                        axis=1)

    def _lam(self, T):
        a, b = self.order_
        Ta, Tb = self.task_params_[a, 0], self.task_params_[b, 0]
        return ((T[:, 0] - Ta) / (Tb - Ta))[:, None]

    def _predict_forcing(self, s, T):
        a, b = self.order_
        lam = self._lam(T)
        return (1 - lam) * self._demo_forcing(a, s) + lam * self._demo_forcing(b, s)


class GoalOracleDMP(OracleDMP):
    """Also learns the goal, linear in T (exercises the per-step goal path)."""

    def _fit_forcing(self):
        super()._fit_forcing()
        self.learns_goal_ = True

    def _predict_goal(self, T):
        a, b = self.order_
        lam = self._lam(T)
        return (1 - lam) * self.goals_[a] + lam * self.goals_[b]


def goal_varying_demos():
    """Obstacle demos whose x goal also depends on T (so a learned goal matters)."""
    t, X = obstacle_demos("shape", OBSTACLE_T)
    X = X.copy()
    X[1, :, 0] *= 1.4
    return t, X


@pytest.fixture
def fitted():
    t, X = obstacle_demos("shape", OBSTACLE_T)
    return OracleDMP().fit(list(X), np.array(OBSTACLE_T)[:, None])


def step_loop(model, T_seq, **init_kw):
    state = model.initial_state(**init_kw)
    xs, xds, ts = [state.x], [state.xd], [state.t]
    for T in T_seq:
        state = model.step(state, T)
        xs.append(state.x)
        xds.append(state.xd)
        ts.append(state.t)
    return np.array(ts), np.array(xs), np.array(xds)


# ----------------------------------------------------------------------------------------------
# Reproduction
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("family", ["prop", "shape"])
def test_oracle_reproduces_demos_through_fit_and_generate(family):
    _, X = obstacle_demos(family, OBSTACLE_T)
    model = OracleDMP().fit(list(X), list(OBSTACLE_T))
    for o, T in enumerate(OBSTACLE_T):
        t, x = model.generate([T])
        err = np.abs(x - X[o]).max(axis=0) / np.ptp(X[o], axis=0)
        assert np.all(err < 1e-3), err
        assert x[:, 1].max() == pytest.approx(T, abs=1e-3 * T)
    # the same numbers through reproduction_errors()
    err = model.reproduction_errors()
    assert err.shape == (2, 2)
    assert np.all(err / np.ptp(X, axis=1) < 1e-3)


def test_preprocess_resamples_to_common_duration():
    """Demos of different lengths over 2 s: tau = 2 and the oracle still reproduces them."""
    X = []
    times = []
    for T, n in zip(OBSTACLE_T, (150, 230), strict=True):
        _, Xo = obstacle_demos("prop", [T], n_steps=n)
        X.append(Xo[0])
        times.append(np.linspace(0.0, 2.0, n) + 5.0)  # offset time stamps
    model = OracleDMP().fit(X, list(OBSTACLE_T), times=times)
    assert model.duration_ == pytest.approx(2.0, rel=1e-14)
    assert model.n_steps_ == 230 and model.positions_.shape == (2, 230, 2)
    np.testing.assert_allclose(model.times_, np.linspace(0, 2, 230), atol=1e-14)
    np.testing.assert_allclose(model.s_, dmp.phase(model.times_, 2.0, model.alpha_s), rtol=1e-13)
    _, X230 = obstacle_demos("prop", OBSTACLE_T, n_steps=230)
    for o, T in enumerate(OBSTACLE_T):
        t, x = model.generate(T)
        assert t[-1] == pytest.approx(2.0)
        err = np.abs(x - X230[o]).max(axis=0) / np.ptp(X230[o], axis=0)
        assert np.all(err < 1e-3), err


# ----------------------------------------------------------------------------------------------
# generate / step equivalences
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("cls", [OracleDMP, GoalOracleDMP])
@pytest.mark.parametrize("gating", [False, True])
@pytest.mark.parametrize(
    "kw",
    [{}, {"duration": 1.7, "n_steps": 57, "start": [0.05, -0.02]}, {"goal": [0.6, 0.1]}],
)
def test_step_with_fixed_task_equals_generate(cls, gating, kw):
    _, X = goal_varying_demos()
    model = cls(gating=gating).fit(list(X), list(OBSTACLE_T))
    T = [0.21]  # extrapolation
    t, x, xd = model.generate(T, return_velocities=True, **kw)
    ts, xs, xds = step_loop(model, [T] * (len(t) - 1), **kw)
    np.testing.assert_allclose(ts, t, atol=1e-12)
    np.testing.assert_allclose(xs, x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(xds, xd, rtol=0, atol=1e-12 * max(1.0, np.abs(xd).max()))


@pytest.mark.parametrize("cls", [OracleDMP, GoalOracleDMP])
def test_generate_per_step_task_equals_step_loop(cls):
    _, X = goal_varying_demos()
    model = cls().fit(list(X), list(OBSTACLE_T))
    n = model.n_steps_
    T0 = 0.12
    T_seq = np.full((n, 1), T0)
    T_seq[(n - 1) // 3:] *= 1.5  # paper Sect. 6.1: height changed after a third of the motion
    t, x, xd = model.generate(T_seq, return_velocities=True)
    _, xs, xds = step_loop(model, T_seq[:-1])
    np.testing.assert_allclose(xs, x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(xds, xd, rtol=0, atol=1e-12 * max(1.0, np.abs(xd).max()))
    # and it differs from both fixed-T rollouts (the change has an effect)
    _, x_lo = model.generate([T0])
    _, x_hi = model.generate([1.5 * T0])
    assert np.abs(x - x_lo).max() > 1e-3 and np.abs(x - x_hi).max() > 1e-3
    # before the change, identical to the fixed initial T
    k = (n - 1) // 3
    np.testing.assert_allclose(x[: k + 1], x_lo[: k + 1], atol=1e-12)


@pytest.mark.parametrize("cls", [OracleDMP, GoalOracleDMP])
def test_callable_task_params_equal_array(cls):
    _, X = goal_varying_demos()
    model = cls().fit(list(X), list(OBSTACLE_T))

    def height(t):
        return [0.1 + 0.08 * np.sin(3 * t)]

    t, x = model.generate(height, duration=1.3, n_steps=80)
    T_arr = np.array([height(ti) for ti in np.linspace(0.0, 1.3, 80)])
    t2, x2 = model.generate(T_arr, duration=1.3, n_steps=80)
    np.testing.assert_array_equal(t, t2)
    np.testing.assert_allclose(x, x2, rtol=0, atol=1e-13)
    _, x_fixed = model.generate([0.1], duration=1.3, n_steps=80)
    assert np.abs(x - x_fixed).max() > 1e-3


def test_learned_goal_is_used_and_explicit_goal_overrides():
    _, X = goal_varying_demos()
    model = GoalOracleDMP().fit(list(X), list(OBSTACLE_T))
    s = model.s_

    def direct(T, goal):
        F = model.predict_forcing(s, [T])
        return dmp.rollout(F[:-1], F[1:], model.start_, goal, model.duration_,
                           model.times_[1], model.k, model.d_, model.alpha_s)[0]

    for o, T in enumerate(OBSTACLE_T):
        _, x = model.generate([T])
        np.testing.assert_allclose(x, direct(T, X[o, -1]), rtol=0, atol=1e-12)
        np.testing.assert_allclose(x[-1], X[o, -1], atol=2e-3)  # residual at s_end = 0.01
    g = np.array([0.3, 0.05])
    _, x = model.generate([0.2], goal=g)
    np.testing.assert_allclose(x, direct(0.2, g), rtol=0, atol=1e-12)
    # the base class (no learned goal) uses the mean demonstrated goal
    base = OracleDMP().fit(list(X), list(OBSTACLE_T))
    _, x = base.generate([OBSTACLE_T[1]])
    np.testing.assert_allclose(x, direct(OBSTACLE_T[1], X[:, -1].mean(0)), rtol=0, atol=1e-12)


def test_predict_forcing_broadcasts_task(fitted):
    s = fitted.s_[::10]
    F = fitted.predict_forcing(s, [OBSTACLE_T[1]])
    np.testing.assert_allclose(F, fitted.forcing_targets_[1, ::10], atol=1e-12)
    F2 = fitted.predict_forcing(s, np.full((len(s), 1), OBSTACLE_T[1]))
    np.testing.assert_array_equal(F, F2)


# ----------------------------------------------------------------------------------------------
# Validation
# ----------------------------------------------------------------------------------------------


def _demos():
    _, X = obstacle_demos("prop", OBSTACLE_T, n_steps=50)
    return [X[0].copy(), X[1].copy()]


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_fit_rejects_non_finite_demos(bad):
    demos = _demos()
    demos[1][10, 0] = bad
    with pytest.raises(ValueError, match=r"demos\[1\]"):
        OracleDMP().fit(demos, list(OBSTACLE_T))


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda d: ([d[0], d[1][:, :1]], list(OBSTACLE_T), None), "demos"),  # ragged DOFs
        (lambda d: ([d[0]], [0.1], None), "demos"),  # one demo
        (lambda d: (d, [[0.1, 1.0], [0.2, 1.0]], None), "task_params"),  # constant task dim
        # repeated task values are groups (tests/test_groups.py); one task value is refused
        (lambda d: (d + [d[0] * 1.1], [[0.1, 1.0]] * 3, None), "task_params"),
        (lambda d: (d, [0.1, 0.2, 0.3], None), "task_params"),  # wrong number of rows
        (lambda d: (d, [0.1, np.nan], None), "task_params"),
        (lambda d: (d, list(OBSTACLE_T), [np.linspace(0, 1, 50), np.zeros(50)]), "times"),
        (lambda d: (d, list(OBSTACLE_T), [np.linspace(0, 1, 50), np.linspace(0, 1, 49)]),
         "times"),
        (lambda d: (d, list(OBSTACLE_T), [np.linspace(0, 1, 50)]), "times"),
    ],
)
def test_fit_rejects_bad_input_naming_argument(make, match):
    demos, T, times = make(_demos())
    with pytest.raises(ValueError, match=match):
        OracleDMP().fit(demos, T, times=times)


def test_fit_rejects_bad_constants():
    for kw, name in [({"alpha_s": 0.0}, "alpha_s"), ({"k": -1.0}, "k"), ({"d": 0.0}, "d")]:
        with pytest.raises(ValueError, match=name):
            OracleDMP(**kw).fit(_demos(), list(OBSTACLE_T))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"task_params": [0.1, 0.2]}, "task_params"),  # wrong number of task dims
        ({"task_params": np.full((10, 1), 0.1)}, "task_params"),  # wrong number of rows
        ({"task_params": [np.nan]}, "task_params"),
        ({"task_params": lambda t: [0.1, 0.2]}, r"task_params\(t\)"),
        ({"task_params": [0.1], "start": [0.0, 0.0, 0.0]}, "start"),
        ({"task_params": [0.1], "goal": [[0.0, 0.0]]}, "goal"),
        ({"task_params": [0.1], "duration": 0.0}, "duration"),
        ({"task_params": [0.1], "duration": -1.0}, "duration"),
        ({"task_params": [0.1], "n_steps": 1}, "n_steps"),
        ({"task_params": [0.1], "n_steps": 10.5}, "n_steps"),
    ],
)
def test_generate_rejects_bad_input_naming_argument(fitted, kwargs, match):
    with pytest.raises(ValueError, match=match):
        fitted.generate(**kwargs)


def test_step_and_initial_state_reject_bad_input(fitted):
    state = fitted.initial_state()
    with pytest.raises(ValueError, match="task_params"):
        fitted.step(state, [0.1, 0.2])
    with pytest.raises(ValueError, match="start"):
        fitted.initial_state(start=[0.0])
    with pytest.raises(ValueError, match="duration"):
        fitted.initial_state(duration=0.0)


def test_unfitted_model_raises():
    with pytest.raises(ValueError, match="not fitted"):
        OracleDMP().generate([0.1])
    with pytest.raises(ValueError, match="not fitted"):
        OracleDMP().initial_state()


def test_get_set_params():
    m = OracleDMP(k=100.0, alpha_s=2.5)
    assert m.get_params() == {"alpha_s": 2.5, "k": 100.0, "d": None, "gating": False,
                             "smoothing": "auto"}
    assert m.d_ == pytest.approx(20.0)
    m.set_params(d=3.0)
    assert m.d_ == 3.0
    with pytest.raises(ValueError, match="unknown parameter 'kk'"):
        m.set_params(kk=1.0)
