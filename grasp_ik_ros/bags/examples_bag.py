"""Grasp examples in rosbag2 bags (MCAP or sqlite3), read and written with ``rosbags``.

Only standard ROS 2 message types are used, so ``ros2 bag info/play`` and Foxglove open the
bags. This module imports no rclpy: it works where ROS is not installed.

Bag convention
--------------
One example is a group of messages that share the same ``header.stamp`` (our writer also logs
every message of an example at that time, in nanoseconds). Topic names are the defaults of
:class:`BagTopics`; each can be renamed (the node maps its ROS parameters onto them):

``/grasp_examples/contacts`` -- ``geometry_msgs/msg/PoseArray`` (required)
    The contact set, one pose per contact, in contact-index order. ``header.frame_id`` is
    the robot's base frame (``base_link``). ``pose.position`` is the contact point (z = 0).
    The **outward surface normal is the pose's x axis**: the orientation is the rotation
    about z by ``atan2(ny, nx)``, i.e. ``(x, y, z, w) = (0, 0, sin(t/2), cos(t/2))``. On
    reading, any unit quaternion is accepted and its x axis (first column of its rotation
    matrix) is the normal; it must lie in the x-y plane.
``/grasp_examples/contour`` -- ``geometry_msgs/msg/PolygonStamped`` (optional)
    The object's contour in the same frame, counter-clockwise (the loader re-orients a
    clockwise one), without repeating the first vertex.
``/grasp_examples/joint_states`` -- ``sensor_msgs/msg/JointState`` (required)
    ``name`` and ``position`` of the robot's actuated joints (``RobotModel.joint_names``,
    any order; other names, such as the mimic joint, are ignored). When the bag has no
    such topic, ``/joint_states`` is used if present (:attr:`BagTopics.joint_states_fallbacks`).
``/grasp_examples/assignment`` -- ``std_msgs/msg/Int32MultiArray`` (optional)
    ``data[i]`` is the index of the contact held by finger ``i`` (fingers in the robot's
    finger order); layout ``dim[0] = (label 'finger', size n, stride n)``, ``data_offset`` 0.
``/grasp_examples/info`` -- ``std_msgs/msg/String`` (optional)
    A JSON object with the example's provenance: ``"id"``, ``"object_name"``,
    ``"object_class"``; ``"extra"`` (free-form JSON, :attr:`Example.extra`); and
    ``"exact"``: float64 copies of what the standard messages carry with rounding
    (``"normals"`` [[nx, ny], ...] -- a quaternion; ``"contour"`` [[x, y], ...] -- Point32 is
    float32; ``"com"`` [x, y] -- no standard field). The loader uses each copy only when it
    agrees with the standard message (normals within 1e-6 rad, contour vertices within
    float32 precision), so that our own bags round-trip bit for bit while an edited or
    foreign standard message always wins.

Pairing (reading). Contact sets are read in stamp order; for each contact set at time t:

* joint state: the message with stamp exactly t; else the valid message nearest to t
  within ``tolerance`` (default 0.05 s) -- a teleoperation recording streaming joint
  states at 100 Hz, on any of the topic names above, loads this way;
* contour: the message with stamp exactly t; else the latest valid one at or before t
  within ``tolerance``; else the example has no contour;
* assignment and info carry no header, so they are paired by their bag (log) time: the
  message logged at the same time as the contact set, else the nearest within
  ``tolerance``. A missing assignment is derived by forward kinematics: the fingertips
  (``robot.fk(q).tips``) are matched to the contacts with the least total distance (each
  finger the contact nearest its tip when that is a one-to-one choice).

A header stamp of zero means "not stamped" and the log time is used instead. Stamps are
quantized to nanoseconds (``builtin_interfaces/Time``); an example's id is the info
message's ``"id"``, else ``<bag name>:<index>`` with ``index`` its contact set's position in
the bag (0-based, stamp order). Other topics are ignored.

Bad input. A missing path, an unreadable (truncated, corrupt, no ``metadata.yaml``) bag, a
bag without the contacts or joint-state topic, a message type other than the convention's on
an expected topic, joint states that never name the robot's joints, or a bag none of whose
contact sets can be used raise :class:`~grasp_ik_ros.errors.BagError` naming the bag, the
topic and the problem. A bad message among good ones (wrong pose count, NaN, wrong frame,
undecodable bytes, an invalid assignment or info) skips that one example; it is listed in
:attr:`LoadReport.skipped` and counted in :attr:`LoadReport.warnings`. Reading never modifies
a bag (sqlite3 storage is opened read-only and immutable). Up to 8 bytes of padding after a
message's CDR payload, which rclpy's ``serialize_message`` emits for some types (e.g. a
JointState with empty velocity/effort) and rosbags' strict decoder refuses, are ignored.

Writing. :func:`write_examples` and :class:`ExampleBagWriter` write the bag under a temporary
hidden sibling name (``.<name>.partial-<hex>/<name>``) and rename it into place when complete,
so the requested name never holds a half-written bag (:class:`ExampleBagWriter` makes its
examples visible on ``close()``). An existing bag is replaced only with ``force=True``, and
only if it is a bag directory (has ``metadata.yaml``): the new bag is finished first, then the
old one is renamed aside, the new one renamed into place, and the old one deleted.
Every message of an example is written at its stamp: ``contacts.stamp``, else
``source.stamp`` if non-zero, else one second after the previous example (1 s for the first);
stamps must be unique within a bag.
"""

from __future__ import annotations

import bisect
import itertools
import json
import math
import os
import shutil
import threading
import uuid
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace
from fractions import Fraction
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.example import Example, ExampleSource
from grasp_ik_ros.errors import BagError, ExampleError, GraspIKError, InvalidParameterError

#: Default pairing tolerance (s) between a contact set and a streamed joint state / contour.
DEFAULT_TOLERANCE = 0.05
#: The robot's base frame: contact sets must be expressed in it (no TF lookups here).
BASE_FRAME = 'base_link'
#: An FK-derived assignment whose fingertip is farther than this (m) from its contact is reported.
FK_WARN_DISTANCE = 0.005
#: rosbag2 metadata version written (9 is what ROS 2 Jazzy's rosbag2 writes).
BAG_VERSION = 9

