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
* ``visualization_msgs/Marker`` of type ``TRIANGLE_LIST`` (11), action ``ADD``: the object's shape
  (3-D robots), a closed triangle mesh: every 3 consecutive ``points`` one triangle, counter-clockwise
  seen from outside (an all-inward mesh is turned outward), in ``header.frame_id``; ``scale`` (each
  > 0) then ``pose`` are applied to the points, as RViz draws them; equal points are welded.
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
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from grasp_ik_ros.core.contacts import Z_TOLERANCE, ContactSet
from grasp_ik_ros.core.shapes import MAX_TRIANGLES, Shape
from grasp_ik_ros.errors import GraspIKError, InvalidContactsError, InvalidShapeError, MissingJointsError

POSE_ARRAY = 'geometry_msgs/msg/PoseArray'
POLYGON_STAMPED = 'geometry_msgs/msg/PolygonStamped'
JOINT_STATE = 'sensor_msgs/msg/JointState'
INT32_MULTI_ARRAY = 'std_msgs/msg/Int32MultiArray'
STRING = 'std_msgs/msg/String'
MARKER = 'visualization_msgs/msg/Marker'
#: ``visualization_msgs/Marker`` type and action constants used for shapes.
TRIANGLE_LIST, MARKER_ADD = 11, 0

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


def peek_stamped_sequence(raw: bytes) -> tuple[int, int, int] | None:
    """``(sec, nanosec, length)`` of a serialized message that is a header then one sequence, undecoded.

    ``PoseArray`` (header, poses) and ``PolygonStamped`` (header, polygon.points) are laid out so in
    CDR: the node reads how many poses or vertices a message has before it pays for decoding them.

    Args:
        raw: the message as received (CDR, little or big endian, with its 4-byte encapsulation header).

    Returns:
        The header stamp and the sequence's length; None when ``raw`` is too short to hold them.
    """
    if len(raw) < 16:
        return None
    order = '<' if raw[1] & 1 else '>'
    sec, nanosec, frame_length = struct.unpack_from(f'{order}iII', raw, 4)
    at = 4 + (12 + frame_length + 3) // 4 * 4
    if at + 4 > len(raw):
        return None
    return sec, nanosec, struct.unpack_from(f'{order}I', raw, at)[0]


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

    Any finite quaternion that is not all zeros is accepted, whatever its norm (1e-300 or 1e300):
    it is scaled by its largest component before it is normalized, so nothing under- or overflows.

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
    largest = np.max(np.abs(quat), axis=1, initial=0.0)
    if np.any(largest == 0.0):
        raise InvalidContactsError(
            f'pose {int(np.argmin(largest))}{what} has a zero quaternion; its x axis must be the outward normal '
            '(give a unit quaternion, the rotation about z by atan2(ny, nx))')
    return pts, quaternion_x_axis(quat / largest[:, None])


def check_stamp(stamp, what: str) -> None:
    """Refuse a header stamp that is not a valid ``builtin_interfaces/Time`` since the epoch.

    Raises:
        InvalidContactsError: ``nanosec`` is not below 10^9, or ``sec`` is negative.
    """
    sec, nanosec = int(stamp.sec), int(stamp.nanosec)
    if not 0 <= nanosec < NS:
        raise InvalidContactsError(f'{what} has header.stamp.nanosec = {nanosec}: it must be in [0, 10^9) '
                                   '(builtin_interfaces/Time; carry whole seconds in sec)')
    if sec < 0:
        raise InvalidContactsError(f'{what} has header.stamp.sec = {sec}: stamps are times since the epoch '
                                   '(sec >= 0)')


def _check_frame(frame_id: str, base_frame: str, what: str) -> str:
    frame = str(frame_id).removeprefix('/')
    if not frame:
        raise InvalidContactsError(f'{what} has no header.frame_id: set it to the robot base frame {base_frame!r} '
                                   '(the node does no TF lookups)')
    if frame != base_frame:
        raise InvalidContactsError(f'{what} is in frame {frame!r}, not the robot base frame {base_frame!r}: '
                                   'transform it first (the node does no TF lookups)')
    return frame


