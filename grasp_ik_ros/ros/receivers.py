"""The node's input receivers: contact sets, contours, shapes and joint states taken from their topics.

:class:`InputReceivers` is a mixin of :class:`~grasp_ik_ros.ros.node.GraspIKNode`: each callback
checks a message's size before it is decoded (contacts, contours, shapes arrive undecoded), converts
it, and keeps it in the node's buffers (:mod:`grasp_ik_ros.ros.inputs`); a refused message is
remembered as refused, logged and reported in ``~/status``. The node provides the buffers, its lock,
its counters, its outbox and ``_publish_status``.
"""

from __future__ import annotations

import time
from functools import partial

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PolygonStamped, PoseArray
from rclpy.serialization import deserialize_message
from visualization_msgs.msg import Marker

from grasp_ik_ros import messages
from grasp_ik_ros.core.contacts import MAX_CONTACTS, ContactSet
from grasp_ik_ros.errors import GraspIKError
from grasp_ik_ros.ros.inputs import Query
from grasp_ik_ros.ros.intake import Arrival

#: Most vertices a contour message may have (larger ones are refused before they are decoded; the
#: solver resamples a contour to :data:`~grasp_ik_ros.core.contacts.MAX_CONTOUR_VERTICES`).
MAX_CONTOUR_MESSAGE_VERTICES = 100_000
#: Largest shape message (bytes) the node decodes: 200 000 triangles of 3 points of 24 bytes, and the rest.
MAX_SHAPE_MESSAGE_BYTES = 200_000 * 3 * 24 + 65_536


class InputReceivers:
    """The input callbacks of the node (a mixin; see the module docstring)."""

    def _receive_contour(self, raw: bytes, arrival: Arrival | None = None) -> None:
        self._intake_stats.add('contour', arrival)
        peek = messages.peek_stamped_sequence(raw)
        if peek is not None and peek[2] > MAX_CONTOUR_MESSAGE_VERTICES:
            self._refuse_contour(Time(sec=peek[0], nanosec=peek[1]), (
                f'it has {peek[2]} vertices, more than the {MAX_CONTOUR_MESSAGE_VERTICES} the node reads: simplify '
                'it (contours are resampled to 512 vertices anyway)'))
            return
        self.handle_contour(deserialize_message(raw, PolygonStamped))

    def handle_contour(self, msg) -> None:
        """Keep a contour for pairing (a refused one is remembered as refused, logged and reported in ``~/status``)."""
        stamp = messages.copy_stamp(msg.header.stamp)
        try:
            contour, note = messages.read_contour(msg, self._robot.base_frame, float(self._value('z_tolerance')))
        except GraspIKError as exc:
            self._refuse_contour(stamp, str(exc))
            return
        self._contours.add(stamp, contour, note)

    def _refuse_contour(self, stamp, reason: str, what: str = 'contour') -> None:
        stamp = messages.copy_stamp(stamp)
        (self._shapes if what == 'shape' else self._contours).refuse(stamp, reason)
        text = f'refused the {what} at stamp {messages.format_stamp(stamp)}: {reason}'
        self._publish_status('refused', False, text, stamp=stamp, log=text)

    def _receive_shape(self, raw: bytes, arrival: Arrival | None = None) -> None:
        self._intake_stats.add('shape', arrival)
        peek = messages.peek_stamped_sequence(raw)
        if len(raw) > MAX_SHAPE_MESSAGE_BYTES and peek is not None:
            self._refuse_contour(Time(sec=peek[0], nanosec=peek[1]), f'it has {len(raw)} bytes, more than the '
                                 f'{MAX_SHAPE_MESSAGE_BYTES} the node reads: simplify the mesh', 'shape')
            return
        self.handle_shape(deserialize_message(raw, Marker))

    def handle_shape(self, msg) -> None:
        """Keep a shape (Marker TRIANGLE_LIST) for pairing; a refused one is remembered as refused and reported."""
        stamp = messages.copy_stamp(msg.header.stamp)
        try:
            self._shapes.add(stamp, messages.shape_from_marker(msg))
        except GraspIKError as exc:
            self._refuse_contour(stamp, str(exc), 'shape')

    def _receive_contacts(self, raw: bytes, arrival: Arrival | None = None) -> None:
        self._intake_stats.add('contacts', arrival)
        peek = messages.peek_stamped_sequence(raw)
        if peek is not None and peek[2] > MAX_CONTACTS:
            try:
                messages.check_pose_count(peek[2], self._robot.n_fingers)
            except GraspIKError as exc:
                self._keep_contacts(Time(sec=peek[0], nanosec=peek[1]), None, str(exc), arrival)
                return
        self.handle_contacts(deserialize_message(raw, PoseArray), arrival)

    def handle_contacts(self, msg, arrival: Arrival | None = None) -> None:
        """Convert and keep a contact set (``arrival``: when it was published and taken); queue it for auto_solve."""
        try:
            contacts = messages.pose_array_to_contacts(
                msg, self._robot.base_frame, self._robot.n_fingers,
                z_tolerance=float(self._value('z_tolerance')), spatial=self._robot.spatial)
            error = ''
        except GraspIKError as exc:
            contacts, error = None, str(exc)
        except Exception as exc:  # anything unexpected in the conversion: refuse, keep serving
            contacts, error = None, f'cannot read the contact set: {type(exc).__name__}: {exc}'
        self._keep_contacts(msg.header.stamp, contacts, error, arrival)

    def _keep_contacts(self, stamp, contacts: ContactSet | None, error: str, arrival: Arrival | None = None) -> None:
        stamp = messages.copy_stamp(stamp)
        with self._lock:
            self._counters.received += 1
            query = Query(contacts, stamp, error, time.monotonic(), self._counters.received, arrival)
            self._latest = query
            if error:
                self._counters.refused += 1
        if error:
            text = f'refused the contact set at stamp {messages.format_stamp(stamp)}: {error}'
            self._publish_status('refused', False, text, stamp=stamp, log=text)
            return
        if self._value('auto_solve'):
            replaced = self._slot.put(query)
            if replaced is not None:
                with self._lock:
                    self._counters.dropped += 1
                    dropped = self._counters.dropped
                self._outbox.put(partial(self._log_dropped, replaced.stamp, stamp, dropped))

    def _log_dropped(self, replaced, stamp, dropped: int) -> None:
        self.get_logger().info(
            f'auto_solve: dropped the contact set at stamp {messages.format_stamp(replaced)} '
            f'(superseded by {messages.format_stamp(stamp)} while solving; {dropped} dropped so far)',
            throttle_duration_sec=1.0)

    def handle_joint_state(self, msg, arrival: Arrival | None = None) -> None:
        """Keep the robot's current joint values (for teaching); a refused joint state clears them."""
        self._intake_stats.add('joint_states', arrival)
        try:
            joints = messages.joint_state_to_dict(msg, self._robot.joint_names)
        except GraspIKError as exc:
            self._joint_states.refuse(str(exc))
            return
        self._joint_states.update(joints)
