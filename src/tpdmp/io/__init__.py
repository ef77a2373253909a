"""Files: fitted models (a versioned, pickle-free ``.npz``) and demonstrations (``.npz`` / ``.csv``).

Model files
-----------
A ``.npz`` (a zip of ``.npy`` members) holding plain numeric arrays, one JSON string
``__meta__`` and (format 3) one ``__digest__``. This module only frames, checks and writes
them; what is inside is each estimator's own state (its hooks ``_get_state`` /
``_from_state``, :mod:`tpdmp.estimators._state`), and it imports no estimator: the class named
in the file is found in the one registry, :mod:`tpdmp.core._registry`.

* ``__meta__``: format name, format version, estimator class, its hyper-parameters
  (``params``), the fitted sizes (``fitted``), the estimator's own metadata and (format 3) the
  manifest ``arrays``: ``{name: [dtype, shape]}`` of every array member;
* the arrays: what prediction needs, so :func:`load` never re-fits (format 3). Every
  estimator saves the resampled demonstrations (``positions_``), their task parameters and
  goals; :class:`~tpdmp.TPDMP` the learned mixture (``mix.*``), the embedded per-demo GMMs
  (``init.*``), the IDGMM (``idgmm.*``) and its fitted tables (``fit.*``); the two-step
  baselines their per-demo weights and regressor (``fit.demo_weights_``, ``fit.coef_`` /
  ``fit.local_params_`` / ``fit.alpha_``), GPR1S its posterior weights ``fit.alpha_``,
  TP-GMM its mixture (``fit.weights_``, ``fit.means_``, ``fit.covariances_``);
* ``__digest__`` (format 3): sha256 over the ``__meta__`` text and every array's name, dtype,
  shape and bytes, written at save and verified at load, so a value changed after saving is a
  :class:`ModelFileError`.

**Bounded load.** Format 3: the declared sizes (at most :data:`MAX_FILE_BYTES` of arrays) are
checked before anything is decompressed, and loading never fits (no EM, no least squares, no
GP solve, no matrix factorization larger than a model's own covariances): its checks are a few
passes over the saved arrays, memory linear in them. Format 2 (written by tpdmp before the
estimators saved themselves) is still read: TPDMP files as in format 3, the baselines by
re-running their deterministic fit from the saved demonstrations and GP hyper-parameters (no
optimizer), within :data:`tpdmp.estimators._state.MAX_LEGACY_GP_POINTS` (GPR1S conditions its GP on
``n_demos * n_steps`` points, an ``O(N^3)`` step) and :data:`tpdmp.estimators._state.MAX_LEGACY_EM_WORK`
(TP-GMM's EM); their members must be float64 / int64 (all tpdmp wrote); such files have no
digest, so their values are only checked against what ``fit`` derives from their
demonstrations (the bounds). Save them again to get a format-3 file.

Safety: :func:`save` writes a temporary file in the target directory and renames it over the
target (an interrupted save never leaves a half-written model; its temporary file is removed by
the next save to the same directory, see :func:`atomic_write`). :func:`load` never unpickles,
reads only the members the metadata calls for, checks every member's declared size, shape and
dtype *before* decompressing it, validates every value the way ``fit`` would, and raises
:class:`ModelFileError` (a ``ValueError``) for any problem.

Demonstration files
-------------------
See :func:`read_demos` for the two layouts (NPZ and CSV), and :func:`read_bag` for
demonstrations recorded in ROS bags (the optional extra ``bags``).

The package
-----------
The layer above :mod:`tpdmp.core` (it imports no estimator). Its public functions are defined
here, in ``tpdmp/io/__init__.py`` (so they are ``tpdmp.io.read_demos``, ``tpdmp.io.load``, ...);
the ROS-bag reader behind :func:`read_bag` is the private :mod:`tpdmp.io._bags`.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import math
import os
import re
import stat
import tempfile
import threading
import time
import zipfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import IO, Any, NamedTuple

import numpy as np

from ..core._errors import DemoFileError as DemoFileError
from ..core._errors import ModelFileError as ModelFileError
from ..core._registry import MODEL_CLASSES, registered_name
from ..core._registry import estimator_class as estimator_class  # re-exported (the CLI's old name)
from ..core.validation import (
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
#: format version written (3: the estimators' own fitted state and a digest; 2: the
#: demonstrations, from which load re-fitted the baselines; 1: the paper's TPDMP only)
VERSION = 3
_READABLE_VERSIONS = (2, 3)

# MAX_FILE_BYTES (from tpdmp.core.validation, with the other limits): the largest model / demo file
# that :func:`load` and :func:`read_demos` read, and the largest total size of its arrays
# (declared sizes are checked before anything is decompressed).
#: Largest ``__meta__`` JSON string (characters).
MAX_META_CHARS = 1 << 20
#: Most array members of a format-3 file.
MAX_MEMBERS = 1000
_MAX_HEADER = 4096  # bytes of a .npy header we accept
#: dtypes of the array members of a format-3 file
_DTYPES = ("<f8", "<i8", "|b1")
#: dtypes of the array members of a format-2 file (tpdmp wrote float64 and int64 only; either
#: byte order, the machine's)
_LEGACY_DTYPES = ("<f8", ">f8", "<i8", ">i8")
#: keys of ``__meta__`` that this module reads; the rest belongs to the estimator
_FRAME_KEYS = ("format", "version", "class", "params", "arrays")
#: temporary files of :func:`atomic_write`: ``.<target>.tpdmp-<pid>-<random>.tmp``
_TEMP_NAME = re.compile(r"\..+\.tpdmp-(\d+)-[A-Za-z0-9_]+\.tmp")
#: a temporary file of a process that no longer runs is removed once it is this old (seconds)
STALE_TEMP_AGE = 60.0


class SpecialFileError(ValueError):
    """An output path names a symbolic link, a FIFO, a device or a socket: tpdmp replaces only
    regular files (``--force`` replaced ``/dev/null`` or a link with a regular file)."""


class BagError(DemoFileError):
    """A ROS bag cannot be read as demonstrations (:func:`read_bag`): unreadable, an unsupported
    message type, time stamps that repeat, a TF chain that cannot be composed."""


class BagLookupError(BagError, KeyError):
    """A topic, TF frame, joint or task-table row that :func:`read_bag` was asked for is not
    in the bag (a ``KeyError`` and a :class:`DemoFileError`; the message lists what is there)."""

    def __str__(self) -> str:  # KeyError's str() would quote the message
        return str(self.args[0]) if self.args else ""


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


def _pid_runs(pid: int) -> bool:
    """Whether process ``pid`` runs (or may: no permission to ask counts as running)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return pid > 0
    return True


