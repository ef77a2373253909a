r"""Execution of a joint trajectory on the simulated iiwa: position servo + inverse-dynamics feed-forward.

The reference ``q(t)`` (sampled at ``dt_traj``) is interpolated by a clamped cubic spline (zero
velocity at both ends) to the physics rate; ``qd`` and ``qdd`` are its derivatives. The
feed-forward torque is MuJoCo's inverse dynamics of the free arm along the reference
(``mj_inverse`` with contacts disabled: gravity, Coriolis, inertia with armature, joint damping)::

    tau = kp (q_des - q) + kv (qd_des - qd) + tau_ff,    |tau| <= force_limit

After the trajectory the last posture is held for ``settle`` seconds so that pushed objects come
to rest. :func:`execute` returns what happened: joint tracking, torques, contacts and the poses of
the requested bodies and sites over time.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline

from ..core.validation import FloatArray, as_finite_array, check_int, check_positive
from ._mujoco import import_mujoco
from .scene import Scene


@dataclass
class Execution:
    """What happened when a joint trajectory was executed.

    Attributes
    ----------
    t : ndarray, shape (n_rec,)
        Record times (s), every ``record_every`` physics steps.
    q, q_des : ndarray, shape (n_rec, 7)
        Measured and desired joint angles (rad).
    tau : ndarray, shape (n_rec, 7)
        Actuator torques (N m), after the force limit.
    body_pos : dict of str to ndarray, shape (n_rec, 3)
        World positions of the requested bodies.
    body_quat : dict of str to ndarray, shape (n_rec, 4)
        World orientations (w, x, y, z) of the requested bodies.
    site_pos : dict of str to ndarray, shape (n_rec, 3)
        World positions of the requested sites.
    contacts : dict of (str, str) to (float, float)
        Body pairs in contact (sorted names) with the first and last time seen at a record step.
    force_limit : ndarray, shape (7,)
        Torque limits of the servos.
    """

    t: FloatArray
    q: FloatArray
    q_des: FloatArray
    tau: FloatArray
    body_pos: dict[str, FloatArray] = field(default_factory=dict)
    body_quat: dict[str, FloatArray] = field(default_factory=dict)
    site_pos: dict[str, FloatArray] = field(default_factory=dict)
    contacts: dict[tuple[str, str], tuple[float, float]] = field(default_factory=dict)
    force_limit: FloatArray = field(default_factory=lambda: np.full(7, np.inf))

    @property
    def tracking_error(self) -> FloatArray:
        """Largest joint tracking error at each record step, shape (n_rec,) (rad)."""
        return np.abs(self.q - self.q_des).max(axis=1)

    @property
    def max_tracking_error(self) -> float:
        """Largest joint tracking error over the run (rad)."""
        return float(self.tracking_error.max())

    @property
    def saturation(self) -> float:
        """Fraction of record steps at which some servo was at its torque limit."""
        at = np.abs(self.tau) >= self.force_limit * (1 - 1e-9)
        return float(at.any(axis=1).mean())

    def in_contact(self, body1: str, body2: str) -> bool:
        """Whether the two bodies touched at some record step.

        Parameters
        ----------
        body1, body2 : str
            Body names (order does not matter).

        Returns
        -------
        bool
        """
        return tuple(sorted((body1, body2))) in self.contacts


def joint_reference(q_traj: Any, dt_traj: float, dt: float) -> tuple[Any, ...]:
    """Interpolate a joint trajectory to the physics rate (clamped cubic spline).

    Parameters
    ----------
    q_traj : array_like, shape (n_steps, 7)
        Joint angles sampled every ``dt_traj`` seconds.
    dt_traj, dt : float
        Sampling period of ``q_traj`` and physics timestep (s).

    Returns
    -------
    t : ndarray, shape (n,)
    q, qd, qdd : ndarray, shape (n, 7)
        Reference angles, velocities and accelerations at ``t = 0, dt, ...``.
    """
    Q = as_finite_array(q_traj, "q_traj", ndim=2)
    if Q.shape[1] != 7 or len(Q) < 2:
        raise ValueError(f"q_traj must have shape (n_steps >= 2, 7), got {Q.shape}")
    h = check_positive(dt_traj, "dt_traj")
    step = check_positive(dt, "dt")
    duration = h * (len(Q) - 1)
    spline = CubicSpline(np.arange(len(Q)) * h, Q, axis=0, bc_type="clamped")
    t = np.arange(int(round(duration / step)) + 1) * step
    t[-1] = min(t[-1], duration)
    return t, spline(t), spline(t, 1), spline(t, 2)


def inverse_dynamics(scene: Scene, q: Any, qd: Any, qdd: Any, data: Any = None) -> FloatArray:
    """Joint torques of the free arm along a reference (``mj_inverse``, contacts disabled).

    Parameters
    ----------
    scene : Scene
    q, qd, qdd : array_like, shape (n, 7)
    data : mujoco.MjData, optional
        State of the other bodies (default: their initial poses).

    Returns
    -------
    tau : ndarray, shape (n, 7)
    """
    mujoco = import_mujoco()
    m = scene.model
    d = mujoco.MjData(m) if data is None else data
    Q, QD, QDD = (as_finite_array(a, n, ndim=2) for a, n in ((q, "q"), (qd, "qd"), (qdd, "qdd")))
    tau = np.empty_like(Q)
    flags = m.opt.disableflags
    m.opt.disableflags = flags | int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    try:
        d.qvel[:] = 0.0
        d.qacc[:] = 0.0
        for i in range(len(Q)):
            d.qpos[scene.qpos_adr] = Q[i]
            d.qvel[scene.dof_adr] = QD[i]
            d.qacc[scene.dof_adr] = QDD[i]
            mujoco.mj_inverse(m, d)
            tau[i] = d.qfrc_inverse[scene.dof_adr]
    finally:
        m.opt.disableflags = flags
    return tau


def servo_controls(scene: Scene, q: Any, qd: Any, tau_ff: Any) -> FloatArray:
    """Actuator controls ``q + (kv qd + tau_ff) / kp`` realising the servo law.

    Parameters
    ----------
    scene : Scene
        Gives the gains ``kp`` and ``kv``.
    q, qd, tau_ff : array_like, shape (n_steps, 7)
        Reference joint angles (rad), velocities (rad/s) and feed-forward torques (N m).

    Returns
    -------
    controls : ndarray, shape (n_steps, 7)
    """
    return np.asarray(q) + (scene.kv * np.asarray(qd) + np.asarray(tau_ff)) / scene.kp


def place_free_body(scene: Scene, data: Any, body: str, pos: Any, quat: Any = (1, 0, 0, 0)) -> None:
    """Put a body with a free joint at ``pos`` and ``quat``, at rest.

    Parameters
    ----------
    scene : Scene
    data : mujoco.MjData
        Modified in place.
    body : str
        Name of a body with a free joint.
    pos : array_like, shape (3,)
        Position (m).
    quat : array_like, shape (4,)
        Orientation ``(w, x, y, z)``; normalized here.
    """
    m = scene.model
    b = scene.body_id(body)
    jnt = m.body_jntadr[b]
    if jnt < 0 or m.jnt_type[jnt] != 0:
        raise ValueError(f"body {body!r} has no free joint")
    p = as_finite_array(pos, "pos", ndim=1)
    qu = as_finite_array(quat, "quat", ndim=1)
    if p.shape != (3,) or qu.shape != (4,):
        raise ValueError("pos must have shape (3,) and quat shape (4,)")
    a, v = m.jnt_qposadr[jnt], m.jnt_dofadr[jnt]
    data.qpos[a:a + 3] = p
    data.qpos[a + 3:a + 7] = qu / np.linalg.norm(qu)
    data.qvel[v:v + 6] = 0.0


def execute(
    scene: Scene, q_traj: Any, dt_traj: float, *, bodies: Sequence[str] = (),
    sites: Sequence[str] = (), free_bodies: Mapping[str, Any] | None = None,
    settle: float = 0.5, record_every: int = 10, feedforward: bool = True,
    monitor: Callable[[Any], bool] | None = None,
) -> Execution:
    """Run a joint trajectory on the servoed arm and record what happens.

    The arm starts at rest exactly at ``q_traj[0]``; the other bodies start where the scene puts
    them, or at ``free_bodies[name]`` (positions, shape (3,)).

    Parameters
    ----------
    scene : Scene
    q_traj : array_like, shape (n_steps, 7)
        Desired joint angles every ``dt_traj`` seconds.
    dt_traj : float
        Sampling period of ``q_traj`` (s).
    bodies, sites : sequence of str
        Bodies and sites whose world poses are recorded.
    free_bodies : mapping of str to array_like, optional
        Initial positions of free bodies.
    settle : float
        Seconds the last posture is held after the trajectory.
    record_every : int
        Record every this many physics steps.
    feedforward : bool
        Add the inverse-dynamics torque (False: pure PD, for comparison).
    monitor : callable, optional
        ``monitor(data) -> bool`` called with the ``MjData`` after every physics step (e.g. to
        watch contacts at the physics rate); the run stops early when it returns True (the
        records then end at that step).

    Returns
    -------
    execution : Execution
    """
    mujoco = import_mujoco()
    m = scene.model
    dt = float(m.opt.timestep)
    every = check_int(record_every, "record_every")
    hold = check_positive(settle, "settle", strict=False)
    _, q, qd, qdd = joint_reference(q_traj, dt_traj, dt)
    n_hold = int(round(hold / dt))
    q = np.vstack([q, np.repeat(q[-1:], n_hold, axis=0)])
    qd = np.vstack([qd, np.zeros((n_hold, 7))])
    qdd = np.vstack([qdd, np.zeros((n_hold, 7))])
    data = scene.new_data(q[0])
    for name, pos in (free_bodies or {}).items():
        place_free_body(scene, data, name, pos)
    tau_ff = inverse_dynamics(scene, q, qd, qdd, mujoco.MjData(m)) if feedforward else 0.0 * q
    ctrl = servo_controls(scene, q, qd, tau_ff)
    data.ctrl[scene.actuator_ids] = ctrl[0]
    mujoco.mj_forward(m, data)
    bids = {b: scene.body_id(b) for b in bodies}
    sids = {s: scene.site_id(s) for s in sites}
    rec = _Recorder(scene, bids, sids, len(range(0, len(q), every)))
    for i in range(len(q)):
        if i % every == 0:
            rec.record(data, q[i])
        data.ctrl[scene.actuator_ids] = ctrl[i]
        mujoco.mj_step(m, data)
        if monitor is not None and monitor(data):
            break
    return rec.result(scene.force_limit)


class _Recorder:
    """Preallocated buffers for :func:`execute`."""

    def __init__(self, scene: Scene, bids: dict[str, int], sids: dict[str, int], n: int) -> None:
        self.scene, self.bids, self.sids, self.k = scene, bids, sids, 0
        self.t, self.q, self.q_des, self.tau = np.empty(n), np.empty((n, 7)), np.empty((n, 7)), \
            np.empty((n, 7))
        self.bpos = {b: np.empty((n, 3)) for b in bids}
        self.bquat = {b: np.empty((n, 4)) for b in bids}
        self.spos = {s: np.empty((n, 3)) for s in sids}
        self.contacts: dict[tuple[str, str], tuple[float, float]] = {}
        m = scene.model
        self.body_names = [m.body(i).name for i in range(m.nbody)]

    def record(self, data: Any, q_des: FloatArray) -> None:
        sc, k = self.scene, self.k
        self.t[k] = data.time
        self.q[k] = data.qpos[sc.qpos_adr]
        self.q_des[k] = q_des
        self.tau[k] = data.actuator_force[sc.actuator_ids]
        for b, i in self.bids.items():
            self.bpos[b][k] = data.xpos[i]
            self.bquat[b][k] = data.xquat[i]
        for s, i in self.sids.items():
            self.spos[s][k] = data.site_xpos[i]
        gb = sc.model.geom_bodyid
        n = data.ncon
        for g1, g2 in zip(data.contact.geom1[:n], data.contact.geom2[:n], strict=True):
            pair = tuple(sorted((self.body_names[gb[g1]], self.body_names[gb[g2]])))
            first = self.contacts.get(pair, (data.time, data.time))[0]
            self.contacts[pair] = (first, float(data.time))
        self.k += 1

    def result(self, force_limit: FloatArray) -> Execution:
        k = self.k  # fewer than preallocated if a monitor stopped the run
        return Execution(self.t[:k], self.q[:k], self.q_des[:k], self.tau[:k],
                         {b: v[:k] for b, v in self.bpos.items()},
                         {b: v[:k] for b, v in self.bquat.items()},
                         {s: v[:k] for s, v in self.spos.items()}, self.contacts, force_limit)