POSE_ARRAY = 'geometry_msgs/msg/PoseArray'
POLYGON_STAMPED = 'geometry_msgs/msg/PolygonStamped'
JOINT_STATE = 'sensor_msgs/msg/JointState'
INT32_MULTI_ARRAY = 'std_msgs/msg/Int32MultiArray'
STRING = 'std_msgs/msg/String'

STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
_STORAGE_SUFFIXES = ('.mcap', '.db3')
_NS = 10**9
_MAX_TRAILING_BYTES = 8
_NORMAL_AGREEMENT = 1e-6
_TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


@dataclass(frozen=True)
class BagTopics:
    """Topic names of the bag convention (see the module docstring).

    Attributes:
        contacts: ``geometry_msgs/msg/PoseArray`` contact sets (required).
        contour: ``geometry_msgs/msg/PolygonStamped`` object contours ('' = not used).
        joint_states: ``sensor_msgs/msg/JointState`` joint values (required).
        assignment: ``std_msgs/msg/Int32MultiArray`` finger-to-contact assignment ('' = not used).
        info: ``std_msgs/msg/String`` JSON provenance ('' = not used).
        joint_states_fallbacks: topics tried, in order, when the bag has no ``joint_states`` topic
            (reading only).
    """

    contacts: str = '/grasp_examples/contacts'
    contour: str = '/grasp_examples/contour'
    joint_states: str = '/grasp_examples/joint_states'
    assignment: str = '/grasp_examples/assignment'
    info: str = '/grasp_examples/info'
    joint_states_fallbacks: tuple[str, ...] = ('/joint_states',)

    def __post_init__(self):
        names = {}
        for key in ('contacts', 'contour', 'joint_states', 'assignment', 'info'):
            value = getattr(self, key)
            if not isinstance(value, str):
                raise InvalidParameterError(f'topic {key} must be a string, got {value!r}')
            if not value:
                if key in ('contacts', 'joint_states'):
                    raise InvalidParameterError(f'topic {key} is required: give a topic name such as '
                                                f'{getattr(BagTopics, key)!r}')
                continue
            if value in names:
                raise InvalidParameterError(f'topics {names[value]} and {key} are both {value!r}: '
                                            'give each a different topic name')
            names[value] = key
        if isinstance(self.joint_states_fallbacks, str):
            object.__setattr__(self, 'joint_states_fallbacks', (self.joint_states_fallbacks,))
        object.__setattr__(self, 'joint_states_fallbacks', tuple(self.joint_states_fallbacks))

    def expected(self) -> dict[str, str]:
        """Topic name to message type of every topic in use."""
        pairs = ((self.contacts, POSE_ARRAY), (self.contour, POLYGON_STAMPED),
                 (self.joint_states, JOINT_STATE), (self.assignment, INT32_MULTI_ARRAY), (self.info, STRING))
        return {topic: msgtype for topic, msgtype in pairs if topic}


@dataclass
class LoadReport:
    """What :func:`load_examples` read.

    Attributes:
        examples: the usable examples, bag by bag, each bag's in stamp order.
        skipped: ``(reason, stamp)`` of every contact set that was not turned into an example;
            the reason names the bag, the topic and the problem.
        warnings: one line per problem worth a person's attention (skips are counted here).
        bags: the bags read, in order.
        notes: informational lines (e.g. how many assignments were derived by FK).
    """

    examples: list[Example] = field(default_factory=list)
    skipped: list[tuple[str, float]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    bags: list[Path] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def summary(self) -> str:
        """One line: examples loaded, skipped, bags."""
        return (f'{len(self.examples)} examples from {len(self.bags)} bag(s), {len(self.skipped)} skipped, '
                f'{len(self.warnings)} warning(s)')


# ---------------------------------------------------------------------------------------- stamps
def stamp_to_ns(stamp: float) -> int:
    """Seconds (float) to integer nanoseconds, rounded exactly (no float multiplication error)."""
    return round(Fraction(stamp) * _NS)


def ns_to_stamp(ns: int) -> float:
    """Integer nanoseconds to seconds: the float nearest to ``ns / 1e9``."""
    return ns / _NS


def _fmt_time(ns: int) -> str:
    return f't={ns // _NS}.{ns % _NS:09d} s'


def _header(ns: int, frame_id: str):
    types = _TYPESTORE.types
    sec, nanosec = divmod(ns, _NS)
    return types['std_msgs/msg/Header'](stamp=types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec),
                                        frame_id=frame_id)


def _header_ns(header) -> int:
    return int(header.stamp.sec) * _NS + int(header.stamp.nanosec)


# ---------------------------------------------------------------------------------------- encoding
def normal_to_quaternion(normal) -> tuple[float, float, float, float]:
    """The orientation (x, y, z, w) whose x axis is the planar unit vector ``normal``."""
    theta = math.atan2(float(normal[1]), float(normal[0]))
    return 0.0, 0.0, math.sin(0.5 * theta), math.cos(0.5 * theta)


