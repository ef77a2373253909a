"""``infer_task``: the task parameters of a motion in progress (issue 19 item 4, tpdmp.estimators._infer)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from tpdmp import TPDMP
from tpdmp.baselines import Linear2S
from tpdmp.datasets.families import get_family
from tpdmp.estimators import _infer
from tpdmp.experiments.obstacle import obstacle_demos

TASK = np.array([[0.0903], [0.1598]])
SPREAD = float(TASK[1, 0] - TASK[0, 0])
#: the search stops at a step of XTOL spreads; with an exact model of the observed part the
#: residual at the truth is rounding (1e-16 of the range), which moves the minimum by about
#: 1e-16 / (|J| / range) spreads, far below XTOL; the difference quotient's error O(FD_STEP)
#: only changes the path, not the fixed point J^T r = 0 of an affine model (J is constant). So
#: 100 XTOL bounds both with room.
TOL_SPREADS = 100 * _infer.XTOL


def _quiet_fit(model, *args, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return model.fit(*args, **kw)


@pytest.fixture(scope="module")
def obstacle():
    """Two obstacle demos (x, y), T = the bump height: TPDMP and Linear2S fitted on them."""
    demos = obstacle_demos("bump")
    return {"TPDMP": _quiet_fit(TPDMP(n_components=2, n_input_components=10), demos, TASK),
            "Linear2S": _quiet_fit(Linear2S(), demos, TASK)}


def _part(t, x, frac):
    n = int(round(frac * (len(t) - 1))) + 1
    return t[:n], x[:n]


@pytest.mark.parametrize("name", ["TPDMP", "Linear2S"])
def test_affine_model_gives_the_closed_form_least_squares(obstacle, name):
    """With two demos both estimators' forcing terms are linear in T inside the demonstrated
    range (TPDMP: its linear prior through both demos' targets, nothing left for the mixture;
    Linear2S: weights linear in T), so on the observed part x(T) = x_a + theta (x_b - x_a)
    (checked first) and the least-squares estimate is the projection
    theta = <w (y - x_a), w (x_b - x_a)> / |w (x_b - x_a)|^2, w = 1 / range per DOF."""
    m = obstacle[name]
    t, xa = m.generate(TASK[0])
    _, xb = m.generate(TASK[1])
    _, xm = m.generate(TASK.mean(axis=0))
    n = 121  # 60 % of the 200 samples
    rng = np.ptp(m.positions_, axis=(0, 1))
    assert np.abs(xm[:n] - 0.5 * (xa[:n] + xb[:n])).max() <= 1e-12 * rng.max()  # the premise
    _, y = m.generate([0.12])
    y = y[:n].copy()
    y[:, 1] += 0.004 * np.sin(np.pi * t[:n] / t[n - 1])  # a misfit the model cannot follow
    y[:, 0] -= 0.002 * t[:n]
    w = 1.0 / rng
    v, d = (xb[:n] - xa[:n]) * w, (y - xa[:n]) * w
    theta = float(np.sum(v * d) / np.sum(v * v))
    expected = TASK[0, 0] + theta * SPREAD
    est = m.infer_task(t[:n], y)
    assert est.converged and est.path == "prefix" and est.n_used == n
    assert abs(est.task_params[0] - expected) <= TOL_SPREADS * SPREAD
    assert abs(expected - 0.12) > 0.01 * SPREAD  # the misfit moved it: not the trivial answer


@pytest.mark.parametrize("family, frac", [("fold", 0.3), ("slide1", 0.6), ("target3", 0.6)])
def test_own_motion_gives_its_task_back(family, frac):
    """A noise-free part of generate(T*) from the model itself gives T* back: a nonlinear 1-D
    family, one with goals learned (slide1) and a 3-D task (target3, goals learned)."""
    f = get_family(family)
    m = _quiet_fit(TPDMP(), f.demos, f.task, f.times, goal_as_task_param=f.goal_as_task_param)
    assert m.learns_goal_ == f.goal_as_task_param
    spread = np.ptp(f.task, axis=0)
    for T in f.eval_task[f.interp][:3]:
        t, x = m.generate(T, start=f.truth[0][0])
        est = m.infer_task(*_part(t, x, frac))
        assert est.path == "prefix"
        np.testing.assert_array_less(np.abs(est.task_params - T), TOL_SPREADS * spread)
        assert est.distance == 0.0


def test_part_into_the_terminal_correction_takes_the_generate_path():
    """The last tenth of a TPDMP motion has the terminal correction, which the batched rollout
    of the part does not: the check against generate catches it and the search is redone on
    generate, which gives the task back as exactly."""
    f = get_family("fold")
    m = _quiet_fit(TPDMP(), f.demos, f.task, f.times)
    assert m.terminal_correction and m.terminal_correction_
    T = f.eval_task[f.interp][4]
    t, x = m.generate(T)
    est = m.infer_task(*_part(t, x, 0.97))
    assert est.path == "generate"
    assert abs(est.task_params[0] - T[0]) <= TOL_SPREADS * np.ptp(f.task)
    est60 = m.infer_task(*_part(t, x, 0.6))
    assert est60.path == "prefix"


def test_white_noise_sd_and_coverage_match_least_squares_theory(obstacle):
    """Affine model plus white noise sigma in every DOF: theta_hat - theta* is Gaussian with
    sd sigma_T = sigma |w^2 v| / |w v|^2 (w, v as in the closed-form test, w known), and the
    stated sd estimates it (the lag-1 products are 0 +- sigma^2 sqrt(n - 1), so the smooth part
    is 0 in about 98 % of draws). Over 300 seeded draws: the empirical sd of the estimates is
    within 15 % of sigma_T (its relative standard error is 1 / sqrt(2 * 300) = 4 %; 15 % is 3.7
    of them); the median stated sd within 5 % (a variance from 120 first differences has a
    relative sd of sqrt(3 / 120) = 16 %, 8 % for the sd, so the median of 300 has a standard
    error under 1 %; the known start sample biases it by -1/240); and +-2 sd holds the truth
    in 90-99 % (nominal 95.4 %, binomial sd 1.2 %)."""
    m = obstacle["Linear2S"]
    t, xa = m.generate(TASK[0])
    _, xb = m.generate(TASK[1])
    T0, n, sigma = 0.125, 121, 2e-3
    _, x0 = m.generate([T0])
    w = 1.0 / np.ptp(m.positions_, axis=(0, 1))
    v = (xb[:n] - xa[:n]) * w
    sd_theory = sigma * float(np.sqrt(np.sum((v * w) ** 2))) / float(np.sum(v * v)) * SPREAD
    gen = np.random.default_rng(19)
    est, sds = [], []
    for _ in range(300):
        y = x0[:n] + gen.normal(0.0, sigma, (n, 2))
        y[0] = x0[0]  # the start is known exactly (it is the model's start)
        e = m.infer_task(t[:n], y, uncertainty="residual")
        est.append(e.task_params[0])
        sds.append(e.sd[0])
    est, sds = np.array(est), np.array(sds)
    assert abs(np.std(est) / sd_theory - 1.0) <= 0.15
    assert abs(np.median(sds) / sd_theory - 1.0) <= 0.05
    cover = float(np.mean(np.abs(est - T0) <= 2.0 * sds))
    assert 0.90 <= cover <= 0.99


def test_calibrated_uncertainty_is_never_smaller(obstacle):
    """'calibrated' adds a positive semi-definite term to the residual's covariance."""
    f = get_family("fold")
    m = _quiet_fit(TPDMP(), f.demos, f.task, f.times)
    xs = f.truth[f.interp][3]
    t = f.truth_times
    a = m.infer_task(*_part(t, xs, 0.3), uncertainty="residual")
    b = m.infer_task(*_part(t, xs, 0.3), uncertainty="calibrated")
    assert np.array_equal(a.task_params, b.task_params)
    assert np.all(np.linalg.eigvalsh(b.cov - a.cov) >= -1e-12 * np.abs(b.cov).max())
    assert b.sd[0] > a.sd[0]


