"""Demonstrations from ROS bags (issue 19 item 3): ``tpdmp.io.read_bag`` and ``tpdmp demos
import``. Real bags are written with rosbags' own writers in the three formats (ROS 1, ROS 2 with
sqlite3 and with MCAP storage) and read back."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys

import numpy as np
import pytest

import tpdmp
from tpdmp.io import BagError, BagLookupError, DemoFileError, read_bag, read_demos, write_demos

needs_rosbags = pytest.mark.skipif(
    importlib.util.find_spec("rosbags") is None,
    reason="rosbags is not installed (the optional extra: pip install 'tpdmp[bags]')")

FORMATS = ("ros1", "sqlite3", "mcap")
JS, POSE, TF = "sensor_msgs/msg/JointState", "geometry_msgs/msg/PoseStamped", "tf2_msgs/msg/TFMessage"
EPOCH = 1_700_000_000 * 10**9  # header stamps of a real recording: ns since 1970
TASKS = (0.10, 0.15, 0.22)


# -- writing bags with rosbags ---------------------------------------------------------------------
def _store(fmt):
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC if fmt == "ros1" else Stores.ROS2_HUMBLE)
    if TF not in ts.types:  # rosbags' ROS 1 store has no tf2_msgs: its one-line definition
        ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", TF))
    return ts


def write_bag(path, fmt, records):
    """Write ``records`` [(topic, msgtype, record time ns, build(typestore) -> message)] in the
    order given into a bag of format ``fmt``; returns the path to give read_bag."""
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2

    ts = _store(fmt)
    path = str(path) + (".bag" if fmt == "ros1" else "")
    writer = (Writer1(path) if fmt == "ros1" else Writer2(
        path, version=9,
        storage_plugin=StoragePlugin.SQLITE3 if fmt == "sqlite3" else StoragePlugin.MCAP))
    with writer as w:
        conns = {}
        for topic, msgtype, rec, build in records:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
            msg = build(ts)
            raw = (ts.serialize_ros1(msg, msgtype) if fmt == "ros1"
                   else ts.serialize_cdr(msg, msgtype))
            w.write(conns[topic], rec, raw)
    return path


def header(ts, stamp, frame=""):
    H, Time = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    kw = {"seq": 0} if "seq" in H.__dataclass_fields__ else {}  # ROS 1 headers have a seq
    return H(stamp=Time(sec=stamp // 10**9, nanosec=stamp % 10**9), frame_id=frame, **kw)


def joint_state(stamp, names, pos):
    def build(ts):
        return ts.types[JS](header=header(ts, stamp), name=list(names),
                            position=np.array(pos, dtype=float), velocity=np.zeros(0),
                            effort=np.zeros(0))
    return build


def pose(stamp, p, q=(1.0, 0.0, 0.0, 0.0)):
    def build(ts):
        g = ts.types
        return g[POSE](header=header(ts, stamp, "world"), pose=g["geometry_msgs/msg/Pose"](
            position=g["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=p[2]),
            orientation=g["geometry_msgs/msg/Quaternion"](w=q[0], x=q[1], y=q[2], z=q[3])))
    return build


def tf(links):
    """links: [(stamp, parent, child, translation, quaternion wxyz)]"""
    def build(ts):
        g = ts.types
        trs = [g["geometry_msgs/msg/TransformStamped"](
            header=header(ts, s, parent), child_frame_id=child,
            transform=g["geometry_msgs/msg/Transform"](
                translation=g["geometry_msgs/msg/Vector3"](x=t[0], y=t[1], z=t[2]),
                rotation=g["geometry_msgs/msg/Quaternion"](w=q[0], x=q[1], y=q[2], z=q[3])))
            for s, parent, child, t, q in links]
        return g[TF](transforms=trs)
    return build


def float64(v):
    return lambda ts: ts.types["std_msgs/msg/Float64"](data=v)


def string(v):
    return lambda ts: ts.types["std_msgs/msg/String"](data=v)


# -- the demonstrations ----------------------------------------------------------------------------
def demo_samples(o, T):
    """Demo ``o``: integer header stamps (ns; irregular steps of 9-11 ms), record times (the
    stamps plus a latency of 1-18 ms, so that record order differs from stamp order), and the
    positions of three joints (a minimum-jerk reach whose lift scales with T)."""
    rng = np.random.default_rng(o)
    n = 40 + 7 * o
    steps = rng.integers(9_000_000, 11_000_001, n - 1)
    stamps = EPOCH + 10**9 * o + np.concatenate([[0], np.cumsum(steps)])
    records = stamps + rng.integers(1_000_000, 18_000_001, n)
    u = np.linspace(0.0, 1.0, n)
    m = 10 * u**3 - 15 * u**4 + 6 * u**5
    q = np.stack([0.8 * m, T * np.sin(np.pi * m), 0.3 - 0.1 * m], axis=1)  # shoulder, elbow, wrist
    return [int(s) for s in stamps], [int(r) for r in records], q


def seconds(stamps):
    """The documented time base: seconds since the first header stamp."""
    return np.array([(s - stamps[0]) / 1e9 for s in stamps])


def joint_bags(tmp_path, fmt, extra=()):
    """Three bags of /joint_states (joints in the order shoulder, elbow, wrist), messages in
    record-time order; returns the bag paths and the expected demos of (elbow, shoulder)."""
    paths, demos, times = [], [], []
    for o, T in enumerate(TASKS):
        stamps, records, q = demo_samples(o, T)
        recs = [("/joint_states", JS, r, joint_state(s, ["shoulder", "elbow", "wrist"], row))
                for s, r, row in zip(stamps, records, q, strict=True)]
        recs += [(topic, kind, records[0], build) for topic, kind, build in extra]
        recs.sort(key=lambda x: x[2])
        paths.append(write_bag(tmp_path / f"demo{o}", fmt, recs))
        demos.append(q[:, [1, 0]])
        times.append(seconds(stamps))
    return paths, demos, times


def same(a, b):
    """Bit for bit (same dtype, shape and bytes)."""
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


FAST = {"betas": [0.5, 1.0]}  # two temperatures: the reader, not the method, is tested


def model_digest(ds, path):
    from tpdmp import TPDMP

    TPDMP(**FAST).fit(ds.demos, ds.task_params, times=ds.times).save(path)
    with np.load(path) as z:
        return str(z["__digest__"])


@pytest.fixture(scope="module")
def csv_model(tmp_path_factory):
    """The CSV path: the expected demos written as a demo file and fitted."""
    d = tmp_path_factory.mktemp("csv")
    demos, times = [], []
    for o, T in enumerate(TASKS):
        stamps, _, q = demo_samples(o, T)
        demos.append(q[:, [1, 0]])
        times.append(seconds(stamps))
    write_demos(d / "demos.csv", demos, np.array(TASKS)[:, None], times=times,
                dof_names=["elbow", "shoulder"])
    ds = read_demos(d / "demos.csv")
    return d / "demos.csv", model_digest(ds, d / "model.npz")


# -- round trips -----------------------------------------------------------------------------------
@needs_rosbags
@pytest.mark.parametrize("fmt", FORMATS)
def test_joint_states_round_trip_equals_the_csv_path_bit_for_bit(tmp_path, fmt, csv_model):
    """Header stamps (not record times), the joints chosen by name in the order given, and the
    same model as from the equivalent CSV file (the digest covers every saved array)."""
    paths, demos, times = joint_bags(tmp_path, fmt)
    ds = read_bag(paths, "/joint_states", joints=["elbow", "shoulder"],
                  task_params=[[T] for T in TASKS])
    assert ds.dof_names == ["elbow", "shoulder"] and ds.goals is None
    for got, want in zip(ds.demos, demos, strict=True):
        assert same(got, want)
    for got, want in zip(ds.times, times, strict=True):
        assert same(got, want)
    ref = read_demos(csv_model[0])
    assert all(same(a, b) for a, b in zip(ds.demos, ref.demos, strict=True))
    assert all(same(a, b) for a, b in zip(ds.times, ref.times, strict=True))
    assert same(ds.task_params, ref.task_params) and ds.dof_names == ref.dof_names
    assert model_digest(ds, tmp_path / "m.npz") == csv_model[1]


@needs_rosbags
@pytest.mark.parametrize("fmt", FORMATS)
def test_cli_import_writes_the_csv_that_write_demos_writes(tmp_path, fmt, csv_model):
    pytest.importorskip("click")
    from click.testing import CliRunner

    from tpdmp.cli import build_cli

    paths, _, _ = joint_bags(tmp_path, fmt)
    out = tmp_path / "imported.csv"
    r = CliRunner().invoke(build_cli(), ["demos", "import", *paths, "--topic", "/joint_states",
                                         "--joints", "elbow,shoulder", "--task", "0.10",
                                         "--task", "0.15", "--task", "0.22", "-o", str(out)])
    assert r.exit_code == 0, r.output
    assert "3 demos from 3 bag(s)" in r.output
    assert out.read_bytes() == csv_model[0].read_bytes()


@needs_rosbags
@pytest.mark.parametrize("fmt", FORMATS)
def test_default_joints_are_the_first_message_s_and_storage_files_name_their_bag(tmp_path, fmt):
    paths, _, _ = joint_bags(tmp_path, fmt)
    if fmt != "ros1":  # the .db3 / .mcap file inside a bag directory stands for the bag
        paths[0] = next(os.path.join(paths[0], f) for f in os.listdir(paths[0])
                        if f.endswith((".db3", ".mcap")))
    ds = read_bag(paths, "/joint_states")
    assert ds.dof_names == ["shoulder", "elbow", "wrist"] and ds.task_params is None
    for o, T in enumerate(TASKS):
        assert same(ds.demos[o], demo_samples(o, T)[2])


@needs_rosbags
@pytest.mark.parametrize("fmt", FORMATS)
def test_poses_with_orientation_columns_made_sign_continuous(tmp_path, fmt):
    """PoseStamped: x, y, z exactly; the quaternion as 4 plain columns, some samples recorded as
    -q: they come out as the continuous q (negation is exact), the second demo (recorded as -q
    throughout) in the first one's hemisphere."""
    rng = np.random.default_rng(7)
    paths, want = [], []
    for o in range(2):
        n = 30
        stamps = [EPOCH + o * 10**9 + 10_000_000 * i for i in range(n)]
        p = np.cumsum(rng.normal(0, 0.01, (n, 3)), axis=0) + [0.5, 0.0, 0.3 + 0.1 * o]
        a = np.linspace(0.0, 1.2 + 0.3 * o, n)  # rotation about a fixed axis
        axis = np.array([1.0, 2.0, 2.0]) / 3.0
        q = np.column_stack([np.cos(a / 2), np.sin(a / 2)[:, None] * axis])  # qw > 0
        signs = rng.choice([-1.0, 1.0], n) * (-1.0 if o == 1 else 1.0)
        signs[0] = -1.0 if o == 1 else 1.0
        recs = [("/ee_pose", POSE, s, pose(s, p[i], tuple(signs[i] * q[i])))
                for i, s in enumerate(stamps)]
        paths.append(write_bag(tmp_path / f"pose{o}", fmt, recs))
        want.append(np.hstack([p, q]))
    ds = read_bag(paths, "/ee_pose", orientation=True, task_params=[0.0, 1.0])
    assert ds.dof_names == ["x", "y", "z", "qw", "qx", "qy", "qz"]
    for got, w in zip(ds.demos, want, strict=True):
        assert same(got, w)
    ds = read_bag(paths, "/ee_pose")
    assert ds.dof_names == ["x", "y", "z"] and same(ds.demos[1], want[1][:, :3])


