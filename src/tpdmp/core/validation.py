"""Argument checks that raise :class:`ValueError` naming the offending argument.

Every public function of tpdmp validates user input through these helpers, so the messages are
uniform and no bare ``assert`` guards user input.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._numerics import TINY

FloatArray = NDArray[np.float64]

#: Largest magnitude accepted for demonstrated positions, time stamps, task parameters and goals.
#: The covariances hold squares of these numbers and the convergence checks squares of those, so
#: larger ones overflow float64 (a fit with task parameters near 1e200 used to fail inside the
#: compiled kernel; near 1e90 the NumPy backend warned about overflows).
MAX_ABS_VALUE = 1e50

#: Queries of task parameters may lie at most this many demonstrated ranges (per task dim) from
#: the centre of the demonstrations; farther out :class:`OutOfRangeError` is raised. All
#: estimators give finite numbers well beyond this (measured); at ~1e19 the GMR overflows.
MAX_EXTRAPOLATION = 1e9

#: Most samples one ``generate`` call may produce (``t_end`` / ``n_steps``), the largest
#: ``n_steps`` of ``initial_state`` and the most samples of one demonstration; a larger request is
#: refused instead of running for minutes (``t_end=1e6`` used to hang; ``initial_state`` built a
#: grid of ``n_steps`` samples only to compute ``dt``: 938 MB at ``10**8``).
MAX_SAMPLES = 1_000_000

#: Most degrees of freedom (columns) of the demonstrations; more is refused before any work (a
#: transposed array or a CSV with 1e6 columns was still fitting after 120 s at 3.3 GB).
MAX_DOFS = 1000

#: Largest demo or model file tpdmp reads (bytes: its size is checked with ``stat`` before
#: anything is read; a 2 GB sparse CSV used to be read to 1.1 GB of memory first), and the
#: largest total size of the arrays of one ``.npz`` file (checked before decompressing).
MAX_FILE_BYTES = 1 << 30


class OutOfRangeError(ValueError):
    """An input is outside the range where the model gives finite numbers.

    Raised for task parameters more than :data:`MAX_EXTRAPOLATION` demonstrated ranges away
    from the demonstrations, and whenever a prediction would otherwise contain NaN or infinity
    (tpdmp never returns non-finite numbers silently).
    """


def check_finite_result(value: Any, what: str) -> Any:
    """Return ``value`` (an ndarray) if it is finite, else raise :class:`OutOfRangeError`.

    Parameters
    ----------
    value : ndarray
        A computed result.
    what : str
        Description of the computation and its inputs, used in the message.

    Returns
    -------
    value : ndarray
        The input, unchanged.
    """
    if not np.all(np.isfinite(value)):
        raise OutOfRangeError(
            f"{what} is not finite (NaN or infinity): the inputs are too extreme for this model"
        )
    return value


def task_bounds(task_params: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Accepted query range of each task dim: :data:`MAX_EXTRAPOLATION` ranges around the demos.

    Parameters
    ----------
    task_params : ndarray, shape (n_demos, n_task_dims)

    Returns
    -------
    lo, hi : ndarray, shape (n_task_dims,)
    """
    lo, hi = task_params.min(axis=0), task_params.max(axis=0)
    centre, span = 0.5 * (lo + hi), np.maximum(hi - lo, TINY)
    return centre - MAX_EXTRAPOLATION * span, centre + MAX_EXTRAPOLATION * span


def check_task_range(T: FloatArray, lo: FloatArray, hi: FloatArray, name: str) -> FloatArray:
    """Raise :class:`OutOfRangeError` unless every row of ``T`` lies in ``[lo, hi]``.

    Parameters
    ----------
    T : ndarray, shape (n_task_dims,) or (n_queries, n_task_dims)
        Query task parameters.
    lo, hi : ndarray, shape (n_task_dims,)
        Accepted range, as :func:`task_bounds` returns it.
    name : str
        Argument name used in the error message.

    Returns
    -------
    T : ndarray
        The input, unchanged.
    """
    if np.any(T < lo) or np.any(T > hi):
        bad = T[np.any((T < lo) | (T > hi), axis=-1)][0] if T.ndim == 2 else T
        raise OutOfRangeError(
            f"{name} = {np.asarray(bad).tolist()} is more than {MAX_EXTRAPOLATION:g} "
            f"demonstrated ranges away from the demonstrations (accepted: {lo.tolist()} .. "
            f"{hi.tolist()}); no model extrapolates meaningfully that far"
        )
    return T


