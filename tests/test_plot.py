"""General plots (any number of DOFs and task dims) and the trajectory uncertainty.

Figures are built with the Agg backend (no display); the tests check what a figure shows (panel
count, labels, the drawn data), not pixels. The uncertainty propagation through the linear
rollout is checked against Monte Carlo sampling of the forcing term (seeded).
"""

from __future__ import annotations

import numpy as np
import pytest

from tpdmp import TPDMP, dmp
from tpdmp.uncertainty import forcing_response, trajectory_uncertainty

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")

from tpdmp import plot  # noqa: E402

N_STEPS = 60


def synthetic_demos(n_dofs: int, n_task_dims: int, n_steps: int = N_STEPS):
    """Demos whose bump amplitude of each DOF is linear in the task parameters."""
    t = np.linspace(0.0, 1.0, n_steps)
    mj = 10 * t**3 - 15 * t**4 + 6 * t**5
    bump = np.sin(np.pi * mj) ** 2
    T = (np.array([[0.1], [0.2], [0.3]]) if n_task_dims == 1
         else np.array([[0.1, 0.0], [0.3, 0.0], [0.2, 0.2]]))
    demos = []
    for Tm in T:
        amp = [(0.5 + 0.1 * b) * sum((1 + d) * v for d, v in enumerate(Tm)) for b in range(n_dofs)]
        demos.append(np.stack([0.1 * (b + 1) * mj + amp[b] * bump for b in range(n_dofs)], 1))
    return demos, T


@pytest.fixture(scope="module")
def models():
    """Small fitted models keyed by (n_dofs, n_task_dims)."""
    out = {}
    for key in ((1, 1), (3, 1), (7, 1), (2, 2), (3, 2)):
        demos, T = synthetic_demos(*key)
        out[key] = TPDMP(n_components=3, n_input_components=4).fit(demos, T)
    return out


def panels(fig):
    return [a for a in fig.axes if a.get_label() != "<colorbar>"]




# --- figures -------------------------------------------------------------------------------------
@pytest.mark.parametrize("key", [(1, 1), (3, 1), (7, 1), (2, 2), (3, 2)])
def test_demonstrations_reproductions_generated_for_any_dofs_and_task_dims(models, key):
    n_dofs, n_task = key
    m = models[key]
    demos = list(m.positions_)
    path = 1 if n_dofs in (2, 3) else 0
    fig = plot.plot_demonstrations(demos, m.task_params_)
    assert len(panels(fig)) == n_dofs + path
    time_axes = panels(fig)[:n_dofs]
    assert [a.get_ylabel() for a in time_axes] == [f"DOF {b}" for b in range(n_dofs)]
    # each time panel shows every demo's DOF
    for b, ax in enumerate(time_axes):
        ys = [ln.get_ydata() for ln in ax.get_lines()]
        assert len(ys) == len(demos)
        np.testing.assert_array_equal(ys[-1], demos[-1][:, b])
    if n_dofs == 3:
        assert panels(fig)[-1].name == "3d"
    fig = plot.plot_reproductions(m)
    assert len(panels(fig)) == n_dofs + path
    # dashed demo and solid reproduction per demo; the solid one is what generate returns
    lines = panels(fig)[0].get_lines()
    assert [ln.get_linestyle() for ln in lines] == ["--", "-"] * m.n_demos_
    _, x = m.generate(m.task_params_[0], start=m.starts_[0], goal=m.goals_[0])
    np.testing.assert_allclose(lines[1].get_ydata(), x[:, 0])
    values = np.linspace(0.05, 0.4, 4)[:, None] * np.ones(n_task)
    fig = plot.plot_generated(m, values, uncertainty="independent")
    ax = panels(fig)[0]
    assert len(ax.collections) == values.shape[0]  # one band per motion
    assert len(ax.get_lines()) == m.n_demos_ + values.shape[0]


