r"""Unit-quaternion arithmetic for orientation DOFs (pure functions, numpy only).

Conventions: a quaternion is ``(w, x, y, z)`` (scalar first, the order of the demo files'
``qw, qx, qy, qz`` columns), Hamilton product, arrays of shape ``(..., 4)`` broadcast. A unit
quaternion ``q`` rotates a vector ``v`` as ``q (0, v) q*``; ``q`` and ``-q`` are the same
rotation (the double cover).

``exp`` / ``log`` are the quaternion exponential and logarithm, ``exp(v) = (cos|v|,
sin|v| v / |v|)`` for ``v`` in R^3: a rotation by the angle ``2 |v|`` about ``v / |v|``. The
*rotation vector* of the rotation from ``q`` to ``p`` is :func:`error` ``(p, q) = 2 log(p q*)``,
taken on the hemisphere ``w >= 0`` so that it is the shortest rotation (angle in ``[0, pi]``)
and the same for ``p``, ``-p``, ``q`` and ``-q``.

Numerics: :func:`log` uses ``atan2(|u|, w) / |u|`` (accurate for a tiny vector part, where
``acos(w)`` loses half the digits, and for ``w`` near 0, a rotation near ``pi``); :func:`exp`
uses ``sin(t) / t`` through :func:`numpy.sinc`. Every function that returns a quaternion
normalizes it, so ``| |q| - 1 |`` stays at rounding level (about 2e-16) however many operations
are chained.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .validation import FloatArray

#: the identity rotation
IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


def _arr(q: Any) -> FloatArray:
    return np.asarray(q, dtype=float)


def _norm3(u: FloatArray) -> FloatArray:
    """``|u|`` of (..., 3) vectors without underflow (``hypot``: squares of tiny components
    would be subnormal and lose their digits)."""
    return np.hypot(np.hypot(u[..., 0], u[..., 1]), u[..., 2])


def normalize(q: Any) -> FloatArray:
    """``q / |q|``, shape of ``q`` (..., 4). A zero quaternion gives NaN (callers check norms)."""
    q = _arr(q)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def conj(q: Any) -> FloatArray:
    """Conjugate ``(w, -x, -y, -z)``, the inverse of a unit quaternion, shape (..., 4)."""
    q = _arr(q)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def mul(p: Any, q: Any) -> FloatArray:
    """Hamilton product ``p q`` (normalized), shapes (..., 4) broadcast -> (..., 4)."""
    p, q = _arr(p), _arr(q)
    pw, px, py, pz = np.moveaxis(p, -1, 0)
    qw, qx, qy, qz = np.moveaxis(q, -1, 0)
    out = np.stack([
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    ], axis=-1)
    return normalize(out)


def canonical(q: Any) -> FloatArray:
    """``q`` or ``-q``, whichever has ``w >= 0`` (the hemisphere of the shortest rotation)."""
    q = _arr(q)
    return np.where(q[..., :1] < 0.0, -q, q)


def log(q: Any) -> FloatArray:
    """Logarithm of unit quaternions, ``(..., 4) -> (..., 3)``: ``v`` with ``exp(v) = q``.

    ``|v| = atan2(|u|, w)`` in ``[0, pi]`` (``u`` the vector part); for ``q = -1`` (``u = 0``,
    ``w < 0``, any axis) it returns ``(pi, 0, 0)``.
    """
    q = _arr(q)
    w, u = q[..., 0], q[..., 1:]
    n = _norm3(u)
    theta = np.arctan2(n, w)
    safe = np.where(n > 0.0, n, 1.0)
    # n == 0: q = +-1; the limit of atan2(n, w) / n for w > 0 is 1 / w
    f = np.where(n > 0.0, theta / safe, 1.0 / np.where(w > 0.0, w, 1.0))
    v = f[..., None] * u
    antipode = (n == 0.0) & (w < 0.0)
    if np.any(antipode):
        v = np.where(antipode[..., None], np.array([np.pi, 0.0, 0.0]), v)
    return v


def exp(v: Any) -> FloatArray:
    """Exponential of pure quaternions, ``(..., 3) -> (..., 4)``: ``(cos|v|, sin|v| v/|v|)``."""
    v = _arr(v)
    t = _norm3(v)
    out = np.concatenate([np.cos(t)[..., None], np.sinc(t / np.pi)[..., None] * v], axis=-1)
    return normalize(out)


def error(p: Any, q: Any) -> FloatArray:
    """Rotation vector ``2 log(p q*)`` of the shortest rotation from ``q`` to ``p``, (..., 3).

    Its norm is the rotation angle in ``[0, pi]``; the result is the same for either sign of
    ``p`` and of ``q``; ``exp(error(p, q) / 2) q = +-p``.
    """
    return 2.0 * log(canonical(mul(p, conj(q))))


def angle(p: Any, q: Any) -> FloatArray:
    """Rotation angle between ``p`` and ``q`` in ``[0, pi]`` (rad), shape (...).

    ``2 atan2(|vec(p* q)|, |w(p* q)|)``: accurate near 0 and near ``pi``; sign-independent.
    """
    r = mul(conj(p), q)
    return 2.0 * np.arctan2(_norm3(r[..., 1:]), np.abs(r[..., 0]))


def slerp(p: Any, q: Any, u: Any) -> FloatArray:
    """Spherical linear interpolation along the shortest arc: ``p exp(u log(p* q))``.

    Parameters
    ----------
    p, q : array_like, shape (..., 4)
        Unit quaternions (``u = 0`` gives ``p``, ``u = 1`` gives ``q`` or ``-q``).
    u : array_like, shape (...)
        Interpolation parameter.

    Returns
    -------
    ndarray, shape (..., 4)
    """
    d = log(canonical(mul(conj(p), q)))
    return mul(p, exp(_arr(u)[..., None] * d))


def make_continuous(Q: Any) -> FloatArray:
    """Signs flipped so that consecutive quaternions of a sequence have ``<q_j, q_j+1> >= 0``.

    The first sample keeps its sign; only signs change (exact), so the rotations are the same.

    Parameters
    ----------
    Q : array_like, shape (n, 4)

    Returns
    -------
    ndarray, shape (n, 4)
    """
    Q = _arr(Q)
    flips = np.where(np.einsum("ij,ij->i", Q[1:], Q[:-1]) < 0.0, -1.0, 1.0)
    signs = np.concatenate([[1.0], np.cumprod(flips)])
    return Q * signs[:, None]


def align(Q: Any, ref: Any) -> FloatArray:
    """``Q`` or ``-Q`` (one sign for the whole sequence), whichever has ``<Q[-1], ref> >= 0``.

    Parameters
    ----------
    Q : array_like, shape (n, 4)
        A sign-continuous sequence (:func:`make_continuous`).
    ref : array_like, shape (4,)

    Returns
    -------
    ndarray, shape (n, 4)
    """
    Q = _arr(Q)
    return -Q if float(Q[-1] @ _arr(ref)) < 0.0 else Q


def mean(Q: Any) -> FloatArray:
    """Mean rotation of unit quaternions (n, 4) -> (4,), ``w >= 0``.

    The unit eigenvector of ``sum_i q_i q_i^T`` with the largest eigenvalue (the chordal L2 mean
    of the rotations; Markley et al. 2007): the same for any signs and any order of the ``q_i``.
    """
    Q = _arr(Q)
    _, vecs = np.linalg.eigh(Q.T @ Q)
    return canonical(normalize(vecs[:, -1]))


def _skew(v: FloatArray) -> FloatArray:
    """``[v]x`` (..., 3, 3): ``[v]x a = v x a``."""
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([np.stack([z, -w, y], -1), np.stack([w, z, -x], -1),
                     np.stack([-y, x, z], -1)], -2)


def left_jacobian(phi: Any) -> FloatArray:
    r"""Left Jacobian of SO(3) at the rotation vector ``phi``, (..., 3) -> (..., 3, 3).

    For ``R(t) = Exp(phi(t)) R0`` with ``R0`` fixed, the angular velocity in the fixed frame is
    ``omega = J_l(phi) phi'``, with ``J_l = I + (1 - cos t) / t^2 [phi]x + (t - sin t) / t^3
    [phi]x^2`` (``t = |phi|``), ``1 - cos t`` as ``2 sin(t/2)^2`` (no cancellation); below
    ``t = 1e-2`` ``(t - sin t) / t^3`` by its series ``1/6 - t^2/120 + t^4/5040`` (error below
    1e-17; the closed form loses ``1e-16 / t^2`` there).
    """
    phi = _arr(phi)
    t = _norm3(phi)
    small = t < 1e-2
    ts = np.where(t > 0.0, t, 1.0)
    a = np.where(t > 0.0, 2.0 * (np.sin(0.5 * ts) / ts) ** 2, 0.5)
    t2 = t * t
    b = np.where(small, 1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0, (ts - np.sin(ts)) / ts**3)
    K = _skew(phi)
    return np.eye(3) + a[..., None, None] * K + b[..., None, None] * (K @ K)


# -- one quaternion in Python floats: the control loop's path (``PoseDMP.step``), the same
# formulas as above without NumPy's per-call overhead (equal to rounding, tests/test_quaternion.py)
def _unit1(w: float, x: float, y: float, z: float) -> tuple[float, float, float, float]:
    n = math.sqrt(w * w + x * x + y * y + z * z)
    return w / n, x / n, y / n, z / n


def mul1(p: Sequence[float], q: Sequence[float]) -> tuple[float, float, float, float]:
    """:func:`mul` of two quaternions given as 4 floats."""
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return _unit1(pw * qw - px * qx - py * qy - pz * qz, pw * qx + px * qw + py * qz - pz * qy,
                  pw * qy - px * qz + py * qw + pz * qx, pw * qz + px * qy - py * qx + pz * qw)


def exp1(v: Sequence[float]) -> tuple[float, float, float, float]:
    """:func:`exp` of one vector given as 3 floats."""
    x, y, z = v
    t = math.hypot(math.hypot(x, y), z)
    f = math.sin(t) / t if t > 0.0 else 1.0
    return _unit1(math.cos(t), f * x, f * y, f * z)


def left_jacobian_apply1(phi: Sequence[float], v: Sequence[float]) -> tuple[float, float, float]:
    """``left_jacobian(phi) @ v`` for 3-float ``phi`` and ``v``: ``v + a phi x v + b phi x
    (phi x v)``."""
    px, py, pz = phi
    vx, vy, vz = v
    t = math.hypot(math.hypot(px, py), pz)
    a = 2.0 * (math.sin(0.5 * t) / t) ** 2 if t > 0.0 else 0.5
    t2 = t * t
    b = 1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0 if t < 1e-2 else (t - math.sin(t)) / (t2 * t)
    cx, cy, cz = py * vz - pz * vy, pz * vx - px * vz, px * vy - py * vx
    dx, dy, dz = py * cz - pz * cy, pz * cx - px * cz, px * cy - py * cx
    return vx + a * cx + b * dx, vy + a * cy + b * dy, vz + a * cz + b * dz


def left_jacobian_inv_apply1(phi: Sequence[float], v: Sequence[float]
                             ) -> tuple[float, float, float]:
    """``inv(left_jacobian(phi)) @ v`` for 3-float ``phi`` (``|phi| < 2 pi``) and ``v``.

    ``J_l^-1 = I - [phi]x / 2 + (1 / t^2 - cot(t / 2) / (2 t)) [phi]x^2``; below ``t = 1e-2``
    the series ``1/12 + t^2/720 + t^4/30240`` (the closed form cancels there).
    """
    px, py, pz = phi
    vx, vy, vz = v
    t = math.hypot(math.hypot(px, py), pz)
    if t < 1e-2:
        b = 1.0 / 12.0 + t * t / 720.0 + t**4 / 30240.0
    else:
        h = 0.5 * t
        b = 1.0 / (t * t) - math.cos(h) / (2.0 * t * math.sin(h))
    cx, cy, cz = py * vz - pz * vy, pz * vx - px * vz, px * vy - py * vx
    dx, dy, dz = py * cz - pz * cy, pz * cx - px * cz, px * cy - py * cx
    return vx - 0.5 * cx + b * dx, vy - 0.5 * cy + b * dy, vz - 0.5 * cz + b * dz


def to_matrix(q: Any) -> FloatArray:
    """Rotation matrices of unit quaternions, ``(..., 4) -> (..., 3, 3)`` (``R v = q v q*``)."""
    w, x, y, z = np.moveaxis(normalize(q), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)
