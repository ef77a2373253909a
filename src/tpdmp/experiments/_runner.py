"""One job runner for every experiment and sweep: in-process, joblib (loky) or Dask.

A :class:`Job` is a picklable function call with a label. :func:`run_jobs` runs a list of them
and returns their outputs **in job order**, whatever order they finish in, so results never
depend on the backend or on ``n_jobs`` (fit times do: the workers share the CPU).

Backends
--------
``"loky"`` (default)
    ``n_jobs == 1`` (or a single job) runs in this process; otherwise a joblib ``Parallel`` on
    the loky backend (fresh worker processes, functions shipped with cloudpickle, one BLAS
    thread per worker). Needs ``joblib`` (``pip install tpdmp[cli]``).
``"dask"``
    ``dask.distributed``: ``scheduler`` is the address of a running scheduler
    (``tcp://host:8786``), a ``distributed.Client``, or None for a temporary ``LocalCluster``
    with ``n_jobs`` single-threaded worker processes (a script that uses it needs an
    ``if __name__ == '__main__':`` guard). Needs ``pip install tpdmp[distributed]``.

The ``progress`` callback, ``progress(done, total, label)``, is called in this process after each
job. Workers run the EM iterations on the backend of the calling process
(:func:`tpdmp.set_backend`), so results do not depend on where a job runs.
"""

from __future__ import annotations

import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

from ..core.validation import check_int

ProgressFn = Callable[[int, int, str], None]
#: names accepted by ``backend``
BACKENDS: tuple[str, ...] = ("loky", "dask")


@dataclass(frozen=True)
class Job:
    """One unit of work: ``fn(*args, **kwargs)``, with a label for progress reports.

    ``fn`` and its arguments must be picklable for the process backends (module-level
    functions, classes, :func:`functools.partial`; loky and Dask also accept closures).
    """

    label: str
    fn: Callable[..., Any]
    args: tuple[Any, ...] = ()
    kwargs: dict[str, Any] = field(default_factory=dict)

    def __call__(self) -> Any:
        return self.fn(*self.args, **self.kwargs)


def _indexed(i: int, job: Job, em_backend: str | None = None) -> tuple[int, Any]:
    """Run a job in a worker, with the EM backend of the submitting process (if given) and one
    EM thread (the workers already share the CPUs)."""
    from ..core import _backend

    if em_backend is not None and _backend.get_backend() != em_backend:
        _backend.set_backend(em_backend)
    _backend.set_num_threads(1)
    return i, job()


def _sequential(jobs: Sequence[Job]) -> Iterator[tuple[int, Any]]:
    for i, job in enumerate(jobs):
        yield i, job()


def _loky(jobs: Sequence[Job], n_jobs: int, em: str) -> Iterator[tuple[int, Any]]:
    try:
        from joblib import Parallel, delayed
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("n_jobs > 1 needs joblib: pip install tpdmp[cli]") from exc
    par = Parallel(n_jobs=min(n_jobs, len(jobs)), backend="loky",
                   return_as="generator_unordered")
    yield from par(delayed(_indexed)(i, job, em) for i, job in enumerate(jobs))


def _dask(jobs: Sequence[Job], n_jobs: int, scheduler: Any, em: str) -> Iterator[tuple[int, Any]]:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("backend='dask' needs dask.distributed: "
                          "pip install tpdmp[distributed]") from exc
    owned: list[Any] = []
    if scheduler is None:
        try:
            cluster = LocalCluster(n_workers=n_jobs, threads_per_worker=1, processes=True,
                                   dashboard_address=None)
        except RuntimeError as exc:
            raise RuntimeError(
                "backend='dask' without a scheduler starts a local cluster of worker processes, "
                "which re-import the calling script: put its code under "
                "`if __name__ == '__main__':`, or pass scheduler=ADDRESS") from exc
        owned.append(cluster)
        scheduler = cluster
    try:
        client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
    except OSError as exc:
        for obj in owned:
            obj.close()
        raise OSError(f"cannot connect to the Dask scheduler at {scheduler!r}: {exc}") from None
    if client is not scheduler:
        owned.insert(0, client)
    try:
        token = uuid.uuid4().hex[:8]
        futures = [client.submit(_indexed, i, job, em, key=f"tpdmp-{token}-{i}", pure=False)
                   for i, job in enumerate(jobs)]
        for fut in as_completed(futures):
            yield fut.result()
    finally:
        for obj in owned:
            obj.close()


def run_jobs(
    jobs: Sequence[Job], n_jobs: int = 1, backend: str = "loky", scheduler: Any = None,
    progress: ProgressFn | None = None,
) -> list[Any]:
    """Run ``jobs`` and return their outputs in job order.

    Parameters
    ----------
    jobs : sequence of Job
    n_jobs : int
        Worker processes (loky) or workers of a temporary local Dask cluster; ``1`` with loky runs
        everything in this process.
    backend : {'loky', 'dask'}
    scheduler : str or distributed.Client, optional
        Dask only: scheduler address or client; None starts a local cluster for this call.
    progress : callable, optional
        ``progress(done, total, label)`` after each finished job.

    Returns
    -------
    list
        ``[job() for job in jobs]``. An exception raised by a job propagates.
    """
    jobs = list(jobs)
    for j in jobs:
        if not isinstance(j, Job):
            raise ValueError(f"jobs must be Job instances, got {type(j).__name__}")
    n_jobs = check_int(n_jobs, "n_jobs")
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if scheduler is not None and backend != "dask":
        raise ValueError("scheduler is only used with backend='dask'")
    if progress is not None and not callable(progress):
        raise ValueError("progress must be a callable progress(done, total, label) or None")
    if not jobs:
        return []
    # workers run the EM on the backend chosen here (tpdmp.set_backend), not on their own default
    from ..core._backend import get_backend

    if backend == "dask":
        stream = _dask(jobs, n_jobs, scheduler, get_backend())
    elif n_jobs == 1 or len(jobs) == 1:
        stream = _sequential(jobs)
    else:
        stream = _loky(jobs, n_jobs, get_backend())
    out: dict[int, Any] = {}
    for i, value in stream:
        out[i] = value
        if progress is not None:
            progress(len(out), len(jobs), jobs[i].label)
    return [out[i] for i in range(len(jobs))]