def test_path_choice_and_names(models):
    m = models[(7, 1)]
    fig = plot.plot_generated(m, [0.2, 0.25], path=(0, 2, 4), show_demos=False,
                              dof_names=[f"q{j} (rad)" for j in range(7)])
    assert len(panels(fig)) == 8 and panels(fig)[-1].name == "3d"
    assert panels(fig)[-1].get_xlabel() == "q0 (rad)" and panels(fig)[-1].get_zlabel() == "q4 (rad)"
    fig = plot.plot_demonstrations(list(m.positions_), m.task_params_, path=None)
    assert len(panels(fig)) == 7
    fig = plot.plot_reproductions(m, path=(1, 2), time_panels=False)
    assert len(panels(fig)) == 1 and panels(fig)[0].get_title() == "path"
    with pytest.raises(ValueError, match="nothing to draw"):
        plot.plot_generated(m, [0.2], path=None, time_panels=False)
    with pytest.raises(ValueError, match="path"):
        plot.plot_demonstrations(list(m.positions_), m.task_params_, path=(0, 9))
    with pytest.raises(ValueError, match="dof_names"):
        plot.plot_demonstrations(list(m.positions_), m.task_params_, dof_names=["a"])
    with pytest.raises(ValueError, match="task_values"):
        plot.plot_generated(m, np.zeros((2, 2)))
    with pytest.raises(ValueError, match="task_params"):
        plot.plot_demonstrations(list(m.positions_), [0.1, 0.2])


def test_demonstrations_with_time_stamps_and_different_lengths():
    demos = [np.random.default_rng(0).normal(size=(n, 3)) for n in (20, 30)]
    times = [np.linspace(0, 2.0, 20), np.linspace(0, 3.0, 30)]
    fig = plot.plot_demonstrations(demos, [[0.0], [1.0]], times=times)
    ax = panels(fig)[0]
    assert [ln.get_xdata()[-1] for ln in ax.get_lines()] == [2.0, 3.0]
    with pytest.raises(ValueError, match="times"):
        plot.plot_demonstrations(demos, [[0.0], [1.0]], times=times[::-1])
    # without task parameters the demos are numbered
    fig = plot.plot_demonstrations(demos, None)
    labels = [t.get_text() for t in panels(fig)[0].get_legend().get_texts()]
    assert labels == ["demo 1", "demo 2"]


def test_regression_surfaces_for_1d_and_2d_task(models):
    fig = plot.plot_regression_surfaces({"a": models[(3, 1)]}, np.linspace(0.1, 0.5, 12), dof=2,
                                        task_values=[0.1, 0.2, 0.3], n_interp=6)
    ax = panels(fig)[0]
    assert ax.get_xlabel() == "phase s" and "k = 100" in ax.get_title()
    lo, hi = ax.get_ylim()
    assert lo < 0.1 and hi > 0.5  # padded: the lines at the grid ends are inside the frame
    assert fig.axes[-1].get_label() == "<colorbar>"
    m2 = models[(2, 2)]
    fig = plot.plot_regression_surfaces({"a": m2}, np.linspace(0.0, 0.4, 10), dof=1, task_dim=1,
                                        task_fixed=[0.2, 0.0])
    assert panels(fig)[0].get_ylabel() == "task parameter T1"
    # the surface is the model's forcing term with the other task dim held fixed
    mesh = panels(fig)[0].collections[0]
    Z = np.asarray(mesh.get_array()).reshape(60, -1)
    s = plot._s_grid(m2, 120)
    Te = np.linspace(0.0 - 0.016, 0.4 + 0.016, 60)
    np.testing.assert_allclose(Z[7], m2.predict_forcing(s, [0.2, Te[7]])[:, 1], rtol=1e-12)
    fig = plot.plot_task_surface(m2, dof=0, phases=[0.8, 0.4])
    assert len(panels(fig)) == 2
    assert panels(fig)[0].get_xlabel() == "task parameter T0"
    with pytest.raises(ValueError, match="task_dims"):
        plot.plot_task_surface(models[(3, 1)])
    with pytest.raises(ValueError, match="task_dim"):
        plot.plot_regression_surfaces({"a": models[(3, 1)]}, [0.1, 0.2], task_dim=1)


