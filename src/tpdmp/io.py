"""Files: fitted models (a versioned, pickle-free ``.npz``) and demonstrations (``.npz`` / ``.csv``).

Model files
-----------
An uncompressed-metadata, compressed-array ``.npz`` (a zip of ``.npy`` members) holding plain
float64 arrays and one JSON string ``__meta__`` (format name, format version, estimator class,
its hyper-parameters, the fitted sizes). Every estimator of tpdmp can be saved:

* :class:`~tpdmp.TPDMP`: the resampled demonstrations, their task parameters and goals, and the
  learned mixture (``mix.*``), the embedded per-demo GMMs (``init.*``) and the IDGMM
  (``idgmm.*``);
* the baselines (``Linear2S``, ``LWR2S``, ``GPR1S``, ``GPR2S``, ``TPGMM``): the resampled
  demonstrations, task parameters, goals and hyper-parameters; :func:`load` refits them (their
  fits are deterministic, so the loaded model predicts exactly what the saved one did).

Safety: :func:`save` writes a temporary file in the target directory and renames it over the
target (an interrupted save never leaves a half-written model). :func:`load` never unpickles;
it reads only the members the metadata calls for, checks every member's declared size, shape
and dtype against the metadata (and a budget) *before* decompressing it, recomputes everything
derived from the demonstrations, validates every value the way ``fit`` would, and raises
:class:`ModelFileError` (a ``ValueError``) for any problem.

Demonstration files
-------------------
See :func:`read_demos` for the two layouts (NPZ and CSV).
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import stat
import tempfile
import threading
import zipfile
from collections.abc import Callable, Iterator, Sequence
from dataclasses import fields
from typing import IO, Any, NamedTuple

import numpy as np

from .validation import (
    MAX_ABS_VALUE,
    MAX_DOFS,
    MAX_FILE_BYTES,
    MAX_SAMPLES,
    FloatArray,
    as_seconds,
    check_demos,
    check_max_abs,
    check_task_params,
)

FORMAT = "tpdmp-model"
#: format version written and read (version 1 held only the paper's TPDMP, before the prior)
VERSION = 2
_READABLE_VERSIONS = (2,)

# MAX_FILE_BYTES (from tpdmp.validation, with the other limits): the largest model / demo file
# that :func:`load` and :func:`read_demos` read, and the largest total size of its arrays
# (declared sizes are checked before anything is decompressed).
#: Largest ``__meta__`` JSON string (characters).
MAX_META_CHARS = 1 << 20
_MAX_HEADER = 4096  # bytes of a .npy header we accept

_ESTIMATORS = {
    "TPDMP": ("tpdmp.model", "TPDMP"),
    "Linear2S": ("tpdmp.baselines.linear2s", "Linear2S"),
    "LWR2S": ("tpdmp.baselines.lwr2s", "LWR2S"),
    "GPR1S": ("tpdmp.baselines.gpr1s", "GPR1S"),
    "GPR2S": ("tpdmp.baselines.gpr2s", "GPR2S"),
    "TPGMM": ("tpdmp.baselines.tpgmm", "TPGMM"),
}
_DATA = ("positions_", "task_params_", "goals_")
_FITTED = ("n_demos_", "n_dofs_", "n_task_dims_", "n_steps_", "duration_")
#: what ``fit`` found about the recordings (``smoothing``), per DOF; absent in older files
_PREPROCESSED = ("noise_std_", "smoothed_dofs_")
#: TPDMP's fitted flags and their values for files written before they existed (no learned
#: goals; the terminal correction applies)
_TPDMP_FLAGS = {"goal_as_task_param_": False, "terminal_correction_": True}
#: mixture fields that are index arrays (derived from the sizes, never read from the file)
_INDEX_FIELDS = ("task_idx", "obs_idx")


class ModelFileError(ValueError):
    """A model file is missing, unreadable, foreign, of another version, corrupted or invalid."""


class DemoFileError(ValueError):
    """A demonstration file is missing, unreadable, or not in the documented layout."""


class SpecialFileError(ValueError):
    """An output path names a symbolic link, a FIFO, a device or a socket: tpdmp replaces only
    regular files (``--force`` replaced ``/dev/null`` or a link with a regular file)."""


def estimator_class(name: str) -> Any:
    """The estimator class saved under ``name`` (``'TPDMP'``, ``'Linear2S'``, ...).

    Parameters
    ----------
    name : str
        Class name as stored in a model file.

    Returns
    -------
    cls : type
        The estimator class (imported on demand).
    """
    import importlib

    if name not in _ESTIMATORS:
        raise ValueError(f"unknown estimator class {name!r}; known: {sorted(_ESTIMATORS)}")
    module, attr = _ESTIMATORS[name]
    cls = getattr(importlib.import_module(module), attr)
    return cls


# ------------------------------------------------------------------------------------------------
# atomic writing
def _fspath(path: Any, name: str) -> str:
    """``os.fspath(path)`` for a str or path-like, else a ``ValueError`` naming the argument."""
    if not isinstance(path, (str, os.PathLike)):
        raise ValueError(f"{name} must be a file name (str or os.PathLike), got "
                         f"{type(path).__name__}")
    return os.fspath(path)


_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISLNK, "a symbolic link"),
          (stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def _kind(mode: int) -> str | None:
    """None for a regular file, else what ``mode`` (``st_mode``) describes."""
    if stat.S_ISREG(mode):
        return None
    return next((what for test, what in _KINDS if test(mode)), "not a regular file")


def _is_stdin(st: os.stat_result) -> bool:
    """Whether ``st`` describes this process's standard input (``/dev/stdin`` of a pipe)."""
    try:
        s0 = os.fstat(0)
    except OSError:
        return False
    return (s0.st_dev, s0.st_ino) == (st.st_dev, st.st_ino)


#: what standard input held, keyed by its (device, inode): a pipe can be read only once, and
#: ``tpdmp inspect /dev/stdin`` / ``plot`` try it as a model file, then as a demo file
_stdin_data: dict[tuple[int, int], tuple[bytes, bool]] = {}
_stdin_lock = threading.Lock()


def _read_stdin(label: str, error: type[ValueError], max_bytes: int) -> IO[bytes]:
    """All of standard input as a seekable in-memory file: read once, completely (up to
    ``max_bytes``); a second call in the same process gets the same bytes."""
    s0 = os.fstat(0)
    key = (s0.st_dev, s0.st_ino)
    with _stdin_lock:
        if key not in _stdin_data:
            chunks, total = [], 0
            while total <= max_bytes and (chunk := os.read(0, 1 << 20)):  # at most 1 MiB over
                total += len(chunk)
                chunks.append(chunk)
            complete = total <= max_bytes  # else kept as b"": the limit error again
            _stdin_data.clear()  # only the current standard input is kept
            _stdin_data[key] = (b"".join(chunks) if complete else b"", complete)
        data, complete = _stdin_data[key]
    if not complete or len(data) > max_bytes:
        raise error(f"{label} (standard input) is larger than the limit of {max_bytes} bytes "
                    "(MAX_FILE_BYTES)")
    return io.BytesIO(data)