def _remove_stale_temp_files(directory: str) -> list[str]:
    """Remove the temporary files an interrupted :func:`atomic_write` left in ``directory``.

    Only our own: regular files (not symlinks) named ``.<target>.tpdmp-<pid>-<random>.tmp``,
    owned by this user, of a process ``pid`` that no longer runs, last written more than
    :data:`STALE_TEMP_AGE` seconds ago. A user's file never matches the name pattern.
    """
    removed: list[str] = []
    try:
        entries = list(os.scandir(directory))
    except OSError:
        return removed
    now = time.time()
    for entry in entries:
        m = _TEMP_NAME.fullmatch(entry.name)
        if m is None:
            continue
        try:
            st = entry.stat(follow_symlinks=False)
            if (not entry.is_file(follow_symlinks=False) or st.st_uid != os.geteuid()
                    or now - st.st_mtime <= STALE_TEMP_AGE or _pid_runs(int(m.group(1)))):
                continue
            os.unlink(entry.path)
            removed.append(entry.name)
        except OSError:
            continue
    return removed


def atomic_write(path: str | os.PathLike[str], write: Callable[[IO[bytes]], object]) -> None:
    """Write a file through ``write(fh)`` into a temporary file next to ``path``, then rename.

    The target is replaced only after the data is complete and flushed to disk; on any error
    the temporary file is removed and an existing ``path`` is left untouched. Only a regular
    file is replaced: a symbolic link, FIFO, device or socket is :class:`SpecialFileError`
    (:func:`check_replaceable`). The temporary
    file is ``.<name>.tpdmp-<pid>-<random>.tmp``; one left by a process killed during a write
    (``kill -9``) is removed by the next write to the same directory once that process is
    gone and the file is :data:`STALE_TEMP_AGE` seconds old. The age (since the file was last
    written) protects a live save whose process this one cannot see (another machine on a
    shared folder, another PID namespace): the writer appends to it as it compresses.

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
    _remove_stale_temp_files(directory)
    mode = os.stat(target).st_mode & 0o777 if os.path.isfile(target) else 0o644
    fd, tmp = tempfile.mkstemp(dir=directory, suffix=".tmp",
                               prefix=f".{os.path.basename(target)}.tpdmp-{os.getpid()}-")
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


# ------------------------------------------------------------------------------------------------
# saving
def _digest(meta_text: str, arrays: Mapping[str, np.ndarray]) -> str:
    """sha256 over the metadata text and every array's name, dtype, shape and bytes."""
    h = hashlib.sha256()
    h.update(b"tpdmp-model-digest\0" + meta_text.encode())
    for name in sorted(arrays):
        a = np.asarray(arrays[name])
        h.update(f"\0{name}\0{a.dtype.str}\0{list(a.shape)}\0".encode())
        h.update(a.tobytes(order="C"))
    return h.hexdigest()


