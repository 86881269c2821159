"""What the node keeps of its inputs: contact sets, recent contours and shapes, the latest joint state, a mailbox.

Pairing is safe by default: a contact set gets the contour (shape) of its own stamp only; the latest
one of another stamp only within ``contour_max_age`` seconds (a positive value). A refused contour or
shape is remembered as refused: it is never replaced by an older one. One rule for both (issue 24,
:func:`~grasp_ik_ros.core.contacts.with_optional_inputs`): a contour or shape that cannot be used
(refused, or not fitting the contacts) is ignored with the reason and the contacts are solved alone;
the contact set is the question, the object only refines the features.
"""

from __future__ import annotations

import itertools
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from grasp_ik_ros.core.contacts import CONTOUR_CONTACT_TOLERANCE, ContactSet
from grasp_ik_ros.core.shapes import Shape
from grasp_ik_ros.errors import GraspIKError
from grasp_ik_ros.messages import format_stamp, stamp_key

#: How many recent contours are kept for pairing by stamp.
CONTOUR_BUFFER = 32
#: How many contact-set/contour pairings are kept (a re-solve of the same set pairs at no cost).
PAIRING_CACHE = 8


@dataclass
class Query:
    """One received contact set (or the reason it was refused).

    Attributes:
        contacts: the validated contact set (without contour; paired when solved), or None if refused.
        stamp: the header stamp as received (``builtin_interfaces/Time``), echoed on the answers.
        error: why the message was refused ('' when valid).
        received: monotonic receive time (s).
        seq: receive counter (1 for the first contact message).
        arrival: when the message was published, received and taken
            (:class:`~grasp_ik_ros.ros.intake.Arrival`; None for a set handed over in-process).
    """

    contacts: ContactSet | None
    stamp: object
    error: str = ''
    received: float = 0.0
    seq: int = 0
    arrival: object = None


@dataclass(frozen=True)
class Contour:
    """A received contour (or shape): its checked value and a note (how it was resampled), or why it was refused.

    ``vertices`` (the (k, 2) contour, or the :class:`~grasp_ik_ros.core.shapes.Shape`) is None for a
    refused one (``error`` says why).
    """

    serial: int
    key: int
    stamp: object
    vertices: np.ndarray | Shape | None
    note: str = ''
    error: str = ''


@dataclass(frozen=True)
class Pairing:
    """A contact set with the contour chosen for it.

    Attributes:
        contacts: the contact set, with its contour (shape) when one is used.
        rule: how it was chosen, or why it is ignored (``'contour: ...'``, for the answer's message).
    """

    contacts: ContactSet
    rule: str

    @property
    def ignored(self) -> bool:
        """A contour (shape) was there but is not used: the contacts are solved alone."""
        return ', ignored (' in self.rule