def open_input(path: str | os.PathLike[str], what: str = "file",
               error: type[ValueError] = ValueError, max_bytes: int = MAX_FILE_BYTES) -> IO[bytes]:
    """Open ``path`` for reading if it is a regular file of at most ``max_bytes`` bytes.

    The size and type are checked with ``stat`` before anything is read, and again with
    ``fstat`` on the file opened non-blocking (a FIFO swapped in between neither hangs the
    ``open`` nor is read). Standard input (``/dev/stdin``) may also be a pipe: it is read once,
    completely (up to ``max_bytes``), and returned as an in-memory file; its bytes are kept, so
    opening it again in the same process gives them again (a pipe cannot be re-read). FIFOs, devices and
    sockets are refused (a FIFO used to hang the reader forever, ``/dev/zero`` to be read to
    1 GiB).

    Parameters
    ----------
    path : str or path-like
        File to read (symbolic links are followed: the target must be a regular file).
    what : str
        What the file should be (``'demo file'``, ...), used in the messages.
    error : type
        Exception class raised (a ``ValueError`` subclass such as :class:`DemoFileError`).
    max_bytes : int
        Largest accepted size.

    Returns
    -------
    file : binary file object, seekable
        The caller closes it.
    """
    p = _fspath(path, "path")
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise error(f"{what} {p!r} does not exist") from None
    except OSError as exc:
        raise error(f"cannot read {what} {p!r}: {exc.strerror or exc}") from None
    kind = _kind(st.st_mode)
    if stat.S_ISDIR(st.st_mode):
        raise error(f"{p!r} is a directory, not a {what}")
    if kind is not None and _is_stdin(st):
        return _read_stdin(repr(p), error, max_bytes)

    def check(s: os.stat_result) -> None:
        k = _kind(s.st_mode)
        if k is not None:
            raise error(f"{p!r} is {k}, not a regular file: tpdmp reads {what}s only from "
                        "regular files (or standard input)")
        if s.st_size > max_bytes:
            raise error(f"{p!r} has {s.st_size} bytes, more than the limit of {max_bytes} "
                        "(MAX_FILE_BYTES)")

    check(st)
    try:
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
    except OSError as exc:
        raise error(f"cannot read {what} {p!r}: {exc.strerror or exc}") from None
    try:
        check(os.fstat(fd))
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def check_replaceable(path: str | os.PathLike[str]) -> None:
    """Raise :class:`SpecialFileError` unless ``path`` is absent or a regular file.

    Run before a file is written: :func:`atomic_write` replaces the directory entry, which
    would turn a symbolic link, a FIFO or a device node (``/dev/null``) into a regular file.

    Parameters
    ----------
    path : str or path-like
        The output file.
    """
    target = _fspath(path, "path")
    try:
        st = os.lstat(target)
    except (FileNotFoundError, NotADirectoryError):
        return
    kind = _kind(st.st_mode)
    if kind is None or stat.S_ISDIR(st.st_mode):
        return  # a directory: atomic_write raises IsADirectoryError
    hint = (f" (write to its target {os.path.realpath(target)!r} or remove the link)"
            if stat.S_ISLNK(st.st_mode) else "")
    raise SpecialFileError(f"cannot replace {target!r}: it is {kind}, not a regular file; "
                           f"tpdmp replaces only regular files{hint}")


