"""The scripts in benchmarks/ run with their directory first on ``sys.path``, so a script named
like a module that a library imports shadows it for the whole run: ``benchmarks/coverage.py``
shadowed the ``coverage`` package that numba imports if present, and every benchmark script
failed at ``import tpdmp`` (renamed ``band_coverage.py``)."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


def test_no_benchmark_script_is_named_like_an_installed_module():
    clashes = []
    for p in sorted(BENCH.glob("*.py")):
        spec = importlib.util.find_spec(p.stem)
        if spec is not None and Path(spec.origin or "").resolve().parent != BENCH:
            clashes.append(p.name)
    assert not clashes, f"benchmarks/ scripts named like installed modules: {clashes}"


def test_the_libraries_import_with_the_benchmarks_directory_first_on_the_path():
    """What a benchmark script's imports see: numba's optional imports (``coverage``) and the
    extras, with benchmarks/ as ``sys.path[0]``."""
    pytest.importorskip("numba")
    code = ("import sys; sys.path.insert(0, sys.argv[1]); import numba.core.lowering; "
            "import tpdmp, tpdmp.estimators.model, tpdmp.baselines, scipy.optimize")
    run = subprocess.run([sys.executable, "-c", code, str(BENCH)], capture_output=True,
                         text=True, timeout=300, cwd=BENCH)
    assert run.returncode == 0, run.stderr[-2000:]


def test_band_coverage_curve_at_2_sd_is_the_tables_coverage(monkeypatch):
    """benchmarks/band_coverage.py imports (its module-level names resolve) and its coverage
    curve at the 2 sd level (tpdmp.estimators.uncertainty.observed_coverage at erf(sqrt 2)) counts the same
    entries as its +-2 sd coverage tables, with the same rounding pin, for any kappa. Synthetic
    band parts on a family's evaluation grid (seeded); entries pinned to 0 test the pin."""
    monkeypatch.syspath_prepend(str(BENCH))
    spec = importlib.util.spec_from_file_location("_band_coverage", BENCH / "band_coverage.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    import numpy as np

    from tpdmp.datasets.families import get_family

    f = get_family("via3d")
    rng = np.random.default_rng(5)
    shape = (len(f.eval_task), len(f.truth_times) - 1, len(f.dof_ranges))
    parts = {"err": np.abs(rng.normal(0.0, 1e-3, shape)), "loo2": rng.uniform(0, 4e-6, shape),
             "rest2": rng.uniform(0, 1e-7, shape)}
    parts["err"][:, -5:] = 1e-16  # pinned: counted as covered by the pin only
    parts["loo2"][:, -5:] = parts["rest2"][:, -5:] = 0.0
    for kappa in (0.5, 1.0):
        got = mod.curve(parts, f, kappa)
        sc = mod.scores(parts, f, kappa)
        for kind in ("in", "out"):
            assert len(got[kind]) == len(mod.COVERAGE_LEVELS)
            assert got[kind][4] == sc[f"coverage_{kind}"]
            assert np.all(np.diff(got[kind]) >= 0)  # wider bands hold at least as much