def _rot(q, v):
    """Reference rotation through scipy (scalar-last quaternions), not tpdmp's formula."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_quat(np.roll(q, -1, axis=-1)).apply(v)


def _quat_mul(a, b):
    from scipy.spatial.transform import Rotation

    r = Rotation.from_quat(np.roll(a, -1, axis=-1)) * Rotation.from_quat(np.roll(b, -1, axis=-1))
    return np.roll(r.as_quat(), 1, axis=-1)


def tf_bag(tmp_path, fmt, name, shift=0, same_stamps=True):
    """world -> base (static, /tf_static), base -> link (moving) -> ee (moving), world -> cam
    (static); returns the bag and the moving links' values."""
    n = 25
    stamps = [EPOCH + shift + 20_000_000 * i for i in range(n)]
    a = np.linspace(0.0, 1.5, n)
    q_link = np.column_stack([np.cos(a / 2), np.zeros(n), np.zeros(n), np.sin(a / 2)])
    t_link = np.column_stack([0.3 * np.ones(n), 0.1 * a, np.zeros(n)])
    q_ee = np.column_stack([np.cos(a / 4), np.sin(a / 4), np.zeros(n), np.zeros(n)])
    t_ee = np.column_stack([np.zeros(n), 0.05 * np.ones(n), 0.4 - 0.1 * a])
    s_base = ([0.1, -0.2, 0.75], [np.cos(0.3), 0.0, 0.0, np.sin(0.3)])
    s_cam = ([1.0, 0.0, 1.5], [0.5, 0.5, -0.5, 0.5])
    recs = [("/tf_static", TF, EPOCH, tf([(EPOCH, "world", "base", *s_base),
                                          (EPOCH, "/world", "cam", *s_cam)]))]
    for i, s in enumerate(stamps):
        s2 = s if same_stamps else s + 1_000_000
        recs.append(("/tf", TF, s + 2_000_000, tf([(s, "base", "link", t_link[i], q_link[i]),
                                                   (s2, "link", "ee", t_ee[i], q_ee[i])])))
    return write_bag(tmp_path / name, fmt, recs), s_base, s_cam, (t_link, q_link), (t_ee, q_ee)


