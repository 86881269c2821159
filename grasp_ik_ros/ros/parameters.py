"""The node's parameters: one table, declared with descriptors, mapped onto the solver's configuration.

The solver rows are made from :data:`grasp_ik_ros.core.config.SOLVER_SETTINGS` (name, description,
range) and :class:`~grasp_ik_ros.core.config.SolverParams` (defaults); the rows here are the
node's own (examples, robot, tolerances, pipeline, topics). ``config/grasp_ik.yaml`` lists every
row with its default (a test holds it to this table).
"""

from __future__ import annotations

import difflib
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import NamedTuple

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

from grasp_ik_ros.core.config import SETTINGS_BY_NAME, SOLVER_SETTINGS, Setting, SolverParams
from grasp_ik_ros.core.contacts import Z_TOLERANCE
from grasp_ik_ros.errors import InvalidParameterError


class Range(NamedTuple):
    """A numeric range that rclpy enforces (``kind`` is ``'int'`` or ``'float'``)."""

    kind: str
    lower: float
    upper: float


class ParameterRow(NamedTuple):
    """One parameter of the node.

    Attributes:
        name: the parameter name.
        default: its default (its type is the parameter's type).
        description: what it means.
        constraint: a :class:`Range`, a text (additional constraints) or None.
        read_only: fixed at start-up.
    """

    name: str
    default: object
    description: str
    constraint: Range | str | None
    read_only: bool


_DATA_ROWS = (
    ParameterRow('examples', '', 'Example bag(s): a rosbag2 bag directory, a .mcap/.db3 file or a folder of bags '
                 '(searched recursively). Empty: the shipped bag of the robot (examples/default_examples, '
                 'panda_examples or ur5_allegro_examples, picked by joint names; none: a cold start). Read at '
                 'start-up and by '
                 '~/reload_examples (a change takes effect on the next reload).', 'an existing path, or empty', False),
    ParameterRow('teach_folder', '', 'Folder of the teaching bags (created when missing; must be writable): every '
                 'bag in it is loaded with the examples; ~/record_example writes each example to its own small bag '
                 "there before it answers, and the session's bag when the node shuts down (a session that died is "
                 'merged at the next start). Empty: recorded examples are used at once but not saved.',
                 'a writable folder path, or empty', True),
    ParameterRow('robot_description', '', 'The robot: a URDF file path or the URDF XML text itself. Empty: the '
                 'shipped urdf/scara_gripper.urdf (or the robot_description_topic). A change loads the new robot '
                 '(and its examples); an invalid one is refused and the robot kept.', 'a URDF path or XML, or empty',
                 False),
    ParameterRow('hand_description', '', 'The hand description (YAML): which links touch the object (see the '
                 'README, "Your robot"). Empty: the robot must be of the planar SCARA family. A change loads the '
                 'new robot; an invalid one is refused and the robot kept.', 'a YAML path, or empty', False),
    ParameterRow('robot_description_topic', '', 'Take the URDF from this topic (std_msgs/String, transient local, '
                 'as robot_state_publisher publishes /robot_description) instead of robot_description; at start '
                 'the node waits up to 10 s for it. Empty: not subscribed.', 'a topic name, or empty', True),
    ParameterRow('semantic_description', '', "The semantic description (SRDF, MoveIt's): a file path or the XML. Its "
                 '<disable_collisions> link pairs are not checked for self-collision. A change reloads the robot; an '
                 'invalid one is refused and the robot kept.', 'an SRDF path or XML, or empty', False),
    ParameterRow('package_dirs', '', "Folders holding the packages of the URDF's package:// collision meshes, "
                 "separated by ':' (searched before AMENT_PREFIX_PATH and ROS_PACKAGE_PATH). A change reloads the "
                 'robot.', 'folder paths, or empty', False),
)

_NODE_ROWS = (
    ParameterRow('z_tolerance', Z_TOLERANCE, 'Largest |z| (m) of a contact point, normal or contour vertex (the '
                 'model is planar).', Range('float', 0.0, 0.1), False),
    ParameterRow('contour_max_age', 0.0, 'A contact set gets the contour (and shape) of its own stamp; when this is '
                 'positive, a contact set without one gets the latest contour (shape) received if their stamps differ '
                 'by at most this (s). 0: equal stamps only.', Range('float', 0.0, 1.0e9), False),
    ParameterRow('teach_tolerance', 0.005, 'Largest fingertip-to-contact distance (m) of a recorded example.',
                 Range('float', 0.0, 0.1), False),
    ParameterRow('joint_state_max_age', 1.0, '~/record_example uses the latest joint state only if it was '
                 'received at most this long ago (s); 0: any age. A refused joint state is never replaced by an '
                 'older one.', Range('float', 0.0, 1.0e9), False),
    ParameterRow('auto_solve', False, 'Solve every incoming contact set without a service call (a worker keeps '
                 'only the newest pending set; replaced sets are counted as dropped).', None, False),
    ParameterRow('contacts_topic', 'contact_points', 'Input topic of the contact sets (geometry_msgs/PoseArray).',
                 None, True),
    ParameterRow('contour_topic', 'object_contour', 'Input topic of the object contours '
                 '(geometry_msgs/PolygonStamped).', None, True),
    ParameterRow('shape_topic', '~/shape', 'Input topic of the object shapes (visualization_msgs/Marker '
                 'TRIANGLE_LIST; 3-D robots).', None, True),
    ParameterRow('obstacles_topic', '~/obstacles', 'Input topic of the obstacles (visualization_msgs/MarkerArray of '
                 'CUBE, CYLINDER, SPHERE, TRIANGLE_LIST in the base frame, latched: each array replaces the set; a '
                 'bad marker is refused with its reason, the others kept).', None, True),
    ParameterRow('joint_states_topic', 'joint_states', "Input topic of the robot's joint states "
                 '(sensor_msgs/JointState), used by ~/record_example.', None, True),
    ParameterRow('solution_topic', '~/joint_solution', 'Output topic of the solution (sensor_msgs/JointState, '
                 'latched).', None, True),
    ParameterRow('assignment_topic', '~/assignment', 'Output topic of the finger assignment '
                 '(std_msgs/Int32MultiArray, latched).', None, True),
    ParameterRow('markers_topic', '~/markers', 'Output topic of the RViz markers (visualization_msgs/MarkerArray, '
                 'latched).', None, True),
    ParameterRow('status_topic', '~/status', 'Output topic of the status events (std_msgs/String, JSON, latched).',
                 None, True),
)