def quaternion_x_axis(q) -> np.ndarray:
    """X axis (3,) of the rotation of the quaternion(s) ``q`` (..., 4) = (x, y, z, w), normalized first."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y)], axis=-1)


def _json_default(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (tuple, set, frozenset)):
        return list(value)
    raise TypeError(f'{type(value).__name__} is not JSON-serializable')


def _json_extra(extra: dict) -> dict:
    out = {}
    for key, value in (extra or {}).items():
        try:
            text = json.dumps(value, default=_json_default, allow_nan=False)
        except (TypeError, ValueError):
            continue
        out[str(key)] = json.loads(text)
    return out


def _check_example(example, where: str) -> None:
    if not isinstance(example, Example):
        raise ExampleError(f'{where} is a {type(example).__name__}, not an Example')
    contacts = example.contacts
    if not isinstance(contacts, ContactSet):
        raise ExampleError(f'{where}: contacts is a {type(contacts).__name__}, not a ContactSet')
    n = contacts.n
    try:
        assignment = [int(a) for a in example.assignment]
    except (TypeError, ValueError):
        raise ExampleError(f'{where}: assignment {example.assignment!r} is not a list of contact '
                           'indices') from None
    if sorted(assignment) != list(range(n)):
        raise ExampleError(f'{where}: assignment {assignment} is not a permutation of the {n} contact '
                           f'indices 0..{n - 1} (assignment[i] = contact held by finger i)')
    if not isinstance(example.joints, dict) or not example.joints:
        raise ExampleError(f'{where}: joints must be a non-empty dict of joint name to value')
    for name, value in example.joints.items():
        if not isinstance(name, str) or not name:
            raise ExampleError(f'{where}: joint name {name!r} is not a non-empty string')
        try:
            ok = math.isfinite(float(value))
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise ExampleError(f'{where}: joint {name!r} has value {value!r}, not a finite number')
    if not isinstance(example.source, ExampleSource) or not isinstance(example.source.id, str):
        raise ExampleError(f'{where}: source must be an ExampleSource with a string id')


def _example_stamp(example: Example) -> float | None:
    if example.contacts.stamp is not None:
        return float(example.contacts.stamp)
    if example.source.stamp:
        return float(example.source.stamp)
    return None


def _encode_example(example: Example, ns: int, topics: BagTopics) -> list[tuple[str, str, bytes]]:
    """Serialize one example: list of (topic, msgtype, CDR bytes)."""
    types = _TYPESTORE.types
    contacts = example.contacts
    out = []
    poses = []
    for point, normal in zip(contacts.points, contacts.normals, strict=True):
        qx, qy, qz, qw = normal_to_quaternion(normal)
        poses.append(types['geometry_msgs/msg/Pose'](
            position=types['geometry_msgs/msg/Point'](x=float(point[0]), y=float(point[1]), z=0.0),
            orientation=types['geometry_msgs/msg/Quaternion'](x=qx, y=qy, z=qz, w=qw)))
    msg = types[POSE_ARRAY](header=_header(ns, contacts.frame_id), poses=poses)
    out.append((topics.contacts, POSE_ARRAY, msg))
    if contacts.contour is not None and topics.contour:
        pts = [types['geometry_msgs/msg/Point32'](x=float(x), y=float(y), z=0.0) for x, y in contacts.contour]
        msg = types[POLYGON_STAMPED](header=_header(ns, contacts.frame_id),
                                     polygon=types['geometry_msgs/msg/Polygon'](points=pts))
        out.append((topics.contour, POLYGON_STAMPED, msg))
    names = list(example.joints)
    msg = types[JOINT_STATE](header=_header(ns, contacts.frame_id), name=names,
                             position=np.array([float(example.joints[n]) for n in names], dtype=np.float64),
                             velocity=np.zeros(0, dtype=np.float64), effort=np.zeros(0, dtype=np.float64))
    out.append((topics.joint_states, JOINT_STATE, msg))
    n = len(example.assignment)
    if topics.assignment:
        dim = types['std_msgs/msg/MultiArrayDimension'](label='finger', size=n, stride=n)
        layout = types['std_msgs/msg/MultiArrayLayout'](dim=[dim], data_offset=0)
        msg = types[INT32_MULTI_ARRAY](layout=layout,
                                       data=np.array([int(a) for a in example.assignment], dtype=np.int32))
        out.append((topics.assignment, INT32_MULTI_ARRAY, msg))
    if topics.info:
        exact: dict = {'normals': contacts.normals.tolist()}
        if contacts.contour is not None:
            exact['contour'] = contacts.contour.tolist()
        if contacts.com is not None:
            exact['com'] = [float(contacts.com[0]), float(contacts.com[1])]
        info = {'id': example.source.id, 'object_name': str(example.source.object_name),
                'object_class': str(example.source.object_class), 'exact': exact}
        extra = _json_extra(example.extra)
        if extra:
            info['extra'] = extra
        msg = types[STRING](data=json.dumps(info, separators=(',', ':'), allow_nan=False))
        out.append((topics.info, STRING, msg))
    return [(topic, msgtype, bytes(_TYPESTORE.serialize_cdr(m, msgtype))) for topic, msgtype, m in out]


# ---------------------------------------------------------------------------------------- writing
def _fsync_tree(root: Path) -> None:
    for path in sorted(root.rglob('*')):
        if path.is_file():
            with open(path, 'rb') as handle:
                os.fsync(handle.fileno())
    for path in (root, root.parent):
        try:
            fd = os.open(path, os.O_RDONLY)
        except OSError:
            continue
        try:
            os.fsync(fd)
        except OSError:
            pass
        finally:
            os.close(fd)


def _check_target(path: Path, force: bool) -> None:
    if path.suffix in _STORAGE_SUFFIXES:
        raise BagError(f'cannot write bag {path}: a rosbag2 bag is a directory; give its name without the '
                       f'{path.suffix} suffix (the storage file inside is named after it)')
    if os.path.lexists(path):
        if not force:
            raise BagError(f'cannot write bag {path}: it exists already; refusing to overwrite it '
                           '(use --force, or force=True, to replace it)')
        if not path.is_dir() or path.is_symlink() or not (path / 'metadata.yaml').is_file():
            raise BagError(f'cannot replace {path}: it is not a rosbag2 bag directory (no metadata.yaml); '
                           'refusing to delete it even with --force: remove or rename it yourself')


class ExampleBagWriter:
    """Writes examples one at a time into a new bag; the bag appears under its name on :meth:`close`.

    The bag is written to a hidden temporary sibling (``.<name>.partial-<hex>/<name>``) and renamed
    into place when closed, so ``path`` never holds a half-written bag. Leaving a ``with`` block by an
    exception, or :meth:`abort`, deletes the temporary bag. Safe to call from several threads.

    Args:
        path: the bag directory to create.
        storage: ``'mcap'`` or ``'sqlite3'``.
        force: replace an existing bag at ``path`` (only a directory with ``metadata.yaml``).
        topics: topic names to write.

    Raises:
        BagError: ``path`` exists (without ``force``), is not replaceable, or cannot be created.
    """

    def __init__(self, path, storage: str = 'mcap', force: bool = False, topics: BagTopics | None = None):
        self.path = Path(path)
        if storage not in STORAGES:
            raise BagError(f'cannot write bag {self.path}: unknown storage {storage!r}; '
                           'use "mcap" or "sqlite3"')
        self.storage = storage
        self.force = bool(force)
        self.topics = topics if topics is not None else BagTopics()
        _check_target(self.path, self.force)
        self._lock = threading.Lock()
        self._count = 0
        self._used: dict[int, str] = {}
        self._last_ns: int | None = None
        self._connections: dict[str, object] = {}
        self._closed = False
        self._tmpdir = self.path.parent / f'.{self.path.name}.partial-{uuid.uuid4().hex[:8]}'
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._tmpdir.mkdir()
            self._writer = Writer(self._tmpdir / self.path.name, version=BAG_VERSION,
                                  storage_plugin=STORAGES[storage])
            self._writer.open()
            for topic, msgtype in self.topics.expected().items():
                self._connections[topic] = self._writer.add_connection(topic, msgtype, typestore=_TYPESTORE)
        except Exception as exc:
            shutil.rmtree(self._tmpdir, ignore_errors=True)
            raise BagError(f'cannot write bag {self.path}: {exc}') from exc

    @property
    def count(self) -> int:
        """Number of examples added so far."""
        return self._count

    @property
    def closed(self) -> bool:
        """True after :meth:`close` or :meth:`abort`."""
        return self._closed

    @property
    def temporary_path(self) -> Path:
        """Where the bag is being written until it is closed."""
        return self._tmpdir / self.path.name

    def add(self, example: Example) -> float:
        """Append one example (all its messages at one stamp).

        The stamp is ``example.contacts.stamp``, else ``example.source.stamp`` if non-zero, else one
        second after the latest stamp written (1 s for the first).

        Args:
            example: the example; validated before anything is written.

        Returns:
            The stamp used (seconds).

        Raises:
            ExampleError: the example is malformed (nothing is written).
            BagError: the writer is closed, the stamp is already used or out of range, or writing failed.
        """
        with self._lock:
            if self._closed:
                raise BagError(f'cannot add to bag {self.path}: the writer is closed')
            where = f'example {self._count} ({getattr(getattr(example, "source", None), "id", "?")!r})'
            _check_example(example, where)
            stamp = _example_stamp(example)
            if stamp is None:
                ns = (self._last_ns + _NS) if self._last_ns is not None else _NS
            else:
                if not math.isfinite(stamp) or stamp < 0 or stamp >= 2**31:
                    raise BagError(f'cannot add {where} to bag {self.path}: stamp {stamp} s is outside '
                                   '[0, 2^31) s (builtin_interfaces/Time)')
                ns = stamp_to_ns(stamp)
            if ns in self._used:
                raise BagError(f'cannot add {where} to bag {self.path}: its stamp {_fmt_time(ns)} is already '
                               f'used by example {self._used[ns]!r}; stamps pair messages into examples and '
                               'must be unique')
            encoded = _encode_example(example, ns, self.topics)
            try:
                for topic, _, data in encoded:
                    self._writer.write(self._connections[topic], ns, data)
            except Exception as exc:
                raise BagError(f'cannot write {where} to bag {self.path}: {exc}') from exc
            self._used[ns] = example.source.id
            self._last_ns = ns if self._last_ns is None else max(ns, self._last_ns)
            self._count += 1
            return ns_to_stamp(ns)

    def close(self) -> Path:
        """Finish the bag and move it to its name (replacing the old one when ``force`` was given).

        Returns:
            The bag's path.

        Raises:
            BagError: finishing failed (the temporary bag is removed), or the finished bag could not be
                moved to its name (it is kept at :attr:`temporary_path`, which the error names; an old
                bag is kept too).
        """
        with self._lock:
            if self._closed:
                return self.path
            self._closed = True
            tmp_bag = self._tmpdir / self.path.name
            try:
                self._writer.close()
                _fsync_tree(tmp_bag)
            except Exception as exc:
                self._discard()
                raise BagError(f'cannot finish bag {self.path}: {exc}') from exc
            kept = f'; the finished bag with {self._count} example(s) is kept at {tmp_bag}'
            old = None
            try:
                if os.path.lexists(self.path):
                    if not self.force:
                        raise BagError(f'cannot write bag {self.path}: it was created by someone else while '
                                       f'writing; refusing to overwrite it (use --force, or force=True){kept}')
                    try:
                        _check_target(self.path, True)
                    except BagError as exc:
                        raise BagError(f'{exc}{kept}') from None
                    old = self.path.parent / f'.{self.path.name}.old-{uuid.uuid4().hex[:8]}'
                    os.rename(self.path, old)
                try:
                    os.rename(tmp_bag, self.path)
                except OSError:
                    if old is not None:
                        os.rename(old, self.path)
                        old = None
                    raise
            except OSError as exc:
                raise BagError(f'cannot move the finished bag to {self.path}: {exc}{kept}') from exc
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
            shutil.rmtree(self._tmpdir, ignore_errors=True)
            return self.path

    def abort(self) -> None:
        """Stop writing and delete the temporary bag; nothing appears under ``path``."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                self._writer.abort()
            except Exception:  # best effort, the files are removed next
                pass
            self._discard()

    def _discard(self) -> None:
        shutil.rmtree(self._tmpdir, ignore_errors=True)

    def __enter__(self) -> ExampleBagWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None:
            self.close()
        else:
            self.abort()
        return False