def test_a_direction_the_motion_does_not_depend_on_has_infinite_sd():
    """Four demos at the corners of a 2-D task box whose motion depends on T[0] only: T[1] is not
    determined by any part of it (Linear2S: its weights regress exactly on T[0]; the
    coefficient of T[1] is 0 to rounding). Its sd is infinite, the estimate stays at the
    centre, and T[0] is still found."""
    u = np.linspace(0.0, 1.0, 101)
    mj = 10 * u**3 - 15 * u**4 + 6 * u**5
    task = np.array([[0.1, 0.0], [0.2, 0.0], [0.1, 1.0], [0.2, 1.0]])
    demos = [np.stack([0.5 * mj, T[0] * np.sin(np.pi * mj) ** 2], axis=1) for T in task]
    m = _quiet_fit(Linear2S(), demos, task)
    t, x = m.generate([0.14, 0.3])
    est = m.infer_task(*_part(t, x, 0.5))
    assert np.isinf(est.sd[1]) and np.isfinite(est.sd[0])
    assert est.identifiable.tolist() == [True, False]
    assert abs(est.task_params[1] - 0.5) <= 1e-9
    assert abs(est.task_params[0] - 0.14) <= 1e-6 * 0.1


def test_an_undetermined_direction_falls_back_to_the_demos_mean():
    """As above with a fifth demo at T[1] = 1: the demos' mean T[1] is 0.6, the box centre 0.5.
    The estimate takes the demos' mean along the direction the part does not determine, says
    so (identifiable False), and still finds T[0] (the residual does not depend on T[1], so
    the refit on the determined direction ends where the full search did)."""
    u = np.linspace(0.0, 1.0, 101)
    mj = 10 * u**3 - 15 * u**4 + 6 * u**5
    task = np.array([[0.1, 0.0], [0.2, 0.0], [0.1, 1.0], [0.2, 1.0], [0.15, 1.0]])
    demos = [np.stack([0.5 * mj, T[0] * np.sin(np.pi * mj) ** 2], axis=1) for T in task]
    m = _quiet_fit(Linear2S(), demos, task)
    t, x = m.generate([0.14, 0.3])
    for unc in _infer.UNCERTAINTIES:
        est = m.infer_task(*_part(t, x, 0.5), uncertainty=unc)
        assert est.identifiable.tolist() == [True, False]
        assert abs(est.task_params[1] - 0.6) <= 1e-12
        assert abs(est.task_params[0] - 0.14) <= 1e-6 * 0.1



