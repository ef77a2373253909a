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
            "import tpdmp, tpdmp.model, tpdmp.baselines, scipy.optimize")
    run = subprocess.run([sys.executable, "-c", code, str(BENCH)], capture_output=True,
                         text=True, timeout=300, cwd=BENCH)
    assert run.returncode == 0, run.stderr[-2000:]