def save_model(model: Any, path: str | os.PathLike[str]) -> None:
    """Write a fitted estimator to ``path`` (``.npz``, exactly this name), atomically.

    Parameters
    ----------
    model : TPDMP, Linear2S, LWR2S, GPR1S, GPR2S, TPGMM or tpdmp.estimators.pose.PoseDMP
        A fitted estimator.
    path : str or path-like
    """
    name = registered_name(type(model))
    if name is None:
        raise ValueError(f"save supports {sorted(MODEL_CLASSES)}, got {type(model).__name__}")
    params, state, own = model._get_state()
    for k, v in params.items():
        try:
            json.dumps(v, allow_nan=False)
        except (TypeError, ValueError):
            raise ValueError(f"hyper-parameter {k}={v!r} cannot be saved (not plain data)") from None
    arrays: dict[str, np.ndarray] = {}
    for k, v in state.items():
        a = np.asarray(v)
        a = a.astype({"f": "<f8", "i": "<i8", "u": "<i8", "b": "|b1"}[a.dtype.kind], order="C")
        arrays[k] = a
    clash = set(own) & set(_FRAME_KEYS)
    if clash or any(k.startswith("__") for k in arrays):
        raise ValueError(f"{name}._get_state uses reserved names {sorted(clash)}")
    meta: dict[str, Any] = {"format": FORMAT, "version": VERSION, "class": name,
                            "params": params, **own,
                            "arrays": {k: [a.dtype.str, list(a.shape)] for k, a in arrays.items()}}
    text = json.dumps(meta, allow_nan=False)
    members = dict(arrays, __meta__=np.array(text), __digest__=np.array(_digest(text, arrays)))

    def write(fh: IO[bytes]) -> None:
        np.savez_compressed(fh, **members)  # type: ignore[arg-type]

    atomic_write(path, write)


