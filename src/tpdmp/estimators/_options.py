"""The hyper-parameters of :class:`tpdmp.TPDMP`: the advanced ``options`` and their checks.

The constructor takes the parameters a user tunes (docs/parameters.rst); the switches that only
the ablations, the paper presets and the numerics tests change are one dict, ``options``, with
the defaults of :data:`OPTIONS` (a key that is not given takes its default). Model files store
every option under its own name, as before they were grouped (:mod:`tpdmp.estimators._tpdmp_state`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core.validation import FloatArray, check_bool, check_int, check_positive

#: ``TPDMP(options=...)``: every advanced switch and its default (docs/parameters.rst, "Options")
OPTIONS: dict[str, Any] = {
    "prior": "linear",  # 'linear': the linear prior with the mixture on its residual; 'none'
    "demo_correction": True,  # add each demo's remaining residual (exact at the demos)
    "standardize": True,  # fit the mixture in standardized coordinates
    "incomplete_data": True,  # the input-data GMM of Sect. 4
    "idgmm_weight": 1.0,  # its virtual points, as a multiple of the data points
    "goal_in_idgmm": False,  # with learned goals, the goal is observed in the input-data GMM
    "task_gating": 1.0,  # factor in (0, 1] on the task covariances after DAEM
    "eps_task": None,  # initial variance of the task dims (None: eps)
    "min_iter": 5,  # EM stopping rule per temperature (iters_per_beta=None)
    "max_iter": 200,
    "gmm_tol": 1e-6,  # stopping rule of the per-demo and input-data GMM fits
    "gmm_max_iter": 500,
    "reproduction_tol": 0.005,  # fit warns when a demo is missed by more (fraction of range)
    "random_state": 0,  # seed of init='kmeans'
}

#: the DAEM temperatures of the paper, ``0.1, 0.2, ..., 1.0``
PAPER_BETAS = tuple(np.round(np.linspace(0.1, 1.0, 10), 10).tolist())


def resolve(options: Any) -> dict[str, Any]:
    """Every option: :data:`OPTIONS` updated with ``options``.

    Parameters
    ----------
    options : dict or None
        Some keys of :data:`OPTIONS`.

    Returns
    -------
    dict
        All keys of :data:`OPTIONS`, in its order.
    """
    if options is None:
        return dict(OPTIONS)
    if not isinstance(options, dict):
        raise ValueError(f"options must be a dict or None, got {type(options).__name__}")
    unknown = [k for k in options if k not in OPTIONS]
    if unknown:
        raise ValueError(f"options has unknown key {', '.join(map(repr, unknown))}; valid: "
                         f"{sorted(OPTIONS)}")
    return {**OPTIONS, **options}


def betas(value: Any) -> FloatArray:
    """The DAEM temperatures (default :data:`PAPER_BETAS`), checked: in (0, 1], non-decreasing."""
    b = np.array(PAPER_BETAS if value is None else value, dtype=float).ravel()
    if b.size == 0 or np.any(~np.isfinite(b)) or np.any(b <= 0) or np.any(b > 1):
        raise ValueError(f"betas must be temperatures in (0, 1], got {value!r}")
    if np.any(np.diff(b) < 0):
        raise ValueError("betas must be non-decreasing")
    return b


def check(params: dict[str, Any], n_steps: int) -> dict[str, Any]:
    """Check the hyper-parameters of a TPDMP (``get_params()``) for demos of ``n_steps``.

    Parameters
    ----------
    params : dict
        :meth:`tpdmp.TPDMP.get_params`.
    n_steps : int
        Samples per demonstration.

    Returns
    -------
    dict
        The resolved options (:func:`resolve`).
    """
    o = resolve(params["options"])
    for name, default in OPTIONS.items():
        if isinstance(default, bool):
            check_bool(o[name], name)
    for name in ("n_components", "n_input_components"):
        value = params[name]
        if isinstance(value, str):
            if value != "auto":
                raise ValueError(f"{name} must be a positive int or 'auto', got {value!r}")
            continue
        check_int(value, name)
        if value > n_steps:
            raise ValueError(f"{name} ({value}) exceeds the samples per demo ({n_steps}); "
                             f"give longer demonstrations or a smaller {name}")
    if check_positive(params["eps"], "eps", strict=False) >= 1.0:
        raise ValueError(f"eps must be < 1 (a variance floor >= 1 on the phase s in (0, 1] "
                         f"erases the time structure), got {params['eps']!r}")
    check_positive(params["tol"], "tol")
    if params["iters_per_beta"] is not None:
        check_int(params["iters_per_beta"], "iters_per_beta")
    if params["init"] not in ("time", "kmeans"):
        raise ValueError(f"init must be 'time' or 'kmeans', got {params['init']!r}")
    if params["extrapolation"] != "auto":
        lam = check_positive(params["extrapolation"], "extrapolation", strict=False)
        if lam > 1.0:
            raise ValueError(f"extrapolation must be 'auto' or a number in [0, 1], got "
                             f"{params['extrapolation']!r}")
    check_positive(o["gmm_tol"], "gmm_tol", strict=False)
    for name in ("gmm_max_iter", "min_iter", "max_iter"):
        check_int(o[name], name)
    check_int(o["random_state"], "random_state", minimum=0)
    if o["eps_task"] is not None:
        check_positive(o["eps_task"], "eps_task")
    for name in ("idgmm_weight", "reproduction_tol"):
        check_positive(o[name], name)
    if check_positive(o["task_gating"], "task_gating") > 1.0:
        raise ValueError(f"task_gating must be in (0, 1], got {o['task_gating']!r}")
    if o["prior"] not in ("linear", "none"):
        raise ValueError(f"prior must be 'linear' or 'none', got {o['prior']!r}")
    return o
