"""Simulated iiwa (tpdmp.sim): kinematics, IK, servo execution, contacts, rendering."""

from __future__ import annotations

import zlib

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("pybullet_data")

from tpdmp.sim import (  # noqa: E402
    RenderingUnavailable,
    UnreachablePoseError,
    build_scene,
    execute,
    ik_path,
    planar_rotations,
    render,
    solve_ik,
    write_png,
)

TOOL = ('<body name="stick" pos="0 0 0.045"><geom type="cylinder" size="0.015 0.1" pos="0 0 0.1" '
        'mass="0.3"/><site name="tip" pos="0 0 0.2"/></body>')
BOX = ('<body name="box" pos="0.5 0.5 0.2"><freejoint/>'
       '<geom type="box" size="0.02 0.02 0.02" mass="0.05"/></body>')


@pytest.fixture(scope="module")
def scene():
    return build_scene(tool_xml=TOOL, world_xml=BOX)


def _iiwa14_link7(q):
    """Link 7's frame from the iiwa 14 datasheet geometry, independent of the MJCF: joint axes
    z, y, z, -y, z, y, z, offsets along the local z of 0.1575, 0.2025, 0.2045, 0.2155, 0.1845,
    0.2155, 0.081 m (0.36 / 0.42 / 0.40 m between the shoulder, elbow and wrist)."""
    from scipy.spatial.transform import Rotation

    p, R = np.zeros(3), np.eye(3)
    for off, axis, sign, qi in zip((0.1575, 0.2025, 0.2045, 0.2155, 0.1845, 0.2155, 0.081),
                                   "zyzyzyz", (1, 1, 1, -1, 1, 1, 1), q, strict=True):
        p = p + R[:, 2] * off
        R = R @ Rotation.from_euler(axis, sign * qi).as_matrix()
    return p, R


def test_forward_kinematics_equals_the_datasheet_chain(scene):
    rng = np.random.default_rng(5)
    for q in [np.array([0.3, 0.5, 0.0, -1.2, 0.0, 0.8, 0.0]), *rng.uniform(-1.5, 1.5, (4, 7))]:
        d = scene.new_data(q)
        p, R = _iiwa14_link7(q)
        body = scene.body_id("lbr_iiwa_link_7")
        np.testing.assert_allclose(d.xpos[body], p, atol=1e-12)
        np.testing.assert_allclose(d.xmat[body].reshape(3, 3), R, atol=1e-12)
    pos, rot = scene.site_pose(q, "flange")
    np.testing.assert_allclose(pos, d.xpos[scene.body_id("lbr_iiwa_link_7")] + 0.045 * rot[:, 2],
                               atol=1e-12)
    np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-12)


def test_ik_reaches_reachable_poses_within_1mm(scene):
    rng = np.random.default_rng(3)
    for _ in range(5):
        q_true = scene.home + rng.uniform(-0.6, 0.6, 7)
        pos, rot = scene.site_pose(q_true, "tip")
        q, ep, er = solve_ik(scene, "tip", pos, rot)
        pos2, rot2 = scene.site_pose(q, "tip")          # independent check of the returned q
        assert np.linalg.norm(pos2 - pos) < 1e-3 and ep < 1e-3
        assert np.arccos(np.clip((np.trace(rot2.T @ rot) - 1) / 2, -1, 1)) < 1e-2
        assert np.all(q >= scene.q_lower) and np.all(q <= scene.q_upper)


def test_ik_refuses_unreachable_pose(scene):
    with pytest.raises(UnreachablePoseError) as err:
        solve_ik(scene, "tip", [0.0, -1.6, 0.3])        # 1.6 m away; the arm reaches ~1.2 m
    assert err.value.pos_error > 0.3
    with pytest.raises(ValueError, match="unknown site"):
        solve_ik(scene, "nosuchsite", [0.0, 0.5, 0.3])


