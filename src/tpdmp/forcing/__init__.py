"""The forcing model of :class:`tpdmp.TPDMP`: ``P(s, T) + sigma GMR(s, z(T)) + sum_o w_o(T) C_o(s)``.

The layer above :mod:`tpdmp.core` (it imports only the core); all of it is private to the
estimator:

* :mod:`tpdmp.forcing._term` -- :class:`ForcingTerm`, the fitted forcing term and goal as one
  object, one method per evaluation mode (grid of phases, one point for ``step``, variance,
  goal, terminal weights);
* :mod:`tpdmp.forcing._predict` -- its GMR kernels (factors precomputed once per fit);
* :mod:`tpdmp.forcing._prior` -- the prior ``P``, the standardization ``z(T)``, the demo
  correction's partition of unity and the blend beyond the demonstrated box.
"""

from ._term import ForcingTerm, MixtureGMR, demo_correction, mixture_gmr

__all__ = ["ForcingTerm", "MixtureGMR", "demo_correction", "mixture_gmr"]