def atomic_write(path: str | os.PathLike[str], write: Callable[[IO[bytes]], object]) -> None:
    """Write a file through ``write(fh)`` into a temporary file next to ``path``, then rename.

    The target is replaced only after the data is complete and flushed to disk; on any error
    the temporary file is removed and an existing ``path`` is left untouched. Only a regular
    file is replaced: a symbolic link, FIFO, device or socket is :class:`SpecialFileError`
    (:func:`check_replaceable`).

    Parameters
    ----------
    path : str or path-like
        Target file (exactly this name: no extension is appended).
    write : callable
        Receives the open binary file.
    """
    target = _fspath(path, "path")
    directory = os.path.dirname(os.path.abspath(target))
    check_replaceable(target)
    if os.path.isdir(target):
        raise IsADirectoryError(f"cannot write {target!r}: it is a directory")
    if not os.path.isdir(directory):
        raise FileNotFoundError(f"cannot write {target!r}: directory {directory!r} does not "
                                "exist")
    mode = os.stat(target).st_mode & 0o777 if os.path.isfile(target) else 0o644
    fd, tmp = tempfile.mkstemp(dir=directory, prefix="." + os.path.basename(target) + ".",
                               suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    if isinstance(value, tuple):
        return [_jsonable(v) for v in value]
    return value


# ------------------------------------------------------------------------------------------------
# saving
def _params_for_file(model: Any) -> dict[str, Any]:
    from .baselines.tpgmm import TPGMM, obstacle_frames

    params = {k: _jsonable(v) for k, v in model.get_params().items()}
    if isinstance(model, TPGMM):
        if model.frames is not obstacle_frames:
            raise ValueError("only a TPGMM with the default frames (obstacle_frames) can be "
                             "saved; custom frame functions are code, not data")
        params["frames"] = "obstacle"
    for k, v in params.items():
        try:
            json.dumps(v, allow_nan=False)
        except (TypeError, ValueError):
            raise ValueError(f"hyper-parameter {k}={v!r} cannot be saved (not plain data)") from None
    return params


def save_model(model: Any, path: str | os.PathLike[str]) -> None:
    """Write a fitted estimator to ``path`` (``.npz``, exactly this name), atomically.

    Parameters
    ----------
    model : TPDMP, Linear2S, LWR2S, GPR1S, GPR2S or TPGMM
        A fitted estimator.
    path : str or path-like
    """
    name = type(model).__name__
    if name not in _ESTIMATORS or type(model) is not estimator_class(name):
        raise ValueError(f"save supports {sorted(_ESTIMATORS)}, got {name}")
    model._check_fitted()
    arrays: dict[str, np.ndarray] = {k: np.asarray(getattr(model, k), dtype=float) for k in _DATA}
    fitted: dict[str, Any] = {k: _jsonable(getattr(model, k)) for k in _FITTED}
    fitted.update({k: _jsonable(getattr(model, k)) for k in _PREPROCESSED if hasattr(model, k)})
    meta: dict[str, Any] = {"format": FORMAT, "version": VERSION, "class": name,
                            "params": _params_for_file(model), "fitted": fitted}
    if name in ("GPR1S", "GPR2S"):  # restored on load instead of re-running the optimizer
        meta["gp_hyperparameters"] = [
            {"signal_var": h.signal_var, "length_scale": h.length_scale, "noise_var": h.noise_var,
             "log_marginal_likelihood": h.log_marginal_likelihood, "at_bounds": list(h.at_bounds)}
            for h in model.hyperparameters_]
    names = getattr(model, "dof_names_", None)  # optional DOF labels (set by the CLI)
    if names:
        meta["dof_names"] = [str(n) for n in names]
    if name == "TPDMP":
        from .mixture import IDGMM, Mixture

        fitted.update({k: bool(getattr(model, k)) for k in _TPDMP_FLAGS})
        for prefix, obj in (("mix.", model.mixture_), ("init.", model.initial_mixture_)):
            for f in fields(Mixture):
                if f.name not in _INDEX_FIELDS:
                    arrays[prefix + f.name] = np.asarray(getattr(obj, f.name), dtype=float)
        if model.idgmm_ is not None:
            for f in fields(IDGMM):
                if f.name not in _INDEX_FIELDS:
                    arrays["idgmm." + f.name] = np.asarray(getattr(model.idgmm_, f.name),
                                                           dtype=float)
        for f_name in model.FITTED_ARRAYS:
            arrays["fit." + f_name] = np.asarray(getattr(model, f_name))
        meta["trace"] = {"betas": [float(b) for b in model.trace_.betas],
                         "n_iter": [int(n) for n in model.trace_.n_iter]}
    arrays["__meta__"] = np.array(json.dumps(meta, allow_nan=False))

    def write(fh: IO[bytes]) -> None:
        np.savez_compressed(fh, **arrays)  # type: ignore[arg-type]

    atomic_write(path, write)


# ------------------------------------------------------------------------------------------------
# reading .npy members safely
def _read_member(
    zf: zipfile.ZipFile, name: str, shape: tuple[int, ...] | None, kinds: str, budget: int,
) -> np.ndarray:
    """Read member ``name`` (``.npy``) of ``zf`` after checking its declared size and header.

    ``shape`` None accepts any shape within ``budget`` bytes; ``kinds`` are the accepted dtype
    kinds (e.g. ``'f'``, ``'fiu'``, ``'U'``). Raises ``ValueError`` naming the member.
    """
    try:
        info = zf.getinfo(name + ".npy")
    except KeyError:
        raise ValueError(f"member {name!r} is missing") from None
    if info.file_size > budget + _MAX_HEADER:
        raise ValueError(f"member {name!r} declares {info.file_size} bytes, more than the "
                         f"budget of {budget}")
    with zf.open(info) as fp:
        version = np.lib.format.read_magic(fp)
        if version == (1, 0):
            dshape, fortran, dtype = np.lib.format.read_array_header_1_0(
                fp, max_header_size=_MAX_HEADER)
        elif version == (2, 0):
            dshape, fortran, dtype = np.lib.format.read_array_header_2_0(
                fp, max_header_size=_MAX_HEADER)
        else:
            raise ValueError(f"member {name!r} has an unsupported .npy version {version}")
        if dtype.hasobject or dtype.kind not in kinds or dtype.fields is not None:
            raise ValueError(
                f"member {name!r} has dtype {dtype}: tpdmp reads only plain "
                f"{'numeric' if 'U' not in kinds else 'text'} arrays and never unpickles "
                "Python objects")
        if shape is not None and tuple(dshape) != shape:
            raise ValueError(f"member {name!r} has shape {tuple(dshape)}, expected {shape}")
        count = math.prod(dshape)
        nbytes = count * dtype.itemsize
        if nbytes > budget:
            raise ValueError(f"member {name!r} declares {nbytes} bytes of data, more than the "
                             f"budget of {budget}")
        data = fp.read(nbytes)
        if len(data) != nbytes:
            raise ValueError(f"member {name!r} is truncated")
        if fp.read(1):  # also makes zipfile check the CRC
            raise ValueError(f"member {name!r} has trailing data")
    arr = np.frombuffer(data, dtype=dtype, count=count)
    return arr.reshape(dshape, order="F" if fortran else "C").copy()


def _read_zip(path: str | os.PathLike[str], what: str, error: type[ValueError],
              reader: Callable[[zipfile.ZipFile], Any], opened: IO[bytes] | None = None) -> Any:
    """Open ``path`` (a regular file or standard input, :func:`open_input`) as a zip and run
    ``reader``; every failure becomes ``error``. ``opened``: ``path`` already opened."""
    p = _fspath(path, "path")
    fh = open_input(p, what, error) if opened is None else opened
    try:
        with fh:
            head = fh.read(6)
            fh.seek(0)
            if head.startswith(b"\x93NUMPY"):
                raise error(f"a single .npy array, not a readable {what} (.npz)")
            if not head.startswith(b"PK"):
                raise error(f"not a readable {what} (not an .npz archive)")
            with zipfile.ZipFile(fh) as zf:
                return reader(zf)
    except error as exc:
        raise error(f"{p!r}: {exc}") from None
    except Exception as exc:  # noqa: BLE001 - every failure is reported as the named error
        raise error(f"{p!r} is a corrupted or invalid {what} ({type(exc).__name__}: {exc})"
                    ) from None


# ------------------------------------------------------------------------------------------------
# loading models
def _meta(zf: zipfile.ZipFile) -> dict[str, Any]:
    if "__meta__.npy" not in zf.namelist():
        raise ModelFileError("not a tpdmp model file (no tpdmp metadata)")
    raw = _read_member(zf, "__meta__", (), "U", 4 * MAX_META_CHARS)
    text = str(raw[()])

    def no_constants(token: str) -> None:
        raise ValueError(f"metadata contains {token}")

    meta = json.loads(text, parse_constant=no_constants)
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise ModelFileError("not a tpdmp model file (no tpdmp metadata)")
    version = meta.get("version")
    if type(version) is not int or version not in _READABLE_VERSIONS:
        raise ModelFileError(f"model file format version {version!r} is not supported (this "
                             f"tpdmp reads versions {list(_READABLE_VERSIONS)})")
    allowed = {"format", "version", "class", "params", "fitted", "trace", "dof_names",
               "gp_hyperparameters"}
    if not set(meta) <= allowed:
        raise ValueError(f"unknown metadata keys {sorted(set(meta) - allowed)}")
    if meta.get("class") not in _ESTIMATORS:
        raise ValueError(f"unknown model class {meta.get('class')!r}")
    return meta


def _is_int(v: Any) -> bool:
    return type(v) is int


def _is_number(v: Any) -> bool:
    return type(v) in (int, float) and math.isfinite(v)


def _check_params(cls: type, params: Any) -> dict[str, Any]:
    """Types of the saved hyper-parameters against the constructor defaults (values: by fit)."""
    if not isinstance(params, dict):
        raise ValueError("params must be a mapping")
    defaults = cls().get_params()
    # written before these parameters existed: demos not smoothed, no terminal correction
    for name, before in (("smoothing", None), ("terminal_correction", False)):
        if name in defaults and name not in params:
            params = {**params, name: before}
    if set(params) != set(defaults):
        raise ValueError(f"the hyper-parameters {sorted(params)} are not {cls.__name__}'s "
                         f"{sorted(defaults)} (saved by another tpdmp version?)")
    out = dict(params)
    for k, v in params.items():
        d = defaults[k]
        if isinstance(d, bool):
            ok = isinstance(v, bool)
        elif callable(d):  # TPGMM frames
            ok = v == "obstacle"
            out[k] = d
        else:  # plain data; the values are checked by the estimator's own validation
            ok = v is None or isinstance(v, str) or _is_number(v) or (
                isinstance(v, list) and len(v) <= 10_000 and all(_is_number(x) for x in v))
            ok = ok and (not isinstance(d, (int, float)) or not isinstance(v, bool))
        if not ok:
            raise ValueError(f"hyper-parameter {k}={v!r} has the wrong type")
    return out


def _check_fitted_sizes(fitted: Any, version: int) -> dict[str, Any]:
    if not isinstance(fitted, dict):
        raise ValueError("fitted must be a mapping")
    known = set(_FITTED) | set(_TPDMP_FLAGS) | set(_PREPROCESSED)
    if not set(fitted) <= known or not set(_FITTED) <= set(fitted):
        raise ValueError(f"fitted keys {sorted(fitted)} are not {sorted(known)}")
    for k in ("n_demos_", "n_dofs_", "n_task_dims_", "n_steps_"):
        if not _is_int(fitted[k]) or fitted[k] < 1:
            raise ValueError(f"{k} must be a positive integer, got {fitted[k]!r}")
    if fitted["n_demos_"] < 2 or fitted["n_steps_"] < 3:
        raise ValueError("a model needs >= 2 demos of >= 3 samples")
    if not _is_number(fitted["duration_"]) or fitted["duration_"] <= 0:
        raise ValueError(f"duration_ must be > 0, got {fitted['duration_']!r}")
    for name, before in _TPDMP_FLAGS.items():
        v = fitted.get(name, before)
        if not isinstance(v, bool):
            raise ValueError(f"{name} must be a boolean, got {v!r}")
    _check_preprocessed(fitted)
    return fitted


def _check_preprocessed(fitted: dict[str, Any]) -> None:
    """``noise_std_`` (finite, >= 0) and ``smoothed_dofs_`` (booleans), one per DOF, if present."""
    B = fitted["n_dofs_"]
    sigma = fitted.get("noise_std_", [0.0] * B)
    if not (isinstance(sigma, list) and len(sigma) == B
            and all(_is_number(v) and v >= 0 for v in sigma)):
        raise ValueError(f"noise_std_ must be {B} finite numbers >= 0")
    done = fitted.get("smoothed_dofs_", [False] * B)
    if not (isinstance(done, list) and len(done) == B and all(isinstance(v, bool) for v in done)):
        raise ValueError(f"smoothed_dofs_ must be {B} booleans")


def _component_counts(zf: zipfile.ZipFile, fitted: dict[str, Any]) -> tuple[int, int]:
    """``n_components_`` and ``n_input_components_`` of a TPDMP file (0-d integer members)."""
    out = []
    for name in ("n_components_", "n_input_components_"):
        v = _read_member(zf, "fit." + name, (), "iu", 8)
        k = int(v[()])
        if not 1 <= k <= fitted["n_steps_"]:
            raise ValueError(f"{name} = {k} is not in [1, n_steps_]")
        out.append(k)
    return out[0], out[1]


def _tpdmp_shapes(fitted: dict[str, Any], params: dict[str, Any], K: int, W: int,
                  ) -> dict[str, tuple[int, ...] | None]:
    """Expected shapes of the TPDMP members from the sizes and hyper-parameters."""
    from .model import TPDMP

    B, M, D_T = fitted["n_dofs_"], fitted["n_demos_"], fitted["n_task_dims_"]
    n = fitted["n_steps_"]
    goal = bool(fitted.get("goal_as_task_param_", False))
    D = 2 + D_T + goal
    known: dict[str, tuple[int, ...]] = {
        "task_center_": (D_T,), "task_scale_": (D_T,), "forcing_scale_": (B,),
        "goal_scale_": (B,), "forcing_table_": (n, 1 + D_T + M, B),
        "goal_table_": (1 + D_T + M, B), "extrapolation_weight_": (B,)}
    shapes: dict[str, tuple[int, ...] | None] = {
        "fit." + k: v for k, v in known.items() if k in TPDMP.FITTED_ARRAYS}
    for name in TPDMP.FITTED_ARRAYS:  # arrays this reader has no shape rule for: any shape
        if name not in ("n_components_", "n_input_components_"):
            shapes.setdefault("fit." + name, None)
    for p in ("mix.", "init."):
        shapes.update({p + "log_phi": (B, M), p + "log_pi": (B, M, K),
                       p + "means": (B, M, K, D), p + "covariances": (B, M, K, D, D)})
    if params["incomplete_data"]:
        Do = 1 + D_T + (goal and bool(params["goal_in_idgmm"]))
        shapes.update({"idgmm.log_pi": (W,), "idgmm.means": (B, W, Do),
                       "idgmm.variances": (B, W, Do)})
    return shapes


def _check_log_weights(a: FloatArray, name: str) -> None:
    if np.any(a > 1e-12):
        raise ValueError(f"{name} are not log-probabilities")
    total = np.log(np.sum(np.exp(a), axis=-1))
    if np.any(np.abs(total) > 1e-6):
        raise ValueError(f"{name} do not sum to one")


def _check_covariances(S: FloatArray, name: str) -> None:
    scale = np.max(np.abs(S), axis=(-2, -1), keepdims=True)
    if np.any(np.abs(S - np.swapaxes(S, -1, -2)) > 1e-9 * scale):
        raise ValueError(f"{name} are not symmetric")
    np.linalg.cholesky(S)  # LinAlgError -> ModelFileError: not positive definite


def _restore_tpdmp(model: Any, arrays: dict[str, FloatArray], meta: dict[str, Any],
                   K: int, W: int) -> None:
    from .mixture import IDGMM, DAEMTrace, Mixture

    fitted = meta["fitted"]
    for name, before in _TPDMP_FLAGS.items():
        setattr(model, name, bool(fitted.get(name, before)))
    model._validate_params()
    model._betas()
    for name in ("task_scale_", "forcing_scale_", "goal_scale_"):
        if "fit." + name in arrays and np.any(arrays["fit." + name] <= 0):
            raise ValueError(f"fit.{name} must be > 0")
    lam = arrays.get("fit.extrapolation_weight_")
    if lam is not None and not np.all((lam >= 0) & (lam <= 1)):
        raise ValueError("fit.extrapolation_weight_ must be in [0, 1]")
    for name in model.FITTED_ARRAYS:
        if name not in ("n_components_", "n_input_components_"):
            setattr(model, name, arrays["fit." + name])
    model.n_components_, model.n_input_components_ = np.array(K), np.array(W)
    D_T, goal = fitted["n_task_dims_"], model.goal_as_task_param_
    mixes = []
    for p in ("mix.", "init."):
        for f in ("log_phi", "log_pi"):
            _check_log_weights(arrays[p + f], p + f)
        _check_covariances(arrays[p + "covariances"], p + "covariances")
        mixes.append(Mixture(arrays[p + "log_phi"], arrays[p + "log_pi"], arrays[p + "means"],
                             arrays[p + "covariances"], np.arange(1, 1 + D_T + goal)))
    idg = None
    if model.incomplete_data:
        _check_log_weights(arrays["idgmm.log_pi"], "idgmm.log_pi")
        if np.any(arrays["idgmm.variances"] <= 0):
            raise ValueError("idgmm.variances must be > 0")
        Do = arrays["idgmm.means"].shape[-1]
        idg = IDGMM(arrays["idgmm.log_pi"], arrays["idgmm.means"], arrays["idgmm.variances"],
                    np.arange(Do))
    trace = meta.get("trace")
    if not (isinstance(trace, dict) and set(trace) == {"betas", "n_iter"}
            and isinstance(trace["betas"], list) and isinstance(trace["n_iter"], list)
            and len(trace["betas"]) == len(trace["n_iter"]) <= 100_000
            and all(_is_number(b) for b in trace["betas"])
            and all(_is_int(n) and n >= 0 for n in trace["n_iter"])):
        raise ValueError("trace must hold equal-length lists 'betas' and 'n_iter'")
    model.initial_mixture_ = mixes[1]
    model.idgmm_ = idg
    model.trace_ = DAEMTrace(betas=list(trace["betas"]), n_iter=list(trace["n_iter"]))
    model._set_mixture(mixes[0])
    model.reproduction_errors_ = model.reproduction_errors()


def _load(zf: zipfile.ZipFile) -> Any:
    meta = _meta(zf)
    cls = estimator_class(meta["class"])
    params = _check_params(cls, meta.get("params"))
    fitted = _check_fitted_sizes(meta.get("fitted"), meta["version"])
    M, n, B, D_T = (fitted[k] for k in ("n_demos_", "n_steps_", "n_dofs_", "n_task_dims_"))
    shapes: dict[str, tuple[int, ...] | None] = {
        "positions_": (M, n, B), "task_params_": (M, D_T), "goals_": (M, B)}
    K = W = 0
    if meta["class"] == "TPDMP":
        K, W = _component_counts(zf, fitted)
        shapes.update(_tpdmp_shapes(fitted, params, K, W))
    total = 8 * sum(math.prod(s) for s in shapes.values() if s is not None)
    if total > MAX_FILE_BYTES:
        raise ValueError(f"the metadata declares {total} bytes of arrays, more than the budget "
                         f"of {MAX_FILE_BYTES}")
    arrays = {}
    for name, shape in shapes.items():
        budget = MAX_FILE_BYTES - total if shape is None else 8 * math.prod(shape)
        a = _read_member(zf, name, shape, "f", budget).astype(float)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"member {name!r} contains NaN or infinite values")
        arrays[name] = a
    model = cls(**params)
    X = arrays["positions_"]
    check_demos(list(X))
    T = check_task_params(arrays["task_params_"], M, "task_params_")
    G = check_max_abs(arrays["goals_"], "goals_")
    duration = float(fitted["duration_"])
    if meta["class"] == "TPGMM":
        model._fit_resampled(X, T, duration, G)
        _restore_dof_names(model, meta)
        return model
    model._check_dmp_constants()
    model._set_training_data(X, T, duration, G)
    if meta["class"] == "TPDMP":
        _restore_tpdmp(model, arrays, meta, K, W)
    else:
        if meta["class"] in ("GPR1S", "GPR2S"):
            model._restored_hyperparameters = _gp_hyperparameters(meta, float(model.nu))
        try:
            model._fit_forcing()
        finally:
            model.__dict__.pop("_restored_hyperparameters", None)
        if meta["class"] in ("GPR1S", "GPR2S") and \
                len(model.hyperparameters_) != len(meta["gp_hyperparameters"]):
            raise ValueError("the number of GP hyper-parameter sets does not match the model")
    model._check_fit_result()
    if "noise_std_" in fitted:
        model.noise_std_ = np.array(fitted["noise_std_"], dtype=float)
    if "smoothed_dofs_" in fitted:
        model.smoothed_dofs_ = np.array(fitted["smoothed_dofs_"], dtype=bool)
    _restore_dof_names(model, meta)
    return model


