"""Reading demos, the CLI and inputs (issue 17, point 2 without model-file loading, and the CSV
items of point 3): every defect of the list has a regression test here.

1 only regular files are read or replaced, 2 sizes and limits checked first, 3 standard input
read once, 4 datetime64 time stamps, 5 masked arrays, 6 the minor items (phases, foreign
states, extreme durations, repeated options), 7 CSV columns, field limit, line numbers,
``inspect`` of a demo file.
"""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
import tempfile

import numpy as np
import pytest

import tpdmp
from conftest import FACTORIES
from tpdmp import OutOfRangeError
from tpdmp.baselines import Linear2S
from tpdmp.core.validation import MAX_DOFS, MAX_FILE_BYTES, MAX_SAMPLES
from tpdmp.experiments.obstacle import obstacle_demos
from tpdmp.io import DemoFileError, ModelFileError, SpecialFileError, read_demos, write_demos

T_DEMO = np.array([[0.0903], [0.1598]])

#: the library's ``tpdmp`` command, in a fresh interpreter (a hang ends at the timeout)
CLI = [sys.executable, "-m", "tpdmp.cli"]


@pytest.fixture(scope="module")
def demos():
    return obstacle_demos("bump", n_steps=60)


@pytest.fixture(scope="module")
def fitted(demos):
    return {name: f().fit(demos, T_DEMO) for name, f in FACTORIES.items()}


@pytest.fixture(scope="module")
def files(tmp_path_factory, demos, fitted):
    """A demo CSV, the same demos as NPZ, and a saved Linear2S model."""
    d = tmp_path_factory.mktemp("inputs")
    write_demos(d / "demos.csv", demos, T_DEMO, dof_names=["x", "y"])
    write_demos(d / "demos.npz", demos, T_DEMO, dof_names=["x", "y"])
    fitted["Linear2S"].save(d / "model.npz")
    return d


def _cli(*args: str, **kw):
    pytest.importorskip("click")
    return subprocess.run([*CLI, *args], capture_output=True, timeout=120, **kw)


def _fingerprint(path) -> tuple:
    """What identifies a directory entry: its type, inode, device, target (a link), content."""
    st = os.lstat(path)
    link = os.readlink(path) if stat.S_ISLNK(st.st_mode) else None
    return stat.S_IFMT(st.st_mode), st.st_ino, st.st_dev, st.st_rdev, link


# ------------------------------------------------------------------------------------------------
# 1 only regular files are read or replaced
needs_fifo = pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this platform")


