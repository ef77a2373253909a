r"""Damped-least-squares inverse kinematics of a site on the iiwa (``mj_jacSite``).

One iteration, with the 6-D error ``e = [p* - p ; w omega]`` (``omega`` the rotation vector of
``R* R^T``) and the weighted site Jacobian ``J = [J_p ; w J_r]`` (6 x 7)::

    dq = J^T A^{-1} e  +  (I - J^T A^{-1} J) k_null (q_posture - q),   A = J J^T + lambda^2 I
    q <- clip(q + dq, q_lower + margin, q_upper - margin)

A joint that would cross its limit is held at it and the step is re-solved with the other joints.
``dq`` is scaled down to at most ``max_step`` rad. The iteration stops when the position error is
below ``pos_tol`` and the rotation error below ``rot_tol``; otherwise the pose is refused with
:class:`UnreachablePoseError` (or, for a path with ``strict=False``, reported in the residuals).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.validation import FloatArray, as_finite_array, check_int, check_positive
from ._mujoco import import_mujoco
from .scene import Scene


class UnreachablePoseError(ValueError):
    """The IK could not reach a target pose within tolerance.

    Attributes
    ----------
    index : int
        Sample of the path that failed (0 for a single pose).
    pos_error, rot_error : float
        Residual position (m) and rotation (rad) error at the best solution found.
    """

    def __init__(self, index: int, pos_error: float, rot_error: float, message: str) -> None:
        super().__init__(message)
        self.index, self.pos_error, self.rot_error = index, pos_error, rot_error


@dataclass
class IKPath:
    """Joint path solving a task-space path, with its residuals.

    Attributes
    ----------
    q : ndarray, shape (n_steps, 7)
        Joint angles (rad).
    pos_error : ndarray, shape (n_steps,)
        Site position residual ``|p* - p(q)|`` (m).
    rot_error : ndarray, shape (n_steps,)
        Rotation residual (angle of ``R* R(q)^T``, rad); zeros when no orientation was given.
    limit_margin : ndarray, shape (n_steps,)
        Smallest distance of any joint to its limit (rad).
    """

    q: FloatArray
    pos_error: FloatArray
    rot_error: FloatArray
    limit_margin: FloatArray

    @property
    def max_pos_error(self) -> float:
        """Largest position residual over the path (m)."""
        return float(self.pos_error.max())

    @property
    def max_rot_error(self) -> float:
        """Largest rotation residual over the path (rad)."""
        return float(self.rot_error.max())

    @property
    def min_limit_margin(self) -> float:
        """Smallest joint-limit margin over the path (rad)."""
        return float(self.limit_margin.min())


@dataclass
class _Solver:
    """Scratch state of the DLS iteration for one scene and site."""

    scene: Scene
    site: int
    data: Any
    damping: float
    rot_weight: float
    null_gain: float
    max_step: float
    margin: float

    def pose_error(self, q: FloatArray, pos: FloatArray, rot: FloatArray | None
                   ) -> tuple[FloatArray, float, float]:
        mujoco = import_mujoco()
        d = self.data
        d.qpos[self.scene.qpos_adr] = q
        mujoco.mj_kinematics(self.scene.model, d)
        dp = pos - d.site_xpos[self.site]
        if rot is None:
            return dp, float(np.linalg.norm(dp)), 0.0
        cur = d.site_xmat[self.site].reshape(3, 3)
        omega = cur @ _rotvec(cur.T @ rot)
        return np.concatenate([dp, self.rot_weight * omega]), float(np.linalg.norm(dp)), \
            float(np.linalg.norm(omega))

    def step(self, q: FloatArray, e: FloatArray, posture: FloatArray) -> FloatArray:
        mujoco = import_mujoco()
        sc, d = self.scene, self.data
        mujoco.mj_comPos(sc.model, d)
        jp = np.zeros((3, sc.model.nv))
        jr = np.zeros((3, sc.model.nv))
        mujoco.mj_jacSite(sc.model, d, jp, jr, self.site)
        cols = sc.dof_adr
        J = jp[:, cols] if e.size == 3 else np.vstack([jp[:, cols], self.rot_weight * jr[:, cols]])
        lo, hi = sc.q_lower + self.margin, sc.q_upper - self.margin
        dq = self._dls(J, e, posture - q)
        stuck = ((q + dq) < lo) | ((q + dq) > hi)
        if stuck.any() and not stuck.all():
            # joints at a limit stay there; the others take over the task (one re-solve)
            fixed = np.clip(q + dq, lo, hi) - q
            free = ~stuck
            dq = fixed.copy()
            dq[free] = self._dls(J[:, free], e - J[:, stuck] @ fixed[stuck], (posture - q)[free])
        return np.clip(q + dq, lo, hi)

    def _dls(self, J: FloatArray, e: FloatArray, to_posture: FloatArray) -> FloatArray:
        A = J @ J.T + self.damping**2 * np.eye(J.shape[0])
        X = np.linalg.solve(A, np.column_stack([e, J]))
        # (damped) null-space projector I - J^T (J J^T + lambda^2 I)^{-1} J
        null = np.eye(J.shape[1]) - J.T @ X[:, 1:]
        dq = J.T @ X[:, 0] + null @ (self.null_gain * to_posture)
        big = np.max(np.abs(dq))
        return dq * (self.max_step / big) if big > self.max_step else dq

    def solve(self, q: FloatArray, pos: FloatArray, rot: FloatArray | None, posture: FloatArray,
              pos_tol: float, rot_tol: float, max_iter: int) -> tuple[FloatArray, float, float]:
        best = (q, np.inf, np.inf)
        for _ in range(max_iter + 1):
            e, ep, er = self.pose_error(q, pos, rot)
            if ep + er < best[1] + best[2]:
                best = (q, ep, er)
            if ep <= pos_tol and er <= rot_tol:
                return q, ep, er
            q = self.step(q, e, posture)
        return best


def _rotvec(R: FloatArray) -> FloatArray:
    """Rotation vector (axis times angle) of a rotation matrix, shape (3,)."""
    mujoco = import_mujoco()
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(R).ravel())
    vel = np.empty(3)
    mujoco.mju_quat2Vel(vel, quat, 1.0)
    return vel


def _solver(scene: Scene, site: str, damping: float, rot_weight: float, null_gain: float,
            max_step: float, margin: float) -> _Solver:
    mujoco = import_mujoco()
    return _Solver(scene, scene.site_id(site), mujoco.MjData(scene.model),
                   check_positive(damping, "damping"), check_positive(rot_weight, "rot_weight"),
                   check_positive(null_gain, "null_gain", strict=False),
                   check_positive(max_step, "max_step"), check_positive(margin, "margin", strict=False))


def _check_rot(rot: Any, name: str) -> FloatArray:
    R = as_finite_array(rot, name, ndim=2)
    if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-6):
        raise ValueError(f"{name} must be a (3, 3) rotation matrix")
    return R


def limit_margin(scene: Scene, q: Any) -> FloatArray:
    """Smallest distance of any joint to its limit.

    Parameters
    ----------
    scene : Scene
    q : array_like, shape (n_steps, 7)

    Returns
    -------
    margin : ndarray, shape (n_steps,)
        ``min_j min(q_j - lower_j, upper_j - q_j)`` (rad); negative outside the limits.
    """
    Q = np.atleast_2d(as_finite_array(q, "q", ndim=(1, 2)))
    return np.minimum(Q - scene.q_lower, scene.q_upper - Q).min(axis=1)


def solve_ik(
    scene: Scene, site: str, pos: Any, rot: Any = None, q0: Any = None, *, posture: Any = None,
    pos_tol: float = 1e-4, rot_tol: float = 1e-3, max_iter: int = 300, damping: float = 0.01,
    rot_weight: float = 0.3, null_gain: float = 0.1, max_step: float = 0.2, margin: float = 0.01,
) -> tuple[FloatArray, float, float]:
    """Joint angles that put ``site`` at ``pos`` (and orientation ``rot``).

    Parameters
    ----------
    scene : Scene
    site : str
        Site to place (e.g. ``'flange'`` or a tool site).
    pos : array_like, shape (3,)
        Target world position (m).
    rot : array_like, shape (3, 3), optional
        Target world rotation of the site; position only if omitted.
    q0 : array_like, shape (7,), optional
        Initial guess (default ``scene.home``).
    posture : array_like, shape (7,), optional
        Null-space posture (default ``scene.home``).
    pos_tol, rot_tol : float
        Acceptance tolerances (m, rad).
    max_iter : int
        DLS iterations before giving up.
    damping : float
        ``lambda`` of the damped least squares.
    rot_weight : float
        Weight ``w`` of the rotation error (m per rad).
    null_gain : float
        Gain of the posture attraction in the null space.
    max_step : float
        Largest joint change per iteration (rad).
    margin : float
        Joint angles are kept this far inside their limits (rad).

    Returns
    -------
    q : ndarray, shape (7,)
    pos_error : float
        Residual position error (m).
    rot_error : float
        Residual rotation error (rad).

    Raises
    ------
    UnreachablePoseError
        If the tolerances are not met (pose out of reach or against the joint limits).
    """
    solver = _solver(scene, site, damping, rot_weight, null_gain, max_step, margin)
    p = as_finite_array(pos, "pos", ndim=1)
    if p.shape != (3,):
        raise ValueError(f"pos must have shape (3,), got {p.shape}")
    R = None if rot is None else _check_rot(rot, "rot")
    q = scene.home.copy() if q0 is None else scene.check_q(q0, "q0")
    post = scene.home if posture is None else scene.check_q(posture, "posture")
    q, ep, er = solver.solve(q, p, R, post, check_positive(pos_tol, "pos_tol"),
                             check_positive(rot_tol, "rot_tol"), check_int(max_iter, "max_iter"))
    if ep > pos_tol or er > rot_tol:
        raise UnreachablePoseError(0, ep, er, f"pose unreachable for site {site!r}: residual "
                                   f"{ep * 1e3:.2f} mm, {np.degrees(er):.2f} deg at {p.tolist()}")
    return q, ep, er


def ik_path(
    scene: Scene, site: str, positions: Any, rotations: Any = None, q0: Any = None, *,
    strict: bool = True, posture: Any = None, pos_tol: float = 1e-4, rot_tol: float = 1e-3,
    accept_pos: float = 1e-3, accept_rot: float = 0.01, max_iter: int = 50,
    damping: float = 0.01, rot_weight: float = 0.3, null_gain: float = 0.05,
    max_step: float = 0.2, margin: float = 0.01,
) -> IKPath:
    """Solve a task-space path sample by sample, each warm-started from the previous solution.

    The first sample starts from ``q0`` with up to 6 ``max_iter`` iterations.

    Parameters
    ----------
    scene : Scene
    site : str
    positions : array_like, shape (n_steps, 3)
        Target positions (m), time on the first axis.
    rotations : array_like, shape (n_steps, 3, 3), optional
        Target rotations; position only if omitted.
    q0 : array_like, shape (7,), optional
        Initial guess of the first sample (default ``scene.home``).
    strict : bool
        Raise :class:`UnreachablePoseError` at the first sample whose residual exceeds
        ``accept_pos`` / ``accept_rot``; with ``False`` the best solutions are returned and the
        residuals tell.
    pos_tol, rot_tol : float
        Iteration stops below these (m, rad).
    accept_pos, accept_rot : float
        Residuals above these count as unreachable (m, rad).
    max_iter : int
        Iterations per sample.
    posture, damping, rot_weight, null_gain, max_step, margin
        As in :func:`solve_ik`.

    Returns
    -------
    path : IKPath
    """
    solver = _solver(scene, site, damping, rot_weight, null_gain, max_step, margin)
    P = as_finite_array(positions, "positions", ndim=2)
    if P.shape[1:] != (3,) or len(P) == 0:
        raise ValueError(f"positions must have shape (n_steps, 3), got {P.shape}")
    Rs = None
    if rotations is not None:
        Rs = as_finite_array(rotations, "rotations", ndim=3)
        if Rs.shape != (len(P), 3, 3):
            raise ValueError(f"rotations must have shape ({len(P)}, 3, 3), got {Rs.shape}")
    q = scene.home.copy() if q0 is None else scene.check_q(q0, "q0")
    post = scene.home if posture is None else scene.check_q(posture, "posture")
    n_iter = check_int(max_iter, "max_iter")
    out = np.empty((len(P), 7))
    errs = np.empty((len(P), 2))
    for i, p in enumerate(P):
        q, ep, er = solver.solve(q, p, None if Rs is None else Rs[i], post, pos_tol, rot_tol,
                                 6 * n_iter if i == 0 else n_iter)
        if strict and (ep > accept_pos or er > accept_rot):
            raise UnreachablePoseError(
                i, ep, er, f"path sample {i} unreachable for site {site!r}: residual "
                f"{ep * 1e3:.2f} mm, {np.degrees(er):.2f} deg at {p.tolist()}")
        out[i], errs[i] = q, (ep, er)
    return IKPath(out, errs[:, 0], errs[:, 1], limit_margin(scene, out))


def planar_rotations(yaw: Any) -> FloatArray:
    """Rotations of a tool pointing straight down (site z = -world z) with heading ``yaw``.

    The site's x axis is ``(cos yaw, sin yaw, 0)``.

    Parameters
    ----------
    yaw : array_like, shape (n_steps,)
        Planar orientation (rad).

    Returns
    -------
    rot : ndarray, shape (n_steps, 3, 3)
    """
    th = np.atleast_1d(as_finite_array(yaw, "yaw", ndim=(0, 1)))
    c, s = np.cos(th), np.sin(th)
    R = np.zeros((len(th), 3, 3))
    R[:, 0, 0], R[:, 1, 0] = c, s          # x axis
    R[:, 0, 1], R[:, 1, 1] = s, -c         # y axis = z cross x with z = -e_z
    R[:, 2, 2] = -1.0
    return R