@pytest.fixture(scope="module")
def fold_part():
    """TPDMP on the fold family and the first 40 % of a ground-truth motion plus noise (so the
    calibrated model error, the weighting and the identifiability rule all matter)."""
    f = get_family("fold")
    m = _quiet_fit(TPDMP(), f.demos, f.task, f.times)
    xs = f.truth[f.interp][2]
    t, x = _part(f.truth_times, xs, 0.4)
    x = x + np.random.default_rng(7).normal(0.0, 1e-3, x.shape)
    return m, t, x


def _same_estimate(a, b):
    """Bit equality of every field of two TaskEstimates."""
    for fa, fb in zip(a, b, strict=True):
        assert np.array_equal(np.asarray(fa), np.asarray(fb))


#: settings unlike the defaults in every field
OTHER = _infer.make_settings(shapes="same-sign", scale=1.5, weights="band", identify="white")


def test_settings_in_concurrent_threads_give_their_serial_results(fold_part):
    """Two threads, each calling infer_task several times with its own settings (the default
    and OTHER), started together: every result equals the serial one of its settings bit for
    bit (same operations on the same inputs in one process). With the settings read from
    module globals (the old design, a tune run assigning them) one thread's assignment would
    change the other's results."""
    import threading

    m, t, x = fold_part
    serial = {k: _infer.infer_task(m, t, x, settings=st)
              for k, st in (("default", _infer.DEFAULT_SETTINGS), ("other", OTHER))}
    assert not np.array_equal(serial["default"].sd, serial["other"].sd)  # they differ
    assert not np.array_equal(serial["default"].task_params, serial["other"].task_params)
    _same_estimate(serial["default"], m.infer_task(t, x))  # the public method's defaults
    results: dict[str, list] = {"default": [], "other": []}
    barrier = threading.Barrier(2)

    def run(key, st):
        barrier.wait()
        for _ in range(6):
            results[key].append(_infer.infer_task(m, t, x, settings=st))

    threads = [threading.Thread(target=run, args=("default", _infer.DEFAULT_SETTINGS)),
               threading.Thread(target=run, args=("other", OTHER))]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    for key, out in results.items():
        assert len(out) == 6
        for est in out:
            _same_estimate(est, serial[key])


