"""Writing grasp examples into rosbag2 bags (MCAP or sqlite3) with ``rosbags``, atomically.

:func:`write_examples` and :class:`ExampleBagWriter` write the bag under a temporary hidden
sibling name (``.<name>.partial-<hex>/<name>``) and rename it into place when complete, so the
requested name never holds a half-written bag (:class:`ExampleBagWriter` makes its examples visible
on ``close()``); the files, and the rename, are flushed to the disk before ``close()`` returns.
An existing bag is replaced only with ``force=True``, and only if it is a bag directory (has
``metadata.yaml``): the new bag is finished first, then the old one is renamed aside, the new one
renamed into place, and the old one deleted. Every message of an example is written at its stamp:
``contacts.stamp``, else ``source.stamp`` if non-zero, else one second after the previous example
(1 s for the first); stamps must be unique within a bag. The messages follow the convention of
:mod:`grasp_ik_ros.bags.reader`.
"""

from __future__ import annotations

import math
import os
import shutil
import threading
import uuid
from collections.abc import Callable, Iterable
from pathlib import Path

from rosbags.rosbag2 import Writer

from grasp_ik_ros import messages
from grasp_ik_ros.bags.files import check_target, fsync_directory, fsync_tree
from grasp_ik_ros.bags.info import encode_info
from grasp_ik_ros.bags.topics import (
    BAG_VERSION,
    ROSBAGS,
    STORAGES,
    TYPESTORE,
    BagTopics,
    format_time,
    ns_to_stamp,
    stamp_to_ns,
)
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.example import Example, ExampleSource
from grasp_ik_ros.errors import BagError, ExampleError
from grasp_ik_ros.messages import (
    INT32_MULTI_ARRAY,
    JOINT_STATE,
    MARKER,
    NS,
    POLYGON_STAMPED,
    POSE_ARRAY,
    STRING,
    marker_from_shape,
)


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
    contacts = example.contacts
    stamp = messages.make_stamp(ns, ROSBAGS)
    out = [(topics.contacts, POSE_ARRAY, messages.contacts_to_pose_array(contacts, stamp, ROSBAGS))]
    if contacts.contour is not None and topics.contour:
        out.append((topics.contour, POLYGON_STAMPED,
                    messages.contour_to_polygon(contacts.contour, contacts.frame_id, stamp, ROSBAGS)))
    names = list(example.joints)
    out.append((topics.joint_states, JOINT_STATE,
                 messages.joints_to_joint_state(names, [float(example.joints[n]) for n in names], stamp,
                                                contacts.frame_id, ROSBAGS)))
    if topics.assignment:
        out.append((topics.assignment, INT32_MULTI_ARRAY, messages.assignment_to_msg(example.assignment, ROSBAGS)))
    if topics.info:
        out.append((topics.info, STRING, ROSBAGS.new(STRING, data=encode_info(example))))
    shape = getattr(contacts, 'shape', None)
    if shape is not None and topics.shape:
        out.append((topics.shape, MARKER, marker_from_shape(shape, stamp, ROSBAGS, ns='grasp_examples')))
    return [(topic, msgtype, bytes(TYPESTORE.serialize_cdr(m, msgtype))) for topic, msgtype, m in out]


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
        check_target(self.path, self.force)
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
                if msgtype != MARKER:  # the shape topic is added with the first spatial example's shape
                    self._connections[topic] = self._writer.add_connection(topic, msgtype, typestore=TYPESTORE)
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
                ns = (self._last_ns + NS) if self._last_ns is not None else NS
            else:
                if not math.isfinite(stamp) or stamp < 0 or stamp >= 2**31:
                    raise BagError(f'cannot add {where} to bag {self.path}: stamp {stamp} s is outside '
                                   '[0, 2^31) s (builtin_interfaces/Time)')
                ns = stamp_to_ns(stamp)
            if ns in self._used:
                raise BagError(f'cannot add {where} to bag {self.path}: its stamp {format_time(ns)} is already '
                               f'used by example {self._used[ns]!r}; stamps pair messages into examples and '
                               'must be unique')
            encoded = _encode_example(example, ns, self.topics)
            try:
                for topic, msgtype, data in encoded:
                    if topic not in self._connections:
                        self._connections[topic] = self._writer.add_connection(topic, msgtype, typestore=TYPESTORE)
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
                fsync_tree(tmp_bag)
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
                        check_target(self.path, True)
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
            fsync_directory(self.path.parent)  # the rename itself is durable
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
