"""Errors of the ROS layer (all under :class:`~grasp_ik_ros.errors.GraspIKError`)."""

from __future__ import annotations

from collections.abc import Sequence

from grasp_ik_ros.errors import GraspIKError


class StartupError(GraspIKError):
    """The node cannot start (bad robot description, invalid initial parameter); the reason is the text."""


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