class ContourBuffer:
    """The latest contours by stamp, for pairing with the contact sets (thread-safe).

    A contact set gets the contour of its own stamp; else, when ``max_age`` > 0, the latest contour
    received if their stamps differ by at most ``max_age`` seconds; else none. A contour that was
    refused, or that does not outline the contacts (a contact farther than
    :data:`~grasp_ik_ros.core.contacts.CONTOUR_CONTACT_TOLERANCE` from it), is ignored: the
    pairing's rule says why, and the contacts are solved alone.
    """

    def __init__(self, size: int = CONTOUR_BUFFER):
        self._lock = threading.Lock()
        self._size = size
        self._by_stamp: OrderedDict[int, Contour] = OrderedDict()
        self._latest: Contour | None = None
        self._pairings: OrderedDict[tuple[int, int], Pairing] = OrderedDict()
        self._serials = itertools.count()

    def add(self, stamp, vertices: np.ndarray, note: str = '') -> None:
        """Keep a checked contour (k, 2) received with ``stamp`` (a ``builtin_interfaces/Time`` copy)."""
        self._keep(Contour(next(self._serials), stamp_key(stamp), stamp, vertices, note))

    def refuse(self, stamp, reason: str) -> None:
        """Remember that the contour of ``stamp`` was refused (it then pairs as refused, never as an older one)."""
        self._keep(Contour(next(self._serials), stamp_key(stamp), stamp, None, error=reason))

    def _keep(self, contour: Contour) -> None:
        with self._lock:
            self._by_stamp[contour.key] = contour
            self._by_stamp.move_to_end(contour.key)
            while len(self._by_stamp) > self._size:
                self._by_stamp.popitem(last=False)
            self._latest = contour

    def pair(self, query: Query, max_age: float, contacts: ContactSet | None = None) -> Pairing:
        """The query's contact set (or ``contacts``, the same set paired so far) with its contour (class docstring)."""
        contacts = query.contacts if contacts is None else contacts
        key = stamp_key(query.stamp)
        with self._lock:
            contour = self._by_stamp.get(key)
            own = contour is not None
            if not own and max_age > 0 and self._latest is not None and abs(self._latest.key - key) <= max_age * 1e9:
                contour = self._latest
            if contour is None:
                return Pairing(contacts, self._none)
            cache_key = (query.seq, contour.serial)
            cached = self._pairings.get(cache_key)
        if cached is not None:
            return cached
        pairing = self._paired(contacts, contour, own)
        with self._lock:
            self._pairings[cache_key] = pairing
            while len(self._pairings) > PAIRING_CACHE:
                self._pairings.popitem(last=False)
        return pairing

    kind = 'contour'

    @property
    def _none(self) -> str:
        return f'{self.kind}: none'

    def _paired(self, contacts: ContactSet, item: Contour, own: bool) -> Pairing:
        """The set with the item, or alone with the reason the item is ignored (the rule of every optional input)."""
        where = 'same stamp' if own else f'latest (stamp {format_stamp(item.stamp)})'
        if item.vertices is None:
            return Pairing(contacts, f'{self.kind}: {where}, ignored (it was refused: {item.error})')
        try:
            paired = self._attach(contacts, item.vertices)
        except GraspIKError as exc:
            return Pairing(contacts, f'{self.kind}: {where}, ignored (it does not fit the contacts: {exc})')
        return Pairing(paired, f'{self.kind}: {where}' + self._used(item))

    @staticmethod
    def _attach(contacts: ContactSet, value) -> ContactSet:
        return with_contour(contacts, value)

    @staticmethod
    def _used(item: Contour) -> str:
        return f', {item.note}' if item.note else ''


class ShapeBuffer(ContourBuffer):
    """The latest object shapes by stamp, paired with the contact sets as the contours are (thread-safe).

    The same stamp and ``max_age`` rule as :class:`ContourBuffer`, and the same rule for an unusable
    one: a shape that was refused or that does not fit the contacts (another frame, a contact farther
    than :data:`~grasp_ik_ros.core.contacts.CONTOUR_CONTACT_TOLERANCE` from its surface, a planar set)
    is ignored: the pairing's rule says why, and the contacts are solved alone.
    """

    kind = 'shape'

    @staticmethod
    def _attach(contacts: ContactSet, value) -> ContactSet:
        return contacts.with_shape(value, CONTOUR_CONTACT_TOLERANCE)

    @staticmethod
    def _used(item: Contour) -> str:
        return f', {len(item.vertices.faces)} triangles'


def with_contour(contacts: ContactSet, contour) -> ContactSet:
    """The contact set with a contour attached, validated against its contacts (a spatial set refuses one).

    Raises:
        InvalidContactsError: the contour is not a simple polygon, or a contact is farther than
            :data:`~grasp_ik_ros.core.contacts.CONTOUR_CONTACT_TOLERANCE` from it.
    """
    return contacts.with_contour(contour, CONTOUR_CONTACT_TOLERANCE)


class JointStateSlot:
    """The robot's latest joint values, for teaching (thread-safe).

    A refused joint state clears the slot: the values before it are never used after it.
    """

    def __init__(self):
        self._lock = threading.Lock()
        self._joints: dict[str, float] | None = None
        self._received = 0.0
        self._error = ''

    def update(self, joints: dict[str, float]) -> None:
        """Keep the joint values of a valid joint state."""
        with self._lock:
            self._joints, self._received, self._error = dict(joints), time.monotonic(), ''

    def refuse(self, reason: str) -> None:
        """A joint state was refused: forget the values before it."""
        with self._lock:
            self._joints, self._received, self._error = None, time.monotonic(), reason

    def current(self, max_age: float) -> tuple[dict[str, float] | None, str]:
        """The joint values received at most ``max_age`` s ago (0: any age), or None and why not.

        Returns:
            ``(joints, '')`` or ``(None, reason)``; the reason is '' when no joint state was received.
        """
        with self._lock:
            joints, received, error = self._joints, self._received, self._error
        if joints is None:
            return None, (f'the latest joint state was refused: {error}' if error else '')
        age = time.monotonic() - received
        if max_age > 0 and age > max_age:
            return None, (f'the latest joint state is {age:.2f} s old (joint_state_max_age {max_age:g} s): the '
                          'robot must keep publishing its joint states')
        return joints, ''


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
