"""Validation families (tpdmp.datasets.families): shapes, the fixed split, ground truth, metrics."""

from __future__ import annotations

import numpy as np
import pytest

from tpdmp.datasets import families as fam
from tpdmp.datasets.families import FAMILY_NAMES, evaluate, families, get_family, summarize

#: the split as written into the module before any tuning; a change here is a change of protocol
SPLIT = {
    "via3d": "tune", "joint7_goal": "tune", "wave4": "tune", "box2d": "tune",
    "swing_up": "tune", "via3t6": "tune", "grid2d": "validate", "strike7": "validate",
    "slide1": "validate", "fold": "validate", "target3": "validate", "joint7_2d": "validate",
    "sweeping": "validate", "striking": "validate",  # the robot experiments' demos
}
#: the striking family needs MuJoCo (the ``sim`` extra); without it that family is not tested
try:
    import mujoco  # noqa: F401
    NAMES = FAMILY_NAMES
except ImportError:  # pragma: no cover - depends on the installed extras
    NAMES = tuple(n for n in FAMILY_NAMES if n != "striking")
ALL = [get_family(n) for n in NAMES]
SYNTHETIC = [f for f in ALL if f.experiment is None]


def _normalized(t: np.ndarray) -> np.ndarray:
    return (t - t[0]) / (t[-1] - t[0])


def test_split_is_fixed_and_families_select_it():
    assert tuple(SPLIT) == FAMILY_NAMES
    assert {f.name: f.half for f in ALL} == {n: SPLIT[n] for n in NAMES}
    assert [f.name for f in families("tune")] == [n for n, h in SPLIT.items() if h == "tune"]
    if NAMES == FAMILY_NAMES:
        assert [f.name for f in families("validate")] == [
            n for n, h in SPLIT.items() if h == "validate"]
    assert len(ALL) >= 10


def test_split_is_balanced_across_properties():
    def covered(half, key):
        return {key(f) for f in families(half)}

    for key, required in (
        (lambda f: f.n_dofs, {1, 2, 3, 7}),
        (lambda f: f.n_task_dims, {1, 2, 3}),
        (lambda f: f.n_demos, {2, 3, 4, 6}),
    ):
        for half in fam.HALVES:
            assert required <= covered(half, key), (half, required)
    for prop in fam.PROPERTIES:
        for half in fam.HALVES:
            assert any(prop in f.properties for f in families(half)), (half, prop)


@pytest.mark.parametrize("f", ALL, ids=NAMES)
def test_shapes_and_invariants(f):
    D, n_dofs = f.n_task_dims, f.n_dofs
    assert f.task.shape == (f.n_demos, D)
    assert len(f.times) == f.n_demos
    for d, t in zip(f.demos, f.times, strict=True):
        assert d.shape == (t.shape[0], n_dofs) and t[0] == 0.0 and np.all(np.diff(t) > 0)
        assert np.all(np.isfinite(d))
    n_eval = f.eval_task.shape[0]
    assert f.eval_task.shape == (n_eval, D) and len(f.eval_kind) == n_eval
    assert set(f.eval_kind) == {"interp", "extrap"}
    assert f.truth.shape == (n_eval, len(f.truth_times), n_dofs)
    assert len(f.truth_times) == max(len(t) for t in f.times)
    assert f.duration == pytest.approx(np.mean([t[-1] for t in f.times]))
    assert f.dof_ranges.shape == (n_dofs,) and np.all(f.dof_ranges > 0)
    assert np.all(f.own_tolerance >= fam.ABS_TOL)
    assert set(f.units.split(" and ")) <= {"m", "rad"} and f.half in fam.HALVES
    assert set(f.properties) <= set(fam.PROPERTIES)
    assert ("linear" in f.properties) != ("nonlinear" in f.properties)
    assert ("goal" in f.properties) == f.goal_as_task_param
    with pytest.raises(ValueError):
        f.truth.flat[0] = 1.0  # read-only: the cached family cannot be changed by a user


@pytest.mark.parametrize("f", SYNTHETIC, ids=[f.name for f in SYNTHETIC])
def test_interp_inside_box_extrap_reaches_half_the_range(f):
    lo, hi = f.task.min(axis=0), f.task.max(axis=0)
    z = (f.eval_task - lo) / (hi - lo)
    inside = np.all((z > -1e-9) & (z < 1 + 1e-9), axis=1)
    np.testing.assert_array_equal(inside, f.interp)
    excess = np.maximum(-z, z - 1).max(axis=1)
    assert excess[f.extrap].min() > 0.05
    assert excess.max() == pytest.approx(fam.EXTRAP_REACH)
    if f.n_task_dims == 2:
        assert len(f.eval_task) == 25  # the 5x5 grid