def _gp_hyperparameters(meta: dict[str, Any], nu: float) -> list[Any]:
    """The saved ML-II hyper-parameters of a GP baseline, validated."""
    from .baselines.gpr2s import GPHyperparameters

    raw = meta.get("gp_hyperparameters")
    keys = {"signal_var", "length_scale", "noise_var", "log_marginal_likelihood", "at_bounds"}
    if not isinstance(raw, list) or not 1 <= len(raw) <= 10_000:
        raise ValueError("gp_hyperparameters must be a non-empty list")
    out = []
    for h in raw:
        if not isinstance(h, dict) or set(h) != keys:
            raise ValueError(f"gp_hyperparameters entries need the keys {sorted(keys)}")
        pos = [h[k] for k in ("signal_var", "length_scale", "noise_var")]
        if not all(_is_number(v) and v > 0 for v in pos) or \
                not _is_number(h["log_marginal_likelihood"]):
            raise ValueError("GP hyper-parameters must be finite and positive")
        if not (isinstance(h["at_bounds"], list)
                and all(isinstance(b, str) and len(b) < 100 for b in h["at_bounds"])):
            raise ValueError("at_bounds must be a list of strings")
        out.append(GPHyperparameters(
            signal_var=float(pos[0]), length_scale=float(pos[1]), noise_var=float(pos[2]), nu=nu,
            log_marginal_likelihood=float(h["log_marginal_likelihood"]),
            at_bounds=tuple(h["at_bounds"])))
    return out


