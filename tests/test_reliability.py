"""Reliability (issue 11 item 5): every defect of the list has a regression test here.

1 transactional fit, 2 atomic save, 3-4 safe load (budget, named error, validation; the fuzz
test is in test_io.py), 5 initial_state copies, 6 extreme inputs, 7 input gaps. The CLI defects
(8) are in test_cli.py.
"""

from __future__ import annotations

import copy
import os
import warnings

import numpy as np
import pytest

import tpdmp
from conftest import FACTORIES
from tpdmp import TPDMP, OutOfRangeError
from tpdmp.baselines import Linear2S
from tpdmp.experiments.obstacle import obstacle_demos

T_DEMO = np.array([[0.0903], [0.1598]])

#: a hyper-parameter value each estimator rejects only after the data were preprocessed
BAD_LATE = {
    "TPDMP": {"n_components": 500},
    "Linear2S": {"n_basis": 1},
    "LWR2S": {"n_task_kernels": 1},
    "GPR2S": {"nu": 7.0},
    "GPR1S": {"nu": 7.0},
    "TPGMM": {"n_components": 500},
}


@pytest.fixture(scope="module")
def demos():
    return obstacle_demos("bump", n_steps=60)


@pytest.fixture(scope="module")
def fitted(demos):
    return {name: f().fit(demos, T_DEMO) for name, f in FACTORIES.items()}


def _state(est):
    """Deep copy of every attribute (to compare 'exactly as before')."""
    return {k: copy.deepcopy(v) for k, v in est.__dict__.items()}


def _assert_same_state(a, b):
    assert a.keys() == b.keys()
    for k in a:
        va, vb = a[k], b[k]
        if isinstance(va, np.ndarray):
            np.testing.assert_array_equal(va, vb, err_msg=k)
        elif k in ("mixture_", "initial_mixture_", "idgmm_", "trace_", "_cond", "_direct"):
            assert type(va) is type(vb)
        else:
            assert repr(va) == repr(vb), k


# -- 1: transactional fit ------------------------------------------------------------------------
@pytest.mark.parametrize("name", list(FACTORIES))
def test_failed_refit_leaves_the_model_exactly_as_before(name, fitted, demos):
    est = copy.deepcopy(fitted[name])
    _, x_before = est.generate([0.12])
    before = _state(est)
    params = est.get_params()
    est.set_params(**BAD_LATE[name])
    new_demos = [d[::2] + 0.01 for d in demos]  # other data: _preprocess would replace it
    with pytest.raises(ValueError):
        est.fit(new_demos, T_DEMO * 1.1)
    est.set_params(**params)
    _assert_same_state(before, _state(est))
    np.testing.assert_array_equal(est.generate([0.12])[1], x_before)


@pytest.mark.parametrize("name", list(FACTORIES))
def test_failed_first_fit_leaves_the_estimator_unfitted(name, demos):
    est = FACTORIES[name]().set_params(**BAD_LATE[name])
    fresh = dict(est.__dict__)
    with pytest.raises(ValueError):
        est.fit(demos, T_DEMO)
    assert est.__dict__.keys() == fresh.keys()
    with pytest.raises(ValueError, match="not fitted"):
        est.generate([0.1])


def test_any_exception_inside_fit_rolls_back(fitted, demos, monkeypatch):
    import tpdmp.estimators.model

    est = copy.deepcopy(fitted["TPDMP"])
    before = _state(est)

    def boom(*a, **k):
        raise RuntimeError("injected")

    monkeypatch.setattr(tpdmp.estimators.model, "fit_daem", boom)
    with pytest.raises(RuntimeError, match="injected"):
        est.fit([d + 0.01 for d in demos], T_DEMO)
    _assert_same_state(before, _state(est))


def test_numerical_failure_inside_fit_is_a_value_error_and_rolls_back(fitted, demos,
                                                                      monkeypatch):
    import tpdmp.estimators.model

    est = copy.deepcopy(fitted["TPDMP"])
    before = _state(est)

    def singular(*a, **k):
        raise np.linalg.LinAlgError("Matrix is not positive definite")

    monkeypatch.setattr(tpdmp.estimators.model, "fit_daem", singular)
    with pytest.raises(ValueError, match="failed numerically"):
        est.fit(demos, T_DEMO)
    _assert_same_state(before, _state(est))


