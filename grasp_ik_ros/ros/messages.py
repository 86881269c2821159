"""Conversions between ROS 2 messages and the solver's types (the node's thin translation layer).

Only standard interfaces are used. The conventions are those of the example bags
(:mod:`grasp_ik_ros.bags.examples_bag`), so a contact set published to the node and one recorded in a bag look
the same:

* ``geometry_msgs/PoseArray``: one pose per contact, ``header.frame_id`` = the robot's base frame;
  ``pose.position`` is the contact point (z = 0 within a tolerance); the pose's **x axis is the
  outward surface normal** (the orientation is the rotation about z by ``atan2(ny, nx)``; any
  non-zero quaternion is accepted, normalized, and its x axis must lie in the x-y plane).
* ``geometry_msgs/PolygonStamped``: the object's contour in the same frame (any orientation; at
  least 3 vertices; a repeated closing vertex is dropped).
* ``sensor_msgs/JointState``: joint values by URDF name (any order; other names are ignored).
* ``std_msgs/Int32MultiArray``: the finger assignment, ``data[i]`` = index of the contact held by
  finger ``i``; ``layout.dim[0] = (label 'finger', size n, stride n)``, ``data_offset`` 0.

A header stamp of zero means "not stamped" (``ContactSet.stamp`` is then None). Every refusal raises
:class:`~grasp_ik_ros.errors.InvalidContactsError` (or another :class:`~grasp_ik_ros.errors.GraspIKError`)
with a reason a person can act on.
"""

from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point, Point32, PolygonStamped, Pose, PoseArray, Quaternion
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, Int32MultiArray, MultiArrayDimension
from visualization_msgs.msg import Marker, MarkerArray

from grasp_ik_ros.bags.examples_bag import best_assignment, normal_to_quaternion, pose_array_contacts
from grasp_ik_ros.core.contacts import Z_TOLERANCE, ContactSet
from grasp_ik_ros.errors import GraspIKError, InvalidContactsError

_NS = 10**9

#: RGBA colours of the fingers in the markers (finger 1 = thumb first); further fingers cycle.
FINGER_COLOURS = ((0.90, 0.20, 0.20, 1.0), (0.20, 0.70, 0.25, 1.0), (0.20, 0.40, 0.90, 1.0))
#: Length (m) of the normal arrows in the markers.
NORMAL_ARROW_LENGTH = 0.03


# ------------------------------------------------------------------------------------------ stamps
def stamp_to_seconds(stamp) -> float | None:
    """A ``builtin_interfaces/Time`` as seconds; None for the zero stamp ("not stamped").

    Args:
        stamp: the message stamp (``sec``, ``nanosec``).

    Returns:
        Seconds, or None when both fields are zero.
    """
    sec, nanosec = int(stamp.sec), int(stamp.nanosec)
    if sec == 0 and nanosec == 0:
        return None
    return (sec * _NS + nanosec) / _NS


def stamp_key(stamp) -> int:
    """A stamp as integer nanoseconds (exact; used to pair messages by equal stamps).

    Args:
        stamp: a ``builtin_interfaces/Time``.

    Returns:
        ``sec * 1e9 + nanosec``.
    """
    return int(stamp.sec) * _NS + int(stamp.nanosec)


def seconds_to_stamp(seconds: float | None) -> Time:
    """Seconds to a ``builtin_interfaces/Time`` (None gives the zero stamp).

    Args:
        seconds: time in seconds, >= 0, or None.

    Returns:
        The stamp, rounded to the nearest nanosecond.
    """
    if seconds is None:
        return Time()
    ns = round(float(seconds) * _NS)
    sec, nanosec = divmod(ns, _NS)
    return Time(sec=int(sec), nanosec=int(nanosec))


def copy_stamp(stamp) -> Time:
    """A copy of a stamp (so an echoed stamp never aliases the incoming message).

    Args:
        stamp: a ``builtin_interfaces/Time``.

    Returns:
        A new ``Time`` with the same fields.
    """
    return Time(sec=int(stamp.sec), nanosec=int(stamp.nanosec))


def format_stamp(stamp) -> str:
    """A stamp as ``'<sec>.<nanosec, 9 digits>'`` (exact, for messages and logs).

    Args:
        stamp: a ``builtin_interfaces/Time``.

    Returns:
        The text.
    """
    return f'{int(stamp.sec)}.{int(stamp.nanosec):09d}'


