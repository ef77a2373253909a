"""The user-data verbs of the ``tpdmp`` command (fit, generate, inspect, plot, demos, --version)
and its Unix conventions (issue 11 items 2 and 5.8)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings

import numpy as np
import pytest

pytest.importorskip("click")
pytest.importorskip("matplotlib")
from click.testing import CliRunner  # noqa: E402

import tpdmp  # noqa: E402
from tpdmp.cli import build_cli  # noqa: E402
from tpdmp.estimators.uncertainty import trajectory_uncertainty  # noqa: E402

FAST = ["-p", "betas=[0.5,1.0]"]  # two temperatures: the CLI plumbing, not the method, is tested


def run(*args: str):
    return CliRunner().invoke(build_cli(), list(args))


def _own_demos_csv(path) -> None:
    """Three 3-DOF demos of different lengths and durations, as a user would log them: the
    layout of the README (``demo,t,x,y,z,T``)."""
    lines = ["# my robot's demonstrations", "demo,t,x,y,z,T"]
    for demo, (T, duration, n) in enumerate([(0.10, 1.0, 60), (0.15, 1.2, 75), (0.20, 0.9, 50)]):
        t = np.linspace(0.0, duration, n)
        u = t / duration
        m = 10 * u**3 - 15 * u**4 + 6 * u**5
        lift = np.sin(np.pi * m) ** 2
        for ti, p in zip(t, np.stack([0.4 * m, 0.2 * m, T * lift], axis=1), strict=True):
            lines.append(f"{demo},{ti:.6f},{p[0]:.6f},{p[1]:.6f},{p[2]:.6f},{T}")
    path.write_text("\n".join(lines) + "\n")


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    _own_demos_csv(d / "demos.csv")
    return d


@pytest.fixture(scope="module")
def fitted(workdir):
    r = run("fit", str(workdir / "demos.csv"), "-o", str(workdir / "model.npz"), *FAST)
    assert r.exit_code == 0, r.output
    return workdir / "model.npz"


def test_readme_flow_from_a_csv_of_own_demos_to_a_plot_and_a_csv_motion(workdir, fitted):
    """Exactly the README's four commands (with fewer DAEM temperatures, for speed)."""
    r = run("inspect", str(fitted))
    assert r.exit_code == 0 and "reproduction" in r.stdout
    png = workdir / "motions.png"
    r = run("plot", str(fitted), "-o", str(png), "--task", "0.12", "--task", "0.25")
    assert r.exit_code == 0, r.output
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    out = workdir / "motion.csv"
    r = run("generate", str(fitted), "--task", "0.25", "-o", str(out))
    assert r.exit_code == 0, r.output
    lines = out.read_text().splitlines()
    assert lines[0] == "t,x,y,z"  # the DOF names of the demo file
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data.shape[1] == 4 and np.all(np.diff(data[:, 0]) > 0)
    np.testing.assert_allclose(data[-1, 1:], [0.4, 0.2, 0.0], atol=2e-3)  # reaches the goal
    assert abs(data[:, 3].max() - 0.25) < 0.01  # the via-point height asked for (extrapolated)


def test_inspect_json_reports_what_was_learned_and_the_error_per_demo(fitted):
    r = run("inspect", str(fitted), "--json")
    assert r.exit_code == 0
    info = json.loads(r.stdout)
    model = tpdmp.load(fitted)
    assert info["method"] == "gmr1s" and info["n_demos"] == 3 and info["n_dofs"] == 3
    assert info["dof_names"] == ["x", "y", "z"]
    np.testing.assert_allclose(info["reproduction_errors"]["per_demo_and_dof"],
                               model.reproduction_errors())
    assert info["task_params"] == [[0.1], [0.15], [0.2]]
    assert info["learned"]["daem_betas"] == [0.5, 1.0]


@pytest.mark.parametrize("method, extra", [
    ("linear2s", ["--n-basis", "15"]), ("lwr2s", ["-p", "n_task_kernels=3"]),
    ("tpgmm", ["-p", "n_components=3"]), ("gmr1s", ["-K", "3", "-W", "8", "--eps", "1e-5"]),
])
def test_every_method_and_its_hyper_parameters_from_the_command_line(method, extra, tmp_path):
    r = run("demos", "obstacle", str(tmp_path / "d.npz"), "--n-steps", "60")
    assert r.exit_code == 0, r.output
    out = tmp_path / "m.npz"
    r = run("fit", str(tmp_path / "d.npz"), "-o", str(out), "--method", method, *extra, *FAST
            if method == "gmr1s" else [], "--json")
    assert r.exit_code == 0, r.output
    summary = json.loads(r.stdout)
    model = tpdmp.load(out)
    assert summary["method"] == method and type(model).__name__ == \
        {"linear2s": "Linear2S", "lwr2s": "LWR2S", "tpgmm": "TPGMM", "gmr1s": "TPDMP"}[method]
    params = model.get_params()
    expect = {"linear2s": {"n_basis": 15}, "lwr2s": {"n_task_kernels": 3},
              "tpgmm": {"n_components": 3},
              "gmr1s": {"n_components": 3, "n_input_components": 8, "eps": 1e-5}}[method]
    assert {k: params[k] for k in expect} == expect