# -- 2: atomic save --------------------------------------------------------------------------------
def test_save_failing_midway_leaves_the_old_file_intact(fitted, tmp_path, monkeypatch):
    model = fitted["TPDMP"]
    path = tmp_path / "m.npz"
    model.save(path)
    good = path.read_bytes()

    def half_then_crash(fh, **arrays):
        fh.write(b"PK\x03\x04 half a zip")
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez_compressed", half_then_crash)
    with pytest.raises(OSError, match="disk full"):
        model.save(path)
    assert path.read_bytes() == good
    assert sorted(os.listdir(tmp_path)) == ["m.npz"]  # no temporary file left behind
    monkeypatch.undo()
    np.testing.assert_array_equal(tpdmp.load(path).generate([0.2])[1], model.generate([0.2])[1])


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork")
def test_killing_the_process_during_save_never_leaves_an_unloadable_file(fitted, tmp_path):
    """The issue's reproducer: SIGKILL while saving in a loop (forked child, no re-import)."""
    import signal
    import time

    model, path = fitted["TPDMP"], tmp_path / "m.npz"
    model.save(path)
    rng = np.random.default_rng(0)
    for _ in range(8):
        pid = os.fork()
        if pid == 0:  # child: save forever until killed
            try:
                while True:
                    model.save(path)
            finally:
                os._exit(0)
        time.sleep(float(rng.uniform(0.005, 0.05)))
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        np.testing.assert_array_equal(tpdmp.load(path).generate([0.2])[1],
                                      model.generate([0.2])[1])
    assert [p.name for p in tmp_path.iterdir() if not p.name.startswith(".")] == ["m.npz"]


# -- 5: initial_state returns copies ---------------------------------------------------------------
@pytest.mark.parametrize("name", list(FACTORIES))
def test_editing_the_initial_state_does_not_edit_the_model(name, fitted):
    est = fitted[name]
    start, goal = est.start_.copy(), est.goal_.copy()
    st = est.initial_state()
    for arr in (st.x, st.start, st.goal):
        arr += 1.0
    np.testing.assert_array_equal(est.start_, start)
    np.testing.assert_array_equal(est.goal_, goal)


# -- 6: extreme inputs: a named error or finite numbers, never silent NaN --------------------------
@pytest.mark.parametrize("name", list(FACTORIES))
@pytest.mark.parametrize("T", [1e19, -1e300, 1e300])
def test_extreme_task_values_raise_the_named_error(name, T, fitted):
    est = fitted[name]
    with pytest.raises(OutOfRangeError, match="demonstrated ranges"):
        est.generate([T])
    with pytest.raises(OutOfRangeError):
        est.step(est.initial_state(), [T])
    with pytest.raises(OutOfRangeError):
        est.generate(lambda t: [0.1] if t < 0.5 else [T])
    if name != "TPGMM":
        with pytest.raises(OutOfRangeError):
            est.predict_forcing([0.5], [T])


@pytest.mark.parametrize("name", ["TPDMP", "Linear2S"])
def test_the_documented_limit_is_1e9_demonstrated_ranges(name, fitted):
    """README: task values more than 1e9 demonstrated ranges away raise OutOfRangeError."""
    est = fitted[name]
    lo, hi = T_DEMO.min(), T_DEMO.max()
    for far, ok in ((0.99e9, True), (1.01e9, False)):
        for T in (hi + far * (hi - lo), lo - far * (hi - lo)):
            if ok:
                assert np.all(np.isfinite(est.generate([T])[1]))
            else:
                with pytest.raises(OutOfRangeError, match="1e\\+09 demonstrated ranges"):
                    est.generate([T])

@pytest.mark.parametrize("name", list(FACTORIES))
def test_far_but_accepted_task_values_give_finite_numbers(name, fitted):
    """Up to the edge of the accepted range (MAX_EXTRAPOLATION demonstrated ranges) every
    estimator gives finite numbers, without overflow warnings on the way."""
    est = fitted[name]
    lo, hi = est.task_bounds_
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        for T in (0.999 * hi[0], 0.999 * lo[0]):
            assert np.all(np.isfinite(est.generate([T])[1]))
            assert np.all(np.isfinite(est.step(est.initial_state(), [T]).x))
    for T in (1e6, -1e6, 1e3):
        _, x = est.generate([T])
        assert np.all(np.isfinite(x))
        assert np.all(np.isfinite(est.step(est.initial_state(), [T]).x))


def test_extreme_start_or_goal_is_a_named_error_not_nan(fitted):
    with pytest.raises(OutOfRangeError, match="not finite"):
        fitted["TPDMP"].generate([0.1], goal=[1e308, 1e308])