def write_examples(path, examples: Iterable[Example], storage: str = 'mcap', force: bool = False,
                   progress: Callable[[int, int], None] | None = None,
                   topics: BagTopics | None = None) -> Path:
    """Write examples to a new rosbag2 bag, atomically.

    Args:
        path: the bag directory to create.
        examples: the examples, in order (see :meth:`ExampleBagWriter.add` for their stamps).
        storage: ``'mcap'`` or ``'sqlite3'``.
        force: replace an existing bag at ``path``.
        progress: called as ``progress(done, total)`` after each example.
        topics: topic names to write.

    Returns:
        The bag's path.

    Raises:
        ExampleError: an example is malformed (nothing is written).
        BagError: the bag cannot be written (nothing is left under ``path``; an old bag is kept).
    """
    examples = list(examples)
    for i, example in enumerate(examples):
        _check_example(example, f'example {i}')
    with ExampleBagWriter(path, storage=storage, force=force, topics=topics) as writer:
        for i, example in enumerate(examples):
            writer.add(example)
            if progress is not None:
                progress(i + 1, len(examples))
    return writer.path


# ---------------------------------------------------------------------------------------- finding bags
def find_bags(path) -> list[Path]:
    """The bags at ``path``: a bag directory, a bare ``.mcap``/``.db3`` file, or a folder of bags.

    A folder is searched recursively for directories holding ``metadata.yaml`` (hidden entries,
    such as the temporary bags of a writer, are skipped). Loose storage files are read only when
    given directly.

    Raises:
        BagError: nothing there, not a bag, a bag directory without ``metadata.yaml``, or no bags.
    """
    path = Path(path)
    if not path.exists():
        raise BagError(f'no such bag or folder: {path}')
    if path.is_file():
        if path.name == 'metadata.yaml':
            return [path.parent]
        if path.suffix in _STORAGE_SUFFIXES:
            return [path]
        raise BagError(f'{path} is not a bag: give a rosbag2 bag directory (with metadata.yaml), '
                       'a .mcap or .db3 file, or a folder of bags')
    if (path / 'metadata.yaml').is_file():
        return [path]
    bags: list[Path] = []
    _scan(path, bags)
    if not bags:
        raise BagError(f'{path} holds no rosbag2 bags (directories with metadata.yaml)')
    return bags


