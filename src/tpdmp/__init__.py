"""tpdmp: task-parameterized dynamic movement primitives with a mixture of GMMs.

Implements Pervez & Lee, "Learning task-parameterized dynamic movement primitives using mixture of
GMMs", Intelligent Service Robotics 11:61-78 (2018): DMPs whose forcing terms are a mixture of
per-demonstration GMMs over (s, T, F), fitted by deterministic-annealing EM with incomplete data.
"""

import sys
from typing import TYPE_CHECKING, Any

from .core import dmp, gmm, mixture, validation
from .core._backend import get_backend, get_num_threads, set_backend, set_num_threads
from .core._warnings import ConvergenceWarning, ExtrapolationWarning, ReproductionWarning
from .core.validation import OutOfRangeError
from .estimators import base, model, pose, uncertainty
from .estimators.base import BaseTaskDMP, DMPState
from .estimators.model import PAPER_MODEL, PAPER_PROCEDURE, TPDMP

if TYPE_CHECKING:
    from .io import DemoFileError, ModelFileError, load, read_demos, save, write_demos

#: The old dotted names of the public modules that moved into the subpackages (issue 16), kept
#: as aliases: ``import tpdmp.core.gmm`` / ``from tpdmp.core.gmm import GMM`` give the very module
#: ``tpdmp.core.gmm`` (one module object under two names in ``sys.modules``, so a
#: ``monkeypatch`` through either name is seen by both). New code imports the new path.
#: Private modules (``tpdmp.forcing._prior``, ...) moved without an alias.
OLD_NAMES = {
    "dmp": dmp, "gmm": gmm, "mixture": mixture, "validation": validation,
    "base": base, "model": model, "pose": pose, "uncertainty": uncertainty,
}
for _old, _module in OLD_NAMES.items():
    sys.modules.setdefault(f"{__name__}.{_old}", _module)
del _old, _module

#: public names of :mod:`tpdmp.io`, imported on first use (``import tpdmp`` does not need them),
#: like ``tpdmp.io`` itself
_FROM_IO = ("DemoFileError", "ModelFileError", "load", "read_demos", "save", "write_demos")

__all__ = [
    "PAPER_MODEL", "PAPER_PROCEDURE", "TPDMP", "BaseTaskDMP", "ConvergenceWarning", "DMPState",
    "DemoFileError", "ExtrapolationWarning", "ModelFileError", "OutOfRangeError",
    "ReproductionWarning", "dmp",
    "get_backend", "get_num_threads", "gmm", "load", "mixture", "read_demos", "save",
    "set_backend", "set_num_threads", "write_demos",
]
__version__ = "0.1.0"


def __getattr__(name: str) -> Any:
    if name in _FROM_IO or name == "io":
        import importlib  # not ``from . import io``: its hasattr(tpdmp, 'io') would recurse

        io = importlib.import_module(".io", __name__)  # also sets the attribute tpdmp.io
        value = io if name == "io" else getattr(io, name)
        globals()[name] = value  # later lookups skip this function
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_FROM_IO) | {"io"})