@needs_rosbags
@pytest.mark.parametrize("fmt", FORMATS)
def test_tf_direct_transform_is_the_recorded_numbers_and_chains_are_composed(tmp_path, fmt):
    """A link published directly gives the recorded numbers; world -> ee composes the static
    world -> base with the moving base -> link -> ee; cam -> ee goes up to world and down."""
    bags = [tf_bag(tmp_path, fmt, f"tf{o}", shift=o * 10**9) for o in range(2)]
    paths = [b[0] for b in bags]
    _, s_base, s_cam, (t_link, q_link), (t_ee, q_ee) = bags[0]
    ds = read_bag(paths, "/tf", frames=["base", "link"], orientation=True, task_params=[0, 1])
    assert same(ds.demos[0], np.hstack([t_link, q_link]))
    assert same(ds.times[0], np.arange(25) * 20_000_000 / 1e9)  # the transforms' own stamps
    # reference composition with scipy: t = t1 + R1 (t2 + R2 t3), q = q1 q2 q3
    tb, qb = np.array(s_base[0]), np.array(s_base[1])
    t_we = tb + _rot(qb, t_link + _rot(q_link, t_ee))
    q_we = _quat_mul(np.broadcast_to(qb, q_link.shape), _quat_mul(q_link, q_ee))
    q_we *= np.sign(q_we[:, :1])  # sign continuous here (qw stays > 0 along this motion)
    ds = read_bag(paths, "/tf", frames=["world", "ee"], orientation=True, task_params=[0, 1])
    # each output is a sum of at most ~20 products of numbers of magnitude <= 1.5 (unit
    # quaternions, translations < 1.5 m): rounding error below 20 * 1.5 * 2 * eps ~ 1.4e-14
    np.testing.assert_allclose(ds.demos[0][:, :3], t_we, rtol=0, atol=2e-14)
    np.testing.assert_allclose(ds.demos[0][:, 3:], q_we, rtol=0, atol=2e-14)
    # cam -> ee: inverse of world -> cam, then world -> ee
    tc, qc = np.array(s_cam[0]), np.array(s_cam[1])
    qc_inv = qc * [1, -1, -1, -1]
    t_ce = _rot(qc_inv, t_we - tc)
    ds = read_bag(paths, "/tf", frames=["cam", "ee"], task_params=[0, 1])
    assert ds.dof_names == ["x", "y", "z"]
    np.testing.assert_allclose(ds.demos[0], t_ce, rtol=0, atol=2e-14)