def test_ik_path_reports_residuals_and_strict_refusal(scene):
    n = 60
    u = np.linspace(0, 1, n)
    P = np.stack([0.15 - 0.3 * u, -0.55 + 0.05 * np.sin(np.pi * u), np.full(n, 0.05)], axis=1)
    R = planar_rotations(-np.pi / 2 + 0.3 * np.sin(np.pi * u))
    q0, _, _ = solve_ik(scene, "tip", P[0], R[0], q0=[-1.5, 0.8, 0, -1.2, 0, 1.1, 0])
    path = ik_path(scene, "tip", P, R, q0=q0)
    assert path.q.shape == (n, 7) and path.max_pos_error < 1e-3 and path.max_rot_error < 1e-2
    for i in (0, n // 2, n - 1):
        np.testing.assert_allclose(scene.site_pose(path.q[i], "tip")[0], P[i], atol=1e-3)
    assert path.min_limit_margin > 0
    far = P.copy()
    far[40:] += [0.0, -1.5, 0.0]
    with pytest.raises(UnreachablePoseError) as err:
        ik_path(scene, "tip", far, R, q0=q0)
    assert err.value.index == 40
    loose = ik_path(scene, "tip", far, R, q0=q0, strict=False)
    assert loose.pos_error[39] < 1e-3 and loose.pos_error[45] > 0.3


@pytest.fixture(scope="module")
def executions(scene):
    t = np.linspace(0, 1.5, 151)
    s = 0.5 - 0.5 * np.cos(np.pi * t / 1.5)
    q_traj = scene.home + np.outer(s, [0.8, -0.3, 0.4, 0.5, -0.6, 0.4, 1.0])
    return q_traj, execute(scene, q_traj, 0.01, bodies=["box"], sites=["tip"], settle=0.3), \
        execute(scene, q_traj, 0.01, feedforward=False, settle=0.3)


def test_servo_tracks_with_feedforward_and_respects_torque_limits(scene, executions):
    q_traj, ex, pd = executions
    assert ex.t[0] == 0 and ex.q.shape == ex.q_des.shape == (len(ex.t), 7)
    np.testing.assert_allclose(ex.q_des[0], q_traj[0])
    np.testing.assert_allclose(ex.q_des[-1], q_traj[-1])
    assert ex.max_tracking_error < 2e-3                  # within 2 mrad at every record step
    assert pd.max_tracking_error > 3 * ex.max_tracking_error   # the feed-forward matters
    assert np.all(np.abs(ex.tau) <= scene.force_limit + 1e-9)
    # the recorded tip follows the forward kinematics of the measured joints
    np.testing.assert_allclose(ex.site_pos["tip"][-1], scene.site_pose(ex.q[-1], "tip")[0],
                               atol=1e-9)


def test_execution_records_contacts_and_object_poses(executions):
    _, ex, _ = executions
    z = ex.body_pos["box"][:, 2]
    assert z[0] == pytest.approx(0.2) and z[-1] == pytest.approx(0.02, abs=2e-3)   # fell, rests
    first, last = ex.contacts[("box", "world")]
    # free fall from 0.18 m above contact: t = sqrt(2 h / g) = 0.19 s
    assert first == pytest.approx(np.sqrt(2 * 0.18 / 9.81), abs=0.02) and last == pytest.approx(ex.t[-1])
    assert ex.in_contact("world", "box") and not ex.in_contact("stick", "box")


def test_free_body_placement(scene):
    q = np.repeat(scene.home[None], 5, axis=0)
    ex = execute(scene, q, 0.01, bodies=["box"], free_bodies={"box": [0.3, 0.6, 0.02]}, settle=0.1)
    np.testing.assert_allclose(ex.body_pos["box"][0], [0.3, 0.6, 0.02], atol=1e-12)
    with pytest.raises(ValueError, match="no free joint"):
        execute(scene, q, 0.01, free_bodies={"stick": [0, 0, 0]})


def test_build_scene_rejects_bad_input():
    with pytest.raises(ValueError, match="tool_xml"):
        build_scene(tool_xml="<body><geom ")
    with pytest.raises(ValueError, match="kp"):
        build_scene(kp=[1.0, 2.0])
    with pytest.raises(ValueError, match="MuJoCo rejected"):
        build_scene(world_xml='<geom type="nosuchtype"/>')


def test_render_png(scene, tmp_path):
    try:
        img = render(scene, width=160, height=120)
    except RenderingUnavailable as exc:
        pytest.skip(str(exc))
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8 and img.std() > 5
    path = tmp_path / "frame.png"
    write_png(img, path)
    raw = path.read_bytes()
    assert raw[:8] == b"\x89PNG\r\n\x1a\n"
    # decode our own IDAT (filter 0 rows) and compare with the image
    idat = raw[raw.index(b"IDAT") + 4: raw.index(b"IEND") - 8]
    rows = np.frombuffer(zlib.decompress(idat), np.uint8).reshape(120, 1 + 160 * 3)
    np.testing.assert_array_equal(rows[:, 1:].reshape(120, 160, 3), img)


# ------------------------------------------------------------------------------------------------
# sweeping: demonstrations, grid, error, and the physics of every demo
from tpdmp.datasets.sweeping import (  # noqa: E402
    BOX_X,
    BOX_Y,
    COLLECTION,
    START,
    path_distance,
    sweeping_demos,
    sweeping_grid,
)


def test_sweeping_demos_match_the_paper_setup():
    demos, task = sweeping_demos()
    assert len(demos) == 4 and task.shape == (4, 2)
    np.testing.assert_allclose(task.min(axis=0), [BOX_X[0], BOX_Y[0]])
    np.testing.assert_allclose(task.max(axis=0), [BOX_X[1], BOX_Y[1]])
    for d, T in zip(demos, task, strict=True):
        assert d.shape == (501, 3)                              # 5 s at 10 ms
        np.testing.assert_allclose(d[0], [*START, np.pi], atol=1e-9)
        np.testing.assert_allclose(d[-1], [*COLLECTION, np.pi], atol=1e-9)
        v = np.diff(d, axis=0) / 0.01
        assert np.abs(v[0]).max() < 1e-3 and np.abs(v[-1]).max() < 1e-3   # rest at both ends
        assert path_distance(d, T) < 1e-4                       # the teacher goes through the trash
        assert np.abs(np.diff(d[:, 2])).max() < 0.05            # yaw continuous (no 2 pi wraps)


def test_sweeping_grid_and_interpolation_split():
    grid, interp = sweeping_grid()
    assert grid.shape == (25, 2) and interp.sum() == 15
    np.testing.assert_allclose(grid.min(axis=0), [-0.0358, -0.6045])
    np.testing.assert_allclose(grid.max(axis=0), [0.0491, -0.3895])
    # the outer rows (6.45 cm beyond the box in y) are the extrapolation points
    np.testing.assert_array_equal(~interp, np.isin(grid[:, 1], [-0.6045, -0.3895]))


def test_path_distance_point_to_segment():
    path = np.array([[0.0, 0.0, 9.0], [1.0, 0.0, 9.0], [1.0, 1.0, 9.0]])
    assert path_distance(path, [0.5, -0.3]) == pytest.approx(0.3)
    assert path_distance(path, [1.4, 0.5]) == pytest.approx(0.4)
    assert path_distance(path, [-3.0, 4.0]) == pytest.approx(5.0)   # beyond the first vertex


@pytest.fixture(scope="module")
def demo_sweeps():
    from tpdmp.sim.sweeping import run_sweep

    demos, task = sweeping_demos()
    return [run_sweep(d, T) for d, T in zip(demos, task, strict=True)], run_sweep(demos[2], [0.0, -0.6045])


def test_every_demo_sweeps_the_trash_into_the_dustpan(demo_sweeps):
    from tpdmp.sim.sweeping import in_dustpan

    outcomes, _ = demo_sweeps
    for o in outcomes:
        assert o.touched and o.success and in_dustpan(o.final_trash)
        assert o.ik_pos_error < 1e-3 and o.limit_margin > 0.05 and o.tracking_error < 5e-3
        assert o.distance < 0.04


def test_a_sweep_that_misses_the_trash_fails(demo_sweeps):
    _, miss = demo_sweeps          # the demo for y = -0.454 with the trash 15 cm further away
    assert not miss.touched and not miss.success
    np.testing.assert_allclose(miss.final_trash, [0.0, -0.6045], atol=1e-3)


# ------------------------------------------------------------------------------------------------
# the sweeping experiment on the harness (fast methods, no physics) and the physics collector
@pytest.fixture(scope="module")
def sweeping_result():
    from tpdmp.experiments._harness import run_experiment

    return run_experiment("sweeping", methods=["GMR1S", "LWR2S", "GPR2S", "TP-GMM", "Linear2S"],
                          options={"no_physics": True})


def test_sweeping_experiment_cases_and_paper_trend(sweeping_result):
    res = sweeping_result
    grid, interp = sweeping_grid()
    for m in ("LWR2S", "Linear2S"):
        assert res.run(m).failure is None
        assert len(res.values(m, "error", ("interp",))) == 15
        assert len(res.values(m, "error", ("extrap",))) == 10
        assert len(res.values(m, "error", ("own",))) == 4
        paths = res.extra["arrays"][m]["paths"]
        assert paths.shape == (25, 501, 3)
        # every generated sweep starts and ends where the demonstrations do
        np.testing.assert_allclose(paths[:, 0, :2], np.broadcast_to(START, (25, 2)), atol=1e-9)
        np.testing.assert_allclose(paths[:, -1, :2], np.broadcast_to(COLLECTION, (25, 2)),
                                   atol=5e-3)
        assert np.all(np.isnan(res.values(m, "success")))      # physics not run
    # paper: the baselines' errors grow away from the demonstrated box
    assert res.stat("LWR2S", "error", ("extrap",)) > 2 * res.stat("LWR2S", "error", ("interp",))
    titles = [t.title for t in res.tables]
    assert len(titles) == 1 and titles[0].startswith("Table 4")
    assert any("does not contain Table 4" in n.text for n in res.tables[0].notes)


def test_sweeping_gmr1s_extrapolates_best_of_the_fast_paper_baselines(sweeping_result):
    # paper Sect. 6.2.1: GMR1S has the lowest extrapolation error (GPR1S is left out: too slow
    # to fit here; `tpdmp bench sweeping` compares it)
    res = sweeping_result
    g = res.stat("GMR1S", "error", ("extrap",))
    for m in ("LWR2S", "GPR2S", "TP-GMM"):
        assert g < res.stat(m, "error", ("extrap",)), m
    assert res.stat("GMR1S", "error", ("own",), "max") < 1e-3     # the demos are given back


def test_execute_paths_reports_unexecutable_paths_as_nan():
    from tpdmp.experiments.sweeping import execute_paths

    demos, task = sweeping_demos()
    bad = np.full_like(demos[0], np.nan)
    ph = execute_paths([demos[1], bad], [task[1], task[0]])
    assert ph["success"][0] == 1.0 and ph["touched"][0] == 1.0 and np.isnan(ph["success"][1])
    assert ph["trash_path"].shape[0] == 2 and np.all(np.isnan(ph["final_trash"][1]))
    assert ph["ik_pos_error"][0] < 1e-3


def test_in_dustpan_checks_the_box_and_names_a_bad_point():
    from tpdmp.datasets.sweeping import DUSTPAN_X, DUSTPAN_Y
    from tpdmp.sim.sweeping import in_dustpan

    cx, cy = np.mean(DUSTPAN_X), np.mean(DUSTPAN_Y)
    assert in_dustpan([cx, cy])
    assert not in_dustpan([DUSTPAN_X[1] + 0.01, cy]) and not in_dustpan([cx, DUSTPAN_Y[0] - 0.01])
    for bad in ([cx], [cx, cy, 0.0], [cx, np.nan]):  # a 3-vector used to be read as its x, y
        with pytest.raises(ValueError, match="xy"):
            in_dustpan(bad)