@needs_fifo
def test_a_fifo_is_refused_by_every_reader_instead_of_hanging(tmp_path, files):
    """A FIFO without a writer used to block ``open`` forever: read_demos, load, ``tpdmp fit``
    and ``tpdmp generate`` in a fresh process that must end well within its timeout."""
    pytest.importorskip("click")
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    code = (
        "import json, sys, tpdmp, tpdmp.io\n"
        "from tpdmp.cli import main\n"
        "out = {}\n"
        f"p = {str(fifo)!r}\n"
        "for name, fn in (('read_demos', tpdmp.io.read_demos), ('load', tpdmp.load)):\n"
        "    try:\n"
        "        fn(p)\n"
        "        out[name] = 'no error'\n"
        "    except ValueError as exc:\n"
        "        out[name] = [type(exc).__name__, str(exc)]\n"
        f"for name, argv in (('fit', ['fit', p, '-o', {str(tmp_path / 'm.npz')!r}]),\n"
        "                    ('generate', ['generate', p, '--task', '0.1'])):\n"
        "    try:\n"
        "        main(argv)\n"
        "    except SystemExit as exc:\n"
        "        out[name] = exc.code\n"
        "print(json.dumps(out))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["read_demos"][0] == "DemoFileError" and "FIFO" in out["read_demos"][1]
    assert out["load"][0] == "ModelFileError" and "FIFO" in out["load"][1]
    assert out["fit"] == 1 and out["generate"] == 1
    assert r.stderr.count("FIFO (named pipe), not a regular file") == 2, r.stderr
    assert not (tmp_path / "m.npz").exists()


def test_devices_are_refused_before_a_byte_is_read(monkeypatch):
    """``read_demos('/dev/zero')`` read 1 GiB before it failed."""
    if not os.path.exists("/dev/zero"):
        pytest.skip("no /dev/zero")
    real_open = os.open

    def no_read_open(path, *a, **k):  # the check comes before the file is opened
        assert os.fspath(path) != "/dev/zero", "/dev/zero was opened"
        return real_open(path, *a, **k)

    monkeypatch.setattr(os, "open", no_read_open)
    with pytest.raises(DemoFileError, match="'/dev/zero' is a character device, not a regular"):
        read_demos("/dev/zero")
    with pytest.raises(ModelFileError, match="character device"):
        tpdmp.load("/dev/zero")


@needs_fifo
@pytest.mark.parametrize("kind", ["fifo", "symlink", "dangling symlink"])
def test_force_never_replaces_a_fifo_or_a_symlink(kind, tmp_path, files):
    """``--force`` replaced a FIFO or a symlink with a regular file (and would, as root, replace
    /dev/null); now the entry is left exactly as it was."""
    pytest.importorskip("click")
    from click.testing import CliRunner

    from tpdmp.cli import build_cli

    target = tmp_path / "target.csv"
    target.write_text("untouched\n")
    out = tmp_path / "out.csv"
    if kind == "fifo":
        os.mkfifo(out)
    else:
        os.symlink(target if kind == "symlink" else tmp_path / "missing", out)
    before = _fingerprint(out)
    expected = "a FIFO" if kind == "fifo" else "a symbolic link"
    for argv in (["generate", str(files / "model.npz"), "--task", "0.1", "-o", str(out)],
                 ["demos", "obstacle", str(out)],
                 ["fit", str(files / "demos.csv"), "-o", str(out), "-m", "linear2s"]):
        r = CliRunner().invoke(build_cli(), [*argv, "--force"])
        assert r.exit_code == 1 and expected in r.output and "not a regular file" in r.output, \
            r.output
        assert _fingerprint(out) == before
    assert target.read_text() == "untouched\n"
    # the library refuses the same (atomic_write replaces the directory entry)
    with pytest.raises(SpecialFileError, match=expected):
        write_demos(out, obstacle_demos("bump", n_steps=10), T_DEMO)
    assert _fingerprint(out) == before and target.read_text() == "untouched\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv", "target.csv"]  # no temp


def test_dev_null_is_refused_as_an_output_without_touching_it(monkeypatch, files, fitted):
    if not os.path.exists("/dev/null"):
        pytest.skip("no /dev/null")
    pytest.importorskip("click")
    from click.testing import CliRunner

    from tpdmp.cli import build_cli

    before = _fingerprint("/dev/null")
    real_mkstemp, real_replace = tempfile.mkstemp, os.replace

    # Non-root-safe: the sessions run as root, where a regression would create a temporary file
    # in /dev and rename it over /dev/null. Both steps fail here before anything is created.
    def guard_mkstemp(*a, **k):
        if os.path.abspath(os.fspath(k.get("dir") or ".")) == "/dev":
            raise AssertionError("a temporary file was about to be created in /dev")
        return real_mkstemp(*a, **k)

    def guard_replace(src, dst, *a, **k):
        if os.path.abspath(os.fspath(dst)) == "/dev/null":
            raise AssertionError("os.replace over /dev/null")
        return real_replace(src, dst, *a, **k)

    monkeypatch.setattr(tempfile, "mkstemp", guard_mkstemp)
    monkeypatch.setattr(os, "replace", guard_replace)
    r = CliRunner().invoke(build_cli(), ["generate", str(files / "model.npz"), "--task", "0.1",
                                         "-o", "/dev/null", "--force"])
    assert r.exit_code == 1 and "'/dev/null': it is a character device" in r.output, r.output
    with pytest.raises(SpecialFileError, match="character device"):
        fitted["Linear2S"].save("/dev/null")
    assert _fingerprint("/dev/null") == before


