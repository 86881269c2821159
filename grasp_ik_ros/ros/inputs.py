"""What the node keeps of its inputs: the received contact sets, the recent contours, the auto_solve mailbox."""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.errors import GraspIKError
from grasp_ik_ros.ros.messages import format_stamp, stamp_key

#: How many recent contours are kept for pairing by stamp.
CONTOUR_BUFFER = 32


@dataclass
class Query:
    """One received contact set (or the reason it was refused).

    Attributes:
        contacts: the validated contact set (without contour; paired when solved), or None if refused.
        stamp: the header stamp as received (``builtin_interfaces/Time``), echoed on the answers.
        error: why the message was refused ('' when valid).
        received: monotonic receive time (s).
        seq: receive counter (1 for the first contact message).
    """

    contacts: ContactSet | None
    stamp: object
    error: str = ''
    received: float = 0.0
    seq: int = 0


class ContourBuffer:
    """The latest contours by stamp, for pairing with the contact sets (thread-safe).

    A contact set gets the contour of its own stamp, else the latest one received when their
    stamps differ by at most ``max_age`` seconds (0: no limit).
    """

    def __init__(self, size: int = CONTOUR_BUFFER):
        self._lock = threading.Lock()
        self._size = size
        self._by_stamp: OrderedDict[int, np.ndarray] = OrderedDict()
        self._latest: tuple[int, np.ndarray, object] | None = None  # (stamp ns, contour, stamp)

    def add(self, stamp, contour: np.ndarray) -> None:
        """Keep a contour (k, 2) received with ``stamp`` (a ``builtin_interfaces/Time`` copy)."""
        key = stamp_key(stamp)
        with self._lock:
            self._by_stamp[key] = contour
            self._by_stamp.move_to_end(key)
            while len(self._by_stamp) > self._size:
                self._by_stamp.popitem(last=False)
            self._latest = (key, contour, stamp)

    def pair(self, contacts: ContactSet, stamp, max_age: float) -> tuple[ContactSet, str]:
        """The contact set with its contour, and the rule that chose it (``'contour: ...'``)."""
        key = stamp_key(stamp)
        with self._lock:
            exact = self._by_stamp.get(key)
            latest = self._latest
        if exact is not None:
            contour, rule = exact, 'contour: same stamp'
        elif latest is not None and (max_age <= 0 or abs(latest[0] - key) <= max_age * 1e9):
            contour, rule = latest[1], f'contour: latest (stamp {format_stamp(latest[2])})'
        else:
            return contacts, 'contour: none'
        try:
            return with_contour(contacts, contour), rule
        except GraspIKError as exc:
            return contacts, f'contour: not used ({exc})'


def with_contour(contacts: ContactSet, contour) -> ContactSet:
    """The contact set with a contour attached, validated (a spatial set refuses one)."""
    return ContactSet.create(contacts.points, contacts.normals, contour=contour, frame_id=contacts.frame_id,
                             stamp=contacts.stamp, spatial=contacts.spatial)


class LatestSlot:
    """A one-place mailbox for the auto_solve worker: a new item replaces an unsolved pending one."""

    def __init__(self):
        self._cond = threading.Condition()
        self._pending = None
        self._stopping = False
        self._busy = False

    def put(self, item):
        """Offer an item; returns the pending item it replaced (dropped), or None."""
        with self._cond:
            replaced, self._pending = self._pending, item
            self._cond.notify()
            return replaced

    def take(self):
        """Wait for an item (None when stopping)."""
        with self._cond:
            while self._pending is None and not self._stopping:
                self._cond.wait()
            if self._stopping:
                return None
            item, self._pending = self._pending, None
            self._busy = True
            return item

    def done(self) -> None:
        """The worker finished an item."""
        with self._cond:
            self._busy = False
            self._cond.notify_all()

    def idle(self) -> bool:
        """Nothing pending and nothing being solved."""
        with self._cond:
            return self._pending is None and not self._busy

    def stop(self) -> None:
        """Wake the worker up to stop."""
        with self._cond:
            self._stopping = True
            self._cond.notify_all()