def check_max_abs(arr: FloatArray, name: str) -> FloatArray:
    """Raise ``ValueError`` if any entry of ``arr`` exceeds :data:`MAX_ABS_VALUE` in magnitude.

    Parameters
    ----------
    arr : ndarray
    name : str
        Argument name used in the error message.

    Returns
    -------
    arr : ndarray
        The input, unchanged.
    """
    if arr.size and float(np.max(np.abs(arr))) > MAX_ABS_VALUE:
        raise ValueError(
            f"{name} has values beyond {MAX_ABS_VALUE:g} in magnitude: rescale the data "
            "(their squares would overflow)"
        )
    return arr


def as_finite_array(value: Any, name: str, ndim: int | tuple[int, ...] | None = None) -> FloatArray:
    """Convert ``value`` to a float64 array and check it is finite (and has ``ndim`` dims).

    Parameters
    ----------
    value : array_like
        Input.
    name : str
        Argument name used in the error message.
    ndim : int or tuple of int, optional
        Allowed number(s) of dimensions.

    Returns
    -------
    array : ndarray of float64
    """
    if value is None:  # np.asarray(None, dtype=float) is NaN: name the real problem
        raise ValueError(f"{name} is missing (got None)")
    check_not_masked(value, name)
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array ({exc})") from None
    if raw.dtype.kind in "mM":  # casting would give raw integers in the array's unit
        raise ValueError(f"{name} must be a numeric array, got dates or time spans "
                         f"({raw.dtype}); only time stamps (times) are converted to seconds")
    try:
        complex_ = raw.dtype.kind == "c"  # casting would drop the imaginary part
        arr = raw.astype(float, copy=False) if not complex_ else raw
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array ({exc})") from None
    if complex_:
        raise ValueError(f"{name} must be real numbers, got complex values")
    if ndim is not None:
        allowed = (ndim,) if isinstance(ndim, int) else ndim
        if arr.ndim not in allowed:
            raise ValueError(
                f"{name} must have {' or '.join(map(str, allowed))} dimension(s), "
                f"got shape {arr.shape}"
            )
    if arr.size and not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return arr


def check_not_masked(value: Any, name: str) -> None:
    """Raise ``ValueError`` if ``value`` is a masked array with masked entries.

    tpdmp does not honour masks: converting a masked array would silently use the values under
    the mask.

    Parameters
    ----------
    value : object
    name : str
        Argument name used in the error message.
    """
    if isinstance(value, np.ma.MaskedArray):
        n_masked = int(np.count_nonzero(np.ma.getmaskarray(value)))
        if n_masked:
            raise ValueError(
                f"{name} is a masked array with {n_masked} masked entries: tpdmp does not "
                "honour masks; drop the masked samples (or fill them) and pass a plain array"
            )


def as_seconds(value: Any, name: str) -> Any:
    """Time stamps in seconds: ``datetime64`` relative to the first one, ``timedelta64`` as is.

    Anything else is returned unchanged (:func:`as_finite_array` checks it). A unit of years
    or months (not a fixed number of seconds) or no unit is a ``ValueError``, as is ``NaT``.

    Parameters
    ----------
    value : array_like, shape (n,)
        Time stamps: numbers (seconds), ``datetime64`` or ``timedelta64`` values.
    name : str
        Argument name used in the error message.

    Returns
    -------
    seconds : array_like, shape (n,)
        ``value`` itself unless it held dates or time spans; then float64 seconds.
    """
    check_not_masked(value, name)
    raw = np.asarray(value)
    if raw.dtype.kind not in "mM":
        return value
    if raw.ndim != 1 or raw.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D array of time stamps, got shape "
                         f"{raw.shape}")
    if np.any(np.isnat(raw)):
        raise ValueError(f"{name} contains NaT (not-a-time) values")
    unit = np.datetime_data(raw.dtype)[0]
    if unit in ("Y", "M", "generic"):
        why = "it has no unit" if unit == "generic" else \
            "years and months are not a fixed number of seconds"
        raise ValueError(f"{name} has dtype {raw.dtype}: {why}; convert the time stamps to a "
                         "unit such as [ms]")
    span = raw - raw[0] if raw.dtype.kind == "M" else raw
    return span / np.timedelta64(1, "s")


def check_n_steps(value: Any, name: str = "n_steps") -> int:
    """Return ``value`` as an int in ``[2, MAX_SAMPLES]`` (see :data:`MAX_SAMPLES`).

    Parameters
    ----------
    value : int
    name : str
        Argument name used in the error message.

    Returns
    -------
    n_steps : int
    """
    n = check_int(value, name, minimum=2)
    if n > MAX_SAMPLES:
        raise ValueError(f"{name} ({n}) exceeds the limit of {MAX_SAMPLES} samples")
    return n


