"""Behaviour of the TPDMP estimator (GMR1S) on the paper's obstacle task and on bad input."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

import tpdmp
from tpdmp import PAPER_MODEL, TPDMP

T_DEMO = np.array([[0.0903], [0.1598]])
GRID = np.linspace(0.0903, 0.0903 + 2.5 * (0.1598 - 0.0903), 50)


def _paper(**options):
    """:data:`tpdmp.PAPER_MODEL` with some of its ``options`` changed (an ablation)."""
    return {**PAPER_MODEL, "options": {**PAPER_MODEL["options"], **options}}


def obstacle(family="bump", Ts=(0.0903, 0.1598), n=200):
    u = np.linspace(0, 1, n)
    mj = 10 * u**3 - 15 * u**4 + 6 * u**5
    out = []
    for T in Ts:
        p = 2.0 if family == "bump" else 2 + 10 * (T - 0.0903)
        out.append(np.stack([0.5 * mj, T * np.sin(np.pi * mj) ** p], 1))
    return out


@pytest.fixture(scope="module", params=["bump", "shape"])
def fitted(request):
    fam = request.param
    demos = obstacle(fam)
    with pytest.warns(tpdmp.ReproductionWarning):  # the paper's model misses its own demos
        models = {
            "full": TPDMP(**PAPER_MODEL).fit(demos, T_DEMO),
            "no_daem": TPDMP(**PAPER_MODEL, betas=[1.0]).fit(demos, T_DEMO),
            "no_idgmm": TPDMP(**_paper(incomplete_data=False)).fit(demos, T_DEMO),
            "default": TPDMP().fit(demos, T_DEMO),
        }
    heights = {
        name: np.array([m.generate([T])[1][:, 1].max() for T in GRID]) for name, m in models.items()
    }
    return fam, demos, models, heights


# -- the paper's claims on its obstacle task, with the paper's model (PAPER_MODEL) ---------------


def test_height_keeps_rising_with_T_over_the_whole_grid(fitted):
    _, _, _, heights = fitted
    assert np.all(np.diff(heights["full"]) > 0)


@pytest.mark.xfail(
    strict=True,
    reason="measured: with the paper's model (K=6, W=15, alpha_s=3, k=100) the peak misses the demo "
    "at its own T by 13 mm (bump) and 15 mm (shape); no setting of the paper's procedure in the sweep "
    "reaches 2 mm, nor does sharper weighting in T (docs/sensitivity.md §3, §3b: other-demo "
    "components keep 18-33% of the weight at T_o; the own components alone are blurred in s); "
    "with K=6 even the shape demo's own per-demo GMM alone misses its peak by 2.8 mm",
)
def test_each_demo_reproduced_at_its_own_T(fitted):
    _, demos, models, _ = fitted
    m = models["full"]
    for demo, T in zip(demos, T_DEMO[:, 0], strict=True):
        _, x = m.generate([T])
        assert abs(x[:, 1].max() - T) < 2e-3
        assert np.abs(x - demo).max() < 5e-3  # the whole path, not only its peak


def test_default_reproduces_each_demo_at_its_own_T(fitted):
    """The library default (linear prior + demo correction, not in the paper) gives every demo
    back at its own T: the path within 1 mm (0.5 % of the range would be 0.8 mm)."""
    _, demos, models, _ = fitted
    m = models["default"]
    for demo, T in zip(demos, T_DEMO[:, 0], strict=True):
        _, x = m.generate([T])
        assert np.abs(x - demo).max() < 1e-3
    np.testing.assert_array_less(m.reproduction_errors_, 1e-3)


def _own_gmm_peak_error(demos, K, o):
    """Peak error of demo o reproduced by its own per-demo (s, F) GMM alone (the mixture's start)."""
    from tpdmp.core import dmp
    from tpdmp.core.gmm import conditional_terms, gmr

    with pytest.warns(tpdmp.ReproductionWarning):
        m = TPDMP(**dict(PAPER_MODEL, n_components=K, iters_per_beta=1)).fit(demos, T_DEMO)
    w, mu, S = m.demo_gmms_
    t = conditional_terms(w[:, o], mu[:, o], S[:, o], [0], [1])
    F = gmr(t, np.broadcast_to(m.s_[None, :, None], (m.n_dofs_, m.n_steps_, 1)), False)[0][..., 0].T
    x, _ = dmp.rollout(F[:-1], F[1:], m.starts_[o], m.goals_[o], m.duration_, m.times_[1], m.k,
                       m.d_, m.alpha_s)
    return abs(x[:, 1].max() - T_DEMO[o, 0])


def test_why_2mm_at_own_T_is_out_of_reach_with_K6():
    """The reason for the xfail above: with the paper's K = 6 the shape demo at T = 0.1598 is
    missed by more than 2 mm by its *own* GMM alone, which is the best the mixture can give back
    at that T; more components per demo remove this floor (docs/sensitivity.md §3b)."""
    demos = obstacle("shape")
    assert _own_gmm_peak_error(demos, 6, 1) > 2e-3
    assert _own_gmm_peak_error(demos, 10, 1) < 1e-3


def test_task_gating_option_reproduces_each_bump_demo_at_its_own_T():
    """The documented trade-off (docs/sensitivity.md §3b): with the projection and sharper
    weighting in T (not in the paper) each bump demo is met within 2 mm at its own height, the
    heights still rise over the whole grid and extrapolation still beats both ablations."""
    demos = obstacle("bump")
    m = TPDMP(**_paper(task_gating=0.25), projection=True).fit(demos, T_DEMO)
    for T in T_DEMO[:, 0]:
        assert abs(m.generate([T])[1][:, 1].max() - T) < 2e-3
    h = np.array([m.generate([T])[1][:, 1].max() for T in GRID])
    assert np.all(np.diff(h) > 0)
    ext = np.abs(GRID[20:] - h[20:]).mean()
    for ablation in (TPDMP(**PAPER_MODEL, betas=[1.0]),
                     TPDMP(**_paper(incomplete_data=False))):
        with pytest.warns(tpdmp.ReproductionWarning):
            a = ablation.fit(demos, T_DEMO)
        ha = np.array([a.generate([T])[1][:, 1].max() for T in GRID[20:]])
        assert ext < np.abs(GRID[20:] - ha).mean()


def test_reproduction_errors_report_the_own_T_deviation(fitted):
    _, demos, models, _ = fitted
    m = models["full"]
    err = m.reproduction_errors()
    assert err.shape == (2, 2)
    for o, (demo, T) in enumerate(zip(demos, T_DEMO[:, 0], strict=True)):
        _, x = m.generate([T])
        np.testing.assert_allclose(err[o], np.abs(x - demo).max(axis=0), rtol=1e-12)
    # without incomplete data each demo is reproduced by its own GMM, far better than with it
    assert models["no_idgmm"].reproduction_errors()[:, 1].max() < err[:, 1].max()


def test_full_method_extrapolates_better_than_both_ablations(fitted):
    _, _, _, heights = fitted
    ext = {k: np.abs(GRID[20:] - h[20:]).mean() for k, h in heights.items()}
    assert ext["full"] < ext["no_daem"]
    assert ext["full"] < ext["no_idgmm"]
    # the library default extrapolates better still (measured 0.1 / 0.2 mm vs 3.9 / 1.5 mm)
    assert ext["default"] < ext["full"]


def test_without_incomplete_data_extrapolation_saturates(fitted):
    """Sect. 3.1: without the IDGMM the regression surface has a step; heights stop rising."""
    _, _, _, heights = fitted
    h = heights["no_idgmm"]
    assert h[-1] < GRID[-1] - 0.05  # far below the target at the end of the grid


def test_start_and_goal_reached(fitted):
    _, demos, models, _ = fitted
    _, x = models["full"].generate([0.25])
    np.testing.assert_allclose(x[0], demos[0][0], atol=1e-12)
    # past the duration the forcing term fades (s k F -> 0) and the DMP settles at the goal
    _, xl = models["full"].generate([0.25], t_end=4.0)
    np.testing.assert_allclose(xl[-1], demos[0][-1], atol=1e-3)
    _, xg = models["full"].generate([0.25], goal=[0.7, 0.1], t_end=4.0)
    np.testing.assert_allclose(xg[-1], [0.7, 0.1], atol=1e-3)


# -- equivalences of the fast paths -------------------------------------------------------------


@pytest.fixture(scope="module")
def model():
    return TPDMP().fit(obstacle("bump"), T_DEMO)


def test_step_equals_generate_for_fixed_T(model):
    _, x = model.generate([0.2])
    st = model.initial_state()
    xs = [st.x]
    for _ in range(len(x) - 1):
        st = model.step(st, [0.2])
        xs.append(st.x)
    np.testing.assert_allclose(np.array(xs), x, atol=1e-9)


def test_generate_with_changing_T_equals_step_loop(model):
    n = model.n_steps_
    T = np.full((n, 1), 0.1)
    T[n // 3 :] = 0.15
    _, x = model.generate(T)
    st = model.initial_state()
    xs = [st.x]
    for j in range(n - 1):
        st = model.step(st, T[j])
        xs.append(st.x)
    np.testing.assert_allclose(np.array(xs), x, atol=1e-9)
    _, xc = model.generate(lambda t: [0.1] if t < (n // 3) * model.duration_ / (n - 1) - 1e-12
                           else [0.15])
    np.testing.assert_allclose(xc, x, atol=1e-12)


def test_height_change_during_motion_raises_the_peak(model):
    n = model.n_steps_
    T = np.full((n, 1), 0.12)
    T[(n - 1) // 3 :] = 0.18
    _, x = model.generate(T)
    _, x_low = model.generate([0.12])
    assert x[:, 1].max() > x_low[:, 1].max() + 0.03


def test_predict_forcing_variance_positive_and_mean_matches(model):
    s = np.linspace(0.01, 1, 30)
    mean, var = model.predict_forcing(s, [0.2], return_cov=True)
    assert mean.shape == var.shape == (30, 2)
    assert np.all(var > 0)
    np.testing.assert_allclose(mean, model.predict_forcing(s, [0.2]), atol=1e-12)
    Ts = np.column_stack([np.linspace(0.05, 0.3, 30)])
    mean2, var2 = model.predict_forcing(s, Ts, return_cov=True)
    np.testing.assert_allclose(mean2, model.predict_forcing(s, Ts), atol=1e-12)
    assert np.all(var2 > 0)


def test_conditional_gmms_are_normalized_gmms(model):
    gmms = model.conditional_gmms([0.2])
    assert len(gmms) == 2
    for g in gmms:
        assert g.n_features == 2
        np.testing.assert_allclose(g.weights.sum(), 1.0)


def test_fit_is_deterministic():
    demos = obstacle("shape")
    a = TPDMP(init="kmeans").fit(demos, T_DEMO)
    b = TPDMP(init="kmeans").fit(demos, T_DEMO)
    np.testing.assert_array_equal(a.mixture_.covariances, b.mixture_.covariances)


def test_extreme_task_parameters_give_finite_output(model):
    for T in (1e6, -1e6, 1e3, 0.0):
        _, x = model.generate([T])
        assert np.all(np.isfinite(x))
        assert np.all(np.isfinite(model.predict_forcing([0.5, 0.1], [T])))
    st = model.step(model.initial_state(), [1e6])
    assert np.all(np.isfinite(st.x))


def test_ablation_switches(model):
    demos = obstacle("bump")
    nd = TPDMP(betas=[1.0]).fit(demos, T_DEMO)
    assert nd.trace_.betas == [1.0]
    ni = TPDMP(options={"incomplete_data": False}).fit(demos, T_DEMO)
    assert ni.idgmm_ is None
    assert len(model.trace_.betas) == 10


def test_get_and_set_params():
    m = TPDMP(n_components=4)
    p = m.get_params()
    assert p["n_components"] == 4 and "n_input_components" in p
    m.set_params(n_input_components=20)
    assert m.n_input_components == 20
    with pytest.raises(ValueError, match="unknown parameter"):
        m.set_params(bogus=1)


# -- goals as task variables (Sect. 6.2.2) -----------------------------------------------------


def _goal_demos(Ts=(0.0, 1.0), n=150):
    u = np.linspace(0, 1, n)
    mj = 10 * u**3 - 15 * u**4 + 6 * u**5
    demos = []
    for T in Ts:
        g = 0.3 + 0.5 * T  # goal linear in the task parameter
        demos.append(np.stack([g * mj + 0.05 * np.sin(np.pi * mj), -0.2 * mj], 1))
    return demos


@pytest.mark.parametrize("variant_b", [False, True])
def test_goal_learned_as_task_variable(variant_b):
    demos = _goal_demos()
    m = TPDMP(eps=1e-4, options={"goal_in_idgmm": variant_b}).fit(demos, [[0.0], [1.0]],
                                                    goal_as_task_param=True)
    g0, g1, g_mid = (m.predict_goal([t])[0] for t in (0.0, 1.0, 0.5))
    # the goal moves with T in the right direction and interpolates between the demos
    assert g0 < g_mid < g1
    assert abs(g_mid - 0.55) < 0.05
    # a DOF whose goal is the same in every demo keeps it
    np.testing.assert_allclose(m.predict_goal([0.5])[1], -0.2, atol=1e-3)
    _, x = m.generate([0.5], t_end=4.0)  # settles at the predicted goal
    np.testing.assert_allclose(x[-1, 0], g_mid, atol=1e-3)


def test_goal_variant_b_extrapolates_further_than_a():
    demos = _goal_demos()
    with pytest.warns(tpdmp.ReproductionWarning):
        a = TPDMP(**PAPER_MODEL, eps=1e-4).fit(demos, [[0.0], [1.0]], goal_as_task_param=True)
        b = TPDMP(**_paper(goal_in_idgmm=True), eps=1e-4).fit(demos, [[0.0], [1.0]],
                                                                  goal_as_task_param=True)
    slope = {n: (m.predict_goal([2.0])[0] - m.predict_goal([1.0])[0]) for n, m in
             (("a", a), ("b", b))}
    assert slope["b"] > slope["a"] > 0


def test_predict_goal_requires_learned_goals(model):
    with pytest.raises(ValueError, match="goal_as_task_param"):
        model.predict_goal([0.1])


# -- saving and loading --------------------------------------------------------------------------


def test_save_load_round_trip(model, tmp_path):
    path = tmp_path / "m.npz"
    model.save(path)
    m2 = tpdmp.load(path)
    for T in (0.1, 0.25):
        np.testing.assert_array_equal(model.generate([T])[1], m2.generate([T])[1])
    assert m2.get_params() == {k: (list(v) if isinstance(v, tuple) else v)
                               for k, v in model.get_params().items()}
    with np.load(path, allow_pickle=False) as f:
        assert all(f[k].dtype != object for k in f.files)


def test_load_rejects_corrupted_and_foreign_files(model, tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a model")
    with pytest.raises(tpdmp.ModelFileError, match="not a readable tpdmp model"):
        tpdmp.load(bad)
    with pytest.raises(ValueError, match="does not exist"):
        tpdmp.load(tmp_path / "missing.npz")
    good = tmp_path / "m.npz"
    model.save(good)
    # truncated file
    trunc = tmp_path / "trunc.npz"
    trunc.write_bytes(good.read_bytes()[:200])
    with pytest.raises(ValueError):
        tpdmp.load(trunc)
    # wrong version
    with np.load(good, allow_pickle=False) as f:
        content = {k: f[k] for k in f.files}
    meta = json.loads(str(content["__meta__"]))
    meta["version"] = 999
    content["__meta__"] = np.array(json.dumps(meta))
    wrong = tmp_path / "wrong.npz"
    np.savez(wrong, **content)
    with pytest.raises(ValueError, match="version 999"):
        tpdmp.load(wrong)
    # a missing array
    content["__meta__"] = np.array(json.dumps(dict(meta, version=tpdmp.io.VERSION)))
    del content["mix.covariances"]
    missing = tmp_path / "missing_arr.npz"
    np.savez(missing, **content)
    with pytest.raises(ValueError, match="corrupted"):
        tpdmp.load(missing)
    # a plain npz without metadata
    plain = tmp_path / "plain.npz"
    np.savez(plain, a=np.zeros(3))
    with pytest.raises(ValueError, match="not a tpdmp model"):
        tpdmp.load(plain)
    assert zipfile.is_zipfile(good)


# -- bad input -------------------------------------------------------------------------------------


def test_bad_input_raises_named_value_errors(model):
    demos = obstacle("bump")
    with pytest.raises(ValueError, match="demos"):
        TPDMP().fit(demos[:1], T_DEMO[:1])
    bad = [demos[0].copy(), demos[1]]
    bad[0][5, 1] = np.nan
    with pytest.raises(ValueError, match=r"demos\[0\]"):
        TPDMP().fit(bad, T_DEMO)
    bad[0][5, 1] = np.inf
    with pytest.raises(ValueError, match=r"demos\[0\]"):
        TPDMP().fit(bad, T_DEMO)
    with pytest.raises(ValueError, match="same number of DOFs"):
        TPDMP().fit([demos[0], demos[1][:, :1]], T_DEMO)
    with pytest.raises(ValueError, match="task_params"):
        TPDMP().fit(demos, [[0.1]])
    with pytest.raises(ValueError, match="constant across demos"):
        TPDMP().fit(demos, [[0.1, 1.0], [0.2, 1.0]])
    with pytest.raises(ValueError, match="at least two distinct task values"):
        TPDMP().fit(demos + [demos[0]], [[0.1], [0.1], [0.1]])  # repeats: tests/test_groups.py
    with pytest.raises(ValueError, match="task_params"):
        TPDMP().fit(demos, [[np.nan], [0.2]])
    with pytest.raises(ValueError, match="times"):
        TPDMP().fit(demos, T_DEMO, times=[np.zeros(200), np.linspace(0, 1, 200)])
    with pytest.raises(ValueError, match="duration"):
        model.generate([0.1], duration=0.0)
    with pytest.raises(ValueError, match="t_end"):
        model.generate([0.1], t_end=0.5)
    with pytest.raises(ValueError, match="task_params"):
        model.generate([0.1, 0.2])
    with pytest.raises(ValueError, match="task_params"):
        model.step(model.initial_state(), [0.1, 0.2])
    with pytest.raises(ValueError, match="start"):
        model.generate([0.1], start=[0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="n_components"):
        TPDMP(n_components=0).fit(demos, T_DEMO)
    with pytest.raises(ValueError, match="betas"):
        TPDMP(betas=[0.0, 1.0]).fit(demos, T_DEMO)
    for g in (0.0, 1.5, np.nan):
        with pytest.raises(ValueError, match="task_gating"):
            TPDMP(options={"task_gating": g}).fit(demos, T_DEMO)
    with pytest.raises(ValueError, match="not fitted"):
        TPDMP().generate([0.1])
    # nothing was lost: the fitted model still works
    assert np.all(np.isfinite(model.generate([0.1])[1]))
