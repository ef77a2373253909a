r"""Sweeping demonstrations and evaluation grid (Pervez & Lee 2018, Sect. 6.2.1, Figs. 1, 11-12).

A broom on the robot's flange pushes a piece of trash lying at ``(x, y)`` on the table into a
dustpan at a fixed collection point. The task parameter is the trash position, ``T = (x, y)``
(2-D); the motion has three DOFs: the planar position of the broom contact point and the broom's
yaw ``theta`` (the heading of its face), so a demonstration is an array ``(n_steps, 3)`` of
``(x, y, theta)``.

Geometry (world frame = robot base frame, z up, table surface at z = 0; metres):

* start of the broom ``START = (0.20, -0.50)``, collection point ``COLLECTION = (-0.20, -0.50)``
  (the broom stops there, at the mouth of the dustpan :data:`DUSTPAN_X` x :data:`DUSTPAN_Y`,
  which lies beyond it towards -x);
* demonstrated trash positions :data:`DEMO_TRASH`, spanning exactly the paper's box
  x in [-0.0216, 0.0350], y in [-0.54, -0.454];
* evaluation grid: 5 x 5 over x in [-0.0358, 0.0491], y in [-0.6045, -0.3895] (the paper's);
  a grid point within :data:`INTERP_DISTANCE` of the box is *interpolation* (the three middle
  rows, 15 points), the others *extrapolation* (the outer rows, 10 points, 6.45 cm outside).

Teacher (synthetic, ours): a C^2 cubic spline with chord-length knots through
``START -> p_pre -> p_trash -> COLLECTION``, where ``p_pre`` lies :data:`BEHIND` = 6 cm behind the
trash on the line from the collection point through the trash, with its end tangents fixed along
``COLLECTION - START``. The broom moves along it with the minimum-jerk timing
``s(t) = L mj(t / 5 s)`` of the arc length (rest at both ends), 5 s at 10 ms (501 samples). Its
yaw follows the path tangent, so it is the same at the start and at the collection point for
every demonstration and the push direction in between. The path goes through the trash centre,
so the paper's error of a demonstration is 0.

Error (paper): the minimum distance between the trash position and the generated planar path,
computed point-to-segment over the polyline (:func:`path_distance`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline

from ..core.validation import FloatArray, as_finite_array, check_int, check_positive
from .families import minimum_jerk

#: broom start and collection point (m)
START: tuple[float, float] = (0.20, -0.50)
COLLECTION: tuple[float, float] = (-0.20, -0.50)
#: the four demonstrated trash positions (m); their bounding box is the paper's
DEMO_TRASH: tuple[tuple[float, float], ...] = (
    (-0.0216, -0.540), (0.0350, -0.510), (0.0120, -0.454), (-0.0050, -0.480),
)
#: the paper's demonstrated box and evaluation ranges (m)
BOX_X, BOX_Y = (-0.0216, 0.0350), (-0.54, -0.454)
GRID_X, GRID_Y = (-0.0358, 0.0491), (-0.6045, -0.3895)
#: dustpan interior (m): x from its back wall to its mouth, y between its side walls
DUSTPAN_X, DUSTPAN_Y = (-0.30, -0.20), (-0.59, -0.41)
#: grid points at most this far outside the box count as interpolation (m)
INTERP_DISTANCE = 0.02
#: distance of the approach point behind the trash (m)
BEHIND = 0.06
DURATION, N_STEPS = 5.0, 501


def sweep_path(
    trash: Any, n_steps: int = N_STEPS, start: Any = START,
    collection: Any = COLLECTION, behind: float = BEHIND, u: Any = None,
) -> FloatArray:
    """The teacher's sweep for one trash position.

    Parameters
    ----------
    trash : array_like, shape (2,)
        Trash position ``(x, y)`` (m).
    n_steps : int
        Samples, equally spaced in time (the demos: 501 samples over :data:`DURATION` = 5 s,
        10 ms apart); the timing is ``s(t) = L mj(t / duration)``.
    start, collection : array_like, shape (2,)
        Broom start and collection point (m).
    behind : float
        Distance of the approach point behind the trash (m).
    u : array_like, shape (n,), optional
        Normalized times ``t / duration`` in ``[0, 1]`` to sample instead of ``n_steps`` equally
        spaced ones (``n_steps`` is then ignored).

    Returns
    -------
    path : ndarray, shape (n_steps, 3) or (n, 3)
        ``(x, y, theta)`` of the broom contact point, ``theta`` its yaw (rad, continuous).
    """
    p_t, p_s, p_c = (_xy(v, n) for v, n in ((trash, "trash"), (start, "start"),
                                           (collection, "collection")))
    if u is None:
        uu = np.linspace(0.0, 1.0, check_int(n_steps, "n_steps", minimum=2))
    else:
        uu = as_finite_array(u, "u", ndim=1)
        if uu.size == 0 or uu.min() < 0.0 or uu.max() > 1.0:
            raise ValueError("u must be a non-empty vector of normalized times in [0, 1]")
    push = p_t - p_c
    if np.linalg.norm(push) < 1e-6:
        raise ValueError("trash must not lie on the collection point")
    p_pre = p_t + check_positive(behind, "behind") * push / np.linalg.norm(push)
    way = np.stack([p_s, p_pre, p_t, p_c])
    knots = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(way, axis=0), axis=1))])
    d = (p_c - p_s) / np.linalg.norm(p_c - p_s)
    spline = CubicSpline(knots, way, axis=0, bc_type=((1, d), (1, d)))
    # arc length on a fine grid, inverted for the minimum-jerk timing
    k = np.linspace(0.0, knots[-1], 4001)
    speed = np.linalg.norm(spline(k, 1), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(k))])
    s = arc[-1] * minimum_jerk(uu)
    kk = np.interp(s, arc, k)
    xy, tangent = spline(kk), spline(kk, 1)
    rel = np.arctan2(d[0] * tangent[:, 1] - d[1] * tangent[:, 0], tangent @ d)
    theta = np.arctan2(d[1], d[0]) + np.unwrap(rel)
    return np.column_stack([xy, theta])


def _xy(value: Any, name: str) -> FloatArray:
    arr = as_finite_array(value, name, ndim=1)
    if arr.shape != (2,):
        raise ValueError(f"{name} must have shape (2,), got {arr.shape}")
    return arr


def sweeping_demos(trash: Any = DEMO_TRASH, **kwargs: Any) -> tuple[list[FloatArray], FloatArray]:
    """The demonstrations and their task parameters.

    Parameters
    ----------
    trash : array_like, shape (n_demos, 2)
        Trash positions (default :data:`DEMO_TRASH`).
    **kwargs
        Passed to :func:`sweep_path`.

    Returns
    -------
    demos : list of ndarray, each shape (n_steps, 3)
        ``(x, y, theta)``.
    task : ndarray, shape (n_demos, 2)
        The trash positions.
    """
    T = as_finite_array(trash, "trash", ndim=2)
    if T.shape[1] != 2 or len(T) == 0:
        raise ValueError(f"trash must have shape (n_demos, 2), got {T.shape}")
    return [sweep_path(t, **kwargs) for t in T], T


def sweeping_grid() -> tuple[FloatArray, np.ndarray]:
    """The paper's 5 x 5 evaluation grid and its interpolation mask.

    Returns
    -------
    grid : ndarray, shape (25, 2)
        Trash positions, x fastest.
    interp : ndarray of bool, shape (25,)
        True where the point is at most :data:`INTERP_DISTANCE` outside the demonstrated box.
    """
    gx, gy = np.meshgrid(np.linspace(*GRID_X, 5), np.linspace(*GRID_Y, 5))
    grid = np.column_stack([gx.ravel(), gy.ravel()])
    lo, hi = np.array([BOX_X[0], BOX_Y[0]]), np.array([BOX_X[1], BOX_Y[1]])
    outside = np.linalg.norm(np.maximum(0.0, np.maximum(lo - grid, grid - hi)), axis=1)
    return grid, outside <= INTERP_DISTANCE


def path_distance(path: Any, point: Any) -> float:
    """Minimum distance between a point and a planar polyline (point-to-segment).

    Parameters
    ----------
    path : array_like, shape (n_steps, >= 2)
        Path; only the first two columns (x, y) are used.
    point : array_like, shape (2,)

    Returns
    -------
    distance : float
    """
    P = as_finite_array(path, "path", ndim=2)
    if P.shape[1] < 2 or len(P) == 0:
        raise ValueError(f"path must have shape (n_steps, >= 2), got {P.shape}")
    q = _xy(point, "point")
    a, b = P[:-1, :2], P[1:, :2]
    if len(P) == 1:
        return float(np.linalg.norm(P[0, :2] - q))
    ab = b - a
    L2 = np.einsum("ij,ij->i", ab, ab)
    u = np.clip(np.einsum("ij,ij->i", q - a, ab) / np.where(L2 > 0, L2, 1.0), 0.0, 1.0)
    return float(np.min(np.linalg.norm(a + u[:, None] * ab - q, axis=1)))