def _solver_row(setting: Setting) -> ParameterRow:
    if setting.kind is str:
        constraint: Range | str | None = f'one of {", ".join(setting.choices)}'
    elif setting.lower is None or setting.upper is None:
        constraint = setting.range_text().strip() or None
    else:
        constraint = Range('int' if setting.kind is int else 'float', setting.kind(setting.lower),
                           setting.kind(setting.upper))
    return ParameterRow(setting.name, setting.default, setting.description, constraint, False)


def parameter_table() -> list[ParameterRow]:
    """The node's parameters, in declaration order (the solver's after the data's)."""
    return [*_DATA_ROWS, *(_solver_row(s) for s in SOLVER_SETTINGS), *_NODE_ROWS]


def descriptor(row: ParameterRow) -> ParameterDescriptor:
    """The ``ParameterDescriptor`` of a row (description, read-only flag, the range rclpy enforces)."""
    desc = ParameterDescriptor(name=row.name, description=row.description, read_only=row.read_only)
    rng = row.constraint
    if isinstance(rng, Range):
        if rng.kind == 'int':
            desc.integer_range = [IntegerRange(from_value=int(rng.lower), to_value=int(rng.upper), step=1)]
            desc.additional_constraints = f'integer in [{rng.lower}, {rng.upper}]'
        else:
            desc.floating_point_range = [FloatingPointRange(from_value=float(rng.lower),
                                                            to_value=float(rng.upper), step=0.0)]
            setting = SETTINGS_BY_NAME.get(row.name)
            desc.additional_constraints = 'number' + (
                setting.range_text() if setting is not None else f' in [{rng.lower:g}, {rng.upper:g}]')
    elif isinstance(rng, str):
        desc.additional_constraints = rng
    return desc


def solver_params(value: Callable[[str], object], changes: Mapping[str, object] | None = None) -> SolverParams:
    """The solver's configuration from the node's parameters.

    Args:
        value: the current value of a parameter by name.
        changes: new values that replace current ones (an on-set callback's).

    Raises:
        InvalidParameterError: a value is not valid (the message names the parameter).
    """
    changes = changes or {}
    return SolverParams.from_settings({s.name: changes[s.name] if s.name in changes else value(s.name)
                                       for s in SOLVER_SETTINGS})


def parameter_problem(name: str, value, examples_loaded: int | None) -> str:
    """Why a new value of a parameter is refused ('' if it is fine), beyond what the descriptors enforce.

    Args:
        name: the parameter.
        value: the new value.
        examples_loaded: how many examples are loaded (None: not loaded yet).
    """
    if name == 'examples' and value and not Path(os.path.expanduser(str(value))).exists():
        return f'no such bag or folder: {value}'
    if name == 'examples_count' and examples_loaded is not None and value > examples_loaded:
        return (f'examples_count T = {value} is larger than the {examples_loaded} examples loaded: use '
                f'T <= {examples_loaded}')
    setting = SETTINGS_BY_NAME.get(name)
    if setting is not None:
        try:
            setting.check(value)
        except InvalidParameterError as exc:
            return str(exc)
    return ''


#: Parameters rclpy itself reads (and the standard QoS overrides' prefix): not the node's, never unknown.
RCLPY_PARAMETERS = ('use_sim_time', 'start_type_description_service')
QOS_OVERRIDES_PREFIX = 'qos_overrides.'


def unknown_parameters(names, declared=None) -> list[str]:
    """One sentence per given parameter the node does not have (a misspelt one is otherwise dropped in silence).

    Args:
        names: the parameters given (from a ``--params-file`` or ``-p``).
        declared: the node's parameter names (default: :func:`parameter_table`'s).
    """
    declared = tuple(row.name for row in parameter_table()) if declared is None else tuple(declared)
    unknown = [n for n in names if n not in declared and n not in RCLPY_PARAMETERS
               and not n.startswith(QOS_OVERRIDES_PREFIX)]
    out = []
    for name in unknown:
        close = difflib.get_close_matches(name, declared, n=1, cutoff=0.75)
        hint = f' (did you mean {close[0]!r}?)' if close else ''
        out.append(f'unknown parameter {name!r} ignored{hint}; the node has: {", ".join(declared)}')
    return out