def test_the_module_constants_are_not_read_at_call_time(fold_part, monkeypatch):
    """The defaults are read once into DEFAULT_SETTINGS: reassigning the documented names
    changes no result (it did when they were the switches)."""
    m, t, x = fold_part
    before = m.infer_task(t, x)
    for name, value in zip(("MODEL_SHAPES", "MODEL_SCALE", "WEIGHTS", "IDENTIFY"), OTHER,
                           strict=True):
        monkeypatch.setattr(_infer, name, value)
    _same_estimate(m.infer_task(t, x), before)
    assert _infer.DEFAULT_SETTINGS == ("measured", 4.0, "none", "residual")


@pytest.mark.parametrize("kwargs, match", [
    ({"shapes": "same"}, r"settings\.shapes must be one of"),
    ({"weights": None}, r"settings\.weights must be one of"),
    ({"identify": "all"}, r"settings\.identify must be one of"),
    ({"scale": -1.0}, r"settings\.scale must be finite and >= 0"),
    ({"scale": np.inf}, r"settings\.scale must be finite and >= 0"),
    ({"scale": "4"}, r"settings\.scale must be a number"),
    ({"scale": True}, r"settings\.scale must be a number"),
])
def test_invalid_settings_name_the_field(fold_part, kwargs, match):
    """make_settings refuses a bad value; infer_task refuses a hand-built _Settings with it
    (and anything that is not a _Settings) before any work."""
    m, t, x = fold_part
    with pytest.raises(ValueError, match=match):
        _infer.make_settings(**kwargs)
    bad = _infer.DEFAULT_SETTINGS._replace(**kwargs)
    with pytest.raises(ValueError, match=match):
        _infer.infer_task(m, t, x, settings=bad)


def test_settings_must_be_a_settings_tuple(fold_part):
    m, t, x = fold_part
    with pytest.raises(ValueError, match="settings must be a _Settings"):
        _infer.infer_task(m, t, x, settings=tuple(_infer.DEFAULT_SETTINGS))
    with pytest.raises(ValueError, match="settings must be a _Settings"):
        _infer.infer_task(m, t, x, settings={"scale": 4.0})



def _problem(m, t, x):
    """The search problem of infer_task on the part (t, x) of model m (defaults)."""
    u = np.asarray(t, dtype=float) - t[0]
    return _infer._Problem(m, u, _infer.Frame(m, np.asarray(x, dtype=float), None),
                           m.duration_, _infer.WIDEN)


#: the search before the first damping of 1e-6, the rounding stop and the held bounds
REFERENCE = {"lam0": 1e-3, "floor": 0.0, "project": False}


@pytest.mark.parametrize("frac, noise", [(0.3, 1e-3), (0.6, 1e-3), (0.4, 0.0), (0.8, 3e-3)])
def test_search_ends_where_the_reference_search_does(fold_part, frac, noise):
    """Inside the box the faster search (LM_LAMBDA0, COST_FLOOR) ends at the reference's
    point to rounding. Both stop near the same stationary point z* of the cost: the reference
    when a step is below XTOL, the new one either so or when the predicted decrease |J d|^2 of
    a step is below 2 COST_FLOOR eps sqrt(N) |r|; a step d of damping lam at most 100 (ten
    rejections from 1e-6 at most before the floor stops it) has |J d|^2 >= sigma_min(J)^2 |d_GN|^2
    / (1 + lam), so |z - z*| <= XTOL + sqrt(101 * 2 COST_FLOOR eps sqrt(N) |r|) / sigma_min(J)
    for each; the bound is twice that."""
    m, _, _ = fold_part
    f = get_family("fold")
    xs = f.truth[f.interp][5]
    t, x = _part(f.truth_times, xs, frac)
    x = x + np.random.default_rng(int(100 * frac)).normal(0.0, noise, x.shape) * (noise > 0)
    p = _problem(m, t, x)
    for z0 in _infer._starts(p):
        z_new, r_new, J_new, conv_new = _infer._lm(p, z0)
        z_ref, r_ref, J_ref, conv_ref = _infer._lm(p, z0, **REFERENCE)
        assert conv_new and conv_ref
        assert np.all((z_ref > p.z_lo) & (z_ref < p.z_hi))  # inside the box
        sv = np.linalg.svd(J_ref, compute_uv=False).min()
        rho = math.sqrt(101 * 2 * _infer.COST_FLOOR * np.finfo(float).eps
                        * math.sqrt(r_ref.size) * float(np.linalg.norm(r_ref))) / sv
        assert np.max(np.abs(z_new - z_ref)) <= 2 * (_infer.XTOL + rho)
        assert float(r_new @ r_new) <= float(r_ref @ r_ref) * (1 + 1e-12)


