"""Demonstrations from ROS bags: the implementation of :func:`tpdmp.io.read_bag`.

Reads ROS 1 bags (``.bag``) and ROS 2 bags (a directory with ``metadata.yaml`` and sqlite3
``.db3`` or MCAP ``.mcap`` storage files) with the pure-Python ``rosbags`` package (the optional
extra ``bags``; imported only when a bag is read). See :func:`tpdmp.io.read_bag` for what is
read and the rules (time stamps, TF chains, pauses, task parameters).
"""

from __future__ import annotations

import math
import os
import stat
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from ..core.validation import MAX_FILE_BYTES, FloatArray, as_finite_array
from . import (
    BagError,
    BagLookupError,
    DemoFileError,
    DemoSet,
    _cell,
    _csv_records,
    _fspath,
    _is_task_column,
    _read_text,
    _validated,
    open_input,
)

JOINT_STATE = "sensor_msgs/msg/JointState"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
#: message types of the motion topic
MOTION_TYPES = (JOINT_STATE, POSE_STAMPED, TF_MESSAGE)
#: the topic of static transforms, read with every TF topic
STATIC_TF_TOPIC = "/tf_static"
POSITION_NAMES = ["x", "y", "z"]
ORIENTATION_NAMES = ["qw", "qx", "qy", "qz"]
INSTALL_HINT = ("reading ROS bags needs the optional package rosbags: pip install 'tpdmp[bags]' "
                "(in a clone of tpdmp: pip install -e '.[bags]')")


def _xyz(v: Any) -> list[float]:
    return [float(v.x), float(v.y), float(v.z)]


#: message types of a task topic -> the task parameters of one message
TASK_TYPES: dict[str, Any] = {
    "std_msgs/msg/Float64": lambda m: [float(m.data)],
    "std_msgs/msg/Float32": lambda m: [float(m.data)],
    "std_msgs/msg/Float64MultiArray": lambda m: [float(v) for v in m.data],
    "std_msgs/msg/Float32MultiArray": lambda m: [float(v) for v in m.data],
    "geometry_msgs/msg/Point": _xyz,
    "geometry_msgs/msg/Vector3": _xyz,
    "geometry_msgs/msg/PointStamped": lambda m: _xyz(m.point),
    "geometry_msgs/msg/Vector3Stamped": lambda m: _xyz(m.vector),
    "geometry_msgs/msg/Pose": lambda m: _xyz(m.position),
    "geometry_msgs/msg/PoseStamped": lambda m: _xyz(m.pose.position),
}


# ------------------------------------------------------------------------------------------------
# arguments
def _names(value: Any, name: str, size: int | None = None) -> list[str]:
    """A list of distinct non-empty strings (``ValueError`` naming ``name`` otherwise)."""
    if isinstance(value, str) or not isinstance(value, Sequence):
        raise ValueError(f"{name} must be a list of names, got {value!r}")
    out = list(value)
    if not out or not all(isinstance(v, str) and v.strip() for v in out):
        raise ValueError(f"{name} must be non-empty strings, got {out!r}")
    if len(set(out)) != len(out):
        raise ValueError(f"{name} must be distinct, got {out!r}")
    if size is not None and len(out) != size:
        raise ValueError(f"{name} must name {size} frames (parent, child), got {out!r}")
    return out


