"""Errors of the ROS layer (all under :class:`~grasp_ik_ros.errors.GraspIKError`)."""

from __future__ import annotations

import re

from grasp_ik_ros.errors import GraspIKError


class StartupError(GraspIKError):
    """The node cannot start (bad robot description, invalid initial parameter); the reason is the text."""


#: The source locations rcl appends to its messages (``, at /project/src/rcl/arguments.c:415``).
_RCL_LOCATION = re.compile(r',? at /\S+:\d+')


def one_line(exc: BaseException) -> str:
    """An exception as one line a person can read: rcl's source locations and line breaks removed."""
    text = _RCL_LOCATION.sub('', str(exc)).strip().splitlines()
    first = text[0].strip() if text else ''
    return first or type(exc).__name__
