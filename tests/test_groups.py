"""Repeated task values (issue 21, :mod:`tpdmp.estimators._groups`): grouping, the group-mean fit, the
spread, model files, and the identity with one demo per task value."""

from __future__ import annotations

import zipfile

import numpy as np
import pytest

import tpdmp
from default_estimators import IDS, estimators, fit
from tpdmp import TPDMP, ModelFileError
from tpdmp.baselines import Linear2S
from tpdmp.core.validation import check_task_params
from tpdmp.estimators._groups import (
    GROUP_TOL,
    DemoGroups,
    group_demos,
    group_labels,
    pooled_sd,
    predictive_factor,
)

N = 120
U = np.linspace(0.0, 1.0, N)
TASKS = (0.0, 0.5, 1.0)
WIGGLE = (-1.0, 0.0, 1.0)


def min_jerk(u: np.ndarray) -> np.ndarray:
    return 10 * u**3 - 15 * u**4 + 6 * u**5


def recording(T: float, k: float, n: int = N) -> np.ndarray:
    """2 DOFs at rest at both ends; ``k`` is the recording's own deviation (a swing)."""
    m = min_jerk(np.linspace(0.0, 1.0, n))
    bump, swing = np.sin(np.pi * m) ** 2, np.sin(2 * np.pi * m) * np.sin(np.pi * m)
    return np.column_stack([0.4 * m + (0.1 + 0.2 * T) * bump + 0.01 * k * swing,
                            -0.3 * m + 0.05 * T * bump + 0.004 * k * bump])


def repeated() -> tuple[list[np.ndarray], np.ndarray]:
    demos = [recording(T, k) for T in TASKS for k in WIGGLE]
    return demos, np.repeat(TASKS, len(WIGGLE))


# -- the pure function -------------------------------------------------------------------------
def test_group_labels_by_tolerance_and_first_member():
    span = 2.0
    T = np.array([[1.0], [0.0], [1.0 + 0.5 * GROUP_TOL * span], [2.0 - 1e-3], [1.0], [2.0]])
    # 1, 1 + half the tolerance and 1 again are one group; 2 - 1e-3 is 500 tolerances from 2
    assert group_labels(T).tolist() == [0, 1, 0, 2, 0, 3]
    chain = np.array([[0.0], [0.6e-6], [1.2e-6], [1.0]])  # each within the tolerance of the next
    assert group_labels(chain).tolist() == [0, 0, 0, 1]
    two_d = np.array([[0.0, 0.0], [0.0, 1.0], [0.0, 0.0], [1.0, 1.0]])  # every dim must agree
    assert group_labels(two_d).tolist() == [0, 1, 0, 2]


def test_group_demos_is_the_identity_with_one_demo_per_task_value():
    X = np.random.default_rng(0).normal(size=(3, 7, 2))
    T = np.array([[0.0], [0.3], [1.0]])
    G = X[:, -1] + 1.0
    g = group_demos(X, T, G)
    assert g.positions is X and g.task_params is T and g.goals is G
    assert g.labels.tolist() == [0, 1, 2] and not np.any(g.sd)


def test_group_demos_mean_and_sample_sd():
    rng = np.random.default_rng(1)
    X = rng.normal(size=(5, 6, 2))
    T = np.array([[0.0], [1.0], [0.0], [1.0], [0.0]])
    G = rng.normal(size=(5, 2))
    g = group_demos(X, T, G)
    assert g.labels.tolist() == [0, 1, 0, 1, 0]
    for j, rows in enumerate(([0, 2, 4], [1, 3])):
        mean = sum(X[r] for r in rows) / len(rows)
        np.testing.assert_allclose(g.positions[j], mean, rtol=0, atol=1e-15 * 8)
        var = sum((X[r] - mean) ** 2 for r in rows) / (len(rows) - 1)
        np.testing.assert_allclose(g.sd[j], np.sqrt(var), rtol=1e-14)
        np.testing.assert_allclose(g.goals[j], sum(G[r] for r in rows) / len(rows),
                                   rtol=0, atol=1e-15 * 8)
    assert g.task_params.tolist() == [[0.0], [1.0]]
    # pooled over the groups: (2 sd_0^2 + 1 sd_1^2) / 3
    np.testing.assert_allclose(pooled_sd(g.sd, g.labels),
                               np.sqrt((2 * g.sd[0] ** 2 + g.sd[1] ** 2) / 3), rtol=1e-14)