def test_a_symlink_to_a_regular_file_is_still_read(tmp_path, files):
    """Reading follows links (only the target's type matters); writing refuses them."""
    link = tmp_path / "link.csv"
    os.symlink(files / "demos.csv", link)
    a, b = read_demos(link), read_demos(files / "demos.csv")
    assert all(np.array_equal(x, y) for x, y in zip(a.demos, b.demos, strict=True))


# ------------------------------------------------------------------------------------------------
# 2 sizes and limits
def test_a_file_over_the_limit_is_refused_by_its_size_before_it_is_opened(tmp_path, monkeypatch):
    """A 2 GB sparse CSV was read to 1.1 GB RSS before it was refused."""
    big = tmp_path / "big.csv"
    with open(big, "wb") as fh:  # sparse: no disk space used
        fh.truncate(MAX_FILE_BYTES + 1)
    real_open = os.open

    def no_open(path, *a, **k):
        assert os.fspath(path) != os.fspath(big), "the oversized file was opened"
        return real_open(path, *a, **k)

    monkeypatch.setattr(os, "open", no_open)
    with pytest.raises(DemoFileError, match=f"{MAX_FILE_BYTES + 1} bytes, more than the limit "
                       f"of {MAX_FILE_BYTES}"):
        read_demos(big)
    with pytest.raises(ModelFileError, match="more than the limit"):
        tpdmp.load(big)


def test_the_number_of_dofs_is_capped(tmp_path, demos):
    """A CSV with 1e6 DOF columns was still fitting after 120 s at 3.3 GB."""
    n = MAX_DOFS + 1
    path = tmp_path / "wide.csv"
    header = ",".join(["demo", "T"] + [f"q{j}" for j in range(n)])
    rows = [",".join([str(o), str(0.1 * (o + 1))] + ["0"] * n) for o in range(2) for _ in range(3)]
    path.write_text("\n".join([header, *rows]) + "\n")
    with pytest.raises(DemoFileError, match=rf"line 1 \(the header\): {n} position columns, more "
                       rf"than the limit of {MAX_DOFS}"):
        read_demos(path)
    with pytest.raises(ValueError, match=f"{n} degrees of freedom, more than the limit"):
        Linear2S().fit([np.zeros((5, n)), np.ones((5, n))], T_DEMO)
    ok = [np.c_[d, np.zeros((d.shape[0], MAX_DOFS - 2))] for d in demos]
    from tpdmp.core.validation import check_demos

    assert check_demos(ok)[0][0].shape == (60, MAX_DOFS)  # the limit itself is accepted


def test_the_samples_of_a_demo_are_capped():
    long = [np.zeros((MAX_SAMPLES + 1, 1)), np.zeros((3, 1))]
    with pytest.raises(ValueError, match=rf"demos\[0\] has {MAX_SAMPLES + 1} samples, more than"):
        Linear2S().fit(long, T_DEMO)


@pytest.mark.parametrize("name", list(FACTORIES))
@pytest.mark.parametrize("n", [2**63 - 1, 10**9, 10**8, MAX_SAMPLES + 1])
def test_initial_state_has_the_limit_of_generate(name, n, fitted):
    """``initial_state(n_steps=2**63-1)`` raised a raw IndexError, 10**9 a MemoryError, 10**8
    used 938 MB only to compute dt."""
    est = fitted[name]
    with pytest.raises(ValueError, match=f"n_steps \\({n}\\) exceeds the limit of {MAX_SAMPLES}"):
        est.initial_state(n_steps=n)
    with pytest.raises(ValueError, match="exceeds the limit"):
        est.generate([0.1], n_steps=n)
    assert est.initial_state(n_steps=MAX_SAMPLES).dt == pytest.approx(
        est.duration_ / (MAX_SAMPLES - 1), rel=1e-12)  # rounding of linspace's first step


