"""KUKA iiwa scene for MuJoCo: the robot from the ``pybullet`` wheel's URDF plus user MJCF snippets.

The robot is the BSD-3 ``lbr_iiwa`` description that ships inside the ``pybullet`` wheel
(``pybullet_data/kuka_iiwa/model.urdf`` and its STL meshes; iiwa 14 kinematics). MuJoCo reads the
URDF directly (we add ``<mujoco><compiler strippath="false" discardvisual="true"
fusestatic="false"/></mujoco>``); the compiled model is written back as MJCF with
:meth:`mujoco.MjSpec.to_xml` and edited: base welded at the origin, link0-link1 contact excluded,
joint armature, force limits of the iiwa 7 datasheet instead of the URDF's 300 Nm placeholders, and
one position servo per joint. Nothing is downloaded: the meshes are read from the installed wheel
and handed to MuJoCo as in-memory assets.

Servo (one MuJoCo ``general`` actuator per joint, force clamped to ``force_limit``)::

    tau = kp (q_des - q) + kv (qd_des - qd) + tau_ff        (|tau| <= force_limit)

realised as ``gain = kp``, ``bias = (0, -kp, -kv)`` and ``ctrl = q_des + (kv qd_des + tau_ff) / kp``
(see :func:`tpdmp.sim.servo.servo_controls`).
"""

from __future__ import annotations

import functools
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..core.validation import FloatArray, as_finite_array, check_positive
from ._mujoco import import_mujoco

#: joint names of the arm, base to flange
JOINTS: tuple[str, ...] = tuple(f"lbr_iiwa_joint_{i}" for i in range(1, 8))
#: body names of the links (link 0 is the base, welded to the world)
LINKS: tuple[str, ...] = tuple(f"lbr_iiwa_link_{i}" for i in range(0, 8))
#: the flange body; tools are attached to it (its origin is 0.045 m below the flange face)
FLANGE_BODY = "lbr_iiwa_link_7"
#: offset of the mounting face of the flange along link 7's z axis (iiwa 14: 0.126 m from axis 6)
FLANGE_OFFSET = 0.045
#: position-servo gains (N m / rad, N m s / rad) that tracked a fast strike within 4 mrad
KP: tuple[float, ...] = (2000.0, 2000.0, 1500.0, 1500.0, 800.0, 400.0, 200.0)
KV: tuple[float, ...] = (100.0, 100.0, 60.0, 60.0, 30.0, 15.0, 8.0)
#: maximal joint torques of the LBR iiwa 7 R800 datasheet (N m)
FORCE_LIMIT: tuple[float, ...] = (176.0, 176.0, 110.0, 110.0, 110.0, 40.0, 40.0)
#: reflected rotor inertia added to every joint (kg m^2)
ARMATURE = 0.1
#: a comfortable elbow-up posture, also the default null-space posture of the IK
HOME: tuple[float, ...] = (0.0, 0.6, 0.0, -1.4, 0.0, 1.1, 0.0)


def iiwa_urdf_dir() -> str:
    """Directory of the iiwa URDF inside the installed ``pybullet`` wheel.

    Raises
    ------
    ImportError
        If ``pybullet`` is not installed (``pip install tpdmp[sim]``).

    Returns
    -------
    path : str
    """
    try:
        import pybullet_data
    except ImportError:  # pragma: no cover - depends on the environment
        raise ImportError(
            "tpdmp.sim needs the iiwa description shipped with pybullet: pip install 'tpdmp[sim]'"
        ) from None
    return os.path.join(pybullet_data.getDataPath(), "kuka_iiwa")