def check_positive(value: Any, name: str, strict: bool = True) -> float:
    """Return ``value`` as a finite float, > 0 (or >= 0 if not ``strict``).

    Parameters
    ----------
    value : float
    name : str
        Argument name used in the error message.
    strict : bool
        Refuse zero as well.

    Returns
    -------
    value : float
    """
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not np.isfinite(v) or (v <= 0 if strict else v < 0):
        raise ValueError(f"{name} must be {'>' if strict else '>='} 0 and finite, got {value!r}")
    return v


def check_sequence(value: Any, name: str) -> Sequence[Any]:
    """Return ``value`` if it is a list, tuple or array with a first axis, else ``ValueError``.

    Parameters
    ----------
    value : list, tuple or ndarray
        One item per demonstration.
    name : str
        Argument name used in the error message.

    Returns
    -------
    value : sequence
        The input (an array is split along its first axis into a list).
    """
    if isinstance(value, np.ndarray) and value.ndim >= 1:
        return list(value)
    if not isinstance(value, (list, tuple)):
        raise ValueError(f"{name} must be a list of arrays (one per demo), got {type(value).__name__}")
    return value


def check_bool(value: Any, name: str) -> bool:
    """Return ``value`` as a bool if it is one (``bool`` or ``numpy.bool_``), else ``ValueError``.

    A string such as ``'no'`` is truthy: accepting it would silently switch an option on.

    Parameters
    ----------
    value : bool
    name : str
        Argument name used in the error message.

    Returns
    -------
    value : bool
    """
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def check_flags(estimator: Any) -> None:
    """``ValueError`` naming the first constructor parameter with a bool default that is not a
    bool (see :func:`check_bool`).

    Parameters
    ----------
    estimator : object
        An estimator whose constructor parameters are stored as attributes of the same name.
    """
    import inspect

    for p in inspect.signature(type(estimator).__init__).parameters.values():
        if isinstance(p.default, bool):
            check_bool(getattr(estimator, p.name), p.name)


def check_int(value: Any, name: str, minimum: int = 1) -> int:
    """Return ``value`` as an int >= ``minimum`` (``bool`` and floats are refused).

    Parameters
    ----------
    value : int
    name : str
        Argument name used in the error message.
    minimum : int
        Smallest accepted value.

    Returns
    -------
    value : int
    """
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    return int(value)


def check_demos(
    demos: Sequence[Any], times: Sequence[Any] | None = None
) -> tuple[list[FloatArray], list[FloatArray] | None]:
    """Validate a list of demonstrations (and optional per-demo time stamps).

    Parameters
    ----------
    demos : sequence of array_like, each shape (n_steps_o, n_dofs)
        Demonstrated positions; 1-D arrays are read as one DOF.
    times : sequence of array_like, each shape (n_steps_o,), optional
        Strictly increasing time stamps of each demonstration, in seconds (``datetime64`` and
        ``timedelta64`` arrays are converted to seconds, see :func:`as_seconds`).

    Returns
    -------
    demos, times : lists of float arrays
    """
    if isinstance(demos, np.ndarray) and demos.ndim == 3:
        demos = list(demos)
    if not isinstance(demos, (list, tuple)):
        raise ValueError("demos must be a list of arrays of shape (n_steps, n_dofs)")
    if times is not None:
        times = check_sequence(times, "times")
    if len(demos) < 2:
        raise ValueError(
            f"demos must contain at least 2 demonstrations to generalize, got {len(demos)}"
        )
    out: list[FloatArray] = []
    for i, d in enumerate(demos):
        a = as_finite_array(d, f"demos[{i}]", ndim=(1, 2))
        if a.ndim == 1:
            a = a[:, None]
        if a.shape[0] < 3:
            raise ValueError(f"demos[{i}] needs at least 3 samples, got {a.shape[0]}")
        if a.shape[1] < 1:
            raise ValueError(f"demos[{i}] has no degrees of freedom (shape {a.shape})")
        if a.shape[1] > MAX_DOFS:
            raise ValueError(f"demos[{i}] has {a.shape[1]} degrees of freedom, more than the "
                             f"limit of {MAX_DOFS} (MAX_DOFS); is the array transposed? "
                             "(expected shape (n_steps, n_dofs))")
        if a.shape[0] > MAX_SAMPLES:
            raise ValueError(f"demos[{i}] has {a.shape[0]} samples, more than the limit of "
                             f"{MAX_SAMPLES} (MAX_SAMPLES); subsample it")
        out.append(check_max_abs(a, f"demos[{i}]"))
    n_dofs = {a.shape[1] for a in out}
    if len(n_dofs) != 1:
        raise ValueError(f"demos must all have the same number of DOFs, got {sorted(n_dofs)}")
    if times is None:
        return out, None
    if len(times) != len(out):
        raise ValueError(f"times must have one array per demo ({len(out)}), got {len(times)}")
    tout: list[FloatArray] = []
    for i, (t, a) in enumerate(zip(times, out, strict=True)):
        ta = as_finite_array(as_seconds(t, f"times[{i}]"), f"times[{i}]", ndim=1)
        if ta.shape[0] != a.shape[0]:
            raise ValueError(
                f"times[{i}] has {ta.shape[0]} samples but demos[{i}] has {a.shape[0]}"
            )
        if np.any(np.diff(ta) <= 0):
            raise ValueError(f"times[{i}] must be strictly increasing")
        tout.append(check_max_abs(ta, f"times[{i}]"))
    return out, tout


