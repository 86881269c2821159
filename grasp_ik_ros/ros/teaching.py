"""Teaching by demonstration: the examples recorded while the node runs, each on disk before it is confirmed.

A recorded example is the latest contact set held by the robot's current joints; the finger
assignment is derived by forward kinematics (each fingertip on its contact). A session (one node
run) is named ``teach_<date>-<time>_<pid>``; in the teaching folder it writes

* ``<session>.records/<session>_<k>``: one small bag per example, written under a hidden temporary
  name, flushed to the disk and renamed into place before ``~/record_example`` answers "saved"
  (a record costs the same whatever came before it);
* ``<session>``: the session's bag, written from memory when the session ends (the node shuts
  down), after which the records folder is removed.

A node that dies uncleanly (SIGKILL, power loss) leaves its records folder: its bags load like any
teaching bag, and :meth:`TeachingSession.recover` (at the next start) merges them into the session's
bag and says so. Each example of a session gets a stamp of its own (a later one is moved by 1 µs),
so two contact sets with the same stamp can both be taught.
"""

from __future__ import annotations

import os
import re
import shutil
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from grasp_ik_ros.bags.files import find_bags
from grasp_ik_ros.bags.reader import fingertip_assignment, load_examples
from grasp_ik_ros.bags.topics import ns_to_stamp, stamp_to_ns
from grasp_ik_ros.bags.writer import write_examples
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.database import ExampleDatabase, assignment_rows
from grasp_ik_ros.core.example import Example, ExampleSource
from grasp_ik_ros.core.features import evaluate
from grasp_ik_ros.core.robot import Robot
from grasp_ik_ros.errors import BagError, GraspIKError
from grasp_ik_ros.messages import NS
from grasp_ik_ros.ros.errors import StartupError

#: Suffix of a session's folder of one-example bags.
RECORDS_SUFFIX = '.records'
#: How far (ns) the stamp of an example is moved when another example of its session has it.
STAMP_STEP = 1000
#: A session's name: ``teach_<date>-<time>_<pid>``.
SESSION_NAME = re.compile(r'^teach_\d{8}-\d{6}_(\d+)$')
#: Temporary names of the bag writer (``.<bag>.partial-<hex>``, ``.<bag>.old-<hex>``).
WRITER_LEFTOVER = re.compile(r'^\.(teach_\d{8}-\d{6}_\d+)(?:_\d+)?\.(?:partial|old)-[0-9a-f]{8}$')
#: The sessions open in this process (two nodes of one process may share a folder).
_OPEN: set[str] = set()


def check_teach_folder(folder: Path | None) -> None:
    """Make sure the teaching folder is a writable folder (created when missing).

    Raises:
        StartupError: it is a file, cannot be created, or cannot be written to.
    """
    if folder is None:
        return
    if folder.exists() and not folder.is_dir():
        raise StartupError(f'invalid parameter teach_folder = {str(folder)!r}: it is a file, not a folder; give '
                           'a folder for the teaching bags (created when missing), or empty')
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f'.write_probe_{os.getpid()}'
        probe.write_bytes(b'')
        probe.unlink()
    except OSError as exc:
        raise StartupError(f'invalid parameter teach_folder = {str(folder)!r}: cannot write to it '
                           f'({exc.strerror or exc}); give a writable folder, or empty') from None