def test_one_task_value_is_refused_by_name():
    X = np.zeros((3, 5, 1))
    with pytest.raises(ValueError, match="task_params.*at least two distinct task values"):
        group_demos(X, np.zeros((3, 1)))
    with pytest.raises(ValueError, match="task_params.*at least two distinct"):
        check_task_params([[0.2], [0.2]], 2, repeats=True)
    with pytest.raises(ValueError, match="duplicated rows"):  # the default is unchanged
        check_task_params([[0.2], [0.2], [0.3]], 3)
    demos, _ = repeated()
    for est in estimators():
        with pytest.raises(ValueError, match="task_params"):
            est.fit(demos[:3], [0.5, 0.5, 0.5])
        assert not hasattr(est, "groups_")  # unchanged


# -- every estimator ---------------------------------------------------------------------------
@pytest.mark.parametrize("make", range(7), ids=IDS)
def test_repeated_task_values_fit_the_group_means(make):
    """A fit on 3 x 3 recordings is the fit on the 3 group means: same outputs, bit for bit.

    The recordings have one length and no time stamps, so resampling is the identity
    (interpolation at its own knots) and the group mean computed here is the data of the fit.
    """
    demos, T = repeated()
    model = fit(estimators()[make], demos, T)
    means = [sum(demos[3 * g + i] for i in range(3)) / 3 for g in range(3)]
    ref = fit(estimators()[make], means, list(TASKS))
    assert model.groups_.tolist() == [0, 0, 0, 1, 1, 1, 2, 2, 2]
    assert model.n_demos_ == 3 and model.task_params_.ravel().tolist() == list(TASKS)
    np.testing.assert_allclose(model.positions_, np.array(means), rtol=0, atol=4e-16)
    for Tq in (0.0, 0.25, 0.5, 1.0):
        np.testing.assert_allclose(model.generate([Tq])[1], ref.generate([Tq])[1], rtol=0,
                                   atol=1e-12)
    # the spread: sample sd of each group's three recordings (closed form of the construction)
    for g in range(3):
        rec = np.array(demos[3 * g: 3 * g + 3])
        np.testing.assert_allclose(model.group_sd_[g], rec.std(axis=0, ddof=1), rtol=1e-12,
                                   atol=1e-17)
    assert model.reproduction_errors().shape == (3, 2)


def test_default_reproduces_each_group_mean_within_half_a_percent():
    demos, T = repeated()
    model = fit(TPDMP(), demos, T)
    for g, Tg in enumerate(TASKS):
        mean = np.mean(demos[3 * g: 3 * g + 3], axis=0)
        _, x = model.generate([Tg], start=mean[0])
        err = np.abs(x - mean).max(axis=0) / np.ptp(mean, axis=0)
        assert np.all(err <= 0.005), err


def test_bit_identical_with_one_demo_per_task_value(monkeypatch):
    """With one demo per task value the grouping path changes nothing: the fit with the grouping
    step replaced by a plain pass-through gives the same fitted arrays, bit for bit."""
    demos = [recording(T, 0.0) for T in TASKS] + [recording(0.8, 0.5, 90)]
    T = [*TASKS, 0.8]

    def passthrough(X, Tm, G=None, tol=GROUP_TOL):
        return DemoGroups(X, Tm, G, np.arange(X.shape[0]), np.zeros_like(X))

    for make in range(7):
        new = fit(estimators()[make], demos, T)
        with monkeypatch.context() as mp:
            # every estimator (TPGMM too) groups through tpdmp.estimators._align.aligned_groups
            mp.setattr(tpdmp.estimators._groups, "group_demos", passthrough)
            old = fit(estimators()[make], demos, T)
        assert set(new.__dict__) == set(old.__dict__)
        for name, v in new.__dict__.items():
            if isinstance(v, np.ndarray):
                assert np.array_equal(v, old.__dict__[name]), (IDS[make], name)
        for Tq in (0.1, 0.5, 1.2):
            assert np.array_equal(new.generate([Tq])[1], old.generate([Tq])[1]), IDS[make]