@needs_rosbags
def test_tf_chain_of_links_at_different_stamps_is_refused(tmp_path):
    path = tf_bag(tmp_path, "mcap", "tf", same_stamps=False)[0]
    with pytest.raises(BagError, match=r"'base' -> 'link' and 'link' -> 'ee' are published at "
                                       "different time stamps"):
        read_bag([path, path], "/tf", frames=["world", "ee"])
    with pytest.raises(BagError, match="static"):
        read_bag([path, path], "/tf", frames=["world", "base"])


# -- pauses and task parameters --------------------------------------------------------------------
def paused_motion():
    """100 Hz samples of 2 DOFs: rest 0.6 s, three reaches separated by rests of 1 s (a 0.03 s
    jitter in the middle of the second rest), rest 0.6 s. Returns the positions, the expected
    (lo, hi) sample ranges of the reaches and (sample index, height) of a target published in
    the rest before each reach."""
    x, ranges, targets = [np.zeros(2)], [], []

    def rest(k):
        x.extend([x[-1].copy() for _ in range(k)])

    rest(60)
    for k, h in enumerate((0.2, 0.35, 0.5)):
        targets.append((len(x) - 5, h))
        lo = len(x) - 1
        u = np.linspace(0, 1, 81)[1:]
        m = 10 * u**3 - 15 * u**4 + 6 * u**5
        start = x[-1].copy()
        x.extend(start + np.outer(m, [0.3 * (-1) ** k, h - start[1]]))
        ranges.append((lo, len(x)))  # its last sample (m = 1) is the first one at rest
        if k == 1:
            rest(55)  # 0.55 s at rest, 0.03 s of jitter, 0.5 s at rest
            x.extend([x[-1] + [0.002, 0.0], x[-1] + [0.004, 0.0], x[-1] + [0.0, 0.0]])
            rest(50)
        else:
            rest(100)
    rest(60 - 100)
    return np.array(x), ranges, targets