def _positive(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a positive number, got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return v


def _frame(name: str) -> str:
    """A TF frame name without the leading ``/`` of ROS 1 (as tf2 does)."""
    return name.strip().lstrip("/")


# ------------------------------------------------------------------------------------------------
# opening a bag
def _rosbags() -> tuple[Any, Any]:
    """``AnyReader`` and the ROS 2 Humble type store (the types of bags that carry none)."""
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:
        raise ImportError(INSTALL_HINT) from exc
    return AnyReader, get_typestore(Stores.ROS2_HUMBLE)


def _size(path: Path) -> int:
    """Bytes of a bag file, or of the regular files of a ROS 2 bag directory."""
    if path.is_file():
        return path.stat().st_size
    return sum(e.stat().st_size for e in os.scandir(path) if e.is_file())


def _bag_path(label: str, given: str) -> Path:
    """The path rosbags opens for the bag ``given``: a ``.bag`` file, a ROS 2 bag directory (a
    ``.db3`` / ``.mcap`` file inside one stands for its directory) or a bare storage file."""
    path = Path(given)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise BagError(f"bag {label} does not exist") from None
    except OSError as exc:
        raise BagError(f"cannot read bag {label}: {exc.strerror or exc}") from None
    if stat.S_ISDIR(st.st_mode):
        if not (path / "metadata.yaml").is_file():
            raise BagError(f"{label} is a directory without metadata.yaml, not a ROS 2 bag")
    elif not stat.S_ISREG(st.st_mode):
        raise BagError(f"{label} is not a regular file or a directory: not a ROS bag")
    elif path.suffix in (".db3", ".mcap"):
        if (path.parent / "metadata.yaml").is_file():
            path = path.parent  # the storage file of a bag directory: read the whole bag
    elif path.suffix != ".bag":
        raise BagError(f"{label} is not a ROS bag: ROS 1 bags end in .bag, ROS 2 bags are "
                       "directories of metadata.yaml and .db3 or .mcap files")
    size = _size(path)
    if size > MAX_FILE_BYTES:
        raise BagError(f"bag {label} has {size} bytes, more than the limit of {MAX_FILE_BYTES} "
                       "(MAX_FILE_BYTES)")
    return path


@contextmanager
def _open(label: str, path: Path) -> Iterator[Any]:
    """An open ``AnyReader`` of one bag; its failures are :class:`BagError`."""
    AnyReader, typestore = _rosbags()
    try:
        reader = AnyReader([path], default_typestore=typestore)
        reader.open()
    except Exception as exc:  # noqa: BLE001 - rosbags raises many kinds; all mean "unreadable"
        raise BagError(f"{label} is not a readable ROS bag ({type(exc).__name__}: {exc})"
                       ) from None
    try:
        yield reader
    finally:
        reader.close()


def _messages(reader: Any, label: str, topics: Sequence[str]) -> Iterator[tuple[str, int, Any]]:
    """``(topic, record time in ns, message)`` of ``topics`` in record-time order."""
    conns = [c for c in reader.connections if c.topic in topics]
    it = reader.messages(connections=conns)
    while True:
        try:
            conn, t, raw = next(it)
        except StopIteration:
            return
        except Exception as exc:  # noqa: BLE001
            raise BagError(f"{label}: cannot read its messages ({type(exc).__name__}: {exc})"
                           ) from None
        try:
            msg = reader.deserialize(raw, conn.msgtype)
        except Exception as exc:  # noqa: BLE001
            raise BagError(f"{label}: a {conn.msgtype} message of topic {conn.topic!r} cannot be "
                           f"decoded ({type(exc).__name__}: {exc})") from None
        yield conn.topic, int(t), msg


def _topic_type(reader: Any, label: str, topic: str, allowed: Sequence[str], what: str) -> str:
    """The message type of ``topic``; :class:`BagLookupError` if the bag has no such topic,
    :class:`BagError` if its type is not one of ``allowed``."""
    types: dict[str, set[str]] = {c.topic: set() for c in reader.connections}
    for c in reader.connections:
        types[c.topic].add(c.msgtype)
    if topic not in types:
        listing = ", ".join(f"{k} ({'/'.join(sorted(v))})" for k, v in sorted(types.items()))
        raise BagLookupError(f"{label} has no topic {topic!r}; its topics: {listing or 'none'}")
    found = sorted(types[topic])
    if len(found) != 1 or found[0] not in allowed:
        raise BagError(f"{what} {topic!r} of {label} has message type {'/'.join(found)}; "
                       f"read_bag reads {', '.join(allowed)}")
    return found[0]


# ------------------------------------------------------------------------------------------------
# samples of the motion topic
def _stamp(header: Any) -> int:
    """A header's time stamp in integer nanoseconds."""
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


class _Samples:
    """The samples of one bag: header stamps (ns), record times (ns), values (n, n_cols)."""

    def __init__(self, stamps: list[int], records: list[int], values: list[Any],
                 label: str, topic: str) -> None:
        if len(stamps) < 1:
            raise BagError(f"{label}: no usable message on topic {topic!r}")
        order = sorted(range(len(stamps)), key=stamps.__getitem__)  # stable
        self.stamps = [stamps[i] for i in order]
        self.records = np.array([records[i] for i in order], dtype=np.int64)
        self.values = np.array([values[i] for i in order], dtype=float)
        dup = [i for i in range(1, len(order)) if self.stamps[i] == self.stamps[i - 1]]
        if dup:
            s = self.stamps[dup[0]]
            raise BagError(f"{label}, topic {topic!r}: two messages with the header stamp "
                           f"{s // 1_000_000_000}.{s % 1_000_000_000:09d} s (time stamps must "
                           "differ)")

    def seconds(self, lo: int, hi: int) -> FloatArray:
        """Time stamps of samples ``lo .. hi - 1`` in seconds since sample ``lo``."""
        s0 = self.stamps[lo]
        return np.array([(s - s0) / 1e9 for s in self.stamps[lo:hi]])


def _joint_states(msgs: Iterator[tuple[str, int, Any]], joints: list[str] | None, label: str,
                  topic: str) -> tuple[list[str], _Samples]:
    """Positions of the named joints (default: the first message's joints, in its order)."""
    stamps, records, values = [], [], []
    seen: list[str] = []
    chosen = joints
    for _, rec, msg in msgs:
        names = [str(n) for n in msg.name]
        pos = np.asarray(msg.position, dtype=float)
        if pos.size == 0:
            continue  # no positions (an effort or velocity publisher)
        if pos.shape != (len(names),):
            raise BagError(f"{label}, topic {topic!r}: a JointState message has {len(names)} "
                           f"names and {pos.size} positions")
        seen += [n for n in names if n not in seen]
        if chosen is None:
            chosen = names
        index = {n: i for i, n in enumerate(names)}
        have = [n for n in chosen if n in index]
        if not have:
            continue  # another publisher's joints on the same topic (e.g. a gripper)
        if len(have) < len(chosen):
            missing = [n for n in chosen if n not in index]
            raise BagLookupError(f"{label}, topic {topic!r}: joint(s) {missing} not in a "
                                 f"JointState message that has {names}")
        stamps.append(_stamp(msg.header))
        records.append(rec)
        values.append(pos[[index[n] for n in chosen]])
    if chosen is None:
        raise BagError(f"{label}: no message on topic {topic!r}")
    if not values:
        raise BagLookupError(f"{label}, topic {topic!r}: no JointState message has the "
                             f"joint(s) {chosen}; its joints: {seen}")
    return chosen, _Samples(stamps, records, values, label, topic)


def _poses(msgs: Iterator[tuple[str, int, Any]], orientation: bool, label: str,
           topic: str) -> _Samples:
    stamps, records, values = [], [], []
    for _, rec, msg in msgs:
        p, o = msg.pose.position, msg.pose.orientation
        values.append(_xyz(p) + ([float(o.w), float(o.x), float(o.y), float(o.z)]
                                 if orientation else []))
        stamps.append(_stamp(msg.header))
        records.append(rec)
    return _Samples(stamps, records, values, label, topic)


# -- TF ------------------------------------------------------------------------------------------
def _qmul(a: FloatArray, b: FloatArray) -> FloatArray:
    """Hamilton products of quaternions (w, x, y, z), shapes (n, 4)."""
    aw, ax, ay, az = a.T
    bw, bx, by, bz = b.T
    return np.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw],
                    axis=1)


