"""The math: DMPs, GMMs, the mixture of GMMs and its DAEM, quaternions, numerics, checks.

The lowest layer (numpy and scipy only; numba optional for the compiled kernels); it imports
nothing of tpdmp above it.

* :mod:`tpdmp.core.dmp` -- the DMP of paper Sect. 2.1: phase, discretization, exact integration,
  the step, rollouts, terminal corrections, resampling and smoothing of demonstrations;
* :mod:`tpdmp.core.gmm` -- the GMM: EM, conditioning, GMR (:class:`GMM`, :func:`gmr`,
  :func:`fit_em`);
* :mod:`tpdmp.core.mixture` -- the mixture of per-demonstration GMMs, the IDGMM and DAEM with
  incomplete data (paper Sects. 2.2-2.4);
* :mod:`tpdmp.core.validation` -- the argument checks (``ValueError`` naming the argument) and
  :class:`OutOfRangeError`;
* private: ``_numerics`` (log-sum-exp, Cholesky helpers), ``_backend`` (numba or NumPy,
  threads), ``_daem_numba`` (the compiled EM kernels), ``_quaternion``, ``_errors`` /
  ``_warnings`` (the library's exception and warning classes) and ``_registry`` (the one table
  of estimators: class, CLI name, harness name; it names them by dotted path and imports each on
  first use, so :mod:`tpdmp.io`, the CLI and the harness read it without importing an estimator).
"""

from . import dmp, gmm, mixture, validation
from ._backend import get_backend, get_num_threads, set_backend, set_num_threads
from ._errors import DemoFileError, ModelFileError
from ._warnings import ConvergenceWarning, ExtrapolationWarning, ReproductionWarning
from .validation import OutOfRangeError

__all__ = [
    "ConvergenceWarning", "DemoFileError", "ExtrapolationWarning", "ModelFileError",
    "OutOfRangeError", "ReproductionWarning", "dmp", "get_backend", "get_num_threads", "gmm",
    "mixture", "set_backend", "set_num_threads", "validation",
]
