"""TPDMP's state hooks (:meth:`tpdmp.TPDMP._get_state` / ``_from_state``): what its model file holds.

The arrays: the data of every estimator (:data:`tpdmp.estimators._state.DATA`), the learned mixture
(``mix.*``), the embedded per-demo GMMs (``init.*``), the IDGMM (``idgmm.*``) and the fitted
tables :attr:`tpdmp.TPDMP.FITTED_ARRAYS` (``fit.*``); the metadata: the fitted sizes and flags
and the DAEM trace. Format 2 and 3 hold the same state (format 3 adds the digest).

Loading derives the forcing targets from the demonstrations (as ``fit`` does, linear in their
size), checks every array against the shapes the sizes imply, and checks the values against
what ``fit`` would have produced from those demonstrations: the standardization, the linear
prior and the spreads are recomputed and compared (:func:`tpdmp.estimators._state.check_close`), and with
the demo correction the model's forcing term (and learned goal) at the demonstrations must
equal their targets, which ties the mixture, the prior and the correction together.
"""

from __future__ import annotations

from dataclasses import fields
from typing import Any

import numpy as np

from ..core import dmp
from ..core._errors import ModelFileError
from ..core.mixture import IDGMM, DAEMTrace, Mixture
from ..forcing import _prior
from . import _options
from ._state import (
    check_budget,
    check_close,
    check_covariances,
    check_log_weights,
    data_shapes,
    dmp_state,
    is_int,
    is_number,
    new_estimator,
    read_data,
    restore_common,
    take,
)

#: TPDMP's fitted flags and their values for files written before they existed (no learned
#: goals; the terminal correction applies)
FLAGS = {"goal_as_task_param_": False, "terminal_correction_": True}
#: mixture fields that are index arrays (derived from the sizes, never saved)
_INDEX_FIELDS = ("task_idx", "obs_idx")
_COUNTS = ("n_components_", "n_input_components_")


def get_state(model: Any) -> tuple[dict[str, Any], dict[str, np.ndarray], dict[str, Any]]:
    """The state of a fitted TPDMP (see the module docstring).

    Parameters
    ----------
    model : TPDMP
        Fitted.

    Returns
    -------
    params : dict
    arrays : dict of str -> ndarray
    meta : dict
    """
    params, arrays, meta = dmp_state(model)
    params = saved_params(params)
    meta["fitted"].update({k: bool(getattr(model, k)) for k in FLAGS})
    for prefix, obj in (("mix.", model.mixture_), ("init.", model.initial_mixture_)):
        for f in fields(Mixture):
            if f.name not in _INDEX_FIELDS:
                arrays[prefix + f.name] = np.asarray(getattr(obj, f.name), dtype=float)
    if model.idgmm_ is not None:
        for f in fields(IDGMM):
            if f.name not in _INDEX_FIELDS:
                arrays["idgmm." + f.name] = np.asarray(getattr(model.idgmm_, f.name), dtype=float)
    for name in model.FITTED_ARRAYS:
        arrays["fit." + name] = np.asarray(getattr(model, name))
    meta["trace"] = {"betas": [float(b) for b in model.trace_.betas],
                     "n_iter": [int(n) for n in model.trace_.n_iter]}
    return params, arrays, meta


#: the hyper-parameters of a model file, in this order: every option under its own name (the
#: constructor parameters before :data:`tpdmp.estimators._options.OPTIONS` were grouped)
SAVED = ("n_components", "n_input_components", "betas", "eps", "eps_task", "incomplete_data",
         "idgmm_weight", "tol", "min_iter", "max_iter", "iters_per_beta", "init", "projection",
         "task_gating", "goal_in_idgmm", "prior", "demo_correction", "standardize",
         "extrapolation", "reproduction_tol", "gmm_tol", "gmm_max_iter", "alpha_s", "k", "d",
         "gating", "smoothing", "terminal_correction", "random_state")


def saved_params(params: dict[str, Any]) -> dict[str, Any]:
    """``get_params()`` (JSON data) as a model file holds it: ``options`` spelled out (:data:`SAVED`).

    Parameters
    ----------
    params : dict
        With the key ``options`` (None or a dict of some options).

    Returns
    -------
    dict
        The keys of :data:`SAVED`, in its order.
    """
    flat = {**{k: v for k, v in params.items() if k != "options"},
            **_options.resolve(params["options"])}
    return {k: flat[k] for k in SAVED}