def _scan(folder: Path, bags: list[Path]) -> None:
    entries = sorted(folder.iterdir(), key=lambda p: p.name)
    storage_files = [p for p in entries if p.is_file() and p.suffix in _STORAGE_SUFFIXES]
    if storage_files:
        names = ', '.join(p.name for p in storage_files)
        raise BagError(f'bag {folder} is incomplete: it holds {names} but no metadata.yaml (was the '
                       'recording interrupted?); `ros2 bag reindex` can rebuild it, or give the storage '
                       'file itself')
    for entry in entries:
        if entry.name.startswith('.') or not entry.is_dir():
            continue
        if (entry / 'metadata.yaml').is_file():
            bags.append(entry)
        elif not entry.is_symlink():
            _scan(entry, bags)


# ---------------------------------------------------------------------------------------- decoding
def _deserialize(raw: bytes, msgtype: str):
    """CDR bytes to a rosbags message; tolerates up to 8 bytes of trailing padding (rclpy/Fast-DDS)."""
    try:
        return _TYPESTORE.deserialize_cdr(raw, msgtype)
    except Exception as exc:
        if 'size mismatch' not in str(exc):
            raise
        msgdef = _TYPESTORE.get_msgdef(msgtype)
        little = bool(raw[1])
        func = msgdef.deserialize_cdr_le if little else msgdef.deserialize_cdr_be
        message, pos = func(memoryview(raw)[4:], 0, msgdef.cls, _TYPESTORE)
        if len(raw) - (pos + 4) > _MAX_TRAILING_BYTES:
            raise
        return message


@dataclass
class _Record:
    """One message of an expected topic: stamp (header, else log), log time, decoded value or error."""

    stamp: int
    log: int
    value: object = None
    error: str = ''


def _decode_contacts(msg, n_fingers: int, base_frame: str):
    frame = msg.header.frame_id
    if frame != base_frame:
        raise ValueError(f'frame_id is {frame!r}, not the base frame {base_frame!r} (contact sets must be in '
                         'the robot base frame; this loader does no TF lookups)')
    k = len(msg.poses)
    if k != n_fingers:
        raise ValueError(f'PoseArray has {k} poses but the robot has {n_fingers} fingers '
                         f'(give exactly one contact per finger)')
    pts, normals = pose_array_contacts(msg)
    return frame, pts, normals


def pose_array_contacts(msg, what: str = '') -> tuple[np.ndarray, np.ndarray]:
    """Contact points and outward normals of a ``PoseArray`` under the bag convention.

    Works on rosbags' and rclpy's message objects alike.

    Args:
        msg: a ``geometry_msgs/msg/PoseArray``.
        what: words naming the message in errors (e.g. ``' of the contact set'``).

    Returns:
        ``(points (k, 3), normals (k, 3))``: the positions, and the x axes of the orientations.

    Raises:
        ValueError: a NaN or infinite value, or a zero quaternion, naming the pose.
    """
    k = len(msg.poses)
    pts = np.array([[p.position.x, p.position.y, p.position.z] for p in msg.poses], dtype=float).reshape(k, 3)
    quat = np.array([[p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w] for p in msg.poses],
                    dtype=float).reshape(k, 4)
    bad = ~np.all(np.isfinite(pts), axis=1) | ~np.all(np.isfinite(quat), axis=1)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise ValueError(f'pose {i}{what} has a NaN or infinite value')
    norms = np.linalg.norm(quat, axis=1)
    if np.any(norms < 1e-6):
        i = int(np.argmin(norms))
        raise ValueError(f'pose {i}{what} has a zero quaternion; its x axis must be the outward normal (give a '
                         'unit quaternion, the rotation about z by atan2(ny, nx))')
    return pts, quaternion_x_axis(quat)


def _decode_contour(msg):
    pts = np.array([[p.x, p.y, p.z] for p in msg.polygon.points], dtype=float).reshape(-1, 3)
    if not np.all(np.isfinite(pts)):
        raise ValueError('the contour has a NaN or infinite vertex')
    if pts.shape[0] < 3:
        raise ValueError(f'the contour has {pts.shape[0]} vertices; a polygon needs at least 3')
    return msg.header.frame_id, pts


def _decode_joint_state(msg, joint_names):
    names = list(msg.name)
    pos = np.asarray(msg.position, dtype=float)
    if len(names) != pos.shape[0]:
        return names, None, f'{len(names)} names but {pos.shape[0]} positions'
    if len(set(names)) != len(names):
        return names, None, 'a joint name appears twice'
    missing = [j for j in joint_names if j not in names]
    if missing:
        return names, None, (f"names {names} lack the robot joints {missing} (the robot's actuated joints "
                             f'are {list(joint_names)})')
    index = {n: i for i, n in enumerate(names)}
    values = {j: float(pos[index[j]]) for j in joint_names}
    bad = [j for j, v in values.items() if not math.isfinite(v)]
    if bad:
        return names, None, f'joint {bad[0]!r} has a NaN or infinite position'
    return names, values, ''


def _decode_assignment(msg, n: int):
    data = [int(v) for v in np.asarray(msg.data).tolist()]
    if sorted(data) != list(range(n)):
        raise ValueError(f'data {data} is not a permutation of the contact indices 0..{n - 1} '
                         '(data[i] = contact held by finger i)')
    return tuple(data)


def _decode_info(msg):
    try:
        info = json.loads(msg.data)
    except ValueError as exc:
        raise ValueError(f'not JSON: {exc}') from None
    if not isinstance(info, dict):
        raise ValueError('the JSON is not an object')
    for key in ('id', 'object_name', 'object_class'):
        if key in info and not isinstance(info[key], str):
            raise ValueError(f'"{key}" must be a string, got {info[key]!r}')
    for key in ('exact', 'extra'):
        if key in info and not isinstance(info[key], dict):
            raise ValueError(f'"{key}" must be an object')
    return info


