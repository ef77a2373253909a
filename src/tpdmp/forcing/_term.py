r"""The fitted forcing term of :class:`tpdmp.TPDMP`: one object, one method per evaluation mode.

The default model's forcing term and goal (docs/method.rst §11.1, :mod:`tpdmp.forcing._prior`)::

    F(s, T) = P(s, T) + sigma_F GMR_r(s, z(T)) + sum_o w_o(T) C_o(s)
    g(T)    = P_g(T)  + sigma_g E[g_r | z(T)]  + sum_o w_o(T) C_{g,o}

with ``z(T) = (T - c_T) / sigma_T``; the prior ``P`` and the demo correction ``C_o`` are one table
over the phase grid (rows ``1, z, w(z)``), and beyond the demonstrated box every value is blended
per DOF towards the box's nearest point (:func:`tpdmp.forcing._prior.blend`). The paper's model is the
special case with zero tables and unit scales.

:class:`ForcingTerm` owns everything this needs: the standardizer, the tables, the mixture's GMR
factors (:class:`MixtureGMR`), the blend, the phase grid; it assembles each mode in one place:

* :meth:`ForcingTerm.grid` (``generate``, ``predict_forcing``): arrays of phases and task rows;
* :meth:`ForcingTerm.variance`: the same with the mixture's GMR variance (the uncertainty band);
* :meth:`ForcingTerm.point` (the ``step`` hot path): two phases, one task value, Python floats;
* :meth:`ForcingTerm.goal_point` / :meth:`ForcingTerm.goal`: the learned goal (one task value,
  rows of task values: each distinct row by :meth:`goal_point`, so ``step`` and ``generate`` aim
  at the same goal bit for bit);
* :meth:`ForcingTerm.terminal_coeffs`: the terminal-correction weights without the forcing term
  on the grid.

It is built once per fit (or load) and never changed; its caches (the task value of the last
``step``, the terminal maps of the last time grid) are attributes holding one tuple each,
assigned whole and read once per call, so threads sharing a model never see half an entry.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from ..core import dmp
from ..core._backend import compiled_kernels
from ..core._numerics import QUAD_MIN_SUM, TINY
from ..core.gmm import GMM, ConditionalTerms, conditional_terms
from ..core.mixture import Mixture
from ..core.validation import FloatArray
from . import _predict, _prior

#: ``(z, coefficients)`` of a task value and, beyond the demonstrated box, of its box point
Points = list[tuple[list[float], FloatArray | None]]
#: :meth:`ForcingTerm.goal` of at most this many rows computes each as :meth:`ForcingTerm.goal_point`
#: (the same bits, tests/test_fastpaths.py; about 25 us a row against about 100 us for the
#: vectorized pass of :func:`_goal_rows`: infer_task's Jacobian batches of ``n_task_dims + 1``)
GOAL_POINT_ROWS = 4
#: DMP constants ``(k, d, alpha_s, gating)`` of a terminal correction
DMPConstants = tuple[float, float, float, bool]


class MixtureGMR(NamedTuple):
    """The fitted mixture's GMR factors, precomputed once (Cholesky factors and triangular
    solves, no inverted covariance; :mod:`tpdmp.forcing._predict`)."""

    #: direct GMR ``(s, z) -> F``, goal marginalized (Sect. 3.1): terms and factors
    direct_terms: ConditionalTerms
    direct: _predict.DirectFactors
    #: goal GMR ``z -> g`` (Sect. 6.2.2), s and F marginalized; None without learned goals
    goal_terms: ConditionalTerms | None
    goal: _predict.DirectFactors | None
    #: conditional GMM ``p(s, [g], F | z)`` for fixed task parameters (Sect. 4.3)
    fixed: _predict.FixedTaskFactors


def mixture_gmr(mix: Mixture, n_task_dims: int, learns_goal: bool) -> MixtureGMR:
    """:class:`MixtureGMR` of a mixture over ``(s, z, [g], F)``.

    Parameters
    ----------
    mix : Mixture
        Leading axis ``n_dofs``; dims ``s``, the ``n_task_dims`` task dims, the goal if
        ``learns_goal``, ``F`` last.
    n_task_dims : int
    learns_goal : bool

    Returns
    -------
    MixtureGMR
    """
    f_idx = mix.shape[-1] - 1
    t_idx = list(range(1, 1 + n_task_dims))
    g_idx = [1 + n_task_dims] if learns_goal else []
    w, mu, S = mix.flat()
    direct = conditional_terms(w, mu, S, [0] + t_idx, [f_idx])
    goal = conditional_terms(w, mu, S, t_idx, g_idx) if learns_goal else None
    fixed = conditional_terms(w, mu, S, t_idx, [0] + g_idx + [f_idx])
    return MixtureGMR(direct, _predict.direct_factors(direct), goal,
                      None if goal is None else _predict.direct_factors(goal),
                      _predict.fixed_task_factors(fixed))


def _frozen(a: Any) -> FloatArray:
    v = np.asarray(a, dtype=float).view()
    v.flags.writeable = False
    return v


def demo_correction(
    gmr: MixtureGMR, forcing_table: FloatArray, goal_table: FloatArray, Z: FloatArray,
    s: FloatArray, F: FloatArray, goals: FloatArray | None, forcing_scale: FloatArray,
    goal_scale: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """The tables with the demo correction ``C_o = F_o - [P + sigma_F GMR_r](s_t, z_o)`` (and
    the goal's, with ``goals``) in their rows ``1 + D_T + o`` (zero on input), as new arrays.

    Parameters
    ----------
    gmr : MixtureGMR
    forcing_table : ndarray, shape (n, 1 + D_T + M, B)
    goal_table : ndarray, shape (1 + D_T + M, B)
    Z : ndarray, shape (M, D_T)
        The demos' standardized task parameters.
    s : ndarray, shape (n,)
        The phase grid.
    F : ndarray, shape (M, n, B)
        Forcing targets.
    goals : ndarray, shape (M, B), optional
        Goals learned as task variables.
    forcing_scale, goal_scale : ndarray, shape (B,)

    Returns
    -------
    forcing_table, goal_table : ndarray
    """
    D_T = Z.shape[1]
    table, gtable = forcing_table.copy(), goal_table.copy()
    coef = table[:, : 1 + D_T]
    for o in range(Z.shape[0]):
        mean, _ = _predict.gmr_fixed(gmr.fixed, s, Z[o], False)
        own = np.einsum("p,npb->nb", _prior.design(Z[o : o + 1])[0], coef) + mean * forcing_scale
        table[:, 1 + D_T + o] = F[o] - own
    if goals is not None:  # the goal without the correction (its table rows are still 0)
        assert gmr.goal is not None
        zero = [0.0] * Z.shape[0]
        scale = np.asarray(goal_scale, dtype=float).tolist()
        g = [_goal_at(gmr.goal, goal_table, scale, z, np.array([1.0, *z, *zero]))
             for z in Z.tolist()]
        gtable[1 + D_T :] = goals - np.array(g)
    return table, gtable


class ForcingTerm:
    """The fitted forcing term and goal of a :class:`tpdmp.TPDMP` (see the module docstring).

    Parameters
    ----------
    gmr : MixtureGMR
    center, scale : ndarray, shape (D_T,)
        The standardizer ``z = (T - center) / scale``.
    task_params : ndarray, shape (M, D_T)
        The demos' task parameters (the partition of unity and the demonstrated box).
    forcing_table : ndarray, shape (n_steps, 1 + D_T + M, B)
        Prior and demo correction on the phase grid, rows ``(1, z, w(z))``.
    goal_table : ndarray, shape (1 + D_T + M, B)
    forcing_scale, goal_scale : ndarray, shape (B,)
    lam : ndarray, shape (B,)
        Weights of the blend beyond the box (``extrapolation_weight_``).
    alpha_s : float
        Phase decay of the grid ``s_t = exp(-alpha_s t / tau)``.
    n_steps : int
        Samples of the grid.
    tables : bool
        Whether the tables are used (a linear prior or the demo correction).
    correction : bool
        Whether the demo correction is (its weights ``w(z)``; else 0).
    """

    def __init__(
        self, gmr: MixtureGMR, center: FloatArray, scale: FloatArray, task_params: FloatArray,
        forcing_table: FloatArray, goal_table: FloatArray, forcing_scale: FloatArray,
        goal_scale: FloatArray, lam: FloatArray, alpha_s: float, n_steps: int, tables: bool,
        correction: bool,
    ) -> None:
        self.gmr = gmr
        self.center, self.scale = _frozen(center), _frozen(scale)
        self.forcing_table, self.goal_table = _frozen(forcing_table), _frozen(goal_table)
        self.forcing_scale, self.goal_scale = _frozen(forcing_scale), _frozen(goal_scale)
        self.alpha_s, self.n_steps = alpha_s, int(n_steps)
        self.tables, self.correction = bool(tables), bool(correction)
        self.n_demos = int(task_params.shape[0])
        self.demo_z = _frozen(self.standardized(task_params))
        self.nodes = _prior.partition_nodes(self.demo_z)
        self.box = (self.demo_z.min(axis=0), self.demo_z.max(axis=0))
        uniq, group, count = self.nodes
        self._point_consts = (self.center.tolist(), self.scale.tolist(), self.box[0].tolist(),
                              self.box[1].tolist(), (uniq.tolist(), group.tolist(),
                                                     count.tolist()))
        self.lam = _frozen(lam)
        self.lam_one = self.lam == 1.0
        self.identity = bool(np.all(self.lam_one))
        self._point_blend = (self.lam.tolist(), self.lam_one.tolist())
        self._forcing_scale_list = self.forcing_scale.tolist()
        self._goal_scale_list = self.goal_scale.tolist()
        d = gmr.direct
        self._point_plan = (d, (self.n_steps - 1) / alpha_s, self.n_steps - 1, d.x_ref_list, d.pairs,
                            d.Q, d.n_dofs * d.floor.shape[0], d.n_dofs, d.floor,
                            self.forcing_table, self._forcing_scale_list)
        # the same constants as arrays for the compiled point kernel (point_forcing)
        self._point_arrays = (
            np.stack([self.center, self.scale, *self.box]), d.x_ref,
            d.pair_index, d.Q, self.forcing_table,
            np.stack([self.forcing_scale, self.lam, self.lam_one.astype(float)]),
            np.asarray(uniq, dtype=float), np.asarray(group, dtype=np.int64),
            np.asarray(count, dtype=float),
            np.array([self.n_steps - 1, not self.identity, self.tables, self.correction],
                     dtype=np.int64), (self.n_steps - 1) / alpha_s)
        self._args = (gmr, center, scale, task_params, forcing_table, goal_table, forcing_scale,
                      goal_scale, lam, alpha_s, n_steps, tables, correction)
        self._points_cache: tuple[Any, Any] = (None, None)
        self._maps_cache: tuple[Any, ...] = (None,)

    def __repr__(self) -> str:
        return (f"ForcingTerm(n_dofs={self.lam.shape[0]}, n_demos={self.n_demos}, "
                f"n_task_dims={self.center.shape[0]}, n_steps={self.n_steps})")

    def with_alpha_s(self, alpha_s: float) -> ForcingTerm:
        """The same forcing term on the phase grid of another ``alpha_s`` (a model whose
        ``alpha_s`` was changed by ``set_params`` after ``fit``)."""
        a: Any = self._args
        return ForcingTerm(*a[:9], alpha_s, *a[10:])  # type: ignore[call-arg]

    @property
    def learns_goal(self) -> bool:
        return self.gmr.goal is not None

    # -- shared parts -------------------------------------------------------------------------
    def standardized(self, T: FloatArray) -> FloatArray:
        """``z = (T - center) / scale``, T shape (..., D_T)."""
        return (T - self.center) / self.scale

    def blend(self, V: Any, Vc: Any) -> Any:
        """:func:`tpdmp.forcing._prior.blend` with this forcing term's weights."""
        return _prior.blend(V, Vc, self.lam, self.lam_one)

    def _extrapolated(self, at: Any, T: FloatArray) -> tuple[FloatArray, ...]:
        return _prior.extrapolated(at, self.standardized(T), self.box, self.lam, self.lam_one)

    def _coeffs(self, Z: FloatArray) -> FloatArray:
        """Coefficients ``(1, z, w(z))`` (n, 1 + D_T + M) of the rows of the tables."""
        w = (_prior.partition_of_unity(self.demo_z, Z, self.nodes) if self.correction
             else np.zeros((Z.shape[0], self.n_demos)))
        return np.hstack([_prior.design(Z), w])

    def outer(self, s: FloatArray, Z: FloatArray) -> FloatArray:
        """Prior plus demo correction ``P(s, T) + sum_o w_o(T) C_o(s)``, shape (n, B), at
        ``s`` (n,) and standardized ``Z`` (n, D_T)."""
        i0, frac = _prior.phase_index(s, self.alpha_s, self.n_steps)
        tab = self.forcing_table
        if np.all(Z == Z[:1]):
            c = self._coeffs(Z[:1])[0]
            return _prior.lerp_rows(np.einsum("p,npb->nb", c, tab), i0, frac)
        c = self._coeffs(Z)
        return np.einsum("qp,qpb->qb", c, _prior.lerp_rows(tab, i0, frac))

    def fixed_gmr(self, s: FloatArray, z: FloatArray, return_cov: bool
                  ) -> tuple[FloatArray, FloatArray | None]:
        """The mixture's GMR at fixed standardized ``z`` (D_T,) through the conditional GMM
        (Sect. 4.3, :func:`tpdmp.forcing._predict.gmr_fixed`), shape (n, B)."""
        return _predict.gmr_fixed(self.gmr.fixed, s, z, return_cov)

    def direct_gmr(self, s: FloatArray, Z: FloatArray) -> FloatArray:
        """The mixture's direct GMR at ``s`` (n,) and per-sample ``Z`` (n, D_T)."""
        return _predict.gmr_linear(self.gmr.direct, s, Z)

    def conditional(self, z: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Conditional GMM ``p(s, [g], F | z)`` per DOF (Sect. 4.3): weights (B, MK), means
        (B, MK, D - D_T), covariances; equals :func:`tpdmp.core.gmm.condition` to rounding."""
        log_w, mu = _predict.conditional_log(self.gmr.fixed, z)
        return np.exp(log_w), mu, self.gmr.fixed.cond.cond_cov

    def conditional_gmms(self, z: FloatArray) -> list[GMM]:
        """:meth:`conditional` over ``(s, F)`` (goal marginalized), the residual in the forcing
        term's units (``sigma_F r``): one GMM per DOF."""
        cw, cmu, cS = self.conditional(z)
        keep = np.array([0, cmu.shape[-1] - 1])
        out = []
        for b in range(cw.shape[0]):
            unit = np.array([1.0, self.forcing_scale[b]])
            out.append(GMM(cw[b] / cw[b].sum(), cmu[b][:, keep] * unit,
                           cS[b][:, keep[:, None], keep] * np.outer(unit, unit)))
        return out

    # -- grid mode ----------------------------------------------------------------------------
    def _at(self, s: FloatArray, Z: FloatArray) -> FloatArray:
        """The forcing term at ``s`` (n,) and standardized ``Z`` (n, D_T), inside the box."""
        if Z.shape[0] > 2 and np.all(Z == Z[:1]):
            mix, _ = self.fixed_gmr(s, Z[0], return_cov=False)
        else:
            mix = self.direct_gmr(s, Z)
        return mix * self.forcing_scale + self.outer(s, Z)

    def grid(self, s: FloatArray, T: FloatArray) -> FloatArray:
        """Forcing term (n, B) at phases ``s`` (n,) and task parameters ``T`` (n, D_T)."""
        return self._extrapolated(lambda rows, Z: (self._at(s[rows], Z),), T)[0]

    # -- variance mode ------------------------------------------------------------------------
    def _at_var(self, s: FloatArray, Z: FloatArray) -> tuple[FloatArray, FloatArray]:
        if np.all(Z == Z[:1]):
            mean, var = self.fixed_gmr(s, Z[0], return_cov=True)
            assert var is not None
        else:
            mean, var = _predict.gmr_linear(self.gmr.direct, s, Z, return_var=True)
        scale = self.forcing_scale
        return mean * scale + self.outer(s, Z), var * scale**2

    def variance(self, s: FloatArray, T: FloatArray) -> tuple[FloatArray, FloatArray]:
        """:meth:`grid` and the mixture's GMR variance ``sigma_F^2 Var[r | s, z]`` (n, B),
        blended beyond the box like the mean."""
        mean, var = self._extrapolated(lambda rows, Z: self._at_var(s[rows], Z), T)
        return mean, var

    # -- point mode (step) --------------------------------------------------------------------
    def points(self, T: FloatArray) -> Points:
        """Standardized ``z`` of ``T`` (D_T,) and, beyond the demonstrated box (when blended),
        of its box point, with their table coefficients (None without tables); cached for the
        last task value."""
        key = T.tolist()
        cache = self._points_cache  # read once: another thread may replace it
        if cache[0] != key:
            cache = self._points_cache = (key, self._points_of(key))
        return cache[1]

    def _points_of(self, key: list[float]) -> Points:
        """:meth:`points` of the task value ``key`` (D_T floats), not cached."""
        return _points(key, self._point_consts, not self.identity, self.tables, self.correction,
                       self.n_demos)

    def point(self, s0: float, s1: float, T: FloatArray) -> FloatArray:
        """Forcing term (2, B) at the phases ``s0, s1`` of one control period and ``T`` (D_T,):
        the numbers of :meth:`grid` to rounding, in Python floats (tests/test_fastpaths.py).

        One function for the ``step`` hot path (:func:`_point_forcing`): the phase rows, the
        direct GMR's quadratic form and the table, with the per-fit constants read once; on the
        compiled backend the same formulas in one compiled call
        (:func:`tpdmp.core._daem_numba.point_forcing`, equal to rounding), except far from every
        component (the exact per-query shift of the reference)."""
        kern = compiled_kernels()
        if kern is not None:
            out = np.empty((2, self.lam.shape[0]))
            if kern.point_forcing(s0, s1, T, *self._point_arrays, out):
                return out
        F = [_point_forcing(self._point_plan, s0, s1, z, coef) for z, coef in self.points(T)]
        return np.array(F[0] if len(F) == 1 else _prior.blend(F[0], F[1], *self._point_blend))

    # -- goal ---------------------------------------------------------------------------------
    def goal_point(self, T: FloatArray) -> FloatArray:
        """Goal (B,) at ``T`` (D_T,), blended beyond the box: the one goal computation."""
        if self.gmr.goal is None:  # callers check learns_goal first
            raise ValueError("goals were not learned as task variables")
        return self._goal_of(self.points(T))

    def _goal_of(self, pts: Points) -> FloatArray:
        """:meth:`goal_point` from the task value's :meth:`points` (goals learned)."""
        goal = self.gmr.goal
        assert goal is not None  # the callers checked
        g = [_goal_at(goal, self.goal_table, self._goal_scale_list, z, coef) for z, coef in pts]
        return np.array(g[0] if len(g) == 1 else _prior.blend(g[0], g[1], *self._point_blend))

    def goal(self, T: FloatArray) -> FloatArray:
        """Goal (n, B) of every row of ``T`` (n, D_T): the numbers of :meth:`goal_point` bit
        for bit, for many rows in one pass over the distinct ones (:func:`_goal_rows`)."""
        if T.shape[0] == 1:
            return self.goal_point(T[0])[None]
        if self.gmr.goal is None:  # callers check learns_goal first
            raise ValueError("goals were not learned as task variables")
        if T.shape[0] <= GOAL_POINT_ROWS:  # a few rows: goal_point's computation on each (the
            # same bits; the vectorized pass costs more below this), not through its cache
            return np.array([self._goal_of(self._points_of(t)) for t in T.tolist()])
        uniq, inv = np.unique(T, axis=0, return_inverse=True)
        Z = self.standardized(uniq)
        G = _goal_rows(self, Z)
        if not self.identity:
            Zc = np.minimum(np.maximum(Z, self.box[0]), self.box[1])
            rows = np.flatnonzero(np.any(Zc != Z, axis=1))
            if rows.size:
                G[rows] = _prior.blend(G[rows], _goal_rows(self, Zc[rows]), self.lam,
                                       self.lam_one)
        return G[np.asarray(inv).reshape(-1)]

    # -- terminal correction ------------------------------------------------------------------
    def terminal_coeffs(self, T: FloatArray, x0: FloatArray, goal: FloatArray, tau: float,
                        n: int, consts: DMPConstants) -> FloatArray | None:
        """Terminal-correction weights (2, B) of the motion with ``T`` (D_T,) held fixed, from
        ``x0`` to ``goal`` on ``n`` samples over ``tau`` (``consts``: k, d, alpha_s, gating).

        ``a = -R^-1 e`` is linear in the end state ``e`` (:func:`tpdmp.core.dmp.end_response`), hence
        in the start, the goal, the table coefficients and the grid sum of the mixture's GMR;
        ``-R^-1`` times each gain is cached per grid (:meth:`_terminal_maps`), so per task value
        only the weighted GMR sum over the grid is computed
        (:func:`tpdmp.forcing._predict.gmr_quadratic_sum`), blended beyond the box as :meth:`grid`.
        None where that sum declines (far from every component): the caller's array path.
        Zero where the grid cannot resolve the shapes.
        """
        maps = self._terminal_maps(tau, n, consts)
        if maps is None:
            return np.zeros((2, self.lam.shape[0]))
        grid, table, affine = maps
        parts = []
        for z, coef in self.points(T):
            mix = _predict.gmr_quadratic_sum(self.gmr.direct, grid, z)
            if mix is None or not math.isfinite(float(mix.sum())):
                return None
            a = mix.T * self.forcing_scale
            parts.append(a if coef is None else a + (coef @ table).reshape(a.shape))
        a = parts[0] if len(parts) == 1 else self.blend(parts[0], parts[1])
        return a + affine[:, :1] * x0 + affine[:, 1:] * goal

    def _terminal_maps(self, tau: float, n: int, consts: DMPConstants) -> tuple[Any, ...] | None:
        """``(phase grid, table map (P, 2 B), affine map (2, 2))`` of the terminal weights on
        one time grid: ``-R^-1`` times the end-state gains of the forcing samples
        (:class:`tpdmp.forcing._predict.PhaseGrid`), of the lerped table columns and of (start, goal)
        (with the ``-g`` of ``e = (x(tau) - g, xdot(tau))``); None where ``R`` is singular.
        Cached for the last grid."""
        key = (tau, n, *consts)
        cache = self._maps_cache  # read once
        if cache[0] != key:
            cache = self._maps_cache = (key, _terminal_maps(self, tau, n, consts))
        return cache[1]


def _terminal_maps(ft: ForcingTerm, tau: float, n: int, consts: DMPConstants
                   ) -> tuple[Any, ...] | None:
    k, d, alpha_s, gating = consts
    resp = dmp.end_response(n, tau, k, d, alpha_s, gating)

    def neg_solve(b: FloatArray) -> FloatArray | None:  # -R^-1 b, b (2, m)
        a = dmp.terminal_solve(b[0], b[1], n, tau, k, d, alpha_s, gating)
        return None if a is None else -a

    gain = neg_solve(resp.forcing_gain.T)
    if gain is None:
        return None
    _, t = dmp.check_times_grid(tau, n)
    s = dmp.phase(t, tau, alpha_s)
    i0, frac = _prior.phase_index(s, ft.alpha_s, ft.n_steps)
    tab = ft.forcing_table
    table = np.stack([gain @ _prior.lerp_rows(tab[:, p], i0, frac) for p in range(tab.shape[1])])
    affine = neg_solve(np.stack([resp.start_gain, resp.goal_gain - [1.0, 0.0]], axis=1))
    return (_predict.phase_grid(ft.gmr.direct, s, gain.T), table.reshape(tab.shape[1], -1),
            affine)


# -- the point mode in Python floats ------------------------------------------------------------
def _points(Tl: list[float], consts: tuple[Any, ...], clip: bool, tables: bool,
            correction: bool, n_demos: int) -> Points:
    """Standardized ``z`` of the task value ``Tl`` and, if ``clip`` and it lies beyond the
    demonstrated box, of the box's nearest point, each with its table coefficients
    ``(1, z, w(z))`` (``w = 0`` without the demo correction; None without ``tables``).
    ``consts`` is ``(center, scale, lo, hi, nodes)`` as Python lists."""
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


def _point_forcing(plan: tuple[Any, ...], s0: float, s1: float, z: list[float],
                   coef: FloatArray | None) -> list[list[float]]:
    """Forcing term (2 lists of B floats) at the phases ``s0, s1`` and one standardized task
    value: ``sigma_F GMR_r(s, z) + coef . table`` with the table interpolated at the phases.

    The operations of :func:`tpdmp.forcing._prior.phase_index`, :func:`tpdmp.forcing._predict.gmr_points` and
    :func:`tpdmp.forcing._prior.lerp_rows` in the same order on the same arrays, inline (the ``step``
    hot path: the same bits, tests/test_fastpaths.py); far from every component the GMR by the
    exact per-query shift (:func:`tpdmp.forcing._predict.gmr_linear`). ``plan`` is
    :attr:`ForcingTerm._point_plan`."""
    direct, rate, last, xr, pairs, Q, cut, B, floor, table, scale = plan
    j0 = min(max(-math.log(max(s0, TINY)) * rate, 0.0), float(last))
    j1 = min(max(-math.log(max(s1, TINY)) * rate, 0.0), float(last))
    i0, i1 = min(int(j0), last - 1), min(int(j1), last - 1)
    f0, f1 = j0 - i0, j1 - i1
    if len(xr) == 2:  # one task dim, unrolled: (1, s, T, s^2, s T, T^2)
        a0, a1, b = s0 - xr[0], s1 - xr[0], z[0] - xr[1]
        feats = [[1.0, a0, b, a0 * a0, a0 * b, b * b], [1.0, a1, b, a1 * a1, a1 * b, b * b]]
    else:
        feats = []
        for si in (s0, s1):
            x = [si - xr[0]] + [t - r for t, r in zip(z, xr[1:], strict=True)]
            feats.append([1.0, *x, *[x[i] * x[j] for i, j in pairs]])
    Y = np.array(feats) @ Q
    lg = Y[:, :cut].reshape(2, B, -1)  # log h_k - c_max <= 0
    h = np.exp(np.maximum(lg, floor), out=lg)
    rl = (h[:, :, None, :] @ Y[:, cut:].reshape(2, B, -1, 2)).ravel().tolist()
    num, den = rl[0::2], rl[1::2]
    if min(den) < QUAD_MIN_SUM:  # far from every component: the exact per-query shift
        num = _predict.gmr_linear(direct, np.array([s0, s1]), np.array([z, z])).ravel().tolist()
        den = [1.0] * (2 * B)  # m / 1.0 == m
    if coef is None:
        return [[m / d * c for m, d, c in zip(num[:B], den[:B], scale, strict=True)],
                [m / d * c for m, d, c in zip(num[B:], den[B:], scale, strict=True)]]
    if 0 <= i1 - i0 <= 1:  # adjacent rows (the usual control period): one slice
        tab = (coef @ table[i0 : i1 + 2]).tolist()
        t00, t01, t10, t11 = tab[0], tab[1], tab[i1 - i0], tab[i1 - i0 + 1]
    else:
        t00, t01, t10, t11 = (coef @ table[[i0, i0 + 1, i1, i1 + 1]]).tolist()
    g0, g1 = 1.0 - f0, 1.0 - f1
    return [[m / d * c + (a * g0 + b * f0)
             for m, d, c, a, b in zip(num[:B], den[:B], scale, t00, t01, strict=True)],
            [m / d * c + (a * g1 + b * f1)
             for m, d, c, a, b in zip(num[B:], den[B:], scale, t10, t11, strict=True)]]


def _goal_at(goal: _predict.DirectFactors, table: FloatArray, scale: list[float], z: list[float],
             coef: FloatArray | None) -> list[float]:
    """Goal (B floats) at one standardized task value: ``coef . table + sigma_g E[g | z]`` (the
    goal GMR over the task dims; far from every component by the exact per-query shift)."""
    g = _predict.gmr_points(goal, [z[0]], [z[1:]])[0]
    tab = [0.0] * len(scale) if coef is None else (coef @ table).tolist()
    return [t + m * c for t, m, c in zip(tab, g, scale, strict=True)]


def _goal_rows(ft: ForcingTerm, Z: FloatArray) -> FloatArray:
    """:func:`_goal_at` of every row of ``Z`` (R, D_T) (standardized task values, not blended),
    shape (R, B): the same float operations in the same order on every row, vectorized over
    the rows (:func:`tpdmp.forcing._prior.partition_point` and the quadratic features elementwise, the
    products as stacks of the single row's vector-matrix products, which give each row the
    bits of its own product; tests/test_fastpaths.py). Far from every component (a weight sum
    below :data:`tpdmp.core._numerics.QUAD_MIN_SUM`) a row is recomputed alone by the exact
    per-query shift, as :func:`tpdmp.forcing._predict.gmr_points` does."""
    f = ft.gmr.goal
    assert f is not None
    R = Z.shape[0]
    xr = f.x_ref_list
    x = [Z[:, i] - xr[i] for i in range(len(xr))]
    if len(xr) == 2:  # the unrolled features of gmr_quadratic_list
        a, b = x
        feats = [np.ones(R), a, b, a * a, a * b, b * b]
    else:
        feats = [np.ones(R), *x, *[x[i] * x[j] for i, j in f.pairs]]
    Y = np.stack(feats, axis=1)[:, None, :] @ f.Q  # (R, 1, n_out): a row's product each
    B, cut = f.n_dofs, f.n_dofs * f.floor.shape[0]
    lg = Y[:, 0, :cut].reshape(R, B, -1)
    h = np.exp(np.maximum(lg, f.floor), out=lg)
    r = h[:, :, None, :] @ Y[:, 0, cut:].reshape(R, B, -1, 2)  # (R, B, 1, 2)
    num, den = r[:, :, 0, 0], r[:, :, 0, 1]
    g = num / den
    for i in np.flatnonzero(den.min(axis=1) < QUAD_MIN_SUM):  # far: exact shift
        g[i] = _predict.gmr_linear(f, Z[i : i + 1, 0], Z[i : i + 1, 1:])[0]
    if not ft.tables:
        return 0.0 + g * ft.goal_scale
    w = (_partition_rows(Z, ft._point_consts[4]) if ft.correction
         else np.zeros((R, ft.n_demos)))
    coef = np.concatenate([np.ones((R, 1)), Z, w], axis=1)
    if B > 1:
        tab = (coef[:, None, :] @ ft.goal_table)[:, 0]
    else:  # (P,) @ (P, 1) is a dot product whose bits depend on the vector's alignment: each
        # row by itself in a new array, as the single row's coefficients are
        tab = np.array([c.copy() @ ft.goal_table for c in coef])
    return tab + g * ft.goal_scale


def _partition_rows(Z: FloatArray, nodes: tuple[Any, ...]) -> FloatArray:
    """:func:`tpdmp.forcing._prior.partition_point` of every row of ``Z`` (R, D_T), shape (R, M): the
    same operations in the same order, elementwise over the rows (so the same bits)."""
    uniq, group, count = nodes
    R, U = Z.shape[0], len(uniq)
    wu = np.zeros((R, U))
    if U == 1:
        wu[:, 0] = 1.0
    elif Z.shape[1] == 1:
        knots = np.array(uniq)[:, 0]
        x = Z[:, 0]
        left, right = x <= knots[0], x >= knots[-1]
        mid = ~(left | right)
        j = np.searchsorted(knots, x[mid], side="right") - 1  # knots[j] <= x < knots[j + 1]
        lo = knots[j]
        dx = knots[j + 1] - lo
        rows = np.flatnonzero(mid)
        wu[rows, j] = (-1.0 / dx) * (x[mid] - lo) + 1.0
        wu[rows, j + 1] = (1.0 / dx) * (x[mid] - lo) + 0.0
        wu[left, 0] = 1.0
        wu[right & ~left, -1] = 1.0
    else:
        u = np.array(uniq)
        d2 = np.zeros((R, U))
        for k in range(Z.shape[1]):  # Python's sum: 0 + the first term + the second ...
            e = Z[:, k : k + 1] - u[:, k]
            d2 = d2 + e * e
        hits = (d2 <= 1e-24).astype(float)
        with np.errstate(divide="ignore"):
            inv = np.where(hits.any(axis=1, keepdims=True), hits, 1.0 / d2)
        total = np.zeros(R)
        for k in range(U):
            total = total + inv[:, k]
        wu = inv / total[:, None]
    g = np.asarray(group)
    return wu[:, g] / np.asarray(count, dtype=float)[g]
