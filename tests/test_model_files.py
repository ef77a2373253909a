"""Model files written by the estimators' own state hooks (format 3) and read back (format 2 too).

Old files load to the same model, load never re-fits (bounded work), a corrupted value is a
``ModelFileError`` (digest; bounds fit satisfies), an interrupted save leaves no temporary file
behind for long, and a loader fuzz of mutated files.
"""

from __future__ import annotations

import importlib.util
import io
import json
import os
import signal
import subprocess
import sys
import time
import tracemalloc
import zipfile
from pathlib import Path

import numpy as np
import pytest

import tpdmp
from tpdmp import ModelFileError
from tpdmp.core._registry import CLI_METHODS, ESTIMATORS, estimator_class
from tpdmp.estimators._state import DATA

ROOT = Path(__file__).resolve().parents[1]
FORMAT2 = ROOT / "tests" / "data" / "format2"
pytestmark = pytest.mark.filterwarnings("ignore::tpdmp.ReproductionWarning")


def _model_files():
    """benchmarks/model_files.py (the script that wrote the fixtures), as a module."""
    spec = importlib.util.spec_from_file_location("model_files", ROOT / "benchmarks" /
                                                  "model_files.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


MF = _model_files()


def _members(data: bytes) -> dict[str, np.ndarray]:
    with np.load(io.BytesIO(data), allow_pickle=False) as f:
        return {k: f[k] for k in f.files}


def _meta(members):
    return json.loads(str(members["__meta__"]))


def _signed(members):
    """Manifest and digest recomputed: a file edited with intent (the bounds must hold)."""
    meta = _meta(members)
    arrays = {k: np.asarray(v) for k, v in members.items() if not k.startswith("__")}
    meta["arrays"] = {k: [v.dtype.str, list(v.shape)] for k, v in arrays.items()}
    text = json.dumps(meta)
    return dict(arrays, __meta__=np.array(text), __digest__=np.array(tpdmp.io._digest(text, arrays)))


def _write(path, members) -> Path:
    with open(path, "wb") as fh:
        np.savez(fh, **members)
    return Path(path)


def _outputs(model):
    return [model.generate(T)[1] for T in MF.QUERIES]


def _equal(a, b) -> bool:
    return all(np.array_equal(x, y) for x, y in zip(_outputs(a), _outputs(b), strict=True))


@pytest.fixture(scope="module")
def fitted():
    return {case: MF.fit_case(case) for case in MF.CASES}


@pytest.fixture(scope="module")
def v3_bytes(fitted, tmp_path_factory):
    d = tmp_path_factory.mktemp("v3")
    out = {}
    for case, m in fitted.items():
        m.save(d / f"{case}.npz")
        out[case] = (d / f"{case}.npz").read_bytes()
    return out


# -- 1: one registry, io imports no estimator ----------------------------------------------------
def test_one_registry_names_every_estimator_for_files_cli_and_harness():
    from tpdmp.cli._user import METHODS
    from tpdmp.experiments._harness import base_methods

    assert METHODS is CLI_METHODS and set(CLI_METHODS.values()) == set(ESTIMATORS)
    methods = base_methods()
    for name, entry in ESTIMATORS.items():
        cls = estimator_class(name)
        assert cls.__name__ == name and methods[entry.harness].factory is cls
        assert callable(cls._get_state) and callable(cls._from_state)


def test_io_imports_no_estimator():
    """A fresh interpreter: importing tpdmp.io loads none of the estimator modules; loading a
    file imports only the class it names."""
    code = ("import sys; import tpdmp.io, tpdmp.estimators._state; "
            "est = ['tpdmp.estimators.model', 'tpdmp.baselines.gpr1s', 'tpdmp.baselines.tpgmm', "
            "'tpdmp.baselines.linear2s']; import tpdmp.io as io; "
            "print(sorted(m for m in est if m in sys.modules)); "
            f"io.load({str(FORMAT2 / 'linear2s.npz')!r}); "
            "print(sorted(m for m in est if m in sys.modules))")
    src = "".join((ROOT / "src" / "tpdmp" / "io" / name).read_text() for name in ("__init__.py",
                                                                                "_bags.py"))
    assert "from ..estimators" not in src and "from ..baselines" not in src
    assert "import_module" not in src
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={**os.environ, "PYTHONPATH": str(ROOT / "src")})
    # tpdmp/__init__ imports the model (the public TPDMP); io itself adds no baseline, load
    # imports the one the file names (with its package)
    before, after = out.stdout.split("\n")[:2]
    assert before == "['tpdmp.estimators.model']" and "tpdmp.baselines.linear2s" in after


