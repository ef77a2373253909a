"""The estimators: :class:`BaseTaskDMP`, :class:`TPDMP` (GMR1S, the paper's method) and
:class:`PoseDMP`, with the services every estimator shares. The baselines are in
:mod:`tpdmp.baselines` (the same layer).

The layer above :mod:`tpdmp.core`, :mod:`tpdmp.forcing` and :mod:`tpdmp.io` (``save`` writes
through :func:`tpdmp.io.save_model`):

* :mod:`tpdmp.estimators.base` -- :class:`BaseTaskDMP` (fit checks, ``generate``, ``step``,
  parameters, ``save``) and :class:`DMPState`;
* :mod:`tpdmp.estimators.model` -- :class:`TPDMP`: its parameters and the fit pipeline
  (private: ``_options`` its options, ``_components`` the per-demo GMMs and the choice of
  ``K``, ``_tpdmp_fit`` fit steps, ``_tpdmp_state`` its state hooks);
* :mod:`tpdmp.estimators.pose` -- :class:`PoseDMP`: position and orientation;
* :mod:`tpdmp.estimators.uncertainty` -- the calibrated predictive band and the GMR forcing
  variance (private: ``_calibration``);
* shared by every estimator (private): ``_shared`` (a fit built whole and swapped in at once,
  readers on one snapshot), ``_state`` (the helpers of the ``_get_state`` / ``_from_state``
  hooks), ``_distance`` (task distance, the extrapolation warning), ``_groups`` (repeated task
  values), ``_align`` (temporal alignment), ``_infer`` (the task of a motion in progress).
"""

from . import base, model, pose, uncertainty
from .base import BaseTaskDMP, DMPState
from .model import PAPER_MODEL, PAPER_PROCEDURE, TPDMP
from .pose import PoseDMP

__all__ = [
    "PAPER_MODEL", "PAPER_PROCEDURE", "TPDMP", "BaseTaskDMP", "DMPState", "PoseDMP", "base",
    "model", "pose", "uncertainty",
]