def test_colorbar_extends_when_clipped(models):
    fig = plot.plot_regression_surfaces({"a": models[(3, 1)]}, np.linspace(-1.0, 2.0, 12))
    cb = fig.axes[-1]
    assert cb.get_label() == "<colorbar>" and cb._colorbar.extend == "both"
    assert plot._extend(np.array([0.0, 5.0]), 1.0, 4.0) == "both"
    assert plot._extend(np.array([2.0, 3.0]), 1.0, 4.0) == "neither"
    assert plot._extend(np.array([2.0, 5.0]), 1.0, 4.0) == "max"


def test_dmp_constants_label(models):
    assert plot.dmp_constants(models[(1, 1)]) == "alpha_s = 4.605, k = 1000, d = 63.25"
    assert plot.dmp_constants(object()) == "no DMP"


def test_ellipse_mass_is_the_2d_gaussian_share():
    # 2-D Gaussian: P(r^2 <= n^2) for r^2 ~ chi^2(2) is 1 - exp(-n^2 / 2)
    r2 = np.random.default_rng(1).chisquare(2, 200_000)
    assert plot._ellipse_mass(2.0) == pytest.approx(np.mean(r2 <= 4.0), abs=4e-3)


# --- uncertainty -----------------------------------------------------------------------------------
def test_rollout_is_affine_in_the_forcing_samples():
    rng = np.random.default_rng(0)
    n, tau, dt = 40, 1.3, 1.3 / 39
    for gating in (False, True):
        J = forcing_response(n, tau, dt, k=90.0, alpha_s=3.5, gating=gating)
        F = rng.normal(size=(n, 2))
        x0, g = np.array([0.1, -0.2]), np.array([0.4, 0.3])
        x, _ = dmp.rollout(F[:-1], F[1:], x0, g, tau, dt, 90.0, None, 3.5, gating=gating)
        xz, _ = dmp.rollout(np.zeros((n - 1, 2)), np.zeros((n - 1, 2)), x0, g, tau, dt, 90.0,
                            None, 3.5, gating=gating)
        np.testing.assert_allclose(x, xz + J @ F, rtol=0, atol=1e-12)
        assert np.all(J[0] == 0)
        np.testing.assert_allclose(np.triu(J, 1), 0.0, atol=1e-15)  # causal
    for flag in ("gating", "terminal"):  # 'no' is truthy: it used to switch the option on
        with pytest.raises(ValueError, match=f"{flag} must be True or False"):
            forcing_response(n, tau, dt, **{flag: "no"})


