"""One error hierarchy for everything the package refuses.

Every error says what was wrong and what would be valid. All derive from
:class:`GraspIKError`, itself a :class:`ValueError`, so callers can catch one type.
"""

from __future__ import annotations

from collections.abc import Sequence


class GraspIKError(ValueError):
    """Base class of every error raised on bad input by grasp_ik_ros."""


class InvalidContactsError(GraspIKError):
    """A contact set (points, normals, contour, frame) cannot be used."""


class InvalidShapeError(GraspIKError):
    """An object shape (triangle mesh, primitive, shape message) cannot be used."""


class InvalidParameterError(GraspIKError):
    """A solver or node parameter is outside its valid range."""


class RobotDescriptionError(GraspIKError):
    """The robot description (URDF) is missing, malformed or unsupported."""


class MissingDependencyError(GraspIKError):
    """A library a requested feature needs is not installed (the message says which and how to install it)."""


class ExampleError(GraspIKError):
    """An example or example database is unusable (empty, wrong joint names, ...)."""


class BagError(ExampleError):
    """A rosbag2 bag cannot be read or written (missing, corrupt, wrong topics or types)."""


class MissingJointsError(GraspIKError):
    """A ``sensor_msgs/JointState`` lacks some of the robot's actuated joints.

    Attributes:
        names: the names the message has.
        missing: the robot joints it lacks.
        joint_names: the robot's actuated joints.
    """

    def __init__(self, names: Sequence[str], missing: Sequence[str], joint_names: Sequence[str]):
        self.names = list(names)
        self.missing = list(missing)
        self.joint_names = list(joint_names)
        super().__init__(f'the joint state lacks the robot joints {self.missing} (it has {self.names}; '
                         f'the actuated joints are {self.joint_names})')
