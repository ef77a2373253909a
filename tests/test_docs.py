"""The docstrings of the API reference are valid reStructuredText after numpydoc.

``make docs`` builds the site with warnings as errors (``-W``), so one malformed docstring in a
documented module fails CI. This test renders every public docstring of the modules and classes
listed in ``docs/api.rst`` through numpydoc, as Sphinx does, and parses the result with docutils
(Sphinx roles and directives stubbed): any warning or error is reported with the object's name.
It takes about a second, so a broken docstring shows up in ``pytest`` before anyone lands it.

It also enforces the developers' guide for the public API: every public function and method of
the public modules has a numpydoc ``Parameters`` section when it takes arguments and a
``Returns`` (or ``Yields``) section when its annotation says it returns something.
"""

from __future__ import annotations

import importlib
import inspect
import io
import re
from pathlib import Path

import pytest

docutils = pytest.importorskip("docutils")
numpydoc = pytest.importorskip("numpydoc.docscrape_sphinx")

from docutils import nodes  # noqa: E402
from docutils.core import publish_doctree  # noqa: E402
from docutils.parsers.rst import Directive, directives, roles  # noqa: E402

API = Path(__file__).resolve().parents[1] / "docs" / "api.rst"
SPHINX_ROLES = ("class", "func", "meth", "mod", "data", "attr", "ref", "doc", "exc", "obj",
                "term", "py:class", "py:func", "py:meth", "py:mod", "py:data", "py:attr")


class _Stub(Directive):
    """Any Sphinx-only directive: accept arguments, options and content, render nothing."""

    has_content = True
    optional_arguments = 10
    final_argument_whitespace = True
    option_spec = None

    def run(self):
        return []


def _setup_docutils() -> None:
    for name in SPHINX_ROLES:
        roles.register_generic_role(name, nodes.literal)
    for name in ("autosummary", "seealso", "versionadded", "versionchanged", "deprecated",
                 "currentmodule", "only", "plot", "index"):
        directives.register_directive(name, _Stub)


def api_entries() -> list[str]:
    """Fully qualified names listed in the autosummary blocks of docs/api.rst."""
    names, current = [], ""
    in_block = False
    for line in API.read_text().splitlines():
        if m := re.match(r"\.\. currentmodule:: (\S+)", line):
            current = m.group(1)
        elif line.startswith(".. autosummary::"):
            in_block = True
        elif in_block and re.match(r"   \S", line) and not line.strip().startswith(":"):
            names.append(f"{current}.{line.strip()}")
        elif in_block and line and not line.startswith(" "):
            in_block = False
    return names


def _resolve(name: str):
    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for attr in parts[i:]:
            obj = getattr(obj, attr)
        return obj
    raise ImportError(name)


def _documented(name: str) -> list[tuple[str, object]]:
    """The object and, for modules and classes, their public members as autodoc shows them."""
    obj = _resolve(name)
    out = [(name, obj)]
    if inspect.ismodule(obj):
        for key, member in vars(obj).items():
            if key.startswith("_") or getattr(member, "__module__", None) != obj.__name__:
                continue
            if inspect.isclass(member) or inspect.isfunction(member):
                out += _documented(f"{name}.{key}")
    elif inspect.isclass(obj):
        for key, member in inspect.getmembers(obj):
            if not key.startswith("_") and (inspect.isfunction(member) or isinstance(member, property)):
                out.append((f"{name}.{key}", member))
    return out


def _problems(text: str) -> list[str]:
    """docutils warnings and errors (level >= 2) of a reST text, one line each."""
    stream = io.StringIO()
    publish_doctree(text, settings_overrides={
        "report_level": 2, "halt_level": 5, "warning_stream": stream})
    return [line for line in stream.getvalue().splitlines()
            if re.search(r"\((WARNING|ERROR|SEVERE)/\d\)", line)]


def test_api_reference_lists_modules_and_classes():
    names = api_entries()
    assert "tpdmp.TPDMP" in names and "tpdmp.plot" in names and "tpdmp.baselines.LWR2S" in names


def test_every_documented_docstring_is_valid_restructuredtext():
    from numpydoc.docscrape_sphinx import get_doc_object

    _setup_docutils()
    bad = []
    seen: set[int] = set()
    for entry in api_entries():
        for name, obj in _documented(entry):
            if id(obj) in seen or not inspect.getdoc(obj):
                continue
            seen.add(id(obj))
            if inspect.ismodule(obj) or isinstance(obj, property):
                text = inspect.getdoc(obj) or ""
            else:
                text = str(get_doc_object(obj, config={"show_class_members": False}))
            bad += [f"{name}: {p}" for p in _problems(text)]
    assert not bad, "docstrings that break `make docs` (-W):\n" + "\n".join(bad)


