"""Striking task (paper Sect. 6.2.2): scene, strike family, demonstrations, success criterion."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("pybullet_data")

from tpdmp.datasets import striking as ds  # noqa: E402
from tpdmp.sim import UnreachablePoseError  # noqa: E402
from tpdmp.sim import striking as st  # noqa: E402


@pytest.fixture(scope="module")
def scene():
    return st.striking_scene()


@pytest.fixture(scope="module")
def demos():
    return ds.striking_demos()


def test_every_demo_lands_on_its_target(demos, scene):
    assert [d.target for d in demos] == list(ds.DEMO_TARGETS)
    for d in demos:
        # re-executed from the recorded 10 ms trajectory, not taken from the root finder
        out = st.run_strike(scene, d.q, ds.DEMO_DT)
        err = out.error(d.target)
        assert abs(err[0]) < 0.01 and abs(err[1]) < 0.01
        assert out.success(d.target)
        assert out.ball_hits == 1 and out.forbidden == []


def test_demos_are_teacher_like(demos):
    a, b = demos
    assert a.q.shape == b.q.shape == (151, 7)
    np.testing.assert_array_equal(a.q[0], b.q[0])  # same start posture, at rest
    np.testing.assert_allclose(a.q[1] - a.q[0], 0.0, atol=1e-4)
    assert np.abs(a.q[-1] - b.q[-1]).max() > 0.2  # different final configurations
    up = a.q_learn
    assert up.shape == (1501, 7)
    np.testing.assert_array_equal(up[::10], a.q)  # ten times, linear interpolation
    np.testing.assert_allclose(up[5], 0.5 * (a.q[0] + a.q[1]))
    assert b.speed > a.speed  # farther target, faster strike


def test_linear_blend_of_the_demos_misses_far_extrapolation(demos, scene):
    # the wrist angle is quadratic in the target: blending the demos is not a teacher's strike
    x = -0.7933
    psi_lin = demos[0].psi + (x - demos[0].target) * (demos[1].psi - demos[0].psi) / (
        demos[1].target - demos[0].target)
    assert abs(ds.wrist_angle(x) - psi_lin) > 0.05
    out = st.run_strike(scene, ds.linear_blend(demos, x), ds.DEMO_DT)
    assert not out.success(x)


def test_contact_pose_and_strike_direction(scene):
    q_c, u = st.contact_pose(scene, -0.3)
    pos, rot = scene.site_pose(q_c, "tip")
    np.testing.assert_allclose(pos, st.contact_point(), atol=1e-6)
    np.testing.assert_allclose(rot, st.tip_rotation(-0.3), atol=1e-5)
    # u gives the stick end unit speed along the contact normal (finite difference of FK)
    h = 1e-6
    v = (scene.site_pose(q_c + h * u, "tip")[0] - scene.site_pose(q_c - h * u, "tip")[0]) / (2 * h)
    np.testing.assert_allclose(v, st.contact_normal(), atol=1e-6)
    # the strike passes the contact posture at the contact time with that speed
    t = np.array([st.T_CONTACT - 1e-5, st.T_CONTACT, st.T_CONTACT + 1e-5])
    q = st.strike_trajectory(t, q_c, u, 1.3)
    np.testing.assert_allclose(q[1], q_c, atol=1e-12)
    np.testing.assert_allclose((q[2] - q[0]) / 2e-5, 1.3 * u, rtol=1e-6)


def test_strike_is_bitwise_deterministic(scene, demos):
    a = st.run_strike(scene, demos[1].q, ds.DEMO_DT)
    b = st.run_strike(scene, demos[1].q, ds.DEMO_DT)
    np.testing.assert_array_equal(a.landing, b.landing)
    np.testing.assert_array_equal(a.ball, b.ball)
    again = ds.demonstrate(demos[0].target)
    np.testing.assert_array_equal(again.q, demos[0].q)


@pytest.mark.parametrize(
    ("landing", "hits", "forbidden", "ok"),
    [
        ((-0.60 + 0.039, st.BALL_XY[1] - 0.049), 1, 0, True),  # inside both tolerances
        ((-0.60 - 0.039, st.BALL_XY[1] + 0.049), 1, 0, True),
        ((-0.60 + 0.041, st.BALL_XY[1]), 1, 0, False),  # too long
        ((-0.60 - 0.041, st.BALL_XY[1]), 1, 0, False),  # too short
        ((-0.60, st.BALL_XY[1] + 0.051), 1, 0, False),  # off the line
        ((-0.60, st.BALL_XY[1]), 2, 0, False),  # struck twice
        ((-0.60, st.BALL_XY[1]), 0, 0, False),  # never struck
        ((-0.60, st.BALL_XY[1]), 1, 1, False),  # the robot touched the stand / floor / ball
        (None, 1, 0, False),  # did not land
    ],
)
def test_success_criterion_on_hand_made_outcomes(landing, hits, forbidden, ok):
    assert st.is_success(landing, -0.60, hits, forbidden) is ok
    out = st.StrikeOutcome(None if landing is None else np.array(landing), hits,
                           [("stand", "stick", 0.9)] * forbidden)
    assert out.success(-0.60) is ok


def test_ballistic_landing_closed_form():
    p, v, g = np.array([0.1, 0.2, 0.3]), np.array([-1.0, 0.5, 2.0]), 9.81
    t = (2.0 + np.sqrt(4.0 + 2 * g * (0.3 - st.BALL_RADIUS))) / g
    np.testing.assert_allclose(st._ballistic_landing(p, v, g), [0.1 - t, 0.2 + 0.5 * t])


def test_bad_input_named_errors(scene):
    with pytest.raises(ValueError, match="landing"):
        st.is_success([0.1, 0.2, 0.3], -0.5, 1, 0)
    with pytest.raises(ValueError, match="speed"):
        st.strike_trajectory([0.0, 0.1], np.zeros(7), np.zeros(7), -1.0)
    with pytest.raises(ValueError, match="target_x"):
        ds.demonstrate(-5.0)
    with pytest.raises(UnreachablePoseError):
        st.contact_pose(scene, 1.5)


def test_execute_monitor_stops_the_run_early(scene, demos):
    from tpdmp.sim import execute

    calls = []

    def stop_after_50(data):
        calls.append(data.time)
        return len(calls) == 50

    ex = execute(scene, demos[0].q, ds.DEMO_DT, bodies=["ball"], record_every=10,
                 monitor=stop_after_50)
    assert len(calls) == 50
    assert ex.t.shape == (5,) and ex.q.shape == (5, 7) and ex.body_pos["ball"].shape == (5, 3)
    np.testing.assert_allclose(ex.t, np.arange(5) * 0.01, atol=1e-12)


def test_linear_blend_is_exact_on_the_demos_and_names_bad_input():
    q = np.arange(14.0).reshape(2, 7)
    a = ds.StrikeDemo(-0.5, 0.0, 1.0, q, np.zeros(2))
    b = ds.StrikeDemo(-0.7, 0.0, 1.0, 3.0 * q, np.zeros(2))
    np.testing.assert_array_equal(ds.linear_blend([a, b], -0.5), q)
    np.testing.assert_allclose(ds.linear_blend([a, b], -0.6), 2.0 * q)
    with pytest.raises(ValueError, match="target_x"):
        ds.linear_blend([a, b], float("nan"))
    with pytest.raises(ValueError, match="different targets"):
        ds.linear_blend([a, a], -0.6)