# -- model files -------------------------------------------------------------------------------
@pytest.mark.parametrize("make", range(7), ids=IDS)
def test_model_file_keeps_the_groups(make, tmp_path):
    demos, T = repeated()
    model = fit(estimators()[make], demos, T)
    path = tmp_path / "m.npz"
    model.save(path)
    back = tpdmp.load(path)
    assert np.array_equal(back.groups_, model.groups_)
    assert np.array_equal(back.group_sd_, model.group_sd_)
    assert np.array_equal(back.generate([0.3])[1], model.generate([0.3])[1])
    single = fit(estimators()[make], demos[::3], list(TASKS))
    single.save(tmp_path / "s.npz")
    with zipfile.ZipFile(tmp_path / "s.npz") as z:  # no group members without repeats
        assert not any(n.startswith("group") for n in z.namelist())
    back = tpdmp.load(tmp_path / "s.npz")
    assert back.groups_.tolist() == [0, 1, 2] and not np.any(back.group_sd_)


def test_model_file_with_bad_groups_is_refused(tmp_path):
    demos, T = repeated()
    model = fit(Linear2S(), demos, T)
    params, arrays, meta = model._get_state()
    for name, value, match in (
            ("groups_", np.array([0, 0, 0, 0, 0, 0, 2, 2, 2]), "without recordings"),
            ("groups_", np.array([0, 0, 0, 1, 1, 1, 2, 2, 3]), "groups_ must be in"),
            ("group_sd_", -arrays["group_sd_"] - 1.0, "group_sd_ must be >= 0")):
        bad = {**arrays, name: value}
        with pytest.raises(ModelFileError, match=match):
            type(model)._from_state(params, bad, {**meta, "version": 3})


def test_resampled_spread_of_unequal_recordings():
    """Recordings of different lengths and durations are resampled first: the spread is that of
    the resampled recordings (the library's own resampling, computed here independently)."""
    demos, T = repeated()
    demos[1] = recording(0.0, 0.0, 80)
    times = [np.linspace(0.0, 1.0 + 0.1 * (i % 3), d.shape[0]) for i, d in enumerate(demos)]
    model = fit(TPDMP(), demos, T, times=times)
    u = np.linspace(0.0, 1.0, N)
    rec = np.array([[np.interp(u, (t - t[0]) / (t[-1] - t[0]), d[:, j]) for j in range(2)]
                    for d, t in zip(demos[:3], times[:3], strict=True)]).transpose(0, 2, 1)
    np.testing.assert_allclose(model.group_sd_[0], rec.std(axis=0, ddof=1), atol=1e-15)
    assert model.duration_ == pytest.approx(np.mean([t[-1] for t in times]), rel=1e-15)


# -- the spread in the band ----------------------------------------------------------------------
def test_predictive_factor_gives_95_percent_for_new_recordings():
    """Monte Carlo of the construction: 3 groups of 3 normal recordings, the model at a group's
    value is the group mean; a new recording there falls within mean +- 2 sd_a (sd_a = factor *
    pooled sd) with probability 0.95 (exact under the Student model for +-1.96 sd; the band's
    2 sd gives 0.954). 40 000 draws: binomial sd 0.0011, so +-0.005 is 4.5 sd. Without the factor
    (the plain pooled sd) the rate is 0.87."""
    rng = np.random.default_rng(21)
    n_sim, sizes = 40_000, (3, 3, 3)
    labels = np.repeat(np.arange(3), sizes)
    x = rng.normal(size=(n_sim, labels.size))
    mean = np.stack([x[:, labels == g].mean(axis=1) for g in range(3)], axis=1)
    s = np.sqrt(((x - mean[:, labels]) ** 2).sum(axis=1) / (labels.size - 3))
    new = rng.normal(size=(n_sim, 3))
    inside = np.abs(new - mean) <= 2.0 * predictive_factor(labels) * s[:, None]
    assert abs(inside.mean() - 0.954) < 0.005, inside.mean()
    plain = np.abs(new - mean) <= 2.0 * s[:, None]
    assert plain.mean() < 0.90


