"""Issue 18 items 2, 3 and the CLI parts of 6: the distance from the demonstrated set, the
extrapolation warning, goals learned when the demos' goals differ ('auto'), reproduction errors
that are what ``generate`` returns, and the CLI's refusal of uncertainty options that do not
apply."""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest
from scipy.optimize import nnls

import tpdmp
from conftest import FACTORIES
from tpdmp import TPDMP, ExtrapolationWarning, ReproductionWarning
from tpdmp.baselines import GPR1S, GPR2S, LWR2S, Linear2S
from tpdmp.estimators._distance import EXTRAPOLATION_THRESHOLD, task_distance, worst_distance
from tpdmp.estimators.uncertainty import (
    COVERAGE_LEVELS,
    band_label,
    forcing_variance_band,
    nominal_level,
    observed_coverage,
    trajectory_uncertainty,
)

DMP_BASED = [k for k in FACTORIES if k != "TPGMM"]
T_DEMO = np.array([[0.1], [0.2], [0.3]])  # spread 0.2


def _mj(u):
    return 10 * u**3 - 15 * u**4 + 6 * u**5


def reach(T_values, goal_slope=1.0, n=50):
    """2-DOF reaches whose goal in DOF 0 is ``1 + goal_slope * T`` (DOF 1 a bump of height T
    ending at 0): the goals differ with T unless ``goal_slope == 0``. Same start (0, 0)."""
    u = np.linspace(0.0, 1.0, n)
    m = _mj(u)
    return [np.stack([(1.0 + goal_slope * T) * m, T * np.sin(np.pi * m) ** 2], axis=1)
            for T in np.asarray(T_values, dtype=float).ravel()]


def _extrapolation_warnings(record):
    return [w for w in record if issubclass(w.category, ExtrapolationWarning)]


def _calls(fn):
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        fn()
    return _extrapolation_warnings(rec)


# -- task_distance: closed forms --------------------------------------------------------------
def test_distance_on_an_interval_is_the_gap_in_ranges():
    D = np.array([[0.1], [0.3]])  # spread 0.2
    Q = np.array([[0.2], [0.1], [0.3], [0.4], [0.0], [-0.1], [0.35]])
    np.testing.assert_allclose(task_distance(D, Q), [0, 0, 0, 0.5, 0.5, 1.0, 0.25], atol=1e-12)


def test_distance_to_a_rectangle_hull_in_spreads():
    """Corners of [0, 2] x [0, 1] (spreads 2 and 1): beside a face the gap over the spread, beyond
    a corner the Euclidean distance of the scaled gaps, 0 inside and on the boundary."""
    D = np.array([[0, 0], [2, 0], [0, 1], [2, 1], [1, 0.5]], dtype=float)
    Q = np.array([[1, 0.5], [2, 0.3], [0.5, 0.0], [3, 0.5], [1, -2], [4, 3], [-1, -1]])
    expect = [0, 0, 0, 0.5, 2.0, np.hypot(1.0, 2.0), np.hypot(0.5, 1.0)]
    np.testing.assert_allclose(task_distance(D, Q), expect, rtol=1e-9, atol=1e-9)


def test_hull_not_box_demos_on_a_diagonal():
    """Demos on the diagonal of the unit square: its box corners are 'inside the box' but
    sqrt(2)/2 spreads from every point the demos span; the midpoint is inside."""
    D = np.array([[0, 0], [0.5, 0.5], [1, 1]], dtype=float)
    Q = np.array([[1, 0], [0, 1], [0.25, 0.25], [2, 2]])
    np.testing.assert_allclose(task_distance(D, Q), [np.sqrt(0.5), np.sqrt(0.5), 0, np.sqrt(2)],
                               rtol=1e-9, atol=1e-9)


def test_distance_to_a_slanted_face():
    """Triangle (0,0), (1,0), (0,1): (1, 1) projects onto the middle of the slanted edge."""
    D = np.array([[0, 0], [1, 0], [0, 1]], dtype=float)
    np.testing.assert_allclose(task_distance(D, np.array([[1.0, 1.0], [0.2, 0.2]])),
                               [1 / np.sqrt(2), 0], rtol=1e-9, atol=1e-9)


def _reference_distance(V, u):
    """Distance of u to the hull of the rows of V by non-negative least squares with the
    simplex row weighted by 1e4: ``|V^T w - u|^2 + 1e8 (sum w - 1)^2``; its minimum is the
    squared distance up to a relative 1e-8 / (1e8 * |V|^2)-size term, so 1e-6 is ample."""
    A = np.vstack([V.T, 1e4 * np.ones(V.shape[0])])
    w, _ = nnls(A, np.append(u, 1e4), maxiter=10_000)
    return float(np.linalg.norm(V.T @ w - u))