@functools.lru_cache(maxsize=1)
def iiwa_mjcf() -> tuple[str, dict[str, bytes]]:
    """The iiwa as MJCF text (converted from the URDF) and its mesh assets.

    Returns
    -------
    xml : str
        MJCF of the bare arm as MuJoCo compiled it from the URDF (no actuators yet).
    assets : dict of str to bytes
        Mesh files by the names the MJCF uses (``meshes/link_<i>.stl``).
    """
    mujoco = import_mujoco()
    root = iiwa_urdf_dir()
    with open(os.path.join(root, "model.urdf"), encoding="utf-8") as fh:
        urdf = fh.read()
    tag = '<mujoco><compiler strippath="false" discardvisual="true" fusestatic="false"/></mujoco>'
    head, sep, rest = urdf.partition("<robot ")
    start = rest.index(">") + 1
    urdf = head + sep + rest[:start] + tag + rest[start:]
    mesh_dir = os.path.join(root, "meshes")
    assets = {f"meshes/{f}": _read_bytes(os.path.join(mesh_dir, f))
              for f in sorted(os.listdir(mesh_dir)) if f.endswith(".stl")}
    spec = mujoco.MjSpec.from_string(urdf, assets=assets)
    spec.compile()
    return spec.to_xml(), assets


def _read_bytes(path: str) -> bytes:
    with open(path, "rb") as fh:
        return fh.read()


@dataclass
class Scene:
    """A compiled MuJoCo scene: the iiwa plus the user's bodies.

    Attributes
    ----------
    model : mujoco.MjModel
        Timestep ``model.opt.timestep`` (default 1 ms).
    xml : str
        The complete MJCF the model was compiled from (assets are in ``assets``).
    assets : dict of str to bytes
        Mesh files referenced by ``xml``.
    qpos_adr, dof_adr : ndarray of int, shape (7,)
        Addresses of the arm joints in ``qpos`` and in ``qvel`` / ``qfrc_*``.
    actuator_ids : ndarray of int, shape (7,)
        The arm's servo actuators, joint order.
    kp, kv, force_limit : ndarray, shape (7,)
        Servo gains and torque limits.
    q_lower, q_upper : ndarray, shape (7,)
        Joint limits (rad).
    home : ndarray, shape (7,)
        Default posture (IK null-space target, start posture).
    """

    model: Any
    xml: str
    assets: dict[str, bytes]
    qpos_adr: np.ndarray
    dof_adr: np.ndarray
    actuator_ids: np.ndarray
    kp: FloatArray
    kv: FloatArray
    force_limit: FloatArray
    q_lower: FloatArray
    q_upper: FloatArray
    home: FloatArray = field(default_factory=lambda: np.array(HOME))

    def new_data(self, q: Any = None) -> Any:
        """A fresh ``MjData`` with the arm at ``q``, after a forward pass.

        Parameters
        ----------
        q : array_like, shape (7,), optional
            Joint angles (rad); default :attr:`home`.

        Returns
        -------
        data : mujoco.MjData
        """
        mujoco = import_mujoco()
        data = mujoco.MjData(self.model)
        data.qpos[self.qpos_adr] = self.home if q is None else self.check_q(q)
        mujoco.mj_forward(self.model, data)
        return data

    def check_q(self, q: Any, name: str = "q") -> FloatArray:
        """Validate one joint vector: shape (7,), finite.

        Parameters
        ----------
        q : array_like, shape (7,)
        name : str
            Argument name used in the error message.

        Returns
        -------
        q : ndarray, shape (7,)
        """
        arr = as_finite_array(q, name, ndim=1)
        if arr.shape != (7,):
            raise ValueError(f"{name} must have shape (7,), got {arr.shape}")
        return arr

    def site_pose(self, q: Any, site: str) -> tuple[FloatArray, FloatArray]:
        """Forward kinematics of a site.

        Parameters
        ----------
        q : array_like, shape (7,)
            Arm joint angles (rad); other bodies stay at their initial poses.
        site : str
            Site name (``'flange'`` exists in every scene).

        Returns
        -------
        pos : ndarray, shape (3,)
        rot : ndarray, shape (3, 3)
            World position and rotation matrix of the site.
        """
        mujoco = import_mujoco()
        sid = self.site_id(site)
        data = mujoco.MjData(self.model)
        data.qpos[self.qpos_adr] = self.check_q(q)
        mujoco.mj_kinematics(self.model, data)
        return data.site_xpos[sid].copy(), data.site_xmat[sid].reshape(3, 3).copy()

    def site_id(self, name: str) -> int:
        """Index of the site ``name``; ValueError naming the known sites if absent.

        Parameters
        ----------
        name : str

        Returns
        -------
        index : int
        """
        return self._named_id("site", name, self.model.nsite)

    def body_id(self, name: str) -> int:
        """Index of the body ``name``; ValueError naming the known bodies if absent.

        Parameters
        ----------
        name : str

        Returns
        -------
        index : int
        """
        return self._named_id("body", name, self.model.nbody)

    def _named_id(self, kind: str, name: str, count: int) -> int:
        mujoco = import_mujoco()
        obj = {"site": mujoco.mjtObj.mjOBJ_SITE, "body": mujoco.mjtObj.mjOBJ_BODY}[kind]
        idx = mujoco.mj_name2id(self.model, obj, str(name))
        if idx < 0:
            known = [mujoco.mj_id2name(self.model, obj, i) for i in range(count)]
            raise ValueError(f"unknown {kind} {name!r}; the scene has {known}")
        return int(idx)


