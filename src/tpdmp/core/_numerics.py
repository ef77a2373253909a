"""Small numerical kernels shared by the hot paths.

``logsumexp`` here is the textbook max-shifted log-sum-exp. It gives the same values as
:func:`scipy.special.logsumexp` (a test checks this) without its array-API dispatch, which costs
~0.2 ms per call and dominated the DAEM iteration (hundreds of calls per fit).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # annotations only: tpdmp.core.validation imports this module
    from .validation import FloatArray

#: Log-weights (relative to the largest, 0) are clipped here before ``exp``: ``exp`` of a value
#: whose result underflows runs ~8x slower, and the clipped weights (< 1e-304 each) change no
#: result beyond rounding.
LOG_TINY = -700.0
#: Below this weight sum (shift ``c_max``) the quadratic-form GMR of the ``step`` hot path and of
#: the terminal weights declines a query (:func:`tpdmp.forcing._predict.gmr_quadratic_list`; the caller
#: recomputes it with the exact per-query shift).
QUAD_MIN_SUM = math.exp(-650.0)
#: ``log(2 pi)`` of the Gaussian log-densities.
LOG_2PI = math.log(2.0 * math.pi)
#: Smallest positive normal float (a phase is clamped there before its logarithm; the floor of
#: a task range's width).
TINY = float(np.finfo(float).tiny)
#: Positive floor of a responsibility sum, a weight or a magnitude before a division, a
#: logarithm or a relative threshold.
FLOOR = 1e-300
#: A mixture component whose responsibilities sum to less than ``DEAD * n`` (n points) has lost
#: its data: EM keeps its mean and covariance (GMM EM, DAEM, TP-GMM).
DEAD = 1e-10


def logsumexp(a: FloatArray, axis: int | tuple[int, ...] = -1, keepdims: bool = False) -> FloatArray:
    """``log(sum(exp(a), axis))`` computed stably; rows that are all ``-inf`` give ``-inf``.

    Parameters
    ----------
    a : ndarray
    axis : int or tuple of int
    keepdims : bool

    Returns
    -------
    ndarray
    """
    m = np.max(a, axis=axis, keepdims=True)
    m = np.where(np.isfinite(m), m, 0.0)
    with np.errstate(divide="ignore"):
        out = np.log(np.sum(np.exp(a - m), axis=axis, keepdims=True)) + m
    return out if keepdims else np.squeeze(out, axis=axis)


def chol_logdet(L: FloatArray) -> FloatArray:
    """``log det(L L^T)`` from lower Cholesky factors ``L`` of shape (..., D, D), shape (...)."""
    return 2.0 * np.sum(np.log(np.diagonal(L, axis1=-2, axis2=-1)), axis=-1)
