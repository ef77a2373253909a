r"""The sweeping scene on the simulated iiwa, and the physical execution of a planar sweep.

Scene (world = robot base frame, table surface z = 0, metres; see :mod:`tpdmp.datasets.sweeping`
for the start, the collection point and the trash positions):

* broom on the flange: a handle along the flange axis and a head 0.12 m wide, 0.012 m thick,
  0.03 m high, its bottom 3 mm above the table, with two short wings bent 35 deg forward that keep
  the trash in front of it. The controlled point is the site ``broom``: the centre of the head's
  front face at the trash's mid height (z = 0.01), x axis = heading of the face (the yaw
  ``theta``), z axis pointing down;
* trash: a puck (radius 0.02 m, height 0.02 m, 30 g) that slides on the table (friction 0.4);
* dustpan: three walls 3 cm high around ``x in [-0.30, -0.20]``, ``y in [-0.59, -0.41]``, open
  towards +x; the broom stops at the collection point (-0.20, -0.50), at the dustpan's mouth.

Success (physical): after the motion and :data:`SETTLE` seconds of rest the trash centre lies in
the dustpan (behind the mouth ``x = -0.20`` and between the side walls).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.validation import FloatArray, as_finite_array
from ..datasets.sweeping import COLLECTION, DUSTPAN_X, DUSTPAN_Y, START
from ._mujoco import import_mujoco
from .ik import ik_path, planar_rotations, solve_ik
from .scene import Scene, build_scene
from .servo import Execution, execute

#: height of the broom site above the table (the trash's mid height) (m)
SITE_HEIGHT = 0.01
#: trash puck radius and half height (m)
TRASH_RADIUS, TRASH_HALF_HEIGHT = 0.02, 0.01
#: rest after the motion before the trash is judged (s)
SETTLE = 0.5
#: yaw of the broom about the flange axis, chosen so that joint 7 works mid-range here
TOOL_YAW = -1.5708
#: seed posture of the arm for the start pose (reaching towards -y)
SEED = (-1.2, 0.5, 0.0, -1.5, 0.0, 1.1, 0.0)

_HANDLE = 0.45      # flange face to the broom site, along the flange axis


def _broom_xml() -> str:
    z0 = 0.045                               # flange face in link-7 coordinates
    site = z0 + _HANDLE
    head = site + 0.007 - 0.015              # bottom 3 mm above the table, half height 0.015
    wing = [(0.015 * np.sin(0.61), s * (0.06 + 0.015 * np.cos(0.61)), -s * 0.61) for s in (1, -1)]
    wings = "".join(
        f'<geom name="broom_wing{i}" type="box" size="0.006 0.015 0.015" pos="{x:.4f} {y:.4f} '
        f'{head:.4f}" euler="0 0 {a:.4f}" rgba="0.85 0.65 0.2 1" friction="0.4"/>'
        for i, (x, y, a) in enumerate(wing))
    return (
        f'<body name="broom" euler="0 0 {TOOL_YAW}">'
        f'<geom name="broom_handle" type="cylinder" size="0.012 {_HANDLE / 2 - 0.02:.4f}" '
        f'pos="0 0 {z0 + _HANDLE / 2 - 0.02:.4f}" rgba="0.55 0.35 0.15 1" mass="0.3" '
        f'contype="0" conaffinity="0"/>'
        f'<geom name="broom_head" type="box" size="0.006 0.06 0.015" pos="-0.006 0 {head:.4f}" '
        f'rgba="0.85 0.65 0.2 1" mass="0.1" friction="0.4"/>{wings}'
        f'<site name="broom" pos="0 0 {site:.4f}" size="0.004" rgba="1 0 0 1"/></body>'
    )


def _world_xml() -> str:
    (x0, x1), (y0, y1) = DUSTPAN_X, DUSTPAN_Y
    yc, half_y, half_x = 0.5 * (y0 + y1), 0.5 * (y1 - y0), 0.5 * (x1 - x0)
    wall = 'type="box" rgba="0.2 0.45 0.8 1" friction="0.4"'
    return (
        f'<body name="trash" pos="0 -0.5 {TRASH_HALF_HEIGHT}"><freejoint/>'
        f'<geom name="trash" type="cylinder" size="{TRASH_RADIUS} {TRASH_HALF_HEIGHT}" '
        f'mass="0.03" rgba="0.8 0.1 0.1 1" friction="0.4 0.005 0.0001"/></body>'
        f'<body name="dustpan" pos="{x0 + half_x:.4f} {yc:.4f} 0">'
        f'<geom name="dustpan_back" {wall} size="0.005 {half_y + 0.005:.4f} 0.015" '
        f'pos="{-half_x - 0.005:.4f} 0 0.015"/>'
        f'<geom name="dustpan_left" {wall} size="{half_x * 0.65:.4f} 0.005 0.015" '
        f'pos="{-half_x * 0.35:.4f} {half_y + 0.005:.4f} 0.015"/>'
        f'<geom name="dustpan_right" {wall} size="{half_x * 0.65:.4f} 0.005 0.015" '
        f'pos="{-half_x * 0.35:.4f} {-half_y - 0.005:.4f} 0.015"/>'
        f'<geom name="dustpan_mark" type="box" size="{half_x:.4f} {half_y:.4f} 0.0005" '
        f'pos="0 0 0.0005" rgba="0.2 0.45 0.8 0.25" contype="0" conaffinity="0"/></body>'
    )


@functools.lru_cache(maxsize=1)
def sweeping_scene() -> Scene:
    """The iiwa with the broom, the trash and the dustpan (cached; treat it as read-only)."""
    scene = build_scene(tool_xml=_broom_xml(), world_xml=_world_xml())
    q0, _, _ = solve_ik(scene, "broom", [*START, SITE_HEIGHT], planar_rotations(np.pi)[0],
                        q0=SEED, posture=SEED)
    scene.home = q0
    return scene


@dataclass
class SweepOutcome:
    """What happened when a planar sweep was executed on the simulated iiwa.

    Attributes
    ----------
    success : bool
        The trash ended in the dustpan.
    final_trash : ndarray, shape (2,)
        Final planar trash position (m).
    distance : float
        Final distance of the trash centre to the collection point (m).
    ik_pos_error, ik_rot_error : float
        Largest IK residual along the path (m, rad).
    limit_margin : float
        Smallest joint-limit margin along the IK solution (rad).
    tracking_error : float
        Largest joint tracking error of the servo (rad).
    touched : bool
        The broom touched the trash.
    execution : Execution
        Full record (trash pose and broom site over time, contacts, torques).
    """

    success: bool
    final_trash: FloatArray
    distance: float
    ik_pos_error: float
    ik_rot_error: float
    limit_margin: float
    tracking_error: float
    touched: bool
    execution: Execution


def in_dustpan(xy: Any) -> bool:
    """Whether a planar point lies inside the dustpan.

    Parameters
    ----------
    xy : array_like, shape (2,)
        Point in the table plane (m).

    Returns
    -------
    bool
    """
    p = as_finite_array(xy, "xy", ndim=1)
    if p.shape != (2,):
        raise ValueError(f"xy must have shape (2,), got {p.shape}")
    return bool(DUSTPAN_X[0] < p[0] < DUSTPAN_X[1] and DUSTPAN_Y[0] < p[1] < DUSTPAN_Y[1])


def run_sweep(path: Any, trash: Any, dt: float = 0.01, settle: float = SETTLE,
              record_every: int = 10) -> SweepOutcome:
    """Execute a planar sweep ``(x, y, theta)`` with the trash at ``trash`` and judge it.

    Parameters
    ----------
    path : array_like, shape (n_steps, 3)
        Broom site ``x, y`` (m) and yaw ``theta`` (rad) every ``dt`` seconds.
    trash : array_like, shape (2,)
        Initial trash position (m).
    dt : float
        Sampling period of ``path`` (s).
    settle : float
        Rest after the motion (s).
    record_every : int
        Physics steps between records.

    Returns
    -------
    outcome : SweepOutcome
    """
    P = as_finite_array(path, "path", ndim=2)
    if P.shape[1] != 3 or len(P) < 2:
        raise ValueError(f"path must have shape (n_steps >= 2, 3), got {P.shape}")
    t0 = as_finite_array(trash, "trash", ndim=1)
    if t0.shape != (2,):
        raise ValueError(f"trash must have shape (2,), got {t0.shape}")
    scene = sweeping_scene()
    pos = np.column_stack([P[:, :2], np.full(len(P), SITE_HEIGHT)])
    rot = planar_rotations(P[:, 2])
    ik = ik_path(scene, "broom", pos, rot, q0=scene.home, posture=scene.home, strict=False)
    ex = execute(scene, ik.q, dt, bodies=["trash"], sites=["broom"],
                 free_bodies={"trash": [*t0, TRASH_HALF_HEIGHT]}, settle=settle,
                 record_every=record_every)
    final = ex.body_pos["trash"][-1, :2].copy()
    return SweepOutcome(
        success=in_dustpan(final), final_trash=final,
        distance=float(np.linalg.norm(final - np.asarray(COLLECTION))),
        ik_pos_error=ik.max_pos_error, ik_rot_error=ik.max_rot_error,
        limit_margin=ik.min_limit_margin, tracking_error=ex.max_tracking_error,
        touched=ex.in_contact("broom", "trash"), execution=ex,
    )


#: free camera of the sweeping frames: the whole arm, the broom, the trash and the dustpan
SWEEP_CAMERA: dict[str, Any] = {"lookat": (-0.10, -0.30, 0.35), "distance": 1.45,
                                "azimuth": 70.0, "elevation": -30.0}


def sweep_frames(path: Any, trash: Any, times: Any = (0.0, 0.35, 0.6, 1.0), width: int = 480,
                 height: int = 400) -> tuple[list[tuple[float, Any]], SweepOutcome]:
    """Execute a sweep and render it at some moments (camera :data:`SWEEP_CAMERA`).

    Parameters
    ----------
    path : array_like, shape (n_steps, 3)
        ``(x, y, theta)`` every 10 ms.
    trash : array_like, shape (2,)
    times : sequence of float
        Moments to show, as fractions in [0, 1] of the whole run (motion and rest).
    width, height : int
        Size of each frame.

    Returns
    -------
    frames : list of (float, ndarray of uint8, shape (height, width, 3))
        The time (s) of each frame and the frame.
    outcome : SweepOutcome
        The executed sweep.

    Raises
    ------
    RenderingUnavailable
        Without a GL context.
    """
    from .render import render
    from .servo import place_free_body

    fr = as_finite_array(times, "times", ndim=1)
    if fr.size == 0 or np.any(fr < 0) or np.any(fr > 1):
        raise ValueError(f"times must be fractions in [0, 1], got {fr.tolist()}")
    mujoco = import_mujoco()
    outcome = run_sweep(path, trash)
    ex, scene = outcome.execution, sweeping_scene()
    frames = []
    for f in fr:
        k = min(len(ex.t) - 1, int(round(float(f) * (len(ex.t) - 1))))
        data = scene.new_data(ex.q[k])
        place_free_body(scene, data, "trash", ex.body_pos["trash"][k], ex.body_quat["trash"][k])
        mujoco.mj_forward(scene.model, data)
        frames.append((float(ex.t[k] - ex.t[0]),
                       render(scene, data, width=width, height=height, **SWEEP_CAMERA)))
    return frames, outcome


def render_sweep(path: Any, trash: Any, out: Any, times: Any = (0.0, 0.35, 0.6, 1.0),
                 width: int = 480, height: int = 400) -> list[Any]:
    """Execute a sweep and write frames of it, side by side, as one PNG (no captions).

    :func:`tpdmp.plot.plot_sweep_frames` draws the same frames with their times and a title
    (what ``tpdmp bench sweeping --render`` writes).

    Parameters
    ----------
    path : array_like, shape (n_steps, 3)
        ``(x, y, theta)`` every 10 ms.
    trash : array_like, shape (2,)
    out : str or path-like
        PNG file to write.
    times : sequence of float
        Moments to show, as fractions of the whole run (motion and rest).
    width, height : int
        Size of each frame.

    Returns
    -------
    list of path-like
        ``[out]``.

    Raises
    ------
    RenderingUnavailable
        Without a GL context.
    """
    from .render import write_png

    frames, _ = sweep_frames(path, trash, times, width, height)
    write_png(np.concatenate([img for _, img in frames], axis=1), out)
    return [out]