def check_task_params(task_params: Any, n_demos: int, name: str = "task_params",
                      repeats: bool = False) -> FloatArray:
    """Validate training task parameters, shape (n_demos, n_task_dims).

    A 1-D array of length ``n_demos`` is read as one task dimension. Task dimensions that are
    constant across demos are rejected: nothing can be generalized along them, and so are
    duplicated rows unless ``repeats`` (the estimators' ``fit`` groups them:
    :mod:`tpdmp.estimators._groups`).

    Parameters
    ----------
    task_params : array_like, shape (n_demos, n_task_dims) or (n_demos,)
    n_demos : int
        Number of demonstrations (rows expected).
    name : str
        Argument name used in the error message.
    repeats : bool
        Accept repeated rows (demos recorded several times at one task value).

    Returns
    -------
    task_params : ndarray, shape (n_demos, n_task_dims)
    """
    arr = as_finite_array(task_params, name, ndim=(1, 2))
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.shape[0] != n_demos:
        raise ValueError(f"{name} must have one row per demo ({n_demos}), got shape {arr.shape}")
    if arr.shape[1] < 1:
        raise ValueError(f"{name} must have at least one task dimension")
    check_max_abs(arr, name)
    spread = np.ptp(arr, axis=0)
    scale = np.maximum(np.max(np.abs(arr), axis=0), 1.0)
    const = np.nonzero(spread <= 1e-12 * scale)[0]
    if repeats and const.size == arr.shape[1]:
        raise ValueError(f"{name}: every demo is at the same task value (one group of repeated "
                         "demos); at least two distinct task values are needed")
    if const.size:
        raise ValueError(
            f"{name} dimension(s) {const.tolist()} are constant across demos: drop them, "
            "nothing can be learned along a task dimension that never varies"
        )
    if n_demos > 1 and not repeats:
        _, counts = np.unique(arr, axis=0, return_counts=True)
        if np.any(counts > 1):
            raise ValueError(f"{name} contains duplicated rows (two demos with the same task)")
    return arr


def check_query_task(task_params: Any, n_task_dims: int, name: str = "task_params") -> FloatArray:
    """Validate one query vector of task parameters, shape (n_task_dims,).

    Parameters
    ----------
    task_params : array_like, shape (n_task_dims,)
        A scalar is accepted when ``n_task_dims`` is 1.
    n_task_dims : int
    name : str
        Argument name used in the error message.

    Returns
    -------
    task_params : ndarray, shape (n_task_dims,)
    """
    arr = as_finite_array(task_params, name, ndim=(0, 1))
    arr = np.atleast_1d(arr)
    if arr.shape != (n_task_dims,):
        raise ValueError(
            f"{name} must have {n_task_dims} task dimension(s), got shape {arr.shape}"
        )
    return arr


def check_vector(value: Any, size: int, name: str) -> FloatArray:
    """Validate a finite vector of length ``size`` (a scalar is broadcast).

    Parameters
    ----------
    value : float or array_like, shape (size,)
    size : int
    name : str
        Argument name used in the error message.

    Returns
    -------
    vector : ndarray, shape (size,)
    """
    arr = as_finite_array(value, name, ndim=(0, 1))
    if arr.ndim == 0:
        arr = np.full(size, float(arr))
    if arr.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got {arr.shape}")
    return arr