def _exact_array(value, shape_tail: int):
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return None
    if arr.ndim != 2 or arr.shape[1] != shape_tail or not np.all(np.isfinite(arr)):
        return None
    return arr


def best_assignment(tips, points) -> tuple[tuple[int, ...], float]:
    """Finger-to-contact assignment with the least total fingertip-contact distance.

    Args:
        tips: (n, 2) fingertips in finger order.
        points: (n, 2) contact points.

    Returns:
        (assignment with ``assignment[i]`` = contact of finger i, largest tip-contact distance).
    """
    tips = np.asarray(tips, dtype=float)
    points = np.asarray(points, dtype=float)
    dist = np.linalg.norm(tips[:, None, :] - points[None, :, :], axis=2)
    n = dist.shape[0]
    nearest = tuple(int(c) for c in np.argmin(dist, axis=1))
    if len(set(nearest)) == n:
        best = nearest
    elif n <= 8:
        rows = np.arange(n)
        best = min(itertools.permutations(range(n)), key=lambda p: float(dist[rows, list(p)].sum()))
    else:
        best, free = [-1] * n, set(range(n))
        for flat in np.argsort(dist, axis=None):
            i, c = divmod(int(flat), n)
            if best[i] < 0 and c in free:
                best[i] = c
                free.discard(c)
        best = tuple(best)
    return tuple(int(c) for c in best), float(max(dist[i, c] for i, c in enumerate(best)))