def test_search_at_a_bound_holds_that_coordinate():
    """A 2-D task whose motion depends on both dims, observed at a T beyond the widened box in
    T[0]: the minimum over the box lies on its bound in T[0]. The reference solves the coupled
    step and clips it: mostly outwards, it is clipped to below XTOL and the reference stops
    short, at a higher cost (elsewhere, g05 of the benchmark, it crawls along the bound for
    MAX_ITER iterations). The search that holds T[0] at the bound converges to a lower cost,
    where the cost's derivative in T[1] is zero (to the precision of the stop) and points out
    of the box in T[0]."""
    u = np.linspace(0.0, 1.0, 101)
    mj = 10 * u**3 - 15 * u**4 + 6 * u**5
    task = np.array([[0.1, 0.0], [0.2, 0.0], [0.1, 1.0], [0.2, 1.0]])
    demos = [np.stack([0.5 * mj + 0.2 * T[1] * np.sin(np.pi * mj),
                       T[0] * np.sin(np.pi * mj) ** 2 + 0.05 * T[1] * mj], axis=1)
             for T in task]
    m = _quiet_fit(Linear2S(), demos, task)
    t, x = m.generate([0.32, 0.4])  # 0.7 spreads beyond the box in T[0]: past the widening
    t, x = _part(t, x, 0.5)
    x = x + 0.01 * np.sin(7 * t)[:, None]  # a misfit: the cost is not 0 at the bound
    p = _problem(m, t, x)
    z0 = _infer._starts(p)[0]
    z_new, r_new, J_new, conv_new = _infer._lm(p, z0)
    z_ref, r_ref, _, _ = _infer._lm(p, z0, **REFERENCE)
    assert conv_new
    assert z_new[0] == p.z_hi[0] == z_ref[0]  # both at the bound
    assert float(r_new @ r_new) < 0.999 * float(r_ref @ r_ref)  # the reference stopped short
    g = J_new.T @ r_new
    assert g[0] < 0  # the cost falls outwards in T[0]
    assert abs(g[1]) <= 1e-6 * float(np.linalg.norm(J_new[:, 1]) * np.linalg.norm(r_new))


def test_error_shapes_have_the_band_as_pointwise_sd():
    """The model error as shapes (the leave-one-out errors, one same-sign shape per DOF for
    the own error and noise) has the calibrated band as its pointwise sd on the calibration's
    grid: the sum of squares is the band's variance (a few float operations per entry: 1e-12
    relative; between grid points the band interpolates the RMS, the shapes themselves)."""
    from tpdmp.estimators._calibration import calibrated_sd, error_shapes

    f = get_family("fold")  # 4 demos: leave-one-out
    m = _quiet_fit(TPDMP(), f.demos, f.task, f.times)
    u = m.times_[:80]
    for T, out in ((f.eval_task[f.interp][2], 0.0), (f.task.max(axis=0) + 0.2, 0.2)):
        for given in (False, True):
            S = error_shapes(m, T, u, m.duration_, given, outside=out)
            sd = calibrated_sd(m, T, u, m.duration_, given, outside=out)
            assert S.shape == (4 + m.n_dofs_, u.size, m.n_dofs_) and sd.max() > 0
            np.testing.assert_allclose(np.sqrt(np.sum(S**2, axis=0)), sd, rtol=1e-12,
                                       atol=1e-15 * sd.max())


def test_covariance_equals_its_reference_formula():
    """_covariance (SVD of J) against the formula of the module docstring with numpy's
    pseudo-inverse: J^+ diag(sigma^2) J^+^T + E (J^T J)^-1 + sum_k (J^+ s_k)(J^+ s_k)^T
    (a well-conditioned J: 1e-10 relative)."""
    gen = np.random.default_rng(5)
    n, B, D = 40, 3, 2
    J = gen.normal(size=(n * B, D))
    t = np.linspace(0.0, 1.0, n)[:, None]
    r = (0.01 * gen.normal(size=(n, B)) + 0.05 * np.sin(3 * t) * [1.0, -0.5, 0.2]).reshape(-1)
    S = gen.normal(size=(4, n, B)) * t[None]
    c = _infer._covariance(r, J, n, B, S)
    R = r.reshape(n, B)
    white = np.sum(np.diff(R, axis=0) ** 2, axis=0) / (2 * (n - 1))
    smooth = np.sum(np.maximum(np.sum(R[1:] * R[:-1], axis=0) - 2 * white * np.sqrt(n - 1), 0))
    assert smooth > 0  # the smooth part is exercised
    Jp = np.linalg.pinv(J)
    ref = (Jp * np.tile(white, n)) @ Jp.T + smooth * np.linalg.inv(J.T @ J)
    np.testing.assert_allclose(c.residual, ref, rtol=1e-10)
    a = Jp @ S.reshape(4, -1).T
    np.testing.assert_allclose(c.finite, ref + a @ a.T, rtol=1e-10)
    assert c.null.shape == (0, D)


