"""The one registry of tpdmp's estimators: class, ``tpdmp fit --method`` name, harness name.

A low layer: it imports no estimator. :func:`estimator_class` imports a class by its dotted
path when it is first asked for, so :mod:`tpdmp.io` (which names the class of a model file),
the CLI and the experiment harness can all use this table without an import circle.
"""

from __future__ import annotations

import importlib
from typing import Any, NamedTuple


class Entry(NamedTuple):
    """One estimator.

    Attributes
    ----------
    path : str
        ``'module:Class'``, imported on demand.
    cli : str
        Its ``tpdmp fit --method`` name.
    harness : str
        Its method name in the experiments (:func:`tpdmp.experiments._harness.base_methods`).
    """

    path: str
    cli: str
    harness: str


#: class name (as written in model files) -> Entry, in the order of ``tpdmp fit --help``
ESTIMATORS: dict[str, Entry] = {
    "TPDMP": Entry("tpdmp.estimators.model:TPDMP", "gmr1s", "GMR1S"),
    "Linear2S": Entry("tpdmp.baselines.linear2s:Linear2S", "linear2s", "Linear2S"),
    "LWR2S": Entry("tpdmp.baselines.lwr2s:LWR2S", "lwr2s", "LWR2S"),
    "GPR1S": Entry("tpdmp.baselines.gpr1s:GPR1S", "gpr1s", "GPR1S"),
    "GPR2S": Entry("tpdmp.baselines.gpr2s:GPR2S", "gpr2s", "GPR2S"),
    "TPGMM": Entry("tpdmp.baselines.tpgmm:TPGMM", "tpgmm", "TP-GMM"),
}

#: classes that wrap an estimator and are saved like one (``tpdmp.load`` reads them), but are
#: neither ``tpdmp fit --method`` names nor experiment methods: class name -> ``'module:Class'``
WRAPPERS: dict[str, str] = {"PoseDMP": "tpdmp.estimators.pose:PoseDMP"}
#: every class name a model file may hold
MODEL_CLASSES: tuple[str, ...] = (*ESTIMATORS, *WRAPPERS)


def estimator_class(name: str) -> Any:
    """The estimator class registered as ``name`` (``'TPDMP'``, ``'Linear2S'``, ...).

    Parameters
    ----------
    name : str
        Class name, as stored in a model file (an estimator or a wrapper, :data:`WRAPPERS`).

    Returns
    -------
    cls : type
        The estimator class (its module imported on demand).
    """
    if not isinstance(name, str) or name not in MODEL_CLASSES:
        raise ValueError(f"unknown estimator class {name!r}; known: {sorted(MODEL_CLASSES)}")
    path = WRAPPERS[name] if name in WRAPPERS else ESTIMATORS[name].path
    module, attr = path.split(":")
    return getattr(importlib.import_module(module), attr)


def registered_name(cls: type) -> str | None:
    """The registry name of exactly this class (not a subclass), else None.

    Parameters
    ----------
    cls : type

    Returns
    -------
    name : str or None
    """
    name = cls.__name__
    if name in MODEL_CLASSES and estimator_class(name) is cls:
        return name
    return None


#: ``tpdmp fit --method`` name -> class name
CLI_METHODS: dict[str, str] = {e.cli: name for name, e in ESTIMATORS.items()}