def _rotate(q: FloatArray, v: FloatArray) -> FloatArray:
    """``v`` rotated by the unit quaternions ``q``: ``v + 2 u x (u x v + w v)``, u = (x, y, z)."""
    w, u = q[:, :1], q[:, 1:]
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


def _compose(a: tuple[FloatArray, FloatArray], b: tuple[FloatArray, FloatArray]
             ) -> tuple[FloatArray, FloatArray]:
    """The transform ``a`` then ``b`` (b expressed in a's child frame)."""
    return a[0] + _rotate(a[1], b[0]), _qmul(a[1], b[1])


def _invert(a: tuple[FloatArray, FloatArray]) -> tuple[FloatArray, FloatArray]:
    conj = a[1] * np.array([1.0, -1.0, -1.0, -1.0])
    return -_rotate(conj, a[0]), conj


def _tf(msgs: Iterator[tuple[str, int, Any]], frames: list[str], orientation: bool, label: str,
        topic: str) -> _Samples:
    """The transform of ``frames[1]`` in ``frames[0]`` (see :func:`tpdmp.io.read_bag`)."""
    links: dict[tuple[str, str], dict[str, list[Any]]] = {}
    on_topic: set[tuple[str, str]] = set()  # links of the motion topic; the rest are static
    read = [topic]
    for t, rec, msg in msgs:
        if t not in read:
            read.append(t)
        for tr in msg.transforms:
            key = (_frame(tr.header.frame_id), _frame(tr.child_frame_id))
            if t == topic:
                on_topic.add(key)
            r = tr.transform.rotation
            entry = links.setdefault(key, {"stamps": [], "records": [], "values": []})
            entry["stamps"].append(_stamp(tr.header))
            entry["records"].append(rec)
            entry["values"].append(_xyz(tr.transform.translation)
                                  + [float(r.w), float(r.x), float(r.y), float(r.z)])
    static = set(links) - on_topic
    parent_of: dict[str, str] = {}
    for p, c in links:
        if parent_of.setdefault(c, p) != p:
            raise BagError(f"{label}: frame {c!r} has two parents in TF, {parent_of[c]!r} and "
                           f"{p!r}")
    known = sorted(set(parent_of) | set(parent_of.values()))
    for f in frames:
        if f not in known:
            raise BagLookupError(f"{label}: frame {f!r} is not in TF (topic(s) "
                                 f"{', '.join(map(repr, read))}); its frames: {known}")

    def up(f: str) -> list[str]:
        chain = [f]
        while chain[-1] in parent_of and len(chain) <= len(known):
            chain.append(parent_of[chain[-1]])
        return chain

    parent, child = frames
    up_p, up_c = up(parent), up(child)
    common = next((f for f in up_c if f in up_p), None)
    if common is None:
        raise BagError(f"{label}: frames {parent!r} and {child!r} are not connected in TF")
    path = ([(up_p[i + 1], up_p[i], True) for i in range(up_p.index(common))][::-1]
            + [(up_c[i + 1], up_c[i], False) for i in range(up_c.index(common))][::-1])
    path_inv = [(p, c) for p, c, inv in path if inv]
    path_fwd = [(p, c) for p, c, inv in path if not inv]
    moving = [k for k in path_inv + path_fwd if k not in static]
    if not moving:
        raise BagError(f"{label}: the transform from {parent!r} to {child!r} is static (only "
                       f"{STATIC_TF_TOPIC}): no motion to read")
    samples = {k: _Samples(links[k]["stamps"], links[k]["records"], links[k]["values"], label,
                           f"{topic} ({k[0]} -> {k[1]})") for k in moving}
    ref = samples[moving[0]]
    for k in moving[1:]:
        if samples[k].stamps != ref.stamps:
            raise BagError(f"{label}: the TF links {moving[0][0]!r} -> {moving[0][1]!r} and "
                           f"{k[0]!r} -> {k[1]!r} are published at different time stamps; "
                           "read_bag composes a chain only of links published together (as "
                           "robot_state_publisher does) and static links")

    def link(k: tuple[str, str]) -> tuple[FloatArray, FloatArray]:
        v = samples[k].values if k in samples else np.array(links[k]["values"][-1:], dtype=float)
        return v[:, :3], v[:, 3:]

    if len(path) == 1 and not path_inv:  # a direct transform: the recorded numbers
        pos, quat = link(path[0][:2])
    else:
        def down(keys: list[tuple[str, str]]) -> tuple[FloatArray, FloatArray]:
            acc = (np.zeros((1, 3)), np.array([[1.0, 0.0, 0.0, 0.0]]))
            for k in keys:
                acc = _compose(acc, link(k))
            return acc

        pos, quat = _compose(_invert(down(path_inv)), down(path_fwd))
        n = len(ref.stamps)
        pos, quat = np.broadcast_to(pos, (n, 3)), np.broadcast_to(quat, (n, 4))
    ref.values = np.hstack([pos, quat]) if orientation else np.array(pos)
    return ref