def paused_bag(tmp_path, fmt, name="paused", tf_topic=False):
    """The motion of :func:`paused_motion` on /joint_states (joints a, b), or on /tf as the
    position (x, y, 0.3) of tool0 in world, and a Float64 on /target before each reach (record
    time in the rest)."""
    x, ranges, targets = paused_motion()
    dt = 10_000_000
    if tf_topic:
        q0 = (1.0, 0.0, 0.0, 0.0)
        recs = [("/tf", TF, EPOCH + i * dt + 3_000_000,
                 tf([(EPOCH + i * dt, "world", "tool0", (*x[i], 0.3), q0)]))
                for i in range(len(x))]
    else:
        recs = [("/joint_states", JS, EPOCH + i * dt + 3_000_000,
                 joint_state(EPOCH + i * dt, ["a", "b"], x[i])) for i in range(len(x))]
    recs += [("/target", "std_msgs/msg/Float64", EPOCH + i * dt + 4_000_000, float64(h))
             for i, h in targets]
    recs.sort(key=lambda r: r[2])
    return write_bag(tmp_path / name, fmt, recs), x, ranges


@needs_rosbags
@pytest.mark.parametrize("fmt", FORMATS)
def test_split_at_pauses_with_task_parameters_from_a_topic(tmp_path, fmt):
    """Speed below 1e-4 for 0.5 s is a pause (the reaches are faster from their first step on,
    5.8e-4): three demos, each from the last rest sample before to the first rest sample after
    its reach; the jitter (0.03 s of motion) and the leading and trailing rest are dropped;
    each demo's task is the /target published before it."""
    path, x, ranges = paused_bag(tmp_path, fmt)
    ds = read_bag(path, "/joint_states", pause_speed=1e-4, pause_duration=0.5,
                  task_topic="/target")
    assert len(ds.demos) == 3
    for d, t, (lo, hi) in zip(ds.demos, ds.times, ranges, strict=True):
        assert same(d, x[lo:hi])
        assert same(t, np.arange(hi - lo) * 10_000_000 / 1e9)  # (ns since the first) / 1e9
        assert same(d[0], x[lo - 1]) and same(d[-1], x[hi])  # starts and ends at rest
    assert same(ds.task_params, np.array([[0.2], [0.35], [0.5]]))
    one = read_bag([path, path], "/joint_states", task_params=[0, 1])
    assert len(one.demos) == 2 and same(one.demos[0], x)  # without pause_speed: the whole bag