@pytest.mark.parametrize("scale", [1e200, 1e60])
def test_fitting_extreme_values_is_a_named_error(scale, demos):
    with pytest.raises(ValueError, match="task_params has values beyond"):
        TPDMP().fit(demos, T_DEMO * scale)
    with pytest.raises(ValueError, match=r"demos\[0\] has values beyond"):
        TPDMP().fit([d * scale for d in demos], T_DEMO)


def test_huge_but_accepted_task_scale_fits_and_predicts_finite(demos):
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # no overflow on the way either
        m = FACTORIES["TPDMP"]().fit(demos, T_DEMO * 1e45)
        assert np.all(np.isfinite(m.generate([0.2e45])[1]))


# -- 7: input gaps ---------------------------------------------------------------------------------
@pytest.mark.parametrize("name", list(FACTORIES))
def test_step_before_fit_is_a_clear_error(name):
    with pytest.raises(ValueError, match="not fitted"):
        FACTORIES[name]().step(None, [0.1])


@pytest.mark.parametrize("name", list(FACTORIES))
@pytest.mark.parametrize("change", [{"dt": 0.0}, {"dt": -0.01}, {"dt": float("nan")},
                                    {"duration": 0.0}])
def test_step_checks_its_state(name, change, fitted):
    est = fitted[name]
    with pytest.raises(ValueError, match="invalid time base"):
        est.step(est.initial_state()._replace(**change), [0.1])


def test_step_rejects_a_foreign_state_and_a_nan_state(fitted):
    est = fitted["TPDMP"]
    with pytest.raises(ValueError, match="DMPState"):
        est.step((1, 2, 3), [0.1])
    st = est.initial_state()
    with pytest.raises(ValueError, match="shape"):
        est.step(st._replace(x=np.zeros(5)), [0.1])
    with pytest.raises(OutOfRangeError):
        est.step(st._replace(x=np.array([np.nan, 0.0])), [0.1])


def test_input_gaps_are_named_errors(fitted, demos):
    m = fitted["TPDMP"]
    with pytest.raises(ValueError, match="no degrees of freedom"):
        TPDMP().fit([np.zeros((20, 0))] * 2, T_DEMO)
    with pytest.raises(ValueError, match="at least one phase"):
        m.predict_forcing([], [0.1])
    with pytest.raises(ValueError, match="times must be a list"):
        TPDMP().fit(demos, T_DEMO, times=5.0)
    for bad, match in (({"options": {"random_state": "x"}}, "random_state"),
                       ({"options": {"gmm_max_iter": 0}}, "gmm_max_iter"),
                       ({"options": {"gmm_tol": float("nan")}}, "gmm_tol"),
                       ({"options": {"bogus": 1}}, "options has unknown key 'bogus'"),
                       ({"options": 3}, "options must be a dict"),
                       ({"eps": 1e300}, "eps must be < 1")):
        with pytest.raises(ValueError, match=match):
            TPDMP(**bad).fit(demos, T_DEMO)
    with pytest.raises(ValueError, match=r"n_input_components \(15\) exceeds the samples per "
                                         r"demo \(10\)"):
        TPDMP(n_input_components=15).fit([d[::6] for d in demos], T_DEMO)


def test_huge_t_end_or_n_steps_is_refused_quickly(fitted):
    for name in ("TPDMP", "Linear2S"):
        with pytest.raises(ValueError, match="limit of"):
            fitted[name].generate([0.1], t_end=1e6)
        with pytest.raises(ValueError, match="limit of"):
            fitted[name].generate([0.1], n_steps=10**8)
    with pytest.raises(ValueError, match="limit of"):
        fitted["TPGMM"].generate([0.1], n_steps=10**8)


def test_given_goals_are_used_consistently(demos):
    """F_tar with goal g' drives the DMP like F_tar with the last sample (paper Sect. 2.1)."""
    from tpdmp.core import dmp

    last = np.array([d[-1] for d in demos])
    plain = Linear2S().fit(demos, T_DEMO)
    same = Linear2S().fit(demos, T_DEMO, goals=last)
    np.testing.assert_array_equal(plain.forcing_targets_, same.forcing_targets_)
    shifted = last + np.array([[0.05, -0.02], [0.03, 0.04]])
    m = Linear2S().fit(demos, T_DEMO, goals=shifted)
    np.testing.assert_array_equal(m.goals_, shifted)
    # rolling out each demo's own F_tar towards its own goal gives the same motion either way
    for F, G, o in ((plain.forcing_targets_, last, 0), (m.forcing_targets_, shifted, 0),
                    (plain.forcing_targets_, last, 1), (m.forcing_targets_, shifted, 1)):
        x, _ = dmp.rollout(F[o][:-1], F[o][1:], m.starts_[o], G[o], m.duration_,
                           m.times_[1], m.k, m.d_, m.alpha_s)
        if G is last:
            ref = x
        else:
            np.testing.assert_allclose(x, ref, atol=2e-4)
    with pytest.raises(ValueError, match="goals must have shape"):
        Linear2S().fit(demos, T_DEMO, goals=[[0.0], [1.0]])


