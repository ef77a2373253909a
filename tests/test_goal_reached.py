"""The motion reaches its goal at rest at t = tau (issue 7, item 5): the terminal correction of
the default TPDMP, exact for fixed task parameters, also online (``step``)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from tpdmp import PAPER_MODEL, TPDMP
from tpdmp.baselines import Linear2S
from tpdmp.core import dmp
from tpdmp.datasets.families import get_family
from tpdmp.forcing import _predict


def _fit(name: str, **kw):
    fam = get_family(name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fam, TPDMP(**kw).fit(fam.demos, fam.task, fam.times,
                                    goal_as_task_param=fam.goal_as_task_param)


@pytest.fixture(scope="module")
def wave4():
    return _fit("wave4")  # 4 demos, unequal durations


@pytest.fixture(scope="module")
def joint7_2d():
    return _fit("joint7_2d")  # 7 DOFs, 2-D grid: ends 0.59 % off without the correction


@pytest.fixture(scope="module")
def swing_up():
    return _fit("swing_up")  # goal quadratic in T learned from 2 demos: mispredicted outside


def _ends(model, fam, correction):
    model.set_params(terminal_correction=correction)
    try:
        out = []
        for T, truth in zip(fam.eval_task, fam.truth, strict=True):
            goal = None if fam.goal_as_task_param else truth[-1]
            g = model.predict_goal(T) if fam.goal_as_task_param else truth[-1]
            _, x, xd = model.generate(T, start=truth[0], goal=goal, return_velocities=True)
            out.append((x, xd, g, truth))
        return out
    finally:
        model.set_params(terminal_correction=True)


def test_goal_reached_exactly_at_rest_also_in_extrapolation(joint7_2d):
    fam, m = joint7_2d
    r = fam.dof_ranges
    for x, xd, g, _ in _ends(m, fam, True):
        np.testing.assert_array_less(np.abs(x[-1] - g), 1e-9 * r)
        np.testing.assert_array_less(np.abs(xd[-1]), 1e-9 * r / fam.duration)
    # without the correction the end misses the 0.1 % target outside the demonstrated range
    worst = max(float(np.max(np.abs(x[-1] - g) / r)) for x, _, g, _ in _ends(m, fam, False))
    assert worst > 1e-3


def test_correction_acts_only_on_the_last_span_and_keeps_the_motion(joint7_2d):
    fam, m = joint7_2d
    on, off = _ends(m, fam, True), _ends(m, fam, False)
    n = m.n_steps_
    first = int(np.floor((1.0 - dmp.terminal_span(n)) * (n - 1)))  # before the shapes start
    for (x1, _, _, truth), (x0, _, _, _) in zip(on, off, strict=True):
        assert np.array_equal(x1[:first], x0[:first])
        dev1, dev0 = np.abs(x1 - truth).max(), np.abs(x0 - truth).max()
        assert dev1 <= dev0 + 1e-3 * float(fam.dof_ranges.max())


def test_learned_goal_reached_and_the_true_goal_missed_by_the_goal_prediction(swing_up):
    """With goals learned the motion ends at the model's goal; against the true goal the end
    error is then exactly the goal prediction's (goal quadratic in T, two demos)."""
    fam, m = swing_up
    r = fam.dof_ranges
    miss = []
    for x, xd, g, truth in _ends(m, fam, True):
        np.testing.assert_array_less(np.abs(x[-1] - g), 1e-9 * r)
        np.testing.assert_array_less(np.abs(xd[-1]), 1e-9 * r / fam.duration)
        np.testing.assert_allclose(np.abs(x[-1] - truth[-1]), np.abs(g - truth[-1]),
                                   rtol=0, atol=1e-9 * float(r.max()))
        miss.append(float(np.max(np.abs(g - truth[-1]) / r)))
    assert max(miss) > 1e-3  # the true goal is missed, by the prediction alone


def test_step_equals_generate_with_task_parameters_changing_in_the_last_span(wave4):
    fam, m = wave4
    n = m.n_steps_
    T = np.full((n, 1), float(fam.task.mean()))
    T[int(0.95 * n):] = float(fam.task.max()) + 0.3  # inside the terminal span, extrapolated
    _, x, xd = m.generate(T, return_velocities=True)
    st = m.initial_state()
    xs, xds = [st.x], [st.xd]
    for j in range(n - 1):
        st = m.step(st, T[j])
        xs.append(st.x)
        xds.append(st.xd)
    tol = 1e-12 * float(fam.dof_ranges.max())
    np.testing.assert_allclose(np.array(xs), x, rtol=0, atol=tol)
    np.testing.assert_allclose(np.array(xds), xd, rtol=0, atol=tol / fam.duration * 100)
    _, x_fixed = m.generate(T[-1])  # the last value held fixed: its weights, another motion
    assert np.abs(x_fixed[-1] - x[-1]).max() > 1e-6