@pytest.mark.parametrize("correlation", ["independent", "full"])
def test_uncertainty_equals_monte_carlo_sampling_of_the_forcing_term(models, correlation):
    m = models[(3, 1)]
    T = [0.35]  # extrapolation: a visible variance
    t, mean, sd = trajectory_uncertainty(m, T, correlation=correlation)
    _, x = m.generate(T)
    np.testing.assert_allclose(mean, x, rtol=0, atol=1e-12)
    s = dmp.phase(t, m.duration_, m.alpha_s)
    Fm, var = m.predict_forcing(s, T, return_cov=True)
    rng = np.random.default_rng(42)
    n_mc = 4000
    n, B = Fm.shape
    if correlation == "independent":
        Z = rng.standard_normal((n_mc, n, B))
    else:
        Z = np.broadcast_to(rng.standard_normal((n_mc, 1, B)), (n_mc, n, B))
    F = Fm + Z * np.sqrt(var)  # (n_mc, n, B)
    Fs = np.moveaxis(F, 0, 1).reshape(n, n_mc * B)  # samples as extra DOFs of one rollout
    x0 = np.tile(m.start_, n_mc)
    g = np.tile(m.goal_, n_mc)
    dt = float(t[1] - t[0])
    xs, xds = dmp.rollout(Fs[:-1], Fs[1:], x0, g, m.duration_, dt, m.k, m.d_, m.alpha_s)
    assert m.terminal_correction  # each sample corrected as generate does (fixed T)
    a = dmp.terminal_coefficients(xs[-1], xds[-1], g, n, m.duration_, m.k, m.d_, m.alpha_s)
    phi = dmp.terminal_basis(s, m.alpha_s, dmp.terminal_span(n))
    px, _ = dmp.rollout(phi[:-1], phi[1:], np.zeros(2), np.zeros(2), m.duration_, dt, m.k,
                        m.d_, m.alpha_s)
    xs = (xs + px @ a).reshape(n, n_mc, B)
    emp = xs.std(axis=1, ddof=1)
    assert np.all(sd[0] == 0)
    np.testing.assert_allclose(sd[-1], 0.0, atol=1e-12 * sd.max())  # the end is fixed
    big = sd > 0.05 * sd.max()
    # sample SD of n_mc normal draws: relative standard error 1 / sqrt(2 (n_mc - 1)) ~ 1.1 %
    rel = np.abs(emp[big] / sd[big] - 1.0)
    assert rel.max() < 5.0 / np.sqrt(2 * (n_mc - 1))
    np.testing.assert_allclose(xs.mean(axis=1), mean, atol=6 * sd.max() / np.sqrt(n_mc))


def test_independent_band_is_below_the_fully_correlated_one(models):
    m = models[(7, 1)]
    _, _, sd_i = trajectory_uncertainty(m, [0.25], correlation="independent")
    _, _, sd_f = trajectory_uncertainty(m, [0.25], correlation="full")
    assert np.all(sd_i <= sd_f + 1e-15)  # Cauchy-Schwarz
    assert sd_f.max() > 2 * sd_i.max()


def test_uncertainty_rejects_bad_input(models):
    from tpdmp.baselines import Linear2S

    m = models[(3, 1)]
    with pytest.raises(ValueError, match="correlation"):
        trajectory_uncertainty(m, [0.2], correlation="some")
    with pytest.raises(ValueError, match="task_params"):
        trajectory_uncertainty(m, [[0.2], [0.3]])
    demos, T = synthetic_demos(2, 1)
    lin = Linear2S().fit(demos, T)
    with pytest.raises(ValueError, match="variance"):
        trajectory_uncertainty(lin, [0.2])
    with pytest.raises(ValueError, match="correlation"):
        plot.plot_generated(m, [0.2], uncertainty="bogus")


# --- obstacle figures ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def obstacle_results():
    from tpdmp.baselines import TPGMM, Linear2S
    from tpdmp.experiments import run_families

    methods = {"GMR1S": TPDMP, "Linear2S": Linear2S, "TP-GMM": lambda: TPGMM(n_components=4)}
    return run_families(("bump", "shape"), methods, n_steps=100)


def test_obstacle_demo_figures_have_distinct_titles(obstacle_results):
    titles = {f: plot.plot_obstacle_demos(r).axes[0].get_title() for f, r in obstacle_results.items()}
    assert len(set(titles.values())) == 2 and all(f in t for f, t in titles.items())