# ------------------------------------------------------------------------------------------------
# pauses and quaternion signs
def _segments(t: FloatArray, x: FloatArray, speed: float, duration: float) -> list[tuple[int, int]]:
    """``(lo, hi)`` sample ranges of the motions between pauses (see :func:`tpdmp.io.read_bag`)."""
    v = np.linalg.norm(np.diff(x, axis=0), axis=1) / np.diff(t)
    slow = v < speed
    pauses = []
    i, n = 0, len(slow)
    while i < n:
        if not slow[i]:
            i += 1
            continue
        j = i
        while j < n and slow[j]:
            j += 1
        if t[j] - t[i] >= duration:  # intervals i .. j-1: samples i .. j at rest
            pauses.append((i, j))
        i = j
    bounds = [0] + [b for p in pauses for b in p] + [len(t) - 1]
    segs = [(bounds[k], bounds[k + 1] + 1) for k in range(0, len(bounds), 2)]
    return [(lo, hi) for lo, hi in segs if hi - lo >= 3 and t[hi - 1] - t[lo] >= duration]


def _continuous_quaternions(q: FloatArray) -> FloatArray:
    """``q`` (n, 4) with signs chosen so that consecutive samples have a non-negative dot
    product (q and -q are the same orientation)."""
    s = np.where(np.einsum("ij,ij->i", q[1:], q[:-1]) < 0, -1.0, 1.0)
    return q * np.concatenate([[1.0], np.cumprod(s)])[:, None]