# ------------------------------------------------------------------------------------------ input
def _check_frame(frame_id: str, base_frame: str, what: str) -> str:
    frame = str(frame_id)
    if frame.startswith('/'):
        frame = frame[1:]
    if not frame:
        raise InvalidContactsError(f'{what} has no header.frame_id: set it to the robot base frame {base_frame!r} '
                                   '(the node does no TF lookups)')
    if frame != base_frame:
        raise InvalidContactsError(f'{what} is in frame {frame!r}, not the robot base frame {base_frame!r}: '
                                   'transform it first (the node does no TF lookups)')
    return frame


def polygon_to_contour(msg: PolygonStamped, base_frame: str = 'base_link',
                       z_tolerance: float = Z_TOLERANCE) -> np.ndarray:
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
    pts = np.array([[p.x, p.y, p.z] for p in msg.polygon.points], dtype=float).reshape(-1, 3)
    if pts.shape[0] < 3:
        raise InvalidContactsError(f'the contour has {pts.shape[0]} vertices: a closed polygon needs at least 3')
    if not np.all(np.isfinite(pts)):
        bad = int(np.argwhere(~np.isfinite(pts))[0][0])
        raise InvalidContactsError(f'contour vertex {bad} has a NaN or infinite coordinate')
    off = np.abs(pts[:, 2]) > z_tolerance
    if np.any(off):
        i = int(np.argmax(off))
        raise InvalidContactsError(f'contour vertex {i} has z = {pts[i, 2]:.6g}, off the plane of this planar '
                                   f'robot (|z| must be <= {z_tolerance:g})')
    # Let ContactSet validate the polygon itself (area, orientation) with a dummy contact.
    ContactSet.create([[0.0, 0.0]], [[1.0, 0.0]], contour=pts[:, :2])
    return np.ascontiguousarray(pts[:, :2])