@needs_rosbags
def test_task_table_by_bag_name_and_part(tmp_path):
    path, x, ranges = paused_bag(tmp_path, "sqlite3")
    table = tmp_path / "tasks.csv"
    table.write_text("bag,part,T0,T1\nother_bag,,9,9\npaused,2,0.5,3\npaused,0,0.2,1\n"
                     f"{path},1,0.35,2\n")
    ds = read_bag(path, "/joint_states", pause_speed=1e-4, task_table=table)
    assert same(ds.task_params, np.array([[0.2, 1], [0.35, 2], [0.5, 3]]))
    table.write_text("bag,part,T\npaused,0,0.2\npaused,2,0.5\n")
    with pytest.raises(BagLookupError, match="no row for bag .*paused.* part 1"):
        read_bag(path, "/joint_states", pause_speed=1e-4, task_table=table)
    table.write_text("bag,T\npaused,0.2\n")  # a row without part: every demo of the bag
    with pytest.raises(BagError, match=r"every demo is at the same task value"):
        read_bag(path, "/joint_states", pause_speed=1e-4, task_table=table)
    with pytest.raises(ValueError, match="task_params and task_table"):
        read_bag(path, "/joint_states", task_params=[1, 2, 3], task_table=table)


# -- named errors, nothing written -----------------------------------------------------------------
@needs_rosbags
@pytest.mark.parametrize("fmt", FORMATS)
def test_named_errors(tmp_path, fmt):
    extra = [("/cmd", "std_msgs/msg/String", string("go"))]
    paths, _, _ = joint_bags(tmp_path, fmt, extra)
    with pytest.raises(BagLookupError, match=r"no topic '/nope'; its topics: /cmd "
                                             r"\(std_msgs/msg/String\), /joint_states") as e:
        read_bag(paths, "/nope")
    assert isinstance(e.value, KeyError) and isinstance(e.value, ValueError)
    with pytest.raises(BagError, match=r"topic '/cmd' of .* has message type "
                                       r"std_msgs/msg/String; read_bag reads sensor_msgs"):
        read_bag(paths, "/cmd")
    with pytest.raises(BagLookupError, match=r"joint\(s\) \['knee'\] not in a JointState "
                                             r"message that has \['shoulder', 'elbow', 'wrist'\]"):
        read_bag(paths, "/joint_states", joints=["elbow", "knee"])
    with pytest.raises(BagLookupError, match=r"no JointState message has the joint\(s\) "
                                             r"\['knee'\]"):
        read_bag(paths, "/joint_states", joints=["knee"])
    with pytest.raises(BagLookupError, match="has no topic '/goal'"):
        read_bag(paths, "/joint_states", task_topic="/goal")
    with pytest.raises(ValueError, match=r"frames \(parent, child\) apply only to tf2_msgs"):
        read_bag(paths, "/joint_states", frames=["a", "b"])
    tf_path = tf_bag(tmp_path, fmt, "tf")[0]
    with pytest.raises(BagLookupError, match=r"frame 'gripper' is not in TF \(topic\(s\) '/tf', "
                                             r"'/tf_static'\); its frames: \['base', 'cam', "
                                             r"'ee', 'link', 'world'\]"):
        read_bag([tf_path, tf_path], "/tf", frames=["world", "gripper"])
    with pytest.raises(ValueError, match="frames .* are needed"):
        read_bag([tf_path, tf_path], "/tf")


