"""tpdmp.estimators.pose.PoseDMP: unit-quaternion orientation DOFs through any DMP estimator."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tpdmp import TPDMP, ModelFileError, load
from tpdmp.baselines import Linear2S
from tpdmp.core import _quaternion as qt
from tpdmp.datasets.families import evaluate_pose, get_pose_family
from tpdmp.estimators.base import BaseTaskDMP
from tpdmp.estimators.pose import PoseDMP, PoseState, rotation_angle

# a few float64 operations on unit quaternions: rounding 1e-16, checked at 1e-12
UNIT_TOL = 1e-12


@pytest.fixture(scope="module")
def pour1():
    return get_pose_family("pour1")


@pytest.fixture(scope="module")
def model(pour1):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return PoseDMP(TPDMP()).fit(pour1.demos, pour1.task, pour1.times,
                                    goal_as_task_param=True)


def norms_ok(P, cols=slice(3, 7)):
    return np.abs(np.linalg.norm(P[:, cols], axis=1) - 1.0).max() <= UNIT_TOL


class ZeroDMP(BaseTaskDMP):
    """A DMP estimator with a zero forcing term (the transformation system alone)."""

    def _fit_forcing(self):
        self.learns_goal_ = False

    def _predict_forcing(self, s, T):
        return np.zeros((len(s), self.n_dofs_))


def test_zero_forcing_converges_along_the_geodesic():
    """With F = 0 the error e = 2 log(q_g q*) is e0 h(t), h the DMP's scalar solution:
    tau^2 h'' = -k h - d tau h' + k s, h(0) = 1, h'(0) = 0 (dmp docstring with x = g - e0 h),
    here solved by scipy (rtol 1e-11): the axis of the remaining rotation is constant and its
    angle follows h."""
    q0 = qt.exp([0.2, -0.5, 0.9])
    qg = qt.exp([-0.3, 0.4, 0.1])
    path = qt.slerp(q0, qg, np.linspace(0.0, 1.0, 30))
    demos = [path, -path]  # (the forcing term is zero anyway)
    est = ZeroDMP()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = PoseDMP(est, kinds="quaternion").fit(demos, [[0.0], [1.0]], goal_as_task_param=False)
    t, P = m.generate([0.5], start=q0, goal=qg, n_steps=301, duration=1.5, t_end=2.5)
    assert norms_ok(P, slice(0, 4))
    tau, k, d, a = 1.5, est.k, est.d_, est.alpha_s

    def rhs(ti, z):
        return [z[1], (-k * z[0] - d * tau * z[1] + k * math.exp(-a * ti / tau)) / tau**2]

    sol = solve_ivp(rhs, (0.0, t[-1]), [1.0, 0.0], t_eval=t, rtol=1e-11, atol=1e-13,
                    method="DOP853")
    e0 = qt.error(qg, q0)
    np.testing.assert_allclose(qt.error(qg, P), sol.y[0][:, None] * e0, rtol=0, atol=1e-9)
    # converging: at t = 2.5 s, 1.7 tau, 0.1 % of the rotation remains
    assert qt.angle(P[-1], qg) < 2e-3 * np.linalg.norm(e0)


def test_every_generated_and_stepped_orientation_is_unit(model, pour1):
    lo, hi = pour1.task.min(), pour1.task.max()
    for T in ([lo], [0.5 * (lo + hi)], [hi + 0.5 * (hi - lo)]):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _, P = model.generate(T)
        assert norms_ok(P)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        _, P = model.generate(lambda t: [lo] if t < 0.7 else [hi], t_end=3.0)
    assert norms_ok(P)
    st = model.initial_state([lo])
    for j in range(250):
        st = model.step(st, [lo if j < 80 else hi])
        assert abs(np.linalg.norm(st.pose[3:]) - 1.0) <= UNIT_TOL


def test_own_demos_within_one_mrad_and_goals_predicted(model, pour1):
    errs = model.reproduction_errors()
    assert errs.shape == (3, 4)
    assert errs[:, 3].max() < 1e-3  # rad
    assert errs[:, :3].max() < 1e-3  # m
    for o, d in enumerate(pour1.demos):
        g = model.predict_goal(pour1.task[o])
        assert abs(np.linalg.norm(g[3:]) - 1.0) <= UNIT_TOL
        assert qt.angle(g[3:], d[-1, 3:]) < 1e-3
        np.testing.assert_allclose(g[:3], d[-1, :3], atol=1e-6)


def test_tpdmp_at_least_as_good_as_linear2s_inside_the_range(pour1, model):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        lin = PoseDMP(Linear2S()).fit(pour1.demos, pour1.task, pour1.times,
                                      goal_as_task_param=True)
    a, b = evaluate_pose(model, pour1), evaluate_pose(lin, pour1)
    assert a["interp_rot"] <= b["interp_rot"] and a["interp_pos"] <= b["interp_pos"]
    assert a["own_rot"] < 1e-3


def test_mixed_signs_give_the_same_skill(pour1, model):
    rng = np.random.default_rng(5)
    flipped = []
    for d in pour1.demos:
        s = rng.choice([-1.0, 1.0], size=len(d))
        f = d.copy()
        f[:, 3:] *= s[:, None]
        flipped.append(f)
    flipped[0][:, 3:] *= -1.0  # a whole demo on the other hemisphere too
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m2 = PoseDMP(TPDMP()).fit(flipped, pour1.task, pour1.times, goal_as_task_param=True)
    for T in ([0.33], [0.52]):
        np.testing.assert_array_equal(m2.generate(T)[1], model.generate(T)[1])


def test_sign_flips_make_four_independent_dofs_fail(pour1):
    """What PoseDMP fixes: the quaternion columns learned as 4 plain DOFs with a demo on the
    other hemisphere generate non-unit quaternions."""
    demos = [d.copy() for d in pour1.demos]
    demos[1][:, 3:] *= -1.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plain = TPDMP().fit(demos, pour1.task, pour1.times, goal_as_task_param=True)
        _, X = plain.generate([0.4])
    assert np.abs(np.linalg.norm(X[:, 3:], axis=1) - 1.0).max() > 0.1


@pytest.mark.parametrize("switch", [False, True])
def test_step_equals_generate(model, switch):
    n = model.estimator_.n_steps_
    T_seq = np.full((n, 1), 0.35)
    if switch:
        T_seq[n // 3:] = 0.55
    t, P, V = model.generate(T_seq, return_velocities=True)
    st = model.initial_state(T_seq[0])
    assert isinstance(st, PoseState)
    poses, vels = [st.pose], [st.velocity]
    for j in range(n - 1):
        st = model.step(st, T_seq[j])
        poses.append(st.pose)
        vels.append(st.velocity)
    # the same rollout (equal to rounding, tests/test_base.py) and the same conversion
    np.testing.assert_allclose(np.array(poses), P, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.array(vels), V, rtol=0, atol=1e-12 * max(1.0, np.abs(V).max()))
    assert st.t == pytest.approx(t[-1])


def test_a_goal_change_keeps_the_orientation_continuous(model):
    """A learned goal orientation that switches mid-motion (T 0.35 -> 0.55: 0.37 rad) re-expresses
    the tangent state for the new goal (orientation and angular velocity continuous): no sample
    step larger than 1.5x the largest of the fixed-T motions (a jump would be ~0.18 rad, half the
    goal change, measured before the re-expression), and the motion ends at the new goal."""
    _, P, V = model.generate(lambda t: [0.35] if t < 0.65 else [0.55], return_velocities=True,
                             t_end=3.0)
    fixed = max(qt.angle(x[1:, 3:], x[:-1, 3:]).max()
                for x in (model.generate([0.35])[1], model.generate([0.55])[1]))
    assert qt.angle(P[1:, 3:], P[:-1, 3:]).max() < 1.5 * fixed
    assert qt.angle(P[-1, 3:], model.predict_goal([0.55])[3:]) < 1e-3
    # the re-expressed state is the same pose, angular velocity and start (to rounding)
    st = model.initial_state([0.35])
    for _ in range(60):
        st = model.step(st, [0.35])
    c_new = model.estimator_._predict_goal(np.array([[0.55]]))[0]
    moved = model._reexpress(st, c_new)
    pose, vel = model._pose_one(moved.x, moved.goal, moved.xd)
    assert qt.angle(pose[3:], st.pose[3:]) < 1e-14 and np.abs(st.velocity).max() > 0.1
    np.testing.assert_allclose(vel[3:], st.velocity[3:], rtol=0, atol=1e-14)
    start, _ = model._pose_one(moved.start, moved.goal, moved.xd)
    assert qt.angle(start[3:], st.start[3:]) < 1e-14
    assert np.abs(moved.x[3:] - st.dmp.x[3:]).max() > 1e-2  # the coordinates did change


def test_angular_velocity_is_the_derivative_of_the_orientation(model):
    """omega against the central difference of the generated quaternions: its error is
    dt^2 / 6 |omega''| (dt = 1 ms, |omega''| < 1e3 rad/s^3 here: < 2e-4 rad/s) plus the
    rounding 1e-16 / dt."""
    t, P, V = model.generate([0.5], n_steps=2001, return_velocities=True)
    dt = t[1] - t[0]
    fd = qt.error(P[2:, 3:], P[:-2, 3:]) / (2 * dt)
    np.testing.assert_allclose(V[1:-1, 3:], fd, rtol=0, atol=2e-4)
    assert np.abs(V[:, 3:]).max() > 0.5  # the check has something to see


def test_save_load_round_trip_is_bit_identical(model, tmp_path):
    path = tmp_path / "pose.npz"
    model.save(path)
    back = load(path)
    assert isinstance(back, PoseDMP) and back.kinds_ == model.kinds_
    for T in ([0.31], [0.58]):
        np.testing.assert_array_equal(back.generate(T)[1], model.generate(T)[1])
    np.testing.assert_array_equal(back.predict_goal([0.4]), model.predict_goal([0.4]))


def test_a_file_with_a_non_unit_reference_is_refused(model, tmp_path):
    import json
    import zipfile

    path = tmp_path / "pose.npz"
    model.save(path)
    with zipfile.ZipFile(path) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    # rewrite q_ref with a non-unit quaternion and a consistent digest
    import tpdmp.io as io

    with np.load(path) as f:
        arrays = {k: f[k] for k in f.files if not k.startswith("__")}
        meta = json.loads(str(f["__meta__"]))
    arrays["pose.q_ref"] = arrays["pose.q_ref"] * 1.1
    text = json.dumps(meta, allow_nan=False)
    bad = tmp_path / "bad.npz"
    np.savez_compressed(bad, **arrays, __meta__=np.array(text),
                        __digest__=np.array(io._digest(text, arrays)))
    assert members  # the original was readable
    with pytest.raises(ModelFileError, match="unit quaternions"):
        load(bad)


def test_bad_input_is_refused_and_changes_nothing(pour1, model):
    est = TPDMP()
    before = est.get_params()
    with pytest.raises(ValueError, match="columns"):
        PoseDMP(est).fit([d[:, :6] for d in pour1.demos], pour1.task)
    bad = [d.copy() for d in pour1.demos]
    bad[1][10, 3:] *= 1.5
    with pytest.raises(ValueError, match=r"demos\[1\].*unit quaternions"):
        PoseDMP(est).fit(bad, pour1.task)
    with pytest.raises(ValueError, match="kinds"):
        PoseDMP(est, kinds=("linear", "euler")).fit(pour1.demos, pour1.task)
    with pytest.raises(ValueError, match="estimator"):
        PoseDMP(object()).fit(pour1.demos, pour1.task)
    assert est.get_params() == before and not hasattr(est, "positions_")
    ref = model.generate([0.4])[1]
    with pytest.raises(ValueError, match="start"):
        model.generate([0.4], start=np.zeros(7))
    with pytest.raises(ValueError, match="task_params"):
        model.initial_state()
    with pytest.raises(ValueError, match="PoseState"):
        model.step(model.estimator_.initial_state(), [0.4])
    np.testing.assert_array_equal(model.generate([0.4])[1], ref)


def test_a_demo_rotating_through_pi_from_its_goal_is_refused():
    qg = qt.IDENTITY
    path = qt.exp(np.outer(np.linspace(0.0, 1.0, 50), [0.0, 0.0, 0.5 * (math.pi + 0.2)]))
    demos = [path[::-1], path[::-1]]  # start beyond pi from the goal
    with pytest.raises(ValueError, match="pi"):
        PoseDMP(Linear2S(), kinds="quaternion").fit(demos, [[0.0], [1.0]])
    assert qt.angle(demos[0][-1], qg) < 1e-15


def test_uncertainty_in_radians_is_zero_at_a_demo_and_grows_outside(model, pour1):
    t, mean, sd = model.trajectory_uncertainty(pour1.task[1])
    assert sd.shape == (len(t), 6) and norms_ok(mean)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        _, _, sd_out = model.trajectory_uncertainty([0.75])
    assert sd_out[:, 3:].max() > 10 * max(sd[:, 3:].max(), 1e-9)


def test_rotation_angle_checks_its_input():
    q = qt.exp([0.0, 0.3, 0.0])
    assert rotation_angle(q, -qt.IDENTITY) == pytest.approx(0.6, abs=1e-15)
    with pytest.raises(ValueError, match="p must have shape"):
        rotation_angle([1.0, 0.0, 0.0], q)
    with pytest.raises(ValueError, match="q must hold unit quaternions"):
        rotation_angle(q, [2.0, 0.0, 0.0, 0.0])


def test_the_readme_pose_snippet_runs_as_written():
    """README's 'Poses' block, as a user copies it: unit quaternions, own demos within 1 mrad."""
    import re
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    block = next(b for b in re.findall(r"```python\n(.*?)```", readme, re.S)
                 if "from tpdmp.estimators.pose import PoseDMP" in b)
    ns: dict = {}
    exec(block, ns)
    assert norms_ok(ns["pose"]) and ns["vel"].shape == (201, 6)
    assert ns["model"].reproduction_errors()[:, 3].max() < 1e-3