def test_pose_own_motion_gives_its_task_back():
    """PoseDMP (position + quaternion, goals learned): a noise-free part of generate(T*) gives
    T* back (the argument of TOL_SPREADS: the residual at T* is rounding), for a 1-D and a 2-D
    task, and the same with the quaternions' signs flipped at every third sample (the rotation
    vector of the residual does not depend on the sign)."""
    from tpdmp.datasets.families import get_pose_family
    from tpdmp.estimators.pose import PoseDMP

    for name in ("pour1", "pour2"):
        f = get_pose_family(name)
        m = _quiet_fit(PoseDMP(TPDMP()), f.demos, f.task, f.times, goal_as_task_param=True)
        spread = np.ptp(f.task, axis=0)
        T = f.task.min(axis=0) + 0.3 * spread
        t, P = m.generate(T)
        for frac in (0.3, 0.6):
            tt, PP = _part(t, P, frac)
            est = m.infer_task(tt, PP)
            assert est.path == "prefix" and est.identifiable.all()
            np.testing.assert_array_less(np.abs(est.task_params - T), TOL_SPREADS * spread)
            flipped = PP.copy()
            flipped[::3, 3:] *= -1.0
            est2 = m.infer_task(tt, flipped)
            np.testing.assert_array_less(np.abs(est2.task_params - T), TOL_SPREADS * spread)
            assert est.residual_rms.shape == (6,)


def test_pose_invalid_input_names_the_argument():
    from tpdmp.datasets.families import get_pose_family
    from tpdmp.estimators.pose import PoseDMP

    f = get_pose_family("pour1")
    m = _quiet_fit(PoseDMP(TPDMP()), f.demos, f.task, f.times, goal_as_task_param=True)
    t, P = m.generate(f.task[0])
    bad = P[:60].copy()
    bad[5, 3:] *= 1.5
    for args, kw, match in [((t[:60], P[:60, :6]), {}, "positions must have shape"),
                            ((t[:60], bad), {}, r"positions \(columns qw,qx,qy,qz\) must hold unit"),
                            ((t[:60], P[:60]), {"goal": P[-1, :6]}, "goal must have shape"),
                            ((t[:4], P[:4]), {}, "times must have at least 5")]:
        with pytest.raises(ValueError, match=match):
            m.infer_task(*args, **kw)
    with pytest.raises(ValueError, match="not fitted"):
        PoseDMP().infer_task(t[:60], P[:60])


def test_tpgmm_own_motion_gives_its_task_back(obstacle):
    """TP-GMM's motion is its regression E[x | t] for frames at the start and goal: a part of
    generate(T*, start=s) gives T* back with the start frame s (TOL_SPREADS's argument), the
    direct computation of the part is generate's output at its times, and without the start
    frame (at the first observed position, which TP-GMM's output need not pass) the estimate
    is another."""
    from tpdmp.baselines import TPGMM

    m = _quiet_fit(TPGMM(), obstacle_demos("bump"), TASK)
    s = obstacle_demos("bump")[0][0]
    for T0 in (0.1, 0.13, 0.15):
        t, x = m.generate([T0], start=s)
        tt, xx = _part(t, x, 0.6)
        direct = m._prefix(np.array([[T0]]), s[None], m._predict_goal(np.array([[T0]])),
                           tt, m.duration_)[0]
        np.testing.assert_allclose(direct, xx, rtol=0, atol=1e-12 * np.abs(x).max())
        est = m.infer_task(tt, xx, start=s)
        assert est.path == "prefix" and est.identifiable.all()
        assert abs(est.task_params[0] - T0) <= TOL_SPREADS * SPREAD
    assert np.abs(x[0] - s).max() > 1e-3  # the output does not pass through its start frame
    assert abs(m.infer_task(tt, xx).task_params[0] - T0) > 1e-3 * SPREAD
    with pytest.raises(ValueError, match="start must have shape"):
        m.infer_task(tt, xx, start=[0.0])
    with pytest.raises(ValueError, match="not fitted"):
        TPGMM().infer_task(tt, xx)