def test_the_check_finds_what_breaks_the_build():
    from numpydoc.docscrape_sphinx import get_doc_object

    _setup_docutils()

    def broken(x):
        """Stopping rule max(|dphi|, ...) of :func:`tpdmp.core.gmm.fit_em`.

        An unclosed ``literal.

        Parameters
        ----------
        x : float
        """

    def fine(x):
        """Stopping rule ``max(|dphi|, ...)`` of :func:`tpdmp.core.gmm.fit_em`.

        Parameters
        ----------
        x : float
        """

    found = _problems(str(get_doc_object(broken, config={"show_class_members": False})))
    assert any("dphi" in p for p in found) and any("literal" in p for p in found)
    assert _problems(str(get_doc_object(fine, config={"show_class_members": False}))) == []


def test_included_readme_sections_exist():
    """docs/*.md pages include README sections by heading; renaming a heading breaks make docs."""
    docs = API.parent
    found = 0
    for page in docs.glob("*.md"):
        text = page.read_text()
        for m in re.finditer(r"```\{include\} (\S+)\n(.*?)```", text, re.S):
            target = (docs / m.group(1)).read_text()
            for marker in re.findall(r':(?:start-after|end-before): "(.*)"', m.group(2)):
                found += 1
                assert marker in target, f"{page.name}: {marker!r} is not in {m.group(1)}"
    assert found >= 2


def test_gallery_examples_import_what_exists():
    """The gallery runs in ``make docs``; a renamed function fails CI there. Check the imports."""
    import ast

    examples = sorted((API.parents[1] / "examples").glob("plot_*.py"))
    assert len(examples) >= 5
    missing = []
    for path in examples:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("tpdmp"):
                module = importlib.import_module(node.module)
                missing += [f"{path.name}: {node.module}.{a.name}" for a in node.names
                            if not hasattr(module, a.name)]
    assert not missing, missing