@pytest.mark.parametrize("name", list(FACTORIES))
def test_complex_input_is_a_named_error_not_a_dropped_imaginary_part(name, fitted, demos):
    """numpy casts complex to float with only a warning (imaginary part lost): refused instead."""
    est = copy.deepcopy(fitted[name])
    before = _state(est)
    with pytest.raises(ValueError, match=r"demos\[0\] must be real numbers"):
        est.fit([d + 1e-3j for d in demos], T_DEMO)
    with pytest.raises(ValueError, match=r"demos\[1\] must be real numbers"):
        est.fit([demos[0], list(demos[1] + 1e-3j)], T_DEMO)
    with pytest.raises(ValueError, match="task_params"):
        est.fit(demos, T_DEMO + 1e-3j)
    with pytest.raises(ValueError, match="task_params"):
        est.generate(np.array([0.12 + 1e-3j]))
    _assert_same_state(before, _state(est))


def test_missing_input_is_named_not_reported_as_nan(fitted, demos):
    """np.asarray(None, dtype=float) is NaN: the error names the missing argument instead."""
    with pytest.raises(ValueError, match=r"task_params is missing"):
        TPDMP().fit(demos, None)
    with pytest.raises(ValueError, match=r"demos\[1\] is missing"):
        Linear2S().fit([demos[0], None], T_DEMO)
    with pytest.raises(ValueError, match=r"task_params is missing"):
        fitted["Linear2S"].generate(None)


@pytest.mark.parametrize("name", [n for n in FACTORIES if n != "TPGMM"])
def test_flags_must_be_bools_not_truthy_strings(name, fitted, demos):
    """``gating='no'`` is truthy: it would silently switch the gating on."""
    est = copy.deepcopy(fitted[name])
    before = _state(est)
    for flag, value in (("gating", "no"), ("gating", 1)):
        est.set_params(**{flag: value})
        with pytest.raises(ValueError, match=f"{flag} must be True or False, got {value!r}"):
            est.fit(demos, T_DEMO)
        est.set_params(**{flag: False})
    _assert_same_state(before, _state(est))


def test_tpdmp_flags_goal_as_task_param_and_callback_are_checked(fitted, demos):
    est = copy.deepcopy(fitted["TPDMP"])
    before = _state(est)
    for flag in ("terminal_correction", "standardize", "demo_correction", "incomplete_data"):
        new = {flag: "yes"} if flag == "terminal_correction" else {"options": {flag: "yes"}}
        with pytest.raises(ValueError, match=f"{flag} must be True or False"):
            copy.deepcopy(est).set_params(**new).fit(demos, T_DEMO)
    # 'auto' is a valid value since it became the default: the message names all three
    with pytest.raises(ValueError,
                       match="goal_as_task_param must be 'auto', True or False, got 'no'"):
        est.fit(demos, T_DEMO, goal_as_task_param="no")
    with pytest.raises(ValueError, match="goal_as_task_param must be 'auto', True or False"):
        est.fit(demos, T_DEMO, goal_as_task_param=1)
    with pytest.raises(ValueError, match="callback must be callable"):
        est.fit(demos, T_DEMO, callback=3)
    _assert_same_state(before, _state(est))


def test_terminal_correction_does_not_make_coarse_grids_worse():
    """On coarse grids the correction would amplify the end error it removes (own-demo error
    9.4 mm with it vs 1.6 mm without at 20 samples, review notes 2026-12-16): there it is
    skipped (dmp.TERMINAL_MAX_GAIN)."""
    u = np.linspace(0.0, 1.0, 20)[:, None]
    mj = 10 * u**3 - 15 * u**4 + 6 * u**5
    demos = [np.hstack([0.5 * mj, T * np.sin(np.pi * mj)]) for T in (0.1, 0.15)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", tpdmp.ReproductionWarning)
        on = TPDMP().fit(demos, [[0.1], [0.15]]).reproduction_errors().max()
    off = TPDMP(terminal_correction=False).fit(demos, [[0.1], [0.15]]).reproduction_errors().max()
    assert on <= 1.5 * off
