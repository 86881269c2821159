"""One error hierarchy for everything the package refuses.

Every error says what was wrong and what would be valid. All derive from
:class:`GraspIKError`, itself a :class:`ValueError`, so callers can catch one type.
"""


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


class ExampleError(GraspIKError):
    """An example or example database is unusable (empty, wrong joint names, ...)."""


class BagError(ExampleError):
    """A rosbag2 bag cannot be read or written (missing, corrupt, wrong topics or types)."""
