r"""The striking scene of Pervez & Lee (2018), Sect. 6.2.2, in MuJoCo: a stick strikes a ball onto a line.

Scene (world frame = robot base, z up; lengths in m):

* the iiwa of :mod:`tpdmp.sim.scene` with a stick on the flange: a capsule of length
  :data:`STICK_LENGTH`, radius :data:`STICK_RADIUS`, mass :data:`STICK_MASS`, mounted at
  :data:`STICK_MOUNT` (45 deg) to the flange axis; its end carries the site ``tip`` (z axis along
  the stick, pointing out of it);
* a ball (radius :data:`BALL_RADIUS`, mass :data:`BALL_MASS`, thin-shell inertia) resting on a
  thin stand (:data:`STAND_HEIGHT` tall) at :data:`BALL_XY`;
* the floor with the target line ``y = BALL_XY[1]``, the targets at negative ``x`` (paper: the
  task parameter is the target's x-coordinate).

Physics: timestep 1 ms, ``implicitfast``, elliptic friction cone (the scene defaults); every
contact has ``solref = (0.02, 0.2)``, ``solimp = (0.95, 0.99, 0.001)``, ``condim = 3`` and
friction 0.5 (MuJoCo's soft contact needs ``timeconst * dampratio >= 2 dt``, or it gains
energy).

Strike family (one per wrist angle ``psi`` and contact speed ``v``): the stick's end meets the
ball with contact normal ``n`` (from the stick end's centre to the ball's centre, elevation
:data:`LAUNCH_ELEVATION` towards ``-x``). DLS IK (:func:`tpdmp.sim.ik.solve_ik`) gives the
contact posture ``q_c(psi)``: the tip site at ``c = b - (r_ball + r_stick) n`` with the stick
frame rotated by ``psi`` about ``n`` (a wrist angle that leaves the impact geometry unchanged);
``u = J_p(q_c)^+ n`` is the least-norm joint direction giving the stick end unit speed along
``n``. The joint trajectory, from the fixed posture :data:`STRIKE_HOME` at rest::

    q(t) = q_home + m(t) [ (q_c - q_home) + v Lambda(t) u ]

with ``m`` a minimum-jerk ramp over ``[0, T_APPROACH]`` and ``Lambda`` the integral of a
``sin^2`` speed bell of peak 1 at the contact time ``T_CONTACT`` (width ``BELL_WIDTH``),
``Lambda(T_CONTACT) = 0``: wind-up, strike through the ball at speed ``v``, follow-through, rest.

Outcome of a run (:func:`run_strike`): the landing point is the ballistic continuation of the
last free-flight state to the height ``r_ball`` (the ball's first floor contact); the contacts are
counted on every physics step.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..core.validation import FloatArray, as_finite_array, check_positive
from ._mujoco import import_mujoco
from .ik import solve_ik
from .scene import LINKS, Scene, build_scene
from .servo import execute

#: ball centre's (x, y) on the stand; the target line is ``y = BALL_XY[1]``
BALL_XY: tuple[float, float] = (-0.15, 0.55)
BALL_RADIUS = 0.04
BALL_MASS = 0.05
#: a thin post (radius 1 cm): the ball rests on its top, high enough for a swing from below
STAND_HEIGHT = 0.15
STAND_RADIUS = 0.01
STICK_LENGTH = 0.5
STICK_RADIUS = 0.012
STICK_MASS = 0.15
#: angle between the stick and the flange axis (rad); a straight mount puts joint 6 at its limit
STICK_MOUNT = np.pi / 4
#: elevation of the contact normal (the launch direction) above the floor, towards -x (rad)
LAUNCH_ELEVATION = np.deg2rad(40.0)
#: direction of the stick (flange to end) at psi = 0: towards -x, 20 deg below the horizontal
STICK_ELEVATION = np.deg2rad(-20.0)
#: contact parameters of every geom (solref, solimp, condim, friction)
SOLREF = (0.02, 0.2)
SOLIMP = (0.95, 0.99, 0.001)
FRICTION = 0.5
#: posture at rest at t = 0 (rad), the same for every strike
STRIKE_HOME: tuple[float, ...] = (0.62, 0.47, 0.38, -1.04, 0.66, 0.98, 0.0)
#: timing of the strike family (s)
DURATION = 1.5
T_APPROACH = 0.6
T_CONTACT = 0.85
BELL_WIDTH = 0.24
#: time after the trajectory's end for the ball to land (s)
FLIGHT_MARGIN = 0.7
#: success tolerances along and across the target line (m)
TOL_ALONG = 0.04
TOL_ACROSS = 0.05


def ball_centre() -> FloatArray:
    """Initial ball centre.

    Returns
    -------
    centre : ndarray, shape (3,)
        Position (m).
    """
    return np.array([BALL_XY[0], BALL_XY[1], STAND_HEIGHT + BALL_RADIUS])


def contact_normal() -> FloatArray:
    """Unit contact normal ``n`` (stick end towards ball centre).

    Returns
    -------
    n : ndarray, shape (3,)
    """
    return np.array([-np.cos(LAUNCH_ELEVATION), 0.0, np.sin(LAUNCH_ELEVATION)])


def contact_point() -> FloatArray:
    """Where the centre of the stick's end is at contact.

    Returns
    -------
    point : ndarray, shape (3,)
        Position (m).
    """
    return ball_centre() - (BALL_RADIUS + STICK_RADIUS) * contact_normal()


def _rotation_about(axis: FloatArray, angle: float) -> FloatArray:
    a = axis / np.linalg.norm(axis)
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * (K @ K)


def tip_rotation(psi: float) -> FloatArray:
    """Target rotation of the ``tip`` site for wrist angle ``psi`` (rad), shape (3, 3).

    At ``psi = 0`` the site's z axis (the stick, flange to end) points towards ``-x`` at
    :data:`STICK_ELEVATION` and its y axis along world ``+y``; ``psi`` rotates that frame about
    the contact normal.

    Parameters
    ----------
    psi : float
        Wrist angle (rad).

    Returns
    -------
    R : ndarray, shape (3, 3)
        Rotation matrix, columns the site's x, y, z axes in world coordinates.
    """
    z = np.array([np.cos(STICK_ELEVATION) * -1.0, 0.0, np.sin(STICK_ELEVATION)])
    y = np.array([0.0, 1.0, 0.0])
    R0 = np.column_stack([np.cross(y, z), y, z])
    return _rotation_about(contact_normal(), float(psi)) @ R0


def _scene_xml() -> tuple[str, str, str]:
    a = np.array([np.sin(STICK_MOUNT), 0.0, np.cos(STICK_MOUNT)])
    base = np.array([0.0, 0.0, 0.045])
    end = base + STICK_LENGTH * a
    half = STICK_MOUNT / 2
    tool = (
        f'<body name="stick"><geom name="stick" type="capsule" size="{STICK_RADIUS}" '
        f'fromto="{" ".join(f"{v:.9g}" for v in np.r_[base, end])}" mass="{STICK_MASS}" '
        f'rgba="0.55 0.35 0.2 1"/>'
        f'<site name="tip" pos="{" ".join(f"{v:.9g}" for v in end)}" '
        f'quat="{np.cos(half):.12g} 0 {np.sin(half):.12g} 0" size="0.006"/></body>'
    )
    bx, by = BALL_XY
    targets = "".join(
        f'<geom type="cylinder" size="0.02 0.0005" pos="{x:.4f} {by:.4f} 0.0005" contype="0" '
        f'conaffinity="0" rgba="0.9 0.2 0.2 1"/>' for x in (-0.4146, -0.4891, -0.5663, -0.6703,
                                                            -0.7933)
    )
    world = (
        f'<body name="stand" pos="{bx} {by} {STAND_HEIGHT / 2}"><geom name="stand" '
        f'type="cylinder" size="{STAND_RADIUS} {STAND_HEIGHT / 2}" rgba="0.3 0.3 0.3 1"/></body>'
        f'<body name="ball" pos="{bx} {by} {STAND_HEIGHT + BALL_RADIUS}"><freejoint/>'
        f'<geom name="ball" type="sphere" size="{BALL_RADIUS}" mass="{BALL_MASS}" '
        f'shellinertia="true" rgba="0.95 0.6 0.1 1"/></body>'
        f'<geom name="target_line" type="box" size="0.3 0.002 0.0002" pos="-0.6 {by} 0.0002" '
        f'contype="0" conaffinity="0" rgba="0.2 0.2 0.9 1"/>{targets}'
    )
    extra = (
        f'<default><geom solref="{SOLREF[0]} {SOLREF[1]}" '
        f'solimp="{SOLIMP[0]} {SOLIMP[1]} {SOLIMP[2]}" condim="3" '
        f'friction="{FRICTION} 0.005 0.0001"/></default>'
    )
    return tool, world, extra


@functools.lru_cache(maxsize=1)
def striking_scene() -> Scene:
    """The compiled striking scene (built once per process; the model is not changed by runs).

    Returns
    -------
    scene : Scene
    """
    tool, world, extra = _scene_xml()
    return build_scene(tool, world, extra, home=STRIKE_HOME)


def contact_pose(scene: Scene, psi: float) -> tuple[FloatArray, FloatArray]:
    """Contact posture ``q_c(psi)`` and the strike direction ``u`` in joint space.

    Parameters
    ----------
    scene : Scene
        From :func:`striking_scene`.
    psi : float
        Wrist angle (rad): rotation of the stick frame about the contact normal.

    Returns
    -------
    q_c : ndarray, shape (7,)
        Posture with the stick end at :func:`contact_point` (DLS IK from :data:`STRIKE_HOME`
        with the null-space posture, then refined to 1e-8 m without it).
    u : ndarray, shape (7,)
        ``J_p(q_c)^+ n``: joint velocity (rad/s per m/s) giving the stick end unit speed along n.

    Raises
    ------
    UnreachablePoseError
        If the posture is out of reach for this ``psi``.
    """
    mujoco = import_mujoco()
    psi = float(as_finite_array(psi, "psi", ndim=0))
    target = (contact_point(), tip_rotation(psi))
    q_posture, _, _ = solve_ik(scene, "tip", *target, max_iter=2000)
    # refined without the posture term (whose damped projector biases the pose by ~0.01 mm)
    q_c, _, _ = solve_ik(scene, "tip", *target, q0=q_posture, null_gain=0.0, pos_tol=1e-8,
                         rot_tol=1e-7, max_iter=100)
    d = scene.new_data(q_c)
    jp = np.zeros((3, scene.model.nv))
    mujoco.mj_jacSite(scene.model, d, jp, None, scene.site_id("tip"))
    u = np.linalg.lstsq(jp[:, scene.dof_adr], contact_normal(), rcond=None)[0].astype(np.float64)
    return q_c, u


def _min_jerk(x: FloatArray) -> FloatArray:
    x = np.clip(x, 0.0, 1.0)
    return x**3 * (10.0 - 15.0 * x + 6.0 * x * x)


def _bell_integral(t: FloatArray) -> FloatArray:
    """``Lambda(t)``: integral of the sin^2 speed bell (peak 1 at T_CONTACT), zero at contact."""
    x = np.clip((t - (T_CONTACT - BELL_WIDTH / 2)) / BELL_WIDTH, 0.0, 1.0)
    return BELL_WIDTH * (x - np.sin(2 * np.pi * x) / (2 * np.pi)) / 2 - BELL_WIDTH / 4


def strike_trajectory(
    t: Any, q_contact: Any, direction: Any, speed: float, home: Any = STRIKE_HOME,
) -> FloatArray:
    """Joint trajectory of one strike (module docstring formula).

    Parameters
    ----------
    t : array_like, shape (n_steps,)
        Times (s), within ``[0, DURATION]`` for a complete strike.
    q_contact, direction : array_like, shape (7,)
        ``q_c`` and ``u`` of :func:`contact_pose`.
    speed : float
        Speed ``v`` of the stick's end along the contact normal at contact (m/s).
    home : array_like, shape (7,)
        Posture at rest at ``t = 0``.

    Returns
    -------
    q : ndarray, shape (n_steps, 7)
    """
    tt = as_finite_array(t, "t", ndim=1)
    qc, u, q0 = (as_finite_array(v, n, ndim=1) for v, n in
                 ((q_contact, "q_contact"), (direction, "direction"), (home, "home")))
    v = check_positive(speed, "speed")
    m = _min_jerk(tt / T_APPROACH)[:, None]
    return q0 + m * ((qc - q0) + v * _bell_integral(tt)[:, None] * u[None, :])


@dataclass
class StrikeOutcome:
    """What a strike did.

    Attributes
    ----------
    landing : ndarray, shape (2,) or None
        Where the ball first touched the floor (x, y), ``None`` if it did not land in time.
    ball_hits : int
        Separate stick-ball contacts (intervals of consecutive physics steps in contact).
    forbidden : list of (str, str, float)
        Robot (links, stick) contacts with the stand, the floor, or the ball (links only):
        body names and the first time, before the landing.
    t : ndarray, shape (n,)
        Record times (s) until the landing (or the end).
    ball : ndarray, shape (n, 3)
        Ball centre over ``t``.
    tip : ndarray, shape (n, 3)
        Stick end over ``t``.
    q : ndarray, shape (n, 7)
        Measured joint angles over ``t`` (rad).
    tracking_error : float
        Largest joint tracking error at the record times (rad).
    saturation : float
        Fraction of record times with some servo at its torque limit.
    """

    landing: FloatArray | None
    ball_hits: int
    forbidden: list[tuple[str, str, float]] = field(default_factory=list)
    t: FloatArray = field(default_factory=lambda: np.zeros(0))
    ball: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    tip: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    q: FloatArray = field(default_factory=lambda: np.zeros((0, 7)))
    tracking_error: float = 0.0
    saturation: float = 0.0

    def error(self, target_x: float) -> FloatArray:
        """Signed landing error ``(x - target_x, y - line_y)``.

        Parameters
        ----------
        target_x : float
            Target x (m).

        Returns
        -------
        error : ndarray, shape (2,)
            Along and across the line (m); NaN if the ball did not land.
        """
        if self.landing is None:
            return np.array([np.nan, np.nan])
        return self.landing - np.array([float(target_x), BALL_XY[1]])

    def success(self, target_x: float) -> bool:
        """Success criterion of :func:`is_success` for this outcome.

        Parameters
        ----------
        target_x : float
            Target x (m).

        Returns
        -------
        bool
        """
        return is_success(self.landing, target_x, self.ball_hits, len(self.forbidden))


def is_success(landing: Any, target_x: float, ball_hits: int, forbidden: int) -> bool:
    """Success of a strike: on target, one clean hit, no other robot contact.

    Parameters
    ----------
    landing : array_like, shape (2,) or None
        First floor contact of the ball (x, y).
    target_x : float
        Target on the line ``y = BALL_XY[1]``.
    ball_hits : int
        Separate stick-ball contacts.
    forbidden : int
        Number of robot contacts with the stand, the floor, or the ball other than by the stick.

    Returns
    -------
    bool
        ``|x - target_x| <= TOL_ALONG`` and ``|y - line| <= TOL_ACROSS``, exactly one stick-ball
        contact, no forbidden contact.
    """
    if landing is None:
        return False
    p = as_finite_array(landing, "landing", ndim=1)
    if p.shape != (2,):
        raise ValueError(f"landing must have shape (2,), got {p.shape}")
    return bool(abs(p[0] - float(target_x)) <= TOL_ALONG and abs(p[1] - BALL_XY[1]) <= TOL_ACROSS
                and int(ball_hits) == 1 and int(forbidden) == 0)


class _Monitor:
    """Per-physics-step watch of a strike: contacts, the ball's free flight and its landing."""

    def __init__(self, scene: Scene) -> None:
        m = scene.model
        self.m = m
        self.ball = scene.body_id("ball")
        self.stick = scene.body_id("stick")
        self.stand = scene.body_id("stand")
        self.robot = {scene.body_id(b) for b in LINKS[1:]} | {self.stick}
        self.ball_qadr = int(m.jnt_qposadr[m.body_jntadr[self.ball]])
        self.ball_vadr = int(m.jnt_dofadr[m.body_jntadr[self.ball]])
        self.names = [m.body(i).name for i in range(m.nbody)]
        self.hits, self.in_hit = 0, False
        self.forbidden: list[tuple[str, str, float]] = []
        self.landing: FloatArray | None = None
        self.last: tuple[FloatArray, FloatArray] | None = None

    def __call__(self, data: Any) -> bool:
        """Look at the state after a physics step; True once the ball has touched the floor."""
        touching, floor = False, False
        gb = self.m.geom_bodyid
        for g1, g2 in zip(data.contact.geom1[:data.ncon], data.contact.geom2[:data.ncon],
                          strict=True):
            b1, b2 = int(gb[g1]), int(gb[g2])
            pair = {b1, b2}
            if pair == {self.ball, self.stick}:
                touching = True
            elif self.ball in pair and 0 in pair:
                floor = True
            elif pair & self.robot and (pair & {0, self.stand} or
                                        (self.ball in pair and self.stick not in pair)):
                names = tuple(sorted((self.names[b1], self.names[b2])))
                if all(f[:2] != names for f in self.forbidden):
                    self.forbidden.append((names[0], names[1], float(data.time)))
        self.hits += int(touching and not self.in_hit)
        self.in_hit = touching
        if floor:
            if self.last is not None:
                self.landing = _ballistic_landing(*self.last, -float(self.m.opt.gravity[2]))
            return True
        self.last = (data.qpos[self.ball_qadr:self.ball_qadr + 3].copy(),
                     data.qvel[self.ball_vadr:self.ball_vadr + 3].copy())
        return False


