r"""The default :class:`tpdmp.TPDMP`'s ``step`` hot path, in Python floats (private).

One control period needs the three-part forcing term (:mod:`tpdmp._prior`) at two phases and
one task value, and the goal at that task value. :func:`forcing_at` computes the same numbers as
the array path ``TPDMP._predict_forcing`` to rounding (tests/test_fastpaths.py) for those few
values, without per-call array work beyond a few small products: the mixture parts by
:func:`tpdmp._predict.gmr_points`, the prior and the demo correction by
:func:`tpdmp._prior.partition_point` and :func:`tpdmp._prior.lerp_pair`. :func:`goal_at` is the
model's only goal computation: ``TPDMP._predict_goal`` (``generate``, ``predict_goal``) calls it
row by row, so ``step`` and ``generate`` aim at the same goal bit for bit.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import _predict, _prior
from .validation import FloatArray

#: ``(z, coefficients)`` of a task value and, beyond the demonstrated box, of its box point
Points = list[tuple[list[float], FloatArray | None]]


def points(Tl: list[float], consts: tuple[Any, ...], clip: bool, tables: bool,
           correction: bool, n_demos: int) -> Points:
    """Standardized ``z`` of the task value ``Tl`` and, if ``clip`` and it lies beyond the
    demonstrated box, of the box's nearest point, each with its table coefficients
    ``(1, z, w(z))`` (``w = 0`` without the demo correction; None when ``tables`` is False: the
    tables are zero).

    ``consts`` is ``(center, scale, lo, hi, nodes)`` as Python lists (the standardizer, the box in
    standardized units and the :func:`tpdmp._prior.partition_nodes`).
    """
    center, scale, lo, hi, nodes = consts
    z = [(t - c) / d for t, c, d in zip(Tl, center, scale, strict=True)]
    zs = [z]
    if clip:
        zc = [min(max(v, a), b) for v, a, b in zip(z, lo, hi, strict=True)]
        if zc != z:
            zs.append(zc)
    if not tables:
        return [(v, None) for v in zs]
    zero = [0.0] * n_demos
    return [(v, np.array([1.0, *v, *(_prior.partition_point(v, nodes) if correction else zero)]))
            for v in zs]


def forcing_at(direct: _predict.DirectFactors, table: FloatArray, scale: list[float],
               s: tuple[float, float], z: list[float], coef: FloatArray | None,
               rows: list[int], fracs: list[float]) -> list[list[float]]:
    """Forcing term (2 lists of B floats) at the phases ``s`` and one standardized task value:
    ``sigma_F GMR_r(s, z) + coef . table`` interpolated at ``rows, fracs``
    (:func:`tpdmp._prior.phase_rows`); far from every component the GMR by the exact per-query
    shift (:func:`tpdmp._predict.gmr_linear`)."""
    mix = _predict.gmr_points(direct, s, (z, z))
    if coef is None:
        return [[m * c for m, c in zip(row, scale, strict=True)] for row in mix]
    tab = _prior.lerp_pair(table, coef, rows, fracs)
    return [[m * c + t for m, c, t in zip(row, scale, trow, strict=True)]
            for row, trow in zip(mix, tab, strict=True)]


def goal_at(goal: _predict.DirectFactors, table: FloatArray, scale: list[float], z: list[float],
            coef: FloatArray | None) -> list[float]:
    """Goal (B floats) at one standardized task value: ``coef . table + sigma_g E[g | z]`` (the
    goal GMR over the task dims; far from every component by the exact per-query shift)."""
    g = _predict.gmr_points(goal, [z[0]], [z[1:]])[0]
    tab = [0.0] * len(scale) if coef is None else (coef @ table).tolist()
    return [t + m * c for t, m, c in zip(tab, g, scale, strict=True)]

