"""Which implementation runs the EM iterations: compiled (numba) or NumPy.

The GMM EM of :func:`tpdmp.gmm.fit_em` and the DAEM iteration of :func:`tpdmp.mixture.fit_daem`
have two implementations that compute the same thing (equal to rounding; tested): NumPy
(always available) and compiled loops in :mod:`tpdmp._daem_numba` (needs numba, the ``fast``
extra), several times faster on the small arrays of this model. ``"auto"`` (default) uses the
compiled one when numba is installed. The environment variable ``TPDMP_BACKEND`` sets the
initial choice (e.g. ``TPDMP_BACKEND=numpy`` to run everything on the fallback).

EM on the mixture amplifies rounding differences over hundreds of iterations
(docs/sensitivity.md), so each backend is reproducible bit for bit, but the two may give
slightly different fitted covariances; the README reports the obstacle errors of both.
"""

from __future__ import annotations

import os
from types import ModuleType

_BACKENDS = ("auto", "numpy", "numba")
#: initial backend: the environment variable ``TPDMP_BACKEND`` if set, else ``"auto"``. An
#: invalid value is reported when a fit needs the backend (not at import, so that e.g.
#: ``tpdmp --help`` still works).
_backend = os.environ.get("TPDMP_BACKEND", "auto").strip().lower() or "auto"


def _check_name(name: str) -> None:
    if name not in _BACKENDS:
        source = "the environment variable TPDMP_BACKEND" if name == _backend else "backend"
        raise ValueError(f"{source} must be one of {_BACKENDS}, got {name!r}")


def set_backend(name: str) -> None:
    """Choose the EM implementation: ``'auto'``, ``'numpy'`` or ``'numba'``.

    Parameters
    ----------
    name : str
        ``'numba'`` raises ``ImportError`` if numba is not installed.
    """
    global _backend
    if name not in _BACKENDS:
        raise ValueError(f"backend must be one of {_BACKENDS}, got {name!r}")
    if name == "numba":
        compiled_kernels("numba")  # fail now, not at the next fit
    _backend = name


def get_backend() -> str:
    """The backend chosen with :func:`set_backend` (default ``'auto'``).

    Raises ``ValueError`` if the environment variable ``TPDMP_BACKEND`` holds an invalid name
    (and :func:`set_backend` was not called since).
    """
    _check_name(_backend)
    return _backend


def compiled_kernels(name: str | None = None) -> ModuleType | None:
    """The compiled-kernel module for backend ``name`` (default the current one), or ``None``."""
    name = _backend if name is None else name
    _check_name(name)
    if name == "numpy":
        return None
    try:
        from . import _daem_numba
    except ImportError:
        if name == "numba":
            raise ImportError("the 'numba' backend needs numba: pip install 'tpdmp[fast]'") from None
        return None
    return _daem_numba
