"""Baselines of Pervez & Lee (2018), Sect. 6 (docs/method.rst §6), with the DMP estimators' API.

* :class:`LWR2S`: two-step DMP, locally weighted (constant) regression ``T -> theta`` (§6.2).
* :class:`GPR2S`: two-step DMP, Gaussian processes ``T -> theta`` (§6.3).
* :class:`GPR1S`: one-step DMP, a Gaussian process ``(s, T) -> F`` per DOF (§6.4).
* :class:`TPGMM`: task-parameterized GMM with time-driven GMR, not a DMP (§6.5).
* :class:`Linear2S`: two-step DMP with ``theta`` affine in ``T`` (beyond the paper).

The GP baselines need scikit-learn (``pip install -e '.[baselines]'``), imported only in ``fit``.
"""

from .gpr1s import GPR1S
from .gpr2s import GPR2S
from .linear2s import Linear2S
from .lwr2s import LWR2S
from .tpgmm import TPGMM, TPGMMState, obstacle_frames, product_of_gaussians

__all__ = [
    "GPR1S",
    "GPR2S",
    "LWR2S",
    "TPGMM",
    "Linear2S",
    "TPGMMState",
    "obstacle_frames",
    "product_of_gaussians",
]
