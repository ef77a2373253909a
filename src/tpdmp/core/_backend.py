"""Which implementation runs the EM iterations: compiled (numba) or NumPy.

The GMM EM of :func:`tpdmp.core.gmm.fit_em` and the DAEM iteration of :func:`tpdmp.core.mixture.fit_daem`
have two implementations that compute the same thing (equal to rounding; tested): NumPy
(always available) and compiled loops in :mod:`tpdmp.core._daem_numba` (needs numba, the ``fast``
extra), several times faster on the small arrays of this model; the GMR of
:meth:`tpdmp.core.gmm.GMM.predict` / :meth:`~tpdmp.core.gmm.GMM.condition` and the forcing
term of ``TPDMP.step`` (:meth:`tpdmp.forcing._term.ForcingTerm.point`) follow the same choice.
``"auto"`` (default) uses the compiled one when numba is installed. The environment variable
``TPDMP_BACKEND`` sets the initial choice (e.g. ``TPDMP_BACKEND=numpy`` to run everything on the
fallback).

EM on the mixture amplifies rounding differences over hundreds of iterations
(docs/sensitivity.md), so each backend is reproducible bit for bit, but the two may give
slightly different fitted covariances; the README reports the obstacle errors of both.

Threads: on the compiled backend, an iteration whose work (points x components summed over the
batch) exceeds :data:`PARALLEL_MIN_WORK` is split into contiguous blocks of batch members (DOFs
of the DAEM iteration, per-demo GMMs of the GMM EM) run on up to :func:`get_num_threads`
threads (the kernels release the GIL). Batch members are computed independently by the same
compiled code, so the results are the same bits for any number of threads (tested).
:func:`set_num_threads` or the environment variable ``TPDMP_NUM_THREADS`` sets the number
(default: the CPUs this process may use).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from types import ModuleType
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # imported by run_blocks when threads are used
    from concurrent.futures import ThreadPoolExecutor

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

    Returns
    -------
    name : {'auto', 'numpy', 'numba'}

    Raises
    ------
    ValueError
        If the environment variable ``TPDMP_BACKEND`` holds an invalid name (and
        :func:`set_backend` was not called since).
    """
    _check_name(_backend)
    return _backend


#: ``(backend name, compiled_kernels(name))`` of the last successful look-up (replaced whole)
_resolved: tuple[str | None, ModuleType | None] = (None, None)


def compiled_kernels(name: str | None = None) -> ModuleType | None:
    """The compiled-kernel module for backend ``name`` (default the current one), or ``None``."""
    global _resolved
    name = _backend if name is None else name
    last = _resolved  # read once: the per-call hot paths (step) ask for the current backend
    if last[0] == name:
        return last[1]
    _check_name(name)
    if name == "numpy":
        return None
    try:
        from . import _daem_numba
    except ImportError:
        if name == "numba":
            raise ImportError("the 'numba' backend needs numba: pip install 'tpdmp[fast]'") from None
        return None
    _resolved = (name, _daem_numba)
    return _daem_numba


#: work (points x components over the batch) of one iteration above which it is split over
#: threads; below it the thread hand-off (~0.1 ms) costs more than it saves
PARALLEL_MIN_WORK = 200_000
_threads: int | None = None  # None: TPDMP_NUM_THREADS, else the usable CPUs
_pool: ThreadPoolExecutor | None = None


def _forget_pool() -> None:
    """In a forked child the pool's threads do not exist: start a new pool when needed."""
    global _pool
    _pool = None


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_pool)


def _usable_cpus() -> int:
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)  # pragma: no cover - platform dependent


def set_num_threads(n: int | None) -> None:
    """Number of threads of the compiled EM iterations.

    Parameters
    ----------
    n : int or None
        ``>= 1``; ``None`` restores the default (``TPDMP_NUM_THREADS`` if set, else the number
        of CPUs this process may use). The results do not depend on it.
    """
    global _threads
    if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n < 1):
        raise ValueError(f"n must be a positive integer or None, got {n!r}")
    _threads = n


def get_num_threads() -> int:
    """The number of threads of the compiled EM iterations (see :func:`set_num_threads`).

    Returns
    -------
    n_threads : int
        Set by :func:`set_num_threads`, else ``TPDMP_NUM_THREADS``, else the usable CPUs.

    Raises
    ------
    ValueError
        If the environment variable ``TPDMP_NUM_THREADS`` is not a positive integer (and
        :func:`set_num_threads` was not called).
    """
    if _threads is not None:
        return _threads
    env = os.environ.get("TPDMP_NUM_THREADS", "").strip()
    if not env:
        return _usable_cpus()
    if not env.isdigit() or int(env) < 1:
        raise ValueError(f"the environment variable TPDMP_NUM_THREADS must be a positive "
                         f"integer, got {env!r}")
    return int(env)


def batch_blocks(n_members: int, work: float) -> list[slice]:
    """Contiguous blocks of ``n_members`` batch members for :func:`run_blocks`: two per thread
    (so that a thread that gets less CPU takes fewer), a single block when ``work`` is below
    :data:`PARALLEL_MIN_WORK` or one thread is configured."""
    threads = min(get_num_threads(), n_members) if work >= PARALLEL_MIN_WORK else 1
    if threads <= 1:
        return [slice(0, n_members)]
    n = min(n_members, 2 * threads)
    edges = [round(i * n_members / n) for i in range(n + 1)]
    return [slice(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True)]


def run_blocks(fn: Callable[[slice], Any], blocks: Sequence[slice]) -> list[Any]:
    """``[fn(b) for b in blocks]`` on up to :func:`get_num_threads` threads (the caller's and a
    pool's), each taking the next block not yet taken; results in block order. If blocks
    raise, the exception of the first of them (in block order) propagates, after every block
    has finished."""
    global _pool
    workers = min(get_num_threads(), len(blocks))
    if workers <= 1:
        return [fn(b) for b in blocks]
    from concurrent.futures import ThreadPoolExecutor, wait

    if _pool is None or _pool._max_workers < workers - 1:
        _pool = ThreadPoolExecutor(max_workers=workers - 1, thread_name_prefix="tpdmp")
    results: list[Any] = [None] * len(blocks)
    errors: list[BaseException | None] = [None] * len(blocks)
    todo = iter(range(len(blocks)))  # next() on it is atomic: each block is taken once

    def work() -> None:
        for i in todo:
            try:
                results[i] = fn(blocks[i])
            except BaseException as exc:  # noqa: BLE001 - re-raised below, in block order
                errors[i] = exc

    futures = [_pool.submit(work) for _ in range(workers - 1)]
    work()
    wait(futures)
    for exc in errors:
        if exc is not None:
            raise exc
    return results