class TeachingSession:
    """The examples recorded since the node started, and their bags (thread-safe).

    Args:
        folder: the teaching folder (None: examples are used but not saved).
        name: the session's name (its bags' and its example ids' prefix); default
            ``teach_<date>-<time>_<pid>``.
    """

    def __init__(self, folder: Path | None = None, name: str | None = None):
        self.folder = folder
        self.name = name or f'teach_{time.strftime("%Y%m%d-%H%M%S")}_{os.getpid()}'
        self._lock = threading.Lock()
        self._examples: list[Example] = []
        self._recorded: dict[int, str] = {}  # contact set seq -> example id
        self._stamps: set[int] = set()  # bag times (ns) of the session's examples
        self._closed = False
        _OPEN.add(self.name)

    @property
    def examples(self) -> list[Example]:
        """The examples recorded so far, in order."""
        with self._lock:
            return list(self._examples)

    @property
    def records(self) -> Path | None:
        """The folder of this session's one-example bags."""
        return self.folder / f'{self.name}{RECORDS_SUFFIX}' if self.folder is not None else None

    def recorded_as(self, seq: int) -> str | None:
        """The id of the example recorded from contact set number ``seq``, or None."""
        with self._lock:
            return self._recorded.get(seq)

    # ------------------------------------------------------------------------------ recording
    def example(self, robot: Robot, joints: dict[str, float], contacts: ContactSet, tolerance: float,
                friction: float) -> tuple[Example, float, str]:
        """A new example from the robot's joints holding the contacts (not recorded yet: see :meth:`record`).

        Args:
            robot: the robot.
            joints: its joint values by name.
            contacts: the contact set it holds (with its contour, when known).
            tolerance: largest fingertip-to-contact distance (m).
            friction: friction coefficient of the check.

        Returns:
            (the example, its largest fingertip-to-contact distance, a note on its stamp or '').

        Raises:
            GraspIKError: the hand does not hold the contacts (the reasons, and the tolerance).
        """
        q = robot.vector(joints)
        assignment, error = fingertip_assignment(robot, q, contacts.points)
        problems = robot.violations(q, replace(contacts, contour=None), assignment,  # the grasp, not the object
                                    friction=friction, tol=tolerance)
        if problems:
            raise GraspIKError(f'the hand does not hold these contacts: {"; ".join(problems[:3])} '
                               f'(teach_tolerance {tolerance:g} m)')
        with self._lock:
            k = len(self._examples)
            stamp, note = self._free_stamp(contacts.stamp)
        bag = self.folder / self.name if self.folder is not None else ''
        source = ExampleSource(f'{self.name}:{k}', '', '', str(bag), stamp)  # the object's class is not known
        return Example(replace(contacts, stamp=stamp), tuple(int(a) for a in assignment), dict(joints), source), \
            error, note

    def _free_stamp(self, stamp: float | None) -> tuple[float, str]:
        if stamp is None:
            ns = max(self._stamps) + NS if self._stamps else NS
        else:
            ns = stamp_to_ns(stamp)
        first = ns
        while stamp_to_ns(ns_to_stamp(ns)) in self._stamps:
            ns += STAMP_STEP
        note = '' if ns == first or stamp is None else (
            f'stamp moved by {(ns - first) / 1000:g} µs: another example of this session has its stamp')
        return ns_to_stamp(ns), note

    def record(self, example: Example, seq: int) -> str:
        """Save the example to its own bag on the disk, then record it as made from contact set ``seq``.

        Returns:
            What happened, in words (``saved to <bag>``, or not saved without a teaching folder).

        Raises:
            BagError: the teaching folder is gone or cannot be written, or the session is closed:
                nothing is recorded.
        """
        with self._lock:
            if self._closed:
                raise BagError('the teaching session is closed (the node is shutting down); the example is not '
                               'recorded')
            saved = self._save(example)
            self._examples.append(example)
            self._recorded[seq] = example.source.id
            self._stamps.add(stamp_to_ns(example.source.stamp))
            return saved

    def _save(self, example: Example) -> str:
        if self.folder is None:
            return 'not saved (teach_folder is empty)'
        if not self.folder.is_dir():
            raise BagError(f'cannot save the example: the teach folder {self.folder} does not exist any more '
                           '(removed while the node runs?); it is not recorded: recreate the folder and record '
                           'again')
        bag = self.records / f'{self.name}_{len(self._examples):05d}'
        try:
            self.records.mkdir(exist_ok=True)
            write_examples(bag, [example])
        except (OSError, GraspIKError) as exc:
            reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
            raise BagError(f'cannot save the example to the teach folder {self.folder}: {reason}; it is not '
                           'recorded: make the folder writable and record again') from None
        return f'saved to {bag}'

    # ------------------------------------------------------------------------------ ending
    def close(self) -> tuple[bool, str]:
        """End the session: write its bag from memory and remove its records.

        Idempotent; a record after it is refused. When the bag cannot be written but the records are
        still there, they stay (the next start merges them).

        Returns:
            (whether all went as planned, what happened in words or ''): a removed teaching folder is
            made again to save the session's examples (said, and False).

        Raises:
            BagError: the bag cannot be written and the records are gone too: the session's examples
                are lost (the teaching folder was removed while the node ran).
        """
        with self._lock:
            if self._closed:
                return True, ''
            self._closed = True
            examples = list(self._examples)
        _OPEN.discard(self.name)
        if self.folder is None or not examples:
            return True, ''
        path = self.folder / self.name
        gone = '' if self.folder.is_dir() else f'the teaching folder {self.folder} was removed while the node ran: '
        try:
            write_examples(path, examples, force=(path / 'metadata.yaml').is_file())  # recreates a removed folder
        except GraspIKError as exc:
            if self.records.is_dir():
                return False, (f'cannot write the teaching bag {path} ({exc}): the {len(examples)} recorded '
                               f'example(s) stay in {self.records}, merged into the bag at the next start')
            raise BagError(f'cannot write the teaching bag {path} ({exc}): the {len(examples)} example(s) '
                           'recorded in this session are lost (was the teaching folder removed?)') from None
        shutil.rmtree(self.records, ignore_errors=True)
        return not gone, f'{gone}saved {len(examples)} recorded example(s) to {path}'

    def recover(self, robot: Robot) -> list[str]:
        """Merge the records of sessions that ended uncleanly into their bags; what was done, in words.

        A session whose process still runs (another node on the same folder) is left alone. Leftover
        temporary bags (a record or a merge that was interrupted, never confirmed) are removed.

        Returns:
            One line per recovered session or problem (empty when there was nothing to do).
        """
        if self.folder is None or not self.folder.is_dir():
            return []
        lines = []
        for entry in sorted(self.folder.iterdir()):
            leftover = WRITER_LEFTOVER.match(entry.name)
            if leftover and entry.is_dir() and not _running(leftover.group(1)):
                shutil.rmtree(entry, ignore_errors=True)
            name = entry.name.removesuffix(RECORDS_SUFFIX)
            if name == entry.name or name == self.name or not SESSION_NAME.match(name) or _running(name):
                continue
            lines.append(self._merge(robot, name, entry))
        return lines

    def _merge(self, robot: Robot, name: str, records: Path) -> str:
        path = self.folder / name
        examples: dict[str, Example] = {}
        skipped = []
        if (path / 'metadata.yaml').is_file():
            try:
                examples.update((e.source.id, e) for e in load_examples(path, robot).examples)
            except GraspIKError as exc:
                return f'cannot recover the teaching session {name}: its bag {path} cannot be read ({exc})'
        before = len(examples)
        try:
            bags = [b for b in find_bags(records) if b != records]
        except GraspIKError:
            bags = []
        for bag in bags:
            try:
                loaded = load_examples(bag, robot).examples
            except GraspIKError as exc:
                skipped.append(str(exc))
                continue
            for example in loaded:
                examples.setdefault(example.source.id, example)
        recovered = len(examples) - before
        try:
            if recovered:
                ordered = sorted(examples.values(), key=lambda e: _index(e.source.id))
                write_examples(path, ordered, force=before > 0)
            shutil.rmtree(records)
        except (OSError, GraspIKError) as exc:
            return (f'cannot merge the records of the teaching session {name} into {path} ({exc}): they are '
                    'loaded as they are')
        more = f' ({len(skipped)} unreadable record(s) skipped: {skipped[0]})' if skipped else ''
        return (f'recovered {recovered} recorded example(s) of the teaching session {name}, which ended without '
                f'closing its bag, into {path}{more}')