def test_a_loaded_model_is_frozen_like_a_fitted_one_and_save_reads_one_snapshot(v3_bytes,
                                                                                 tmp_path):
    """A loaded model's fitted arrays are read-only, as after ``fit`` (tpdmp.estimators._shared), so no
    reader can edit a model another thread shares; ``save`` runs on one snapshot."""
    for case, data in v3_bytes.items():
        (tmp_path / "m.npz").write_bytes(data)
        m = tpdmp.load(tmp_path / "m.npz")
        arrays = {k: v for k, v in vars(m).items() if isinstance(v, np.ndarray)}
        assert "positions_" in arrays and len(arrays) > 5, case
        assert not any(a.flags.writeable for a in arrays.values()), case
        with pytest.raises(ValueError, match="read-only"):
            m.positions_[0, 0, 0] = 1.0
    assert estimator_class("TPDMP").save.__reads_one_model__


# -- 2: format-2 files load to the same model ---------------------------------------------------
@pytest.mark.parametrize("case", MF.CASES)
def test_format2_fixtures_load_to_the_model_fit_on_the_same_demos(case, fitted, tmp_path):
    path = FORMAT2 / f"{case}.npz"
    assert _meta(_members(path.read_bytes()))["version"] == 2 and path.stat().st_size < 12_000
    old, fresh = tpdmp.load(path), fitted[case]
    assert type(old) is type(fresh) and old.get_params().keys() == fresh.get_params().keys()
    # the fixtures were written on another machine: the demos (np.sin, whose SIMD code differs
    # by CPU by a few ulp) may differ by ulps of the <= 0.5-sized positions: 1e-15 is 9 ulp(0.5)
    for k in ("positions_", "task_params_", "goals_"):
        np.testing.assert_allclose(getattr(old, k), getattr(fresh, k), rtol=0, atol=1e-15)
    # the fixture was fitted on the machine that wrote it: elsewhere the fit (EM, least squares)
    # may differ by BLAS rounding, amplified by the iterations: 1e-9 of the 0.1-sized motions
    for a, b in zip(_outputs(old), _outputs(fresh), strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)
    # saved again (format 3) and loaded: the same operations on the same arrays, bit-identical
    old.save(tmp_path / "again.npz")
    again = tpdmp.load(tmp_path / "again.npz")
    assert _meta(_members((tmp_path / "again.npz").read_bytes()))["version"] == tpdmp.io.VERSION
    assert _equal(old, again)


@pytest.mark.parametrize("case", MF.CASES)
def test_format3_round_trip_is_bit_identical_and_holds_what_prediction_needs(case, fitted,
                                                                             v3_bytes, tmp_path):
    members = _members(v3_bytes[case])
    meta = _meta(members)
    assert meta["version"] == 3 and set(meta["arrays"]) == {k for k in members
                                                            if not k.startswith("__")}
    needs = {"tpdmp": "fit.forcing_table_", "tpdmp_goal": "fit.goal_table_",
             "linear2s": "fit.coef_", "lwr2s": "fit.local_params_", "gpr2s": "fit.alpha_",
             "gpr1s": "fit.alpha_", "tpgmm": "fit.means_"}
    assert needs[case] in members
    loaded = tpdmp.load(_write(tmp_path / "m.npz", members))
    assert _equal(fitted[case], loaded)