# ------------------------------------------------------------------------------------------------
# 3 standard input
def _fit_from_stdin(data: bytes, out) -> subprocess.CompletedProcess:
    return _cli("fit", "/dev/stdin", "-o", str(out), "-m", "linear2s", input=data)


@pytest.mark.skipif(not os.path.exists("/dev/stdin"), reason="no /dev/stdin")
@pytest.mark.parametrize("name", ["demos.csv", "demos.npz"])
def test_fit_reads_a_pipe_on_stdin_once_completely(name, files, tmp_path):
    """``cat demos.csv | tpdmp fit /dev/stdin`` lost the header to the format sniff."""
    r = _fit_from_stdin((files / name).read_bytes(), tmp_path / "m.npz")
    assert r.returncode == 0, r.stderr.decode()
    m, ref = tpdmp.load(tmp_path / "m.npz"), read_demos(files / name)
    assert m.dof_names_ == ["x", "y"] and m.n_demos_ == 2
    np.testing.assert_array_equal(m.task_params_, ref.task_params)
    # a FIFO that is *not* our standard input is still refused (test 1); an empty pipe is empty
    r = _fit_from_stdin(b"", tmp_path / "m2.npz")
    assert r.returncode == 1 and b"is empty" in r.stderr and not (tmp_path / "m2.npz").exists()


@pytest.mark.skipif(not os.path.exists("/dev/stdin"), reason="no /dev/stdin")
def test_standard_input_over_the_limit_is_refused_every_time():
    """The limit holds for a pipe too (its size is known only by reading it): 100 bytes against
    a limit of 10, read twice in one process (the second time from what the first kept)."""
    code = (
        "import tpdmp.io\n"
        "for _ in range(2):\n"
        "    try:\n"
        "        tpdmp.io.open_input('/dev/stdin', 'demo file', tpdmp.io.DemoFileError, 10)\n"
        "        print('read')\n"
        "    except tpdmp.io.DemoFileError as exc:\n"
        "        print(exc)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], input=b"x" * 100, capture_output=True,
                       timeout=120)
    assert r.stdout.decode().splitlines() == [
        "'/dev/stdin' (standard input) is larger than the limit of 10 bytes (MAX_FILE_BYTES)"
    ] * 2, r.stderr.decode()


@pytest.mark.skipif(not os.path.exists("/dev/stdin"), reason="no /dev/stdin")
@pytest.mark.parametrize("name, expected", [("demos.csv", b"a demo file (not a model), 2 demos"),
                                            ("demos.npz", b"a demo file (not a model), 2 demos"),
                                            ("model.npz", b"linear2s (Linear2S), 2 demos")])
def test_inspect_of_a_pipe_tries_the_same_bytes_as_model_and_as_demo_file(name, expected, files):
    """inspect (and plot) try a model file first, then a demo file: the second attempt on a
    pipe found it drained ("'/dev/stdin' is empty")."""
    r = _cli("inspect", "/dev/stdin", input=(files / name).read_bytes())
    assert r.returncode == 0 and expected in b" ".join(r.stdout.split()), r.stderr.decode()