def test_goals_far_apart_on_both_sides_of_the_reference_are_learned():
    """Goals at +1.7, -1.7 and 0 rad about z (demo order: the first two 3.4 rad apart in the
    tangent space, each within pi of the reference, the identity): learned (the jump check is for
    samples in time, not across demos), and Linear2S's goal, linear in T, is exact."""
    u = np.linspace(0.0, 1.0, 40)[:, None]
    demos = [qt.exp(u * np.array([0.0, 0.0, 0.85 * s])) for s in (1.0, -1.0, 0.0)]
    demos[2] = qt.slerp(qt.exp([0.3, 0.0, 0.0]), qt.IDENTITY, u[:, 0])  # ends at the identity
    m = PoseDMP(Linear2S(), kinds="quaternion").fit(demos, [[1.0], [-1.0], [0.0]],
                                                    goal_as_task_param=True)
    np.testing.assert_allclose(m.q_ref_[0], qt.IDENTITY, atol=1e-15)
    for T, rot in ((1.0, 1.7), (-1.0, -1.7), (0.5, 0.85), (0.0, 0.0)):
        goal = qt.exp([0.0, 0.0, rot / 2.0])
        assert qt.angle(m.predict_goal([T]), goal) < 1e-12


def test_the_command_line_reads_a_pose_model_file_and_plot_refuses_it_by_name(model, tmp_path):
    """inspect and generate handle PoseDMP files (tests/test_cli.py: equal to the API);
    plot does not yet and says so."""
    pytest.importorskip("click")
    from click.testing import CliRunner

    from tpdmp.cli import build_cli

    path = tmp_path / "pose.npz"
    model.save(path)
    for args in (["inspect", str(path)], ["generate", str(path), "--task", "0.4"]):
        res = CliRunner().invoke(build_cli(), args)
        assert res.exit_code == 0, (args, res.output)
    res = CliRunner().invoke(build_cli(), ["plot", str(path), "-o", str(tmp_path / "p.png")])
    assert res.exit_code == 1, res.output
    assert "PoseDMP" in res.output and "Traceback" not in res.output