def _running(session: str) -> bool:
    """Whether a session is still open: in this process, or in the process of the pid in its name.

    Another session with this process's pid is not (a container restarts its node with the same pid).
    """
    match = SESSION_NAME.match(session)
    if session in _OPEN:
        return True
    if match is None:
        return False
    pid = int(match.group(1))
    if pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    return True


def _index(example_id: str) -> tuple[int, str]:
    head, _, tail = example_id.rpartition(':')
    return (int(tail), head) if tail.isdigit() else (-1, example_id)


def extended(database: ExampleDatabase | None, example: Example, joint_names) -> ExampleDatabase:
    """The database with one more example; the others' features are reused, not computed again.

    Args:
        database: the current database (None: a database of the one example).
        example: the new example.
        joint_names: the robot's actuated joints.

    Raises:
        ExampleError: the example does not fit the database (fingers, joints).
    """
    if database is None:
        return ExampleDatabase([example], joint_names=joint_names)
    values = evaluate(database.features, example.contacts)
    return ExampleDatabase.from_features(
        (*database.examples, example),
        np.concatenate([database.local, values.local[assignment_rows(example)][None]]),
        np.vstack([database.global_, values.global_]),
        np.vstack([database.local_mask, values.local_mask]),
        np.vstack([database.global_mask, values.global_mask]),
        features=database.features, joint_names=database.joint_names)