def test_generate_start_goal_duration_t_end_and_velocities(fitted, tmp_path):
    model = tpdmp.load(fitted)
    out = tmp_path / "g.csv"
    r = run("generate", str(fitted), "--task", "0.18", "--start", "0.01,0.02,0", "--goal",
            "0.5,0.1,0.05", "--duration", "2", "--t-end", "2.5", "--velocities", "-o", str(out))
    assert r.exit_code == 0, r.output
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    t, x, xd = model.generate([0.18], start=[0.01, 0.02, 0], goal=[0.5, 0.1, 0.05],
                              duration=2.0, t_end=2.5, return_velocities=True)
    np.testing.assert_allclose(data, np.column_stack([t, x, xd]), rtol=1e-8, atol=1e-12)
    assert out.read_text().splitlines()[0] == "t,x,y,z,v_x,v_y,v_z"


def test_goals_as_task_variables(tmp_path):
    """Demos with different goals: the goal is learned as a task variable (paper Sect. 6.2.2)."""
    lines = ["demo,x,T"]
    for o, T in enumerate((0.0, 1.0, 2.0)):
        u = np.linspace(0, 1, 40)
        lines += [f"{o},{(1 + T) * (10 * v**3 - 15 * v**4 + 6 * v**5):.8f},{T}" for v in u]
    (tmp_path / "g.csv").write_text("\n".join(lines) + "\n")
    for method in ("linear2s", "gmr1s"):
        out = tmp_path / f"{method}.npz"
        r = run("fit", str(tmp_path / "g.csv"), "-o", str(out), "-m", method,
                "--goals-as-task", *(FAST if method == "gmr1s" else []))
        assert r.exit_code == 0, r.output
        r = run("generate", str(out), "--task", "1.5")
        assert r.exit_code == 0
        last = np.loadtxt(r.stdout.splitlines()[-1:], delimiter=",")
        assert abs(last[1] - 2.5) < 0.02  # goal 1 + T predicted, not the mean demo goal 2


def test_plot_a_demo_file_and_the_reproductions(workdir, fitted, tmp_path):
    r = run("plot", str(workdir / "demos.csv"), "-o", str(tmp_path / "d.svg"))
    assert r.exit_code == 0, r.output
    assert b"<svg" in (tmp_path / "d.svg").read_bytes()[:500]
    r = run("plot", str(fitted), "-o", str(tmp_path / "r.pdf"), "--path-only")
    assert r.exit_code == 0 and (tmp_path / "r.pdf").read_bytes()[:4] == b"%PDF"
    r = run("plot", str(workdir / "demos.csv"), "-o", str(tmp_path / "x.png"), "--task", "0.1")
    assert r.exit_code == 1 and "demo file" in r.stderr


# -- Unix conventions and the CLI defects of issue 11 item 5.8 ---------------------------------
def test_errors_go_to_stderr_without_traceback_and_exit_1(fitted, tmp_path):
    for args, msg in (
        (["generate", str(tmp_path / "missing.npz"), "--task", "0.2"], "does not exist"),
        (["generate", str(fitted), "--task", "abc"], "comma-separated numbers"),
        (["generate", str(fitted), "--task", "1e300"], "demonstrated ranges"),
        (["fit", str(tmp_path / "nope.csv"), "-o", str(tmp_path / "m.npz")], "does not exist"),
        (["fit", str(fitted), "-o", str(tmp_path / "m.npz"), "-p", "nonsense=1"],
         "not a hyper-parameter"),
    ):
        r = run(*args)
        assert r.exit_code == 1, (args, r.output)
        assert msg in r.stderr and "Traceback" not in r.output and r.stdout == ""
    assert run("fit", "--no-such-option").exit_code == 2


def test_nothing_is_overwritten_without_force_and_the_input_never(fitted, tmp_path):
    before = fitted.read_bytes()
    r = run("generate", str(fitted), "--task", "0.2", "--csv", str(fitted))  # the case
    assert r.exit_code == 1 and "is the input" in r.stderr
    r = run("generate", str(fitted), "--task", "0.2", "-o", str(fitted), "--force")
    assert r.exit_code == 1
    assert fitted.read_bytes() == before
    out = tmp_path / "x.csv"
    out.write_text("keep me")
    r = run("generate", str(fitted), "--task", "0.2", "-o", str(out))
    assert r.exit_code == 1 and "--force" in r.stderr and out.read_text() == "keep me"
    assert run("generate", str(fitted), "--task", "0.2", "-o", str(out), "--force").exit_code == 0
    assert out.read_text().startswith("t,")


def test_unwritable_output_is_reported_before_the_fit_runs(workdir, tmp_path, monkeypatch):
    import tpdmp.estimators.model

    def never(*a, **k):
        raise AssertionError("fit must not run")

    monkeypatch.setattr(tpdmp.estimators.model.TPDMP, "_fit_forcing", never)
    r = run("fit", str(workdir / "demos.csv"), "-o", str(tmp_path / "no" / "dir" / "m.npz"))
    assert r.exit_code == 1 and "does not exist" in r.stderr and "Traceback" not in r.output
    if os.geteuid() != 0:  # root can write anywhere
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        r = run("fit", str(workdir / "demos.csv"), "-o", str(ro / "m.npz"))
        assert r.exit_code == 1 and "not writable" in r.stderr