def _restore_dof_names(model: Any, meta: dict[str, Any]) -> None:
    names = meta.get("dof_names")
    if names is None:
        return
    if not (isinstance(names, list) and len(names) == model.n_dofs_
            and all(isinstance(n, str) and len(n) <= 200 for n in names)):
        raise ValueError(f"dof_names must be {model.n_dofs_} short strings")
    model.dof_names_ = names


def load_model(path: str | os.PathLike[str]) -> Any:
    """Read a model written by :func:`save_model`.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    TPDMP, Linear2S, LWR2S, GPR1S, GPR2S or TPGMM

    Raises
    ------
    ModelFileError
        (a ``ValueError``) if the file is missing, not a tpdmp model, of another format version,
        corrupted, larger than the budget, or holds values ``fit`` would never produce.
    """
    return _read_zip(path, "tpdmp model file", ModelFileError, _load)


def save(model: Any, path: str | os.PathLike[str]) -> None:
    """Save a fitted model (alias of :func:`save_model`).

    Parameters
    ----------
    model : TPDMP, Linear2S, LWR2S, GPR1S, GPR2S or TPGMM
        A fitted estimator.
    path : str or path-like
        Target file, exactly this name (no extension is appended); written to a temporary
        file next to it and renamed, so an interrupted save leaves an existing file intact.
    """
    save_model(model, path)


