"""Reading grasp examples from rosbag2 bags (MCAP or sqlite3) with ``rosbags``; the bag convention.

Only standard ROS 2 message types are used, so ``ros2 bag info/play`` and Foxglove open the
bags. The bag code imports no rclpy: it works where ROS is not installed. The message fields are
read and written by :mod:`grasp_ik_ros.messages`, the same functions as the node's.

Bag convention
--------------
One example is a group of messages that share the same ``header.stamp`` (our writer also logs
every message of an example at that time, in nanoseconds). Topic names are the defaults of
:class:`~grasp_ik_ros.bags.topics.BagTopics`; each can be renamed there. Where a bag lacks one, the name the
node listens on is read instead (``/contact_points``, ``/object_contour``, ``/joint_states``,
``/grasp_ik_node/shape``): ``ros2 bag record`` of a teaching session's inputs loads as it is.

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
    ``name`` and ``position`` of the robot's actuated joints (``Robot.joint_names``, any
    order; other names, such as the mimic joint, are ignored). When the bag has no such
    topic, ``/joint_states`` is used if present (``BagTopics.joint_states_fallbacks``).
``/grasp_examples/assignment`` -- ``std_msgs/msg/Int32MultiArray`` (optional)
    ``data[i]`` is the index of the contact held by finger ``i`` (fingers in the robot's
    finger order); layout ``dim[0] = (label 'finger', size n, stride n)``, ``data_offset`` 0.
``/grasp_examples/shape`` -- ``visualization_msgs/msg/Marker`` (optional; spatial robots)
    The object's closed triangle mesh as a TRIANGLE_LIST (:func:`grasp_ik_ros.messages.shape_from_marker`) in
    the contact set's frame; paired like the contour. For a spatial robot (:attr:`Robot.spatial`)
    the contacts are read in 3-D (``pose.position`` with z; the pose's x axis any 3-D outward
    normal) with the shape attached (its volume centroid the centre of mass); a shape farther than
    5 mm from a contact, in another frame, or not a closed mesh skips that example with the reason.
    The base frame is then the robot's (``Robot.base_frame``, e.g. ``panda_link0``).
``/grasp_examples/info`` -- ``std_msgs/msg/String`` (optional)
    A JSON object with the example's provenance: ``"id"``, ``"object_name"``,
    ``"object_class"``; ``"extra"`` (free-form JSON, :attr:`Example.extra`); and
    ``"exact"``: float64 copies of what the standard messages carry with rounding (:mod:`grasp_ik_ros.bags.info`)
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
  (:meth:`Robot.fingertips`) are matched to the contacts with the least total distance (each
  finger the contact nearest its tip when that is a one-to-one choice); a contact set whose
  fingertips are then farther than :data:`FK_WARN_DISTANCE` from it is skipped with the reason
  (the hand did not hold it: a recording of a perception pipeline's contacts between grasps).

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


Writing: :mod:`grasp_ik_ros.bags.writer`.
"""

from __future__ import annotations

import bisect
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from grasp_ik_ros import messages
from grasp_ik_ros.bags import bag_cache
from grasp_ik_ros.bags import topics as bag_topics
from grasp_ik_ros.bags.files import find_bags
from grasp_ik_ros.bags.info import apply_exact, decode_info
from grasp_ik_ros.bags.topics import BASE_FRAME, FALLBACK_KEYS, BagTopics, format_time, ns_to_stamp, stamp_to_ns
from grasp_ik_ros.core.contacts import CONTOUR_CONTACT_TOLERANCE, ContactSet
from grasp_ik_ros.core.example import Example, ExampleSource
from grasp_ik_ros.core.robot import Robot
from grasp_ik_ros.errors import BagError, GraspIKError, InvalidParameterError, MissingJointsError
from grasp_ik_ros.messages import INT32_MULTI_ARRAY, JOINT_STATE, MARKER, NS, POLYGON_STAMPED, POSE_ARRAY, STRING

#: Default pairing tolerance (s) between a contact set and a streamed joint state / contour.
DEFAULT_TOLERANCE = 0.05
#: A contact set without an assignment whose paired joint state puts a fingertip farther than this (m) from its
#: contact is no example (the hand does not hold it; the node's teach_tolerance default too).
FK_WARN_DISTANCE = 0.005
#: Padding after a CDR payload that is ignored (rclpy's serialize_message emits some).
MAX_TRAILING_BYTES = 8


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


def _deserialize(raw: bytes, msgtype: str):
    """CDR bytes to a rosbags message; tolerates up to 8 bytes of trailing padding (rclpy/Fast-DDS)."""
    store = bag_topics.TYPESTORE
    try:
        return store.deserialize_cdr(raw, msgtype)
    except Exception as exc:
        if 'size mismatch' not in str(exc):
            raise
        msgdef = store.get_msgdef(msgtype)
        little = bool(raw[1])
        func = msgdef.deserialize_cdr_le if little else msgdef.deserialize_cdr_be
        message, pos = func(memoryview(raw)[4:], 0, msgdef.cls, store)
        if len(raw) - (pos + 4) > MAX_TRAILING_BYTES:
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
    pts, normals = messages.read_pose_array(msg)
    return frame, pts, normals