def build_scene(
    tool_xml: str = "",
    world_xml: str = "",
    extra_xml: str = "",
    *,
    floor: bool = True,
    timestep: float = 1e-3,
    kp: Any = KP,
    kv: Any = KV,
    force_limit: Any = FORCE_LIMIT,
    armature: float = ARMATURE,
    home: Any = HOME,
    assets: dict[str, bytes] | None = None,
) -> Scene:
    """Compile the iiwa scene with a tool, extra world bodies and extra MJCF sections.

    Parameters
    ----------
    tool_xml : str
        MJCF elements (bodies, geoms, sites) placed inside the flange body ``lbr_iiwa_link_7``; the
        flange face is at ``pos="0 0 0.045"`` of that body, its z axis pointing out of the robot.
        A site ``flange`` at the face always exists.
    world_xml : str
        MJCF elements placed in ``<worldbody>`` (tables, free objects, ...). The robot base is at
        the origin, its first joint axis along world z.
    extra_xml : str
        Top-level MJCF sections (``<asset>``, ``<default>``, ``<contact>``, ``<sensor>``, ...); their
        children are merged into the scene's sections of the same name.
    floor : bool
        Add a ground plane ``floor`` at z = 0 (the plane the robot stands on).
    timestep : float
        Physics step (s).
    kp, kv, force_limit : array_like, shape (7,)
        Servo gains and torque limits (defaults :data:`KP`, :data:`KV`, :data:`FORCE_LIMIT`).
    armature : float
        Rotor inertia added to each joint (kg m^2).
    home : array_like, shape (7,)
        Default posture.
    assets : dict of str to bytes, optional
        Extra asset files referenced by the snippets.

    Returns
    -------
    scene : Scene

    Raises
    ------
    ValueError
        If a snippet is not well-formed XML or MuJoCo rejects the model (its message is kept).
    """
    mujoco = import_mujoco()
    gains = {n: _vec7(v, n, positive=True) for n, v in
             (("kp", kp), ("kv", kv), ("force_limit", force_limit))}
    dt = check_positive(timestep, "timestep")
    arm = check_positive(armature, "armature", strict=False)
    robot_xml, mesh_assets = iiwa_mjcf()
    root = ET.fromstring(robot_xml)
    root.set("model", "iiwa_scene")
    _configure(root, dt, arm, gains["force_limit"], floor)
    flange = _find(root, f".//body[@name='{FLANGE_BODY}']")
    ET.SubElement(flange, "site", name="flange", pos=f"0 0 {FLANGE_OFFSET}", size="0.005",
                  rgba="1 0 0 0.5", group="4")
    _append_children(flange, tool_xml, "tool_xml")
    _append_children(_find(root, "worldbody"), world_xml, "world_xml")
    _merge_sections(root, extra_xml)
    _add_servos(root, gains["kp"], gains["kv"], gains["force_limit"])
    xml = ET.tostring(root, encoding="unicode")
    all_assets = {**mesh_assets, **(assets or {})}
    try:
        model = mujoco.MjModel.from_xml_string(xml, all_assets)
    except ValueError as exc:
        raise ValueError(f"MuJoCo rejected the scene: {exc}") from None
    jids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in JOINTS]
    aids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"servo_{j}") for j in JOINTS]
    scene = Scene(
        model=model, xml=xml, assets=all_assets,
        qpos_adr=np.array([model.jnt_qposadr[j] for j in jids]),
        dof_adr=np.array([model.jnt_dofadr[j] for j in jids]),
        actuator_ids=np.array(aids), kp=gains["kp"], kv=gains["kv"],
        force_limit=gains["force_limit"],
        q_lower=np.array([model.jnt_range[j, 0] for j in jids]),
        q_upper=np.array([model.jnt_range[j, 1] for j in jids]),
    )
    scene.home = scene.check_q(home, "home")
    return scene


