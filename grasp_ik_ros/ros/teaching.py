"""Teaching by demonstration: the examples recorded while the node runs, and the bag they go to.

A recorded example is the latest contact set held by the robot's current joints; the finger
assignment is derived by forward kinematics (each fingertip on its contact). With a teaching
folder, the session's examples are written to one new bag ``<folder>/teach_<date>-<time>_<pid>``,
closed (made visible) when the session ends.
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import replace
from pathlib import Path

from grasp_ik_ros.bags.reader import fingertip_assignment
from grasp_ik_ros.bags.writer import ExampleBagWriter
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.example import Example, ExampleSource
from grasp_ik_ros.core.robot import Robot
from grasp_ik_ros.errors import GraspIKError


class TeachingSession:
    """The examples recorded since the node started (thread-safe).

    Args:
        name: the session's name (its bag's and its example ids' prefix); default
            ``teach_<date>-<time>_<pid>``.
    """

    def __init__(self, name: str | None = None):
        self.name = name or f'teach_{time.strftime("%Y%m%d-%H%M%S")}_{os.getpid()}'
        self._lock = threading.Lock()
        self._examples: list[Example] = []
        self._recorded: dict[int, str] = {}  # contact set seq -> example id
        self._writer: ExampleBagWriter | None = None

    @property
    def examples(self) -> list[Example]:
        """The examples recorded so far, in order."""
        with self._lock:
            return list(self._examples)

    def recorded_as(self, seq: int) -> str | None:
        """The id of the example recorded from contact set number ``seq``, or None."""
        with self._lock:
            return self._recorded.get(seq)

    def example(self, robot: Robot, joints: dict[str, float], contacts: ContactSet, tolerance: float,
                friction: float, folder: Path | None) -> tuple[Example, float]:
        """A new example from the robot's joints holding the contacts (not recorded yet: see :meth:`add`).

        Args:
            robot: the robot.
            joints: its joint values by name.
            contacts: the contact set it holds (with its contour, when known).
            tolerance: largest fingertip-to-contact distance (m).
            friction: friction coefficient of the check.
            folder: the teaching folder (the example's bag), or None.

        Returns:
            (the example, its largest fingertip-to-contact distance).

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
        bag = folder / self.name if folder is not None else ''
        source = ExampleSource(f'{self.name}:{k}', '', 'taught', str(bag), float(contacts.stamp or 0.0))
        return Example(contacts, tuple(int(a) for a in assignment), dict(joints), source), error

    def save(self, example: Example, folder: Path | None) -> str:
        """Write the example to the session's bag in ``folder`` (None: not saved); what happened, in words."""
        if folder is None:
            return 'not saved (teach_folder is empty)'
        with self._lock:
            if self._writer is None:
                self._writer = ExampleBagWriter(folder / self.name)
            self._writer.add(example)
            return f'saved to {self._writer.path} when the node shuts down'

    def add(self, example: Example, seq: int) -> None:
        """Record the example as made from contact set number ``seq``."""
        with self._lock:
            self._examples.append(example)
            self._recorded[seq] = example.source.id

    def close(self) -> str:
        """End the session: close its bag (''/what was saved); an empty bag is removed. Idempotent."""
        with self._lock:
            writer, self._writer = self._writer, None
        if writer is None:
            return ''
        if not writer.count:
            writer.abort()
            return ''
        path = writer.close()
        return f'saved {writer.count} recorded example(s) to {path}'
