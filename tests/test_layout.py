"""The size rule of issue 16 for the package's code: no function in ``src/tpdmp`` is longer than
:data:`MAX_LINES` lines, outside the compiled kernels of ``_daem_numba.py`` (numba compiles one
function per loop nest; splitting them costs calls in the innermost loops)."""

from __future__ import annotations

import ast
from pathlib import Path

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
