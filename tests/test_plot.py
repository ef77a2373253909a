"""General plots (any number of DOFs and task dims) and the trajectory uncertainty.

Figures are built with the Agg backend (no display); the tests check what a figure shows (panel
count, labels, the drawn data), not pixels. The uncertainty propagation through the linear
rollout is checked against Monte Carlo sampling of the forcing term (seeded).
"""

from __future__ import annotations

import numpy as np
import pytest

from tpdmp import TPDMP
from tpdmp.core import dmp
from tpdmp.estimators.uncertainty import forcing_response, forcing_variance_band, trajectory_uncertainty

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
    t, mean, sd = forcing_variance_band(m, T, correlation=correlation)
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
    _, _, sd_i = forcing_variance_band(m, [0.25], correlation="independent")
    _, _, sd_f = forcing_variance_band(m, [0.25], correlation="full")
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
        trajectory_uncertainty(lin, [0.2], kind="gmr")
    with pytest.raises(ValueError, match="variance"):
        forcing_variance_band(lin, [0.2])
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


# --- what a reader sees (issue 17 point 3): nothing cut, units, order, distinct marks ---------------
def _text_boxes(fig):
    """Window extents of every title, axis label, suptitle, figure text and legend of ``fig``
    (after a draw on an Agg canvas, as savefig does), as ``(text, bbox)``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    r = canvas.get_renderer()
    items = [(fig._suptitle.get_text(), fig._suptitle)] if fig._suptitle is not None else []
    items += [(t.get_text(), t) for t in fig.texts]
    for ax in fig.axes:
        items += [(t.get_text(), t) for t in (ax.title, ax._left_title, ax._right_title,
                                              ax.xaxis.label, ax.yaxis.label)]
        if hasattr(ax, "zaxis"):
            items.append((ax.zaxis.label.get_text(), ax.zaxis.label))
        if ax.get_legend() is not None:
            items.append(("legend", ax.get_legend()))
    items += [("legend", lg) for lg in fig.legends]
    return [(s, a.get_window_extent(r)) for s, a in items if s and a.get_visible()]


def assert_nothing_cut(fig):
    """Every title, label, footnote and legend lies inside the figure (to 1 pixel)."""
    W, H = fig.bbox.width, fig.bbox.height
    for s, bb in _text_boxes(fig):
        assert bb.x0 >= -1 and bb.y0 >= -1 and bb.x1 <= W + 1 and bb.y1 <= H + 1, (s, bb, W, H)


def test_obstacle_figures_cut_no_title_label_or_legend(obstacle_results):
    """The demos figure's title was one line of 85 characters, cut at 'T = max he'."""
    r = obstacle_results["bump"]
    assert_nothing_cut(plot.plot_obstacle_demos(r))
    assert_nothing_cut(plot.plot_errors(r))
    assert_nothing_cut(plot.plot_trajectories(r))


def test_three_dof_path_panel_keeps_its_z_label_in_the_figure():
    t = np.linspace(0.0, 1.5, 50)
    q = [np.outer(np.sin(t), np.arange(1, 8)) * 0.1 + k for k in (0.0, 0.1)]
    p = [np.c_[-0.15 + 0.2 * t, 0.55 + 0.1 * t, 0.1 + 0.2 * t ** 2] + k for k in (0.0, 0.01)]
    fig = plot.plot_striking_motions(t, q, p, {"x = -0.5": (q[0] + 0.05, p[0] + 0.02)}, "strike")
    ax3 = next(a for a in fig.axes if hasattr(a, "zaxis"))
    assert ax3.zaxis.label.get_text() == "z (m)"
    assert_nothing_cut(fig)


def _landing(nan_at=(1, 3)):
    x = np.linspace(-0.8, -0.4, 5)
    e = np.array([0.01, 0.02, -0.03, 0.04, 0.05])
    e_nan = e.copy()
    e_nan[list(nan_at)] = np.nan
    targets = {"A": x, "B": x, "C": x}
    errors = {"A": e_nan, "B": e.copy(), "C": e + 0.1}  # B equals A where A lands
    success = {k: np.abs(np.nan_to_num(v, nan=1.0)) < 0.04 for k, v in errors.items()}
    return targets, errors, success