def check_pose_count(k: int, n_fingers: int | None) -> None:
    """Refuse a contact set of ``k`` poses: none, or not one per finger (``n_fingers``, when given).

    Raises:
        InvalidContactsError: the reason, and what would be valid.
    """
    if k == 0:
        raise InvalidContactsError('the contact set is empty (no poses): give one pose per finger, position = '
                                   'contact point, x axis = outward normal')
    if n_fingers is not None and k != n_fingers:
        raise InvalidContactsError(f'the contact set has {k} poses but the hand has {n_fingers} fingers: give '
                                   f'exactly {n_fingers} poses (one contact per finger)')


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
        InvalidContactsError: empty, wrong count, wrong or missing frame, invalid stamp, NaN, zero
            quaternion, off-plane point or normal, coincident contacts, bad contour; the message says
            which pose.
    """
    frame = _check_frame(msg.header.frame_id, base_frame, 'the contact set')
    check_stamp(msg.header.stamp, 'the contact set')
    check_pose_count(len(msg.poses), n_fingers)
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
    """The contour of a ``PolygonStamped`` as (k, 2) checked vertices (see :func:`read_contour`)."""
    return read_contour(msg, base_frame, z_tolerance)[0]


def read_contour(msg, base_frame: str = 'base_link', z_tolerance: float = Z_TOLERANCE) -> tuple[np.ndarray, str]:
    """The contour of a ``PolygonStamped``, checked as :meth:`ContactSet.create` checks one, and a note.

    Args:
        msg: the polygon, in the robot base frame.
        base_frame: the robot base frame.
        z_tolerance: largest accepted |z| of a vertex.

    Returns:
        ``(vertices (k, 2), note)``: a simple counter-clockwise polygon without a closing vertex,
        resampled to :data:`~grasp_ik_ros.core.contacts.MAX_CONTOUR_VERTICES` when it has more (the
        note then says so; '' otherwise).

    Raises:
        InvalidContactsError: wrong frame, invalid stamp, fewer than 3 vertices, a NaN or an off-plane
            vertex, a polygon that crosses itself or encloses no area.
    """
    _check_frame(msg.header.frame_id, base_frame, 'the contour')
    check_stamp(msg.header.stamp, 'the contour')
    pts = read_polygon(msg)
    off = np.abs(pts[:, 2]) > z_tolerance
    if np.any(off):
        i = int(np.argmax(off))
        raise InvalidContactsError(f'contour vertex {i} has z = {pts[i, 2]:.6g}, off the plane of this planar '
                                   f'robot (|z| must be <= {z_tolerance:g})')
    checked = ContactSet.create([[0.0, 0.0]], [[1.0, 0.0]], contour=pts[:, :2])  # the polygon alone
    return checked.contour, checked.meta.get('contour_note', '')


def contour_to_polygon(contour, frame_id: str, stamp, types: MessageTypes = RCLPY):
    """A (k, 2) contour as a ``PolygonStamped`` (give it the contact set's stamp, so the node pairs them)."""
    point = types.lookup('geometry_msgs/msg/Point32')
    points = [point(x=float(x), y=float(y), z=0.0) for x, y in np.asarray(contour, dtype=float)]
    return types.new(POLYGON_STAMPED, header=_header(stamp, frame_id, types),
                     polygon=types.new('geometry_msgs/msg/Polygon', points=points))


# ------------------------------------------------------------------------------------------ shapes
def shape_from_marker(msg) -> Shape:
    """The object shape of a ``visualization_msgs/Marker`` TRIANGLE_LIST, in the marker's frame.

    The marker's ``scale`` and then its ``pose`` are applied to the points (as RViz draws them).

    Raises:
        InvalidShapeError: another marker type or action, no frame, an invalid stamp, a scale not > 0,
            a zero quaternion, a NaN, or a mesh that is not closed, consistently oriented and free of
            degenerate triangles (the message names the triangle or edge).
    """
    if int(msg.type) != TRIANGLE_LIST or int(msg.action) != MARKER_ADD:
        raise InvalidShapeError(f'the shape marker has type {int(msg.type)}, action {int(msg.action)}: give a '
                                f'TRIANGLE_LIST ({TRIANGLE_LIST}) with action ADD ({MARKER_ADD})')
    frame = str(msg.header.frame_id).removeprefix('/')
    if not frame:
        raise InvalidShapeError('the shape marker has no header.frame_id: set it to the frame of the contacts')
    try:
        check_stamp(msg.header.stamp, 'the shape marker')
    except InvalidContactsError as exc:
        raise InvalidShapeError(str(exc)) from None
    scale = np.array([msg.scale.x, msg.scale.y, msg.scale.z], dtype=float)
    if not np.all(np.isfinite(scale)) or np.any(scale <= 0.0):
        raise InvalidShapeError(f'the shape marker has scale {scale.tolist()}: each must be > 0 (1, 1, 1 for '
                                'points in metres)')
    o, p = msg.pose.orientation, msg.pose.position
    q = np.array([o.x, o.y, o.z, o.w], dtype=float)
    t = np.array([p.x, p.y, p.z], dtype=float)
    with np.errstate(over='ignore', invalid='ignore'):
        length = float(np.linalg.norm(q))
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(t))) or not 1e-9 < length < 1e150:
        raise InvalidShapeError('the shape marker has a NaN pose or a zero (or overflowing) quaternion: give a finite '
                                'position and a unit quaternion (identity: w = 1)')
    x, y, z, w = q / length
    rotation = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                         [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                         [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    if len(msg.points) > 3 * MAX_TRIANGLES:  # before any array is made of them
        raise InvalidShapeError(f'the shape marker has {len(msg.points)} points, {len(msg.points) // 3} triangles; at '
                                f'most {MAX_TRIANGLES} are accepted (MAX_TRIANGLES): simplify the mesh')
    points = np.array([[pt.x, pt.y, pt.z] for pt in msg.points], dtype=float).reshape(-1, 3)
    with np.errstate(over='ignore', invalid='ignore'):  # an overflow is refused as a non-finite vertex
        placed = (points * scale) @ rotation.T + t
    return Shape.from_triangle_list(placed, frame)


def marker_from_shape(shape: Shape, stamp=None, types: MessageTypes = RCLPY, ns: str = 'shape', marker_id: int = 0,
                      color: tuple[float, float, float, float] = (0.6, 0.6, 0.65, 0.8)):
    """A shape as a ``visualization_msgs/Marker`` TRIANGLE_LIST in its frame (identity pose, scale 1).

    Give it the contact set's stamp, so the node pairs them. Every field is set (rosbags' messages have
    no defaults).
    """
    stamp = stamp if stamp is not None else make_stamp(0, types)
    point = types.lookup('geometry_msgs/msg/Point')
    empty = types.numbers(np.zeros(0, dtype=np.uint8))
    return types.new(
        MARKER, header=_header(stamp, shape.frame_id, types), ns=str(ns), id=int(marker_id), type=TRIANGLE_LIST,
        action=MARKER_ADD,
        pose=types.new('geometry_msgs/msg/Pose', position=types.new('geometry_msgs/msg/Point', x=0.0, y=0.0, z=0.0),
                       orientation=types.new('geometry_msgs/msg/Quaternion', x=0.0, y=0.0, z=0.0, w=1.0)),
        scale=types.new('geometry_msgs/msg/Vector3', x=1.0, y=1.0, z=1.0),
        color=types.new('std_msgs/msg/ColorRGBA', r=float(color[0]), g=float(color[1]), b=float(color[2]),
                        a=float(color[3])),
        lifetime=types.new('builtin_interfaces/msg/Duration', sec=0, nanosec=0), frame_locked=False,
        points=[point(x=float(a), y=float(b), z=float(c)) for a, b, c in shape.triangle_list()], colors=[],
        texture_resource='',
        texture=types.new('sensor_msgs/msg/CompressedImage', header=_header(make_stamp(0, types), '', types),
                          format='', data=empty),
        uv_coordinates=[], text='', mesh_resource='',
        mesh_file=types.new('visualization_msgs/msg/MeshFile', filename='', data=empty),
        mesh_use_embedded_materials=False)


#: ``visualization_msgs/Marker`` types an obstacle may be, and the other actions a MarkerArray may hold.
CUBE, SPHERE, CYLINDER = 1, 2, 3
MARKER_DELETE, MARKER_DELETEALL = 2, 3


def obstacle_from_marker(msg, base_frame: str) -> Shape:
    """An obstacle from a Marker in ``base_frame``: a CUBE, CYLINDER, SPHERE or TRIANGLE_LIST.

    A CUBE is a box of ``scale``, a CYLINDER of diameter ``scale.x`` = ``scale.y`` and length
    ``scale.z`` along its z, a SPHERE an ellipsoid of diameters ``scale``, at ``pose``; a
    TRIANGLE_LIST as :func:`shape_from_marker` reads it.

    Raises:
        InvalidShapeError: another type, another frame, a scale not > 0, a NaN or zero-quaternion pose.
    """
    kind = int(msg.type)
    frame = str(msg.header.frame_id).removeprefix('/')
    if frame != base_frame:
        raise InvalidShapeError(f'it is in frame {frame!r}: give obstacles in the base frame {base_frame!r}')
    if kind == TRIANGLE_LIST:
        return shape_from_marker(msg)
    if kind not in (CUBE, SPHERE, CYLINDER):
        raise InvalidShapeError(f'type {kind} is not an obstacle: give a CUBE ({CUBE}), SPHERE ({SPHERE}), '
                                f'CYLINDER ({CYLINDER}) or TRIANGLE_LIST ({TRIANGLE_LIST})')
    scale = np.array([msg.scale.x, msg.scale.y, msg.scale.z], dtype=float)
    if not np.all(np.isfinite(scale)) or np.any(scale <= 0.0):
        raise InvalidShapeError(f'scale {scale.tolist()}: each must be > 0 (the size in metres)')
    o, p = msg.pose.orientation, msg.pose.position
    q = np.array([o.x, o.y, o.z, o.w], dtype=float)
    t = np.array([p.x, p.y, p.z], dtype=float)
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(t))) or not 1e-9 < float(np.linalg.norm(q)) < 1e150:
        raise InvalidShapeError('a NaN pose or a zero quaternion: give a finite position and a unit quaternion')
    from grasp_ik_ros.core.shapes import pose_matrix

    pose = pose_matrix(t, q / np.linalg.norm(q))
    if kind == CUBE:
        return Shape.box(scale, pose, frame_id=frame)
    if kind == CYLINDER:
        if abs(scale[0] - scale[1]) > 1e-9 * scale[0]:
            raise InvalidShapeError(f'a CYLINDER obstacle needs scale.x = scale.y (its diameter), got {scale.tolist()}')
        return Shape.cylinder(0.5 * scale[0], scale[2], pose, frame_id=frame)
    return Shape.ellipsoid(0.5 * scale, pose, frame_id=frame)


def obstacles_from_marker_array(msg, base_frame: str) -> tuple[tuple, tuple[str, ...], list[str]]:
    """``(shapes, names 'ns/id', refusals)`` of a MarkerArray: the whole set of obstacles.

    Markers with action DELETE or DELETEALL are dropped; a bad marker is refused with its reason
    (``'ns/id: ...'``), the others kept.
    """
    shapes, names, refused = [], [], []
    for marker in msg.markers:
        name = f'{marker.ns}/{int(marker.id)}'
        if int(marker.action) in (MARKER_DELETE, MARKER_DELETEALL):
            continue
        try:
            shapes.append(obstacle_from_marker(marker, base_frame))
        except InvalidShapeError as exc:
            refused.append(f'obstacle {name} refused: {exc}')
            continue
        names.append(name)
    return tuple(shapes), tuple(names), refused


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