def _vec7(value: Any, name: str, positive: bool = False) -> FloatArray:
    arr = as_finite_array(value, name, ndim=1)
    if arr.shape != (7,):
        raise ValueError(f"{name} must have shape (7,), got {arr.shape}")
    if positive and np.any(arr <= 0):
        raise ValueError(f"{name} must be > 0 for every joint, got {arr}")
    return arr


def _configure(root: ET.Element, dt: float, armature: float, limits: FloatArray,
               floor: bool) -> None:
    """Compiler/option settings, joint armature and limits, base contact exclusion, floor, light."""
    compiler = root.find("compiler")
    if compiler is None:
        compiler = ET.SubElement(root, "compiler")
    compiler.set("angle", "radian")
    compiler.set("autolimits", "true")
    option = ET.Element("option", timestep=f"{dt:.9g}", integrator="implicitfast", cone="elliptic")
    root.insert(1, option)
    for j, lim in zip(JOINTS, limits, strict=True):
        joint = _find(root, f".//joint[@name='{j}']")
        joint.set("armature", f"{armature:.9g}")
        joint.set("actuatorfrcrange", f"{-lim:.9g} {lim:.9g}")
    ET.SubElement(ET.SubElement(root, "contact"), "exclude", body1=LINKS[0], body2=LINKS[1])
    visual = ET.SubElement(root, "visual")
    ET.SubElement(visual, "global", offwidth="1280", offheight="960")
    world = _find(root, "worldbody")
    world.insert(0, ET.Element("light", name="sun", pos="0.5 -1 2.5", dir="-0.2 0.4 -1",
                               directional="true", diffuse="0.8 0.8 0.8"))
    if floor:
        world.insert(1, ET.Element("geom", name="floor", type="plane", size="3 3 0.05",
                                   rgba="0.85 0.85 0.8 1", friction="0.5 0.005 0.0001"))


def _find(root: ET.Element, path: str) -> ET.Element:
    """The element at ``path`` (it exists in every iiwa MJCF)."""
    found = root.find(path)
    if found is None:  # pragma: no cover - the converted URDF always has it
        raise ValueError(f"the iiwa MJCF has no {path!r}")
    return found


def _parse_fragment(xml: str, name: str) -> ET.Element:
    try:
        return ET.fromstring(f"<fragment>{xml}</fragment>")
    except ET.ParseError as exc:
        raise ValueError(f"{name} is not well-formed MJCF: {exc}") from None


def _append_children(parent: ET.Element, xml: str, name: str) -> None:
    for child in list(_parse_fragment(xml, name)):
        parent.append(child)


def _merge_sections(root: ET.Element, xml: str) -> None:
    for section in list(_parse_fragment(xml, "extra_xml")):
        target = root.find(section.tag)
        if target is None:
            root.append(section)
        else:
            target.extend(list(section))


def _add_servos(root: ET.Element, kp: FloatArray, kv: FloatArray, limits: FloatArray) -> None:
    actuator = root.find("actuator")
    if actuator is None:
        actuator = ET.SubElement(root, "actuator")
    for j, p, v, lim in zip(JOINTS, kp, kv, limits, strict=True):
        ET.SubElement(actuator, "general", name=f"servo_{j}", joint=j, ctrllimited="false",
                      forcelimited="true", gaintype="fixed", biastype="affine",
                      forcerange=f"{-lim:.9g} {lim:.9g}", gainprm=f"{p:.9g}",
                      biasprm=f"0 {-p:.9g} {-v:.9g}")
