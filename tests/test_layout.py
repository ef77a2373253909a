"""The size rule of issue 16 for the package's code: no function in ``src/tpdmp`` is longer than
:data:`MAX_LINES` lines, outside the compiled kernels of ``_daem_numba.py`` (numba compiles one
function per loop nest; splitting them costs calls in the innermost loops)."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "tpdmp"
MAX_LINES = 120
#: modules of compiled kernels, exempt from the rule
COMPILED = {"_daem_numba.py"}


def long_functions(source: str, limit: int = MAX_LINES) -> list[tuple[str, int]]:
    """``(name, lines)`` of every function (nested ones included) longer than ``limit`` lines,
    decorators excluded."""
    return [(node.name, node.end_lineno - node.lineno + 1)
            for node in ast.walk(ast.parse(source))
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            and node.end_lineno - node.lineno + 1 > limit]


def test_the_length_check_finds_a_long_nested_function():
    body = "".join(f"        x{i} = {i}\n" for i in range(MAX_LINES - 1))
    source = f"def outer():\n    def inner():\n{body}    return inner\n"
    # inner: its def line and MAX_LINES - 1 body lines; outer: two lines more
    assert long_functions(source) == [("outer", MAX_LINES + 2)]
    assert long_functions(source, MAX_LINES - 1) == [("outer", MAX_LINES + 2),
                                                      ("inner", MAX_LINES)]


def test_no_function_in_src_is_longer_than_the_limit():
    files = sorted(SRC.rglob("*.py"))
    assert len(files) > 40 and SRC / "cli" / "_user.py" in files  # the scan sees the package
    bad = [f"{p.relative_to(SRC)}: {name} ({n} lines)"
           for p in files if p.name not in COMPILED
           for name, n in long_functions(p.read_text(encoding="utf-8"))]
    assert not bad, f"functions longer than {MAX_LINES} lines:\n" + "\n".join(bad)


# ---- the layers of issue 16 (item 6): the ast import graph of src/tpdmp -------------------------

#: subpackage (or top-level module) -> layer; a module may import its own layer and those below.
#: ``tpdmp/__init__`` (the package's face: re-exports and the old-name aliases) is not in a layer.
LAYERS = {
    "core": 0,         # the math: dmp, gmm, mixture, DAEM kernels, numerics, checks, the registry
    "forcing": 1,      # the forcing term of TPDMP, its GMR kernels, prior and correction tables
    "io": 2,           # files: framing, checks, atomic writes, demo readers, bags
    "estimators": 3,   # BaseTaskDMP, TPDMP, PoseDMP, uncertainty, shared services
    "baselines": 3,
    "sim": 4,          # the MuJoCo worlds and the datasets of the paper's tasks: peers, they
    "datasets": 4,     # read each other's constants
    "plot": 5,
    "experiments": 6,
    "cli": 7,
}
#: the imports from a lower layer up, (importing module, imported subpackage) -> why. Both are
#: the registry's on-demand import of the class a model file or ``--method`` names, by its dotted
#: path (string constants, seen by :func:`import_graph`): it is why io, the CLI and the harness
#: share one table without io importing an estimator.
UPWARD = {
    ("tpdmp.core._registry", "estimators"): "the registry imports TPDMP / PoseDMP when asked for",
    ("tpdmp.core._registry", "baselines"): "the registry imports a baseline when asked for",
}
#: ``'tpdmp.a.b'`` or ``'tpdmp.a.b:Name'`` as a whole string constant: a module imported by name
DOTTED = re.compile(r"tpdmp(?:\.\w+)+(?::\w+)?")


def module_name(path: Path, root: Path = SRC) -> str:
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    """ids of the nodes inside ``if TYPE_CHECKING:`` blocks (imports that never run)."""
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skip |= {id(n) for stmt in node.body for n in ast.walk(stmt)}
    return skip


def import_graph(sources: dict[str, str], packages: set[str]) -> set[tuple[str, str, str]]:
    """``(importer, imported, kind)`` for every import of a tpdmp module by a tpdmp module.

    Parameters
    ----------
    sources : dict
        Module name (``'tpdmp.core.dmp'``) -> its source.
    packages : set of str
        The names in ``sources`` that are packages (their ``__init__``), for relative imports.

    Imports inside functions count (they run when called); those under ``if TYPE_CHECKING:``
    do not. ``kind`` is ``'static'`` for an import statement, ``'dynamic'`` for a string constant
    that names a module of ``sources`` (``importlib.import_module`` of a registry path).
    """
    edges = set()

    def target(name: str) -> str | None:
        while name and name not in sources:  # 'tpdmp.core.gmm.GMM' -> 'tpdmp.core.gmm'
            name = name.rpartition(".")[0]
        return name or None

    for mod, text in sources.items():
        tree = ast.parse(text)
        skip = _type_checking_nodes(tree)
        pkg = mod if mod in packages else mod.rpartition(".")[0]
        for node in ast.walk(tree):
            if id(node) in skip:
                continue
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                    base = ".".join(up + ([node.module] if node.module else []))
                names = [f"{base}.{a.name}" if f"{base}.{a.name}" in sources else base
                         for a in node.names]
            elif (isinstance(node, ast.Constant) and isinstance(node.value, str)
                  and DOTTED.fullmatch(node.value)):
                t = node.value.split(":")[0]
                if t in sources:
                    edges.add((mod, t, "dynamic"))
                continue
            for name in names:
                t = target(name) if name.startswith("tpdmp") else None
                if t is not None and t != mod:
                    edges.add((mod, t, "static"))
    return edges


def layer_of(mod: str) -> str | None:
    """``'tpdmp.core.gmm'`` -> ``'core'``; None for ``tpdmp`` itself."""
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 else None


def layering_violations(sources: dict[str, str], packages: set[str]) -> list[str]:
    """Every import that breaks the layers; empty for a clean tree."""
    edges = import_graph(sources, packages)
    bad = [f"{m} is in no layer" for m in sources if m != "tpdmp" and layer_of(m) not in LAYERS]
    upward = set()
    for a, b, kind in sorted(edges):
        la, lb = layer_of(a), layer_of(b)
        if la is None or lb is None or la not in LAYERS or lb not in LAYERS:
            continue
        if lb == "tpdmp":
            continue
        if la == "core" and lb != "core" and (a, lb) not in UPWARD:
            bad.append(f"core imports above core: {a} -> {b} ({kind})")
        elif la == "forcing" and lb not in ("core", "forcing"):
            bad.append(f"forcing imports beyond core: {a} -> {b} ({kind})")
        elif la == "io" and lb in ("estimators", "baselines"):
            bad.append(f"io imports an estimator: {a} -> {b} ({kind})")
        elif LAYERS[lb] > LAYERS[la] and (a, lb) not in UPWARD:
            bad.append(f"upward import not listed in UPWARD: {a} -> {b} ({kind})")
        if LAYERS[lb] > LAYERS[la]:
            upward.add((a, lb))
    if len(UPWARD) > 2:
        bad.append(f"more than two upward imports allowed: {sorted(UPWARD)}")
    bad += [f"listed upward import no longer exists: {u}" for u in sorted(set(UPWARD) - upward)]
    # no cycle through io in the static graph between subpackages
    static = {(layer_of(a), layer_of(b)) for a, b, kind in edges
              if kind == "static" and layer_of(a) and layer_of(b) and layer_of(a) != layer_of(b)}
    reach = {"io"}
    frontier = ["io"]
    while frontier:
        x = frontier.pop()
        for a, b in static:
            if a == x and b not in reach:
                reach.add(b)
                frontier.append(b)
    bad += [f"import cycle through io: io -> ... -> {a} -> io" for a, b in sorted(static)
            if b == "io" and a in reach]
    return bad


def package_sources() -> tuple[dict[str, str], set[str]]:
    files = sorted(SRC.rglob("*.py"))
    sources = {module_name(p): p.read_text(encoding="utf-8") for p in files}
    return sources, {module_name(p) for p in files if p.name == "__init__.py"}


def test_the_package_keeps_its_layers():
    sources, packages = package_sources()
    assert {"tpdmp.core.dmp", "tpdmp.forcing._term", "tpdmp.io", "tpdmp.estimators.model",
            "tpdmp.cli._main"} <= set(sources)  # the scan sees the tree
    bad = layering_violations(sources, packages)
    assert not bad, "\n".join(bad)


def test_the_import_graph_sees_each_kind_of_import():
    sources, packages = package_sources()
    edges = import_graph(sources, packages)
    # relative, a module named in 'from PKG import module', inside a function, a registry string
    assert ("tpdmp.estimators.model", "tpdmp.forcing._term", "static") in edges
    assert ("tpdmp.estimators.model", "tpdmp.core.dmp", "static") in edges
    assert ("tpdmp.estimators._state", "tpdmp.io", "static") in edges  # inside save()
    assert ("tpdmp.core._registry", "tpdmp.estimators.model", "dynamic") in edges
    # under TYPE_CHECKING: never runs, not an edge
    assert not any(a == "tpdmp.plot" and b.startswith("tpdmp.experiments") for a, b, _ in edges)


@pytest.mark.parametrize("module, line, message", [
    ("tpdmp.core.dmp", "from ..estimators.model import TPDMP\n", "core imports above core"),
    ("tpdmp.core.gmm", "def f():\n    import tpdmp.estimators.base\n", "core imports above core"),
    ("tpdmp.forcing._prior", "from ..io import load\n", "forcing imports beyond core"),
    ("tpdmp.io", "from ..baselines import GPR1S\n", "io imports an estimator"),
    ("tpdmp.io._bags", "X = 'tpdmp.estimators.model:TPDMP'\n", "io imports an estimator"),
    ("tpdmp.estimators.base", "from .. import plot\n", "upward import not listed"),
    ("tpdmp.core._registry", "from .. import plot\n", "core imports above core"),
])
def test_the_layering_check_catches_a_new_upward_import(module, line, message):
    sources, packages = package_sources()
    sources[module] += line
    bad = layering_violations(sources, packages)
    assert any(message in b and module in b for b in bad), bad


def test_the_layering_check_catches_a_cycle_through_io():
    sources, packages = package_sources()
    # a (not upward) cli import of io is fine; io importing the cli closes a cycle
    sources["tpdmp.io"] += "from ..core import dmp\n"
    assert not layering_violations(sources, packages)
    sources["tpdmp.io"] += "def f():\n    from ..cli import main\n"
    bad = layering_violations(sources, packages)
    assert any("cycle through io" in b for b in bad), bad


#: old dotted name -> new one, for every public module that moved (README, docs, examples use them)
MOVED_PUBLIC = {
    "tpdmp.dmp": "tpdmp.core.dmp", "tpdmp.gmm": "tpdmp.core.gmm",
    "tpdmp.mixture": "tpdmp.core.mixture", "tpdmp.validation": "tpdmp.core.validation",
    "tpdmp.base": "tpdmp.estimators.base", "tpdmp.model": "tpdmp.estimators.model",
    "tpdmp.pose": "tpdmp.estimators.pose", "tpdmp.uncertainty": "tpdmp.estimators.uncertainty",
}


@pytest.mark.parametrize("old, new", sorted(MOVED_PUBLIC.items()))
def test_an_old_module_name_is_the_new_module(old, new):
    import importlib

    import tpdmp

    assert importlib.import_module(old) is importlib.import_module(new)
    assert tpdmp.OLD_NAMES[old.split(".")[1]] is importlib.import_module(new)


def test_old_names_import_in_a_fresh_interpreter():
    """``import tpdmp.gmm`` / ``from tpdmp.gmm import GMM`` as the first import of tpdmp (the
    alias must exist before the import system looks for a file ``tpdmp/gmm.py``)."""
    import os
    import subprocess
    import sys

    code = ("import tpdmp.gmm, tpdmp.uncertainty\n"
            "from tpdmp.gmm import GMM, fit_em, gmr\n"
            "from tpdmp.mixture import sharpen_task\n"
            "from tpdmp.pose import PoseDMP\n"
            "from tpdmp.model import TPDMP\n"
            "import tpdmp.core.gmm as g, tpdmp.estimators.pose as p\n"
            "assert GMM is g.GMM and tpdmp.gmm is g and PoseDMP is p.PoseDMP\n"
            "assert TPDMP is tpdmp.TPDMP and TPDMP.__module__ == 'tpdmp.estimators.model'\n"
            "import tpdmp.io, tpdmp.cli\n"
            "assert tpdmp.io.read_demos.__module__ == 'tpdmp.io' and callable(tpdmp.cli.main)\n"
            "print('ok')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={**os.environ, "PYTHONPATH": str(SRC.parent)})
    assert out.returncode == 0 and out.stdout == "ok\n", out.stderr


#: Every function of ``src/tpdmp`` whose name starts with ``gmr`` (``module.function``, module by
#: its file's stem), and what it is: issue 16 counts the GMR evaluators, so a new one is noticed
#: here. Each evaluator equals ``gmm.gmr`` to rounding (tests/test_fastpaths.py) and is kept
#: apart from it by the bits of the outputs that use it (its docstring says which).
#:   public GMR functions, before (2026-12-24): 9 -- gmm.gmr, _predict.gmr_linear,
#:   gmr_linear_var, gmr_points, gmr_quadratic_list, gmr_quadratic_sum, gmr_fixed, gmr_1d,
#:   gmr_1d_mean; after: 6 -- gmr_linear_var is gmr_linear(return_var=True) (it was the same
#:   kernel: the same bits), gmr_1d / gmr_1d_mean are gmr_fixed's private mean and variance
#:   kernels (two, because their means differ by rounding: gmr_fixed's docstring).
#:   evaluators, one per evaluation mode: 5 (below; gmr_quadratic_list is gmr_points' kernel).
#:   NumPy kernels (float operations of their own): 6 before and after (gmm._gmr_rows,
#:   _gmr_linear_rows, gmr_quadratic_list, gmr_quadratic_sum, _gmr_1d_mean, _gmr_1d_var), plus
#:   the compiled twins and two inline copies of gmr_quadratic_list's operations for speed
#:   (forcing._term._point_forcing, _goal_rows; the same bits, tests/test_fastpaths.py).
#:   Compiled twins (numba backend): _daem_numba.gmr_rows, gmr_components and point_forcing
#:   (the step's forcing term; equal to _point_forcing within a derived rounding bound,
#:   tests/test_fastpaths.py), not named gmr*, hence not in the scan.
GMR_FUNCTIONS = {
    # evaluators
    "gmm.gmr": "evaluator: generic (any split, covariance); GMM.predict, TPGMM, per-demo fits",
    "_predict.gmr_linear": "evaluator: per-sample T, arrays; with return_var the variance",
    "_predict.gmr_fixed": "evaluator: one fixed T through the conditional GMM (Sect. 4.3)",
    "_predict.gmr_points": "evaluator: a few points in Python floats (step's goal)",
    "_predict.gmr_quadratic_sum": "evaluator: grid sum at one T (the terminal correction)",
    # their kernels and compiled twins
    "_predict.gmr_quadratic_list": "kernel of gmr_points (constant shift)",
    "gmm._gmr_rows": "kernel of gmm.gmr (one chunk of rows)",
    "gmm._gmr_compiled": "gmm.gmr by its compiled twin",
    "_daem_numba.gmr_rows": "compiled twin of gmm.gmr",
    "_daem_numba.gmr_components": "compiled twin of gmm.condition",
    "_predict._gmr_linear_chunks": "kernel of gmr_linear (chunks of rows)",
    "_predict._gmr_linear_rows": "kernel of gmr_linear (one chunk)",
    "_predict._gmr_1d_mean": "mean kernel of gmr_fixed (skips negligible components)",
    "_predict._gmr_1d_var": "variance kernel of gmr_fixed (every component)",
    # not GMR evaluators
    "tpgmm._gmr": "calls gmm.gmr",
    "uncertainty._gmr_sd": "propagates predict_forcing's variance",
    "striking._gmr1s_name": "a method's name",
}
#: of those, the evaluators: one per evaluation mode (generic, per-sample T, fixed T, points,
#: grid sum at one T)
N_EVALUATORS = 5


def gmr_functions(root: Path) -> set[str]:
    """``module.function`` of every function (methods and nested ones included) under ``root``
    whose name starts with ``gmr`` (after leading underscores)."""
    return {f"{p.stem}.{node.name}"
            for p in sorted(root.rglob("*.py"))
            for node in ast.walk(ast.parse(p.read_text(encoding="utf-8")))
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            and node.name.lstrip("_").startswith("gmr")}


def test_the_gmr_scan_finds_methods_and_private_functions(tmp_path):
    (tmp_path / "m.py").write_text("def gmr(): pass\nclass A:\n    def _gmr_x(self): pass\n"
                                   "def gram(): pass\n", encoding="utf-8")
    assert gmr_functions(tmp_path) == {"m.gmr", "m._gmr_x"}


def test_the_gmr_evaluators_are_counted():
    """A GMR function added to (or removed from) src must be entered in GMR_FUNCTIONS, with why
    an existing evaluator does not serve (issue 16: one production evaluator per mode)."""
    found = gmr_functions(SRC)
    assert found == set(GMR_FUNCTIONS), (
        f"new: {sorted(found - set(GMR_FUNCTIONS))}, gone: {sorted(set(GMR_FUNCTIONS) - found)}")
    assert sum(v.startswith("evaluator") for v in GMR_FUNCTIONS.values()) == N_EVALUATORS


#: issue 16: the class ``TPDMP`` is its parameters and the fit pipeline, at most this many lines
MAX_TPDMP_LINES = 400


def test_the_tpdmp_class_stays_within_its_size():
    tree = ast.parse((SRC / "estimators" / "model.py").read_text(encoding="utf-8"))
    (cls,) = [n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == "TPDMP"]
    n = cls.end_lineno - cls.lineno + 1
    assert 300 < n <= MAX_TPDMP_LINES, f"TPDMP is {n} lines (limit {MAX_TPDMP_LINES})"


# -- scripts outside the package import names that exist ---------------------------------------

SCRIPT_DIRS = ("benchmarks", "examples")


def _tpdmp_imports(source: str) -> list[tuple[str, str | None]]:
    """Every ``import tpdmp...`` / ``from tpdmp... import name`` of a script, nested ones too:
    pairs ``(module, name)``, ``name`` None for a plain import."""
    out: list[tuple[str, str | None]] = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module and (
                node.module == "tpdmp" or node.module.startswith("tpdmp.")):
            out.extend((node.module, alias.name) for alias in node.names)
        elif isinstance(node, ast.Import):
            out.extend((alias.name, None) for alias in node.names
                       if alias.name == "tpdmp" or alias.name.startswith("tpdmp."))
    return out


def _unresolved(pairs: list[tuple[str, str | None]]) -> list[str]:
    import importlib

    bad = []
    for module, name in pairs:
        try:
            mod = importlib.import_module(module)
        except ImportError:
            bad.append(module)
            continue
        if name is not None and not hasattr(mod, name):
            try:
                importlib.import_module(f"{module}.{name}")
            except ImportError:
                bad.append(f"{module}.{name}")
    return bad


def test_the_script_import_check_finds_a_moved_module():
    # the layout moved tpdmp._infer to tpdmp.estimators._infer; benchmarks/task_inference.py
    # kept the old import and failed at start (found in the session after the move)
    pairs = _tpdmp_imports("def f():\n    from tpdmp import _infer, plot\n")
    assert _unresolved(pairs) == ["tpdmp._infer"]
    assert _unresolved(_tpdmp_imports("from tpdmp.estimators import _infer\n")) == []


@pytest.mark.parametrize("folder", SCRIPT_DIRS)
def test_every_script_imports_names_the_package_has(folder):
    root = SRC.parents[1] / folder
    bad = {p.name: b for p in sorted(root.glob("*.py"))
           if (b := _unresolved(_tpdmp_imports(p.read_text())))}
    assert bad == {}


# -- cross references in docstrings point at objects that exist ---------------------------------

XREF = re.compile(r":(?:mod|func|class|data|meth|attr|exc):`~?(tpdmp(?:\.\w+)+)`")


def _dangling(text: str) -> list[str]:
    import importlib

    bad = []
    for ref in XREF.findall(text):
        parts = ref.split(".")
        for i in range(len(parts), 0, -1):  # the longest importable module prefix
            try:
                obj = importlib.import_module(".".join(parts[:i]))
            except ImportError:
                continue
            for name in parts[i:]:
                if hasattr(obj, name):
                    obj = getattr(obj, name)
                elif name in getattr(obj, "__annotations__", {}):  # a field without a default
                    obj = None
                else:
                    bad.append(ref)
                    break
            break
    return bad


def test_the_cross_reference_check_finds_a_moved_name():
    # found after the layout: tpdmp._align (now tpdmp.estimators._align) in pose.py's docstring
    text = ":mod:`tpdmp._align` and :func:`tpdmp.forcing._prior.lerp_rows` and :class:`tpdmp.TPDMP`"
    assert _dangling(text) == ["tpdmp._align"]


def test_every_cross_reference_in_src_and_benchmarks_resolves():
    root = SRC.parents[1]
    files = sorted(SRC.rglob("*.py")) + sorted((root / "benchmarks").glob("*.py"))
    bad = {str(p.relative_to(root)): b for p in files if (b := _dangling(p.read_text()))}
    assert bad == {}