def test_demos_writes_and_names_exactly_the_given_file(tmp_path):
    os.chdir(tmp_path)
    r = run("demos", "obstacle", "noext")
    assert r.exit_code == 0 and "-> noext" in r.stderr
    assert os.listdir(tmp_path) == ["noext"]
    ds = tpdmp.read_demos("noext")
    assert len(ds.demos) == 2 and ds.dof_names == ["x", "y"]


def test_library_warnings_are_one_line_each_without_source(fitted, monkeypatch):
    import tpdmp.estimators.base

    original = tpdmp.estimators.base.BaseTaskDMP.generate

    def noisy(self, *a, **k):
        for _ in range(3):
            warnings.warn("overflow encountered in exp", RuntimeWarning, stacklevel=1)
        return original(self, *a, **k)

    monkeypatch.setattr(tpdmp.estimators.base.BaseTaskDMP, "generate", noisy)
    r = run("generate", str(fitted), "--task", "0.2")
    assert r.exit_code == 0
    assert r.stderr.splitlines() == ["warning: RuntimeWarning: overflow encountered in exp"]


def test_version():
    r = run("--version")
    assert r.exit_code == 0 and r.stdout.strip() == f"tpdmp {tpdmp.__version__}"


def test_entry_point_help_survives_a_bad_backend_variable():
    """``tpdmp --help`` used to crash when TPDMP_BACKEND had a typo (item 5.8)."""
    exe = os.path.join(os.path.dirname(sys.executable), "tpdmp")
    env = dict(os.environ, TPDMP_BACKEND="nmba")
    r = subprocess.run([exe, "--help"], env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "generate" in r.stdout and "inspect" in r.stdout


def test_bad_backend_variable_is_reported_when_a_fit_needs_it(workdir, tmp_path, monkeypatch):
    import tpdmp.core._backend

    monkeypatch.setattr(tpdmp.core._backend, "_backend", "nmba")
    r = run("fit", str(workdir / "demos.csv"), "-o", str(tmp_path / "m.npz"))
    assert r.exit_code == 1 and "TPDMP_BACKEND" in r.stderr and "'nmba'" in r.stderr


def test_param_flags_in_json_or_python_spelling_are_bools(workdir, tmp_path):
    """``-p gating=False`` was the truthy string 'False' (gating switched on)."""
    from tpdmp.cli._user import parse_param

    for raw, value in (("false", False), ("False", False), ("true", True), ("True", True),
                       ("None", None), ("null", None), ("[0.5,1]", [0.5, 1]), ("time", "time")):
        assert parse_param(f"x={raw}") == ("x", value)
    out = tmp_path / "m.npz"
    r = run("fit", str(workdir / "demos.csv"), "-o", str(out), "-m", "linear2s", "-p",
            "gating=False", "--json")
    assert r.exit_code == 0, r.output
    assert tpdmp.load(out).gating is False
    r = run("fit", str(workdir / "demos.csv"), "-o", str(out), "--force", "-m", "linear2s",
            "-p", "gating=no")
    assert r.exit_code == 1 and "gating must be True or False, got 'no'" in r.stderr


def test_generate_refuses_dof_names_that_make_duplicate_columns(fitted, tmp_path):
    out = tmp_path / "m.csv"
    for names, extra in (("a,a,b", []), ("t,y,z", []), ("a,v_a,b", ["--velocities"])):
        r = run("generate", str(fitted), "--task", "0.2", "--dof-names", names, "-o", str(out),
                *extra)
        assert r.exit_code == 1 and "duplicate columns" in r.stderr, (names, r.output)
    assert not out.exists()
    r = run("generate", str(fitted), "--task", "0.2", "--dof-names", "a,b,c", "--velocities")
    assert r.exit_code == 0 and r.stdout.splitlines()[0] == "t,a,b,c,v_a,v_b,v_c"


def test_an_output_that_is_a_directory_is_refused_before_any_work(fitted, workdir, tmp_path):
    for args in (["generate", str(fitted), "--task", "0.2", "-o", str(tmp_path)],
                 ["fit", str(workdir / "demos.csv"), "-o", str(tmp_path), "--force", *FAST]):
        r = run(*args)
        # click's own check (usage error, 2) or ours (1): either way before any work
        assert r.exit_code in (1, 2) and "is a directory" in r.output, r.output
        assert "fitted" not in r.output


def test_plot_labels_carry_units_without_dof_names(fitted, tmp_path, monkeypatch):
    """Without --dof-names the labels say the values are in the file's units (they had no unit);
    --units names the unit; with --dof-names the given labels are used as they are."""
    from tpdmp import plot

    seen = []
    real = plot.plot_reproductions

    def keep(*args, **kwargs):
        fig = real(*args, **kwargs)
        seen.append(fig)
        return fig

    monkeypatch.setattr(plot, "plot_reproductions", keep)
    for extra, want in (([], "x (demo units)"), (["--units", "m"], "x (m)"),
                        (["--dof-names", "a [m],b [m],c [m]"], "a [m]")):
        r = run("plot", str(fitted), "-o", str(tmp_path / "r.png"), "--force", *extra)
        assert r.exit_code == 0, r.output
        ax = seen[-1].axes[0]
        assert ax.get_ylabel() == want
        legend = [t.get_text() for t in ax.get_legend().get_texts()]
        assert legend and all("max error" in t for t in legend)
        if extra[:1] == ["--units"]:
            assert all(t.endswith(" m") for t in legend)
    r = run("plot", str(fitted), "-o", str(tmp_path / "r.png"), "--force", "--units", " ")
    assert r.exit_code == 1 and "--units" in r.stderr


# -- issue 18: the extrapolation warning, goals 'auto', uncertainty options that do not apply -----
def test_extrapolation_warning_is_one_line_on_stderr(fitted):
    """The demos' T spans 0.10 .. 0.20 (spread 0.1): 0.3 is 1 spread outside, 0.15 inside."""
    r = run("generate", str(fitted), "--task", "0.3")
    assert r.exit_code == 0
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(
        "warning: ExtrapolationWarning: the task parameters are 1 demonstrated spreads outside")
    r = run("generate", str(fitted), "--task", "0.15")
    assert r.exit_code == 0 and r.stderr == ""


def _moving_goal_csv(path) -> None:
    """Three 1-DOF demos ending at 1 + T (T = 0, 1, 2): goals that differ."""
    lines = ["demo,x,T"]
    for o, T in enumerate((0.0, 1.0, 2.0)):
        u = np.linspace(0, 1, 40)
        lines += [f"{o},{(1 + T) * (10 * v**3 - 15 * v**4 + 6 * v**5):.8f},{T}" for v in u]
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize("method", ["linear2s", "lwr2s", "gmr1s"])
def test_goals_as_task_defaults_to_auto(method, tmp_path):
    """Goals 1 + T: the default (auto) learns them, as --goals-as-task yes does; 'no' aims at
    the mean demonstrated goal 2 and the fit says the demos are missed."""
    _moving_goal_csv(tmp_path / "g.csv")
    ends = {}
    for choice in (None, "yes", "no"):
        out = tmp_path / f"{choice}.npz"
        opt = [] if choice is None else ["--goals-as-task", choice]
        r = run("fit", str(tmp_path / "g.csv"), "-o", str(out), "-m", method, *opt,
                *(FAST if method == "gmr1s" else []))
        assert r.exit_code == 0, r.output
        assert ("goals differ by 2 in DOF 0" in r.stderr) is (choice == "no")
        r = run("generate", str(out), "--task", "1.5")
        ends[choice] = float(r.stdout.splitlines()[-1].split(",")[1])
    assert ends[None] == ends["yes"] and abs(ends["yes"] - 2.5) < 0.05
    assert abs(ends["no"] - 2.0) < 0.05
    r = run("fit", str(tmp_path / "g.csv"), "-o", str(tmp_path / "x.npz"), "--goals-as-task",
            "maybe")
    assert r.exit_code == 2 and "maybe" in r.stderr


def test_generate_sd_writes_the_sd_columns(fitted, tmp_path):
    model = tpdmp.load(fitted)
    for i, (extra, task, kw) in enumerate((
            ([], "0.15", {}),
            (["--sd-kind", "loo"], "0.4", {"kind": "loo"}),  # outside: differs from calibrated
            (["--sd-kind", "gmr-independent"], "0.15",
             {"kind": "gmr", "correlation": "independent"}))):
        out = tmp_path / f"{i}.csv"
        r = run("generate", str(fitted), "--task", task, "--sd", *extra, "-o", str(out))
        assert r.exit_code == 0, r.output
        assert out.read_text().splitlines()[0] == "t,x,y,z,sd_x,sd_y,sd_z"
        t, x, sd = trajectory_uncertainty(model, [float(task)], **kw)
        data = np.loadtxt(out, delimiter=",", skiprows=1)
        # 9 significant digits in the CSV
        np.testing.assert_allclose(data, np.column_stack([t, x, sd]), rtol=1e-8, atol=1e-12)
        assert np.any(sd > 0)
        if kw.get("kind") == "loo":  # outside, the calibrated band grows beyond it (g > 1)
            wide = trajectory_uncertainty(model, [0.4])[2]
            assert np.all(wide >= sd) and np.median(wide / np.maximum(sd, 1e-300)) > 2


def test_uncertainty_options_that_do_not_apply_are_refused(fitted, workdir, tmp_path):
    lin = tmp_path / "lin.npz"
    assert run("fit", str(workdir / "demos.csv"), "-o", str(lin), "-m", "linear2s").exit_code == 0
    fig, csv = tmp_path / "f.png", tmp_path / "m.csv"
    cases = [
        (("plot", str(lin), "-o", str(fig), "--task", "0.15", "--uncertainty", "full"),
         "the GMR forcing-variance band is not available for Linear2S"),
        (("plot", str(fitted), "-o", str(fig), "--uncertainty", "calibrated"),
         "generated motions only (--task), not around reproductions"),
        (("plot", str(workdir / "demos.csv"), "-o", str(fig), "--uncertainty", "independent"),
         "not around demos"),
        (("generate", str(lin), "--task", "0.15", "--sd", "--sd-kind", "gmr-full", "-o",
          str(csv)), "the GMR forcing-variance band is not available for Linear2S"),
        (("generate", str(fitted), "--task", "0.15", "--sd-kind", "calibrated", "-o", str(csv)),
         "--sd-kind applies only with --sd"),
        (("generate", str(fitted), "--task", "0.15", "--sd", "--t-end", "2", "-o", str(csv)),
         "cannot be combined with --t-end"),
    ]
    for args, message in cases:
        r = run(*args)
        assert r.exit_code == 1 and message in r.stderr, (args, r.stderr)
    assert not fig.exists() and not csv.exists()
    # the calibrated band applies to every method
    r = run("generate", str(lin), "--task", "0.15", "--sd", "-o", str(csv))
    assert r.exit_code == 0 and csv.read_text().splitlines()[0].endswith("sd_x,sd_y,sd_z")
    r = run("plot", str(lin), "-o", str(fig), "--task", "0.15", "--uncertainty", "calibrated")
    assert r.exit_code == 0, r.stderr


def test_plot_title_says_what_the_band_is(fitted):
    import matplotlib

    matplotlib.use("Agg")
    from tpdmp import plot

    model = tpdmp.load(fitted)
    for uncertainty, end in (
            ("full", "bands: +-2 sd (full steps), GMR variance of the residual mixture, not a "
                     "predictive band"),
            ("calibrated", "bands: 95 % predictive band (+-2 sd, calibrated by "
                           "leave-one-demo-out)")):
        fig = plot.plot_generated(model, [[0.15]], uncertainty=uncertainty)
        # the title is broken into lines that fit the figure: compare it as one line
        assert fig._suptitle.get_text().replace("\n", " ").endswith(end)
    with pytest.raises(ValueError, match="uncertainty must be None, 'calibrated'"):
        plot.plot_generated(model, [[0.15]], uncertainty="gmr")


# ------------------------------------------------------------------------------------------------
# fit --align (issue 21) and pose models (issue 19)
def _repeated_demos_csv(path) -> None:
    """Three task values x two recordings of a 2-DOF bump, each recording with its own duration
    and time warp ``w(u) = u + a sin(2 pi u) / (2 pi)`` (the recordings of one value differ in
    timing, so ``--align dtw`` changes the fit)."""
    lines = ["demo,t,x,y,T"]
    demo = 0
    for T in (0.10, 0.15, 0.20):
        for duration, a, n in ((1.0, 0.3, 61), (1.2, -0.25, 73)):
            t = np.linspace(0.0, duration, n)
            w = t / duration + a * np.sin(2 * np.pi * t / duration) / (2 * np.pi)
            m = 10 * w**3 - 15 * w**4 + 6 * w**5
            for ti, x, y in zip(t, 0.4 * m, T * np.sin(np.pi * m) ** 2, strict=True):
                lines.append(f"{demo},{ti:.6f},{x:.6f},{y:.6f},{T}")
            demo += 1
    path.write_text("\n".join(lines) + "\n")


def _api_estimator(method: str):
    """The estimator `tpdmp fit --method METHOD` builds (gmr1s with FAST's temperatures)."""
    from tpdmp.core._registry import CLI_METHODS, estimator_class

    est = estimator_class(CLI_METHODS[method])()
    return est.set_params(betas=[0.5, 1.0]) if method == "gmr1s" else est


@pytest.mark.parametrize("method", ["gmr1s", "linear2s", "lwr2s", "gpr1s", "gpr2s", "tpgmm"])
def test_fit_align_dtw_is_the_api_fit_bit_for_bit(method, tmp_path):
    """`tpdmp fit --align dtw` is `fit(..., align='dtw')` of the same estimator on the same
    file: equal time maps and motions, bit for bit (the same operations on the same inputs in
    one process); the saved model keeps align_ and `inspect` shows it."""
    if method.startswith("gpr"):
        pytest.importorskip("sklearn")
    from tpdmp.io import read_demos

    _repeated_demos_csv(tmp_path / "rep.csv")
    ds = read_demos(tmp_path / "rep.csv")
    models = {}
    for align in ("dtw", "none"):
        out = tmp_path / f"{align}.npz"
        r = run("fit", str(tmp_path / "rep.csv"), "-o", str(out), "-m", method, "--align", align,
                *(FAST if method == "gmr1s" else []))
        assert r.exit_code == 0, r.output
        models[align] = tpdmp.load(out)
    api = _api_estimator(method)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        api.fit(ds.demos, ds.task_params, times=ds.times, goals=ds.goals, align="dtw")
    cli = models["dtw"]
    assert cli.align_ == "dtw" and np.array_equal(cli.time_maps_, api.time_maps_)
    assert models["none"].align_ is None and models["none"].time_maps_ is None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for T in ([0.12], [0.2]):
            t_c, x_c = cli.generate(T)
            t_a, x_a = api.generate(T)
            assert np.array_equal(t_c, t_a) and np.array_equal(x_c, x_a)
        # the alignment changed the model (the recordings differ in timing)
        assert not np.array_equal(models["none"].generate([0.12])[1], x_c)
    info = json.loads(run("inspect", str(tmp_path / "dtw.npz"), "--json").stdout)
    assert info["align"] == "dtw"
    assert json.loads(run("inspect", str(tmp_path / "none.npz"), "--json").stdout)["align"] is None
    r = run("inspect", str(tmp_path / "dtw.npz"))
    assert r.exit_code == 0 and "alignment: dtw" in r.stdout


def test_fit_align_bad_value_is_a_usage_error(workdir, tmp_path):
    out = tmp_path / "m.npz"
    r = run("fit", str(workdir / "demos.csv"), "-o", str(out), "--align", "warp")
    assert r.exit_code == 2 and "--align" in r.stderr and "'warp'" in r.stderr
    assert not out.exists()


POSE_NAMES = ["x", "y", "z", "qw", "qx", "qy", "qz"]


@pytest.fixture(scope="module")
def pose_file(tmp_path_factory):
    """The pour1 pose family (3 demos of x, y, z, qw, qx, qy, qz) as a demo CSV."""
    from tpdmp.datasets.families import get_pose_family
    from tpdmp.io import write_demos

    fam = get_pose_family("pour1")
    path = tmp_path_factory.mktemp("pose") / "pose.csv"
    write_demos(path, list(fam.demos), fam.task, times=list(fam.times), dof_names=POSE_NAMES)
    return path


def _quaternion_norms(data: np.ndarray) -> np.ndarray:
    return np.linalg.norm(data[:, 4:8], axis=1)  # columns t, x, y, z, qw, qx, qy, qz


@pytest.mark.parametrize("method", ["gmr1s", "linear2s"])
def test_fit_kinds_pose_is_the_api_posedmp_bit_for_bit(method, pose_file, tmp_path):
    """`tpdmp fit --kinds pose` fits tpdmp.estimators.pose.PoseDMP of the method, the same model as the API
    (motions equal bit for bit); `generate` writes unit quaternions (17 digits: the same
    doubles, norms within 1e-12) and the other columns to the CSV's 9 digits."""
    from tpdmp.estimators.pose import PoseDMP
    from tpdmp.io import read_demos

    out = tmp_path / "pose.npz"
    r = run("fit", str(pose_file), "-o", str(out), "-m", method, "--kinds", "pose",
            *(FAST if method == "gmr1s" else []), "--json")
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["kinds"] == ["linear", "linear", "linear", "quaternion"]
    cli = tpdmp.load(out)
    ds = read_demos(pose_file)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        api = PoseDMP(_api_estimator(method), kinds="pose").fit(
            ds.demos, ds.task_params, ds.times, goals=ds.goals)
    assert type(cli) is PoseDMP and cli.dof_names_ == POSE_NAMES
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for T in ([0.4], [0.5]):
            t_c, p_c, v_c = cli.generate(T, return_velocities=True)
            t_a, p_a, v_a = api.generate(T, return_velocities=True)
            assert np.array_equal(t_c, t_a) and np.array_equal(p_c, p_a)
            assert np.array_equal(v_c, v_a)
    csv = tmp_path / "motion.csv"
    r = run("generate", str(out), "--task", "0.5", "--velocities", "-o", str(csv))
    assert r.exit_code == 0, r.output
    lines = csv.read_text().splitlines()
    assert lines[0].split(",") == ["t", *POSE_NAMES, "v_x", "v_y", "v_z", "omega_x", "omega_y",
                                   "omega_z"]
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert np.array_equal(data[:, 4:8], p_c[:, 3:7])  # 17 significant digits: the doubles
    assert np.max(np.abs(_quaternion_norms(data) - 1.0)) <= 1e-12
    # 9 significant digits: relative rounding <= 5e-9 (atol for the exact zeros of rest)
    np.testing.assert_allclose(data[:, 1:4], p_c[:, :3], rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(data[:, 8:], v_c, rtol=1e-8, atol=1e-12)


def test_inspect_and_generate_of_a_pose_model(pose_file, tmp_path):
    """`inspect` reports the pose model (kinds, errors per kind: m and rad; its goal_);
    `generate --sd` the PoseDMP band (sd of x, y, z and of the rotation about x, y, z);
    `--align` reaches the estimator; the GMR band is refused for a baseline without a forcing
    variance; `infer` finds the task of a pose motion; start and goal are poses."""
    out = tmp_path / "pose.npz"
    r = run("fit", str(pose_file), "-o", str(out), "-m", "linear2s", "--kinds", "pose",
            "--align", "dtw")
    assert r.exit_code == 0, r.output
    model = tpdmp.load(out)
    assert model.estimator_.align_ == "dtw"
    info = json.loads(run("inspect", str(out), "--json").stdout)
    assert info["class"] == "PoseDMP" and info["method"] == "linear2s"
    assert info["kinds"] == ["linear", "linear", "linear", "quaternion"]
    assert info["n_dofs"] == 7 and info["n_estimator_dofs"] == 6 and info["align"] == "dtw"
    errs = model.reproduction_errors()
    assert np.array_equal(info["reproduction_errors"]["per_demo_and_dof"], errs)
    assert info["reproduction_errors"]["error_columns"] == ["x", "y", "z", "qw,qx,qy,qz"]
    assert info["reproduction_errors"]["per_demo_max"]["quaternion"] == errs[:, 3].tolist()
    assert abs(np.linalg.norm(info["goal"][3:]) - 1.0) <= 1e-12
    text = run("inspect", str(out)).stdout
    assert "PoseDMP of linear2s" in text and "alignment: dtw" in text
    csv = tmp_path / "sd.csv"
    start = ",".join(f"{v:.17g}" for v in model.start_)
    r = run("generate", str(out), "--task", "0.4", "--sd", "--start", start, "-o", str(csv))
    assert r.exit_code == 0, r.output
    assert csv.read_text().splitlines()[0].split(",")[8:] == [
        "sd_x", "sd_y", "sd_z", "sd_rot_x", "sd_rot_y", "sd_rot_z"]
    t, mean, sd = model.trajectory_uncertainty([0.4], start=model.start_)
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    np.testing.assert_allclose(data[:, 8:], sd, rtol=1e-8, atol=1e-12)  # 9 digits
    assert np.array_equal(data[:, 4:8], mean[:, 3:7]) and np.any(sd[:, 3:] > 0)
    assert info["goal"] == model.goal_.tolist()  # the public goal (the mean demonstrated one)
    for args, message in (
            (("plot", str(out), "-o", str(tmp_path / "f.png"), "--kinds", "pose"),
             "--kinds applies to demo files"),
            (("infer", str(out), "--motion", str(csv)), "has 13 DOF column(s), the model 7"),
            (("generate", str(out), "--task", "0.4", "--sd", "--sd-kind", "gmr-full"),
             "not available for Linear2S"),
            (("generate", str(out), "--task", "0.4", "--start", "0,0,0"),
             "start must have shape (7,)")):
        r = run(*args)
        assert r.exit_code == 1 and message in r.stderr, (args, r.stderr)
    assert not (tmp_path / "f.png").exists()
    # infer: the first 40 % of a generated pose motion, CLI == API (17 digits read back exactly)
    part = tmp_path / "part.csv"
    r = run("generate", str(out), "--task", "0.4", "--start", start, "-o", str(part))
    assert r.exit_code == 0, r.output
    lines = part.read_text().splitlines()
    part.write_text("\n".join(lines[:1 + int(0.4 * (len(lines) - 1))]) + "\n")
    data = np.loadtxt(part, delimiter=",", skiprows=1)
    r = run("infer", str(out), "--motion", str(part), "--json")
    assert r.exit_code == 0, r.output
    est = model.infer_task(data[:, 0], data[:, 1:])
    info = json.loads(r.stdout)
    assert info["task_params"] == est.task_params.tolist()
    assert abs(est.task_params[0] - 0.4) <= 1e-6 * np.ptp(model.estimator_.task_params_)
    # the residual per estimator DOF is named: the position columns, then the rotation's axes
    position = lines[0].split(",")[1:4]
    assert info["residual_rms_names"] == [*position, "rot_x", "rot_y", "rot_z"]
    assert len(info["residual_rms"]) == 6
    r = run("infer", str(out), "--motion", str(part))
    assert r.exit_code == 0, r.output
    shown = r.stdout.split("residual rms ")[1].split(", ")
    assert [w.split(" ")[0] for w in shown] == info["residual_rms_names"]
    assert all(w.strip().endswith(" rad") for w in shown[3:]), shown


def test_a_pose_model_saved_by_the_api_generates_from_the_command_line(pose_file, tmp_path):
    """A PoseDMP file without column names (the API's save) loads through `tpdmp generate`,
    with the pose layout's names; the saved names of the CLI are checked at load."""
    from tpdmp.baselines import Linear2S
    from tpdmp.estimators.pose import PoseDMP
    from tpdmp.io import ModelFileError, read_demos

    ds = read_demos(pose_file)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = PoseDMP(Linear2S(), kinds="pose").fit(ds.demos, ds.task_params, ds.times)
    model.save(tmp_path / "api.npz")
    r = run("generate", str(tmp_path / "api.npz"), "--task", "0.45")
    assert r.exit_code == 0, r.output
    assert r.stdout.splitlines()[0] == "t,x,y,z,qw,qx,qy,qz"
    data = np.loadtxt(r.stdout.splitlines()[1:], delimiter=",")
    assert np.array_equal(data[:, 4:8], model.generate([0.45])[1][:, 3:7])
    params, arrays, meta = model._get_state()
    with pytest.raises(ModelFileError, match="dof_names must be 7 short strings"):
        PoseDMP._from_state(params, arrays, {**meta, "version": 3, "dof_names": ["x", "y"]})


def test_fit_hints_at_kinds_for_quaternion_columns_without_guessing(pose_file, tmp_path):
    """Columns qw, qx, qy, qz without --kinds are plain DOFs (never guessed), with a note."""
    out = tmp_path / "plain.npz"
    r = run("fit", str(pose_file), "-o", str(out), "-m", "linear2s")
    assert r.exit_code == 0 and "--kinds pose learns them as an orientation" in r.stderr
    assert type(tpdmp.load(out)).__name__ == "Linear2S" and tpdmp.load(out).n_dofs_ == 7


def test_kinds_spellings_and_a_wrong_column_count(pose_file, tmp_path):
    """--kinds pose is linear,linear,linear,quaternion (the same model, bit for bit); a layout
    that does not match the file's columns is the PoseDMP's error, naming the counts."""
    from tpdmp.cli._user import CLIError, parse_kinds

    assert parse_kinds("pose") == "pose"
    assert parse_kinds(" linear, quaternion ") == ("linear", "quaternion")
    with pytest.raises(CLIError, match="--kinds must be one of"):
        parse_kinds("linear,euler")
    models = {}
    for name, kinds in (("a", "pose"), ("b", "linear,linear,linear,quaternion")):
        out = tmp_path / f"{name}.npz"
        r = run("fit", str(pose_file), "-o", str(out), "-m", "linear2s", "--kinds", kinds)
        assert r.exit_code == 0, r.output
        models[name] = tpdmp.load(out)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert np.array_equal(models["a"].generate([0.5])[1], models["b"].generate([0.5])[1])
    out = tmp_path / "c.npz"
    r = run("fit", str(pose_file), "-o", str(out), "-m", "linear2s", "--kinds", "quaternion")
    assert r.exit_code == 1 and "demos must have 4 columns" in r.stderr and not out.exists()


@pytest.fixture(scope="module")
def pose_gmr1s(pose_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("pose_gmr1s") / "pose.npz"
    r = run("fit", str(pose_file), "-o", str(out), "--kinds", "pose", *FAST)
    assert r.exit_code == 0, r.output
    return out


def test_generate_sd_kind_gmr_of_a_pose_model_is_the_api_band(pose_gmr1s, tmp_path):
    """`generate --sd --sd-kind gmr-full` of a pose model of gmr1s: the API's
    trajectory_uncertainty(kind='gmr', correlation='full') (9 digits), rotation sd in rad."""
    model = tpdmp.load(pose_gmr1s)
    for kind, corr in (("gmr-full", "full"), ("gmr-independent", "independent")):
        r = run("generate", str(pose_gmr1s), "--task", "0.4", "--sd", "--sd-kind", kind)
        assert r.exit_code == 0, r.output
        data = np.loadtxt(r.stdout.splitlines()[1:], delimiter=",")
        _, _, sd = model.trajectory_uncertainty([0.4], kind="gmr", correlation=corr)
        np.testing.assert_allclose(data[:, 8:], sd, rtol=1e-8, atol=1e-15)  # 9 digits
        assert sd[:, 3:].max() > 0


def test_plot_of_a_pose_model_is_the_api_figure(pose_gmr1s, pose_file, tmp_path, monkeypatch):
    """`tpdmp plot` of a pose model draws what tpdmp.plot draws for the loaded model (the same
    lines and bands, bit for bit) for generated motions with each band, the reproductions and
    the demos; a pose demo file with --kinds pose is plot_demonstrations(kinds='pose')."""
    from tpdmp import plot
    from tpdmp.io import read_demos

    seen = []
    for name in ("plot_generated", "plot_reproductions", "plot_demonstrations"):
        real = getattr(plot, name)

        def keep(*args, _real=real, **kwargs):
            fig = _real(*args, **kwargs)
            seen.append(fig)
            return fig

        monkeypatch.setattr(plot, name, keep)
    model = tpdmp.load(pose_gmr1s)
    _, demos = model.demonstrations()

    def data(fig):  # a 3-D line's 2-D data is its projection once drawn (saved): its 3-D data
        return ([np.asarray(ln.get_data_3d() if a.name == "3d" else ln.get_ydata()).tolist()
                 for a in fig.axes for ln in a.get_lines()],
                [p.vertices.tolist() for a in fig.axes for c in a.collections
                 for p in c.get_paths()])

    cases = (
        (["--task", "0.4", "--task", "0.5", "--uncertainty", "calibrated"],
         lambda: plot.plot_generated(model, [[0.4], [0.5]], uncertainty="calibrated")),
        (["--task", "0.4", "--uncertainty", "full"],
         lambda: plot.plot_generated(model, [[0.4]], uncertainty="full")),
        ([], lambda: plot.plot_reproductions(model)),
        (["--kind", "demos"], lambda: plot.plot_demonstrations(
            list(demos), model.estimator_.task_params_, times=[model.demonstrations()[0]] * 3,
            kinds="pose", reference=model.start_)))
    for extra, api in cases:
        r = run("plot", str(pose_gmr1s), "-o", str(tmp_path / "p.png"), "--force", *extra)
        assert r.exit_code == 0, (extra, r.output)
        cli_fig = seen[-1]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            want = api()
        assert data(cli_fig) == data(want), extra
        assert cli_fig.axes[3].get_ylabel() == "rotation x (rad)"
        assert cli_fig.axes[0].get_ylabel() == "x (demo units)"
    r = run("plot", str(pose_file), "-o", str(tmp_path / "d.png"), "--kinds", "pose")
    assert r.exit_code == 0, r.output
    ds = read_demos(pose_file)
    want = plot.plot_demonstrations(ds.demos, ds.task_params, times=ds.times, kinds="pose",
                                    dof_names=ds.dof_names, units="demo units")
    assert data(seen[-1]) == data(want)