# ------------------------------------------------------------------------------------------------
# 4 datetime64 time stamps
def test_datetime64_times_are_seconds_in_fit(demos):
    """A 0.199 s demo stamped in datetime64[ms] became 199 s long."""
    n = demos[0].shape[0]
    ms = [np.arange(n) * 3 + 1000 * o for o in range(2)]  # 3 ms steps: 0.177 s, other origins
    t0 = np.datetime64("2024-05-01T12:00:00.000")
    stamps = [t0 + m.astype("timedelta64[ms]") for m in ms]
    seconds = [(m - m[0]) / 1000.0 for m in ms]  # the same division, in seconds
    a = Linear2S().fit(demos, T_DEMO, times=stamps)
    b = Linear2S().fit(demos, T_DEMO, times=seconds)
    assert a.duration_ == b.duration_ == pytest.approx(0.177, rel=1e-12)
    np.testing.assert_array_equal(a.forcing_targets_, b.forcing_targets_)
    c = Linear2S().fit(demos, T_DEMO, times=[m.astype("timedelta64[ms]") for m in ms])
    assert c.duration_ == pytest.approx(0.177, rel=1e-12)
    bad = [s.copy() for s in stamps]
    bad[1][4] = np.datetime64("NaT")
    with pytest.raises(ValueError, match=r"times\[1\] contains NaT"):
        Linear2S().fit(demos, T_DEMO, times=bad)
    with pytest.raises(ValueError, match="task_params must be a numeric array, got dates"):
        Linear2S().fit(demos, np.array(["2024-01-01", "2024-01-02"], dtype="datetime64[D]"))
    with pytest.raises(ValueError, match=r"demos\[0\] must be a numeric array, got dates"):
        Linear2S().fit([d.astype("timedelta64[s]") for d in demos], T_DEMO)
    # months and years have no fixed length in seconds (numpy raised a raw TypeError)
    for unit in ("datetime64[Y]", "datetime64[M]", "timedelta64[M]"):
        with pytest.raises(ValueError, match=r"times\[0\] has dtype .*: years and months are not"):
            Linear2S().fit(demos, T_DEMO, times=[np.arange(n).astype(unit)] * 2)
    with pytest.raises(ValueError, match=r"times\[0\] has dtype timedelta64: it has no unit"):
        Linear2S().fit(demos, T_DEMO, times=[np.arange(n).astype("timedelta64")] * 2)


def test_datetime64_times_are_seconds_in_demo_files(demos, tmp_path):
    n = demos[0].shape[0]
    t0 = np.datetime64("2024-05-01T12:00:00.000")
    stamps = [t0 + (np.arange(n) * 3).astype("timedelta64[ms]") for _ in range(2)]
    arrays = {f"demo_{o}": d for o, d in enumerate(demos)}
    arrays.update({f"time_{o}": t for o, t in enumerate(stamps)}, task_params=T_DEMO)
    np.savez(tmp_path / "d.npz", **arrays)
    ds = read_demos(tmp_path / "d.npz")
    np.testing.assert_array_equal(ds.times[0], np.arange(n) * 3 / 1000.0)
    # CSV: ISO 8601 date-times in the time column
    lines = ["demo,time,x,y,T"]
    for o, d in enumerate(demos):
        lines += [f"{o},{stamps[o][i]},{float(d[i, 0])!r},{float(d[i, 1])!r},{T_DEMO[o, 0]}"
                  for i in range(n)]
    (tmp_path / "d.csv").write_text("\n".join(lines) + "\n")
    ds = read_demos(tmp_path / "d.csv")
    np.testing.assert_array_equal(ds.times[1], np.arange(n) * 3 / 1000.0)
    assert ds.dof_names == ["x", "y"]
    lines[5] = lines[5].replace("2024-05-01T12:00:00.012", "2024-05-01T12:00:00.001")
    (tmp_path / "d.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(DemoFileError, match="line 6, column 'time': time '2024-05-01T12:00:00.001' "
                       "is not after the previous sample's '2024-05-01T12:00:00.009'"):
        read_demos(tmp_path / "d.csv")


