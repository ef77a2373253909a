"""A fitted estimator as plain data: the helpers of the estimators' two state hooks.

Every saved estimator has ``_get_state(self) -> (params, arrays, meta)`` (its constructor
parameters as JSON data, its fitted state as named arrays, and JSON metadata: the fitted sizes
and whatever else it needs) and ``classmethod _from_state(cls, params, arrays, meta)``, which
validates that state (shapes, and bounds ``fit`` would satisfy) and returns a new, complete
estimator, or raises :class:`~tpdmp.ModelFileError`. :mod:`tpdmp.io` only frames, checks and
writes files; it imports no estimator, and no estimator imports it (but for ``save``, here).

A low layer: numpy, :mod:`tpdmp.core.validation`, :mod:`tpdmp.core._errors` and
:mod:`tpdmp.estimators._shared` only.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

import numpy as np

from ..core._errors import ModelFileError
from ..core.validation import (
    MAX_FILE_BYTES,
    FloatArray,
    check_demos,
    check_max_abs,
    check_task_params,
)
from ._shared import frozen_state, reads_one_model

#: the resampled demonstrations, their task parameters and goals (every DMP estimator)
DATA = ("positions_", "task_params_", "goals_")
#: the fitted sizes, in the metadata (every estimator)
FITTED = ("n_demos_", "n_dofs_", "n_task_dims_", "n_steps_", "duration_")
#: what ``fit`` found about the recordings (``smoothing``), per DOF; absent in older files
PREPROCESSED = ("noise_std_", "smoothed_dofs_")
#: repeated task values (:mod:`tpdmp.estimators._groups`): the number of recordings in the metadata and
#: the arrays ``groups_`` (n_recordings,) and ``group_sd_`` (n_demos, n_steps, n_dofs); written
#: only for a fit with repeated task values (files of other fits are as before), absent in older
#: files (then one recording per demo)
GROUPED = "n_recordings_"
#: temporal alignment (:mod:`tpdmp.estimators._align`): ``align_`` in the metadata and the array
#: ``time_maps_`` (n_recordings, n_steps); written only for a fit with ``align`` set, absent in
#: older files (then no alignment)
ALIGNED = "align_"
#: every estimator's fitted flag: whether the goals are learned from the task parameters
#: (``fit(..., goal_as_task_param=)``); absent in files written before it (then the baselines'
#: ``predict_goal`` parameter, else False)
GOAL_FLAG = "goal_as_task_param_"
#: metadata keys every estimator may have besides its own
COMMON_META = ("version", "fitted", "dof_names")

_H = TypeVar("_H", bound=Callable[..., Any])
_E = TypeVar("_E")


class Saveable:
    """``save``: the one call from an estimator up to :mod:`tpdmp.io`."""

    @reads_one_model  # a snapshot: a concurrent re-fit never gives a file of two models
    def save(self, path: Any) -> None:
        """Save to a versioned, pickle-free ``.npz`` file, atomically (see :func:`tpdmp.load`).

        Parameters
        ----------
        path : str or path-like
            Target file, exactly this name (no extension is appended).
        """
        from ..io import save_model  # the only import from an estimator up to io

        save_model(self, path)


def state_hook(from_state: _H) -> _H:
    """Make a ``_from_state`` raise only :class:`~tpdmp.ModelFileError` for a bad state.

    The checks it runs (:mod:`tpdmp.core.validation`, NumPy's Cholesky, ...) raise ``ValueError``,
    ``LinAlgError`` or ``ArithmeticError``; those become ``ModelFileError`` with the same text.
    The model it returns gets its fitted arrays read-only (:func:`tpdmp.estimators._shared.frozen_state`),
    as after ``fit``; it was built on a new object no one else sees, so that is its whole
    attribute dict set in one statement.

    Parameters
    ----------
    from_state : callable
        A ``_from_state(cls, params, arrays, meta)`` function.

    Returns
    -------
    wrapped : callable
    """

    @functools.wraps(from_state)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            model = from_state(*args, **kwargs)
        except ModelFileError:
            raise
        except (ValueError, ArithmeticError, np.linalg.LinAlgError, TypeError, KeyError,
                IndexError) as exc:
            raise ModelFileError(str(exc) or type(exc).__name__) from None
        model.__dict__ = frozen_state(model.__dict__)
        return model

    return wrapper  # type: ignore[return-value]


def jsonable(value: Any, leaf: Callable[[Any], Any] | None = None) -> Any:
    """``value`` as JSON data: arrays and NumPy scalars to lists and Python numbers, tuples and
    lists element by element; every other value (dicts included) through ``leaf``.

    The one conversion of the package: model files (``leaf`` None), ``tpdmp inspect`` and the
    experiments' results (:func:`tpdmp.experiments._harness.jsonable`) build on it.

    Parameters
    ----------
    value : object
    leaf : callable, optional
        Maps the remaining values, and the elements of arrays (as ``tolist`` gives them); by
        default they are kept as they are.

    Returns
    -------
    object
    """
    if isinstance(value, np.ndarray):
        return value.tolist() if leaf is None else jsonable(value.tolist(), leaf)
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        value = value.item()
    elif isinstance(value, (tuple, list)):
        return [jsonable(v, leaf) for v in value]
    return value if leaf is None else leaf(value)


def is_int(v: Any) -> bool:
    """Whether ``v`` is a Python int (not a bool).

    Parameters
    ----------
    v : object

    Returns
    -------
    bool
    """
    return type(v) is int


def is_number(v: Any) -> bool:
    """Whether ``v`` is a finite Python int or float (not a bool).

    Parameters
    ----------
    v : object

    Returns
    -------
    bool
    """
    return type(v) in (int, float) and math.isfinite(v)


def take(arrays: Mapping[str, np.ndarray], name: str, shape: tuple[int, ...],
         kinds: str = "f") -> np.ndarray:
    """Member ``name`` of a saved state, checked: present, of a dtype kind in ``kinds``,
    of exactly ``shape``, finite (floats).

    Parameters
    ----------
    arrays : mapping of str -> ndarray
        The arrays of the file.
    name : str
    shape : tuple of int
    kinds : str
        Accepted dtype kinds (``'f'`` float, ``'iu'`` integers, ``'b'`` bool).

    Returns
    -------
    ndarray
        Float members as float64, integer members as int64.
    """
    if name not in arrays:
        raise ModelFileError(f"member {name!r} is missing")
    a = arrays[name]
    if a.dtype.kind not in kinds:
        raise ModelFileError(f"member {name!r} has dtype {a.dtype}, expected kind {kinds!r}")
    if a.shape != shape:
        raise ModelFileError(f"member {name!r} has shape {a.shape}, expected {shape}")
    if a.dtype.kind == "f":
        a = a.astype(float)
        if not np.all(np.isfinite(a)):
            raise ModelFileError(f"member {name!r} contains NaN or infinite values")
    elif a.dtype.kind in "iu":
        a = a.astype(np.int64)
    return a


def check_budget(shapes: Mapping[str, tuple[int, ...]]) -> None:
    """Refuse a state whose metadata declares more than :data:`MAX_FILE_BYTES` of arrays.

    Parameters
    ----------
    shapes : mapping of str -> tuple of int
        Expected shapes (float64) computed from the metadata, before anything is read.
    """
    total = 8 * sum(math.prod(s) for s in shapes.values())
    if total > MAX_FILE_BYTES:
        raise ModelFileError(f"the metadata declares {total} bytes of arrays, more than the "
                             f"budget of {MAX_FILE_BYTES}")


def check_keys(meta: Mapping[str, Any], allowed: tuple[str, ...], what: str = "metadata"
               ) -> None:
    """Refuse keys of ``meta`` outside ``allowed`` (usually typos or another version's).

    Parameters
    ----------
    meta : mapping
    allowed : tuple of str
    what : str
        Name of the mapping in the message.
    """
    unknown = sorted(set(meta) - set(allowed))
    if unknown:
        raise ModelFileError(f"unknown {what} keys {unknown}")


def check_params(cls: type, params: Any, callables: Mapping[str, tuple[str, Any]] | None = None,
                 ) -> dict[str, Any]:
    """Types of the saved hyper-parameters against the constructor defaults of ``cls``.

    Values are checked by the estimator's own validation (as ``fit`` would). Parameters
    introduced after format 2 take their old behaviour when absent (``smoothing``: None,
    ``terminal_correction``: False).

    Parameters
    ----------
    cls : type
        The estimator class.
    params : object
        The ``params`` of the file (a dict of JSON data).
    callables : mapping of str -> (str, object), optional
        Parameters saved as a name: ``{param: (saved name, value)}`` (TPGMM's frames).

    Returns
    -------
    params : dict
        The constructor arguments.
    """
    callables = callables or {}
    if not isinstance(params, dict):
        raise ModelFileError("params must be a mapping")
    defaults = cls().get_params()
    for name, before in (("smoothing", None), ("terminal_correction", False)):
        if name in defaults and name not in params:
            params = {**params, name: before}
    if set(params) != set(defaults):
        raise ModelFileError(f"the hyper-parameters {sorted(params)} are not {cls.__name__}'s "
                             f"{sorted(defaults)} (saved by another tpdmp version?)")
    out = dict(params)
    for k, v in params.items():
        d = defaults[k]
        if k in callables:
            ok = v == callables[k][0]
            out[k] = callables[k][1]
        elif k == "predict_goal":  # the baselines' deprecated spelling: None, or a bool (old)
            ok = v is None or isinstance(v, bool)
        elif isinstance(d, bool):
            ok = isinstance(v, bool)
        else:  # plain data
            ok = v is None or isinstance(v, str) or is_number(v) or (
                isinstance(v, list) and len(v) <= 10_000 and all(is_number(x) for x in v))
            ok = ok and (not isinstance(d, (int, float)) or not isinstance(v, bool))
        if not ok:
            raise ModelFileError(f"hyper-parameter {k}={v!r} has the wrong type")
    return out


def check_fitted(meta: Mapping[str, Any], extra: Mapping[str, Any] | None = None
                 ) -> dict[str, Any]:
    """The fitted sizes of ``meta['fitted']`` (and the estimator's ``extra`` keys), checked.

    Parameters
    ----------
    meta : mapping
        The metadata of the file.
    extra : mapping of str -> object, optional
        Further keys the estimator keeps there, with their value for files without them.

    Returns
    -------
    fitted : dict
        With every key of ``extra`` (absent ones at their default).
    """
    extra = extra or {}
    fitted = meta.get("fitted")
    if not isinstance(fitted, dict):
        raise ModelFileError("fitted must be a mapping")
    known = set(FITTED) | set(PREPROCESSED) | {GROUPED, ALIGNED} | set(extra)
    if not set(fitted) <= known or not set(FITTED) <= set(fitted):
        raise ModelFileError(f"fitted keys {sorted(fitted)} are not {sorted(known)}")
    for k in ("n_demos_", "n_dofs_", "n_task_dims_", "n_steps_"):
        if not is_int(fitted[k]) or fitted[k] < 1:
            raise ModelFileError(f"{k} must be a positive integer, got {fitted[k]!r}")
    if fitted["n_demos_"] < 2 or fitted["n_steps_"] < 3:
        raise ModelFileError("a model needs >= 2 demos of >= 3 samples")
    if not is_number(fitted["duration_"]) or fitted["duration_"] <= 0:
        raise ModelFileError(f"duration_ must be > 0, got {fitted['duration_']!r}")
    if GROUPED in fitted and not (is_int(fitted[GROUPED])
                                  and fitted[GROUPED] > fitted["n_demos_"]):
        raise ModelFileError(f"{GROUPED} must be an integer > n_demos_, got "
                             f"{fitted[GROUPED]!r}")
    B = fitted["n_dofs_"]
    sigma = fitted.get("noise_std_", [0.0] * B)
    if not (isinstance(sigma, list) and len(sigma) == B
            and all(is_number(v) and v >= 0 for v in sigma)):
        raise ModelFileError(f"noise_std_ must be {B} finite numbers >= 0")
    done = fitted.get("smoothed_dofs_", [False] * B)
    if not (isinstance(done, list) and len(done) == B and all(isinstance(v, bool) for v in done)):
        raise ModelFileError(f"smoothed_dofs_ must be {B} booleans")
    out = dict(fitted)
    for name, before in extra.items():
        out.setdefault(name, before)
        if isinstance(before, bool) and not isinstance(out[name], bool):
            raise ModelFileError(f"{name} must be a boolean, got {out[name]!r}")
    return out


def new_estimator(cls: type[_E], params: Any, meta: Mapping[str, Any],
                  own_meta: tuple[str, ...] = (), extra: Mapping[str, Any] | None = None,
                  callables: Mapping[str, tuple[str, Any]] | None = None,
                  ) -> tuple[_E, dict[str, Any]]:
    """The start of every ``_from_state``: the metadata keys, the hyper-parameters and the
    fitted sizes checked, and a new (unfitted) estimator with those hyper-parameters.

    Parameters
    ----------
    cls : type
        The estimator class.
    params : object
        The ``params`` of the file (see :func:`check_params`).
    meta : mapping
        The metadata of the file.
    own_meta : tuple of str
        The estimator's metadata keys besides :data:`COMMON_META`.
    extra, callables : mapping, optional
        As in :func:`check_fitted` and :func:`check_params`.

    Returns
    -------
    model : estimator
        ``cls(**params)``, its DMP constants checked (DMP estimators).
    fitted : dict
        From :func:`check_fitted`.
    """
    check_keys(meta, COMMON_META + own_meta)
    params = check_params(cls, params, callables)
    # whether the goals are learned: the fitted flag of every estimator; files written before
    # it existed have only the baselines' predict_goal (now a deprecated alias, kept as saved)
    extra = {GOAL_FLAG: bool(params.get("predict_goal")), **(extra or {})}
    model = cls(**params)
    fitted = check_fitted(meta, extra)
    model.goal_as_task_param_ = fitted[GOAL_FLAG]  # type: ignore[attr-defined]
    check_constants = getattr(model, "_check_dmp_constants", None)
    if check_constants is not None:
        check_constants()
    return model, fitted


def data_shapes(fitted: Mapping[str, Any]) -> dict[str, tuple[int, ...]]:
    """Shapes of :data:`DATA` from the fitted sizes.

    Parameters
    ----------
    fitted : mapping
        From :func:`check_fitted`.

    Returns
    -------
    dict of str -> tuple of int
    """
    M, n, B, D_T = (fitted[k] for k in ("n_demos_", "n_steps_", "n_dofs_", "n_task_dims_"))
    return {"positions_": (M, n, B), "task_params_": (M, D_T), "goals_": (M, B)}


def read_data(arrays: Mapping[str, np.ndarray], fitted: Mapping[str, Any]
              ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The demonstrations, task parameters and goals of a state, validated as ``fit`` would.

    Parameters
    ----------
    arrays : mapping of str -> ndarray
    fitted : mapping
        From :func:`check_fitted`.

    Returns
    -------
    X : ndarray, shape (n_demos, n_steps, n_dofs)
    T : ndarray, shape (n_demos, n_task_dims)
    G : ndarray, shape (n_demos, n_dofs)
    """
    got = {k: take(arrays, k, s) for k, s in data_shapes(fitted).items()}
    X = got["positions_"]
    check_demos(list(X))
    T = check_task_params(got["task_params_"], fitted["n_demos_"], "task_params_")
    G = check_max_abs(got["goals_"], "goals_")
    return X, T, G


def dmp_state(model: Any) -> tuple[dict[str, Any], dict[str, np.ndarray], dict[str, Any]]:
    """The part of the state every estimator shares: parameters, data, sizes, DOF names.

    Parameters
    ----------
    model : fitted estimator

    Returns
    -------
    params : dict
        ``get_params()`` as JSON data.
    arrays : dict of str -> ndarray
        :data:`DATA`.
    meta : dict
        ``fitted`` (the sizes and, if set, :data:`PREPROCESSED`) and ``dof_names``.
    """
    model._check_fitted()
    params = {k: jsonable(v) for k, v in model.get_params().items()}
    arrays = {k: np.asarray(getattr(model, k), dtype=float) for k in DATA}
    fitted: dict[str, Any] = {k: jsonable(getattr(model, k)) for k in FITTED}
    fitted[GOAL_FLAG] = bool(model.goal_as_task_param_)
    fitted.update({k: jsonable(getattr(model, k)) for k in PREPROCESSED if hasattr(model, k)})
    labels = getattr(model, "groups_", None)
    if labels is not None and labels.shape[0] > model.n_demos_:  # repeated task values
        fitted[GROUPED] = int(labels.shape[0])
        arrays["groups_"] = np.asarray(labels, dtype=np.int64)
        arrays["group_sd_"] = np.asarray(model.group_sd_, dtype=float)
    if getattr(model, "align_", None) is not None:  # temporal alignment
        fitted[ALIGNED] = str(model.align_)
        arrays["time_maps_"] = np.asarray(model.time_maps_, dtype=float)
    meta: dict[str, Any] = {"fitted": fitted}
    names = getattr(model, "dof_names_", None)  # optional DOF labels (set by the CLI)
    if names:
        meta["dof_names"] = [str(n) for n in names]
    return params, arrays, meta


def restore_common(model: Any, meta: Mapping[str, Any], fitted: Mapping[str, Any],
                   arrays: Mapping[str, np.ndarray] | None = None) -> Any:
    """Set :data:`PREPROCESSED`, the groups (:data:`GROUPED`) and ``dof_names_`` of a new
    estimator from its metadata and arrays.

    Parameters
    ----------
    model : estimator
        The new estimator (not yet returned to anyone).
    meta : mapping
    fitted : mapping
        From :func:`check_fitted`.
    arrays : mapping of str -> ndarray, optional
        The arrays of the file (needed when it has groups).

    Returns
    -------
    model
    """
    restore_groups(model, arrays or {}, fitted)
    restore_alignment(model, arrays or {}, fitted)
    if "noise_std_" in fitted:
        model.noise_std_ = np.array(fitted["noise_std_"], dtype=float)
    if "smoothed_dofs_" in fitted:
        model.smoothed_dofs_ = np.array(fitted["smoothed_dofs_"], dtype=bool)
    names = meta.get("dof_names")
    if names is not None:
        if not (isinstance(names, list) and len(names) == fitted["n_dofs_"]
                and all(isinstance(n, str) and len(n) <= 200 for n in names)):
            raise ModelFileError(f"dof_names must be {fitted['n_dofs_']} short strings")
        model.dof_names_ = names
    return model


def restore_groups(model: Any, arrays: Mapping[str, np.ndarray], fitted: Mapping[str, Any]
                   ) -> None:
    """``groups_`` and ``group_sd_`` of a new estimator: from the file when it has them (checked:
    every group present, spreads >= 0 and 0 for a group of one), else one recording per demo.

    Parameters
    ----------
    model : estimator
        The new estimator, its data set.
    arrays : mapping of str -> ndarray
    fitted : mapping
        From :func:`check_fitted`.
    """
    M = fitted["n_demos_"]
    shape = (M, fitted["n_steps_"], fitted["n_dofs_"])
    if GROUPED not in fitted:
        model.groups_, model.group_sd_ = np.arange(M, dtype=np.int64), np.zeros(shape)
        return
    check_budget({**data_shapes(fitted), "groups_": (fitted[GROUPED],), "group_sd_": shape})
    labels = take(arrays, "groups_", (fitted[GROUPED],), "iu")
    sd = take(arrays, "group_sd_", shape)
    if labels.min() < 0 or labels.max() >= M:
        raise ModelFileError(f"groups_ must be in [0, {M})")
    sizes = np.bincount(labels, minlength=M)
    if np.any(sizes == 0):
        raise ModelFileError("groups_ leaves a demo (group) without recordings")
    if np.any(sd < 0) or np.any(sd[sizes == 1] != 0):
        raise ModelFileError("group_sd_ must be >= 0, and 0 for a group of one recording")
    model.groups_, model.group_sd_ = labels, sd


def restore_alignment(model: Any, arrays: Mapping[str, np.ndarray], fitted: Mapping[str, Any]
                      ) -> None:
    """``align_`` and ``time_maps_`` of a new estimator when the file has them (checked: a known
    ``align``, every map strictly increasing from 0 to 1); else nothing (no alignment).

    Parameters
    ----------
    model : estimator
        The new estimator, its groups set.
    arrays : mapping of str -> ndarray
    fitted : mapping
        From :func:`check_fitted`.
    """
    if ALIGNED not in fitted:
        return
    if fitted[ALIGNED] != "dtw":
        raise ModelFileError(f"{ALIGNED} must be 'dtw', got {fitted[ALIGNED]!r}")
    shape = (int(model.groups_.shape[0]), int(fitted["n_steps_"]))
    check_budget({**data_shapes(fitted), "time_maps_": shape})
    maps = take(arrays, "time_maps_", shape)
    if np.any(maps[:, 0] != 0.0) or np.any(maps[:, -1] != 1.0) or np.any(np.diff(maps) <= 0):
        raise ModelFileError("time_maps_ must rise strictly from 0 to 1")
    model.align_, model.time_maps_ = "dtw", maps


def check_log_weights(a: FloatArray, name: str) -> None:
    """Log-probabilities (<= 0) that sum to one over the last axis.

    Parameters
    ----------
    a : ndarray, shape (..., K)
    name : str
    """
    if np.any(a > 1e-12):
        raise ModelFileError(f"{name} are not log-probabilities")
    with np.errstate(under="ignore"):
        total = np.log(np.sum(np.exp(a), axis=-1))
    if np.any(np.abs(total) > 1e-6):
        raise ModelFileError(f"{name} do not sum to one")


def check_covariances(S: FloatArray, name: str) -> None:
    """Symmetric positive-definite matrices.

    Parameters
    ----------
    S : ndarray, shape (..., D, D)
    name : str
    """
    scale = np.max(np.abs(S), axis=(-2, -1), keepdims=True)
    if np.any(np.abs(S - np.swapaxes(S, -1, -2)) > 1e-9 * scale):
        raise ModelFileError(f"{name} are not symmetric")
    try:
        np.linalg.cholesky(S)
    except np.linalg.LinAlgError:
        raise ModelFileError(f"{name} are not positive definite") from None


def check_close(saved: FloatArray, derived: FloatArray, name: str, scale: float) -> None:
    """A saved fitted value must equal what ``fit`` derives from the saved data.

    ``|saved - derived| <= 1e-6 scale + 1e-9 |derived|``: the same formulas on the same inputs
    agree to rounding (a few ulps; the tolerance allows a different BLAS), while a corrupted
    value is off by far more. ``scale`` comes from the data, never from ``saved``.

    Parameters
    ----------
    saved, derived : ndarray, same shape
    name : str
    scale : float
        Magnitude of the quantity, from the demonstrations.
    """
    tol = 1e-6 * scale + 1e-9 * np.abs(derived)
    if saved.shape != derived.shape or not np.all(np.abs(saved - derived) <= tol):
        raise ModelFileError(f"{name} does not match the saved demonstrations (the file is "
                             "corrupted or was edited)")


#: A format-2 GPR1S file is re-conditioned on load (``O(N^3)`` in ``N = n_demos * n_steps``,
#: memory ``~5 N^2`` floats); larger ones are refused (the largest GPR1S of the benchmarks
#: conditions on 3002 points). Format 3 saves the posterior weights: no limit but the budget.
MAX_LEGACY_GP_POINTS = 4096
#: A format-2 TP-GMM file re-runs EM on load; refused when ``max_iter * N * K * P * D**2``
#: exceeds this (about a minute). Format 3 saves the mixture.
MAX_LEGACY_EM_WORK = 10**10


def check_norms(values: FloatArray, bound: FloatArray, name: str) -> None:
    """Euclidean norms (over the last axis) of saved values within the bound their fit
    satisfies (``bound`` computed from the demonstrations, never from ``values``).

    Parameters
    ----------
    values : ndarray, shape (..., m)
    bound : ndarray, shape (...)
    name : str
    """
    if not np.all(np.linalg.norm(values, axis=-1) <= bound * (1 + 1e-6) + 1e-300):
        raise ModelFileError(f"{name} exceed what their fit to the saved demonstrations can "
                             "give (the file is corrupted or was edited)")