def test_loading_format3_runs_no_fit(v3_bytes, tmp_path, monkeypatch):
    """No EM, no least squares of the weights, no GP conditioning or ML-II."""
    import tpdmp.baselines._twostep as twostep
    import tpdmp.baselines.gpr2s as gpr2s
    import tpdmp.baselines.tpgmm as tpgmm
    import tpdmp.estimators.model as model

    def never(*a, **k):
        raise AssertionError("load must not fit")

    for mod, name in ((model, "fit_daem"), (model, "fit_em"), (twostep, "fit_demo_weights"),
                      (gpr2s.GPPosterior, "fit"), (gpr2s, "fit_gp_hyperparameters"),
                      (tpgmm, "fit_tpgmm_em")):
        monkeypatch.setattr(mod, name, never)
    for case, data in v3_bytes.items():
        (tmp_path / f"{case}.npz").write_bytes(data)
        tpdmp.load(tmp_path / f"{case}.npz")


# -- 3: bounded load: GPR1S with a large positions_ ---------------------------------------------
def _resampled(members, n):
    """``positions_`` resampled to ``n`` samples per demo and ``n_steps_`` to match."""
    X = members["positions_"]
    t0, t1 = np.linspace(0, 1, X.shape[1]), np.linspace(0, 1, n)
    Xn = np.stack([np.column_stack([np.interp(t1, t0, d[:, j]) for j in range(X.shape[2])])
                   for d in X])
    meta = _meta(members)
    meta["fitted"]["n_steps_"] = n
    return dict(members, positions_=Xn, __meta__=np.array(json.dumps(meta)))


def test_format2_gpr1s_with_a_large_positions_is_refused_before_any_gp_work(tmp_path,
                                                                            monkeypatch):
    import tpdmp.baselines.gpr2s as gpr2s
    from tpdmp.estimators._state import MAX_LEGACY_GP_POINTS

    monkeypatch.setattr(gpr2s.GPPosterior, "fit", lambda *a: pytest.fail("conditioned the GP"))
    members = _members((FORMAT2 / "gpr1s.npz").read_bytes())
    n = 4000  # 2 demos: N = 8000 points > MAX_LEGACY_GP_POINTS
    assert 2 * n > MAX_LEGACY_GP_POINTS
    with pytest.raises(ModelFileError, match="conditioned on 8000 points"):
        tpdmp.load(_write(tmp_path / "big.npz", _resampled(members, n)))