def _decode_contour(msg):
    return msg.header.frame_id, messages.read_polygon(msg)


def _decode_shape(msg):
    try:
        return messages.shape_from_marker(msg)
    except GraspIKError as exc:
        raise ValueError(f'the shape is unusable: {exc}') from None


def _decode_joint_state(msg, joint_names) -> dict[str, float]:
    try:
        return messages.joint_state_to_dict(msg, joint_names)
    except MissingJointsError as exc:
        raise ValueError(f"names {exc.names} lack the robot joints {exc.missing} (the robot's actuated joints "
                         f'are {exc.joint_names})') from None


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


def fingertip_assignment(robot: Robot, q, points) -> tuple[tuple[int, ...], float]:
    """Which contact each finger holds at joint vector ``q``: its fingertip matched by :func:`best_assignment`.

    Args:
        robot: the robot (its fingertips by forward kinematics).
        q: (m,) joint vector, ``robot.joint_names`` order.
        points: (n, d) contact points.

    Returns:
        (assignment with ``assignment[i]`` = contact of finger i, largest fingertip-to-contact distance).
    """
    return best_assignment(robot.fingertips(np.asarray(q, dtype=float)).points, points)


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
        self.derived = 0  # examples whose assignment was derived by the robot's forward kinematics

    def fail(self, message: str) -> BagError:
        return BagError(f'bag {self.bag}: {message}')

    def _open(self):
        from rosbags.rosbag2 import Reader

        try:
            reader = Reader(self.bag)
            reader.open()
        except Exception as exc:  # rosbags raises ReaderError, FileNotFoundError, apsw and struct errors
            raise self.fail(f'cannot open it ({type(exc).__name__}: {exc}); it may be truncated or corrupt, '
                            'or not a rosbag2 bag') from exc
        return reader

    def _resolve(self, reader) -> dict[str, tuple[str, list]]:
        by_topic: dict[str, list] = {}
        for conn in reader.connections:
            by_topic.setdefault(conn.topic, []).append(conn)
        listing = ', '.join(f'{t} ({by_topic[t][0].msgtype})' for t in sorted(by_topic)) or 'no topics'
        expected = self.topics.expected()
        named = {}  # each topic of the convention as the bag names it (a fallback name when it lacks its own)
        for key in FALLBACK_KEYS:
            own = getattr(self.topics, key)
            named[key] = own
            if own and own not in by_topic:
                named[key] = next((t for t in self.topics.fallbacks(key) if t in by_topic and t not in expected),
                                  own)
                if named[key] != own:
                    expected[named[key]] = expected.pop(own)
        js_topic = named['joint_states']
        if not any(t in by_topic for t in expected):
            raise self.fail(f'it has none of the expected topics ({", ".join(expected)}); it has {listing}. '
                            'If the topics are named differently, map them (BagTopics)')
        chosen: dict[str, tuple[str, list]] = {}
        for topic, msgtype in expected.items():
            conns = by_topic.get(topic, [])
            wrong = sorted({c.msgtype for c in conns if c.msgtype != msgtype})
            if wrong:
                raise self.fail(f'topic {topic} has messages of type {", ".join(wrong)}, but the convention '
                                f'expects {msgtype}; map the topic names (BagTopics) if this is another topic')
            if conns:
                chosen[msgtype] = (topic, conns)
        for msgtype, name in ((POSE_ARRAY, 'contacts'), (JOINT_STATE, 'joint_states')):
            if msgtype not in chosen:
                topic = js_topic if msgtype == JOINT_STATE else named['contacts']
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
                stamp = messages.stamp_key(msg.header.stamp) or log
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
        assignments = self._records(INT32_MULTI_ARRAY, raw, lambda m: messages.assignment_from_msg(m, n), False)
        infos = self._records(STRING, raw, decode_info, False)
        shapes = sorted(self._records(MARKER, raw, _decode_shape, True), key=lambda r: r.stamp)
        valid_shapes = [r for r in shapes if not r.error]
        shape_stamps = [r.stamp for r in valid_shapes]
        shape_exact: dict[int, list[_Record]] = {}
        for r in shapes:
            shape_exact.setdefault(r.stamp, []).append(r)
        spatial = bool(getattr(self.robot, 'spatial', False))
        js_topic = topic_of[JOINT_STATE]
        if not contacts:
            self.warnings.append(f'bag {self.bag}: no messages on {topic_of[POSE_ARRAY]}: no examples')
            return []
        if not joint_states:
            raise self.fail(f"topic {js_topic} has no messages: the examples' joint values are missing")
        if all(r.error for r in joint_states):
            decoded = [r for r in joint_states if not r.error.startswith('cannot decode')]
            if decoded:
                raise self.fail(f'joint names on {js_topic} do not match the robot: {decoded[0].error}')
            raise self.fail(f'no message on {js_topic} can be decoded: {joint_states[0].error}')
        bad_js = sum(1 for r in joint_states if r.error)
        if bad_js:
            first = next(r for r in joint_states if r.error)
            self.warnings.append(f'bag {self.bag}: {bad_js} of {len(joint_states)} messages on {js_topic} '
                                 f'are unusable (first at {format_time(first.stamp)}: {first.error})')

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
                where = format_time(t if at is None else at)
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
                    skip(js_topic, f'no usable joint state within {self.tol_ns / NS:g} s of the contact set '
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
            # shape (spatial examples), paired like the contour
            shape = None
            if MARKER in topic_of:
                exact = shape_exact.get(t)
                srec = None
                if exact:
                    srec = next((r for r in exact if not r.error), None)
                    if srec is None:
                        skip(topic_of[MARKER], exact[0].error)
                        continue
                else:
                    srec = self._nearest(valid_shapes, shape_stamps, t, at_or_before=True)
                if srec is not None:
                    shape = srec.value
                    if shape.frame_id != rec.value[0]:
                        skip(topic_of[MARKER], f"frame_id {shape.frame_id!r} differs from the contact set's "
                                               f'{rec.value[0]!r}')
                        continue
                    if not spatial:
                        shape = None  # a planar robot reads the contacts only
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
                cs = ContactSet.create(pts, normals, contour=contour, frame_id=frame, stamp=ns_to_stamp(t),
                                       spatial=spatial, shape=shape,
                                       contour_tolerance=CONTOUR_CONTACT_TOLERANCE if shape is not None else None)
            except GraspIKError as exc:
                skip(ctopic, str(exc))
                continue
            cs, agreed = apply_exact(cs, info.get('exact'), contour)
            disagree += not agreed
            if arec is not None:
                assignment = arec.value
            else:
                try:
                    q = np.array([joints[j] for j in self.joint_names], dtype=float)
                    assignment, dmax = fingertip_assignment(self.robot, q, cs.points)
                except Exception as exc:  # the robot's own error, reported with the example
                    skip(js_topic, f'forward kinematics failed: {exc}')
                    continue
                if dmax > FK_WARN_DISTANCE:  # (a recording's contact set while the hand was elsewhere)
                    skip(js_topic, f'the hand does not hold these contacts: at the paired joint state a fingertip '
                                   f'is {dmax * 1e3:.3g} mm from its contact (more than {FK_WARN_DISTANCE * 1e3:g} mm)')
                    far.append(dmax)
                    continue
                derived += 1
            source = ExampleSource(id=info.get('id') or f'{self.label}:{index}',
                                   object_name=info.get('object_name', ''),
                                   object_class=info.get('object_class', ''),
                                   bag=str(self.bag.absolute()), stamp=ns_to_stamp(t))
            examples.append(Example(cs, tuple(assignment), dict(joints), source, dict(info.get('extra', {}))))

        self.derived = derived
        if derived:
            self.notes.append(f'bag {self.bag}: the assignment of {derived} example(s) was derived by '
                              'forward kinematics (no assignment message)')
        if far:
            self.warnings.append(f'bag {self.bag}: {len(far)} contact set(s) without an assignment skipped: at the '
                                 f'paired joint state a fingertip is farther than {FK_WARN_DISTANCE * 1000:g} mm from '
                                 f'its contact (closest {min(far) * 1000:.3g} mm; a recording of contacts while the '
                                 'hand was elsewhere, or the joint-state pairing tolerance)')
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


def load_examples(path, robot, topics: BagTopics | None = None, tolerance: float = DEFAULT_TOLERANCE,
                  base_frame: str | None = None) -> LoadReport:
    """Read grasp examples from a bag, a bare ``.mcap``/``.db3`` file, or a folder of bags.

    Args:
        path: a rosbag2 bag directory, a storage file, or a folder searched for bags.
        robot: the robot; uses ``robot.joint_names``, ``robot.finger_names`` and
            :meth:`Robot.fingertips` (to derive a missing assignment).
        topics: topic names (defaults: :class:`BagTopics`).
        tolerance: largest time difference (s) for pairing a contact set with a joint state, a
            contour, an assignment or an info message that has not the same stamp.
        base_frame: the frame the contact sets must be expressed in (None: the robot's
            ``base_frame``, else ``base_link``).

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
    if base_frame is None:
        base_frame = str(getattr(robot, 'base_frame', '') or BASE_FRAME)
    report = LoadReport()
    seen: dict[str, Path] = {}
    for bag in find_bags(path):
        loader = _BagLoader(bag, robot, topics, stamp_to_ns(tolerance), base_frame)
        examples = bag_cache.load(loader)  # the bag's examples as read before, or read now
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
