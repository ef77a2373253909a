"""tpdmp.estimators.pose.PoseDMP: unit-quaternion orientation DOFs through any DMP estimator."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tpdmp import TPDMP, ModelFileError, ReproductionWarning, load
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


def test_the_command_line_reads_a_pose_model_file_and_plots_it(model, tmp_path):
    """inspect, generate and plot handle PoseDMP files (tests/test_cli.py: equal to the API)."""
    pytest.importorskip("click")
    pytest.importorskip("matplotlib")
    from click.testing import CliRunner

    from tpdmp.cli import build_cli

    path = tmp_path / "pose.npz"
    model.save(path)
    for args in (["inspect", str(path)], ["generate", str(path), "--task", "0.4"],
                 ["plot", str(path), "-o", str(tmp_path / "p.png")]):
        res = CliRunner().invoke(build_cli(), args)
        assert res.exit_code == 0, (args, res.output)
    assert (tmp_path / "p.png").stat().st_size > 0


# --- the user's view: rotation vectors, their band, goals, demos, messages ---------------------
def test_rotation_vector_is_the_log_map_of_the_relative_rotation():
    """rotation_vector(q, ref) = scipy's rotation vector of R(q) R(ref)^-1 (an independent
    implementation, scalar-last quaternions), for either sign of q and ref; input checked."""
    from scipy.spatial.transform import Rotation

    from tpdmp.estimators.pose import rotation_vector

    rng = np.random.default_rng(3)
    # rotations by at most 1.4 rad each: the relative one at most 2.8 rad, below pi
    v = rng.normal(size=(51, 3))
    v *= rng.uniform(0.0, 1.4, size=(51, 1)) / np.linalg.norm(v, axis=1, keepdims=True)
    Q, ref = qt.exp(v[:50] / 2.0), qt.exp(v[50] / 2.0)
    want = (Rotation.from_quat(Q[:, [1, 2, 3, 0]])
            * Rotation.from_quat(ref[[1, 2, 3, 0]]).inv()).as_rotvec()
    # both: a few products and one atan2 of unit quaternions, rounding 1e-15 relative; an angle
    # near pi would amplify it by 1 / sin (none here is above pi - 0.05, checked)
    assert np.linalg.norm(want, axis=1).max() < math.pi - 0.05
    np.testing.assert_allclose(rotation_vector(Q, ref), want, rtol=0, atol=1e-12)
    assert np.array_equal(rotation_vector(-Q, ref), rotation_vector(Q, -ref))
    np.testing.assert_allclose(np.linalg.norm(rotation_vector(Q, ref), axis=1),
                               rotation_angle(Q, ref), rtol=1e-13)
    with pytest.raises(ValueError, match="reference must have shape"):
        rotation_vector(Q, [1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="q must hold unit quaternions"):
        rotation_vector(2 * Q, ref)


def _rotvec_jacobian_fd(q, q_goal, q_ref, h=1e-6):
    """d r / d y by central differences with scipy, r = log(R(q') R_ref^-1) and
    q' = Exp(-(e - dy)) q_goal for the tangent coordinates y = c - e (orientation page)."""
    from scipy.spatial.transform import Rotation

    R = Rotation.from_quat
    g, ref = R(q_goal[[1, 2, 3, 0]]), R(q_ref[[1, 2, 3, 0]])
    e = (g * R(q[[1, 2, 3, 0]]).inv()).as_rotvec()
    A = np.empty((3, 3))
    for k in range(3):
        d = np.zeros(3)
        d[k] = h
        plus = (Rotation.from_rotvec(-(e - d)) * g * ref.inv()).as_rotvec()
        minus = (Rotation.from_rotvec(-(e + d)) * g * ref.inv()).as_rotvec()
        A[:, k] = (plus - minus) / (2 * h)
    return A


def test_rotation_band_is_the_first_order_propagation_of_the_tangent_band(model):
    """trajectory_uncertainty(reference=...) gives the sd of the rotation vector relative to
    the reference: sqrt((A * A) @ sd_y^2) with A = dr/dy, here A by central differences of
    scipy rotations (not the model's Jacobians); reference = the goal gives A = I."""
    T = [0.4]
    t, P, sd = model.trajectory_uncertainty(T)
    _, P2, sd_r = model.trajectory_uncertainty(T, reference=model.start_)
    assert np.array_equal(P, P2) and np.array_equal(sd[:, :3], sd_r[:, :3])
    goal = model.predict_goal(T)
    # central differences, h = 1e-6: truncation h^2 times the third derivative (O(1)) = 1e-12,
    # rounding 1e-16 / h = 1e-10 in A; so sd_r is right to about 1e-9 of the sd's scale
    scale = sd[:, 3:].max()
    for j in range(0, len(t), 20):
        A = _rotvec_jacobian_fd(P[j, 3:], goal[3:], model.start_[3:])
        want = np.sqrt((A * A) @ sd[j, 3:] ** 2)
        np.testing.assert_allclose(sd_r[j, 3:], want, rtol=0, atol=1e-8 * scale)
    assert np.abs(sd_r[:, 3:] - sd[:, 3:]).max() > 1e-2 * scale  # the axes do mix here
    _, _, sd_g = model.trajectory_uncertainty(T, reference=goal)
    # A = solve(J_l(-e), J_l(-e)) = I to rounding (1e-15 relative)
    np.testing.assert_allclose(sd_g, sd, rtol=1e-12, atol=1e-15 * scale)
    with pytest.raises(ValueError, match="reference must have shape"):
        model.trajectory_uncertainty(T, reference=[1.0, 0.0, 0.0, 0.0])


def test_the_gmr_band_of_a_pose_model_is_the_tangent_forcing_variance(model):
    """kind='gmr' is the estimator's GMR forcing-variance band of the tangent DMP (it does not
    depend on the start or goal: the DMP is linear in the forcing term), for both correlations;
    'full' bounds 'independent' (Cauchy-Schwarz)."""
    from tpdmp.estimators.uncertainty import forcing_variance_band

    sds = {}
    for corr in ("independent", "full"):
        _, _, sds[corr] = model.trajectory_uncertainty([0.4], kind="gmr", correlation=corr)
        _, _, want = forcing_variance_band(model.estimator_, [0.4], correlation=corr)
        assert np.array_equal(sds[corr], want)
    assert np.all(sds["full"] >= sds["independent"] - 1e-15) and sds["full"].max() > 0
    with pytest.raises(ValueError, match="correlation applies to kind='gmr' only"):
        model.trajectory_uncertainty([0.4], correlation="full")


def test_goal_is_the_mean_demonstrated_goal_pose_and_the_default_goal():
    """goal_ of goals +-0.2 rad about z: the reference is the identity (the chordal mean of a
    symmetric pair) and the mean rotation vector 0, so goal_ is the identity (closed form); it
    is the goal generate aims at without learned goals."""
    u = np.linspace(0.0, 1.0, 40)
    start = qt.exp([0.3, 0.0, 0.0])
    demos = [qt.slerp(start, qt.exp([0.0, 0.0, 0.1 * s]), u) for s in (1.0, -1.0)]
    m = PoseDMP(Linear2S(), kinds="quaternion").fit(demos, [[1.0], [-1.0]],
                                                    goal_as_task_param=False)
    assert m.goal_.shape == (4,) and rotation_angle(m.goal_, qt.IDENTITY) < 1e-12
    _, P = m.generate([0.3])
    _, Pg = m.generate([0.3], goal=m.goal_)
    assert rotation_angle(P, Pg).max() < 1e-12  # goal_ read back as a tangent goal: rounding


def test_goal_survives_save_and_load(model, tmp_path):
    model.save(tmp_path / "m.npz")
    assert np.array_equal(load(tmp_path / "m.npz").goal_, model.goal_)


def test_demonstrations_are_the_given_poses(pour1):
    """demonstrations(): the demos as given (on their own time grid), signs flipped back."""
    demos = [d.copy() for d in pour1.demos]
    demos[1][::2, 3:] *= -1.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = PoseDMP(Linear2S()).fit(demos, pour1.task, pour1.times)
    t, D = m.demonstrations()
    assert D.shape == (3, len(pour1.times[0]), 7) and np.array_equal(t, pour1.times[0])
    for d, given in zip(D, pour1.demos, strict=True):
        np.testing.assert_allclose(d[:, :3], given[:, :3], rtol=0, atol=1e-15)
        assert rotation_angle(d[:, 3:], given[:, 3:]).max() < 1e-12


def test_warnings_and_errors_name_the_columns_and_units(pour1):
    """A ReproductionWarning of a pose model names the orientation's columns and rad (not the
    estimator's DOF index), a linear one its column; bad demos name their columns."""
    cases = (("quaternion", slice(3, 7), r"rad in the . component of the rotation vector "
              r"\(fixed axes\) of the orientation qw,qx,qy,qz"),
             ("pose", slice(0, 7), r"in column [xyz] \(in the demos' units\)"))
    for kinds, cols, pattern in cases:
        with pytest.warns(ReproductionWarning, match=pattern) as rec:
            PoseDMP(Linear2S(n_basis=3), kinds=kinds).fit(
                [d[:, cols] for d in pour1.demos], pour1.task, pour1.times,
                goal_as_task_param=False)
        assert not any("DOF " in str(w.message) for w in rec)
    m = PoseDMP(Linear2S())
    m.dof_names_ = ["px", "py", "pz", "a", "b", "c", "d"]  # as tpdmp fit sets them
    bad = [d.copy() for d in pour1.demos]
    bad[0][5, 3:] *= 1.5
    with pytest.raises(ValueError, match=r"demos\[0\] \(columns a,b,c,d\) must hold unit"):
        m.fit(bad, pour1.task, pour1.times)