def _split_options(params: Any) -> tuple[Any, dict[str, Any] | None]:
    """A file's hyper-parameters as constructor arguments with ``options=None`` and the options
    that differ from their defaults (None if none does), their types checked."""
    if not isinstance(params, dict):
        return params, None
    missing = [k for k in _options.OPTIONS if k not in params]
    if missing:
        raise ModelFileError(f"the hyper-parameters lack the options {missing} (saved by another "
                             "tpdmp version?)")
    options = {}
    for k, default in _options.OPTIONS.items():
        v = params[k]
        if isinstance(default, bool) or isinstance(v, bool):
            ok = isinstance(v, bool) and isinstance(default, bool)
        else:
            ok = v is None or isinstance(v, str) or is_number(v)
        if not ok:
            raise ModelFileError(f"hyper-parameter {k} has an invalid value {v!r}")
        if v != default or type(v) is not type(default):
            options[k] = v
    core = {k: v for k, v in params.items() if k not in _options.OPTIONS}
    return {**core, "options": None}, options or None


def _shapes(cls: Any, fitted: dict[str, Any], params: dict[str, Any], K: int, W: int,
            ) -> dict[str, tuple[int, ...]]:
    """Expected shapes of the float members from the sizes and hyper-parameters."""
    B, M, D_T = fitted["n_dofs_"], fitted["n_demos_"], fitted["n_task_dims_"]
    n = fitted["n_steps_"]
    goal = fitted["goal_as_task_param_"]
    D = 2 + D_T + goal
    known: dict[str, tuple[int, ...]] = {
        "task_center_": (D_T,), "task_scale_": (D_T,), "forcing_scale_": (B,),
        "goal_scale_": (B,), "forcing_table_": (n, 1 + D_T + M, B),
        "goal_table_": (1 + D_T + M, B), "extrapolation_weight_": (B,)}
    missing = set(cls.FITTED_ARRAYS) - set(known) - set(_COUNTS)
    if missing:  # pragma: no cover - a new fitted array needs its shape rule here
        raise ModelFileError(f"no shape rule for {sorted(missing)}")
    shapes = data_shapes(fitted)
    shapes.update({"fit." + k: v for k, v in known.items()})
    for p in ("mix.", "init."):
        shapes.update({p + "log_phi": (B, M), p + "log_pi": (B, M, K),
                       p + "means": (B, M, K, D), p + "covariances": (B, M, K, D, D)})
    o = _options.resolve(params["options"])
    if o["incomplete_data"]:
        Do = 1 + D_T + (goal and bool(o["goal_in_idgmm"]))
        shapes.update({"idgmm.log_pi": (W,), "idgmm.means": (B, W, Do),
                       "idgmm.variances": (B, W, Do)})
    return shapes


def _trace(meta: dict[str, Any]) -> DAEMTrace:
    trace = meta.get("trace")
    if not (isinstance(trace, dict) and set(trace) == {"betas", "n_iter"}
            and isinstance(trace["betas"], list) and isinstance(trace["n_iter"], list)
            and len(trace["betas"]) == len(trace["n_iter"]) <= 100_000
            and all(is_number(b) for b in trace["betas"])
            and all(is_int(n) and n >= 0 for n in trace["n_iter"])):
        raise ModelFileError("trace must hold equal-length lists 'betas' and 'n_iter'")
    return DAEMTrace(betas=list(trace["betas"]), n_iter=list(trace["n_iter"]))