@pytest.mark.parametrize("f", ALL, ids=NAMES)
def test_truth_at_a_demos_task_is_that_demo(f):
    for d, t, T in zip(f.demos, f.times, f.task, strict=True):
        x = f.generator(T, _normalized(t))
        if "noise" in f.properties:
            res = d - x
            assert abs(res.std() / f.noise_std - 1) < 0.1 and abs(res.mean()) < 2e-4
        elif "upsampled" in f.properties:
            knots = slice(None, None, 10)  # the 10 ms samples are the recorded ones
            np.testing.assert_allclose(d[knots], x[knots], rtol=0, atol=1e-12)
            # between them, linear interpolation: within 1 % of the range, not equal
            dev = np.abs(d - x).max(axis=0)
            assert np.all(dev < 0.01 * f.dof_ranges) and dev.max() > 1e-7
        else:
            np.testing.assert_allclose(d, x, rtol=0, atol=1e-12)
    # the ground truth of an evaluation task is the generator there
    i = len(f.eval_task) - 1
    np.testing.assert_array_equal(f.truth[i], f.ground_truth(f.eval_task[i]))


@pytest.mark.parametrize("f", ALL, ids=NAMES)
def test_motions_start_and_end_at_rest_from_a_fixed_start(f):
    h = 1e-4
    for T in np.vstack([f.task, f.eval_task]):
        x = f.generator(T, np.array([0.0, h, 1.0 - h, 1.0]))
        v0, v1 = (x[1] - x[0]) / h, (x[3] - x[2]) / h
        assert np.all(np.abs(v0) < 1e-4 * f.dof_ranges)
        assert np.all(np.abs(v1) < 1e-4 * f.dof_ranges)
    starts = f.truth[:, 0]
    np.testing.assert_allclose(starts, np.broadcast_to(starts[0], starts.shape), atol=1e-12)


@pytest.mark.parametrize("f", ALL, ids=NAMES)
def test_goals_move_with_T_exactly_where_claimed(f):
    ends = f.truth[:, -1]
    spread = np.ptp(ends, axis=0) / f.dof_ranges
    if f.goal_as_task_param:
        assert spread.max() > 0.2
    else:
        assert spread.max() < 1e-12


@pytest.mark.parametrize("f", ALL, ids=NAMES)
def test_linear_families_are_affine_in_T_and_nonlinear_ones_are_not(f):
    X = np.hstack([np.ones((len(f.eval_task), 1)), f.eval_task])
    Y = f.truth.reshape(len(f.eval_task), -1)
    coef = np.linalg.lstsq(X, Y, rcond=None)[0]
    res = np.abs(Y - X @ coef).reshape(f.truth.shape).max(axis=(0, 1)) / f.dof_ranges
    if "linear" in f.properties:
        assert res.max() < 1e-9
    else:
        assert res.max() > 0.02  # at least 2 % of a DOF's range away from the best affine fit


def test_property_claims_durations_noise_upsampling():
    for f in ALL:
        durs = np.array([t[-1] for t in f.times])
        assert (np.ptp(durs) > 0.1) == ("durations" in f.properties), f.name
        assert (f.noise_std == 1e-3) == ("noise" in f.properties), f.name
        dts = np.array([np.diff(t).mean() for t in f.times])
        if "upsampled" in f.properties:
            np.testing.assert_allclose(durs, 1.5)
            np.testing.assert_allclose(dts, 1e-3)  # 10 ms samples, 10x up-sampled
            assert all(len(t) == 1501 for t in f.times)


def test_deterministic_and_cached():
    assert get_family("box2d") is get_family("box2d")
    again = fam._BUILDERS["box2d"]()
    for a, b in zip(again.demos, get_family("box2d").demos, strict=True):
        np.testing.assert_array_equal(a, b)


def test_bad_names_raise():
    with pytest.raises(ValueError, match="name"):
        get_family("nope")
    with pytest.raises(ValueError, match="half"):
        families("train")
    with pytest.raises(ValueError, match="task"):
        get_family("via3d").ground_truth([0.1, 0.2])


class _Oracle:
    """Returns the ground truth (plus a constant offset) on a grid of its own length."""

    def __init__(self, f, offset=0.0, n=None):
        self.f, self.offset, self.n = f, offset, n

    def generate(self, T, start=None, goal=None, return_velocities=False):
        n = self.n or len(self.f.truth_times)
        x = self.f.ground_truth(T, n) + self.offset
        return np.linspace(0.0, 2.0, n), x, np.zeros_like(x)