@needs_rosbags
@pytest.mark.parametrize("fmt", ("ros1", "mcap"))
def test_task_topics_of_points_and_arrays_and_other_publishers_skipped(tmp_path, fmt):
    """Task parameters from a PointStamped or a Float64MultiArray topic (the last message before
    the demo ends; earlier ones are superseded); JointState messages of another publisher (other
    joints) or without positions on the same topic are skipped."""
    g = {"point": "geometry_msgs/msg/PointStamped", "array": "std_msgs/msg/Float64MultiArray"}

    def point(v):
        return lambda ts: ts.types[g["point"]](header=header(ts, EPOCH), point=ts.types[
            "geometry_msgs/msg/Point"](x=v[0], y=v[1], z=v[2]))

    def array(v):
        def build(ts):
            t = ts.types
            layout = t["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
            return t[g["array"]](layout=layout, data=np.array(v, dtype=float))
        return build

    paths, want = [], []
    for o, T in enumerate(TASKS):
        stamps, records, q = demo_samples(o, T)
        recs = [("/joint_states", JS, r, joint_state(s, ["shoulder", "elbow", "wrist"], row))
                for s, r, row in zip(stamps, records, q, strict=True)]
        recs += [("/joint_states", JS, r + 1, joint_state(s + 1, ["finger"], [0.01]))
                 for s, r in zip(stamps[::5], records[::5], strict=True)]
        recs += [("/joint_states", JS, records[3] + 2, joint_state(stamps[3] + 2, ["shoulder"],
                                                                    []))]
        recs += [("/goal", g["point"], records[0] - 5, point([9.0, 9.0, 9.0])),
                 ("/goal", g["point"], records[1], point([T, 2 * T, 0.5 + T])),
                 ("/goal", g["point"], max(records) + 1, point([7.0, 7.0, 7.0])),  # after the end
                 ("/shape", g["array"], records[0], array([T, -T]))]
        recs.sort(key=lambda x: x[2])
        paths.append(write_bag(tmp_path / f"d{o}", fmt, recs))
        want.append(q)
    ds = read_bag(paths, "/joint_states", task_topic="/goal")
    assert ds.dof_names == ["shoulder", "elbow", "wrist"]
    assert all(same(d, w) for d, w in zip(ds.demos, want, strict=True))
    assert same(ds.task_params, np.array([[T, 2 * T, 0.5 + T] for T in TASKS]))
    ds = read_bag(paths, "/joint_states", task_topic="/shape", joints=["wrist"])
    assert same(ds.task_params, np.array([[T, -T] for T in TASKS]))
    assert same(ds.demos[1], want[1][:, 2:])


def test_argument_errors_name_the_argument(tmp_path):
    for kw, name in (({"topic": ""}, "topic"), ({"joints": "a,b"}, "joints"),
                     ({"joints": ["a", "a"]}, "joints"), ({"frames": ["a"]}, "frames"),
                     ({"pause_speed": -1.0}, "pause_speed"), ({"pause_duration": 0}, "pause_duration"),
                     ({"orientation": 1}, "orientation")):
        with pytest.raises(ValueError, match=name):
            read_bag(tmp_path / "x.bag", **{"topic": "/t", **kw})
    with pytest.raises(ValueError, match="paths"):
        read_bag([], "/t")


@needs_rosbags
def test_not_a_bag_and_too_large(tmp_path, monkeypatch):
    (tmp_path / "notes.txt").write_text("x")
    (tmp_path / "broken.bag").write_bytes(b"#ROSBAG V2.0\nthis is not a bag")
    (tmp_path / "dir").mkdir()
    for name, match in (("missing.bag", "does not exist"), ("notes.txt", "not a ROS bag"),
                        ("broken.bag", "not a readable ROS bag"),
                        ("dir", "without metadata.yaml")):
        with pytest.raises(BagError, match=match):
            read_bag([tmp_path / name, tmp_path / name], "/t")
    paths, _, _ = joint_bags(tmp_path, "ros1")
    import tpdmp.io._bags

    monkeypatch.setattr(tpdmp.io._bags, "MAX_FILE_BYTES", 1000)
    with pytest.raises(BagError, match="more than the limit of 1000"):
        read_bag(paths, "/joint_states")


@needs_rosbags
def test_cli_import_error_leaves_no_file(tmp_path):
    pytest.importorskip("click")
    from click.testing import CliRunner

    from tpdmp.cli import build_cli

    paths, _, _ = joint_bags(tmp_path, "mcap")
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    out = out_dir / "demos.csv"
    for args, msg in ((["--topic", "/nope"], "no topic '/nope'"),
                      (["--topic", "/joint_states", "--joints", "knee"], "'knee'"),
                      (["--topic", "/joint_states", "--task", "1", "--task", "2"],
                       "one row per demo (3 demos")):
        r = CliRunner().invoke(build_cli(), ["demos", "import", *paths, *args, "-o", str(out)])
        assert r.exit_code == 1 and msg in r.output, r.output
        assert os.listdir(out_dir) == []
    out.write_text("keep")
    r = CliRunner().invoke(build_cli(), ["demos", "import", *paths, "--topic", "/joint_states",
                                         "-o", str(out)])
    assert r.exit_code == 1 and "exists" in r.output and out.read_text() == "keep"


def test_core_imports_without_rosbags_and_read_bag_names_the_extra(tmp_path):
    code = ("import sys; sys.modules['rosbags'] = None\n"
            "import tpdmp, tpdmp.io, tpdmp.cli\n"
            "try:\n"
            f"    tpdmp.io.read_bag({str(tmp_path / 'x.bag')!r}, '/joint_states')\n"
            "except ImportError as exc:\n"
            "    print(exc)\n")
    env = {**os.environ, "PYTHONPATH": os.path.dirname(os.path.dirname(tpdmp.__file__))}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                       check=True)
    assert "pip install 'tpdmp[bags]'" in r.stdout