def from_state(cls: Any, params: Any, arrays: Any, meta: dict[str, Any]) -> Any:
    """A new TPDMP from its state, validated (see the module docstring).

    Parameters
    ----------
    cls : type
        :class:`tpdmp.TPDMP` (or a subclass).
    params : dict
    arrays : mapping of str -> ndarray
    meta : dict

    Returns
    -------
    TPDMP
    """
    params, options = _split_options(params)
    model, fitted = new_estimator(cls, params, meta, ("trace",), FLAGS)
    model.options = options
    K, W = (int(take(arrays, "fit." + name, (), "iu")[()]) for name in _COUNTS)
    for name, k in zip(_COUNTS, (K, W), strict=True):
        if not 1 <= k <= fitted["n_steps_"]:
            raise ModelFileError(f"{name} = {k} is not in [1, n_steps_]")
    shapes = _shapes(cls, fitted, model.get_params(), K, W)
    check_budget(shapes)
    X, T, G = read_data(arrays, fitted)
    a = {name: take(arrays, name, shape) for name, shape in shapes.items()}
    model._set_training_data(X, T, float(fitted["duration_"]), G)
    for name in FLAGS:
        setattr(model, name, fitted[name])
    o = model._validate_params()
    _options.betas(model.betas)
    if "terminal_correction_" in meta["fitted"]:  # as fit decides it from the demonstrations
        at_rest = dmp.ends_at_rest(X, model.duration_, model.reproduction_tol * model._dof_ranges())
        if at_rest != model.terminal_correction_:
            raise ModelFileError(f"terminal_correction_ = {model.terminal_correction_} does not "
                                 "match the saved demonstrations (the file is corrupted or was "
                                 "edited)")
    for name in ("task_scale_", "forcing_scale_", "goal_scale_"):
        if np.any(a["fit." + name] <= 0):
            raise ModelFileError(f"fit.{name} must be > 0")
    lam = a["fit.extrapolation_weight_"]
    if not np.all((lam >= 0) & (lam <= 1)):
        raise ModelFileError("fit.extrapolation_weight_ must be in [0, 1]")
    for name in cls.FITTED_ARRAYS:
        if name not in _COUNTS:
            setattr(model, name, a["fit." + name])
    model.n_components_, model.n_input_components_ = np.array(K), np.array(W)
    D_T, goal = fitted["n_task_dims_"], model.goal_as_task_param_
    mixes = []
    for p in ("mix.", "init."):
        for f in ("log_phi", "log_pi"):
            check_log_weights(a[p + f], p + f)
        check_covariances(a[p + "covariances"], p + "covariances")
        mixes.append(Mixture(a[p + "log_phi"], a[p + "log_pi"], a[p + "means"],
                             a[p + "covariances"], np.arange(1, 1 + D_T + goal)))
    idg = None
    if o["incomplete_data"]:
        check_log_weights(a["idgmm.log_pi"], "idgmm.log_pi")
        if np.any(a["idgmm.variances"] <= 0):
            raise ModelFileError("idgmm.variances must be > 0")
        Do = a["idgmm.means"].shape[-1]
        idg = IDGMM(a["idgmm.log_pi"], a["idgmm.means"], a["idgmm.variances"], np.arange(Do))
    model.initial_mixture_ = mixes[1]
    model.idgmm_ = idg
    model.trace_ = _trace(meta)
    model._set_mixture(mixes[0])
    if not _check_as_fitted(model):  # else the forcing at the demos matched the finite F
        model._check_fit_result()
    model.reproduction_errors_ = model.reproduction_errors()
    return restore_common(model, meta, fitted, arrays)


def _check_as_fitted(model: Any) -> bool:
    """The saved tables against what ``fit`` derives from the saved demonstrations.

    Returns True when it also checked the forcing term at the demonstrations against the (finite)
    forcing targets, which :meth:`BaseTaskDMP._check_fit_result` would evaluate again.
    """
    T, F, G = model.task_params_, model.forcing_targets_, model.goals_
    D_T, M = model.n_task_dims_, model.n_demos_
    goal = model.goal_as_task_param_
    o = _options.resolve(model.options)
    prior = _prior.fit_prior(T, F, G if goal else None, o["prior"] == "linear",
                             o["standardize"])
    s_T = float(np.max(np.abs(T)))
    s_F = float(np.max(np.abs(F)))
    s_G = float(np.max(np.abs(G)))
    check_close(model.task_center_, prior.center, "fit.task_center_", s_T)
    check_close(model.task_scale_, prior.scale, "fit.task_scale_", s_T)
    check_close(model.forcing_scale_, prior.forcing_scale, "fit.forcing_scale_", s_F)
    coef = np.moveaxis(prior.coef, 0, 1)
    check_close(model.forcing_table_[:, : 1 + D_T], coef, "fit.forcing_table_ (the prior)",
                s_F + float(np.max(np.abs(coef))))
    check_close(model.goal_scale_, prior.goal_scale, "fit.goal_scale_", s_G + s_F)
    check_close(model.goal_table_[: 1 + D_T], prior.goal_coef, "fit.goal_table_ (the prior)",
                s_G + float(np.max(np.abs(prior.goal_coef))))
    if model.extrapolation == "auto":  # linear in the data (leave-one-demo-out rollouts)
        lam = _prior.extrapolation_weights(prior.Z, F, G if model.learns_goal_ else None,
                                           model._deviation, 1e-9 * model._dof_ranges())
    else:
        lam = np.full(model.n_dofs_, float(model.extrapolation))
    # lambda in [0, 1] is snapped to 0 / 1 within _prior.SNAP: the same formulas elsewhere may
    # snap differently right at that threshold, so allow twice it (scale 2 -> 2e-6)
    check_close(model.extrapolation_weight_, lam, "fit.extrapolation_weight_", 2.0)
    if not o["demo_correction"]:
        if np.any(model.forcing_table_[:, 1 + D_T:] != 0) or np.any(model.goal_table_[1 + D_T:]):
            raise ModelFileError("fit.forcing_table_ / fit.goal_table_ hold a demo correction, "
                                 "but demo_correction is off")
        return False
    n = model.n_steps_
    at_demos = model._predict_forcing(np.tile(model.s_, M), np.repeat(T, n, axis=0))
    check_close(at_demos.reshape(F.shape), F, "the forcing term at the demonstrations", s_F)
    if model.learns_goal_:
        check_close(model._predict_goal(T), G, "the learned goal at the demonstrations", s_G)
    return True