def test_no_landing_is_marked_apart_from_the_errors_not_at_zero():
    targets, errors, success = _landing()
    fig = plot.plot_landing_errors(targets, errors, success, [-0.7, -0.5], 0.04, "strike")
    strip, main = fig.axes[:2]
    gone = [ln for ln in strip.get_lines() if ln.get_gid() == "no landing"]
    assert len(gone) == 1 and len(gone[0].get_xdata()) == 2  # A's two strikes without landing
    assert not [ln for ln in main.get_lines() if ln.get_gid() == "no landing"]
    for ln in (ln for ln in main.get_lines() if ln.get_marker() not in ("None", "", None)):
        # no method has a point at 0 error (none of the errors is 0)
        y = np.asarray(ln.get_ydata(), dtype=float)
        assert not np.any(y[np.isfinite(y)] == 0.0), ln.get_label()
    assert "no landing" in strip.get_title(loc="left")
    assert_nothing_cut(fig)


def test_landing_methods_are_dodged_and_the_first_is_on_top():
    targets, errors, success = _landing(nan_at=())
    errors["B"] = errors["A"].copy()  # A and B coincide everywhere
    fig = plot.plot_landing_errors(targets, errors, success, [-0.7, -0.5], 0.04, "strike")
    ax = fig.axes[0]
    curves = {ln.get_label(): ln for ln in ax.get_lines() if not ln.get_label().startswith("_")}
    a = next(v for k, v in curves.items() if k.startswith("A"))
    b = next(v for k, v in curves.items() if k.startswith("B"))
    step = plot.DODGE_SHARE * 0.1 / 3  # the target spacing is 0.1 m, 3 methods
    np.testing.assert_allclose(np.asarray(b.get_xdata()) - np.asarray(a.get_xdata()), step,
                               rtol=1e-9)
    assert a.get_zorder() > b.get_zorder()
    assert "= B within" in a.get_label() and "= A within" in b.get_label()
    markers = {ln.get_marker() for ln in curves.values()}
    assert len(markers) == 3


def test_dof_labels_and_legend_errors_carry_units(models):
    m = models[(3, 1)]
    fig = plot.plot_reproductions(m, units="mm")
    labels = [a.get_ylabel() for a in panels(fig)]
    assert labels[:2] == ["DOF 0 (mm)", "DOF 1 (mm)"]
    legend = [t.get_text() for t in panels(fig)[0].get_legend().get_texts()]
    assert len(legend) == m.n_demos_ and all(t.endswith(" mm") for t in legend)
    fig = plot.plot_reproductions(m)  # no units given: the errors say they are in the DOFs' units
    legend = [t.get_text() for t in panels(fig)[0].get_legend().get_texts()]
    assert all("DOFs' units" in t for t in legend)
    with pytest.raises(ValueError, match="units"):
        plot.plot_reproductions(m, units=" ")


def test_demonstrations_are_drawn_on_top_of_the_motions(models):
    m = models[(3, 1)]
    for fig in (plot.plot_reproductions(m), plot.plot_generated(m, [[0.15], [0.25]])):
        for ax in panels(fig)[:2]:
            demo = [ln.get_zorder() for ln in ax.get_lines() if ln.get_linestyle() == "--"]
            other = [ln.get_zorder() for ln in ax.get_lines() if ln.get_linestyle() != "--"]
            assert demo and other and min(demo) > max(other)