def test_motion_rests_at_its_goal_after_tau_also_online(joint7_2d):
    fam, m = joint7_2d
    T, truth = fam.eval_task[0], fam.truth[0]  # extrapolation in both task dims
    t, x = m.generate(T, start=truth[0], goal=truth[-1], t_end=1.5 * m.duration_)
    after = t >= m.duration_ * (1 - 1e-12)
    np.testing.assert_array_less(np.abs(x[after] - truth[-1]).max(axis=0), 1e-9 * fam.dof_ranges)
    st = m.initial_state(start=truth[0], goal=truth[-1])
    for _ in range(len(t) - 1):
        st = m.step(st, T)
    np.testing.assert_allclose(st.x, x[-1], rtol=0, atol=1e-12)
    m.set_params(terminal_correction=False)
    try:  # without: it leaves the goal after tau (the forcing term is still on)
        _, x0 = m.generate(T, start=truth[0], goal=truth[-1], t_end=1.5 * m.duration_)
    finally:
        m.set_params(terminal_correction=True)
    assert np.max(np.abs(x0[after] - truth[-1]) / fam.dof_ranges) > 1e-3


@pytest.mark.parametrize("n_steps", [4, 12, 20, 26, 40])
def test_coarse_grids_reach_the_goal_or_stay_uncorrected(wave4, n_steps):
    fam, m = wave4
    T = [float(fam.task.max()) + 0.3]
    _, x, xd = m.generate(T, n_steps=n_steps, return_velocities=True)
    st = m.initial_state(n_steps=n_steps)
    for _ in range(n_steps - 1):
        st = m.step(st, T)
    np.testing.assert_allclose(st.x, x[-1], rtol=0, atol=1e-12)
    # the span widens to five intervals; the shapes' largest position change per unit end error
    # (1.0 on fine grids) exceeds TERMINAL_MAX_GAIN below 26 samples at k = 1000: no correction
    X, Xd = dmp.terminal_trajectories(n_steps, m.duration_, m.k, m.d_, m.alpha_s, m.gating)
    R = np.stack([X[-1], Xd[-1]])
    gain = np.abs(X @ np.linalg.solve(R, [1.0, 0.0])).max() if np.linalg.cond(R) < 1e8 else np.inf
    assert (gain <= dmp.TERMINAL_MAX_GAIN) == (n_steps >= 26)
    if n_steps >= 26:
        np.testing.assert_array_less(np.abs(x[-1] - m.goal_), 1e-9 * fam.dof_ranges)
    else:
        m.set_params(terminal_correction=False)
        try:
            _, x_off = m.generate(T, n_steps=n_steps)
        finally:
            m.set_params(terminal_correction=True)
        np.testing.assert_array_equal(x, x_off)


def test_paper_model_and_baselines_have_no_terminal_correction():
    assert PAPER_MODEL["terminal_correction"] is False
    assert "terminal_correction" not in Linear2S().get_params()
    assert Linear2S.terminal_correction is False and TPDMP().terminal_correction is True


def _two_rollouts(m, T, start=None, goal=None, t_end=None):
    """Reference for fixed task parameters (the implementation before it was one rollout): roll
    out, weights from the end state, roll out again with the shapes added (and ``g - x0`` after
    tau)."""
    x0 = m.start_ if start is None else np.asarray(start, float)
    g = goal if goal is not None else (m.predict_goal(T) if m.learns_goal_ else m.goal_)
    n, tau = m.n_steps_, m.duration_
    dt, t = dmp.check_times_grid(tau, n)
    if t_end is not None:
        t = np.concatenate([t, tau + dt * np.arange(1, int(np.ceil((t_end - tau) / dt - 1e-9)) + 1)])
    s = dmp.phase(t, tau, m.alpha_s)
    F = m.predict_forcing(s, np.broadcast_to(T, (len(t), len(T))))
    roll = lambda F0, F1: dmp.rollout(F0, F1, x0, g, tau, dt, m.k, m.d_, m.alpha_s,  # noqa: E731
                                      gating=m.gating)
    x, xd = roll(F[:-1], F[1:])
    a = dmp.terminal_coefficients(x[n - 1], xd[n - 1], g, n, tau, m.k, m.d_, m.alpha_s, m.gating)
    phi = dmp.terminal_basis(s, m.alpha_s, dmp.terminal_span(n))
    F0, F1 = F[:-1] + phi[:-1] @ a, F[1:] + phi[1:] @ a
    F0[n - 1 :] = F1[n - 1 :] = g - x0
    return (t, *roll(F0, F1)), a