@pytest.mark.parametrize("dims, n_demos", [(2, 3), (2, 6), (3, 4), (3, 8)])
def test_distance_equals_a_least_squares_reference_and_worst_distance_the_max(dims, n_demos):
    rng = np.random.default_rng(dims * 10 + n_demos)
    D = rng.normal(size=(n_demos, dims)) * rng.uniform(0.5, 3.0, size=dims)
    spread = np.ptp(D, axis=0)
    Q = D.mean(axis=0) + rng.normal(size=(40, dims)) * spread
    got = task_distance(D, Q)
    ref = np.array([_reference_distance(D / spread, q / spread) for q in Q])
    np.testing.assert_allclose(got, np.where(ref > 1e-7, ref, 0.0), atol=1e-6)
    w = rng.dirichlet(np.ones(n_demos), size=10)  # convex combinations: inside
    assert np.all(task_distance(D, w @ D) == 0.0)
    # worst_distance: the max where it exceeds the threshold (exactly the same projection)
    assert worst_distance(D, Q) == got.max()
    near = Q[got <= EXTRAPOLATION_THRESHOLD]
    assert worst_distance(D, near) <= EXTRAPOLATION_THRESHOLD


def test_model_task_distance_shapes_and_validation():
    m = Linear2S().fit(reach(T_DEMO.ravel()), T_DEMO)
    assert m.task_distance([0.2]) == 0.0 and isinstance(m.task_distance(0.2), float)
    assert m.task_distance([0.5]) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(m.task_distance([[0.5], [0.0], [0.25]]), [1.0, 0.5, 0.0],
                               atol=1e-12)
    with pytest.raises(ValueError, match="task_params"):
        m.task_distance([[0.1, 0.2]])
    with pytest.raises(ValueError, match="task_params"):
        m.task_distance([np.nan])


# -- the extrapolation warning -------------------------------------------------------------------
@pytest.fixture(scope="module")
def fitted():
    demos = reach(T_DEMO.ravel())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ReproductionWarning)
        return {name: f().fit(demos, T_DEMO) for name, f in FACTORIES.items()}


@pytest.mark.parametrize("name", list(FACTORIES))
def test_generate_warns_once_beyond_the_threshold_naming_the_distance(fitted, name):
    m = fitted[name]
    # 0.3 + 0.2 * d: inside, just below and beyond the threshold (0.25 spreads)
    assert _calls(lambda: m.generate([0.25])) == []
    assert _calls(lambda: m.generate([0.3 + 0.2 * 0.24])) == []
    got = _calls(lambda: m.generate([0.3 + 0.2 * 0.3]))
    assert len(got) == 1 and "0.3 demonstrated spreads" in str(got[0].message)
    assert got[0].filename == __file__  # points at the caller
    got = _calls(lambda: m.generate([0.1 - 0.2 * 5]))
    assert len(got) == 1 and " 5 demonstrated spreads" in str(got[0].message)
    # a task sequence that leaves the demonstrated range (up to 0.9, held from the middle on):
    # one warning, the largest distance (0.9 - 0.3) / 0.2 = 3
    ramp = np.minimum(np.linspace(0.2, 1.6, m.n_steps_), 0.9)[:, None]
    got = _calls(lambda: m.generate(ramp))
    assert len(got) == 1 and " 3 demonstrated spreads" in str(got[0].message)


@pytest.mark.parametrize("name", list(FACTORIES))
def test_step_never_warns(fitted, name):
    m = fitted[name]

    def loop():
        state = m.initial_state(task_params=[5.0]) if name == "TPGMM" else m.initial_state()
        for _ in range(5):
            state = m.step(state, [5.0])

    assert _calls(loop) == []


@pytest.mark.parametrize("name", DMP_BASED)
def test_predict_forcing_warns_once(fitted, name):
    m = fitted[name]
    s = np.linspace(0.05, 1.0, 7)
    assert _calls(lambda: m.predict_forcing(s, [0.2])) == []
    far = np.full((7, 1), 0.2)
    far[3] = 1.0
    got = _calls(lambda: m.predict_forcing(s, far))
    assert len(got) == 1 and " 3.5 demonstrated" in str(got[0].message)