def _ballistic_landing(p: FloatArray, v: FloatArray, g: float) -> FloatArray:
    """(x, y) where a ball at ``p`` with velocity ``v`` reaches the height ``BALL_RADIUS``."""
    h = max(float(p[2]) - BALL_RADIUS, 0.0)
    t = (v[2] + np.sqrt(v[2] ** 2 + 2 * g * h)) / g
    return np.array([p[0] + v[0] * t, p[1] + v[1] * t])


def run_strike(scene: Scene, q_traj: Any, dt_traj: float, flight: float = FLIGHT_MARGIN,
               record_every: int = 5) -> StrikeOutcome:
    """Execute a joint trajectory on the servoed arm and watch the ball.

    :func:`tpdmp.sim.servo.execute` (servo law and ``mj_inverse`` feed-forward, the same for
    demonstrations and reproductions), with the contacts and the ball watched at every physics
    step; the run stops at the ball's first floor contact or ``flight`` seconds after the
    trajectory (last posture held).

    Parameters
    ----------
    scene : Scene
        From :func:`striking_scene`.
    q_traj : array_like, shape (n_steps, 7)
        Desired joint angles every ``dt_traj`` seconds.
    dt_traj : float
        Sampling period (s).
    flight : float
        Extra time after the trajectory (s).
    record_every : int
        Physics steps between the recorded states of the outcome (ball, stick end, joints).

    Returns
    -------
    StrikeOutcome
    """
    mon = _Monitor(scene)
    ex = execute(scene, q_traj, dt_traj, bodies=["ball"], sites=["tip"],
                 free_bodies={"ball": ball_centre()}, settle=flight,
                 record_every=record_every, monitor=mon)
    return StrikeOutcome(mon.landing, mon.hits, mon.forbidden, ex.t, ex.body_pos["ball"],
                         ex.site_pos["tip"], ex.q, ex.max_tracking_error, ex.saturation)
