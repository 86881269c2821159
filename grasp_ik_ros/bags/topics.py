"""The bag convention's topics, message types, storages and times (see :mod:`grasp_ik_ros.bags.reader`).

``STORAGES``, ``TYPESTORE`` and ``ROSBAGS`` are made on first use (importing rosbags and building the
type store is ~0.3 s): a process whose examples come from the cache (:mod:`grasp_ik_ros.bags.bag_cache`)
never imports rosbags.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

from grasp_ik_ros.errors import InvalidParameterError
from grasp_ik_ros.messages import (
    INT32_MULTI_ARRAY,
    JOINT_STATE,
    MARKER,
    NS,
    POLYGON_STAMPED,
    POSE_ARRAY,
    STRING,
    MessageTypes,
)

#: The robot's base frame: contact sets must be expressed in it (no TF lookups here).
BASE_FRAME = 'base_link'
#: rosbag2 metadata version written (9 is what ROS 2 Jazzy's rosbag2 writes).
BAG_VERSION = 9
#: Suffixes of the storage files inside a bag directory.
STORAGE_SUFFIXES = ('.mcap', '.db3')


def __getattr__(name: str):
    """The rosbags objects, made on first use.

    ``STORAGES``: storage plugins by name; ``TYPESTORE``: the message definitions of ROS 2 Jazzy; ``ROSBAGS``:
    rosbags' message classes for :mod:`grasp_ik_ros.messages`, sequences as numpy arrays.
    """
    if name == 'STORAGES':
        from rosbags.rosbag2 import StoragePlugin

        value = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
    elif name == 'TYPESTORE':
        from rosbags.typesys import Stores, get_typestore

        value = get_typestore(Stores.ROS2_JAZZY)
    elif name == 'ROSBAGS':
        store = __getattr__('TYPESTORE')
        value = MessageTypes(store.types.__getitem__, lambda array: array)
    else:
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
    globals()[name] = value
    return value


#: The topics that have fallback names (:meth:`BagTopics.fallbacks`).
FALLBACK_KEYS = ('contacts', 'contour', 'joint_states', 'shape')


@dataclass(frozen=True)
class BagTopics:
    """Topic names of the bag convention (see :mod:`grasp_ik_ros.bags.reader`).

    Attributes:
        contacts: ``geometry_msgs/msg/PoseArray`` contact sets (required).
        contour: ``geometry_msgs/msg/PolygonStamped`` object contours ('' = not used).
        joint_states: ``sensor_msgs/msg/JointState`` joint values (required).
        assignment: ``std_msgs/msg/Int32MultiArray`` finger-to-contact assignment ('' = not used).
        info: ``std_msgs/msg/String`` JSON provenance ('' = not used).
        shape: ``visualization_msgs/msg/Marker`` TRIANGLE_LIST object shapes of spatial examples
            ('' = not used; :func:`grasp_ik_ros.messages.marker_from_shape`).
        joint_states_fallbacks: topics tried, in order, when the bag has no ``joint_states`` topic
            (reading only).
        contacts_fallbacks, contour_fallbacks, shape_fallbacks: the same for the contacts, the contour and the
            shape: by default the names the node listens on (``contact_points``, ``object_contour``,
            ``/grasp_ik_node/shape``), so ``ros2 bag record`` of a teaching session's inputs reads as it is.
    """

    contacts: str = '/grasp_examples/contacts'
    contour: str = '/grasp_examples/contour'
    joint_states: str = '/grasp_examples/joint_states'
    assignment: str = '/grasp_examples/assignment'
    info: str = '/grasp_examples/info'
    shape: str = '/grasp_examples/shape'
    joint_states_fallbacks: tuple[str, ...] = ('/joint_states',)
    contacts_fallbacks: tuple[str, ...] = ('/contact_points',)
    contour_fallbacks: tuple[str, ...] = ('/object_contour',)
    shape_fallbacks: tuple[str, ...] = ('/grasp_ik_node/shape',)

    def __post_init__(self):
        """Refuse a missing required topic, a non-string name and two uses of one name."""
        names = {}
        for key in ('contacts', 'contour', 'joint_states', 'assignment', 'info', 'shape'):
            value = getattr(self, key)
            if not isinstance(value, str):
                raise InvalidParameterError(f'topic {key} must be a string, got {value!r}')
            if not value:
                if key in ('contacts', 'joint_states'):
                    raise InvalidParameterError(f'topic {key} is required: give a topic name such as '
                                                f'{getattr(BagTopics, key)!r}')
                continue
            if value in names:
                raise InvalidParameterError(f'topics {names[value]} and {key} are both {value!r}: '
                                            'give each a different topic name')
            names[value] = key
        for key in FALLBACK_KEYS:
            value = getattr(self, f'{key}_fallbacks')
            object.__setattr__(self, f'{key}_fallbacks', (value,) if isinstance(value, str) else tuple(value))

    def fallbacks(self, key: str) -> tuple[str, ...]:
        """The topics read for ``key`` (``'contacts'``, ...) when the bag lacks its own name ('' = not used: none)."""
        return getattr(self, f'{key}_fallbacks') if getattr(self, key) else ()

    def expected(self) -> dict[str, str]:
        """Topic name to message type of every topic in use."""
        pairs = ((self.contacts, POSE_ARRAY), (self.contour, POLYGON_STAMPED),
                 (self.joint_states, JOINT_STATE), (self.assignment, INT32_MULTI_ARRAY), (self.info, STRING),
                 (self.shape, MARKER))
        return {topic: msgtype for topic, msgtype in pairs if topic}


def stamp_to_ns(stamp: float) -> int:
    """Seconds (float) to integer nanoseconds, rounded exactly (no float multiplication error)."""
    return round(Fraction(stamp) * NS)


def ns_to_stamp(ns: int) -> float:
    """Integer nanoseconds to seconds: the float nearest to ``ns / 1e9``."""
    return ns / NS


def format_time(ns: int) -> str:
    """A bag time as ``'t=<sec>.<nanosec> s'`` (for messages)."""
    return f't={ns // NS}.{ns % NS:09d} s'