def test_forcing_mixture_outlines_are_the_components_ellipses(obstacle_results):
    """For the paper's model the map to the forcing term is the identity: every outline point is
    at Mahalanobis distance n_std of its component (closed form); for the default the outline,
    taken back through F = sigma_F r + prior + correction, is the same ellipse of (s, r)."""
    from tpdmp import PAPER_MODEL
    from tpdmp.experiments import obstacle_demos

    r = obstacle_results["bump"]
    demos, T = obstacle_demos("bump", r.task_values), np.asarray(r.task_values)[:, None]
    paper = TPDMP(**{**PAPER_MODEL, "n_components": 3, "n_input_components": 5}).fit(demos, T)
    default = r.models["GMR1S"]
    for model in (paper, default):
        mean, cov = model.mixture_.means[1, 0, 0], model.mixture_.covariances[1, 0, 0]
        xy = plot._forcing_outline(model, 1, 0, mean, cov, 0, 2.0)
        Z = np.broadcast_to(mean[1:2], (xy.shape[0], 1))
        outer = model.forcing_.outer(np.clip(xy[:, 0], model.s_.min(), 1.0), Z)[:, 1]
        rr = (xy[:, 1] - outer) / model.forcing_scale_[1]
        d = np.stack([xy[:, 0] - mean[0], rr - mean[-1]])
        S = cov[np.ix_([0, -1], [0, -1])]
        maha = np.sqrt(np.einsum("in,ij,jn->n", d, np.linalg.inv(S), d))
        # eigh + the 2-sigma circle in double precision; the default's F - outer cancels to
        # |F| eps relative: the residual components sit at the floor (var 1e-6), so 1e-6 of 2
        np.testing.assert_allclose(maha, 2.0, rtol=1e-6)
    fig = plot.plot_forcing_mixture({"paper": paper, "default": default}, dof=1, dof_name="y",
                                    units="m")
    axes = panels(fig)
    assert len(axes) == 8
    assert all(a.get_ylabel() == "forcing term F of y (m)" for a in axes if a.get_xlabel() ==
               "phase s")
    ftar = [ln for ln in axes[0].get_lines() if str(ln.get_label()).startswith("F_tar")]
    for o, ln in enumerate(ftar):  # the paper's model: the forcing targets themselves
        np.testing.assert_array_equal(ln.get_ydata(), paper.forcing_targets_[o, :, 1])
    note = " ".join(t.get_text() for a in axes[4:] for t in a.texts)
    assert "residual" in note  # the default's row says its mixture models the prior's residual
    with pytest.raises(ValueError, match="models"):
        plot.plot_forcing_mixture({})
    assert_nothing_cut(fig)


def test_sweeping_scene_labels_the_dustpan_and_the_broom_ends():
    from matplotlib.figure import Figure

    from tpdmp.datasets.sweeping import COLLECTION, START

    fig = Figure()
    ax = fig.add_subplot()
    details = {"grid": [[0.0, -0.5], [0.0, -0.6]], "interp": [True, False],
               "demo_trash": [[0.01, -0.5]]}
    plot._sweeping_scene_panel(ax, details)
    texts = {t.get_text(): t for t in ax.texts}
    assert "dustpan" in texts
    assert tuple(texts["start"].xy) == tuple(START) and tuple(texts["end"].xy) == tuple(COLLECTION)
    labels = ax.get_legend_handles_labels()[1]
    assert {"dustpan", "broom start", "broom end (collection point)"} <= set(labels)


def test_sweep_frames_are_captioned_with_their_times():
    img = np.zeros((40, 60, 3), dtype=np.uint8)
    fig = plot.plot_sweep_frames([(0.0, img), (2.5, img)], "sweep", ["start", "at rest"])
    titles = [a.get_title() for a in fig.axes]
    assert titles == ["(a) t = 0.00 s: start", "(b) t = 2.50 s: at rest"]
    assert_nothing_cut(fig)
    with pytest.raises(ValueError, match="captions"):
        plot.plot_sweep_frames([(0.0, img)], "sweep", ["a", "b"])
    with pytest.raises(ValueError, match="frames"):
        plot.plot_sweep_frames([], "sweep")
    from tpdmp.sim.sweeping import sweep_frames

    with pytest.raises(ValueError, match="times"):  # refused before any simulation
        sweep_frames(np.zeros((5, 3)), [0.0, -0.5], times=(0.0, 1.5))