def test_format3_gpr1s_with_a_large_positions_loads_in_memory_linear_in_the_file(v3_bytes,
                                                                                 tmp_path,
                                                                                 monkeypatch):
    """8000 training points: the N x N kernel would be 512 MB; the load allocates a few MB and
    never builds an array with two axes of length N."""
    import tpdmp.baselines.gpr1s as gpr1s
    import tpdmp.baselines.gpr2s as gpr2s

    members = _resampled(_members(v3_bytes["gpr1s"]), 4000)
    N = 2 * 4000
    # demos at rest at 0 and goals 0: every GP target is 0, so alpha = 0 is the exact posterior
    members["positions_"] = np.zeros_like(members["positions_"])
    members["goals_"] = np.zeros_like(members["goals_"])
    members["fit.alpha_"] = np.zeros((members["fit.alpha_"].shape[0], N))
    path = _write(tmp_path / "big.npz", _signed(members))
    shapes = []
    real_cdist = gpr1s.cdist

    def cdist(a, b):
        shapes.append((a.shape[0], b.shape[0]))
        return real_cdist(a, b)

    monkeypatch.setattr(gpr1s, "cdist", cdist)
    monkeypatch.setattr(gpr2s, "cdist", cdist)
    monkeypatch.setattr(gpr2s.GPPosterior, "fit", lambda *a: pytest.fail("conditioned the GP"))
    tracemalloc.start()
    try:
        m = tpdmp.load(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert m.gps_[0].X.shape == (N, 2) and shapes and all(min(s) <= 64 for s in shapes)
    file_arrays = sum(v.nbytes for v in members.values())
    # linear in the file (the row check builds 64 x N blocks), a tenth of one N x N kernel
    assert peak < 100 * file_arrays < 0.1 * 8 * N * N


# -- 4: corrupted values ------------------------------------------------------------------------
@pytest.mark.parametrize("member, factor", [("fit.forcing_table_", 1e300),
                                            ("positions_", 1e10)])
@pytest.mark.parametrize("version", [2, 3])
def test_scaled_tpdmp_values_are_model_file_errors(member, factor, version, v3_bytes, tmp_path):
    """The defects of issue 17: forcing_table_ x 1e300 loaded (generate peaked at 2.5e299),
    positions_ x 1e10 loaded with a reproduction error of 5e9."""
    data = (FORMAT2 / "tpdmp.npz").read_bytes() if version == 2 else v3_bytes["tpdmp"]
    members = _members(data)
    members[member] = members[member] * factor
    with pytest.raises(ModelFileError, match="digest" if version == 3 else "does not match"):
        tpdmp.load(_write(tmp_path / "m.npz", members))
    if version == 3:  # re-signed (an edit with intent): the bounds refuse it
        with pytest.raises(ModelFileError, match="does not match the saved demonstrations"):
            tpdmp.load(_write(tmp_path / "m.npz", _signed(members)))


def test_fitted_blend_weights_and_terminal_flag_are_checked_against_the_demos(tmp_path):
    """``extrapolation_weight_`` (the leave-one-demo-out blend of ``extrapolation='auto'``)
    and ``terminal_correction_`` are fitted values derived from the demonstrations: edited
    (re-signed, or in a format-2 file without a digest) they are a ModelFileError. Loaded on
    main, the format-2 edits loaded silently (x 0 of the weights moved motions by 0.14)."""
    from tpdmp.datasets.obstacle import obstacle_demos

    T = [0.09, 0.12, 0.16, 0.2]
    model = tpdmp.TPDMP(n_components=3, n_input_components=4, betas=[1.0],
                        extrapolation="auto").fit(obstacle_demos("shape", T, n_steps=40),
                                                  np.array(T)[:, None])
    lam = model.extrapolation_weight_
    assert 0 < lam.min() < 1  # a blend the leave-one-out errors decided, not the fallback 1
    model.save(tmp_path / "auto.npz")
    assert np.array_equal(tpdmp.load(tmp_path / "auto.npz").extrapolation_weight_, lam)
    members = _members((tmp_path / "auto.npz").read_bytes())
    members["fit.extrapolation_weight_"] = np.minimum(lam + 0.01, 1.0)
    with pytest.raises(ModelFileError, match="extrapolation_weight_ does not match"):
        tpdmp.load(_write(tmp_path / "m.npz", _signed(members)))
    for case in ("tpdmp", "tpdmp_goal"):  # format 2: the parameter 1.0 decides the weights
        members = _members((FORMAT2 / f"{case}.npz").read_bytes())
        members["fit.extrapolation_weight_"] = members["fit.extrapolation_weight_"] * 0
        with pytest.raises(ModelFileError, match="extrapolation_weight_ does not match"):
            tpdmp.load(_write(tmp_path / "m.npz", members))
        members = _members((FORMAT2 / f"{case}.npz").read_bytes())
        meta = _meta(members)
        meta["fitted"]["terminal_correction_"] = not meta["fitted"]["terminal_correction_"]
        members["__meta__"] = np.array(json.dumps(meta))
        with pytest.raises(ModelFileError, match="terminal_correction_ = .* does not match"):
            tpdmp.load(_write(tmp_path / "m.npz", members))


def test_format2_members_of_a_dtype_tpdmp_never_wrote_are_refused(tmp_path):
    """Format 2 was written as float64 / int64 only; a float32 copy of a fitted table (6e-8
    relative rounding, within the bounds check's tolerance) loaded silently before."""
    members = _members((FORMAT2 / "tpdmp.npz").read_bytes())
    members["fit.forcing_table_"] = members["fit.forcing_table_"].astype(np.float32)
    with pytest.raises(ModelFileError, match="has dtype <f4; tpdmp writes only"):
        tpdmp.load(_write(tmp_path / "m.npz", members))


#: members that prediction does not read: a change there loads and generates the same motions
#: (the embedded per-demo GMMs, the IDGMM and TP-GMM's EM trace are kept for inspection)
NOT_FOR_PREDICTION = ("init.", "idgmm.", "fit.log_likelihood_")


@pytest.mark.parametrize("case", MF.CASES)
def test_every_fitted_array_scaled_is_refused_or_does_not_matter(case, v3_bytes, fitted,
                                                                 tmp_path):
    """Each fitted array x 1e10, x 1e300 and x -1, behind a valid digest: a ModelFileError, or
    a member prediction never reads (and the motions are the same). The demonstrations
    themselves are not fitted values: edited consistently they are another valid model (e.g.
    LWR2S and the GPs are invariant to T -> -T); only the digest detects that."""
    members = _members(v3_bytes[case])
    for name in [k for k in members if not k.startswith("__") and k not in DATA]:
        if members[name].dtype.kind != "f" or not np.any(members[name]):
            continue
        for factor in (1e10, 1e300, -1.0):
            changed = dict(members, **{name: members[name] * factor})
            path = _write(tmp_path / "m.npz", _signed(changed))
            try:
                loaded = tpdmp.load(path)
            except ModelFileError:
                continue
            if name.startswith(NOT_FOR_PREDICTION):
                assert _equal(fitted[case], loaded), (name, factor)
                continue
            # else a value this model's prediction depends on only below rounding: with two
            # demos the linear prior is exact and the mixture models a zero residual, so
            # (e.g.) mix.means x -1 moves the motions by ~1e-16 of their 0.1 size
            for a, b in zip(_outputs(fitted[case]), _outputs(loaded), strict=True):
                np.testing.assert_allclose(a, b, rtol=0, atol=1e-14, err_msg=f"{name} x {factor}")
            assert case.startswith("tpdmp") and name.startswith("mix."), (name, factor)


# -- 5: stale temporary files of an interrupted save --------------------------------------------
def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_a_save_killed_midway_leaves_a_temp_file_the_next_save_removes(fitted, tmp_path):
    model = fitted["linear2s"]
    target = tmp_path / "m.npz"
    code = ("import os, signal, sys; sys.path.insert(0, sys.argv[1]); import tpdmp.io as io\n"
            "def write(fh):\n    fh.write(b'half a model'); fh.flush(); "
            "os.kill(os.getpid(), signal.SIGKILL)\n"
            "io.atomic_write(sys.argv[2], write)\n")
    p = subprocess.run([sys.executable, "-c", code, str(ROOT / "src"), str(target)])
    assert p.returncode == -signal.SIGKILL
    left = [f for f in os.listdir(tmp_path) if f != "m.npz"]
    assert len(left) == 1 and left[0].startswith(".m.npz.tpdmp-") and not target.exists()
    model.save(target)  # too fresh (a slow save of another process looks the same): kept
    assert left[0] in os.listdir(tmp_path)
    old = time.time() - 2 * tpdmp.io.STALE_TEMP_AGE
    os.utime(tmp_path / left[0], (old, old))
    model.save(tmp_path / "other.npz")  # any save to the folder
    assert sorted(os.listdir(tmp_path)) == ["m.npz", "other.npz"]
    assert _equal(model, tpdmp.load(target))


def test_only_our_stale_temp_files_are_removed(fitted, tmp_path):
    dead, old = _dead_pid(), time.time() - 3600
    ours = f".m.npz.tpdmp-{dead}-abc_123.tmp"
    keep = [f".m.npz.tpdmp-{os.getpid()}-running.tmp",  # a save in progress (this process)
            ".m.npz.k2jd8x.tmp",  # the old name pattern: cannot tell whose it is
            "notes.tmp", f"m.npz.tpdmp-{dead}-x.tmp", f".m.npz.tpdmp-{dead}-x.tmp.bak",
            f".link.tpdmp-{dead}-x.tmp"]
    for name in [ours] + keep[:-1]:
        (tmp_path / name).write_bytes(b"data")
        os.utime(tmp_path / name, (old, old))
    (tmp_path / "target").write_bytes(b"a user's file")
    os.symlink(tmp_path / "target", tmp_path / keep[-1])
    fitted["linear2s"].save(tmp_path / "m.npz")
    assert sorted(os.listdir(tmp_path)) == sorted(keep + ["m.npz", "target"])
    assert (tmp_path / "target").read_bytes() == b"a user's file"


# -- 6: loader fuzz -----------------------------------------------------------------------------
def _references(files, tmp_path):
    refs = {}
    for case, data in files.items():
        (tmp_path / "ref.npz").write_bytes(data)
        refs[case] = MF.outputs(tpdmp.load(tmp_path / "ref.npz"))
    return refs


def test_loader_fuzz_1000_mutated_format3_files(v3_bytes, tmp_path):
    """1050 seeded mutations (benchmarks/model_files.py: bit flips, truncation, array scaling,
    shape and dtype changes, missing members, metadata edits) of the seven small model files:
    only ModelFileError, no load longer than 10 s, and a file that loads gives the original
    motions bit for bit (every value is covered by the digest)."""
    out = MF.fuzz(v3_bytes, _references(v3_bytes, tmp_path), 1050, 20261222, tmp_path)
    assert out["raw"] == out["hang"] == out["value_error"] == 0, out["failures"]
    assert out["loaded_changed"] == 0, out["changed"]
    assert out["model_file_error"] + out["loaded_same"] == 1050
    # what loads: zip fields no reader checks (a flipped bit in a timestamp), a metadata value
    # replaced by the same value; every kind of mutation was tried and refused at least once
    assert out["model_file_error"] > 1000 and set(out["kinds"]) == set(MF.KINDS)
    assert all(c.get("model_file_error", 0) > 0 for c in out["kinds"].values())


def test_loader_fuzz_of_format2_files(tmp_path):
    """700 mutations of the format-2 fixtures (no digest): no raw exception, no hang; a mutated
    fitted value that loads changes the motions at most within the bounds check's tolerance
    (``check_close``: 1e-6 of the quantity), e.g. x (1 + 1e-12)."""
    files = {case: (FORMAT2 / f"{case}.npz").read_bytes() for case in MF.CASES}
    out = MF.fuzz(files, _references(files, tmp_path), 700, 17, tmp_path)
    assert out["raw"] == out["hang"] == out["value_error"] == 0, out["failures"]
    # the saved demonstrations and hyper-parameters are the whole state of a format-2 baseline,
    # which load re-fits: edited, they make another valid model (only a digest would tell)
    size = 0.5  # the motions span [0, 0.5]
    for case, what, change in MF.by_part(out["changed"])["a fitted array"]:
        assert change <= 1e-6 * size, (case, what, change)


def test_a_mutated_manifest_or_a_missing_digest_is_refused(v3_bytes, tmp_path):
    members = _members(v3_bytes["tpdmp"])
    del members["__digest__"]
    with pytest.raises(ModelFileError, match="digest"):
        tpdmp.load(_write(tmp_path / "m.npz", members))
    members = _signed(_members(v3_bytes["tpdmp"]))
    meta = _meta(members)
    meta["arrays"]["positions_"][1] = [10**9, 10**9]
    members["__meta__"] = np.array(json.dumps(meta))
    with pytest.raises(ModelFileError, match="budget"):
        tpdmp.load(_write(tmp_path / "m.npz", members))
    meta["version"] = 2  # a format-2 file has no manifest
    members["__meta__"] = np.array(json.dumps(meta))
    with pytest.raises(ModelFileError, match="manifest"):
        tpdmp.load(_write(tmp_path / "m.npz", members))
    with zipfile.ZipFile(tmp_path / "m.npz") as zf:  # the members the manifest lists only
        assert "__digest__.npy" in zf.namelist()