def load(path: str | os.PathLike[str]) -> Any:
    """Load a model saved with :func:`save` or ``model.save`` (alias of :func:`load_model`).

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    TPDMP, Linear2S, LWR2S, GPR1S, GPR2S or TPGMM

    Raises
    ------
    ModelFileError
        (a ``ValueError``) if the file is missing, not a tpdmp model, corrupted, too large or
        holds values ``fit`` would never produce.
    """
    return load_model(path)


# ------------------------------------------------------------------------------------------------
# demonstration files
class DemoSet(NamedTuple):
    """Demonstrations as read by :func:`read_demos` (the arguments of ``fit``).

    Attributes
    ----------
    demos : list of ndarray, each shape (n_steps_o, n_dofs)
    task_params : ndarray, shape (n_demos, n_task_dims), or None
    times : list of ndarray, each shape (n_steps_o,), or None
        Time stamps (strictly increasing); None: each demo spans one second.
    goals : ndarray, shape (n_demos, n_dofs), or None
        None: the last sample of each demo is its goal.
    dof_names : list of str
        Column names of the DOFs (CSV) or ``x0, x1, ...``.
    """

    demos: list[FloatArray]
    task_params: FloatArray | None
    times: list[FloatArray] | None
    goals: FloatArray | None
    dof_names: list[str]


def _validated(ds: DemoSet) -> DemoSet:
    demos, times = check_demos(ds.demos, ds.times)
    n_dofs = demos[0].shape[1]
    tp = None if ds.task_params is None else check_task_params(ds.task_params, len(demos))
    goals = None
    if ds.goals is not None:
        goals = np.asarray(ds.goals, dtype=float)
        goals = goals[:, None] if goals.ndim == 1 else goals
        if goals.shape != (len(demos), n_dofs) or not np.all(np.isfinite(goals)):
            raise ValueError(f"goals must be finite, shape (n_demos, n_dofs) = "
                             f"{(len(demos), n_dofs)}, got {goals.shape}")
        check_max_abs(goals, "goals")
    names = list(ds.dof_names) if ds.dof_names else [f"x{j}" for j in range(n_dofs)]
    if len(names) != n_dofs:
        raise ValueError(f"dof_names must have {n_dofs} entries, got {len(names)}")
    if len(set(names)) != len(names):  # a CSV with them could not be read back
        raise ValueError(f"dof_names must be distinct, got {names}")
    return DemoSet(demos, tp, times, goals, names)


_NPZ_KEYS = ("task_params", "goals", "dof_names")


def _read_demo_npz(zf: zipfile.ZipFile) -> DemoSet:
    names = [n[:-4] if n.endswith(".npy") else n for n in zf.namelist()]
    budget = [MAX_FILE_BYTES]

    def get(name: str, kinds: str = "fiub") -> np.ndarray:
        a = _read_member(zf, name, None, kinds, budget[0])
        budget[0] -= a.nbytes
        return a

    n_demos = sum(1 for k in names if k.startswith("demo_"))
    expected = {f"demo_{i}" for i in range(n_demos)}
    if {k for k in names if k.startswith("demo_")} != expected:
        raise DemoFileError("demos must be stored as demo_0, demo_1, ... (consecutive)")
    time_keys = {f"time_{i}" for i in range(n_demos)}
    unknown = set(names) - expected - time_keys - set(_NPZ_KEYS) - {"demos"}
    if "__meta__" in unknown:
        raise DemoFileError("a tpdmp model file, not a demo file (load it with tpdmp.load)")
    if unknown:
        raise DemoFileError(f"unknown member(s) {sorted(unknown)}; the layout is demo_0, "
                            "demo_1, ..., optional time_0, ..., task_params, goals, dof_names")
    if "demos" in names:  # legacy layout: one (n_demos, n_steps, n_dofs) array
        if n_demos:
            raise DemoFileError("use either 'demos' or 'demo_0', 'demo_1', ..., not both")
        arr = get("demos")
        if arr.ndim != 3:
            raise DemoFileError(f"'demos' must have shape (n_demos, n_steps, n_dofs), got "
                                f"{arr.shape}")
        demos = list(arr.astype(float))
    else:
        if not n_demos:
            raise DemoFileError("no demonstrations (arrays demo_0, demo_1, ...)")
        demos = [get(f"demo_{i}").astype(float) for i in range(n_demos)]
    present = time_keys & set(names)
    if present and present != {f"time_{i}" for i in range(len(demos))}:
        raise DemoFileError("give time stamps for every demo (time_0, time_1, ...) or for none")
    times = ([as_seconds(get(f"time_{i}", "fiumM"), f"time_{i}") for i in range(len(demos))]
             if present else None)
    tp = get("task_params").astype(float) if "task_params" in names else None
    goals = get("goals").astype(float) if "goals" in names else None
    dof_names: list[str] = []
    if "dof_names" in names:
        dof_names = [str(v) for v in get("dof_names", "U").ravel()]
    return DemoSet(demos, tp, times, goals, dof_names)


def _cell(value: str, line: int, column: str) -> float:
    try:
        v = float(value)
    except ValueError:
        raise DemoFileError(f"line {line}, column {column!r}: {value!r} is not a number") from None
    if not math.isfinite(v):
        raise DemoFileError(f"line {line}, column {column!r}: {value!r} is NaN or infinite")
    if abs(v) > MAX_ABS_VALUE:
        raise DemoFileError(f"line {line}, column {column!r}: {value!r} is beyond "
                            f"{MAX_ABS_VALUE:g} in magnitude (MAX_ABS_VALUE): rescale the data")
    return v