def pose_array_to_contacts(msg: PoseArray, base_frame: str = 'base_link', n_fingers: int | None = None,
                           contour=None, z_tolerance: float = Z_TOLERANCE) -> ContactSet:
    """A ``PoseArray`` (bag convention: position = contact, x axis = outward normal) as a contact set.

    Args:
        msg: the contact set, in the robot base frame.
        base_frame: the robot base frame; any other ``header.frame_id`` is refused.
        n_fingers: when given, the number of poses required (one per finger).
        contour: optional (k, 2) object contour to attach (see :func:`polygon_to_contour`).
        z_tolerance: largest accepted |z| of a point and of a normal.

    Returns:
        The validated contact set; ``stamp`` is the header stamp in seconds (None when zero),
        ``frame_id`` the base frame.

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
    try:
        pts, normals = pose_array_contacts(msg, ' of the contact set')
    except ValueError as exc:
        raise InvalidContactsError(str(exc)) from None
    try:
        return ContactSet.create(pts, normals, contour=contour, frame_id=frame,
                                 stamp=stamp_to_seconds(msg.header.stamp), z_tolerance=z_tolerance)
    except InvalidContactsError as exc:
        text = str(exc).replace('normals[', 'the x axis (normal) of pose ').replace('points[', 'pose ')
        raise InvalidContactsError(text) from None


def joint_state_to_dict(msg: JointState, joint_names) -> dict[str, float]:
    """The robot's joint values from a ``JointState`` (other names are ignored).

    Args:
        msg: the joint state.
        joint_names: the robot's actuated joints; each must be present with a finite position.

    Returns:
        Joint name to position, for ``joint_names``.

    Raises:
        GraspIKError: a name/position count mismatch, a duplicate name, a missing joint or a NaN.
    """
    names = list(msg.name)
    pos = np.asarray(msg.position, dtype=float).reshape(-1)
    if len(names) != pos.shape[0]:
        raise GraspIKError(f'the joint state has {len(names)} names but {pos.shape[0]} positions')
    if len(set(names)) != len(names):
        raise GraspIKError('a joint name appears twice in the joint state')
    missing = [j for j in joint_names if j not in names]
    if missing:
        raise GraspIKError(f'the joint state lacks the robot joints {missing} (it has {names}; the actuated '
                           f'joints are {list(joint_names)})')
    index = {n: i for i, n in enumerate(names)}
    values = {j: float(pos[index[j]]) for j in joint_names}
    bad = [j for j, v in values.items() if not math.isfinite(v)]
    if bad:
        raise GraspIKError(f'joint {bad[0]!r} has a NaN or infinite position in the joint state')
    return values


def assignment_from_msg(msg: Int32MultiArray) -> tuple[int, ...]:
    """The finger assignment of an ``Int32MultiArray`` (``data[i]`` = contact of finger i).

    Args:
        msg: the message.

    Returns:
        The assignment as a tuple of ints.
    """
    return tuple(int(v) for v in msg.data)


# ------------------------------------------------------------------------------------------ output
def contacts_to_pose_array(contacts: ContactSet, stamp=None) -> PoseArray:
    """A contact set as a ``PoseArray`` (the inverse of :func:`pose_array_to_contacts`).

    Args:
        contacts: the contact set.
        stamp: a ``builtin_interfaces/Time``; None uses ``contacts.stamp`` (zero when unset).

    Returns:
        The message, in ``contacts.frame_id``.
    """
    msg = PoseArray()
    msg.header.frame_id = contacts.frame_id
    msg.header.stamp = copy_stamp(stamp) if stamp is not None else seconds_to_stamp(contacts.stamp)
    for point, normal in zip(contacts.points, contacts.normals):
        qx, qy, qz, qw = normal_to_quaternion(normal)
        msg.poses.append(Pose(position=Point(x=float(point[0]), y=float(point[1]), z=0.0),
                              orientation=Quaternion(x=qx, y=qy, z=qz, w=qw)))
    return msg


def contour_to_polygon(contour, frame_id: str, stamp) -> PolygonStamped:
    """A (k, 2) contour as a ``PolygonStamped``.

    Args:
        contour: the vertices.
        frame_id: the frame (the robot base frame).
        stamp: a ``builtin_interfaces/Time`` (use the contact set's, so the node pairs them).

    Returns:
        The message.
    """
    msg = PolygonStamped()
    msg.header.frame_id = frame_id
    msg.header.stamp = copy_stamp(stamp)
    msg.polygon.points = [Point32(x=float(x), y=float(y), z=0.0) for x, y in np.asarray(contour, dtype=float)]
    return msg


def joints_to_joint_state(joint_names, positions, stamp, frame_id: str = '') -> JointState:
    """Joint values as a ``JointState`` (positions only).

    Args:
        joint_names: URDF joint names.
        positions: values, same order.
        stamp: the header stamp (a ``builtin_interfaces/Time``).
        frame_id: the header frame ('' by convention for joint states).

    Returns:
        The message.
    """
    msg = JointState()
    msg.header.stamp = copy_stamp(stamp)
    msg.header.frame_id = frame_id
    msg.name = [str(n) for n in joint_names]
    msg.position = [float(v) for v in positions]
    return msg


def result_to_joint_state(result, stamp) -> JointState:
    """The solution of a :class:`~grasp_ik_ros.core.solver.SolveResult` as a ``JointState``.

    Args:
        result: a successful result.
        stamp: the solved contact set's stamp (echoed so callers match answers to questions).

    Returns:
        The message: the robot's actuated joints (URDF names, canonical order), positions only.
    """
    return joints_to_joint_state(result.joint_names, result.positions, stamp)


def assignment_to_msg(assignment) -> Int32MultiArray:
    """A finger assignment as an ``Int32MultiArray`` (layout labelled ``'finger'``).

    Args:
        assignment: ``assignment[i]`` = index of the contact held by finger i.

    Returns:
        The message: ``layout.dim[0] = (label 'finger', size n, stride n)``, ``data_offset`` 0.
    """
    data = [int(a) for a in assignment]
    msg = Int32MultiArray()
    msg.layout.dim = [MultiArrayDimension(label='finger', size=len(data), stride=len(data))]
    msg.layout.data_offset = 0
    msg.data = data
    return msg


def _colour(rgba) -> ColorRGBA:
    r, g, b, a = rgba
    return ColorRGBA(r=float(r), g=float(g), b=float(b), a=float(a))


def _pt(xy) -> Point:
    return Point(x=float(xy[0]), y=float(xy[1]), z=0.0)


def result_to_markers(result, robot, contacts: ContactSet, stamp, frame_id: str | None = None,
                      ns: str = 'grasp_ik') -> MarkerArray:
    """RViz markers of a solved grasp: contacts, normals, fingers, palm, arm and contour.

    The first marker is a ``DELETEALL`` (so a latched array replaces the previous grasp); then, in
    namespaces ``<ns>/contacts`` (spheres, coloured by the finger that holds them), ``<ns>/normals``
    (arrows, outward), ``<ns>/fingers`` (a line from each finger's base to its tip), ``<ns>/palm``
    (the palm plate), ``<ns>/arm`` (base, elbow, wrist, palm) and ``<ns>/contour`` when known.

    Args:
        result: a successful :class:`~grasp_ik_ros.core.solver.SolveResult`.
        robot: the robot model (for FK).
        contacts: the solved contact set.
        stamp: the header stamp (the contact set's).
        frame_id: the frame; default ``robot.base_frame``.
        ns: namespace prefix.

    Returns:
        The marker array.
    """
    frame = frame_id or robot.base_frame
    q = np.asarray(result.positions, dtype=float)
    kin = robot.fk(q)
    assignment = list(result.assignment)
    holder = {c: i for i, c in enumerate(assignment)}
    markers = [Marker(action=Marker.DELETEALL)]
    markers[0].header.frame_id = frame
    markers[0].header.stamp = copy_stamp(stamp)

    def new(name: str, mid: int, kind: int, scale, rgba=(0.8, 0.8, 0.8, 1.0)) -> Marker:
        m = Marker()
        m.header.frame_id = frame
        m.header.stamp = copy_stamp(stamp)
        m.ns = f'{ns}/{name}'
        m.id = mid
        m.type = kind
        m.action = Marker.ADD
        m.pose.orientation.w = 1.0
        m.scale.x, m.scale.y, m.scale.z = (float(s) for s in scale)
        m.color = _colour(rgba)
        m.lifetime = Duration()
        m.frame_locked = False
        markers.append(m)
        return m

    spheres = new('contacts', 0, Marker.SPHERE_LIST, (0.012, 0.012, 0.012))
    for c, point in enumerate(contacts.points):
        spheres.points.append(_pt(point))
        spheres.colors.append(_colour(FINGER_COLOURS[holder.get(c, 0) % len(FINGER_COLOURS)]))
    for c, (point, normal) in enumerate(zip(contacts.points, contacts.normals)):
        arrow = new('normals', c, Marker.ARROW, (0.003, 0.006, 0.008), (1.0, 0.85, 0.1, 1.0))
        arrow.points = [_pt(point), _pt(point + NORMAL_ARROW_LENGTH * normal)]
    fingers = new('fingers', 0, Marker.LINE_LIST, (0.006, 0.0, 0.0))
    for i in range(robot.n_fingers):
        rgba = FINGER_COLOURS[i % len(FINGER_COLOURS)]
        fingers.points.extend([_pt(kin.bases[i]), _pt(kin.tips[i])])
        fingers.colors.extend([_colour(rgba), _colour(rgba)])
    x, y, phi = (float(v) for v in kin.palm)
    side = np.array([-math.sin(phi), math.cos(phi)]) * robot.palm_half_width
    centre = np.array([x, y])
    palm = new('palm', 0, Marker.LINE_STRIP, (0.01, 0.0, 0.0), (0.35, 0.35, 0.35, 1.0))
    palm.points = [_pt(centre - side), _pt(centre + side)]
    arm = new('arm', 0, Marker.LINE_STRIP, (0.02, 0.0, 0.0), (0.55, 0.55, 0.6, 1.0))
    arm.points = [_pt((0.0, 0.0)), _pt(kin.elbow_point), _pt(kin.wrist_point), _pt(centre)]
    if contacts.contour is not None:
        outline = new('contour', 0, Marker.LINE_STRIP, (0.003, 0.0, 0.0), (0.1, 0.1, 0.1, 1.0))
        outline.points = [_pt(v) for v in contacts.contour] + [_pt(contacts.contour[0])]
    return MarkerArray(markers=markers)


def fingertip_assignment(robot, joints: dict, contacts: ContactSet) -> tuple[tuple[int, ...], float]:
    """Which contact each finger holds in a configuration (teaching): fingertips matched to contacts.

    Args:
        robot: the robot model.
        joints: joint name to value (every actuated joint).
        contacts: the contact set.

    Returns:
        (assignment with ``assignment[i]`` = contact of finger i, largest fingertip-to-contact distance).
    """
    tips = robot.fk(robot.vector(joints)).tips
    return best_assignment(tips, contacts.points)