# ------------------------------------------------------------------------------------------------
# 5 masked arrays
def test_masked_input_is_refused_not_read_under_the_mask(demos, fitted):
    masked = [np.ma.masked_array(d, mask=np.zeros_like(d, dtype=bool)) for d in demos]
    masked[1].mask[10, 0] = True
    with pytest.raises(ValueError, match=r"demos\[1\] is a masked array with 1 masked entries"):
        Linear2S().fit(masked, T_DEMO)
    est = fitted["Linear2S"]
    with pytest.raises(ValueError, match="task_params is a masked array"):
        est.generate(np.ma.masked_array([0.1], mask=[True]))
    with pytest.raises(ValueError, match="start is a masked array"):
        est.generate([0.1], start=np.ma.masked_array([0.0, 0.0], mask=[False, True]))
    with pytest.raises(ValueError, match="task_params is a masked array"):
        est.step(est.initial_state(), np.ma.masked_array([0.1], mask=[True]))
    with pytest.raises(ValueError, match="task_params is a masked array"):
        Linear2S().fit(demos, np.ma.masked_array(T_DEMO, mask=[[False], [True]]))
    # nothing masked: the plain values, the same model
    masked[1].mask[10, 0] = False
    a, b = Linear2S().fit(masked, T_DEMO), Linear2S().fit(demos, T_DEMO)
    np.testing.assert_array_equal(a.generate([0.12])[1], b.generate([0.12])[1])


# ------------------------------------------------------------------------------------------------
# 6 minor items
@pytest.mark.parametrize("name", [n for n in FACTORIES if n != "TPGMM"])  # no forcing term
def test_phases_outside_0_1_are_one_named_error(name, fitted):
    """s = -5, 1.5, 1e6 returned values silently while 1e300 raised."""
    est = fitted[name]
    for s in (-5.0, -1e-300, 1.0 + 1e-15, 1.5, 1e6, 1e300):
        with pytest.raises(OutOfRangeError, match=r"outside \[0, 1\]"):
            est.predict_forcing([0.5, s], [0.1])
    F = est.predict_forcing([0.0, 0.5, 1.0], [0.1])
    assert F.shape == (3, 2) and np.all(np.isfinite(F))


def test_a_state_from_another_model_names_the_mismatch(demos, fitted):
    est = fitted["TPDMP"]
    three = Linear2S().fit([np.c_[d, d[:, :1]] for d in demos], T_DEMO)
    with pytest.raises(ValueError, match=r"state.x has shape \(3,\): 3 DOFs, but this model has "
                       "2; a state from another model"):
        est.step(three.initial_state(), [0.1])
    with pytest.raises(ValueError, match="2 DOFs, but this model has 3"):
        three.step(est.initial_state(), [0.1])
    # a TPGMMState (no phase) raised a raw AttributeError in a DMP's step
    with pytest.raises(ValueError, match="must be a DMPState .* got TPGMMState"):
        est.step(fitted["TPGMM"].initial_state(), [0.1])


@pytest.mark.parametrize("duration", [1e-12, 1e12])
def test_extreme_durations_keep_the_terminal_correction(duration, fitted):
    """At 1e-12 s or 1e12 s the terminal correction was skipped silently (the end response was
    judged singular because its velocity row scales as 1 / tau). The DMP is invariant under
    time scaling: the positions on the scaled grid are those at the demonstrated duration (to
    rounding: ~100 operations of O(1) numbers per sample, 1e-12 allows 4 decades of margin)."""
    est = fitted["TPDMP"]
    assert est._terminal_active()
    _, x1, v1 = est.generate([0.1], return_velocities=True)
    _, x, v = est.generate([0.1], duration=duration, return_velocities=True)
    np.testing.assert_allclose(x, x1, rtol=0, atol=1e-12)
    np.testing.assert_allclose(v * duration / est.duration_, v1, rtol=0, atol=1e-9)
    np.testing.assert_allclose(x[-1], est.goal_, rtol=0, atol=1e-12)  # at its goal, at rest
    assert np.abs(v[-1]).max() * duration < 1e-9
    st = est.initial_state(duration=duration)
    for _ in range(est.n_steps_ - 1):
        st = est.step(st, [0.1])
    np.testing.assert_allclose(st.x, est.goal_, rtol=0, atol=1e-12)