def test_bag_errors_are_demo_file_errors():
    assert issubclass(BagLookupError, BagError) and issubclass(BagError, DemoFileError)
    assert str(BagLookupError("no topic '/x'")) == "no topic '/x'"  # not quoted like KeyError


@needs_rosbags
def test_readme_bag_commands_and_snippet_run(tmp_path, monkeypatch):
    """The README's two `tpdmp demos import` commands and its Python snippet, on bags named as
    there: three ROS 1 bags of /joint_states (j1, j2, j3 and a fourth joint) and a ROS 2
    session with pauses on /tf and the targets on /target."""
    pytest.importorskip("click")
    import re
    import shlex
    from pathlib import Path

    from click.testing import CliRunner

    from tpdmp.cli import build_cli

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    section = readme.split("**Or import them from ROS bags**", 1)[1].split("**2. Fit", 1)[0]
    bash = re.search(r"```bash\n(.*?)```", section, re.S).group(1)
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    monkeypatch.chdir(tmp_path)
    for o, T in enumerate(TASKS):
        stamps, records, q = demo_samples(o, T)
        write_bag(tmp_path / f"run{o + 1}", "ros1", [
            ("/joint_states", JS, r, joint_state(s, ["j1", "j2", "j3", "j4"], [*row, 0.0]))
            for s, r, row in zip(stamps, records, q, strict=True)])
    paused_bag(tmp_path, "sqlite3", name="session", tf_topic=True)
    commands = [shlex.split(c, comments=True) for c in bash.replace("\\\n", " ").splitlines()]
    assert len(commands) == 2
    for cmd in commands:
        assert cmd[:3] == ["tpdmp", "demos", "import"]
        r = CliRunner().invoke(build_cli(), cmd[1:])
        assert r.exit_code == 0, r.output
    ds = read_demos("demos.csv")
    assert ds.dof_names == ["j1", "j2", "j3"] and same(ds.demos[2], demo_samples(2, 0.22)[2])
    session = read_demos("session.csv")
    x, ranges, _ = paused_motion()
    assert len(session.demos) == 3 and session.dof_names == ["x", "y", "z"]
    assert same(session.task_params, np.array([[0.2], [0.35], [0.5]]))
    for d, (lo, hi) in zip(session.demos, ranges, strict=True):
        # at 0.005 m/s the slow first and last steps of a reach count as rest: a slice of it
        a = lo + int(np.flatnonzero(np.all(x[lo:hi] == d[0, :2], axis=1))[-1])
        assert same(d[:, :2], x[a:a + len(d)]) and a + len(d) <= hi
        assert len(d) > 0.8 * (hi - lo)
    ns: dict = {}
    exec(compile(code, "README.md ROS bags", "exec"), ns)  # noqa: S102 - our own README
    assert same(ns["ds"].demos[0], ds.demos[0]) and ns["model"].n_demos_ == 3
