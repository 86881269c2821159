"""Message fields <-> the solver's values: one module for the node, its clients and the example bags.

Reading takes any message object with the standard field names, so it serves rclpy's messages and
rosbags' alike. Writing builds messages through a :class:`MessageTypes` (one library's classes by
type name): :data:`RCLPY` by default; the bag code passes rosbags' own
(:data:`grasp_ik_ros.bags.topics.ROSBAGS`). This module imports neither rclpy nor a message
package: :data:`RCLPY` imports each message class when a message of its type is first built.

Conventions (those of the example bags and of the node's topics, docs/node.md):

* ``geometry_msgs/PoseArray``: one pose per contact, ``header.frame_id`` = the robot's base frame;
  ``pose.position`` is the contact point; the pose's **x axis is the outward surface normal**
  (planar: the rotation about z by ``atan2(ny, nx)``; any non-zero quaternion is accepted and
  normalized).
* ``geometry_msgs/PolygonStamped``: the object's contour in the same frame (any orientation; at
  least 3 vertices; a repeated closing vertex is dropped).
* ``sensor_msgs/JointState``: joint values by URDF name (any order; other names are ignored).
* ``std_msgs/Int32MultiArray``: the finger assignment, ``data[i]`` = index of the contact held by
  finger ``i``; ``layout.dim[0] = (label 'finger', size n, stride n)``, ``data_offset`` 0.
* ``std_msgs/String``: a JSON object (the node's status events).

A header stamp of zero means "not stamped" (``ContactSet.stamp`` is then None). Every refusal raises
a :class:`~grasp_ik_ros.errors.GraspIKError` (:class:`~grasp_ik_ros.errors.InvalidContactsError`
for contacts and contours) with a reason a person can act on.
"""

from __future__ import annotations

import functools
import importlib
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from grasp_ik_ros.core.contacts import Z_TOLERANCE, ContactSet
from grasp_ik_ros.errors import GraspIKError, InvalidContactsError
from grasp_ik_ros.ros.errors import MissingJointsError

POSE_ARRAY = 'geometry_msgs/msg/PoseArray'
POLYGON_STAMPED = 'geometry_msgs/msg/PolygonStamped'
JOINT_STATE = 'sensor_msgs/msg/JointState'
INT32_MULTI_ARRAY = 'std_msgs/msg/Int32MultiArray'
STRING = 'std_msgs/msg/String'

NS = 10**9


@dataclass(frozen=True)
class MessageTypes:
    """How one library builds messages.

    Attributes:
        lookup: the message class of a type name (``'geometry_msgs/msg/PoseArray'``).
        numbers: the value of a primitive sequence field (``float64[]``, ``int32[]``) from a typed
            numpy array.
    """

    lookup: Callable[[str], type]
    numbers: Callable[[np.ndarray], object]

    def new(self, msgtype: str, **fields):
        """A message of type ``msgtype`` with the given fields."""
        return self.lookup(msgtype)(**fields)


@functools.cache
def _rclpy_class(msgtype: str) -> type:
    package, kind, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


#: rclpy's message classes (their packages imported on first use); sequences as Python lists.
RCLPY = MessageTypes(_rclpy_class, np.ndarray.tolist)


# ------------------------------------------------------------------------------------------ stamps
def stamp_key(stamp) -> int:
    """A ``builtin_interfaces/Time`` as integer nanoseconds (exact; pairs messages by equal stamps)."""
    return int(stamp.sec) * NS + int(stamp.nanosec)


def stamp_to_seconds(stamp) -> float | None:
    """A ``builtin_interfaces/Time`` as seconds; None for the zero stamp ("not stamped")."""
    key = stamp_key(stamp)
    return None if key == 0 else key / NS


def format_stamp(stamp) -> str:
    """A stamp as ``'<sec>.<nanosec, 9 digits>'`` (exact, for messages and logs)."""
    return f'{int(stamp.sec)}.{int(stamp.nanosec):09d}'


def make_stamp(ns: int, types: MessageTypes = RCLPY):
    """A ``builtin_interfaces/Time`` of integer nanoseconds."""
    sec, nanosec = divmod(int(ns), NS)
    return types.new('builtin_interfaces/msg/Time', sec=sec, nanosec=nanosec)


def seconds_to_stamp(seconds: float | None, types: MessageTypes = RCLPY):
    """Seconds (>= 0, or None for the zero stamp) to a ``builtin_interfaces/Time``, to the nearest ns."""
    return make_stamp(0 if seconds is None else round(float(seconds) * NS), types)