# ---------------------------------------------------------------------------------------- reading
class _BagLoader:
    """Reads one bag (see :func:`load_examples`)."""

    def __init__(self, bag: Path, robot, topics: BagTopics, tol_ns: int, base_frame: str):
        self.bag = bag
        self.robot = robot
        self.topics = topics
        self.tol_ns = tol_ns
        self.base_frame = base_frame
        self.joint_names = tuple(robot.joint_names)
        self.n_fingers = len(robot.finger_names)
        self.label = bag.stem if bag.is_file() else bag.name
        self.skipped: list[tuple[str, float]] = []
        self.warnings: list[str] = []
        self.notes: list[str] = []

    def fail(self, message: str) -> BagError:
        return BagError(f'bag {self.bag}: {message}')

    def _open(self) -> Reader:
        try:
            reader = Reader(self.bag)
            reader.open()
        except Exception as exc:  # rosbags raises ReaderError, FileNotFoundError, apsw and struct errors
            raise self.fail(f'cannot open it ({type(exc).__name__}: {exc}); it may be truncated or corrupt, '
                            'or not a rosbag2 bag') from exc
        return reader

    def _resolve(self, reader: Reader) -> dict[str, tuple[str, list]]:
        by_topic: dict[str, list] = {}
        for conn in reader.connections:
            by_topic.setdefault(conn.topic, []).append(conn)
        listing = ', '.join(f'{t} ({by_topic[t][0].msgtype})' for t in sorted(by_topic)) or 'no topics'
        expected = self.topics.expected()
        js_topic = self.topics.joint_states
        if js_topic not in by_topic:
            js_topic = next((t for t in self.topics.joint_states_fallbacks if t in by_topic), js_topic)
            if js_topic != self.topics.joint_states:
                expected[js_topic] = expected.pop(self.topics.joint_states)
        if not any(t in by_topic for t in expected):
            raise self.fail(f'it has none of the expected topics ({", ".join(expected)}); it has {listing}. '
                            'If the topics are named differently, map them (BagTopics / node parameters)')
        chosen: dict[str, tuple[str, list]] = {}
        for topic, msgtype in expected.items():
            conns = by_topic.get(topic, [])
            wrong = sorted({c.msgtype for c in conns if c.msgtype != msgtype})
            if wrong:
                raise self.fail(f'topic {topic} has messages of type {", ".join(wrong)}, but the convention '
                                f'expects {msgtype}; map the topic names (BagTopics / node parameters) if '
                                'this is another topic')
            if conns:
                chosen[msgtype] = (topic, conns)
        for msgtype, name in ((POSE_ARRAY, 'contacts'), (JOINT_STATE, 'joint_states')):
            if msgtype not in chosen:
                topic = js_topic if msgtype == JOINT_STATE else self.topics.contacts
                raise self.fail(f'it has no {name} topic {topic} ({msgtype}); it has {listing}')
        return chosen

    def load(self) -> list[Example]:
        reader = self._open()
        try:
            chosen = self._resolve(reader)
            raw: dict[str, list[tuple[int, bytes]]] = {t: [] for t in chosen}
            conns = [c for _, cs in chosen.values() for c in cs]
            try:
                for conn, log, data in reader.messages(connections=conns):
                    if conn.msgtype in raw:
                        raw[conn.msgtype].append((int(log), bytes(data)))
            except Exception as exc:
                raise self.fail(f'cannot read its messages ({type(exc).__name__}: {exc}); it may be '
                                'truncated or corrupt') from exc
        finally:
            try:
                reader.close()
            except Exception:  # closing a reader that failed to read
                pass
        for msgtype, (topic, conns) in chosen.items():
            declared, read = sum(int(c.msgcount or 0) for c in conns), len(raw[msgtype])
            if read < declared:
                self.warnings.append(f'bag {self.bag}: its metadata declares {declared} messages on {topic} '
                                     f'but only {read} could be read: the bag may be truncated')
        for records in raw.values():
            records.sort(key=lambda r: r[0])
        return self._build(chosen, raw)

    def _records(self, msgtype: str, raw, decode, use_header: bool) -> list[_Record]:
        out = []
        for log, data in raw.get(msgtype, []):
            try:
                msg = _deserialize(data, msgtype)
            except Exception as exc:  # any decoding failure is this message's problem
                out.append(_Record(log, log, error=f'cannot decode the message ({exc})'))
                continue
            stamp = log
            if use_header:
                stamp = _header_ns(msg.header) or log
            try:
                out.append(_Record(stamp, log, value=decode(msg)))
            except ValueError as exc:
                out.append(_Record(stamp, log, error=str(exc)))
        return out

    def _build(self, chosen, raw) -> list[Example]:
        topic_of = {msgtype: topic for msgtype, (topic, _) in chosen.items()}
        n, names = self.n_fingers, self.joint_names
        contacts = self._records(POSE_ARRAY, raw, lambda m: _decode_contacts(m, n, self.base_frame), True)
        joint_states = self._records(JOINT_STATE, raw, lambda m: _decode_joint_state(m, names), True)
        contours = self._records(POLYGON_STAMPED, raw, _decode_contour, True)
        assignments = self._records(INT32_MULTI_ARRAY, raw, lambda m: _decode_assignment(m, n), False)
        infos = self._records(STRING, raw, _decode_info, False)
        js_topic = topic_of[JOINT_STATE]
        if not contacts:
            self.warnings.append(f'bag {self.bag}: no messages on {topic_of[POSE_ARRAY]}: no examples')
            return []
        if not joint_states:
            raise self.fail(f"topic {js_topic} has no messages: the examples' joint values are missing")
        for rec in joint_states:
            if rec.value is not None and rec.value[2]:
                rec.error, rec.value = rec.value[2], None
            elif rec.value is not None:
                rec.value = rec.value[1]
        if all(r.error for r in joint_states):
            decoded = [r for r in joint_states if not r.error.startswith('cannot decode')]
            if decoded:
                raise self.fail(f'joint names on {js_topic} do not match the robot: {decoded[0].error}')
            raise self.fail(f'no message on {js_topic} can be decoded: {joint_states[0].error}')
        bad_js = sum(1 for r in joint_states if r.error)
        if bad_js:
            first = next(r for r in joint_states if r.error)
            self.warnings.append(f'bag {self.bag}: {bad_js} of {len(joint_states)} messages on {js_topic} '
                                 f'are unusable (first at {_fmt_time(first.stamp)}: {first.error})')

        contacts.sort(key=lambda r: (r.stamp, r.log))
        valid_js = [r for r in joint_states if not r.error]
        valid_js.sort(key=lambda r: r.stamp)
        js_stamps = [r.stamp for r in valid_js]
        js_exact: dict[int, list[_Record]] = {}
        for r in joint_states:
            js_exact.setdefault(r.stamp, []).append(r)
        contours.sort(key=lambda r: r.stamp)
        valid_contours = [r for r in contours if not r.error]
        contour_stamps = [r.stamp for r in valid_contours]
        contour_exact: dict[int, list[_Record]] = {}
        for r in contours:
            contour_exact.setdefault(r.stamp, []).append(r)

        assignment_logs = [r.log for r in assignments]
        info_logs = [r.log for r in infos]
        examples: list[Example] = []
        seen_stamps: set[int] = set()
        derived, far, disagree = 0, [], 0
        for index, rec in enumerate(contacts):
            t = rec.stamp
            ctopic = topic_of[POSE_ARRAY]

            def skip(topic: str, problem: str, at: int | None = None, t=t) -> None:
                where = _fmt_time(t if at is None else at)
                self.skipped.append((f'bag {self.bag}: {topic} at {where}: {problem}', ns_to_stamp(t)))

            if rec.error:
                skip(ctopic, rec.error)
                continue
            if t in seen_stamps:
                skip(ctopic, 'another contact set has the same stamp, so its messages cannot be paired')
                continue
            seen_stamps.add(t)
            # joint state
            exact = js_exact.get(t)
            if exact:
                js = next((r for r in exact if not r.error), None)
                if js is None:
                    skip(js_topic, exact[0].error)
                    continue
            else:
                js = self._nearest(valid_js, js_stamps, t, at_or_before=False)
                if js is None:
                    skip(js_topic, f'no usable joint state within {self.tol_ns / _NS:g} s of the contact set '
                                   '(raise the pairing tolerance, or record joint states)')
                    continue
            joints = js.value
            # contour
            contour = None
            if POLYGON_STAMPED in topic_of:
                exact = contour_exact.get(t)
                crec = None
                if exact:
                    crec = next((r for r in exact if not r.error), None)
                    if crec is None:
                        skip(topic_of[POLYGON_STAMPED], exact[0].error)
                        continue
                else:
                    crec = self._nearest(valid_contours, contour_stamps, t, at_or_before=True)
                if crec is not None:
                    cframe, contour = crec.value
                    if cframe != rec.value[0]:
                        skip(topic_of[POLYGON_STAMPED],
                             f"frame_id {cframe!r} differs from the contact set's {rec.value[0]!r}")
                        continue
            # assignment and info (paired by log time)
            arec = self._by_log(assignments, assignment_logs, rec.log)
            if arec is not None and arec.error:
                skip(topic_of[INT32_MULTI_ARRAY], arec.error, at=arec.log)
                continue
            irec = self._by_log(infos, info_logs, rec.log)
            if irec is not None and irec.error:
                skip(topic_of[STRING], irec.error, at=irec.log)
                continue
            info = irec.value if irec is not None else {}
            frame, pts, normals = rec.value
            try:
                cs = ContactSet.create(pts, normals, contour=contour, frame_id=frame, stamp=ns_to_stamp(t))
            except GraspIKError as exc:
                skip(ctopic, str(exc))
                continue
            cs, agreed = self._apply_exact(cs, info.get('exact'), contour)
            disagree += not agreed
            if arec is not None:
                assignment = arec.value
            else:
                try:
                    q = np.array([joints[j] for j in self.joint_names], dtype=float)
                    tips = np.asarray(self.robot.fk(q).tips, dtype=float).reshape(self.n_fingers, 2)
                except Exception as exc:  # the robot's own error, reported with the example
                    skip(js_topic, f'forward kinematics failed: {exc}')
                    continue
                assignment, dmax = best_assignment(tips, cs.points)
                derived += 1
                if dmax > FK_WARN_DISTANCE:
                    far.append(dmax)
            source = ExampleSource(id=info.get('id') or f'{self.label}:{index}',
                                   object_name=info.get('object_name', ''),
                                   object_class=info.get('object_class', ''),
                                   bag=str(self.bag.absolute()), stamp=ns_to_stamp(t))
            examples.append(Example(cs, tuple(assignment), dict(joints), source, dict(info.get('extra', {}))))

        if derived:
            self.notes.append(f'bag {self.bag}: the assignment of {derived} example(s) was derived by '
                              'forward kinematics (no assignment message)')
        if far:
            self.warnings.append(f'bag {self.bag}: in {len(far)} example(s) with an FK-derived assignment a '
                                 f'fingertip is farther than {FK_WARN_DISTANCE * 1000:g} mm from its contact '
                                 f'(largest {max(far) * 1000:.3g} mm): check the joint-state pairing '
                                 'tolerance')
        if disagree:
            self.warnings.append(f'bag {self.bag}: in {disagree} example(s) the float64 copies in '
                                 f'{topic_of.get(STRING, "the info topic")} disagree with the standard '
                                 'messages; the standard messages were used')
        if self.skipped:
            reasons = '; '.join(r for r, _ in self.skipped[:3])
            more = f' (and {len(self.skipped) - 3} more)' if len(self.skipped) > 3 else ''
            if not examples:
                raise self.fail(f'none of its {len(contacts)} contact sets can be used: {reasons}{more}')
            self.warnings.append(f'bag {self.bag}: skipped {len(self.skipped)} of {len(contacts)} contact '
                                 f'sets (LoadReport.skipped lists them): {reasons}{more}')
        return examples

    def _nearest(self, records, stamps, t: int, at_or_before: bool):
        i = bisect.bisect_right(stamps, t)
        candidates = [i - 1] if at_or_before else [i - 1, i]
        best = None
        for j in candidates:
            if 0 <= j < len(records):
                d = abs(stamps[j] - t)
                if d <= self.tol_ns and (best is None or d < best[0]):
                    best = (d, records[j])
        return best[1] if best else None

    def _by_log(self, records: list[_Record], logs: list[int], log: int):
        i = bisect.bisect_left(logs, log)
        best = None
        for j in (i, i - 1):
            if 0 <= j < len(records):
                d = abs(logs[j] - log)
                if d <= self.tol_ns and (best is None or d < best[0]):
                    best = (d, records[j])
        return best[1] if best else None

    def _apply_exact(self, cs: ContactSet, exact, contour_msg) -> tuple[ContactSet, bool]:
        """Use the info message's float64 copies where they agree with the standard messages."""
        if not exact:
            return cs, True
        changes = {}
        agreed = True
        normals = _exact_array(exact.get('normals'), 2)
        if normals is not None and normals.shape == cs.normals.shape:
            lengths = np.linalg.norm(normals, axis=1)
            unit = normals / np.where(lengths > 0, lengths, 1.0)[:, None]
            cross = unit[:, 0] * cs.normals[:, 1] - unit[:, 1] * cs.normals[:, 0]
            dot = np.sum(unit * cs.normals, axis=1)
            if np.all(lengths > 0) and np.all(np.abs(np.arctan2(cross, dot)) <= _NORMAL_AGREEMENT):
                changes['normals'] = np.ascontiguousarray(normals)
            else:
                agreed = False
        elif 'normals' in exact:
            agreed = False
        contour_ok = 'contour' not in exact
        if 'contour' in exact:
            poly = _exact_array(exact.get('contour'), 2)
            if poly is not None and cs.contour is not None and contour_msg is not None:
                msg_xy = np.asarray(contour_msg, dtype=float)[:, :2]
                if poly.shape == msg_xy.shape and np.all(np.abs(poly - msg_xy) <= 1e-6 + 1e-6 * np.abs(poly)):
                    try:
                        checked = ContactSet.create(cs.points, cs.normals, contour=poly)
                    except GraspIKError:
                        checked = None
                    if checked is not None:
                        changes['contour'] = checked.contour
                        changes['com'] = checked.com
                        contour_ok = True
            if not contour_ok:
                agreed = False
        if 'com' in exact and contour_ok:
            com = np.asarray(exact.get('com'), dtype=float).reshape(-1)
            if com.shape == (2,) and np.all(np.isfinite(com)):
                changes['com'] = com
            else:
                agreed = False
        return (replace(cs, **changes) if changes else cs), agreed


