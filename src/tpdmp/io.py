"""Saving and loading fitted models: a versioned, pickle-free ``.npz`` file.

The file holds plain numeric arrays and one JSON string (``__meta__``) with the format name, the
format version, the class, its hyper-parameters and the fitted scalars. Loading never unpickles
(``allow_pickle=False``); a missing, truncated or foreign file raises ``ValueError``.
"""

from __future__ import annotations

import json
import os
import zipfile
from dataclasses import fields
from typing import Any

import numpy as np

FORMAT = "tpdmp-model"
VERSION = 2

_ARRAYS = ("task_params_", "s_", "forcing_targets_", "positions_", "times_", "starts_", "goals_",
           "start_", "goal_")
_SCALARS = ("n_demos_", "n_dofs_", "n_task_dims_", "n_steps_", "duration_", "goal_as_task_param_")


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    if isinstance(value, tuple):
        return list(value)
    return value


def save_model(model: Any, path: str | os.PathLike[str]) -> None:
    """Write a fitted :class:`tpdmp.TPDMP` to ``path`` (``.npz``).

    Parameters
    ----------
    model : TPDMP
        A fitted model.
    path : str or path-like
    """
    from .mixture import IDGMM, Mixture
    from .model import TPDMP

    if not isinstance(model, TPDMP):
        raise ValueError(f"save supports TPDMP models, got {type(model).__name__}")
    model._check_fitted()
    arrays: dict[str, np.ndarray] = {}
    for name in _ARRAYS:
        arrays[name] = np.asarray(getattr(model, name))
    for prefix, obj in (("mix.", model.mixture_), ("init.", model.initial_mixture_)):
        for f in fields(Mixture):
            arrays[prefix + f.name] = np.asarray(getattr(obj, f.name))
    if model.idgmm_ is not None:
        for f in fields(IDGMM):
            arrays["idgmm." + f.name] = np.asarray(getattr(model.idgmm_, f.name))
    for name in model.FITTED_ARRAYS:
        arrays["fit." + name] = np.asarray(getattr(model, name))
    meta = {
        "format": FORMAT,
        "version": VERSION,
        "class": "TPDMP",
        "params": {k: _jsonable(v) for k, v in model.get_params().items()},
        "fitted": {k: _jsonable(getattr(model, k)) for k in _SCALARS},
        "trace": {"betas": model.trace_.betas, "n_iter": model.trace_.n_iter},
    }
    arrays["__meta__"] = np.array(json.dumps(meta))
    with open(path, "wb") as fh:
        np.savez_compressed(fh, **arrays)  # type: ignore[arg-type]


def load_model(path: str | os.PathLike[str]) -> Any:
    """Read a model written by :func:`save_model`.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    TPDMP

    Raises
    ------
    ValueError
        If the file is missing, not a tpdmp model, of another format version, or corrupted.
    """
    from .mixture import IDGMM, DAEMTrace, Mixture
    from .model import TPDMP

    try:
        with np.load(path, allow_pickle=False) as data:
            content = {k: data[k] for k in data.files}
    except FileNotFoundError:
        raise ValueError(f"model file {os.fspath(path)!r} does not exist") from None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise ValueError(f"{os.fspath(path)!r} is not a readable tpdmp model file ({exc})") from None
    try:
        meta = json.loads(str(content.pop("__meta__")))
    except (KeyError, json.JSONDecodeError):
        raise ValueError(f"{os.fspath(path)!r} is not a tpdmp model file (no metadata)") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise ValueError(f"{os.fspath(path)!r} is not a tpdmp model file")
    if meta.get("version") != VERSION:
        raise ValueError(
            f"model file format version {meta.get('version')!r} is not supported "
            f"(this tpdmp reads version {VERSION})"
        )
    if meta.get("class") != "TPDMP":
        raise ValueError(f"unknown model class {meta.get('class')!r}")
    try:
        model = TPDMP(**meta["params"])
        for name in _ARRAYS:
            setattr(model, name, np.asarray(content[name], dtype=float))
        for name, value in meta["fitted"].items():
            setattr(model, name, value)
        mix = Mixture(*(content["mix." + f.name] for f in fields(Mixture)))
        init = Mixture(*(content["init." + f.name] for f in fields(Mixture)))
        idg = (IDGMM(*(content["idgmm." + f.name] for f in fields(IDGMM)))
               if "idgmm.log_pi" in content else None)
        B, M, K, D = mix.means.shape
        if (B, M) != (model.n_dofs_, model.n_demos_) or mix.covariances.shape != (B, M, K, D, D):
            raise ValueError("array shapes disagree with the metadata")
        if not all(np.all(np.isfinite(a)) for a in (mix.log_phi, mix.means, mix.covariances)):
            raise ValueError("non-finite parameters")
        for name in model.FITTED_ARRAYS:
            setattr(model, name, np.array(content["fit." + name]))
        model.initial_mixture_ = init
        model.idgmm_ = idg
        model.trace_ = DAEMTrace(betas=list(meta["trace"]["betas"]),
                                 n_iter=list(meta["trace"]["n_iter"]))
        model._set_mixture(mix)
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise ValueError(f"{os.fspath(path)!r} is a corrupted tpdmp model file ({exc})") from None
    return model


def save(model: Any, path: str | os.PathLike[str]) -> None:
    """Save a fitted model (alias of :func:`save_model`)."""
    save_model(model, path)


def load(path: str | os.PathLike[str]) -> Any:
    """Load a model saved with :func:`save` or ``model.save`` (alias of :func:`load_model`)."""
    return load_model(path)
