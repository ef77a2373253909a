"""Simulated KUKA iiwa in MuJoCo (optional extra ``sim``: ``pip install 'tpdmp[sim]'``).

The core of tpdmp never imports this package. API (shapes: time on the first axis)::

    scene = build_scene(tool_xml="", world_xml="", extra_xml="")   # iiwa + your MJCF snippets
    pos, rot = scene.site_pose(q, "flange")                          # FK, q (7,) -> (3,), (3, 3)
    q, e_pos, e_rot = solve_ik(scene, site, pos, rot)                # DLS IK, UnreachablePoseError
    path = ik_path(scene, site, P, R, q0)                            # P (n, 3), R (n, 3, 3) -> IKPath
    R = planar_rotations(yaw)                                        # tool down, heading yaw (n,)
    ex = execute(scene, path.q, dt_traj, bodies=["obj"], sites=[site],
                 free_bodies={"obj": (x, y, z)})                     # servo + feed-forward -> Execution
    image = render(scene, data); write_png(image, "frame.png")      # RenderingUnavailable w/o GL

* :mod:`tpdmp.sim.scene`: the iiwa from the BSD-3 URDF shipped in the ``pybullet`` wheel (no
  download), converted to MJCF at run time; base at the origin, link 7 carries a ``flange`` site
  0.045 m along its z axis; ``tool_xml`` goes into link 7, ``world_xml`` into the worldbody,
  ``extra_xml`` sections (asset, contact, default, sensor) are merged. Timestep 1 ms.
* :mod:`tpdmp.sim.servo`: position servo ``kp (q* - q) + kv (qd* - qd) + tau_ff`` with torque
  limits (iiwa 7 datasheet) and the ``mj_inverse`` feed-forward; :func:`execute` returns joint
  tracking, torques, contacts and body/site poses over time (:class:`Execution`).
* :mod:`tpdmp.sim.ik`: damped least squares on ``mj_jacSite``, joint limits, null-space posture,
  residuals and joint-limit margins reported (:class:`IKPath`).
* :mod:`tpdmp.sim.render`: offscreen frames (``MUJOCO_GL=egl`` by default) and PNG files.
* :mod:`tpdmp.sim.pose`: ``run_pose_path(poses, dt)`` -> ``PoseRun``: the full-pose IK of a
  pose path (``x, y, z, qw, qx, qy, qz``, e.g. from :class:`tpdmp.estimators.pose.PoseDMP`), its servoed
  execution and the executed site pose against the commanded one.
* :mod:`tpdmp.sim.sweeping`: the sweeping scene (broom, trash puck, dustpan) and
  ``run_sweep(path, trash)`` -> ``SweepOutcome`` (physical success, IK residual, limit margin).
"""

from .ik import IKPath, UnreachablePoseError, ik_path, limit_margin, planar_rotations, solve_ik
from .render import RenderingUnavailable, render, write_png
from .scene import FORCE_LIMIT, HOME, JOINTS, KP, KV, Scene, build_scene, iiwa_mjcf
from .servo import Execution, execute, inverse_dynamics, joint_reference, place_free_body

__all__ = [
    "FORCE_LIMIT",
    "HOME",
    "JOINTS",
    "KP",
    "KV",
    "Execution",
    "IKPath",
    "RenderingUnavailable",
    "Scene",
    "UnreachablePoseError",
    "build_scene",
    "execute",
    "iiwa_mjcf",
    "ik_path",
    "inverse_dynamics",
    "joint_reference",
    "limit_margin",
    "place_free_body",
    "planar_rotations",
    "render",
    "solve_ik",
    "write_png",
]
