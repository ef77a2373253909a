"""Execute a pose trajectory (positions and unit quaternions) on the simulated iiwa.

:func:`run_pose_path` solves the full-pose IK of a site along the path
(:func:`tpdmp.sim.ik.ik_path`, position and rotation), runs the joint path on the servoed arm
(:func:`tpdmp.sim.servo.execute`) and compares the site's executed pose with the commanded one
at the record times: what a :class:`tpdmp.estimators.pose.PoseDMP` motion becomes on the robot.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core import _quaternion as qt
from ..core.validation import FloatArray, as_finite_array, check_positive
from .ik import IKPath, ik_path
from .scene import Scene, build_scene
from .servo import Execution, execute

#: the body that carries the ``flange`` site (the site has the body's orientation)
FLANGE_BODY = "lbr_iiwa_link_7"


@dataclass
class PoseRun:
    """A pose path solved and executed.

    Attributes
    ----------
    ik : IKPath
        Joint path and its IK residuals (m, rad) per commanded sample.
    execution : Execution
        The servoed run (joint tracking, torques, records).
    pos_error, rot_error : ndarray, shape (n_rec,)
        Executed site position error (m) and rotation angle (rad) against the commanded pose at
        the record times (linear and slerp interpolation between samples; the last pose while
        the arm settles).
    """

    ik: IKPath
    execution: Execution
    pos_error: FloatArray
    rot_error: FloatArray


def run_pose_path(
    poses: Any, dt: float, scene: Scene | None = None, *, site: str = "flange",
    body: str = FLANGE_BODY, settle: float = 0.3, strict: bool = True,
) -> PoseRun:
    """Full-pose IK of ``site`` along ``poses`` and the servoed execution of the joint path.

    Parameters
    ----------
    poses : array_like, shape (n_steps, 7)
        ``x, y, z, qw, qx, qy, qz`` of the site in the world frame every ``dt`` seconds
        (:class:`tpdmp.estimators.pose.PoseDMP` with ``kinds='pose'`` generates them).
    dt : float
        Sample period (s).
    scene : Scene, optional
        Default :func:`tpdmp.sim.scene.build_scene` (the bare arm).
    site, body : str
        The site to place and the body whose orientation is the site's (no rotation between
        them, as for ``flange`` on link 7).
    settle : float
        Seconds the last posture is held.
    strict : bool
        Raise :class:`tpdmp.sim.ik.UnreachablePoseError` at an unreachable sample.

    Returns
    -------
    PoseRun
    """
    P = as_finite_array(poses, "poses", ndim=2)
    if P.shape[1:] != (7,) or len(P) < 2:
        raise ValueError(f"poses must have shape (n_steps >= 2, 7), got {P.shape}")
    norms = np.linalg.norm(P[:, 3:], axis=1)
    if np.any(np.abs(norms - 1.0) > 1e-6):
        raise ValueError("poses must hold unit quaternions in columns 3-6 (w, x, y, z)")
    dt = check_positive(dt, "dt")
    sc = build_scene() if scene is None else scene
    path = ik_path(sc, site, P[:, :3], qt.to_matrix(P[:, 3:]), strict=strict)
    ex = execute(sc, path.q, dt, bodies=[body], sites=[site], settle=settle)
    u = np.clip(ex.t / dt, 0.0, len(P) - 1.0)
    j = np.minimum(np.floor(u).astype(int), len(P) - 2)
    f = u - j
    pos = P[j, :3] + f[:, None] * (P[j + 1, :3] - P[j, :3])
    quat = qt.slerp(P[j, 3:], P[j + 1, 3:], f)
    return PoseRun(path, ex, np.linalg.norm(ex.site_pos[site] - pos, axis=1),
                   qt.angle(ex.body_quat[body], quat))