def copy_stamp(stamp, types: MessageTypes = RCLPY):
    """A copy of a stamp (an echoed stamp never aliases the incoming message)."""
    return make_stamp(stamp_key(stamp), types)


def _header(stamp, frame_id: str, types: MessageTypes):
    return types.new('std_msgs/msg/Header', stamp=copy_stamp(stamp, types), frame_id=str(frame_id))


# ------------------------------------------------------------------------------------------ contacts
def normal_to_quaternion(normal) -> tuple[float, float, float, float]:
    """The orientation (x, y, z, w) whose x axis is the unit vector ``normal`` (2-D or 3-D).

    An in-plane normal gives the rotation about z by ``atan2(ny, nx)``; an out-of-plane one the
    shortest rotation from the x axis to it.
    """
    n = np.asarray(normal, dtype=float)
    if n.shape[0] == 2 or n[2] == 0.0:
        theta = math.atan2(float(n[1]), float(n[0]))
        return 0.0, 0.0, math.sin(0.5 * theta), math.cos(0.5 * theta)
    x, y, z = n / np.linalg.norm(n)
    q = np.array([0.0, -z, y, 1.0 + x])  # (x axis) x n, 1 + (x axis) . n; n is not -x since z != 0
    return tuple(float(v) for v in q / np.linalg.norm(q))