def test_repeated_task_option_and_ragged_task_params_are_named(files):
    pytest.importorskip("click")
    from click.testing import CliRunner

    from tpdmp.cli import build_cli

    def run(*argv):
        return CliRunner().invoke(build_cli(), list(argv))

    r = run("generate", str(files / "model.npz"), "--task", "0.1", "--task", "0.2")
    assert r.exit_code == 1 and "--task given 2 times" in r.output and "0.2" not in r.stdout
    r = run("fit", str(files / "demos.csv"), "-o", str(files / "x.npz"), "-m", "linear2s",
            "-t", "0.1,0.2", "-t", "0.3")
    assert r.exit_code == 1 and "every --task-params needs the same number of values, got " \
        "[2, 1]" in r.output and "inhomogeneous" not in r.output, r.output
    r = run("plot", str(files / "model.npz"), "-o", str(files / "x.png"), "--task", "0.1,0.2",
            "--task", "0.3")
    assert r.exit_code == 1 and "every --task needs the same number" in r.output, r.output
    assert not (files / "x.npz").exists() and not (files / "x.png").exists()


# ------------------------------------------------------------------------------------------------
# 7 CSV columns, field limit, line numbers, inspect
@pytest.mark.parametrize("column", ["t", "time", "timestamp", "Time", "TIMESTAMP"])
def test_time_columns_are_recognised(column, demos, tmp_path):
    """A column named ``time`` or ``timestamp`` became a DOF."""
    write_demos(tmp_path / "ref.csv", demos, T_DEMO, times=[np.linspace(0, 2, 60)] * 2)
    text = (tmp_path / "ref.csv").read_text()
    assert text.startswith("demo,t,")
    (tmp_path / "d.csv").write_text(text.replace("demo,t,", f"demo,{column},", 1))
    ds, ref = read_demos(tmp_path / "d.csv"), read_demos(tmp_path / "ref.csv")
    assert ds.dof_names == ref.dof_names == ["x0", "x1"]
    for a, b in zip(ds.times, ref.times, strict=True):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="reserved CSV column names"):
        write_demos(tmp_path / "e.csv", demos, T_DEMO, dof_names=[column, "y"])


def test_two_time_columns_are_an_error(tmp_path):
    (tmp_path / "d.csv").write_text("demo,t,time,x,T\n0,0,0,1,0.1\n")
    with pytest.raises(DemoFileError, match=r"line 1 \(the header\): more than one time column"):
        read_demos(tmp_path / "d.csv")


def test_a_huge_field_is_a_named_limit_error_with_its_line(tmp_path):
    """A 1 MB header field gave "internal error (field larger than field limit)"."""
    (tmp_path / "d.csv").write_text("# comment\ndemo,x,T,\"" + "a" * 1_000_000 + "\"\n0,1,2,3\n")
    with pytest.raises(DemoFileError, match="line 2: a field is longer than the CSV field limit "
                       "of 131072 characters"):
        read_demos(tmp_path / "d.csv")
    pytest.importorskip("click")
    r = _cli("fit", str(tmp_path / "d.csv"), "-o", str(tmp_path / "m.npz"))
    assert r.returncode == 1 and b"field limit" in r.stderr and b"internal error" not in r.stderr


