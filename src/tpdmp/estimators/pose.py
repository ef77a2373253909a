r"""Cartesian poses: unit-quaternion orientation DOFs for any DMP estimator.

:class:`PoseDMP` wraps a task-parameterized DMP estimator (:class:`tpdmp.TPDMP` or a DMP
baseline) and declares which columns of the demonstrations are plain DOFs (``'linear'``: one
column each) and which are unit quaternions (``'quaternion'``: four columns ``w, x, y, z``).
The estimator never sees a quaternion: each one becomes three tangent-space DOFs in which the
orientation DMP is the estimator's own linear DMP (Koutras & Doulgeri 2020; derivation on the
method page, ``docs/orientation.rst``):

* the orientation error to the goal ``q_g`` is the rotation vector ``e = 2 log(q_g q*)``
  (:func:`tpdmp.core._quaternion.error`, shortest rotation, the same for ``q`` and ``-q``);
* the estimator learns ``y = c - e`` with ``c = 2 log(q_g q_ref*)`` the goal's rotation vector
  relative to a reference orientation ``q_ref`` (the demos' mean goal). ``y`` starts at
  ``c - e_0`` and ends at its goal ``c``; the linear DMP in ``y`` is the DMP in ``e`` converging
  to ``e = 0`` (it depends on ``g - x = e`` and ``g - x_0 = e_0`` only), and the goal ``c`` is
  an ordinary 3-DOF goal that the estimator learns from the task parameters;
* the orientation is ``q = exp(-e / 2) q_g`` with ``q_g = exp(c / 2) q_ref``.

With a zero forcing term ``e(t) = e_0 h(t)`` with the DMP's scalar step response ``h``: the
motion is the geodesic from ``q_0`` to ``q_g``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from ..core import _quaternion as qt
from ..core._errors import ModelFileError
from ..core.validation import (
    FloatArray,
    as_finite_array,
    check_demos,
    check_n_steps,
    check_positive,
    check_query_task,
)
from . import _infer
from ._state import Saveable, check_keys, state_hook, take
from .base import BaseTaskDMP, DMPState

#: DOF kinds: columns they take in a demo, DOFs the wrapped estimator learns for them
KINDS: dict[str, tuple[int, int]] = {"linear": (1, 1), "quaternion": (4, 3)}
#: shorthands of ``kinds``
LAYOUTS: dict[str, tuple[str, ...]] = {
    "pose": ("linear", "linear", "linear", "quaternion"),
    "quaternion": ("quaternion",),
}
#: a demo's quaternion norms must be within this of 1 (they are normalized)
NORM_TOL = 0.01
#: largest rotation (rad) of a demo sample from its goal, and of a goal from the reference: the
#: logarithm is continuous only below pi
MAX_ANGLE = math.pi - 1e-3


class PoseState(NamedTuple):
    """State of an online pose rollout (:meth:`PoseDMP.step`).

    Attributes
    ----------
    dmp : DMPState
        The wrapped estimator's state (tangent coordinates ``y`` for the quaternion DOFs).
    pose : ndarray, shape (n_columns,)
        The pose in the demos' layout (unit quaternions).
    velocity : ndarray, shape (n_dofs,)
        Velocities of the linear DOFs and, per quaternion, the angular velocity in the fixed
        frame (rad/s, 3 components).
    start : ndarray, shape (n_columns,)
        The start pose (the tangent coordinates are re-expressed from it, the pose and the
        angular velocity when the goal orientation changes).
    """

    dmp: DMPState
    pose: FloatArray
    velocity: FloatArray
    start: FloatArray

    @property
    def t(self) -> float:
        """Time of the state."""
        return self.dmp.t


def rotation_angle(p: Any, q: Any) -> FloatArray:
    """Rotation angle between unit quaternions (rad, in ``[0, pi]``; either sign of each).

    Parameters
    ----------
    p, q : array_like, shape (..., 4)
        ``w, x, y, z``; broadcast against each other.

    Returns
    -------
    angle : ndarray, shape (...)
        ``2 atan2(|vec(p* q)|, |w(p* q)|)``, accurate near 0 and near pi.
    """
    return qt.angle(*_quaternion_args((p, "p"), (q, "q")))


def rotation_vector(q: Any, reference: Any) -> FloatArray:
    """Rotation vector (rad, fixed frame) of unit quaternions relative to a reference.

    The view of an orientation that :mod:`tpdmp.plot` draws: ``r = 2 log(q r*)``, the shortest
    rotation taking ``reference`` to ``q`` (axis ``r / |r|``, angle ``|r|`` =
    :func:`rotation_angle`); the same for either sign of each quaternion.

    Parameters
    ----------
    q, reference : array_like, shape (..., 4)
        ``w, x, y, z``, norms within :data:`NORM_TOL` of 1 (normalized); broadcast against
        each other.

    Returns
    -------
    r : ndarray, shape (..., 3)
        Components about the fixed x, y, z axes, ``|r|`` in ``[0, pi]``.
    """
    return qt.error(*_quaternion_args((q, "q"), (reference, "reference")))


def _quaternion_args(*named: tuple[Any, str]) -> list[FloatArray]:
    """Arguments ``(value, name)`` as unit quaternions (..., 4), ValueError naming them."""
    out = []
    for v, name in named:
        a = as_finite_array(v, name)
        if a.ndim == 0 or a.shape[-1] != 4:
            raise ValueError(f"{name} must have shape (..., 4) (w, x, y, z), got {a.shape}")
        out.append(_unit(a, name))
    return out


def column_names(kinds: Any) -> list[str]:
    """Default names of the columns of a demo row in the layout ``kinds``.

    Parameters
    ----------
    kinds : {'pose', 'quaternion'} or sequence of {'linear', 'quaternion'}
        As in :class:`PoseDMP`.

    Returns
    -------
    names : list of str, length n_columns
        ``x, y, z, qw, qx, qy, qz`` for ``'pose'``; otherwise ``x0, x1, ...`` for the linear
        columns and ``qw, qx, qy, qz`` per quaternion (``q0w, ..., q1w, ...`` for several).
    """
    ks = _kinds(kinds)
    if ks == LAYOUTS["pose"]:
        return ["x", "y", "z", "qw", "qx", "qy", "qz"]
    n_q = ks.count("quaternion")
    out: list[str] = []
    j = b = 0
    for k in ks:
        if k == "quaternion":
            out += [f"q{'' if n_q == 1 else b}{a}" for a in "wxyz"]
            b += 1
        else:
            out.append(f"x{j}")
            j += 1
    return out


def _estimator_labels(kinds: tuple[str, ...], names: Sequence[str]) -> tuple[tuple[str, str], ...]:
    """How the wrapped estimator's messages name its DOFs (``BaseTaskDMP._dof_name``): a linear
    DOF by its column, a tangent DOF as a component of the orientation's rotation vector (rad)."""
    out: list[tuple[str, str]] = []
    c = 0
    for k in kinds:
        if k == "linear":
            out.append((f"column {names[c]} (in the demos' units)", ""))
        else:
            cols = ",".join(names[c:c + 4])
            out += [(f"the {a} component of the rotation vector (fixed axes) of the orientation "
                     f"{cols}", " rad") for a in "xyz"]
        c += KINDS[k][0]
    return tuple(out)