def load_examples(path, robot, topics: BagTopics | None = None, tolerance: float = DEFAULT_TOLERANCE,
                  base_frame: str = BASE_FRAME) -> LoadReport:
    """Read grasp examples from a bag, a bare ``.mcap``/``.db3`` file, or a folder of bags.

    Args:
        path: a rosbag2 bag directory, a storage file, or a folder searched for bags.
        robot: the robot model; uses ``robot.joint_names``, ``robot.finger_names`` and
            ``robot.fk(q).tips`` (to derive a missing assignment).
        topics: topic names (defaults: :class:`BagTopics`).
        tolerance: largest time difference (s) for pairing a contact set with a joint state, a
            contour, an assignment or an info message that has not the same stamp.
        base_frame: the frame the contact sets must be expressed in.

    Returns:
        The examples and what was skipped or worth a warning.

    Raises:
        BagError: see the module docstring (bad path, unreadable bag, wrong topics or types, joint
            names that do not match the robot, no usable contact set, duplicate ids are skipped).
        InvalidParameterError: a negative or non-finite tolerance.
    """
    topics = topics if topics is not None else BagTopics()
    try:
        tolerance = float(tolerance)
    except (TypeError, ValueError):
        raise InvalidParameterError(f'tolerance must be a number of seconds, got {tolerance!r}') from None
    if not math.isfinite(tolerance) or tolerance < 0:
        raise InvalidParameterError(f'tolerance must be a finite number of seconds >= 0, got {tolerance}')
    report = LoadReport()
    seen: dict[str, Path] = {}
    for bag in find_bags(path):
        loader = _BagLoader(bag, robot, topics, stamp_to_ns(tolerance), base_frame)
        examples = loader.load()
        report.bags.append(bag)
        duplicates = []
        for example in examples:
            first = seen.get(example.source.id)
            if first is not None:
                duplicates.append(example.source.id)
                loader.skipped.append((f'bag {bag}: example id {example.source.id!r} was already loaded from '
                                       f'{first}; this one is skipped', example.source.stamp))
                continue
            seen[example.source.id] = bag
            report.examples.append(example)
        if duplicates:
            loader.warnings.append(f'bag {bag}: skipped {len(duplicates)} example(s) whose ids were already '
                                   f'loaded (first: {duplicates[0]!r}); is the same bag in the folder twice?')
        report.skipped.extend(loader.skipped)
        report.warnings.extend(loader.warnings)
        report.notes.extend(loader.notes)
    if not report.examples:
        detail = '; '.join(report.warnings) or 'the bags hold no contact sets'
        raise BagError(f'no examples in {path}: {detail}')
    return report