def _time_cells(grp: list[tuple[int, list[str]]], j: int, column: str) -> FloatArray:
    """Time stamps of one demo in seconds: numbers, or ISO 8601 date-times (relative to the
    demo's first sample); strictly increasing (else the line is named)."""
    first = grp[0][1][j].strip()
    try:
        float(first)
        dates = False
    except ValueError:
        dates = True
    if not dates:
        t = np.array([_cell(r[j], line, column) for line, r in grp])
    else:
        stamps = []
        for line, r in grp:
            v = r[j].strip()
            try:
                float(v)
            except ValueError:
                pass
            else:
                raise DemoFileError(f"line {line}, column {column!r}: {v!r} is a number, the "
                                    "demo's first time stamp a date-time; use one of them")
            try:
                d = np.datetime64(v)
            except ValueError:
                raise DemoFileError(f"line {line}, column {column!r}: {v!r} is neither a number "
                                    "(seconds) nor an ISO 8601 date-time") from None
            if np.isnat(d):
                raise DemoFileError(f"line {line}, column {column!r}: {v!r} is not a time")
            stamps.append(d)
        t = np.array(stamps)
        t = (t - t[0]) / np.timedelta64(1, "s")
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise DemoFileError(f"line {grp[i][0]}, column {column!r}: time {grp[i][1][j].strip()!r} "
                            f"is not after the previous sample's {grp[i - 1][1][j].strip()!r} "
                            "(time stamps must be strictly increasing within a demo)")
    return t


def _is_task_column(name: str) -> bool:
    """``task...`` or ``T``, ``T0``, ``T1``, ... (the paper's symbol)."""
    return name.startswith("task") or (name[:1] == "T" and name[1:].isdigit()) or name == "T"


def _is_time_column(name: str) -> bool:
    """``t``, ``time`` or ``timestamp`` (the last two in any case; ``T`` is a task column)."""
    return name == "t" or name.lower() in ("time", "timestamp")


def _csv_records(text: str, label: str) -> Iterator[tuple[int, list[str]]]:
    """``(line, fields)`` of every record that is not empty or a ``#`` comment, one at a time
    (the header is checked before the rows are parsed); CSV errors name their line."""
    reader = csv.reader(io.StringIO(text))
    while True:
        try:
            r = next(reader)
        except StopIteration:
            return
        except csv.Error as exc:
            if "field limit" in str(exc):
                raise DemoFileError(f"{label}, line {reader.line_num}: a field is longer than "
                                    f"the CSV field limit of {csv.field_size_limit()} characters; "
                                    "is this a CSV demo file?") from None
            raise DemoFileError(f"{label}, line {reader.line_num}: not valid CSV ({exc})"
                                ) from None
        if r and not r[0].lstrip().startswith("#"):
            yield reader.line_num, r


def _read_demo_csv(text: str, label: str) -> DemoSet:
    rows = _csv_records(text, label)
    first = next(rows, None)
    if first is None:
        raise DemoFileError(f"{label} is empty")
    hline, header = first
    header = [h.strip() for h in header]
    where = f"{label}, line {hline} (the header)"
    if "demo" not in header:
        raise DemoFileError(f"{where} needs a 'demo' column, got {header}")
    if len(set(header)) != len(header):
        raise DemoFileError(f"{where}: duplicated column names in {header}")
    i_demo = header.index("demo")
    time_cols = [j for j, h in enumerate(header) if _is_time_column(h)]
    if len(time_cols) > 1:
        raise DemoFileError(f"{where}: more than one time column "
                            f"{[header[j] for j in time_cols]} (t, time, timestamp)")
    i_t = time_cols[0] if time_cols else None
    task_cols = [j for j, h in enumerate(header) if _is_task_column(h)]
    goal_cols = [j for j, h in enumerate(header) if h.startswith("goal")]
    dof_cols = [j for j, h in enumerate(header)
                if j != i_demo and j != i_t and j not in task_cols and j not in goal_cols]
    if not dof_cols:
        raise DemoFileError(f"{where}: no position columns in {header}")
    if len(dof_cols) > MAX_DOFS:
        raise DemoFileError(f"{where}: {len(dof_cols)} position columns, more than the limit of "
                            f"{MAX_DOFS} DOFs (MAX_DOFS)")
    if goal_cols and len(goal_cols) != len(dof_cols):
        raise DemoFileError(f"{where}: {len(goal_cols)} goal columns for {len(dof_cols)} DOFs")
    groups: dict[str, list[tuple[int, list[str]]]] = {}
    for line, r in rows:
        if len(r) != len(header):
            raise DemoFileError(f"{label}, line {line}: {len(r)} fields, the header has "
                                f"{len(header)}")
        grp = groups.setdefault(r[i_demo].strip(), [])
        if len(grp) == MAX_SAMPLES:
            raise DemoFileError(f"{label}, line {line}: demo {r[i_demo].strip()!r} has more than "
                                f"{MAX_SAMPLES} samples (MAX_SAMPLES)")
        grp.append((line, r))
    demos: list[FloatArray] = []
    times: list[FloatArray] = []
    tps: list[FloatArray] = []
    goals: list[FloatArray] = []
    value_cols = [j for j in range(len(header)) if j != i_demo and j != i_t]
    col = {j: c for c, j in enumerate(value_cols)}
    for key, grp in groups.items():
        try:  # the cells' errors name their line and column; add the file
            vals = np.array([[_cell(r[j], line, header[j]) for j in value_cols]
                             for line, r in grp]).reshape(len(grp), len(value_cols))
            if i_t is not None:
                times.append(_time_cells(grp, i_t, header[i_t]))
        except DemoFileError as exc:
            raise DemoFileError(f"{label}, {exc}") from None
        demos.append(vals[:, [col[j] for j in dof_cols]])
        for cols, out, what in ((task_cols, tps, "task"), (goal_cols, goals, "goal")):
            if cols:
                v = vals[:, [col[j] for j in cols]]
                if np.any(v != v[:1]):
                    i = int(np.flatnonzero(np.any(v != v[:1], axis=1))[0])
                    raise DemoFileError(f"{label}, line {grp[i][0]}: the {what} columns of demo "
                                        f"{key!r} change within the demo (its first line is "
                                        f"{grp[0][0]})")
                out.append(v[0])
        if len(grp) < 3:
            raise DemoFileError(f"{label}, line {grp[0][0]}: demo {key!r} has {len(grp)} "
                                "sample(s), at least 3 are needed")
    try:
        return DemoSet(demos, np.array(tps) if tps else None, times or None,
                       np.array(goals) if goals else None, [header[j] for j in dof_cols])
    except ValueError as exc:  # pragma: no cover - shapes are consistent by construction
        raise DemoFileError(f"{label}: {exc}") from None