# ------------------------------------------------------------------------------------------------
# reading .npy members safely
def _read_member(
    zf: zipfile.ZipFile, name: str, shape: tuple[int, ...] | None, kinds: str, budget: int,
    dtype: str | tuple[str, ...] | None = None,
) -> np.ndarray:
    """Read member ``name`` (``.npy``) of ``zf`` after checking its declared size and header.

    ``shape`` None accepts any shape within ``budget`` bytes; ``kinds`` are the accepted dtype
    kinds (e.g. ``'f'``, ``'fiu'``, ``'U'``), ``dtype`` (if given) the exact dtype or dtypes.
    Raises ``ValueError`` naming the member.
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
            dshape, fortran, dt = np.lib.format.read_array_header_1_0(
                fp, max_header_size=_MAX_HEADER)
        elif version == (2, 0):
            dshape, fortran, dt = np.lib.format.read_array_header_2_0(
                fp, max_header_size=_MAX_HEADER)
        else:
            raise ValueError(f"member {name!r} has an unsupported .npy version {version}")
        if dt.hasobject or dt.kind not in kinds or dt.fields is not None:
            raise ValueError(
                f"member {name!r} has dtype {dt}: tpdmp reads only plain "
                f"{'numeric' if 'U' not in kinds else 'text'} arrays and never unpickles "
                "Python objects")
        if isinstance(dtype, str) and dt.str != dtype:
            raise ValueError(f"member {name!r} has dtype {dt.str}, the metadata says {dtype}")
        if isinstance(dtype, tuple) and dt.str not in dtype:
            raise ValueError(f"member {name!r} has dtype {dt.str}; tpdmp writes only "
                             f"{list(dtype)}")
        if shape is not None and tuple(dshape) != shape:
            raise ValueError(f"member {name!r} has shape {tuple(dshape)}, expected {shape}")
        count = math.prod(dshape)
        nbytes = count * dt.itemsize
        if nbytes > budget:
            raise ValueError(f"member {name!r} declares shape {tuple(dshape)} ({nbytes} bytes "
                             f"of data), more than the budget of {budget}")
        data = fp.read(nbytes)
        if len(data) != nbytes:
            raise ValueError(f"member {name!r} is truncated")
        if fp.read(1):  # also makes zipfile check the CRC
            raise ValueError(f"member {name!r} has trailing data")
    arr = np.frombuffer(data, dtype=dt, count=count)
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
def _meta(zf: zipfile.ZipFile) -> tuple[str, dict[str, Any]]:
    """The ``__meta__`` text and its JSON, with the framing keys checked."""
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
    if meta.get("class") not in MODEL_CLASSES:
        raise ModelFileError(f"unknown model class {meta.get('class')!r}")
    if (version >= 3) != ("arrays" in meta):
        raise ModelFileError(f"a format-{version} file {'needs' if version >= 3 else 'has no'} "
                             "an array manifest")
    return text, meta


class _Members(Mapping[str, np.ndarray]):
    """The array members of a format-2 file, each read (within what is left of the budget of
    :data:`MAX_FILE_BYTES`) when first asked for: members no estimator asks for are never read."""

    def __init__(self, zf: zipfile.ZipFile) -> None:
        self._zf = zf
        self._names = [n[:-4] for n in zf.namelist() if n.endswith(".npy") and n != "__meta__.npy"]
        self._read: dict[str, np.ndarray] = {}
        self._budget = MAX_FILE_BYTES

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self._read:
            if name not in self._names:
                raise KeyError(name)
            a = _read_member(self._zf, name, None, "fi", self._budget, _LEGACY_DTYPES)
            self._budget -= a.nbytes
            self._read[name] = a
        return self._read[name]

    def __contains__(self, name: object) -> bool:
        return name in self._names

    def __iter__(self) -> Iterator[str]:
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)


def _read_manifest(zf: zipfile.ZipFile, text: str, meta: dict[str, Any]) -> dict[str, np.ndarray]:
    """The arrays of a format-3 file: the manifest checked against the budget before anything
    is read, every member against its manifest entry, then the digest."""
    manifest = meta["arrays"]
    if not isinstance(manifest, dict) or len(manifest) > MAX_MEMBERS:
        raise ModelFileError(f"the array manifest must map at most {MAX_MEMBERS} names to "
                             "[dtype, shape]")
    shapes: dict[str, tuple[str, tuple[int, ...]]] = {}
    for name, entry in manifest.items():
        if not (isinstance(entry, list) and len(entry) == 2 and entry[0] in _DTYPES
                and isinstance(entry[1], list) and len(entry[1]) <= 8
                and all(type(d) is int and 0 <= d <= MAX_FILE_BYTES for d in entry[1])):
            raise ModelFileError(f"manifest entry {name!r} is not [dtype, shape] with a dtype "
                                 f"of {list(_DTYPES)}")
        if name.startswith("__") or len(name) > 200:
            raise ModelFileError(f"manifest entry {name!r} has a reserved or too long name")
        shapes[name] = (entry[0], tuple(entry[1]))
    total = sum(math.prod(s) * np.dtype(d).itemsize for d, s in shapes.values())
    if total > MAX_FILE_BYTES:
        raise ModelFileError(f"the metadata declares {total} bytes of arrays, more than the "
                             f"budget of {MAX_FILE_BYTES}")
    arrays = {name: _read_member(zf, name, s, "fiub", math.prod(s) * np.dtype(d).itemsize, d)
              for name, (d, s) in shapes.items()}
    if "__digest__.npy" not in zf.namelist():
        raise ModelFileError("the digest (__digest__) is missing")
    digest = str(_read_member(zf, "__digest__", (), "U", 4 * 64)[()])
    if digest != _digest(text, arrays):
        raise ModelFileError("the digest does not match: the file is corrupted or was edited "
                             "after it was saved")
    return arrays


def _load(zf: zipfile.ZipFile) -> Any:
    text, meta = _meta(zf)
    cls = estimator_class(meta["class"])
    if meta["version"] >= 3:
        arrays: Mapping[str, np.ndarray] = _read_manifest(zf, text, meta)
    else:
        arrays = _Members(zf)
    own = {k: v for k, v in meta.items() if k not in _FRAME_KEYS or k == "version"}
    return cls._from_state(meta.get("params"), arrays, own)


def load_model(path: str | os.PathLike[str]) -> Any:
    """Read a model written by :func:`save_model`.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    TPDMP, Linear2S, LWR2S, GPR1S, GPR2S, TPGMM or tpdmp.estimators.pose.PoseDMP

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
    model : TPDMP, Linear2S, LWR2S, GPR1S, GPR2S, TPGMM or tpdmp.estimators.pose.PoseDMP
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
    TPDMP, Linear2S, LWR2S, GPR1S, GPR2S, TPGMM or tpdmp.estimators.pose.PoseDMP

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
    tp = (None if ds.task_params is None
          else check_task_params(ds.task_params, len(demos), repeats=True))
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