def test_obstacle_error_plot_is_signed_and_linear(obstacle_results):
    r = obstacle_results["bump"]
    fig = plot.plot_errors(r)
    ax = fig.axes[0]
    assert ax.get_yscale() == "linear"
    line = next(ln for ln in ax.get_lines() if ln.get_label() == "GMR1S")
    np.testing.assert_allclose(line.get_ydata(), 1e3 * (r.heights["GMR1S"] - r.grid))
    signed = 1e3 * (r.heights["Linear2S"] - r.grid)
    assert np.allclose(np.abs(signed), 1e3 * r.errors["Linear2S"])
    zoom = fig.axes[2]
    assert zoom.get_ylim() == (-plot.ERROR_ZOOM_MM, plot.ERROR_ZOOM_MM)
    # the footnote names the DMP constants of each method
    note = " | ".join(t.get_text() for t in fig.texts)
    assert "GMR1S: alpha_s = 4.605, k = 1000" in note and "TP-GMM: no DMP" in note
    assert "Linear2S: alpha_s = 4.605, k = 156.2" in note


def test_obstacle_surfaces_mark_the_boundary_and_demos(obstacle_results):
    r = obstacle_results["bump"]
    paths_models = {n: r.models[n] for n in ("GMR1S", "Linear2S")}
    fig = plot.plot_regression_surfaces(paths_models, r.grid, task_values=r.task_values,
                                        n_interp=r.n_interp)
    ax = panels(fig)[0]
    hlines = sorted(float(ln.get_ydata()[0]) for ln in ax.get_lines())
    b = 0.5 * (r.grid[r.n_interp - 1] + r.grid[r.n_interp])
    np.testing.assert_allclose(hlines, sorted([*r.task_values, b]))
    lo, hi = ax.get_ylim()
    assert lo < r.grid[0] and hi > r.grid[-1]  # the lowest demo line is not on the frame


def test_mixture_ellipses_are_under_the_forcing_targets(obstacle_results):
    m = obstacle_results["bump"].models["GMR1S"]
    fig = plot.plot_mixture(m)
    ax = fig.axes[0]
    top_patch = max(p.get_zorder() for p in ax.patches)
    ftar = [ln for ln in ax.get_lines() if str(ln.get_label()).startswith("data")]
    assert len(ftar) == m.n_demos_ and all(ln.get_zorder() > top_patch for ln in ftar)
    face_alpha = [p.get_facecolor()[3] for p in ax.patches]
    assert max(face_alpha) <= 0.1 and sum(a > 0 for a in face_alpha) == len(ax.patches) // 2
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any("2-sigma ellipse" in t and "86 %" in t for t in legend)


def test_mixture_figure_draws_the_data_in_the_mixtures_coordinates(obstacle_results):
    from tpdmp import PAPER_MODEL
    from tpdmp.experiments import obstacle_demos

    r = obstacle_results["shape"]
    demos, T = obstacle_demos("shape", r.task_values), np.asarray(r.task_values)[:, None]
    paper = TPDMP(**PAPER_MODEL).fit(demos, T)
    ax_s, _, ax_t = plot.plot_mixture(paper).axes[:3]
    lines = [ln for ln in ax_s.get_lines() if str(ln.get_label()).startswith("data")]
    for o, ln in enumerate(lines):  # the paper's model: the forcing targets over the raw T
        np.testing.assert_array_equal(ln.get_ydata(), paper.forcing_targets_[o, :, 1])
    marks = [ln for ln in ax_t.get_lines() if str(ln.get_label()).startswith("data")]
    assert [float(ln.get_xdata()[0]) for ln in marks] == list(r.task_values)
    # the default: the residual of a linear prior over z(T); through two demos a line is exact,
    # so the residual is zero, and two standardized values are -1 and +1
    default = r.models["GMR1S"]
    ax_s, _, ax_t = plot.plot_mixture(default).axes[:3]
    for ln in (ln for ln in ax_s.get_lines() if str(ln.get_label()).startswith("data")):
        np.testing.assert_allclose(ln.get_ydata(), 0.0, atol=1e-9)
    marks = [ln for ln in ax_t.get_lines() if str(ln.get_label()).startswith("data")]
    np.testing.assert_allclose([float(ln.get_xdata()[0]) for ln in marks], [-1.0, 1.0])
    assert "residual" in ax_s.get_ylabel() and "standardized" in ax_t.get_xlabel()
