"""Helpers for test_bags.py: synthetic examples, and bags written without grasp_ik_ros.bags.

The message builders here follow the bag convention as documented in grasp_ik_ros/bags/reader.py, written
independently of the module's own encoder, so the tests check the documented format and not only
that the writer and the reader agree with each other.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.example import Example, ExampleSource

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types
NS = 10**9
PLUGINS = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
SUFFIX = {'mcap': '.mcap', 'sqlite3': '.db3'}

CONTACTS = '/grasp_examples/contacts'
CONTOUR = '/grasp_examples/contour'
JOINTS = '/grasp_examples/joint_states'
ASSIGNMENT = '/grasp_examples/assignment'
INFO = '/grasp_examples/info'


def random_q(robot, rng) -> np.ndarray:
    """A joint vector well inside the limits."""
    return robot.lower + (robot.upper - robot.lower) * rng.uniform(0.2, 0.8, len(robot.lower))


def make_example(robot, rng, k: int, stamp: float | None = None, contour: bool = True, com=None,
                 id_prefix: str = 'demo', extra: dict | None = None) -> Example:
    """An FK-consistent example: contacts at the fingertips of a random q, recorded in shuffled order."""
    q = random_q(robot, rng)
    tips = robot.fingertips(q)
    perm = rng.permutation(robot.n_fingers)  # contact j is held by finger perm[j]
    points = tips.points[perm]
    normals = -tips.pressing[perm]
    poly = None
    if contour:
        centre = points.mean(axis=0)
        radius = float(np.linalg.norm(points - centre, axis=1).max()) + 0.01
        ang = np.linspace(0.0, 2.0 * np.pi, 24, endpoint=False)
        poly = centre + radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    cs = ContactSet.create(points, normals, contour=poly, com=com, stamp=stamp)
    assignment = tuple(int(np.flatnonzero(perm == i)[0]) for i in range(robot.n_fingers))
    source = ExampleSource(f'{id_prefix}:{k}', f'disc_{k:02d}', 'disc', '', stamp or 0.0)
    return Example(cs, assignment, robot.as_dict(q), source, dict(extra or {}))


def make_examples(robot, count: int = 6, seed: int = 0, **kwargs) -> list[Example]:
    """``count`` examples with distinct, nanosecond-exact stamps 10.0, 10.25, ..."""
    rng = np.random.default_rng(seed)
    return [make_example(robot, rng, k, stamp=10.0 + 0.25 * k, **kwargs) for k in range(count)]


def assert_examples_equal(expected: Example, got: Example, bag: Path | None = None) -> None:
    """Bit-exact equality of everything an example carries (stamps to the nanosecond)."""
    a, b = expected.contacts, got.contacts
    assert np.array_equal(a.points, b.points), (a.points, b.points)
    assert np.array_equal(a.normals, b.normals), (a.normals, b.normals)
    if a.contour is None:
        assert b.contour is None
    else:
        assert np.array_equal(a.contour, b.contour)
    if a.com is None:
        assert b.com is None
    else:
        assert np.array_equal(a.com, b.com)
    assert a.frame_id == b.frame_id
    if a.stamp is not None:
        assert b.stamp == a.stamp
    assert expected.assignment == got.assignment
    assert expected.joints == got.joints
    assert list(got.joints) == list(expected.joints)
    assert (expected.source.id, expected.source.object_name, expected.source.object_class) == (
        got.source.id, got.source.object_name, got.source.object_class)
    assert got.source.stamp == b.stamp
    if bag is not None:
        assert got.source.bag == str(bag.absolute())


# ------------------------------------------------------------------------------ the convention, by hand
def header(ns: int, frame: str = 'base_link'):
    return T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](sec=ns // NS, nanosec=ns % NS),
                                    frame_id=frame)


def pose_array(ns: int, points, normals, frame: str = 'base_link'):
    poses = []
    for (x, y), (nx, ny) in zip(np.asarray(points, float), np.asarray(normals, float), strict=True):
        t = math.atan2(ny, nx)
        orientation = T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=math.sin(t / 2), w=math.cos(t / 2))
        poses.append(T['geometry_msgs/msg/Pose'](
            position=T['geometry_msgs/msg/Point'](x=float(x), y=float(y), z=0.0), orientation=orientation))
    return T['geometry_msgs/msg/PoseArray'](header=header(ns, frame), poses=poses)


def polygon(ns: int, contour, frame: str = 'base_link'):
    point = T['geometry_msgs/msg/Point32']
    pts = [point(x=float(x), y=float(y), z=0.0) for x, y in np.asarray(contour, float)]
    return T['geometry_msgs/msg/PolygonStamped'](header=header(ns, frame),
                                                 polygon=T['geometry_msgs/msg/Polygon'](points=pts))


def joint_state(ns: int, names, positions):
    return T['sensor_msgs/msg/JointState'](header=header(ns), name=list(names),
                                           position=np.asarray(positions, dtype=np.float64),
                                           velocity=np.zeros(0), effort=np.zeros(0))


def assignment_msg(data):
    n = len(data)
    dim = T['std_msgs/msg/MultiArrayDimension'](label='finger', size=n, stride=n)
    layout = T['std_msgs/msg/MultiArrayLayout'](dim=[dim], data_offset=0)
    return T['std_msgs/msg/Int32MultiArray'](layout=layout, data=np.asarray(data, dtype=np.int32))


def string_msg(text: str):
    return T['std_msgs/msg/String'](data=text)


def example_entries(example: Example, ns: int | None = None, assignment: bool = True, info: bool = True,
                    contour: bool = True) -> list[tuple]:
    """(topic, msgtype, message, log_ns) of one example, per the documented convention."""
    cs = example.contacts
    ns = round(cs.stamp * NS) if ns is None else ns
    out = [(CONTACTS, 'geometry_msgs/msg/PoseArray', pose_array(ns, cs.points, cs.normals), ns)]
    if contour and cs.contour is not None:
        out.append((CONTOUR, 'geometry_msgs/msg/PolygonStamped', polygon(ns, cs.contour), ns))
    out.append((JOINTS, 'sensor_msgs/msg/JointState',
                joint_state(ns, list(example.joints), list(example.joints.values())), ns))
    if assignment:
        out.append((ASSIGNMENT, 'std_msgs/msg/Int32MultiArray', assignment_msg(example.assignment), ns))
    if info:
        out.append((INFO, 'std_msgs/msg/String', string_msg(json.dumps(
            {'id': example.source.id, 'object_name': example.source.object_name,
             'object_class': example.source.object_class})), ns))
    return out


def write_raw_bag(path: Path, storage: str, entries) -> Path:
    """Write (topic, msgtype, message or CDR bytes, log_ns) entries with rosbags' own Writer."""
    path = Path(path)
    with Writer(path, version=9, storage_plugin=PLUGINS[storage]) as writer:
        conns = {}
        for topic, msgtype, msg, log in entries:
            key = (topic, msgtype)
            if key not in conns:
                conns[key] = writer.add_connection(topic, msgtype, typestore=TS)
            data = msg if isinstance(msg, (bytes, bytearray, memoryview)) else TS.serialize_cdr(msg, msgtype)
            writer.write(conns[key], int(log), bytes(data))
    return path


def storage_file(bag: Path, storage: str) -> Path:
    """The storage file inside a bag directory written by rosbags."""
    return bag / f'{bag.name}{SUFFIX[storage]}'


def snapshot(root: Path) -> dict:
    """Every file and directory under ``root`` with its sha256, size, mode and mtime_ns."""
    out = {}
    for p in sorted([root, *root.rglob('*')]):
        st = p.lstat()
        digest = hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else 'dir'
        out[str(p.relative_to(root.parent))] = (digest, st.st_size, st.st_mode, st.st_mtime_ns)
    return out


def make_read_only(root: Path) -> None:
    for p in [root, *root.rglob('*')]:
        os.chmod(p, 0o555 if p.is_dir() else 0o444)


def make_writable(root: Path) -> None:
    for p in [root, *root.rglob('*')]:
        os.chmod(p, 0o755 if p.is_dir() else 0o644)