# --- the coverage figure (issue 18 item 6) and the band's title --------------------------------
def test_coverage_figure_draws_the_diagonal_and_one_curve_per_group():
    levels = [0.5, 0.8, 0.95]
    per_family = np.array([[0.4, 0.7, 0.9], [0.6, 0.9, 1.0], [0.5, 0.8, 0.97]])
    fig = plot.plot_coverage(levels, {
        "tune": {"inside": per_family, "outside": [0.3, 0.5, 0.7]},
        "validate": {"inside": [0.5, 0.8, 0.95]}}, styles={"outside": {"ls": "--"}})
    axes = fig.axes
    assert [a.get_title() for a in axes] == ["tune", "validate"]
    for ax, groups in zip(axes, (["inside", "outside"], ["inside"]), strict=True):
        lines = ax.get_lines()
        assert len(lines) == 1 + len(groups)
        diag = lines[0]  # observed = nominal, in percent
        np.testing.assert_array_equal(diag.get_xdata(), diag.get_ydata())
        assert str(diag.get_label()).startswith("calibrated")
        assert [ln.get_label() for ln in lines[1:]] == groups
        for ln in lines[1:]:
            np.testing.assert_allclose(ln.get_xdata(), [50, 80, 95])
    tune = axes[0].get_lines()
    # a (families, levels) group: the median over the families, its quartiles shaded
    np.testing.assert_allclose(tune[1].get_ydata(), [50, 80, 97])
    np.testing.assert_allclose(tune[2].get_ydata(), [30, 50, 70])
    assert tune[2].get_linestyle() == "--"
    assert len(axes[0].collections) == 1 and len(axes[1].collections) == 0
    assert_nothing_cut(fig)
    for bad, match in (({"tune": {"in": [0.5, 0.8]}}, "3 per row"),
                       ({"tune": {"in": [0.5, 0.8, 1.2]}}, "fractions in"),
                       ({"tune": {}}, "non-empty mapping of groups"),
                       ({}, "non-empty mapping")):
        with pytest.raises(ValueError, match=match):
            plot.plot_coverage(levels, bad)
    with pytest.raises(ValueError, match="levels"):
        plot.plot_coverage([0.8, 0.5], {"tune": {"in": [0.5, 0.8]}})


def test_one_dof_band_title_fits_the_figure(models):
    """The calibrated band's title (about 90 characters) was one line, cut on both sides of a
    one-DOF figure (4.2 in wide); it is now broken into lines that fit."""
    fig = plot.plot_generated(models[(1, 1)], [[0.15], [0.4]], uncertainty="calibrated")
    text = fig._suptitle.get_text()
    assert "\n" in text and text.replace("\n", " ").endswith(
        "95 % predictive band (+-2 sd, calibrated by leave-one-demo-out)")
    assert_nothing_cut(fig)


# --- pose models (issue 19): positions and the orientation as a rotation vector ----------------
@pytest.fixture(scope="module")
def pose_model():
    import warnings

    from tpdmp.datasets.families import get_pose_family
    from tpdmp.estimators.pose import PoseDMP

    fam = get_pose_family("pour1")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fam, PoseDMP(TPDMP()).fit(fam.demos, fam.task, fam.times,
                                         goal_as_task_param=True)


def _scipy_rotvec(Q, ref):
    """2 log(q ref*) by scipy (scalar-last quaternions): an independent log map."""
    from scipy.spatial.transform import Rotation

    return (Rotation.from_quat(Q[:, [1, 2, 3, 0]])
            * Rotation.from_quat(ref[[1, 2, 3, 0]]).inv()).as_rotvec()


#: the drawn rotation vector against scipy's: both a few products and an atan2 of unit
#: quaternions (rounding 1e-15 relative), the angles here below 2 rad (1 / sin(angle) <= 1.1)
ROTVEC_TOL = 1e-12


