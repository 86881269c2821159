"""The node's outbox: one thread publishes the outputs, the status events and their log lines, in order.

A service callback queues what to publish and answers at once; the answer does not wait for the
markers, the JSON of the status event or the log (they are the node's overhead per call). Jobs run
in the order they were queued, so the outputs of one solve, and the solves, keep their order. A
latched output that nobody reads is not built (:class:`LatchedOutput`).
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable

#: Most jobs waiting; a producer beyond it waits (the outbox is far faster than the solver).
OUTBOX_SIZE = 1024


class Outbox:
    """A FIFO of jobs run by one daemon thread.

    Args:
        report: called with a job's exception (the job is dropped, the outbox goes on).
        name: the thread's name.
    """

    def __init__(self, report: Callable[[Exception], None], name: str = 'grasp_ik_outbox'):
        self._jobs: queue.Queue = queue.Queue(OUTBOX_SIZE)
        self._report = report
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def put(self, job: Callable[[], None]) -> None:
        """Queue a job (it runs after every job queued before it)."""
        self._jobs.put(job)

    def flush(self, timeout: float) -> bool:
        """Wait until every job queued so far has run; whether they all did within ``timeout`` seconds."""
        done = threading.Event()
        try:
            self._jobs.put(done.set, timeout=max(0.0, timeout))
        except queue.Full:
            return False
        return done.wait(max(0.0, timeout))

    def stop(self, timeout: float) -> bool:
        """Run what is queued (for at most ``timeout`` s), then end the thread; whether it ended."""
        deadline = time.monotonic() + timeout
        try:
            self._jobs.put(None, timeout=max(0.0, timeout))
        except queue.Full:
            return False
        self._thread.join(max(0.0, deadline - time.monotonic()))
        return not self._thread.is_alive()

    def _run(self) -> None:
        for job in iter(self._jobs.get, None):
            try:
                job()
            except Exception as exc:  # a publisher destroyed at shutdown, ...
                self._report(exc)


class LatchedOutput:
    """A latched publisher that builds its messages only when someone subscribes.

    With no subscriber, the latest message's builder is kept, and run when the first subscriber appears.
    Building a message (the markers, the JSON of a status event) is most of the node's cost per solve;
    a caller that only calls ``~/solve`` does not pay for outputs nobody reads. A transient-local
    subscriber that appears later gets the sample published before (DDS keeps it), then the latest.

    Args:
        node: the node that owns the publisher.
        msgtype: the message type.
        topic: the topic name.
        qos: the QoS profile (latched: transient local).
        outbox: where a newly matched subscriber's message is built (after what is queued).
    """

    def __init__(self, node, msgtype, topic: str, qos, outbox: Outbox):
        from rclpy.event_handler import PublisherEventCallbacks

        self._outbox = outbox
        self._pending: Callable[[], object] | None = None
        self.publisher = node.create_publisher(msgtype, topic, qos,
                                               event_callbacks=PublisherEventCallbacks(matched=self._matched))

    def publish(self, build: Callable[[], object]) -> None:
        """Publish ``build()`` now if someone subscribes, else keep ``build`` for the first subscriber.

        Call it from the outbox's thread (the order of the outputs is the outbox's). A builder that
        returns None publishes nothing.
        """
        if self.publisher.get_subscription_count() > 0:
            self._pending = None
            self._send(build)
        else:
            self._pending = build

    def _send(self, build: Callable[[], object]) -> None:
        message = build()
        if message is not None:
            self.publisher.publish(message)

    def _matched(self, info) -> None:
        if info.current_count_change > 0:
            self._outbox.put(self._flush)

    def _flush(self) -> None:
        build, self._pending = self._pending, None
        if build is not None:
            self._send(build)
