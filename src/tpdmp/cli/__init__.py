"""The ``tpdmp`` command line (the top layer; the only place in tpdmp that prints).

* :mod:`tpdmp.cli._main` -- :func:`main` (the console script ``tpdmp = tpdmp.cli:main``),
  :func:`build_cli` and ``tpdmp bench`` (the experiments of :mod:`tpdmp.experiments`);
* :mod:`tpdmp.cli._user` -- the user-data verbs: demos, fit, generate, infer, inspect, plot.

``python -m tpdmp.cli`` runs :func:`main` too.
"""

from ._main import build_cli, main

__all__ = ["build_cli", "main"]