def test_times_need_not_start_at_zero_or_lie_on_the_grid(obstacle):
    """The motion starts at times[0], and samples between the model's grid points are read by
    cubic Hermite interpolation. The part here is a 10x finer generate (its grid contains the
    model's) read linearly at 37 times off the model's grid, 12.5 s on a clock. Its discrepancy
    from the model's own motion is at most ``e`` per DOF: the two grids' difference at their
    common points plus the linear reading's ``dt_f^2 / 8 max|x''|``. By Cauchy-Schwarz the
    least-squares estimate then moves by at most ``sqrt(N) |w e| / |w J|`` (J the motion's
    derivative in T at the samples, w = 1 / range)."""
    m = obstacle["TPDMP"]
    T0, h = 0.13, 1e-4
    t, x = m.generate([T0])
    tf, xf = m.generate([T0], n_steps=1991)  # dt / 10: every 10th sample is on t
    _, xh = m.generate([T0 + h], n_steps=1991)
    ts = np.linspace(0.0, 0.55, 37)

    def read(xx):
        return np.stack([np.interp(ts, tf, xx[:, b]) for b in range(2)], axis=1)

    ys = read(xf)
    w = 1.0 / np.ptp(m.positions_, axis=(0, 1))
    k = tf <= 0.56
    grids = np.abs(xf[::10] - x)[t <= 0.56].max(axis=0)
    curv = np.abs(np.diff(xf[k], 2, axis=0)).max(axis=0) / (tf[1] - tf[0]) ** 2
    e = grids + (tf[1] - tf[0]) ** 2 / 8 * curv
    J = (read(xh) - ys) / h
    bound = np.sqrt(ys.size) * np.linalg.norm(w * e) / np.linalg.norm(w * J)
    est = m.infer_task(ts + 12.5, ys)
    assert abs(est.task_params[0] - T0) <= bound
    assert bound < 1e-3 * SPREAD  # the test has teeth: a wrong reading of the times fails


def test_infer_leaves_the_model_unchanged(obstacle):
    m = obstacle["TPDMP"]
    before = m.generate([0.12])[1].copy()
    params = m.get_params()
    t, x = m.generate([0.11])
    m.infer_task(t[:80], x[:80], uncertainty="calibrated")
    assert m.get_params() == params
    assert np.array_equal(m.generate([0.12])[1], before)


@pytest.mark.parametrize("kwargs, match", [
    ({"times": np.arange(4) / 100}, "times must have at least 5"),
    ({"times": np.r_[0.0, 0.02, 0.01, np.arange(3, 60) / 100]}, "times must be strictly"),
    ({"times": np.arange(60) / 10}, "longer than the motion's duration"),
    ({"positions": np.zeros((60, 3))}, "positions must have shape"),
    ({"positions": np.zeros(60)}, "positions must have shape"),
    ({"positions": np.full((60, 2), np.nan)}, "positions contains NaN"),
    ({"times": np.full(60, np.inf)}, "times contains NaN"),
    ({"duration": -1.0}, "duration"),
    ({"goal": [0.5]}, "goal must have shape"),
    ({"widen": -0.1}, "widen"),
    ({"widen": 1e7}, "widen must be at most"),
    ({"uncertainty": "gmr"}, "uncertainty must be one of"),
    # a part denser than MAX_SAMPLES is refused before any array of n x candidates is made
    ({"times": np.linspace(0.0, 0.3, _infer.MAX_SAMPLES + 1),
      "positions": np.zeros((_infer.MAX_SAMPLES + 1, 2))}, "times must have at most 262144"),
])
def test_invalid_input_names_the_argument(obstacle, kwargs, match):
    m = obstacle["TPDMP"]
    args = {"times": np.arange(60) / 199, "positions": m.generate([0.12])[1][:60]}
    args.update(kwargs)
    times, positions = args.pop("times"), args.pop("positions")
    with pytest.raises(ValueError, match=match):
        m.infer_task(times, positions, **args)