# ------------------------------------------------------------------------------------------------
# task parameters
def _read_task_table(path: Any, keys: list[tuple[str, int]], givens: list[str]) -> FloatArray:
    """The rows of the task table for every demo ``(bag as given, part)``."""
    p = _fspath(path, "task_table")
    label = f"task table {p!r}"
    with open_input(p, "task table", DemoFileError) as fh:
        text = _read_text(fh, label, DemoFileError, "is not a UTF-8 CSV file")
    rows = _csv_records(text, label)
    first = next(rows, None)
    if first is None:
        raise DemoFileError(f"{label} is empty")
    hline, header = first[0], [h.strip() for h in first[1]]
    task_cols = [j for j, h in enumerate(header) if _is_task_column(h)]
    other = [h for j, h in enumerate(header) if j not in task_cols and h not in ("bag", "part")]
    if "bag" not in header or not task_cols or other or len(set(header)) != len(header):
        raise DemoFileError(f"{label}, line {hline} (the header): the columns must be 'bag', "
                            "optionally 'part', and task columns (T, T0, ..., task...), got "
                            f"{header}")
    i_bag, i_part = header.index("bag"), header.index("part") if "part" in header else None

    def names(g: str) -> set[str]:
        n = os.path.normpath(g)
        return {g, n, os.path.basename(n)}

    bag_names = {g: names(g) for g in givens}
    found: dict[tuple[str, int | None], tuple[int, FloatArray]] = {}
    for line, r in rows:
        if len(r) != len(header):
            raise DemoFileError(f"{label}, line {line}: {len(r)} fields, the header has "
                                f"{len(header)}")
        name = r[i_bag].strip()
        which = [g for g in givens if names(name) & bag_names[g]]
        if len(which) > 1:
            raise DemoFileError(f"{label}, line {line}: bag {name!r} matches several bags "
                                f"{which}; name them by their paths")
        part = None
        try:
            if i_part is not None and r[i_part].strip():
                v = _cell(r[i_part], line, "part")
                if v != int(v) or v < 0:
                    raise DemoFileError(f"line {line}: part {r[i_part].strip()!r} is not a demo "
                                        "index 0, 1, ...")
                part = int(v)
            vals = np.array([_cell(r[j], line, header[j]) for j in task_cols])
        except DemoFileError as exc:
            raise DemoFileError(f"{label}, {exc}") from None
        for g in which:
            if (g, part) in found:
                raise DemoFileError(f"{label}, line {line}: a second row for bag {name!r}"
                                    f"{'' if part is None else f' part {part}'} (the first is "
                                    f"line {found[(g, part)][0]})")
            found[(g, part)] = (line, vals)
    out = []
    for g, part in keys:
        hit = found.get((g, part)) or found.get((g, None))
        if hit is None:
            raise BagLookupError(f"{label} has no row for bag {g!r} part {part} (column "
                                 "'bag': its path or name; 'part': the demo's index within "
                                 "the bag)")
        out.append(hit[1])
    return np.array(out)