def test_predict_goal_and_trajectory_uncertainty_warn_once():
    m = FACTORIES["TPDMP"]().fit(reach(T_DEMO.ravel()), T_DEMO, goal_as_task_param=True)
    assert _calls(lambda: m.predict_goal([0.15])) == []
    assert len(_calls(lambda: m.predict_goal([0.6]))) == 1
    for band in (trajectory_uncertainty, forcing_variance_band):  # calibrated (refits), GMR
        assert _calls(lambda b=band: b(m, [0.15])) == []
        got = _calls(lambda b=band: b(m, [0.6]))
        assert len(got) == 1 and got[0].filename == __file__
    g = FACTORIES["GPR1S"]().fit(reach(T_DEMO.ravel()), T_DEMO, goal_as_task_param=True)
    assert len(_calls(lambda: g.goal_at([0.5, 1.0], [0.6]))) == 1


def test_the_warning_is_silenced_by_the_standard_filter(fitted):
    m = fitted["TPDMP"]
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        warnings.filterwarnings("ignore", category=tpdmp.ExtrapolationWarning)
        m.generate([2.0])
        trajectory_uncertainty(m, [2.0])
    assert rec == []
    with warnings.catch_warnings():  # and as an error, for a pipeline that must stop
        warnings.simplefilter("error", tpdmp.ExtrapolationWarning)
        with pytest.raises(tpdmp.ExtrapolationWarning):
            m.generate([2.0])
        m.generate([0.2])