@pytest.mark.parametrize("name", ["via3d", "fold", "box2d"])
def test_metrics_zero_for_the_truth_and_equal_to_an_offset(name):
    f = get_family(name)
    e = evaluate(_Oracle(f), f)
    assert e["eval_max"].max() < 1e-12 and e["end_pos"].max() < 1e-12
    # own demos of other lengths are compared after linear interpolation: use a fine grid
    e = evaluate(_Oracle(f, n=20001), f)
    own_expected = 4.5 * f.noise_std + 1e-8  # noise-free: exact; noisy: the noise itself
    assert e["own"].max() < own_expected
    s = summarize(evaluate(_Oracle(f, offset=0.002, n=3001), f), f)
    for key in ("interp", "extrap", "interp_worst", "extrap_worst", "end_pos", "end_goal"):
        assert s[key] == pytest.approx(0.002, abs=1e-6)  # finer grid: interpolated back
    assert s["interp_mean"] == pytest.approx(0.002, abs=1e-6)
    assert s["interp_rel"] == pytest.approx((0.002 / f.dof_ranges).max(), rel=1e-3)
    assert s["own_ok"] == 0.0 or 0.002 <= f.own_tolerance.max()


def test_summary_reductions_follow_their_definitions():
    """Distinct values per demo, task and DOF (an offset is the same under max and mean): own
    and end are the worst, interp / extrap the mean over tasks of the worst DOF."""
    f = get_family("via3d")
    rng = np.random.default_rng(0)
    n_eval = len(f.eval_task)
    e = {k: rng.uniform(0.0, 1e-3, (n_eval, f.n_dofs))
         for k in ("eval_max", "eval_mean", "end_pos", "end_goal", "end_vel")}
    e["own"] = e["own_clean"] = rng.uniform(0.0, 1e-3, (f.n_demos, f.n_dofs))
    s = summarize(e, f)
    for key in ("own", "own_clean", "end_pos", "end_goal", "end_vel"):
        assert s[key] == e[key].max()
    assert s["own_rel"] == (e["own"] / f.dof_ranges).max()
    for kind, mask in (("interp", f.interp), ("extrap", f.extrap)):
        assert s[kind] == pytest.approx(np.mean([row.max() for row in e["eval_max"][mask]]))
        assert s[f"{kind}_worst"] == e["eval_max"][mask].max()
        assert s[f"{kind}_mean"] == pytest.approx(e["eval_mean"][mask].mean())
    assert s["own_ok"] == float(np.all(e["own"] <= f.own_tolerance))

def test_robot_families_are_the_experiments_demos_and_tasks():
    from tpdmp.datasets import sweeping as sw

    f = get_family("sweeping")
    demos, T = sw.sweeping_demos()
    np.testing.assert_array_equal(f.task, T)
    for a, b in zip(f.demos, demos, strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    grid, interp = sw.sweeping_grid()
    np.testing.assert_array_equal(f.eval_task, grid)
    np.testing.assert_array_equal(f.interp, interp)
    # the ground truth is the teacher's path through each evaluation trash position
    for i in (0, 12, 24):
        assert sw.path_distance(f.truth[i], grid[i]) < 1e-3
    if "striking" not in NAMES:
        return
    from tpdmp.datasets import striking as ds

    g = get_family("striking")
    assert g.upsample == ds.UPSAMPLE and g.goal_as_task_param
    np.testing.assert_array_equal(g.task[:, 0], ds.DEMO_TARGETS)
    np.testing.assert_array_equal(g.eval_task[:, 0], list(ds.TEST_TARGETS))
    assert g.eval_kind == ("interp", "extrap", "extrap")
    demos = ds.striking_demos()
    for a, d in zip(g.demos, demos, strict=True):
        np.testing.assert_allclose(a, d.q_learn, rtol=0, atol=1e-12)
    # the teacher's strike for the interpolation target lands there in the simulation
    assert abs(ds.landing_x(g.truth[0][:: ds.UPSAMPLE]) - g.eval_task[0, 0]) < 2e-3


class _GoalOracle(_Oracle):
    """The ground truth, aiming (by its own account) at a goal 3 units of 1e-3 off the true one."""

    def _predict_goal(self, T):
        return np.array([self.f.ground_truth(t, 2)[-1] + 3e-3 for t in np.atleast_2d(T)])


def test_end_point_against_the_models_own_goal_when_goals_are_learned():
    f = get_family("joint7_goal")
    s = summarize(evaluate(_GoalOracle(f), f), f)
    assert s["end_pos"] < 1e-12  # it ends on the true goal ...
    assert s["end_goal"] == pytest.approx(3e-3, abs=1e-12)  # ... not on the one it predicts