def _kinds(kinds: Any) -> tuple[str, ...]:
    if isinstance(kinds, str):
        if kinds not in LAYOUTS:
            raise ValueError(f"kinds must be one of {sorted(LAYOUTS)} or a sequence of "
                             f"{sorted(KINDS)}, got {kinds!r}")
        return LAYOUTS[kinds]
    if (not isinstance(kinds, Sequence) or len(kinds) == 0
            or not all(isinstance(k, str) and k in KINDS for k in kinds)):
        raise ValueError(f"kinds must be one of {sorted(LAYOUTS)} or a non-empty sequence of "
                         f"{sorted(KINDS)}, got {kinds!r}")
    return tuple(kinds)


class _Layout:
    """Where each DOF kind sits in a demo row (columns) and in the estimator's DOFs."""

    def __init__(self, kinds: tuple[str, ...]) -> None:
        self.kinds = kinds
        col = dof = 0
        self.lin_cols: list[int] = []
        self.quat_dofs: list[int] = []
        self.lin_dofs: list[int] = []
        self.quats: list[tuple[int, int]] = []  # (first column, first DOF)
        for k in kinds:
            if k == "linear":
                self.lin_cols.append(col)
                self.lin_dofs.append(dof)
            else:
                self.quats.append((col, dof))
                self.quat_dofs += [dof, dof + 1, dof + 2]
            col += KINDS[k][0]
            dof += KINDS[k][1]
        self.n_cols, self.n_dofs = col, dof

    def quat(self, P: FloatArray, b: int) -> FloatArray:
        c = self.quats[b][0]
        return P[..., c:c + 4]

    def tangent(self, Y: FloatArray, b: int) -> FloatArray:
        d = self.quats[b][1]
        return Y[..., d:d + 3]