# -- goals: 'auto' for every estimator -----------------------------------------------------------
@pytest.mark.parametrize("name", list(FACTORIES))
def test_auto_learns_goals_exactly_when_they_differ(name):
    """Goal of DOF 0 = 1 + slope T over T in [0.1, 0.3] (DOF range about 1.3): a spread of 0.2
    slope; learned above reproduction_tol = 0.5 % of the range, not below."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ReproductionWarning)
        for slope, learned in ((1.0, True), (0.05, True), (0.01, False), (0.0, False)):
            m = FACTORIES[name]().fit(reach(T_DEMO.ravel(), slope), T_DEMO)
            assert m.goal_as_task_param_ is learned, slope
            assert m.learns_goal_ is learned
            for choice in (True, False):
                m2 = FACTORIES[name]().fit(reach(T_DEMO.ravel(), slope), T_DEMO,
                                           goal_as_task_param=choice)
                assert m2.goal_as_task_param_ is choice


@pytest.mark.parametrize("name", list(FACTORIES))
def test_goal_as_task_param_is_validated_and_fit_leaves_the_model_unchanged(name):
    m = FACTORIES[name]()
    before = dict(m.__dict__)
    for bad in ("yes", 1, None):
        with pytest.raises(ValueError, match="goal_as_task_param must be 'auto', True or False"):
            m.fit(reach(T_DEMO.ravel()), T_DEMO, goal_as_task_param=bad)
    assert m.__dict__.keys() == before.keys()


@pytest.mark.parametrize("name", list(FACTORIES))
def test_reproduction_errors_are_what_generate_returns(name):
    """With default arguments (the demos share their start): max_t |generate(T_o) - demo_o|."""
    demos = reach(T_DEMO.ravel(), 1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ReproductionWarning)
        for choice in ("auto", False):
            m = FACTORIES[name]().fit(demos, T_DEMO, goal_as_task_param=choice)
            errs = m.reproduction_errors()
            for o, T in enumerate(T_DEMO):
                _, x = m.generate(T)
                np.testing.assert_array_equal(errs[o], np.abs(x - demos[o]).max(axis=0))
            assert np.array_equal(m.reproduction_errors_, errs)
    # the fixed goal (the mean, 1.2) is 0.1 from demo 0's goal 1.1 in DOF 0: the motion ends
    # near it (the baselines' DMP settles to 97.7 % of the offset by the duration)
    assert m.goal_as_task_param_ is False and errs[0, 0] > 0.09


@pytest.mark.parametrize("name", list(FACTORIES))
def test_every_estimator_warns_when_it_misses_its_demos(name):
    """Goals that differ, fixed on purpose: every estimator misses demo 0 by about 0.1 (7.7 %
    of DOF 0's range) and says so, naming the goals (whichever DOF is missed most); with 'auto'
    the TPDMP reproduces them."""
    demos = reach(T_DEMO.ravel(), 1.0)
    hint = "more components" if name == "TPGMM" else "more basis functions|demo_correction|" \
        "more components"
    with pytest.warns(ReproductionWarning, match="goals differ by 0.2 in DOF 0") as rec:
        FACTORIES[name]().fit(demos, T_DEMO, goal_as_task_param=False)
    assert re.search(hint, str(rec[0].message))
    if name == "TPDMP":
        with warnings.catch_warnings():
            warnings.simplefilter("error", ReproductionWarning)
            FACTORIES[name]().fit(demos, T_DEMO)


def test_linear2s_warns_at_three_percent_of_the_range():
    """Three demos whose bump height is quadratic in T: the affine regression of Linear2S misses
    the middle one (the issue: no warning at 3 % of the range)."""
    u = np.linspace(0, 1, 60)
    m = _mj(u)
    T = np.array([[0.0], [0.5], [1.0]])
    demos = [np.stack([m, (0.1 + t**2) * np.sin(np.pi * m) ** 2], axis=1) for t in T.ravel()]
    with pytest.warns(ReproductionWarning, match=r"demo \d is reproduced .* Linear2S"):
        model = Linear2S().fit(demos, T)
    assert model.reproduction_errors()[1, 1] > 0.005 * 1.1  # 0.5 % of DOF 1's range 1.1


@pytest.mark.parametrize("cls", [Linear2S, LWR2S, GPR2S, GPR1S])
def test_predict_goal_is_a_deprecated_alias(cls):
    demos = reach(T_DEMO.ravel(), 1.0)
    kw = {"max_fit_points": 60, "n_restarts": 0} if cls is GPR1S else (
        {"n_restarts": 0} if cls is GPR2S else {})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ReproductionWarning)
        with pytest.warns(DeprecationWarning, match="predict_goal=...\\) is deprecated"):
            old = cls(predict_goal=False, **kw).fit(demos, T_DEMO)
        assert old.goal_as_task_param_ is False
        with pytest.warns(DeprecationWarning):
            old = cls(predict_goal=True, **kw).fit(demos, T_DEMO)
        new = cls(**kw).fit(demos, T_DEMO, goal_as_task_param=True)
        np.testing.assert_array_equal(old.generate([0.25])[1], new.generate([0.25])[1])
        with pytest.raises(ValueError, match="contradicts goal_as_task_param"), \
                pytest.warns(DeprecationWarning):
            cls(predict_goal=True, **kw).fit(demos, T_DEMO, goal_as_task_param=False)


@pytest.mark.parametrize("name", list(FACTORIES))
def test_goal_decision_survives_save_and_load(name, tmp_path):
    demos = reach(T_DEMO.ravel(), 1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ReproductionWarning)
        for choice in ("auto", False):
            m = FACTORIES[name]().fit(demos, T_DEMO, goal_as_task_param=choice)
            m.save(tmp_path / "m.npz")
            back = tpdmp.load(tmp_path / "m.npz")
            assert back.goal_as_task_param_ is m.goal_as_task_param_
            np.testing.assert_array_equal(back.generate([0.25])[1], m.generate([0.25])[1])


# -- what the user sees: the band's label ------------------------------------------------------
def test_band_label_and_refusal(fitted):
    for name in FACTORIES:  # three demos: leave-one-out; the level from n_std (erf(2 / sqrt 2))
        assert (band_label(fitted[name])
                == "95 % predictive band (+-2 sd, calibrated by leave-one-demo-out)")
    assert (band_label(fitted["TPDMP"], "gmr")
            == "GMR variance of the residual mixture, not a predictive band")
    paper = TPDMP(**{**tpdmp.PAPER_MODEL, "n_components": 2, "n_input_components": 3,
                     "betas": [0.5, 1.0]})
    assert "the paper's mixture" in band_label(paper, "gmr")
    for name in FACTORIES:
        if name != "TPDMP":
            with pytest.raises(ValueError, match=f"not available for {name}"):
                band_label(fitted[name], "gmr")
            with pytest.raises(ValueError, match=f"not available for {name}"):
                forcing_variance_band(fitted[name], [0.2])
    with pytest.raises(ValueError, match="kind must be one of"):
        band_label(fitted["TPDMP"], "other")


def test_band_label_names_the_level_and_the_two_demo_basis(fitted):
    """The nominal level is the Gaussian mass within +-n_std (68.27 % for 1 sd, 99.73 % for 3,
    99.99994 % for 5, shown 99.9999: digits until it is not rounded to 100); with two demos the
    band is the other demo's difference (basis 'other-demo') and the label says so."""
    m = fitted["Linear2S"]
    assert band_label(m, n_std=1).startswith("68 % predictive band (+-1 sd, ")
    assert band_label(m, n_std=3).startswith("99.7 % predictive band (+-3 sd, ")
    assert band_label(m, n_std=5).startswith("99.9999 % predictive band (+-5 sd, ")
    with pytest.raises(ValueError, match="n_std"):
        band_label(m, n_std=0)
    two = Linear2S().fit(reach(T_DEMO.ravel()[:2]), T_DEMO[:2])
    assert (band_label(two)
            == "95 % predictive band (+-2 sd, calibrated by holding the other demo)")
    with pytest.raises(ValueError, match="fitted"):
        band_label(Linear2S())


# -- the coverage curve: nominal against observed -------------------------------------------
def test_nominal_level_is_the_gaussian_mass_within_n_std():
    # erf(1 / sqrt 2), erf(sqrt 2), erf(3 / sqrt 2) to 16 digits (tables of the normal law)
    np.testing.assert_allclose(nominal_level([1.0, 2.0, 3.0]),
                               [0.6826894921370859, 0.9544997361036416, 0.9973002039367398],
                               rtol=1e-15)
    assert COVERAGE_LEVELS[1] == nominal_level(1.0) and COVERAGE_LEVELS[4] == nominal_level(2.0)
    with pytest.raises(ValueError, match="n_std"):
        nominal_level(-1.0)


def test_observed_coverage_closed_form_on_placed_errors():
    """Errors placed at the quantiles |e| / sd = Phi^-1((1 + q_k) / 2), q_k = (k + 1/2) / N:
    inside the band of level p are exactly the k with q_k <= p, i.e. round(p N) of N (no q_k
    lies within 1 / (2 N) of the levels used)."""
    from scipy.special import ndtri

    N = 1000
    q = (np.arange(N) + 0.5) / N
    sd = np.random.default_rng(3).uniform(0.1, 10.0, N)
    err = sd * ndtri(0.5 * (1 + q)) * np.where(np.arange(N) % 2, 1.0, -1.0)  # sign is ignored
    levels = [0.5, 0.8, 0.9, 0.95, 0.99]
    got = observed_coverage(err.reshape(50, 20), sd.reshape(50, 20), levels)
    np.testing.assert_array_equal(got, np.round(np.array(levels) * N) / N)


def test_observed_coverage_of_a_gaussian_sample_is_its_level():
    """Errors drawn from N(0, sd^2) (seeded, n = 200000): every level within 5 binomial standard
    deviations sqrt(p (1 - p) / n) <= 0.0011 of the nominal one."""
    rng = np.random.default_rng(11)
    n = 200_000
    sd = rng.uniform(0.5, 2.0, n)
    err = rng.normal(0.0, sd)
    p = np.array(COVERAGE_LEVELS)
    got = observed_coverage(err, sd)
    assert np.all(np.abs(got - p) <= 5 * np.sqrt(p * (1 - p) / n)), got - p
    # a band half as wide covers the mass within z / 2: erf(z / (2 sqrt 2))
    from scipy.special import erf, ndtri

    half = observed_coverage(err, 0.5 * sd, p)
    expect = erf(ndtri(0.5 * (1 + p)) / (2 * np.sqrt(2)))
    assert np.all(np.abs(half - expect) <= 5 * np.sqrt(expect * (1 - expect) / n))


def test_observed_coverage_atol_and_refusals():
    err = np.array([[0.0, 1e-15], [0.5, 3.0]])
    sd = np.array([[0.0, 0.0], [1.0, 1.0]])  # two pinned entries: covered only with the allowance
    np.testing.assert_array_equal(observed_coverage(err, sd, [0.5, 0.99]), [0.5, 0.5])
    np.testing.assert_array_equal(observed_coverage(err, sd, [0.5, 0.99], atol=[1e-12, 1e-12]),
                                  [0.75, 0.75])
    for kwargs, match in (({"sd": sd[:1]}, "sd must have the shape"),
                          ({"sd": -sd}, "sd must be >= 0"),
                          ({"levels": [0.5, 1.0]}, "levels"),
                          ({"levels": []}, "levels"),
                          ({"atol": -1.0}, "atol must be >= 0"),
                          ({"atol": [1.0, 2.0, 3.0]}, "atol must broadcast"),
                          ({"errors": [[np.nan, 0], [0, 0]]}, "errors")):
        args = {"errors": err, "sd": sd, "levels": [0.5], **kwargs}
        with pytest.raises(ValueError, match=match):
            observed_coverage(**args)