def read_demos(path: str | os.PathLike[str]) -> DemoSet:
    """Read demonstrations from an ``.npz`` or ``.csv`` file (detected from the content).

    **NPZ layout** (``numpy.savez``; plain numeric arrays, never pickled objects):

    * ``demo_0``, ``demo_1``, ... : positions, shape (n_steps_o, n_dofs); lengths may differ;
    * ``time_0``, ``time_1``, ... (optional, all or none): time stamps, shape (n_steps_o,),
      strictly increasing, in seconds (``datetime64`` arrays: seconds since the demo's first
      sample; ``timedelta64``: converted to seconds); without them each demo spans one second;
    * ``task_params`` (optional here, required by ``fit``): shape (n_demos, n_task_dims) or
      (n_demos,);
    * ``goals`` (optional): shape (n_demos, n_dofs); default each demo's last sample;
    * ``dof_names`` (optional): strings, shape (n_dofs,).

    A single array ``demos`` of shape (n_demos, n_steps, n_dofs) is accepted instead of the
    ``demo_*`` arrays. Unknown members are an error (they are usually typos).

    **CSV layout**: one row per sample, comma-separated, a header line, ``#`` comment lines:

    * ``demo``: which demonstration the row belongs to (any label; rows of one demo in time
      order; demos ordered by first appearance);
    * ``t``, ``time`` or ``timestamp`` (optional; the last two in any case): time stamps in
      seconds, or ISO 8601 date-times (``2024-05-01T12:00:00.250``; seconds since the demo's
      first sample), strictly increasing within a demo;
    * columns named ``task...`` or ``T``, ``T0``, ``T1``, ...: task parameters (constant
      within a demo);
    * columns starting with ``goal`` (optional, one per DOF): the demo's goal (constant);
    * every other column: one DOF of the position, in column order (the header gives the
      DOF names).

    Every error names its line. Limits (:mod:`tpdmp.validation`): files of at most
    ``MAX_FILE_BYTES`` (1 GiB, checked with ``stat`` before reading), at most ``MAX_DOFS``
    (1000) DOFs and ``MAX_SAMPLES`` (1e6) samples per demo; a CSV field is at most the
    :mod:`csv` module's field limit (131072 characters by default).

    Only regular files are read (a FIFO, a device such as ``/dev/zero`` or a socket is a
    :class:`DemoFileError`), and standard input: ``/dev/stdin`` is read once, completely, and
    then recognised as NPZ or CSV (``cat demos.csv | tpdmp fit /dev/stdin -o m.npz``).

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    DemoSet
        ``demos``, ``task_params``, ``times``, ``goals``, ``dof_names``.

    Raises
    ------
    DemoFileError
        (a ``ValueError``) naming the file and what is wrong.
    """
    p = _fspath(path, "path")
    fh = open_input(p, "demo file", DemoFileError)
    head = fh.read(4)
    fh.seek(0)
    if head.startswith(b"PK"):
        ds = _read_zip(p, "demo file", DemoFileError, _read_demo_npz, opened=fh)
    else:
        with fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
        if len(raw) > MAX_FILE_BYTES:  # grew after the size check
            raise DemoFileError(f"{p!r} is larger than {MAX_FILE_BYTES} bytes (MAX_FILE_BYTES)")
        try:
            text = raw.decode("utf-8-sig")
        except UnicodeDecodeError:
            raise DemoFileError(f"{p!r} is neither an .npz archive nor a UTF-8 CSV file") from None
        ds = _read_demo_csv(text, repr(p))
    try:
        return _validated(ds)
    except DemoFileError:
        raise
    except ValueError as exc:
        raise DemoFileError(f"{p!r}: {exc}") from None


def write_demos(
    path: str | os.PathLike[str], demos: Sequence[Any], task_params: Any = None,
    times: Sequence[Any] | None = None, goals: Any = None,
    dof_names: Sequence[str] | None = None, format: str | None = None,
) -> None:
    """Write demonstrations in the layout :func:`read_demos` reads (atomically).

    Parameters
    ----------
    path : str or path-like
        Written exactly under this name.
    demos : list of array_like, each shape (n_steps_o, n_dofs)
    task_params : array_like, shape (n_demos, n_task_dims), optional
    times : list of array_like, each shape (n_steps_o,), optional
    goals : array_like, shape (n_demos, n_dofs), optional
    dof_names : sequence of str, optional
        Default ``x0, x1, ...``.
    format : {'npz', 'csv'}, optional
        Default from the extension of ``path`` (``.csv`` -> CSV, anything else NPZ).
    """
    ds = _validated(DemoSet(list(demos) if not isinstance(demos, list) else demos,
                            None if task_params is None else np.asarray(task_params, float),
                            None if times is None else list(times), goals,
                            list(dof_names) if dof_names else []))
    fmt = format or ("csv" if _fspath(path, "path").lower().endswith(".csv") else "npz")
    if fmt not in ("npz", "csv"):
        raise ValueError(f"format must be 'npz' or 'csv', got {format!r}")
    reserved = [n for n in ds.dof_names
                if n == "demo" or _is_time_column(n) or n.startswith("goal")
                or _is_task_column(n)]
    if fmt == "csv" and reserved:
        raise ValueError(f"dof_names {reserved} are reserved CSV column names")

    def write_npz(fh: IO[bytes]) -> None:
        arrays: dict[str, np.ndarray] = {f"demo_{i}": d for i, d in enumerate(ds.demos)}
        if ds.times is not None:
            arrays.update({f"time_{i}": t for i, t in enumerate(ds.times)})
        if ds.task_params is not None:
            arrays["task_params"] = ds.task_params
        if ds.goals is not None:
            arrays["goals"] = ds.goals
        arrays["dof_names"] = np.array(ds.dof_names)
        np.savez_compressed(fh, **arrays)  # type: ignore[arg-type]

    def write_csv(fh: IO[bytes]) -> None:
        D_T = 0 if ds.task_params is None else ds.task_params.shape[1]
        header = ["demo"] + (["t"] if ds.times is not None else []) + ds.dof_names
        header += [f"task{j}" for j in range(D_T)]
        header += [f"goal{j}" for j in range(len(ds.dof_names))] if ds.goals is not None else []
        out = io.StringIO()
        w = csv.writer(out, lineterminator="\n")
        w.writerow(header)
        for o, d in enumerate(ds.demos):
            for i, row in enumerate(d):
                cells = [str(o)] + ([repr(float(ds.times[o][i]))] if ds.times is not None else [])
                cells += [repr(float(v)) for v in row]
                if ds.task_params is not None:
                    cells += [repr(float(v)) for v in ds.task_params[o]]
                if ds.goals is not None:
                    cells += [repr(float(v)) for v in ds.goals[o]]
                w.writerow(cells)
        fh.write(out.getvalue().encode())

    atomic_write(path, write_csv if fmt == "csv" else write_npz)