def test_readme_quickstart_runs_and_prints_what_it_says(tmp_path, monkeypatch, capsys):
    """The README's quickstart block, as a user copies it: it runs, the motion for the height
    0.22 peaks at ~0.22 (within 1 mm), the demos are reproduced within 1 mm and the task of the
    motion in progress is found."""
    readme = (API.parents[1] / "README.md").read_text()
    section = readme.split("## Quickstart", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    monkeypatch.chdir(tmp_path)  # it saves obstacle.npz in the working directory
    ns: dict = {}
    exec(compile(code, "README.md quickstart", "exec"), ns)  # noqa: S102 - our own README
    first = capsys.readouterr().out.splitlines()[0]
    assert abs(float(first) - 0.22) < 1e-3
    assert ns["model"].reproduction_errors().max() < 1e-3
    assert (tmp_path / "obstacle.npz").exists() and ns["F"].shape == ns["var"].shape == (50, 2)
    # the model's own motion's first 30 % gives its task back (tests/test_infer.py: 1e-7 spreads)
    assert abs(ns["est"].task_params[0] - 0.13) < 1e-7 * (0.1598 - 0.0903)


# -- the developers' guide: every public function documents its arguments and its result ---------
#: Public functions exempt from :func:`test_public_functions_have_parameters_and_returns`.
#: Keep this empty where possible; an entry says why.
RULE_EXEMPT: dict[str, str] = {
    # terminal-correction helpers, being reworked in a parallel change (document them there)
    "tpdmp.core.dmp.terminal_span": "terminal correction, in rework",
    "tpdmp.core.dmp.EndResponse.end_state": "terminal correction, in rework",
}


def _public_modules() -> list:
    """tpdmp's public modules (no ``_`` in the dotted path) and the modules docs/api.rst lists."""
    import pkgutil

    import tpdmp

    names = {"tpdmp"} | {m.name for m in pkgutil.walk_packages(tpdmp.__path__, "tpdmp.")
                         if not any(p.startswith("_") for p in m.name.split(".")[1:])}
    names |= {n for n in api_entries() if inspect.ismodule(_resolve_or_none(n))}
    out = []
    for name in sorted(names):
        try:
            out.append(importlib.import_module(name))
        except ImportError:  # an optional extra that is not installed (CI installs them all)
            continue
    return out


def _resolve_or_none(name: str):
    try:
        return _resolve(name)
    except (ImportError, AttributeError):
        return None


def _public_functions() -> dict[str, object]:
    """Qualified name -> function: public functions and methods defined in the public modules,
    and the functions ``tpdmp`` exports (``__all__``), each once. Properties are left out."""
    import tpdmp

    out: dict[str, object] = {}
    seen: set[int] = set()

    def add(name: str, f: object) -> None:
        if inspect.isfunction(f) and id(f) not in seen:
            seen.add(id(f))
            out[name] = f

    for mod in _public_modules():
        for key, obj in vars(mod).items():
            if key.startswith("_") or getattr(obj, "__module__", None) != mod.__name__:
                continue
            if inspect.isfunction(obj):
                add(f"{mod.__name__}.{key}", obj)
            elif inspect.isclass(obj) and not issubclass(obj, BaseException):
                for k, m in vars(obj).items():
                    if not k.startswith("_"):
                        add(f"{mod.__name__}.{key}.{k}", getattr(m, "__func__", m))
    for key in tpdmp.__all__:
        add(f"tpdmp.{key}", getattr(tpdmp, key))
    return out


def _missing_sections(f) -> list[str]:
    """'Parameters' if ``f`` takes arguments and its docstring has no such section; 'Returns'
    if it returns something (by its annotation) and has neither Returns nor Yields."""
    from numpydoc.docscrape import NumpyDocString

    sig = inspect.signature(f)
    doc = NumpyDocString(inspect.getdoc(f) or "")
    missing = []
    if [p for p in sig.parameters if p not in ("self", "cls")] and not doc["Parameters"]:
        missing.append("Parameters")
    ret = sig.return_annotation
    if ret is inspect.Signature.empty:
        missing.append("a return annotation")
    elif ret not in (None, "None", "NoReturn") and not (doc["Returns"] or doc["Yields"]):
        missing.append("Returns")
    return missing


def test_public_functions_have_parameters_and_returns():
    funcs = _public_functions()
    assert "tpdmp.core.dmp.rollout" in funcs and "tpdmp.core.gmm.GMM.predict" in funcs  # the scan works
    assert "tpdmp.get_backend" in funcs and len(funcs) > 200
    bad = [f"{name}: no {', '.join(m)}" for name, f in funcs.items()
           if name not in RULE_EXEMPT and (m := _missing_sections(f))]
    assert not bad, "public functions without numpydoc sections:\n" + "\n".join(bad)
    stale = [n for n in RULE_EXEMPT if n not in funcs]
    assert not stale, f"RULE_EXEMPT lists names that no longer exist: {stale}"


def test_the_section_check_finds_a_one_line_docstring():
    def one_line(x: float) -> float:
        """Twice ``x``."""
        return 2 * x

    def documented(x: float) -> float:
        """Twice ``x``.

        Parameters
        ----------
        x : float

        Returns
        -------
        float
        """
        return 2 * x

    def no_result(x: float) -> None:
        """Print ``x``.

        Parameters
        ----------
        x : float
        """

    assert _missing_sections(one_line) == ["Parameters", "Returns"]
    assert _missing_sections(documented) == _missing_sections(no_result) == []


# -- the user pages of issue 17: parameter guide, troubleshooting, the class reference -----------
DOCS = API.parent


def test_parameter_guide_and_class_reference_cover_every_tpdmp_parameter():
    """A constructor parameter added without a line in docs/parameters.rst or in the class
    docstring's Parameters section fails here."""
    from numpydoc.docscrape import ClassDoc

    from tpdmp import TPDMP

    params = [p for p in inspect.signature(TPDMP.__init__).parameters if p != "self"]
    guide = (DOCS / "parameters.rst").read_text()
    assert [p for p in params if f"``{p}``" not in guide] == []
    from tpdmp.estimators.model import OPTIONS

    options = guide.split("\nOptions\n=======\n")[1]  # every option in the guide's section
    assert [p for p in OPTIONS if f"``{p}``" not in options] == []
    documented = {n.strip() for p in ClassDoc(TPDMP)["Parameters"] for n in p.name.split(",")}
    assert [p for p in params if p not in documented] == []


def test_troubleshooting_page_has_a_section_per_warning_class():
    import tpdmp.core._warnings as w

    classes = [n for n, c in vars(w).items() if isinstance(c, type) and issubclass(c, Warning)]
    assert classes  # ReproductionWarning, ConvergenceWarning
    page = (DOCS / "troubleshooting.rst").read_text()
    for name in classes:
        # a heading line followed by its underline
        assert re.search(rf"^{name}\n=+\n", page, re.M), name
        section = page.split(f"{name}\n")[1]
        assert "**Cause.**" in section and "**What to do.**" in section, name


def test_user_pages_are_in_the_docs_index():
    index = (DOCS / "index.rst").read_text()
    for page in ("parameters", "troubleshooting", "changelog", "method"):
        assert re.search(rf"^   {page}$", index, re.M), page
        assert (DOCS / f"{page}.rst").exists()