def test_a_pose_model_is_drawn_as_positions_and_rotation_vectors_with_bands(pose_model):
    """plot_generated of a PoseDMP: panels x, y, z (units) and rotation x, y, z (rad); each
    motion's lines are generate's positions and the log map of its quaternions relative to
    the model's start (scipy's); the band is mean +- 2 sd of trajectory_uncertainty with that
    reference; the demos (dashed) are the model's demonstrations; a 3-D path of x, y, z."""
    fam, m = pose_model
    fig = plot.plot_generated(m, [0.4, 0.5], uncertainty="calibrated", units="m")
    axes = panels(fig)
    assert len(axes) == 7 and axes[-1].name == "3d"
    assert [a.get_ylabel() for a in axes[:6]] == [
        "x (m)", "y (m)", "z (m)", "rotation x (rad)", "rotation y (rad)", "rotation z (rad)"]
    assert "rotation vector from the mean demonstrated start" in fig._suptitle.get_text()
    _, demos = m.demonstrations()
    for T, line_idx in ((0.4, 3), (0.5, 4)):  # after the 3 dashed demos
        t, P = m.generate([T])
        _, mean, sd = m.trajectory_uncertainty([T], reference=m.start_)
        assert np.array_equal(mean, P)
        r = _scipy_rotvec(P[:, 3:], m.start_[3:])
        for b in range(6):
            line = axes[b].get_lines()[line_idx]
            assert np.array_equal(line.get_xdata(), t)
            if b < 3:
                assert np.array_equal(line.get_ydata(), P[:, b])
            else:
                np.testing.assert_allclose(line.get_ydata(), r[:, b - 3], rtol=0, atol=ROTVEC_TOL)
            band = axes[b].collections[line_idx - 3].get_paths()[0].vertices[:, 1]
            y = line.get_ydata()
            # the band's outline: mean +- 2 sd at the samples (the same doubles)
            assert np.isclose(band.max(), np.max(y + 2 * sd[:, b]), rtol=0, atol=1e-15)
            assert np.isclose(band.min(), np.min(y - 2 * sd[:, b]), rtol=0, atol=1e-15)
    for o in range(3):
        np.testing.assert_allclose(axes[3].get_lines()[o].get_ydata(),
                                   _scipy_rotvec(demos[o][:, 3:], m.start_[3:])[:, 0],
                                   rtol=0, atol=ROTVEC_TOL)


def test_pose_reproductions_and_demonstrations(pose_model):
    """plot_reproductions of a PoseDMP: the legend gives reproduction_errors (linear max and
    the rotation angle in mrad); plot_demonstrations(kinds='pose') draws the rotation from the
    demos' mean start, the same with the signs of a demo flipped (q and -q)."""
    fam, m = pose_model
    fig = plot.plot_reproductions(m, units="m")
    errs = m.reproduction_errors()
    legend = [t.get_text() for t in panels(fig)[0].get_legend().get_texts()]
    assert legend == [f"T = {T:.4g}: max error {e[:3].max():.3g} m, {1e3 * e[3]:.3g} mrad"
                      for T, e in zip(fam.task[:, 0], errs, strict=True)]
    flipped = [d.copy() for d in fam.demos]
    flipped[1][::3, 3:] *= -1.0
    for demos in (fam.demos, flipped):
        fig = plot.plot_demonstrations(demos, fam.task, fam.times, kinds="pose")
        axes = panels(fig)
        assert axes[0].get_ylabel() == "x" and axes[3].get_ylabel() == "rotation x (rad)"
        ref = np.mean([d[0, 3:] for d in fam.demos], axis=0)
        ref /= np.linalg.norm(ref)  # the starts here are one hemisphere
        for o, d in enumerate(fam.demos):
            r = _scipy_rotvec(d[:, 3:], ref)
            for b in range(3):
                np.testing.assert_allclose(axes[3 + b].get_lines()[o].get_ydata(), r[:, b],
                                           rtol=0, atol=ROTVEC_TOL)
    with pytest.raises(ValueError, match="demos must have 7 columns"):
        plot.plot_demonstrations([d[:, :6] for d in fam.demos], fam.task, kinds="pose")
    with pytest.raises(ValueError, match="dof_names must have 7 entries"):
        plot.plot_reproductions(m, dof_names=["x", "y"])
    with pytest.raises(ValueError, match="reference applies to poses only"):
        plot.plot_demonstrations(fam.demos, fam.task, reference=m.start_)