def _weights_reference(m, T, goal, n):
    """Terminal weights of the motion with T held fixed by the forcing term on the grid and a
    rollout (the implementation before the end-state response)."""
    dt, t = dmp.check_times_grid(m.duration_, n)
    F = m.predict_forcing(dmp.phase(t, m.duration_, m.alpha_s), np.broadcast_to(T, (n, len(T))))
    x, xd = dmp.rollout(F[:-1], F[1:], m.start_, goal, m.duration_, dt, m.k, m.d_, m.alpha_s,
                        gating=m.gating)
    return dmp.terminal_coefficients(x[-1], xd[-1], goal, n, m.duration_, m.k, m.d_, m.alpha_s,
                                     m.gating)


@pytest.mark.parametrize("name", ["joint7_2d", "wave4", "swing_up"])
def test_generate_with_one_rollout_equals_the_two_rollout_reference(name, request):
    fam, m = request.getfixturevalue(name)
    r = float(fam.dof_ranges.max())
    for T, t_end in [(fam.eval_task[0], None), (fam.task.mean(axis=0), 1.4 * m.duration_)]:
        (t_ref, x_ref, xd_ref), _ = _two_rollouts(m, T, t_end=t_end)
        t, x, xd = m.generate(T, t_end=t_end, return_velocities=True)
        np.testing.assert_array_equal(t, t_ref)
        np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-12 * r)
        np.testing.assert_allclose(xd, xd_ref, rtol=0, atol=1e-12 * r / fam.duration * 100)


@pytest.mark.parametrize("name", ["joint7_2d", "wave4", "swing_up"])
def test_terminal_weights_without_rollout_equal_the_rollout_reference(name, request):
    """step's weights for a new task value come from the end-state response (mixture on the
    grid by the quadratic GMR, prior and demo correction by their cached table responses),
    blended beyond the box; the effect on the end state equals the rollout reference to
    rounding, also where the quadratic GMR declines (far outside: the array path)."""
    fam, m = request.getfixturevalue(name)
    r = float(fam.dof_ranges.max())
    lo, hi = fam.task.min(axis=0), fam.task.max(axis=0)
    tasks = [fam.task.mean(axis=0), *fam.eval_task[:2], hi + 0.5 * (hi - lo), lo - 30 * (hi - lo)]
    declined = False
    for n in (m.n_steps_, 12):
        R = dmp._terminal_response(n, m.duration_, m.k, m.d_, m.alpha_s, m.gating)
        _, t = dmp.check_times_grid(m.duration_, n)
        grid = _predict.phase_grid(m.forcing_.gmr.direct, dmp.phase(t, m.duration_, m.alpha_s),
                                   np.ones((n, 1)))
        for T in tasks:
            g = m.predict_goal(T) if m.learns_goal_ else m.goal_
            a = m._terminal_coeffs(np.asarray(T, float), m.start_, g, m.duration_, n)
            a_ref = _weights_reference(m, T, g, n)
            np.testing.assert_allclose(R @ a, R @ a_ref, rtol=0, atol=1e-13 * r)
            declined |= _predict.gmr_quadratic_sum(m.forcing_.gmr.direct, grid,
                                                   m.forcing_.standardized(T).tolist()) is None
    if name == "wave4":
        assert declined  # the fallback was exercised


def test_step_weights_follow_a_refit_and_new_dmp_constants():
    """The step's cached weights belong to one fit and one set of DMP constants: after a refit
    (same task value, start and goal) or set_params(k=...) step still equals generate (it kept
    the old weights before: 4e-7 / 1e-3 off)."""
    fam, m = _fit("wave4")
    T, x0, g = [float(fam.task.max()) + 0.3], fam.demos[0][0], fam.demos[0][-1]
    r = float(fam.dof_ranges.max())

    def step_end():
        st = m.initial_state(start=x0, goal=g)
        for _ in range(m.n_steps_ - 1):
            st = m.step(st, T)
        return st.x

    np.testing.assert_allclose(step_end(), m.generate(T, start=x0, goal=g)[1][-1], atol=1e-12 * r)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m.fit([d * 1.5 for d in fam.demos], fam.task, fam.times)
    np.testing.assert_allclose(step_end(), m.generate(T, start=x0, goal=g)[1][-1], atol=1e-12 * r)
    m.set_params(k=500.0)
    np.testing.assert_allclose(step_end(), m.generate(T, start=x0, goal=g)[1][-1], atol=1e-12 * r)