def _read_text(fh: Any, label: str, error: type[Exception], not_text: str) -> str:
    """The UTF-8 text (a BOM dropped) of an opened input (:func:`open_input`), at most
    :data:`~tpdmp.core.validation.MAX_FILE_BYTES` (a file that grew after its size check is refused).

    Parameters
    ----------
    fh : binary file object
    label : str
        The file in messages, e.g. ``repr(path)``.
    error : type of Exception
        Raised with ``f"{label} ..."``.
    not_text : str
        The message's end when the bytes are not UTF-8, e.g. ``"is not a UTF-8 CSV file"``.

    Returns
    -------
    text : str
    """
    raw = fh.read(MAX_FILE_BYTES + 1)
    if len(raw) > MAX_FILE_BYTES:  # grew after the size check
        raise error(f"{label} is larger than {MAX_FILE_BYTES} bytes (MAX_FILE_BYTES)")
    try:
        return str(raw.decode("utf-8-sig"))
    except UnicodeDecodeError:
        raise error(f"{label} {not_text}") from None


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

    Every error names its line. Limits (:mod:`tpdmp.core.validation`): files of at most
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
            text = _read_text(fh, repr(p), DemoFileError,
                             "is neither an .npz archive nor a UTF-8 CSV file")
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


def read_bag(
    paths: str | os.PathLike[str] | Sequence[str | os.PathLike[str]], topic: str, *,
    joints: Sequence[str] | None = None, frames: Sequence[str] | None = None,
    orientation: bool = False, task_params: Any = None,
    task_table: str | os.PathLike[str] | None = None, task_topic: str | None = None,
    pause_speed: float | None = None, pause_duration: float = 0.5,
) -> DemoSet:
    """Read demonstrations from ROS bags: one demo per bag, or one per motion between pauses.

    Reads ROS 1 bags (``.bag``) and ROS 2 bags, sqlite3 or MCAP (the bag's directory, with its
    ``metadata.yaml``; a ``.db3`` / ``.mcap`` file in one stands for it), without a ROS
    installation, through the ``rosbags`` package (the optional extra ``bags``:
    ``pip install 'tpdmp[bags]'``). Returns the :class:`DemoSet` that :func:`read_demos`
    returns: written with :func:`write_demos` (``tpdmp demos import``) and read back, it is the
    same numbers, so fitting from the bag or from the CSV file gives the same model, bit for
    bit.

    **Message types** of ``topic``:

    * ``sensor_msgs/JointState``: the positions of the ``joints`` (by name, in the order given;
      default: the joints of the first message with positions, in its order). Messages that
      carry none of them, or no positions, are skipped (another publisher on the same topic,
      e.g. a gripper's); a message that carries only some of them is a
      :class:`BagLookupError`;
    * ``geometry_msgs/PoseStamped``: the position ``x, y, z``;
    * ``tf2_msgs/TFMessage`` (``/tf``; a bag's ``/tf_static`` is read with it): the transform
      of the frame ``frames[1]`` (child) in ``frames[0]`` (parent), ``x, y, z``. A transform
      published directly (parent -> child) gives the recorded numbers; otherwise the chain
      through the TF tree is composed (up from the parent to the common ancestor, inverted,
      then down to the child), from static links (only on ``/tf_static``; their last
      message) and moving links, which must be published at the same header stamps (as
      ``robot_state_publisher`` does; links at different stamps are a :class:`BagError`,
      nothing is interpolated). Leading ``/`` of ROS 1 frame names are ignored.

    With ``orientation=True`` (poses and transforms) the unit quaternion follows as four
    **plain columns** ``qw, qx, qy, qz`` (after ``x, y, z``, the layout ``kinds='pose'`` of
    :class:`tpdmp.estimators.pose.PoseDMP`, which learns them as an orientation with unit quaternions;
    an estimator alone learns them like any other DOF, so its generated "quaternions" are not of
    unit norm). Their signs are made continuous (q and -q are the same orientation): every
    sample has a non-negative dot product with the previous one, and every demo's first
    sample with the first demo's first sample, taken with ``qw >= 0``.

    **Time stamps** come from the message headers (``header.stamp``; of each transform for
    TF), not from the record time, in seconds since the demo's first sample (an exact integer
    difference of nanoseconds, divided by 1e9). Samples are ordered by their stamps; two
    samples with the same stamp are a :class:`BagError`.

    **Pauses.** Without ``pause_speed`` every bag is one demo, all its samples. With it, a
    bag is split at pauses: a pause is a run of consecutive samples between which the speed
    (Euclidean norm of the difference of successive positions, joints or ``x, y, z``, the
    orientation columns not counted, divided by the time step) stays below ``pause_speed``
    for at least ``pause_duration`` seconds (first to last sample of the run). The demos are
    the motions between pauses (and before the first / after the last), each from the last
    sample of the pause before it to the first sample of the pause after it (so it starts and
    ends at rest); rest at the start and end of a bag is dropped, and so are motions shorter
    than ``pause_duration`` or of fewer than 3 samples (jitter while at rest).

    **Task parameters** (at most one source; none: ``task_params`` of the result is None):

    * ``task_params``: an array, one row per demo in the order of the bags and of their
      motions;
    * ``task_table``: a CSV file with a ``bag`` column (the bag's path as given, or its file
      or directory name), an optional ``part`` column (the demo's index within its bag after
      splitting, 0, 1, ...; a row without it applies to all of the bag's demos) and task
      columns (``T``, ``T0``, ``T1``, ... or ``task...``, as in demo files); rows for other
      bags are ignored;
    * ``task_topic``: a topic of each bag of type ``std_msgs/Float64`` / ``Float32`` (one
      value), ``Float64MultiArray`` / ``Float32MultiArray`` (its ``data``),
      ``geometry_msgs/Point`` / ``Vector3`` / ``PointStamped`` / ``Vector3Stamped`` /
      ``Pose`` / ``PoseStamped`` (``x, y, z`` of the point or position): a demo's task
      parameters are the last message recorded (record time: these messages may have no
      header) at or before the last record time of the demo's samples.

    Parameters
    ----------
    paths : str or path-like, or a sequence of them
        The bags, one demo each (or one per motion with ``pause_speed``), in this order.
    topic : str
        The topic of the motion (``'/joint_states'``, ``'/tf'``, ``'/ee_pose'``, ...).
    joints : sequence of str, optional
        JointState topics: the joints, in the column order of the demos.
    frames : sequence of two str, optional
        TF topics (required for them): ``(parent, child)``.
    orientation : bool
        Poses and transforms: also the columns ``qw, qx, qy, qz``.
    task_params : array_like, shape (n_demos, n_task_dims) or (n_demos,), optional
    task_table : str or path-like, optional
    task_topic : str, optional
    pause_speed : float, optional
        Split at pauses below this speed (units of the positions per second).
    pause_duration : float
        Shortest pause (and shortest motion), in seconds.

    Returns
    -------
    DemoSet
        ``demos`` (each (n_samples, n_dofs)), ``task_params`` ((n_demos, n_task_dims) or
        None), ``times`` (seconds since each demo's start), ``goals`` None, ``dof_names``
        (the joint names, or ``x, y, z`` [``qw, qx, qy, qz``]).

    Raises
    ------
    BagLookupError
        (a ``KeyError`` and a ``ValueError``) naming the missing topic, frame, joint or table
        row and listing what the bag has.
    BagError
        (a :class:`DemoFileError`, a ``ValueError``) for an unreadable bag, a message type
        other than the above (naming the topic and its type), repeated stamps, a TF chain
        that cannot be composed, or demos that ``fit`` would refuse (fewer than two, ...).
    ValueError
        For invalid arguments, naming the argument.
    ImportError
        If ``rosbags`` is not installed (naming ``pip install 'tpdmp[bags]'``).
    """
    from ._bags import read_bags

    return read_bags(paths, topic, joints=joints, frames=frames, orientation=orientation,
                     task_params=task_params, task_table=task_table, task_topic=task_topic,
                     pause_speed=pause_speed, pause_duration=pause_duration)