@pytest.mark.parametrize("text, match", [
    # NaN and infinities: the line and column
    ("demo,x,T\n0,0,0.1\n0,nan,0.1\n0,1,0.1\n1,0,0.2\n1,1,0.2\n1,2,0.2\n",
     "line 3, column 'x': 'nan' is NaN or infinite"),
    ("demo,x,T\n0,0,0.1\n0,1,0.1\n0,2,0.1\n1,0,0.2\n1,1,0.2\n1,-inf,0.2\n",
     "line 7, column 'x': '-inf' is NaN or infinite"),
    ("demo,x,T\n0,0,0.1\n0,1,0.1\n0,2,0.1\n1,0,0.2\n1,1,0.2\n1,1e300,0.2\n",
     "line 7, column 'x': '1e300' is beyond 1e\\+50"),
    # time stamps that do not increase: the line of the first offending sample
    ("demo,t,x,T\n0,0,0,0.1\n0,1,1,0.1\n0,2,2,0.1\n1,0,0,0.2\n1,1,1,0.2\n1,1,2,0.2\n",
     "line 7, column 't': time '1' is not after the previous sample's '1'"),
    ("#c\n\ndemo,t,x,T\n0,0,0,0.1\n0,2,1,0.1\n0,1,2,0.1\n1,0,0,0.2\n1,1,1,0.2\n1,2,2,0.2\n",
     "line 6, column 't': time '1' is not after"),
    # too few samples, a task changing within a demo, bad headers
    ("demo,x,T\n0,0,0.1\n0,1,0.1\n0,2,0.1\n1,0,0.2\n1,1,0.2\n", "line 5: demo '1' has 2 sample"),
    ("demo,x,T\n0,0,0.1\n0,1,0.1\n0,2,0.1\n1,0,0.2\n1,1,0.3\n1,2,0.2\n",
     "line 6: the task columns of demo '1' change within the demo"),
    ("#c\ndemo,x,x,T\n0,0,0,0.1\n", r"line 2 \(the header\): duplicated column names"),
    ("demo,T,goal0\n0,0.1,1\n", r"line 1 \(the header\): no position columns"),
    ("demo,x,y,T,goal0\n0,0,0,0.1,1\n", r"line 1 \(the header\): 1 goal columns for 2 DOFs"),
    ("demo,t,x,T\n0,0,0,0.1\n0,2024-01-01,1,0.1\n",
     "line 3, column 't': '2024-01-01' is not a number"),
    ("demo,t,x,T\n0,2024-01-01,0,0.1\n0,yesterday,1,0.1\n",
     "line 3, column 't': 'yesterday' is neither a number"),
    ("demo,t,x,T\n0,2024-01-01,0,0.1\n0,5,1,0.1\n", "line 3, column 't': '5' is a number"),
    ("demo,x,T\n0,\"1\n2\",0.1\n", "line 3, column 'x'"),  # a quoted line break: lines count
])
def test_every_csv_error_names_its_line(text, match, tmp_path):
    (tmp_path / "d.csv").write_text(text)
    with pytest.raises(DemoFileError, match=match):
        read_demos(tmp_path / "d.csv")


@pytest.mark.parametrize("name", ["demos.npz", "demos.csv"])
def test_inspect_describes_a_demo_file(name, files):
    """``tpdmp inspect demos.npz`` said "no tpdmp metadata"."""
    pytest.importorskip("click")
    from click.testing import CliRunner

    from tpdmp.cli import build_cli

    path = str(files / name)
    r = CliRunner().invoke(build_cli(), ["inspect", path])
    assert r.exit_code == 0, r.output
    assert f"{path}: a demo file (not a model), 2 demos x 2 DOFs (x, y), 1 task dim(s)" \
        in " ".join(r.stdout.split())  # rich wraps lines
    assert "0.0903" in r.stdout and "0.1598" in r.stdout and "no tpdmp metadata" not in r.output
    r = CliRunner().invoke(build_cli(), ["inspect", path, "--json"])
    info = json.loads(r.stdout)
    assert info["kind"] == "demo file" and info["n_demos"] == 2 and info["n_dofs"] == 2
    assert info["n_task_dims"] == 1 and info["n_samples"] == [60, 60]
    assert info["task_params"] == T_DEMO.tolist() and info["dof_names"] == ["x", "y"]
    # a broken model file is still reported as one
    bad = files / "broken.npz"
    data = bytearray((files / "model.npz").read_bytes())
    bad.write_bytes(bytes(data[: len(data) // 2]))
    r = CliRunner().invoke(build_cli(), ["inspect", str(bad)])
    assert r.exit_code == 1 and "demo file" not in r.output