def quaternion_x_axis(q) -> np.ndarray:
    """X axis (..., 3) of the rotation of the quaternion(s) ``q`` (..., 4) = (x, y, z, w), normalized first."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y)], axis=-1)


def read_pose_array(msg, what: str = '') -> tuple[np.ndarray, np.ndarray]:
    """Contact points and outward normals of a ``PoseArray`` (the poses' positions and x axes).

    Args:
        msg: a ``geometry_msgs/msg/PoseArray``.
        what: words naming the message in errors (e.g. ``' of the contact set'``).

    Returns:
        ``(points (k, 3), normals (k, 3))``.

    Raises:
        InvalidContactsError: a NaN or infinite value, or a zero quaternion, naming the pose.
    """
    k = len(msg.poses)
    pts = np.array([[p.position.x, p.position.y, p.position.z] for p in msg.poses], dtype=float).reshape(k, 3)
    quat = np.array([[p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w] for p in msg.poses],
                    dtype=float).reshape(k, 4)
    bad = ~np.all(np.isfinite(pts), axis=1) | ~np.all(np.isfinite(quat), axis=1)
    if np.any(bad):
        raise InvalidContactsError(f'pose {int(np.argmax(bad))}{what} has a NaN or infinite value')
    norms = np.linalg.norm(quat, axis=1)
    if np.any(norms < 1e-6):
        raise InvalidContactsError(
            f'pose {int(np.argmin(norms))}{what} has a zero quaternion; its x axis must be the outward normal '
            '(give a unit quaternion, the rotation about z by atan2(ny, nx))')
    return pts, quaternion_x_axis(quat)


def _check_frame(frame_id: str, base_frame: str, what: str) -> str:
    frame = str(frame_id).removeprefix('/')
    if not frame:
        raise InvalidContactsError(f'{what} has no header.frame_id: set it to the robot base frame {base_frame!r} '
                                   '(the node does no TF lookups)')
    if frame != base_frame:
        raise InvalidContactsError(f'{what} is in frame {frame!r}, not the robot base frame {base_frame!r}: '
                                   'transform it first (the node does no TF lookups)')
    return frame


def pose_array_to_contacts(msg, base_frame: str = 'base_link', n_fingers: int | None = None, contour=None,
                           z_tolerance: float = Z_TOLERANCE, spatial: bool = False) -> ContactSet:
    """A ``PoseArray`` as a validated contact set (position = contact, x axis = outward normal).

    Args:
        msg: the contact set, in the robot base frame (a leading ``/`` is accepted).
        base_frame: the robot base frame; any other ``header.frame_id`` is refused.
        n_fingers: when given, the number of poses required (one per finger).
        contour: optional (k, 2) object contour to attach (see :func:`polygon_to_contour`).
        z_tolerance: largest accepted |z| of a point and of a normal (planar robots).
        spatial: keep the contacts in 3-D (a spatial robot, :attr:`Robot.spatial`).

    Returns:
        The contact set; ``stamp`` is the header stamp in seconds (None when zero), ``frame_id``
        the base frame.

    Raises:
        InvalidContactsError: empty, wrong count, wrong or missing frame, NaN, zero quaternion,
            off-plane point or normal, coincident contacts, bad contour; the message says which pose.
    """
    frame = _check_frame(msg.header.frame_id, base_frame, 'the contact set')
    k = len(msg.poses)
    if k == 0:
        raise InvalidContactsError('the contact set is empty (no poses): give one pose per finger, position = '
                                   'contact point, x axis = outward normal')
    if n_fingers is not None and k != n_fingers:
        raise InvalidContactsError(f'the contact set has {k} poses but the hand has {n_fingers} fingers: give '
                                   f'exactly {n_fingers} poses (one contact per finger)')
    pts, normals = read_pose_array(msg, ' of the contact set')
    try:
        return ContactSet.create(pts, normals, contour=contour, frame_id=frame,
                                 stamp=stamp_to_seconds(msg.header.stamp), z_tolerance=z_tolerance, spatial=spatial)
    except InvalidContactsError as exc:
        text = str(exc).replace('normals[', 'the x axis (normal) of pose ').replace('points[', 'pose ')
        raise InvalidContactsError(text) from None


def contacts_to_pose_array(contacts: ContactSet, stamp=None, types: MessageTypes = RCLPY):
    """A contact set as a ``PoseArray`` (the inverse of :func:`pose_array_to_contacts`).

    Args:
        contacts: the contact set.
        stamp: a ``builtin_interfaces/Time``; None uses ``contacts.stamp`` (zero when unset).
        types: the message library.

    Returns:
        The message, in ``contacts.frame_id``.
    """
    stamp = stamp if stamp is not None else seconds_to_stamp(contacts.stamp, types)
    poses = []
    for point, normal in zip(contacts.points, contacts.normals, strict=True):
        qx, qy, qz, qw = normal_to_quaternion(normal)
        z = float(point[2]) if point.shape[0] == 3 else 0.0
        poses.append(types.new('geometry_msgs/msg/Pose',
                               position=types.new('geometry_msgs/msg/Point', x=float(point[0]), y=float(point[1]), z=z),
                               orientation=types.new('geometry_msgs/msg/Quaternion', x=qx, y=qy, z=qz, w=qw)))
    return types.new(POSE_ARRAY, header=_header(stamp, contacts.frame_id, types), poses=poses)


# ------------------------------------------------------------------------------------------ contours
def read_polygon(msg) -> np.ndarray:
    """The vertices (k, 3) of a ``PolygonStamped``, as given.

    Raises:
        InvalidContactsError: fewer than 3 vertices, or a NaN or infinite coordinate.
    """
    pts = np.array([[p.x, p.y, p.z] for p in msg.polygon.points], dtype=float).reshape(-1, 3)
    if pts.shape[0] < 3:
        raise InvalidContactsError(f'the contour has {pts.shape[0]} vertices: a closed polygon needs at least 3')
    if not np.all(np.isfinite(pts)):
        bad = int(np.argwhere(~np.isfinite(pts))[0][0])
        raise InvalidContactsError(f'contour vertex {bad} has a NaN or infinite coordinate')
    return pts


def polygon_to_contour(msg, base_frame: str = 'base_link', z_tolerance: float = Z_TOLERANCE) -> np.ndarray:
    """The contour of a ``PolygonStamped`` as (k, 2) vertices, checked.

    Args:
        msg: the polygon, in the robot base frame.
        base_frame: the robot base frame.
        z_tolerance: largest accepted |z| of a vertex.

    Returns:
        (k, 2) vertices, as given (orientation and closing vertex are handled by
        :meth:`ContactSet.create`).

    Raises:
        InvalidContactsError: wrong frame, fewer than 3 vertices, a NaN or an off-plane vertex, or a
            polygon that encloses no area.
    """
    _check_frame(msg.header.frame_id, base_frame, 'the contour')
    pts = read_polygon(msg)
    off = np.abs(pts[:, 2]) > z_tolerance
    if np.any(off):
        i = int(np.argmax(off))
        raise InvalidContactsError(f'contour vertex {i} has z = {pts[i, 2]:.6g}, off the plane of this planar '
                                   f'robot (|z| must be <= {z_tolerance:g})')
    ContactSet.create([[0.0, 0.0]], [[1.0, 0.0]], contour=pts[:, :2])  # the polygon itself: area, orientation
    return np.ascontiguousarray(pts[:, :2])


def contour_to_polygon(contour, frame_id: str, stamp, types: MessageTypes = RCLPY):
    """A (k, 2) contour as a ``PolygonStamped`` (give it the contact set's stamp, so the node pairs them)."""
    point = types.lookup('geometry_msgs/msg/Point32')
    points = [point(x=float(x), y=float(y), z=0.0) for x, y in np.asarray(contour, dtype=float)]
    return types.new(POLYGON_STAMPED, header=_header(stamp, frame_id, types),
                     polygon=types.new('geometry_msgs/msg/Polygon', points=points))


# ------------------------------------------------------------------------------------------ joints
def joint_state_to_dict(msg, joint_names: Sequence[str]) -> dict[str, float]:
    """The robot's joint values from a ``JointState`` (other names are ignored).

    Args:
        msg: the joint state.
        joint_names: the robot's actuated joints; each must be present with a finite position.

    Returns:
        Joint name to position, for ``joint_names``.

    Raises:
        MissingJointsError: a robot joint is missing.
        GraspIKError: a name/position count mismatch, a duplicate name or a NaN.
    """
    names = list(msg.name)
    pos = np.asarray(msg.position, dtype=float).reshape(-1)
    if len(names) != pos.shape[0]:
        raise GraspIKError(f'the joint state has {len(names)} names but {pos.shape[0]} positions')
    if len(set(names)) != len(names):
        raise GraspIKError('a joint name appears twice in the joint state')
    missing = [j for j in joint_names if j not in names]
    if missing:
        raise MissingJointsError(names, missing, joint_names)
    index = {n: i for i, n in enumerate(names)}
    values = {j: float(pos[index[j]]) for j in joint_names}
    bad = [j for j, v in values.items() if not math.isfinite(v)]
    if bad:
        raise GraspIKError(f'joint {bad[0]!r} has a NaN or infinite position in the joint state')
    return values


def joints_to_joint_state(joint_names: Sequence[str], positions, stamp, frame_id: str = '',
                          types: MessageTypes = RCLPY):
    """Joint values as a ``JointState`` (positions only; ``frame_id`` '' by convention)."""
    empty = types.numbers(np.zeros(0, dtype=np.float64))
    return types.new(JOINT_STATE, header=_header(stamp, frame_id, types), name=[str(n) for n in joint_names],
                     position=types.numbers(np.asarray(positions, dtype=np.float64).reshape(-1)),
                     velocity=empty, effort=empty)


def result_to_joint_state(result, stamp, types: MessageTypes = RCLPY):
    """The solution of a :class:`~grasp_ik_ros.core.solver.SolveResult` as a ``JointState``.

    Args:
        result: a successful result.
        stamp: the solved contact set's stamp (echoed so callers match answers to questions).
        types: the message library.

    Returns:
        The message: the robot's actuated joints (URDF names, canonical order), positions only.
    """
    return joints_to_joint_state(result.joint_names, result.positions, stamp, types=types)


# ------------------------------------------------------------------------------------------ assignment
def assignment_from_msg(msg, n: int | None = None) -> tuple[int, ...]:
    """The finger assignment of an ``Int32MultiArray`` (``data[i]`` = contact of finger i).

    Args:
        msg: the message.
        n: when given, the number of fingers: the data must be a permutation of ``0..n-1``.

    Raises:
        GraspIKError: the data is not such a permutation.
    """
    data = tuple(int(v) for v in np.asarray(msg.data).tolist())
    if n is not None and sorted(data) != list(range(n)):
        raise GraspIKError(f'data {list(data)} is not a permutation of the contact indices 0..{n - 1} '
                           '(data[i] = contact held by finger i)')
    return data


def assignment_to_msg(assignment, types: MessageTypes = RCLPY):
    """A finger assignment as an ``Int32MultiArray``: ``layout.dim[0] = (label 'finger', size n, stride n)``."""
    data = np.asarray([int(a) for a in assignment], dtype=np.int32)
    dim = types.new('std_msgs/msg/MultiArrayDimension', label='finger', size=len(data), stride=len(data))
    return types.new(INT32_MULTI_ARRAY, layout=types.new('std_msgs/msg/MultiArrayLayout', dim=[dim], data_offset=0),
                     data=types.numbers(data))


# ------------------------------------------------------------------------------------------ status
def status_to_msg(body: dict, types: MessageTypes = RCLPY):
    """A status event as a ``String`` holding one JSON object (non-finite numbers become null)."""
    try:
        text = json.dumps(body, allow_nan=False, default=float)
    except ValueError:
        body = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in body.items()}
        text = json.dumps(body, default=str)
    return types.new(STRING, data=text)


def status_from_msg(msg) -> dict:
    """The JSON object of a status ``String`` (``{'raw': text}`` when it is not JSON)."""
    try:
        return json.loads(msg.data)
    except ValueError:
        return {'raw': msg.data}