def test_band_has_the_aleatoric_floor_only_with_repeats():
    from tpdmp.estimators._calibration import calibrated_sd
    from tpdmp.estimators.uncertainty import trajectory_uncertainty

    demos, T = repeated()
    model = fit(TPDMP(), demos, T)
    floor = pooled_sd(model.group_sd_, model.groups_) * predictive_factor(model.groups_)
    for Tq in (0.5, 0.7):
        t, _, sd = trajectory_uncertainty(model, [Tq])
        band = calibrated_sd(model, np.array([Tq]), t, model.duration_, False)
        np.testing.assert_allclose(sd, np.sqrt(band**2 + floor**2), rtol=1e-14, atol=0)
    assert np.all(trajectory_uncertainty(model, [0.5])[2] >= floor * (1 - 1e-14))
    single = fit(TPDMP(), demos[::3], list(TASKS))
    t, _, sd = trajectory_uncertainty(single, [0.7])
    assert np.array_equal(sd, calibrated_sd(single, np.array([0.7]), t, single.duration_, False))


# -- families with repeated and time-varying recordings -------------------------------------------
def test_repeated_families_structure_and_split():
    from tpdmp.datasets import repeated as rep

    fams = rep.repeated_families()
    again = rep._drawn.__wrapped__(rep.REPEAT_SEED, rep.N_REPEATED)
    assert [f.half for f in fams].count("sealed") == 4 and len(rep.repeated("tune")) == 4
    for f, (g, _) in zip(fams, again, strict=True):
        for x, y in zip(f.demos, g.demos, strict=True):
            assert np.array_equal(x, y)
        assert f.n_demos == 9 and group_labels(np.asarray(f.task)).tolist() == list(
            np.repeat(np.arange(3), 3))
        durs = np.array([t[-1] for t in f.times])
        nominal = rep.recorder(f.name).duration
        assert np.all(np.abs(durs / nominal - 1) <= rep.DURATION_SPREAD + rep.DT / nominal)
        for d, c in zip(f.demos, f.clean_demos, strict=True):
            # at rest at both ends, start independent of the recording (no noise there)
            np.testing.assert_allclose(c[0], f.generator(f.task[0], np.zeros(1))[0], atol=1e-15)
            assert (f.noise_std > 0) == (not np.array_equal(d, c))
    u = np.linspace(0, 1, 1001)
    w = rep.warp(u, rep.WARP_1, -rep.WARP_2)
    assert w[0] == 0 and abs(w[-1] - 1) < 1e-15 and np.all(np.diff(w) > 0)


def test_old_model_files_load_with_one_recording_per_demo():
    from pathlib import Path

    for path in sorted((Path(__file__).parent / "data" / "format2").glob("*.npz")):
        model = tpdmp.load(path)
        assert model.groups_.tolist() == list(range(model.n_demos_)), path.name
        assert model.group_sd_.shape == model.positions_.shape and not np.any(model.group_sd_)


def test_family_evaluation_of_repeated_recordings_uses_each_recordings_group():
    """families.evaluate on a repeated family: one row per recording, each generated from its
    group's start and goal (it indexed the fitted rows by recording before)."""
    from tpdmp.datasets.families import evaluate
    from tpdmp.datasets.repeated import repeated

    fam = repeated("tune")[0]
    model = fit(TPDMP(), list(fam.demos), np.asarray(fam.task), times=list(fam.times))
    errs = evaluate(model, fam)
    assert errs["own"].shape == (9, fam.n_dofs)
    # the three recordings of a group are compared with one generated motion: their errors
    # differ only through the recordings
    for o in range(9):
        g = model.groups_[o]
        t, x = model.generate(fam.task[o], start=model.starts_[g],
                              goal=None if fam.goal_as_task_param else model.goals_[g])
        uo = (fam.times[o] - fam.times[o][0]) / (fam.times[o][-1] - fam.times[o][0])
        xo = np.stack([np.interp(uo, (t - t[0]) / (t[-1] - t[0]), x[:, j])
                       for j in range(fam.n_dofs)], axis=1)
        np.testing.assert_allclose(errs["own_clean"][o],
                                   np.abs(xo - fam.clean_demos[o]).max(axis=0), rtol=1e-12)


def test_reproduction_warning_names_the_group_mean():
    demos, T = repeated()
    with pytest.warns(tpdmp.ReproductionWarning, match=r"demo \d \(the mean of its 3 recordings\)"):
        Linear2S(n_basis=3).fit(demos, T, goal_as_task_param=False)
    with pytest.warns(tpdmp.ReproductionWarning) as rec:
        Linear2S(n_basis=3).fit(demos[::3], list(TASKS), goal_as_task_param=False)
    assert all("recordings" not in str(w.message) for w in rec)
