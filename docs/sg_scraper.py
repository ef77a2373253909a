"""sphinx-gallery image scraper for the bare :class:`matplotlib.figure.Figure` objects of tpdmp.

:mod:`tpdmp.plot` builds figures without ``pyplot``, so the default scraper (which asks
``pyplot`` for its figures) does not see them. This one takes every ``Figure`` that a code block
left in the example's namespace (as a variable, or inside a list, tuple or dict) and that has not
been shown yet, in the order they appear.
"""

from __future__ import annotations

from pathlib import PurePosixPath
from typing import Any

#: figures already shown, per example (kept alive so that their ids stay unique)
_SEEN: dict[str, dict[int, Any]] = {}


def _figures(namespace: dict[str, Any]) -> list[Any]:
    from matplotlib.figure import Figure

    out = []
    for value in namespace.values():
        items = value.values() if isinstance(value, dict) else (
            value if isinstance(value, (list, tuple)) else [value])
        out.extend(v for v in items if isinstance(v, Figure))
    return out


def scrape(block: Any, block_vars: dict[str, Any], gallery_conf: dict[str, Any], **kwargs: Any) -> str:
    """Save the new figures of this block and return their reST (sphinx-gallery scraper API)."""
    from sphinx_gallery.scrapers import figure_rst

    seen = _SEEN.setdefault(str(block_vars.get("src_file")), {})
    paths = []
    for fig, path in zip(
        [f for f in _figures(block_vars["example_globals"]) if id(f) not in seen],
        block_vars["image_path_iterator"], strict=False,
    ):
        seen[id(fig)] = fig
        fig.savefig(str(path), dpi=80)
        paths.append(PurePosixPath(path))
    if not paths:
        return ""
    return figure_rst(paths, gallery_conf["src_dir"])