def _task_from_topic(values: list[tuple[int, list[float]]], end: int, label: str,
                     topic: str) -> list[float]:
    """The last task message recorded at or before the record time ``end``."""
    before = [v for t, v in values if t <= end]
    if not before:
        raise BagError(f"{label}: no message on the task topic {topic!r} recorded before the "
                       "end of the demo")
    return before[-1]


# ------------------------------------------------------------------------------------------------
def read_bags(paths: Any, topic: Any, *, joints: Any = None, frames: Any = None,
              orientation: bool = False, task_params: Any = None, task_table: Any = None,
              task_topic: Any = None, pause_speed: Any = None, pause_duration: Any = 0.5
              ) -> DemoSet:
    """:func:`tpdmp.io.read_bag` (its documentation)."""
    givens = ([_fspath(paths, "paths")] if isinstance(paths, (str, os.PathLike))
              else [_fspath(p, "paths") for p in _list(paths, "paths")])
    if not givens:
        raise ValueError("paths must name at least one bag")
    if not isinstance(topic, str) or not topic.strip():
        raise ValueError(f"topic must be a topic name such as '/joint_states', got {topic!r}")
    joints = None if joints is None else _names(joints, "joints")
    frames = None if frames is None else [_frame(f) for f in _names(frames, "frames", 2)]
    if not isinstance(orientation, (bool, np.bool_)):
        raise ValueError(f"orientation must be True or False, got {orientation!r}")
    speed = None if pause_speed is None else _positive(pause_speed, "pause_speed")
    duration = _positive(pause_duration, "pause_duration")
    sources = [n for n, v in (("task_params", task_params), ("task_table", task_table),
                              ("task_topic", task_topic)) if v is not None]
    if len(sources) > 1:
        raise ValueError(f"give the task parameters one way, got {' and '.join(sources)}")
    if task_topic is not None and (not isinstance(task_topic, str) or not task_topic.strip()):
        raise ValueError(f"task_topic must be a topic name, got {task_topic!r}")
    _rosbags()  # the ImportError before any file is looked at
    labels = [repr(g) for g in givens]
    bag_paths = [_bag_path(lb, g) for lb, g in zip(labels, givens, strict=True)]

    demos: list[FloatArray] = []
    times: list[FloatArray] = []
    keys: list[tuple[str, int]] = []
    tasks: list[list[float]] = []
    dof_names: list[str] | None = None
    for label, given, path in zip(labels, givens, bag_paths, strict=True):
        with _open(label, path) as reader:
            kind = _topic_type(reader, label, topic, MOTION_TYPES, "topic")
            if joints is not None and kind != JOINT_STATE:
                raise ValueError(f"joints applies to {JOINT_STATE} topics; {topic!r} of {label} "
                                 f"is {kind}")
            if (frames is not None) != (kind == TF_MESSAGE):
                need = "are needed for" if frames is None else "apply only to"
                raise ValueError(f"frames (parent, child) {need} {TF_MESSAGE} topics; {topic!r} "
                                 f"of {label} is {kind}")
            if orientation and kind == JOINT_STATE:
                raise ValueError(f"orientation applies to poses and transforms; {topic!r} of "
                                 f"{label} is {kind}")
            wanted = [topic]
            if kind == TF_MESSAGE and topic != STATIC_TF_TOPIC and any(
                    c.topic == STATIC_TF_TOPIC and c.msgtype == TF_MESSAGE
                    for c in reader.connections):
                wanted.append(STATIC_TF_TOPIC)
            task_values: list[tuple[int, list[float]]] = []
            if task_topic is not None:
                task_kind = _topic_type(reader, label, task_topic, list(TASK_TYPES),
                                        "task topic")
                task_values = [(rec, TASK_TYPES[task_kind](m)) for _, rec, m
                               in _messages(reader, label, [task_topic])]
            msgs = _messages(reader, label, wanted)
            names = POSITION_NAMES + (ORIENTATION_NAMES if orientation else [])
            if kind == JOINT_STATE:
                names, s = _joint_states(msgs, joints, label, topic)
            elif kind == POSE_STAMPED:
                s = _poses(msgs, orientation, label, topic)
            else:
                assert frames is not None
                s = _tf(msgs, frames, orientation, label, topic)
        if dof_names is None:
            dof_names = names
        elif names != dof_names:
            raise BagError(f"{label}: the columns {names} differ from the first bag's "
                           f"{dof_names}")
        if orientation:
            s.values[:, 3:] = _continuous_quaternions(s.values[:, 3:])
        t_all = s.seconds(0, len(s.stamps))
        segs = ([(0, len(s.stamps))] if speed is None
                else _segments(t_all, s.values[:, :len(names) - 4 * orientation], speed,
                               duration))
        if not segs:
            raise BagError(f"{label}: no motion between pauses (speed below {speed} for "
                           f"{duration} s) on topic {topic!r}")
        for part, (lo, hi) in enumerate(segs):
            demos.append(s.values[lo:hi])
            times.append(s.seconds(lo, hi))
            keys.append((given, part))
            if task_topic is not None:
                tasks.append(_task_from_topic(task_values, int(s.records[lo:hi].max()), label,
                                              task_topic))
    assert dof_names is not None
    if orientation:  # every demo's first orientation in the hemisphere of the first one's
        ref = demos[0][0, 3:] if demos[0][0, 3] >= 0 else -demos[0][0, 3:]
        for d in demos:
            if d[0, 3:] @ ref < 0:
                d[:, 3:] *= -1.0
    tp: Any = None
    if task_params is not None:
        tp = as_finite_array(task_params, "task_params", ndim=(1, 2))
        tp = tp[:, None] if tp.ndim == 1 else tp
        if tp.shape[0] != len(demos):
            raise ValueError(f"task_params must have one row per demo ({len(demos)} demos: "
                             f"{_parts(keys)}), got shape {tp.shape}")
    elif task_table is not None:
        tp = _read_task_table(task_table, keys, givens)
    elif task_topic is not None:
        if len({len(v) for v in tasks}) != 1:
            raise BagError(f"the task topic {task_topic!r} gives {sorted({len(v) for v in tasks})} "
                           "values in different demos")
        tp = np.array(tasks)
    try:
        return _validated(DemoSet(demos, tp, times, None, dof_names))
    except ValueError as exc:
        raise BagError(f"bags {', '.join(labels)} (topic {topic!r}): {exc}") from None


def _list(value: Any, name: str) -> list[Any]:
    if not isinstance(value, Sequence):
        raise ValueError(f"{name} must be a path or a list of paths, got {type(value).__name__}")
    return list(value)


def _parts(keys: list[tuple[str, int]]) -> str:
    counts: dict[str, int] = {}
    for g, _ in keys:
        counts[g] = counts.get(g, 0) + 1
    return ", ".join(f"{n} from {g!r}" for g, n in counts.items())