class PoseDMP(Saveable):
    """A task-parameterized DMP of positions and unit-quaternion orientations.

    Parameters
    ----------
    estimator : BaseTaskDMP, optional
        The estimator that learns the forcing terms (and goals), unfitted or fitted; it is
        copied (``type(estimator)(**estimator.get_params())``) and never changed. Default
        :class:`tpdmp.TPDMP` with its defaults.
    kinds : {'pose', 'quaternion'} or sequence of {'linear', 'quaternion'}
        The declared layout of a demo row: ``'linear'`` one column, ``'quaternion'`` four
        columns ``w, x, y, z``. ``'pose'`` is ``x, y, z, qw, qx, qy, qz`` (7 columns),
        ``'quaternion'`` a quaternion alone (4 columns).

    Attributes
    ----------
    estimator_ : BaseTaskDMP
        The fitted copy of ``estimator``: it learns the linear DOFs as given and 3 tangent DOFs
        per quaternion (see the module docstring).
    kinds_ : tuple of str
    dof_names_ : list of str, optional
        Column labels saved with the model when set (``tpdmp fit`` sets the demo file's).
    q_ref_ : ndarray, shape (n_quaternions, 4)
        Reference orientation of each quaternion DOF: the mean demonstrated goal
        (:func:`tpdmp.core._quaternion.mean`, independent of signs and order).
    start_ : ndarray, shape (n_columns,)
        Default start: the mean demonstrated start (quaternions: normalized mean of the
        sign-aligned starts).
    goal_ : ndarray, shape (n_columns,)
        Default goal: the mean demonstrated goal, the one :meth:`generate` aims at when the
        goals are not learned (quaternions: ``exp(c / 2) q_ref`` with ``c`` the mean of the
        goals' rotation vectors relative to ``q_ref_``); :meth:`predict_goal` gives the learned
        goal for task parameters.

    Notes
    -----
    The demos' quaternions may have either sign at any sample (``q`` and ``-q`` are one
    rotation): they are made sign-continuous within a demo and aligned across demos, and the
    tangent coordinates do not depend on the signs. Every sample must be less than
    :data:`MAX_ANGLE` from its demo's goal, and every goal less than that from the reference.
    Generated quaternions have unit norm to rounding (about 2e-16).
    """

    estimator_: BaseTaskDMP
    kinds_: tuple[str, ...]
    dof_names_: list[str]
    q_ref_: FloatArray
    start_: FloatArray
    goal_: FloatArray
    _layout: _Layout
    _q_ref_list: list[list[float]]

    def __init__(self, estimator: Any = None, kinds: Any = "pose") -> None:
        self.estimator = estimator
        self.kinds = kinds

    def get_params(self) -> dict[str, Any]:
        """Constructor parameters.

        Returns
        -------
        params : dict of str -> object
            ``{'estimator': ..., 'kinds': ...}``.
        """
        return {"estimator": self.estimator, "kinds": self.kinds}

    # -- conversions -----------------------------------------------------------------------------
    def _to_tangent(self, P: FloatArray, C: FloatArray, Qg: FloatArray) -> FloatArray:
        """Poses ``P`` (n, n_cols) to estimator DOFs (n, n_dofs) for goals ``Qg`` (n_quat, 4)
        with rotation vectors ``C`` (n_quat, 3) relative to the references."""
        lay = self._layout
        Y = np.empty(P.shape[:-1] + (lay.n_dofs,))
        Y[..., lay.lin_dofs] = P[..., lay.lin_cols]
        for b, (_, d) in enumerate(lay.quats):
            Y[..., d:d + 3] = C[b] - qt.error(Qg[b], lay.quat(P, b))
        return Y

    def _to_pose(self, Y: FloatArray, G: FloatArray, Yd: FloatArray | None = None
                 ) -> tuple[FloatArray, FloatArray | None]:
        """Estimator DOFs ``Y`` (n, n_dofs) with goals ``G`` (n or 1, n_dofs) to poses
        (n, n_cols), and velocities ``Yd`` to linear and angular velocities (n, n_dofs)."""
        lay = self._layout
        P = np.empty(Y.shape[:-1] + (lay.n_cols,))
        P[..., lay.lin_cols] = Y[..., lay.lin_dofs]
        V = None if Yd is None else np.array(Yd, dtype=float)
        for b, (c, _) in enumerate(lay.quats):
            cg = lay.tangent(G, b)
            e = cg - lay.tangent(Y, b)
            qg = qt.mul(qt.exp(cg / 2.0), self.q_ref_[b])
            P[..., c:c + 4] = qt.mul(qt.exp(-e / 2.0), qg)
            if V is not None and Yd is not None:
                # q = Exp(-e) q_g, e = c - y, c constant on a sample interval: omega = J_l(-e) y'
                V[..., lay.quats[b][1]:lay.quats[b][1] + 3] = np.einsum(
                    "...ij,...j->...i", qt.left_jacobian(-e), lay.tangent(Yd, b))
        return P, V

    def _pose_one(self, y: FloatArray, g: FloatArray, yd: FloatArray
                  ) -> tuple[FloatArray, FloatArray]:
        """:meth:`_to_pose` of one state (``y``, goal ``g``, velocity ``yd``, each (n_dofs,)) in
        Python floats (a control step; equal to the array path to rounding)."""
        lay = self._layout
        yl, gl, vl = y.tolist(), g.tolist(), yd.tolist()
        P = [0.0] * lay.n_cols
        for c, d in zip(lay.lin_cols, lay.lin_dofs, strict=True):
            P[c] = yl[d]
        for b, (c, d) in enumerate(lay.quats):
            cg = gl[d:d + 3]
            me = [yi - ci for yi, ci in zip(yl[d:d + 3], cg, strict=True)]  # -e
            qg = qt.mul1(qt.exp1([0.5 * ci for ci in cg]), self._q_ref_list[b])
            P[c:c + 4] = qt.mul1(qt.exp1([0.5 * v for v in me]), qg)
            vl[d:d + 3] = qt.left_jacobian_apply1(me, vl[d:d + 3])
        return np.array(P), np.array(vl)

    def _pose_arg(self, value: Any, name: str) -> FloatArray:
        """A pose (n_cols,) given by the user: finite, quaternions of unit norm (normalized)."""
        lay = self._layout
        P = np.array(as_finite_array(value, name, ndim=1), dtype=float)
        if P.shape != (lay.n_cols,):
            raise ValueError(f"{name} must have shape ({lay.n_cols},) (layout {lay.kinds}), got "
                             f"{P.shape}")
        for b, (c, _) in enumerate(lay.quats):
            P[c:c + 4] = _unit(P[c:c + 4], f"{name} ({self._quat_columns(b)})")
        return P

    def _goal_tangent(self, goal: Any) -> FloatArray:
        """A goal pose (n_cols,) as the estimator's goal (n_dofs,)."""
        lay = self._layout
        P = self._pose_arg(goal, "goal")
        g = np.empty(lay.n_dofs)
        g[lay.lin_dofs] = P[lay.lin_cols]
        for b, (_, d) in enumerate(lay.quats):
            g[d:d + 3] = qt.error(lay.quat(P, b), self.q_ref_[b])
        return g

    def _start_tangent(self, start: Any, g: FloatArray) -> FloatArray:
        """The start pose (default ``start_``) as estimator DOFs for the estimator goal ``g``."""
        lay = self._layout
        P = self.start_ if start is None else self._pose_arg(start, "start")
        C = np.array([lay.tangent(g, b) for b in range(len(lay.quats))]).reshape(-1, 3)
        Qg = qt.mul(qt.exp(C / 2.0), self.q_ref_)
        return self._to_tangent(P, C, Qg)

    # -- fitting ---------------------------------------------------------------------------------
    def fit(self, demos: Any, task_params: Any, times: Any = None, *, goals: Any = None,
            goal_as_task_param: bool | str = "auto", align: str | None = None) -> PoseDMP:
        """Learn from pose demonstrations.

        Parameters
        ----------
        demos : list of array_like, each shape (n_steps_o, n_columns)
            Rows in the declared layout (``kinds``); quaternion norms within :data:`NORM_TOL`
            of 1 (they are normalized), either sign.
        task_params : array_like, shape (n_demos, n_task_dims)
        times : list of array_like, each shape (n_steps_o,), optional
        goals : array_like, shape (n_demos, n_columns), optional
            Goal poses; default each demo's last sample.
        goal_as_task_param : {'auto', True, False}
            As in :meth:`tpdmp.BaseTaskDMP.fit`, for the linear DOFs and the goal orientations
            (3 DOFs each: their rotation vectors relative to ``q_ref_``).
        align : {None, 'dtw'}
            Temporal alignment of repeated recordings, as in :meth:`tpdmp.BaseTaskDMP.fit`
            (:mod:`tpdmp.estimators._align`), done by the estimator on its DOFs (the tangent coordinates of
            the quaternions); default None.

        Returns
        -------
        self
        """
        kinds = _kinds(self.kinds)
        est = _new_estimator(self.estimator)
        lay = _Layout(kinds)
        names = self._column_names(kinds)
        est._dof_labels = _estimator_labels(kinds, names)  # its warnings name our columns
        demo_list, time_list = check_demos(demos, times)
        if demo_list[0].shape[1] != lay.n_cols:
            raise ValueError(f"demos must have {lay.n_cols} columns for kinds {kinds}, got "
                             f"{demo_list[0].shape[1]}")
        demo_list = [d.copy() for d in demo_list]
        G = None
        if goals is not None:
            G = np.array(as_finite_array(goals, "goals", ndim=2), dtype=float)
            if G.shape != (len(demo_list), lay.n_cols):
                raise ValueError(f"goals must have shape (n_demos, n_columns) = "
                                 f"{(len(demo_list), lay.n_cols)}, got {G.shape}")
        # sign continuity within a demo, one hemisphere across demos, goals and references
        n_q = len(lay.quats)
        q_ref = np.empty((n_q, 4))
        Qg = np.empty((len(demo_list), n_q, 4))
        for b, (c, _) in enumerate(lay.quats):
            for o, d in enumerate(demo_list):
                d[:, c:c + 4] = qt.make_continuous(
                    _unit(d[:, c:c + 4], f"demos[{o}] ({self._quat_columns(b)})"))
                Qg[o, b] = (d[-1, c:c + 4] if G is None
                            else _unit(G[o, c:c + 4], f"goals[{o}] ({self._quat_columns(b)})"))
            q_ref[b] = qt.mean(Qg[:, b])
            for o, d in enumerate(demo_list):  # one hemisphere: the reference's
                if float(Qg[o, b] @ q_ref[b]) < 0.0:
                    Qg[o, b] = -Qg[o, b]
                d[:, c:c + 4] = qt.align(d[:, c:c + 4], q_ref[b])
        C = np.empty((len(demo_list), n_q, 3))
        for b in range(n_q):
            C[:, b] = qt.error(Qg[:, b], q_ref[b])
            _check_angle(C[:, b], f"the goals of {self._quat_columns(b)} from their mean",
                         sequence=False)
        self_like = _Fitted(lay, q_ref)
        Y = []
        for o, d in enumerate(demo_list):
            y = self_like._to_tangent(d, C[o], Qg[o])
            for b in range(n_q):
                _check_angle(C[o, b] - lay.tangent(y, b),
                             f"demos[{o}] ({self._quat_columns(b)}) from its goal")
            Y.append(y)
        Yg = None
        if G is not None:
            Yg = np.empty((len(demo_list), lay.n_dofs))
            Yg[:, lay.lin_dofs] = G[:, lay.lin_cols]
            for b in range(n_q):
                Yg[:, lay.quats[b][1]:lay.quats[b][1] + 3] = C[:, b]
        est.fit(Y, task_params, time_list, goals=Yg, goal_as_task_param=goal_as_task_param,
                align=align)
        if est.learns_goal_ and type(est)._generate_goal is not BaseTaskDMP._generate_goal:
            raise ValueError(f"{type(est).__name__} learns a goal that changes along the motion;"
                             " PoseDMP needs one goal per task value: fit with "
                             "goal_as_task_param=False or use another estimator")
        starts = np.array([d[0] for d in demo_list])
        start = starts.mean(axis=0)
        for c, _ in lay.quats:
            start[c:c + 4] = qt.normalize(start[c:c + 4])
        goal = self_like._to_pose(est.goal_[None], est.goal_[None])[0][0]
        # one update: a thread reading the model sees the old fitted state or all of the new
        self.__dict__.update(estimator_=est, kinds_=kinds, q_ref_=q_ref, start_=start,
                             goal_=goal, _layout=lay, _q_ref_list=q_ref.tolist())
        return self

    def _column_names(self, kinds: tuple[str, ...]) -> list[str]:
        """``dof_names_`` if set for this layout, else :func:`column_names`."""
        names = getattr(self, "dof_names_", None)
        n_cols = sum(KINDS[k][0] for k in kinds)
        return [str(n) for n in names] if names and len(names) == n_cols else column_names(kinds)

    def _quat_columns(self, b: int) -> str:
        """Quaternion ``b`` in messages: ``columns qw,qx,qy,qz`` (its column names)."""
        kinds = getattr(self, "kinds_", None) or _kinds(self.kinds)
        names = self._column_names(kinds)
        c = _Layout(kinds).quats[b][0]
        return f"columns {','.join(names[c:c + 4])}"

    def _fitted(self) -> BaseTaskDMP:
        est = getattr(self, "estimator_", None)
        if est is None:
            raise ValueError("this PoseDMP is not fitted; call fit() first")
        return est

    # -- generation ------------------------------------------------------------------------------
    def _goals_along(self, est: BaseTaskDMP, Tm: FloatArray, goal: FloatArray | None
                     ) -> FloatArray:
        """Estimator goal per sample (n, n_dofs) or (1, n_dofs): sample 0 the first interval's,
        sample ``j`` the goal of interval ``j - 1`` (the one that drove it there, as
        :meth:`step`)."""
        if goal is not None:
            return goal[None]
        if not est.learns_goal_:
            return est.goal_[None]
        Ti = Tm[:-1]
        if np.all(Ti == Ti[:1]):
            return est._predict_goal(Ti[:1])[:1]
        Gi = est._predict_goal(Ti)
        return np.vstack([Gi[:1], Gi])

    def generate(
        self, task_params: Any, start: Any = None, goal: Any = None, duration: Any = None,
        n_steps: Any = None, return_velocities: bool = False, t_end: Any = None,
    ) -> tuple[FloatArray, ...]:
        """Generate a pose trajectory for new task parameters.

        Parameters
        ----------
        task_params : array_like or callable
            As in :meth:`tpdmp.BaseTaskDMP.generate`. When they change during the motion and
            the goals are learned, the goal orientation changes with them and the tangent
            state is re-expressed for the new goal (:meth:`step`; the rollout is then the
            :meth:`step` loop).
        start, goal : array_like, shape (n_columns,), optional
            Start and goal poses (quaternions of either sign, normalized); default the mean
            demonstrated start and the learned (or mean demonstrated) goal.
        duration, n_steps, t_end :
            As in :meth:`tpdmp.BaseTaskDMP.generate`.
        return_velocities : bool
            Also return the velocities of the linear DOFs and the angular velocities (rad/s,
            fixed frame) of the quaternion DOFs.

        Returns
        -------
        times : ndarray, shape (n_steps,)
        poses : ndarray, shape (n_steps, n_columns)
            Unit quaternions in the quaternion columns.
        velocities : ndarray, shape (n_steps, n_dofs), if ``return_velocities``
        """
        est = self._fitted()
        tau = est.duration_ if duration is None else check_positive(duration, "duration")
        n = est.n_steps_ if n_steps is None else check_n_steps(n_steps)
        _, t = est._time_grid(tau, n, t_end)
        Tm = est._task_sequence(task_params, t)
        g = None if goal is None else self._goal_tangent(goal)
        G = self._goals_along(est, Tm, g)
        if G.shape[0] > 1:  # the goal changes: re-expressed at each change, as step does
            est._warn_extrapolation(Tm[:-1])
            st = self.initial_state(Tm[0], start=start, duration=duration, n_steps=n_steps)
            rows = [st]
            for j in range(len(t) - 1):
                st = self.step(st, Tm[j])
                rows.append(st)
            P = np.array([r.pose for r in rows])
            V = np.array([r.velocity for r in rows])
            return (t, P, V) if return_velocities else (t, P)
        y0 = self._start_tangent(start, G[0])
        arg = Tm if callable(task_params) else task_params
        tt, Y, Yd = est.generate(arg, start=y0, goal=g, duration=duration, n_steps=n_steps,
                                 return_velocities=True, t_end=t_end)
        if not return_velocities:
            return tt, self._to_pose(Y, G)[0]
        P, Vo = self._to_pose(Y, G, Yd)
        assert Vo is not None
        return tt, P, Vo

    def initial_state(
        self, task_params: Any = None, start: Any = None, goal: Any = None,
        duration: Any = None, n_steps: Any = None,
    ) -> PoseState:
        """State at ``t = 0`` for :meth:`step`.

        Parameters
        ----------
        task_params : array_like, shape (n_task_dims,), optional
            The task parameters of the first step; needed when goals are learned and no
            ``goal`` is given (the start's tangent coordinates are relative to that goal).
        start, goal, duration, n_steps :
            As in :meth:`generate`.

        Returns
        -------
        PoseState
        """
        est = self._fitted()
        g = None if goal is None else self._goal_tangent(goal)
        if g is None and est.learns_goal_:
            if task_params is None:
                raise ValueError("task_params is required: the goals are learned, and the "
                                 "start is taken relative to the goal of the first step")
            T = est._check_task_range(check_query_task(task_params, est.n_task_dims_))
            gT = est._predict_goal(T[None])[0]
        else:
            gT = est.goal_ if g is None else g
        y0 = self._start_tangent(start, gT)
        inner = est.initial_state(start=y0, goal=g, duration=duration, n_steps=n_steps)
        inner = inner._replace(goal=np.array(gT, dtype=float))
        P, V = self._pose_one(inner.x, inner.goal, inner.xd)
        return PoseState(inner, P, V, P.copy())

    def step(self, state: PoseState, task_params: Any) -> PoseState:
        """Advance one control period (pure: returns a new state).

        Parameters
        ----------
        state : PoseState
            From :meth:`initial_state` or a previous :meth:`step`.
        task_params : array_like, shape (n_task_dims,)

        Returns
        -------
        PoseState
            Repeated calls reproduce :meth:`generate` (same rollout, same conversion).

        Notes
        -----
        When the learned goal orientation changes (new task parameters), the state is first
        re-expressed for the new goal: the orientation, its start and its angular velocity stay
        what they are, their tangent coordinates are recomputed (Koutras & Doulgeri 2020), so
        the orientation never jumps.
        """
        est = self._fitted()
        if type(state) is not PoseState:
            raise ValueError(f"state must be a PoseState from initial_state() or step(), got "
                             f"{type(state).__name__}")
        inner = state.dmp
        if est.learns_goal_ and not inner.fixed_goal and self._layout.quats:
            c = self._goal_of(est, task_params)
            if not np.array_equal(c[self._layout.quat_dofs], inner.goal[self._layout.quat_dofs]):
                inner = self._reexpress(state, c)
        inner = est.step(inner, task_params)
        P, V = self._pose_one(inner.x, inner.goal, inner.xd)
        return PoseState(inner, P, V, state.start)

    def _goal_of(self, est: BaseTaskDMP, task_params: Any) -> FloatArray:
        """The estimator's goal (n_dofs,) for ``task_params`` (cached for the last value)."""
        cache = getattr(self, "_goal_cache", None)
        if (cache is not None and cache[1] is est and type(task_params) is np.ndarray
                and task_params.dtype == np.float64 and task_params.tobytes() == cache[0]):
            return cache[2]  # the control loop's usual case: the same T as the last step
        T = est._check_task_range(check_query_task(task_params, est.n_task_dims_))
        c = est._predict_goal(T[None])[0]
        self._goal_cache = (T.tobytes(), est, c)  # replaced whole: readers see old or new
        return c

    def _reexpress(self, state: PoseState, c: FloatArray) -> DMPState:
        """The estimator state of ``state`` relative to the new goal ``c`` (n_dofs,): for each
        quaternion the tangent coordinates of the current orientation, of the start and the
        velocity ``y' = J_l(-e)^-1 omega`` for the new goal (Koutras & Doulgeri: the state is
        the orientation and the angular velocity, the error is taken to the goal of now)."""
        lay = self._layout
        d0 = state.dmp
        y, yd, y0 = d0.x.copy(), d0.xd.copy(), d0.start.copy()
        for b, (col, d) in enumerate(lay.quats):
            cb = c[d:d + 3]
            qg = qt.mul(qt.exp(cb / 2.0), self.q_ref_[b])
            e = qt.error(qg, state.pose[col:col + 4])
            y[d:d + 3] = cb - e
            yd[d:d + 3] = qt.left_jacobian_inv_apply1((-e).tolist(),
                                                      state.velocity[d:d + 3].tolist())
            y0[d:d + 3] = cb - qt.error(qg, state.start[col:col + 4])
        return d0._replace(x=y, xd=yd, start=y0, goal=np.array(c, dtype=float))

    def predict_goal(self, task_params: Any) -> FloatArray:
        """Learned goal pose for task parameters (unit quaternions).

        Parameters
        ----------
        task_params : array_like, shape (n_task_dims,)

        Returns
        -------
        goal : ndarray, shape (n_columns,)
        """
        est = self._fitted()
        if not est.learns_goal_:
            raise ValueError("goals were not learned: fit with goal_as_task_param=True")
        T = est._check_task_range(check_query_task(task_params, est.n_task_dims_))
        est._warn_extrapolation(T[None])
        c = est._predict_goal(T[None])[:1]
        return self._to_pose(c, c)[0][0]

    def trajectory_uncertainty(
        self, task_params: Any, start: Any = None, goal: Any = None, duration: Any = None,
        n_steps: Any = None, kind: str = "calibrated", correlation: str | None = None,
        reference: Any = None,
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Mean pose trajectory and its predictive standard deviation.

        :func:`tpdmp.estimators.uncertainty.trajectory_uncertainty` of the wrapped estimator in its own
        DOFs. For a quaternion the three standard deviations are those of the tangent
        coordinates ``y = c - e`` (rad): the rotation vector of the remaining rotation to the
        goal, in the fixed frame, plus the goal's own error when goals are learned. For small
        errors they are the standard deviations of the orientation's rotation about the three
        fixed axes.

        With ``reference`` they are instead those of the orientation's rotation vector relative
        to the reference, ``r = 2 log(q q_r*)`` (:func:`rotation_vector`, what
        :mod:`tpdmp.plot` draws), to first order: a change ``dy`` of the tangent coordinates
        turns the orientation by ``omega = J_l(-e) dy`` (fixed frame) and changes ``r`` by
        ``J_l(r)^-1 omega``, so with ``A = J_l(r)^-1 J_l(-e)`` (a solve, no inverse) and the
        three tangent coordinates taken as independent, ``sd_r = sqrt((A * A) @ sd_y^2)``.
        ``A = I`` where ``r = -e`` (the reference is the goal); otherwise the band mixes the
        axes by up to half the rotation angle between reference and goal.

        Parameters
        ----------
        task_params : array_like, shape (n_task_dims,)
        start, goal, duration, n_steps :
            As in :meth:`generate`.
        kind : {'calibrated', 'loo', 'gmr'}
            As in :func:`tpdmp.estimators.uncertainty.trajectory_uncertainty`; ``'gmr'`` is the
            GMR variance of the tangent-space forcing term propagated through the tangent DMP
            (estimators with a forcing variance, :class:`tpdmp.TPDMP`).
        correlation : {'independent', 'full'}, optional
            ``kind='gmr'`` only (default 'independent'), as there.
        reference : array_like, shape (n_columns,), optional
            A pose whose quaternions are the references of the returned rotation sd (its
            linear columns are not used); default None: the tangent coordinates' sd.

        Returns
        -------
        times : ndarray, shape (n_steps,)
        mean : ndarray, shape (n_steps, n_columns)
        sd : ndarray, shape (n_steps, n_dofs)
            The linear DOFs' sd and 3 rotation sd (rad) per quaternion.
        """
        from . import uncertainty

        est = self._fitted()
        ref = None if reference is None else self._pose_arg(reference, "reference")
        T = est._check_task_range(check_query_task(task_params, est.n_task_dims_))
        g = None if goal is None else self._goal_tangent(goal)
        G = self._goals_along(est, np.vstack([T, T]), g)
        y0 = self._start_tangent(start, G[0])
        t, mean, sd = uncertainty.trajectory_uncertainty(
            est, T, start=y0, goal=g, duration=duration, n_steps=n_steps,
            correlation=correlation, kind=kind)
        P = self._to_pose(mean, G)[0]
        if ref is not None:
            sd = self._rotation_sd(mean, G, P, sd, ref)
        return t, P, sd

    def _rotation_sd(self, Y: FloatArray, G: FloatArray, P: FloatArray, sd: FloatArray,
                     ref: FloatArray) -> FloatArray:
        """The tangent sd of the poses ``P`` (from ``Y`` with goals ``G``) as the sd of their
        rotation vectors relative to the quaternions of ``ref`` (see
        :meth:`trajectory_uncertainty`)."""
        lay = self._layout
        out = np.array(sd, dtype=float)
        for b, (c, d) in enumerate(lay.quats):
            e = lay.tangent(G, b) - lay.tangent(Y, b)
            r = qt.error(P[:, c:c + 4], ref[c:c + 4])
            A = np.linalg.solve(qt.left_jacobian(r), qt.left_jacobian(-e))
            out[:, d:d + 3] = np.sqrt(np.einsum("nij,nj->ni", A * A, sd[:, d:d + 3] ** 2))
        return out

    def demonstrations(self) -> tuple[FloatArray, FloatArray]:
        """The demonstrations the model learned from, as poses.

        Returns
        -------
        times : ndarray, shape (n_steps,)
            The common time grid of the (resampled) demos.
        poses : ndarray, shape (n_demos, n_steps, n_columns)
            Each demo resampled, its quaternions made sign-continuous and aligned with the
            reference (the rotations the demos gave, either sign); unit quaternions. With
            repeated recordings of a task value: their mean, as the estimator learned it.
        """
        est = self._fitted()
        P = np.array([self._to_pose(est.positions_[o], est.goals_[o][None])[0]
                      for o in range(est.n_demos_)])
        return np.array(est.times_, dtype=float), P

    def infer_task(
        self, times: Any, positions: Any, *, duration: Any = None, goal: Any = None,
        widen: Any = _infer.WIDEN, uncertainty: str = "calibrated",
    ) -> _infer.TaskEstimate:
        """The task parameters of a pose motion in progress, from its first part.

        :meth:`tpdmp.BaseTaskDMP.infer_task` on poses: for a candidate ``T`` the wrapped
        estimator's motion starts at the observed first pose (its tangent coordinates for the
        candidate's goal) and is compared with the observed poses, a linear DOF by its
        difference, a quaternion by the rotation vector ``2 log(q_model q_obs*)`` (rad, the
        rotation-angle log map), each divided by the estimator's range of that DOF.

        Parameters
        ----------
        times : array_like, shape (n,)
            Time stamps, strictly increasing; the motion starts at ``times[0]``.
        positions : array_like, shape (n, n_columns)
            Observed poses in the declared layout (quaternions of either sign, norms within
            :data:`NORM_TOL` of 1); ``positions[0]`` is the start.
        duration, widen, uncertainty :
            As in :meth:`tpdmp.BaseTaskDMP.infer_task`.
        goal : array_like, shape (n_columns,), optional
            The goal pose if it is known.

        Returns
        -------
        TaskEstimate
            ``residual_rms`` per estimator DOF: the linear DOFs' units, rad for the three
            rotation-vector components of a quaternion.
        """
        est = self._fitted()
        lay = self._layout

        def frame(tau: float) -> tuple[FloatArray, _infer.Frame]:
            g = None if goal is None else self._goal_tangent(goal)
            u, P = _infer.check_observation(times, positions, lay.n_cols, tau)
            P = P.copy()
            for b, (c, _) in enumerate(lay.quats):
                P[:, c:c + 4] = _unit(P[:, c:c + 4], f"positions ({self._quat_columns(b)})")
            return u, _PoseFrame(self, est, P, g)

        return _infer.infer_task(est, times, positions, duration=duration, widen=widen,
                                 uncertainty=uncertainty, frame=frame)

    def reproduction_errors(self) -> FloatArray:
        """How far the model is from its own (resampled, sign-aligned) demonstrations.

        Returns
        -------
        errors : ndarray, shape (n_demos, n_kinds)
            Per demo and entry of ``kinds``: ``max_t |x - x_demo|`` of a linear DOF, the largest
            rotation angle (rad) between the generated and the demonstrated orientation of a
            quaternion; each demo generated at its own task parameters from its own start (the
            goal as :meth:`generate` gives it).
        """
        est = self._fitted()
        lay = self._layout
        out = np.empty((est.n_demos_, len(lay.kinds)))
        lin = [i for i, k in enumerate(lay.kinds) if k == "linear"]
        quat = [i for i, k in enumerate(lay.kinds) if k == "quaternion"]
        _, demos = self.demonstrations()
        for o, ref in enumerate(demos):
            _, P = self.generate(est.task_params_[o], start=ref[0])
            out[o, lin] = np.abs(P[:, lay.lin_cols] - ref[:, lay.lin_cols]).max(axis=0)
            for b, i in enumerate(quat):
                out[o, i] = qt.angle(lay.quat(P, b), lay.quat(ref, b)).max()
        return out

    # -- files -----------------------------------------------------------------------------------
    def _get_state(self) -> tuple[dict[str, Any], dict[str, np.ndarray], dict[str, Any]]:
        from ..core._registry import registered_name

        est: Any = self._fitted()
        name = registered_name(type(est))
        if name is None:
            raise ValueError(f"save supports a PoseDMP of a registered estimator, not of "
                             f"{type(est).__name__}")
        p, arrays, own = est._get_state()
        params = {"kinds": list(self.kinds_), "estimator": name, "estimator_params": p}
        state = {f"{_PREFIX}{k}": v for k, v in arrays.items()}
        state.update({"pose.q_ref": self.q_ref_, "pose.start": self.start_})
        meta: dict[str, Any] = {"estimator_meta": own}
        names = getattr(self, "dof_names_", None)  # optional column labels (set by the CLI)
        if names:
            meta["dof_names"] = [str(n) for n in names]
        return params, state, meta

    @classmethod
    @state_hook
    def _from_state(cls, params: Any, arrays: Mapping[str, np.ndarray],
                    meta: Mapping[str, Any]) -> PoseDMP:
        from ..core._registry import estimator_class

        check_keys(meta, ("version", "estimator_meta", "dof_names"))
        if not isinstance(params, dict) or set(params) != {"kinds", "estimator",
                                                           "estimator_params"}:
            raise ModelFileError("PoseDMP parameters must be kinds, estimator, "
                                 "estimator_params")
        kinds = _kinds(params["kinds"])
        inner_meta = meta.get("estimator_meta")
        if not isinstance(inner_meta, dict):
            raise ModelFileError("metadata 'estimator_meta' must be an object")
        inner_cls = estimator_class(params["estimator"])
        if not issubclass(inner_cls, BaseTaskDMP):
            raise ModelFileError(f"PoseDMP cannot wrap {params['estimator']}")
        sub = {k[len(_PREFIX):]: v for k, v in arrays.items() if k.startswith(_PREFIX)}
        est = inner_cls._from_state(params["estimator_params"], sub,
                                    {**inner_meta, "version": meta["version"]})
        lay = _Layout(kinds)
        if est.n_dofs_ != lay.n_dofs:
            raise ModelFileError(f"the estimator has {est.n_dofs_} DOFs, kinds {kinds} need "
                                 f"{lay.n_dofs}")
        q_ref = take(arrays, "pose.q_ref", (len(lay.quats), 4))
        start = take(arrays, "pose.start", (lay.n_cols,))
        norms = [np.linalg.norm(q_ref, axis=1)] + [
            np.atleast_1d(np.linalg.norm(start[c:c + 4])) for c, _ in lay.quats]
        if not all(np.all(np.abs(nm - 1.0) <= 1e-12) for nm in norms):
            raise ModelFileError("pose.q_ref and the start's quaternions must be unit "
                                 "quaternions")
        names = meta.get("dof_names")
        if names is not None and not (
                isinstance(names, list) and len(names) == lay.n_cols
                and all(isinstance(n, str) and len(n) <= 200 for n in names)):
            raise ModelFileError(f"dof_names must be {lay.n_cols} short strings (one per column)")
        model = cls(estimator=type(est)(**est.get_params()), kinds=params["kinds"])
        model.__dict__.update(estimator_=est, kinds_=kinds, q_ref_=q_ref, start_=start,
                              _layout=lay, _q_ref_list=q_ref.tolist())
        if names is not None:
            model.dof_names_ = names
        est._dof_labels = _estimator_labels(kinds, model._column_names(kinds))
        model.goal_ = model._to_pose(est.goal_[None], est.goal_[None])[0][0]
        return model


_PREFIX = "estimator."


class _PoseFrame(_infer.Frame):
    """Observed poses against the wrapped estimator's tangent-space motions."""

    def __init__(self, pose: PoseDMP, est: BaseTaskDMP, P: FloatArray,
                 goal: FloatArray | None) -> None:
        super().__init__(est, P, goal)
        self.pose = pose

    def start_goal(self, T: FloatArray) -> tuple[FloatArray, FloatArray]:
        _, goals = super().start_goal(T)
        X0 = np.array([self.pose._start_tangent(self.Y[0], g) for g in goals])
        return X0, goals

    def error(self, X: FloatArray, goals: FloatArray) -> FloatArray:
        lay = self.pose._layout
        P, _ = self.pose._to_pose(X, goals[:, None, :])
        out = np.empty(X.shape)
        out[..., lay.lin_dofs] = P[..., lay.lin_cols] - self.Y[:, lay.lin_cols]
        for c, d in lay.quats:
            out[..., d:d + 3] = qt.error(P[..., c:c + 4], self.Y[:, c:c + 4])
        return out


class _Fitted(PoseDMP):
    """The conversions of a PoseDMP before it is complete (during ``fit``)."""

    def __init__(self, lay: _Layout, q_ref: FloatArray) -> None:
        super().__init__(kinds=lay.kinds)
        self._layout, self.q_ref_ = lay, q_ref


def _new_estimator(estimator: Any) -> BaseTaskDMP:
    if estimator is None:
        from .model import TPDMP

        return TPDMP()
    if not isinstance(estimator, BaseTaskDMP):
        raise ValueError(f"estimator must be a tpdmp DMP estimator (TPDMP or a DMP baseline), "
                         f"got {type(estimator).__name__}")
    return type(estimator)(**estimator.get_params())


def _unit(Q: FloatArray, name: str) -> FloatArray:
    """Quaternions (..., 4) normalized, after checking their norms are within NORM_TOL of 1."""
    n = np.linalg.norm(Q, axis=-1)
    bad = np.abs(n - 1.0) > NORM_TOL
    if np.any(bad):
        raise ValueError(f"{name} must hold unit quaternions (w, x, y, z): a norm is "
                         f"{float(n[bad].flat[0]):.6g} (accepted: within {NORM_TOL} of 1)")
    return Q / n[..., None]


def _check_angle(E: FloatArray, what: str, sequence: bool = True) -> None:
    """Rotation vectors ``E`` (n, 3): all below MAX_ANGLE and, for a time ``sequence``, no jump
    of more than pi between neighbours (the logarithm's cut: the rotation passed through pi)."""
    a = float(np.linalg.norm(E, axis=-1).max())
    jump = (float(np.linalg.norm(np.diff(E, axis=0), axis=-1).max())
            if sequence and len(E) > 1 else 0.0)
    if a > MAX_ANGLE or jump > math.pi:
        raise ValueError(f"demos: the rotation of {what} reaches pi (largest {a:.6g} rad, "
                         f"largest change between samples {jump:.3g} rad); PoseDMP needs less "
                         f"than {MAX_ANGLE:.6g} (pi - 1 mrad) throughout, where the logarithm is "
                         "continuous")