def test_the_coarse_grid_in_blocks_gives_the_same_estimate(obstacle, monkeypatch):
    """The grid's residuals are evaluated GRID_BLOCK floats at a time (memory bounded for dense
    parts): one candidate per block must give the estimate of one block for all. The per
    candidate operations are the same (the rollout and the Hermite reading are per column), so
    the grid's costs and hence the starts agree; the estimates then agree to the search's
    tolerance (XTOL spreads) at most."""
    m = obstacle["TPDMP"]
    t, x = m.generate([0.13])
    whole = m.infer_task(t[:70], x[:70], uncertainty="residual")
    monkeypatch.setattr(_infer, "GRID_BLOCK", 1)  # 1 // (n * B) -> one candidate per block
    blocks = m.infer_task(t[:70], x[:70], uncertainty="residual")
    spread = float(np.ptp(m.task_params_))
    assert abs(blocks.task_params[0] - whole.task_params[0]) <= _infer.XTOL * spread
    assert abs(whole.task_params[0] - 0.13) <= 1e-6 * spread


def test_unfitted_model_is_refused():
    with pytest.raises(ValueError, match="not fitted"):
        TPDMP().infer_task(np.arange(10) / 10, np.zeros((10, 1)))


# -- the command line ---------------------------------------------------------------------------
def _write_part(path, header, t, x):
    rows = [",".join(header)] + [",".join(repr(float(v)) for v in (ti, *xi))
                                  for ti, xi in zip(t, x, strict=True)]
    path.write_text("# the first part of a motion\n" + "\n".join(rows) + "\n")


def test_cli_infer_prints_the_api_estimate(obstacle, tmp_path):
    """``tpdmp infer MODEL --motion PART.csv --json`` gives what ``infer_task`` gives on the
    same numbers (written with repr, read back exactly: bit for bit in one process)."""
    pytest.importorskip("click")
    from click.testing import CliRunner

    from tpdmp.cli import build_cli

    m = obstacle["TPDMP"]
    m.save(tmp_path / "m.npz")
    t, x = m.generate([0.14])
    y = x[:90] + 1e-3 * np.sin(7.0 * t[:90])[:, None]
    _write_part(tmp_path / "part.csv", ["t", "x", "y"], t[:90] + 3.0, y)
    r = CliRunner().invoke(build_cli(), ["infer", str(tmp_path / "m.npz"), "--motion",
                                         str(tmp_path / "part.csv"), "--json"])
    assert r.exit_code == 0, r.output
    import json

    out = json.loads(r.output)
    est = m.infer_task(t[:90] + 3.0, y)
    assert out["task_params"] == est.task_params.tolist()
    assert out["sd"] == est.sd.tolist() and out["n_used"] == 90
    r = CliRunner().invoke(build_cli(), ["infer", str(tmp_path / "m.npz"), "--motion",
                                         str(tmp_path / "part.csv")])
    assert r.exit_code == 0 and r.output.startswith(f"T = {est.task_params[0]:.6g} +- ")


def _rows(header, t, x):
    return "\n".join([",".join(header)] + [",".join(map(repr, r)) for r in
                                            np.column_stack([t, x]).tolist()]) + "\n"


T20 = np.arange(20) / 199


@pytest.mark.parametrize("text, match", [
    (_rows(["t", "x"], T20, np.zeros(20)), "has 1 DOF column(s), the model 2"),
    (_rows(["x", "y"], np.zeros(20), np.zeros(20)), "no time column"),
    (_rows(["t", "x", "y"], T20[::-1], np.zeros((20, 2))), "line 3, column 't'"),  # the reader
    (_rows(["t", "x", "y"], T20[:4], np.zeros((4, 2))), "at least 5 samples"),  # infer_task
    ("t,x,y\n", "has no samples"),
    (_rows(["demo", "t", "x", "y"], np.r_[np.zeros(5), np.ones(5)][:, None],
           np.column_stack([np.r_[T20[:5], T20[:5]], np.zeros((10, 2))])), "holds 2 demos"),
])
def test_cli_infer_errors(obstacle, tmp_path, text, match):
    pytest.importorskip("click")
    from click.testing import CliRunner

    from tpdmp.cli import build_cli

    obstacle["TPDMP"].save(tmp_path / "m.npz")
    (tmp_path / "part.csv").write_text(text)
    r = CliRunner().invoke(build_cli(), ["infer", str(tmp_path / "m.npz"), "--motion",
                                         str(tmp_path / "part.csv")])
    assert r.exit_code == 1 and match in r.output, r.output
