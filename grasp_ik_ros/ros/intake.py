"""The node's intake: its input subscriptions on a node, executor and thread of their own.

Why: the inputs used to share the node's multi-threaded executor with its services and
parameters. That executor hands every callback to a thread pool; on a loaded two-core machine a
contact set was taken 4 ms (median) to 36 ms (99th percentile, up to 290 ms) after it was
published, where a single-threaded executor took it in 1 ms (9 ms). A client that published a set
and called ``~/solve`` 20 ms later got the set before in 5-7 of 200 calls.

Now the inputs are taken by hidden nodes (same name space, no parameters of their own: the QoS
overrides are the main node's parameters), each spun by a
:class:`~rclpy.executors.SingleThreadedExecutor` on a thread of its own that does nothing but take
inputs: ``_<name>_inputs`` the contact sets and joint states (light), ``_<name>_objects`` the
contours and shapes (decoding a shape of a few hundred triangles takes 5-20 ms: a contact set must
not wait behind it). Each thread takes and handles a message holding its intake's lock. Before
``~/solve`` (or ``~/record_example``) reads the latest contact set, :meth:`Intake.sync` takes that
lock and itself takes every message still in the subscriptions, in order (the auto_solve worker
syncs the objects' before it pairs): a set published before the service was called is then the one
answered, however short the time between them (unless DDS itself delivers the set after the
request), and a sync costs no hand-off between threads (a first version woke the intake threads
and waited for them: +3.9 ms on the ~/solve round trip at load 6). The time each message is taken
is kept with it (:class:`Arrival`).
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from rclpy.exceptions import InvalidHandle
from rclpy.executors import ConditionReachedException, ShutdownException, SingleThreadedExecutor, TimeoutException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rclpy.qos_overriding_options import QoSOverridingOptions, _declare_qos_parameters
from rclpy.subscription import Subscription

#: Longest wait (s) of a sync for the intake thread (a very large shape being decoded); the solve then goes on.
SYNC_TIMEOUT = 1.0


@dataclass(frozen=True)
class Arrival:
    """When an input message was published, received and taken (ns of CLOCK_REALTIME, the clock DDS stamps with).

    ``published_ns`` is the publisher's send time (DDS source timestamp) and ``received_ns`` the time
    the node's DDS reader got it (0 when the middleware does not say); ``taken_ns`` is when the
    node's callback took it. On one machine all three are one clock.
    """

    published_ns: int = 0
    received_ns: int = 0
    taken_ns: int = 0

    def report(self) -> dict:
        """The latencies (ms) for ``~/status``: taken after publish, taken after arrival (None when unknown)."""
        def ms(since: int):
            return round((self.taken_ns - since) * 1e-6, 3) if since > 0 and self.taken_ns > 0 else None

        return {'after_publish_ms': ms(self.published_ns), 'after_arrival_ms': ms(self.received_ns)}


class _TakingExecutor(SingleThreadedExecutor):
    """A single-threaded executor that takes and handles each message holding ``lock`` (one step for a sync)."""

    def __init__(self, lock: threading.Lock, context):
        super().__init__(context=context)
        self._take_lock = lock

    def _spin_once_impl(self, timeout_sec=None, wait_condition=lambda: False) -> None:
        try:
            handler, _, _ = self.wait_for_ready_callbacks(timeout_sec, None, wait_condition)
        except (ShutdownException, TimeoutException, ConditionReachedException):
            return
        with self._take_lock:  # rclpy takes the message inside the handler
            handler()
        if handler.exception() is not None:
            raise handler.exception()
        handler.result()


class Intake:
    """The input subscriptions of ``owner`` on a hidden node and a thread of their own (module docstring).

    Args:
        owner: the node whose inputs these are (names are resolved, QoS overrides declared, on it).
        role: the hidden node's name is ``_<owner>_<role>``.
    """

    def __init__(self, owner: Node, role: str = 'inputs'):
        self._owner = owner
        self.role = role
        self.node = Node(f'_{owner.get_name()}_{role}', namespace=owner.get_namespace(), context=owner.context,
                         use_global_arguments=False, enable_rosout=False, start_parameter_services=False,
                         parameter_overrides=[Parameter('start_type_description_service', value=False)])
        self._lock = threading.Lock()  # held while a message is taken and handled (by the thread or a sync)
        self._subscriptions: list[Subscription] = []
        self.executor = _TakingExecutor(self._lock, owner.context)
        self.executor.add_node(self.node)

    def subscribe(self, msgtype, topic: str, callback: Callable, qos: QoSProfile,
                  overrides: QoSOverridingOptions | None = None, raw: bool = False) -> Subscription:
        """Subscribe ``callback(msg, arrival)`` to ``topic`` (resolved on the owner, with its QoS overrides)."""
        resolved = self._owner.resolve_topic_name(topic)
        if overrides is not None:
            _declare_qos_parameters(Subscription, self._owner, resolved, qos, overrides)

        def take(msg, info) -> None:
            taken = time.time_ns()
            callback(msg, Arrival(int(info.get('source_timestamp', 0) or 0),
                                  int(info.get('received_timestamp', 0) or 0), taken))

        subscription = self.node.create_subscription(msgtype, resolved, take, qos, raw=raw)
        self._subscriptions.append(subscription)
        return subscription

    def spin_once(self, timeout_sec: float) -> None:
        """One turn of the intake thread: take and handle one ready message (waiting up to ``timeout_sec``)."""
        self.executor.spin_once(timeout_sec=timeout_sec)

    def sync(self, timeout: float = SYNC_TIMEOUT) -> bool:
        """Take and handle, in this thread, every input that has arrived and is not taken yet.

        Holds the intake's lock (waiting, at most ``timeout`` s, for a message the intake thread is
        handling), then takes from each subscription until it is empty: the messages that arrived
        before this call are then all handled, in their order. Returns whether the lock was had.
        """
        if not self._lock.acquire(timeout=timeout):
            return False
        try:
            for subscription in self._subscriptions:
                while True:
                    try:
                        with subscription.handle:
                            taken = subscription.handle.take_message(subscription.msg_type, subscription.raw)
                    except InvalidHandle:  # destroyed at shutdown
                        break
                    if taken is None:
                        break
                    subscription.callback(*taken)
        finally:
            self._lock.release()
        return True

    def destroy(self) -> None:
        """Destroy the hidden node."""
        self.node.destroy_node()


#: How many recent takes of each input the statistics in ``~/status`` cover.
INTAKE_WINDOW = 1000


class IntakeStats:
    """How soon each kind of input was taken: counts and the recent latencies, for ``~/status`` (thread-safe)."""

    def __init__(self, window: int = INTAKE_WINDOW):
        self._lock = threading.Lock()
        self._window = window
        self._counts: dict[str, int] = {}
        self._after_arrival: dict[str, deque] = {}
        self._after_publish: dict[str, deque] = {}

    def add(self, kind: str, arrival: Arrival | None) -> None:
        """Count a message of ``kind`` taken at ``arrival`` (None: handed over in-process, counted only)."""
        report = arrival.report() if arrival is not None else {}
        with self._lock:
            self._counts[kind] = self._counts.get(kind, 0) + 1
            for key, store in (('after_arrival_ms', self._after_arrival), ('after_publish_ms', self._after_publish)):
                if report.get(key) is not None:
                    store.setdefault(kind, deque(maxlen=self._window)).append(report[key])

    def summary(self) -> dict:
        """Per kind of input: how many were taken, and how soon (ms) after arrival and after publish.

        The times cover the last :data:`INTAKE_WINDOW` takes: 50th and 99th percentile, largest, count.
        """
        with self._lock:
            counts = dict(self._counts)
            latencies = {kind: {name: np.asarray(store[kind], dtype=float)
                                for name, store in (('after_arrival', self._after_arrival),
                                                    ('after_publish', self._after_publish)) if kind in store}
                         for kind in counts}
        out = {}
        for kind, count in counts.items():
            entry = {'taken': count}
            for name, values in latencies[kind].items():
                p50, p99 = np.percentile(values, [50, 99])
                entry[f'{name}_ms'] = {'p50': round(float(p50), 3), 'p99': round(float(p99), 3),
                                       'max': round(float(values.max()), 3), 'count': int(values.size)}
            out[kind] = entry
        return out
