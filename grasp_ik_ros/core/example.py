"""A grasp example: one demonstrated grasp (paper Sec. IV-A, the off-line data)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from grasp_ik_ros.core.contacts import ContactSet


@dataclass(frozen=True)
class ExampleSource:
    """Where an example came from.

    Attributes:
        id: unique example id (e.g. ``"default_examples:17"``).
        object_name: the object that was grasped (e.g. ``"ellipse_03"``), '' if unknown.
        object_class: the object's class (e.g. ``"ellipse"``), '' if unknown.
        bag: path of the bag it was read from, '' if not from a bag.
        stamp: header stamp of the contact set, seconds.
    """

    id: str
    object_name: str = ''
    object_class: str = ''
    bag: str = ''
    stamp: float = 0.0


@dataclass(frozen=True)
class Example:
    """One demonstrated grasp.

    Attributes:
        contacts: the contact set, in the order it was recorded (contact index order).
        assignment: ``assignment[i]`` is the index of the contact held by finger ``i``
            (fingers in the robot model's finger order).
        joints: joint name (URDF actuated joints) to value (rad or m).
        source: provenance.
    """

    contacts: ContactSet
    assignment: tuple[int, ...]
    joints: dict[str, float]
    source: ExampleSource
    extra: dict = field(default_factory=dict, compare=False)

    def joint_vector(self, joint_names) -> np.ndarray:
        """Joint values in the given order (KeyError names the missing joint)."""
        return np.array([self.joints[name] for name in joint_names], dtype=float)

    def contacts_in_finger_order(self) -> ContactSet:
        """The contact set reordered so that contact i is the one finger i holds."""
        return self.contacts.permuted(self.assignment)
