"""The rclpy node ``grasp_ik_node``: contact points in, tree-solver answers out (see docs/node.md).

Interface (names relative to the node; every name, type, QoS and rule is documented in docs/node.md):

* subscriptions ``contact_points`` (``geometry_msgs/PoseArray``, robot base frame, pose x axis =
  outward normal), ``object_contour`` (``geometry_msgs/PolygonStamped``, optional; paired with a
  contact set by equal stamp, else the latest one within ``contour_max_age``), ``joint_states``
  (``sensor_msgs/JointState``, for teaching);
* services ``~/solve``, ``~/reload_examples``, ``~/record_example`` (all ``std_srvs/Trigger``);
* latched publishers (reliable, transient local, depth 1) ``~/joint_solution``
  (``sensor_msgs/JointState``, stamp = the solved contact set's), ``~/assignment``
  (``std_msgs/Int32MultiArray``), ``~/markers`` (``visualization_msgs/MarkerArray``) and
  ``~/status`` (``std_msgs/String``, one JSON object per event, with the counters).

A failed solve publishes nothing on the three result topics (so nothing stale looks new); the
reason is the service's ``message`` and a ``~/status`` event. With ``auto_solve`` every incoming
contact set is solved by a worker thread that keeps only the newest pending set; the sets replaced
while it was busy are counted as dropped (``~/status``, log).

``--help`` is answered before rclpy is initialised; every ROS argument (``--ros-args ... [--]``)
is passed on to rclpy untouched.
"""

from __future__ import annotations

import argparse
import faulthandler
import json
import math
import os
import signal
import sys
import threading
import time
import traceback
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

NODE_NAME = 'grasp_ik_node'

#: Search modes accepted by the ``search_mode`` parameter.
SEARCH_MODES = ('imitate', 'heuristic', 'hybrid', 'full')
#: Longest wait (s) of one executor turn in ``main`` (bounds the reaction to a shutdown).
SPIN_PERIOD = 0.25
#: How many recent contours are kept for pairing by stamp.
CONTOUR_BUFFER = 32

#: Parameters whose change is applied to the solver on the next solve -> SolverParams field.
SOLVER_FIELDS = {
    'search_mode': 'mode',
    'resolution': 'resolution',
    'examples_count': 'examples_count',
    'alpha': 'alpha',
    'joint_weight': 'joint_weight',
    'decay': 'decay',
    'friction': 'friction',
    'fingertip_tolerance': 'tolerance',
}


class StartupError(Exception):
    """The node cannot start (bad robot description, invalid initial parameter); the reason is the text."""


def split_ros_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """Separate the node's own arguments from the ROS ones.

    Args:
        argv: command-line arguments without the program name.

    Returns:
        ``(own, ros)``: the arguments outside and inside ``--ros-args ... [--]`` blocks (``ros``
        keeps the ``--ros-args`` markers, ready for ``rclpy.init(args=...)``).
    """
    own: list[str] = []
    ros: list[str] = []
    inside = False
    for arg in argv:
        if arg == '--ros-args':
            inside = True
            ros.append(arg)
        elif inside and arg == '--':
            inside = False
            ros.append(arg)
        elif inside:
            ros.append(arg)
        else:
            own.append(arg)
    return own, ros


def build_parser() -> argparse.ArgumentParser:
    """Build the parser of the node's non-ROS arguments.

    Returns:
        The parser.
    """
    return argparse.ArgumentParser(
        prog=NODE_NAME,
        description='Grasp IK node: subscribes to contact_points (geometry_msgs/PoseArray), answers '
        '~/solve (std_srvs/Trigger) with the tree solver, publishes ~/joint_solution, ~/assignment, '
        '~/markers and ~/status. ROS arguments follow --ros-args, e.g. '
        '--ros-args --params-file config/grasp_ik.yaml -p auto_solve:=true. See docs/node.md.',
    )


@dataclass
class Query:
    """One received contact set (or the reason it was refused).

    Attributes:
        contacts: the validated contact set (without contour; paired when solved), or None if refused.
        stamp: the header stamp as received (``builtin_interfaces/Time``), echoed on the answers.
        error: why the message was refused ('' when valid).
        received: monotonic receive time (s).
        seq: receive counter (1 for the first contact message).
    """

    contacts: object
    stamp: object
    error: str = ''
    received: float = 0.0
    seq: int = 0


@dataclass
class Counters:
    """What the node has seen and done since it started (reported in ``~/status``)."""

    received: int = 0
    refused: int = 0
    solved: int = 0
    failed: int = 0
    dropped: int = 0
    recorded: int = 0

    def to_dict(self) -> dict:
        """The counters as a dict."""
        return dict(self.__dict__)


@dataclass
class _Outcome:
    success: bool
    message: str
    result: object = None
    contacts: object = None
    contour_rule: str = 'contour: none'
    extra: dict = field(default_factory=dict)


class _LatestSlot:
    """A one-place mailbox for the auto_solve worker: a new set replaces an unsolved pending one."""

    def __init__(self):
        self._cond = threading.Condition()
        self._pending = None
        self._stopping = False
        self.busy = False

    def put(self, item):
        """Offer an item; returns the pending item it replaced (dropped), or None."""
        with self._cond:
            replaced = self._pending
            self._pending = item
            self._cond.notify()
            return replaced

    def take(self):
        """Wait for an item (None when stopping)."""
        with self._cond:
            while self._pending is None and not self._stopping:
                self._cond.wait()
            if self._stopping:
                return None
            item, self._pending = self._pending, None
            self.busy = True
            return item

    def done(self):
        """The worker finished an item."""
        with self._cond:
            self.busy = False
            self._cond.notify_all()

    def idle(self) -> bool:
        """Nothing pending and nothing being solved."""
        with self._cond:
            return self._pending is None and not self.busy

    def stop(self):
        """Wake the worker up to stop."""
        with self._cond:
            self._stopping = True
            self._cond.notify_all()


def parameter_table() -> list[tuple]:
    """The node's parameters: ``(name, default, description, constraint, read_only)``.

    ``constraint`` is ``('int', lo, hi)``, ``('float', lo, hi)``, a text (additional constraints)
    or None. The shipped config/grasp_ik.yaml lists the same names and defaults.

    Returns:
        The table, in declaration order.
    """
    return [
        ('examples', '', 'Example bag(s): a rosbag2 bag directory, a .mcap/.db3 file or a folder of bags '
         '(searched recursively). Empty: the shipped examples/default_examples. Read at start-up and by '
         '~/reload_examples (a change takes effect on the next reload).', 'an existing path, or empty', False),
        ('teach_folder', '', 'Folder of the teaching bags: every bag in it is loaded with the examples, and '
         '~/record_example writes one new bag per session into it (closed when the node shuts down). Empty: '
         'recorded examples are used at once but not saved.', 'a folder path, or empty', True),
        ('robot_description', '', 'The robot: a URDF file path or the URDF XML text itself. Empty: the shipped '
         'urdf/scara_gripper.urdf.', 'a URDF path or XML, or empty', True),
        ('search_mode', 'imitate', "Tree search: 'heuristic' (one greedy descent), 'hybrid' (every assignment, "
         "greedy joints; the paper's) or 'full' (exhaustive).", 'one of imitate, heuristic, hybrid, full', False),
        ('resolution', 20, 'R: values per discretized joint range (the paper used 20).', ('int', 2, 1000), False),
        ('examples_count', 5, 'T: nearest examples considered (at most the number loaded).',
         ('int', 1, 1000000), False),
        ('alpha', 0.5, 'Weight of the feature distance against the contact distance in d_T (eq. 11).',
         ('float', 0.0, 1.0), False),
        ('joint_weight', 1.0, 'Weight of the joint term in the total cost of a leaf.', ('float', 0.0, 1000.0),
         False),
        ('decay', 0.5, 'Weight ratio between successive joints of the hierarchy in the cost (> 0).',
         ('float', 0.0, 1.0), False),
        ('friction', 0.5, 'Friction coefficient mu of the contacts (friction cone half-angle atan(mu)).',
         ('float', 0.0, 10.0), False),
        ('fingertip_tolerance', 1e-6, 'Largest fingertip-to-contact error (m) accepted when an answer is '
         'verified by FK (> 0).', ('float', 0.0, 0.01), False),
        ('z_tolerance', 1e-3, 'Largest |z| (m) of a contact point, normal or contour vertex (the model is '
         'planar).', ('float', 0.0, 0.1), False),
        ('contour_max_age', 0.0, 'A contact set without a contour of the same stamp uses the latest contour '
         'received if their stamps differ by at most this (s); 0: no limit (always the latest); a tiny value '
         '(1e-9): equal stamps only.', ('float', 0.0, 1.0e9), False),
        ('teach_tolerance', 0.005, 'Largest fingertip-to-contact distance (m) of a recorded example.',
         ('float', 0.0, 0.1), False),
        ('auto_solve', False, 'Solve every incoming contact set without a service call (a worker keeps only '
         'the newest pending set; replaced sets are counted as dropped).', None, False),
        ('contacts_topic', 'contact_points', 'Input topic of the contact sets (geometry_msgs/PoseArray).',
         None, True),
        ('contour_topic', 'object_contour', 'Input topic of the object contours (geometry_msgs/PolygonStamped).',
         None, True),
        ('joint_states_topic', 'joint_states', "Input topic of the robot's joint states (sensor_msgs/JointState), "
         'used by ~/record_example.', None, True),
        ('solution_topic', '~/joint_solution', 'Output topic of the solution (sensor_msgs/JointState, latched).',
         None, True),
        ('assignment_topic', '~/assignment', 'Output topic of the finger assignment (std_msgs/Int32MultiArray, '
         'latched).', None, True),
        ('markers_topic', '~/markers', 'Output topic of the RViz markers (visualization_msgs/MarkerArray, '
         'latched).', None, True),
        ('status_topic', '~/status', 'Output topic of the status events (std_msgs/String, JSON, latched).',
         None, True),
    ]


def _node_class():
    """Define the node class (ROS is imported here, so that ``--help`` works without it).

    Returns:
        The class :class:`GraspIKNode`.
    """
    from geometry_msgs.msg import PolygonStamped, PoseArray
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Int32MultiArray, String
    from std_srvs.srv import Trigger
    from visualization_msgs.msg import MarkerArray

    from grasp_ik_ros.bags import examples_bag as bags
    from grasp_ik_ros.core.config import SolverParams
    from grasp_ik_ros.core.database import ExampleDatabase
    from grasp_ik_ros.core.example import Example, ExampleSource
    from grasp_ik_ros.core.solver import GraspSolver
    from grasp_ik_ros.errors import GraspIKError
    from grasp_ik_ros.resources import default_examples_bag
    from grasp_ik_ros.robots.scara.model import RobotModel
    from grasp_ik_ros.ros import messages as ros_convert

    latched = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    inputs = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)

    class GraspIKNode(Node):
        """The grasp IK node (see the module docstring and docs/node.md).

        Args:
            node_name: the node's name.
            **kwargs: passed to :class:`rclpy.node.Node` (e.g. ``parameter_overrides``, ``context``).

        Raises:
            StartupError: the robot description cannot be read or an initial parameter is invalid.
        """

        def __init__(self, node_name: str = NODE_NAME, **kwargs):
            super().__init__(node_name, **kwargs)
            self._lock = threading.RLock()  # state: latest messages, database, counters
            self._solve_lock = threading.Lock()  # one solve at a time (service and worker)
            self._publish_lock = threading.Lock()
            self._counters = Counters()
            self._latest: Query | None = None
            self._contours: OrderedDict[int, tuple] = OrderedDict()  # stamp ns -> (stamp, (k, 2) contour)
            self._latest_contour = None  # (stamp ns, contour, stamp)
            self._joint_state = None  # (joints dict, stamp, monotonic receive time) or None
            self._joint_state_error = ''
            self._examples: list = []
            self._session_examples: list = []
            self._recorded: dict = {}  # query seq -> example id
            self._database = None
            self._load_error = 'the examples were not loaded yet'
            self._load_summary = ''
            self._writer = None
            self._session = f'teach_{time.strftime("%Y%m%d-%H%M%S")}_{os.getpid()}'
            self._closed = False
            self._slot = _LatestSlot()
            self._worker = None
            self._declare_parameters()
            self._robot = self._load_robot(self.get_parameter('robot_description').value)
            try:
                self._params = self._solver_params_from({}).validated()
            except GraspIKError as exc:
                raise StartupError(f'invalid parameter: {exc}') from None
            self._solver = GraspSolver(self._robot, None, self._params)
            self.add_on_set_parameters_callback(self._on_set_parameters)
            ok, message = self.reload_examples()
            self._log(ok, message)
            topic = self._param_str
            self._pub_solution = self.create_publisher(JointState, topic('solution_topic'), latched)
            self._pub_assignment = self.create_publisher(Int32MultiArray, topic('assignment_topic'), latched)
            self._pub_markers = self.create_publisher(MarkerArray, topic('markers_topic'), latched)
            self._pub_status = self.create_publisher(String, topic('status_topic'), latched)
            guard = self._guarded
            self.create_subscription(PolygonStamped, topic('contour_topic'), guard(self.handle_contour), inputs)
            self.create_subscription(PoseArray, topic('contacts_topic'), guard(self.handle_contacts), inputs)
            self.create_subscription(JointState, topic('joint_states_topic'), guard(self.handle_joint_state), inputs)
            self.create_service(Trigger, '~/solve', guard(self._srv_solve, service=True))
            self.create_service(Trigger, '~/reload_examples', guard(self._srv_reload, service=True))
            self.create_service(Trigger, '~/record_example', guard(self._srv_record, service=True))
            self._worker = threading.Thread(target=self._work, name='grasp_ik_auto_solve', daemon=True)
            self._worker.start()
            self._publish_status('start', ok, message)
            self.get_logger().info(
                f'ready: robot {self._robot.name!r} ({self._robot.n_fingers} fingers, base frame '
                f'{self._robot.base_frame!r}); contacts on {self._resolved("contacts_topic")}; '
                f'auto_solve={self.get_parameter("auto_solve").value}')

        # -------------------------------------------------------------------------- parameters
        def _declare_parameters(self) -> None:
            for name, default, description, constraint, read_only in parameter_table():
                desc = ParameterDescriptor(name=name, description=description, read_only=read_only)
                if isinstance(constraint, tuple):
                    kind, lo, hi = constraint
                    if kind == 'int':
                        desc.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
                        desc.additional_constraints = f'integer in [{lo}, {hi}]'
                    else:
                        desc.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi),
                                                                        step=0.0)]
                        desc.additional_constraints = f'number in [{lo:g}, {hi:g}]'
                elif isinstance(constraint, str):
                    desc.additional_constraints = constraint
                try:
                    self.declare_parameter(name, default, desc)
                except Exception as exc:  # rclpy's range or type check of an override
                    raise StartupError(f'invalid parameter {name}: {exc}') from None

        def _param_str(self, name: str) -> str:
            return str(self.get_parameter(name).value)

        def _resolved(self, name: str) -> str:
            try:
                return self.resolve_topic_name(self._param_str(name))
            except Exception:
                return self._param_str(name)

        def _solver_params_from(self, changes: dict):
            values = {}
            for pname, fname in SOLVER_FIELDS.items():
                values[fname] = changes[pname] if pname in changes else self.get_parameter(pname).value
            base = SolverParams()
            return replace(base, **values)

        def _check_value(self, name: str, value) -> str:
            """Why a parameter value is invalid ('' if it is fine), beyond the descriptors' ranges."""
            if name == 'examples' and value and not Path(os.path.expanduser(str(value))).exists():
                return f'no such bag or folder: {value}'
            if name == 'examples_count':
                with self._lock:
                    db = self._database
                if db is not None and value > len(db):
                    return (f'examples_count T = {value} is larger than the {len(db)} examples loaded: use '
                            f'T <= {len(db)}')
            if name == 'search_mode' and value not in SEARCH_MODES:
                return f'search_mode must be one of {", ".join(SEARCH_MODES)}; got {value!r}'
            return ''

        def _on_set_parameters(self, parameters):
            changes = {p.name: p.value for p in parameters}
            for name, value in changes.items():
                reason = self._check_value(name, value)
                if reason:
                    self.get_logger().warning(f'rejected {name} = {value!r}: {reason}')
                    return SetParametersResult(successful=False, reason=reason)
            solver_changes = {k: v for k, v in changes.items() if k in SOLVER_FIELDS}
            if solver_changes:
                try:
                    params = self._solver_params_from(solver_changes).validated()
                except GraspIKError as exc:
                    self.get_logger().warning(f'rejected {solver_changes}: {exc}')
                    return SetParametersResult(successful=False, reason=str(exc))
                with self._lock:
                    self._params = params
                self.get_logger().info(f'parameters changed ({", ".join(f"{k}={v!r}" for k, v in changes.items())}):'
                                       ' used from the next solve')
            return SetParametersResult(successful=True)

        # -------------------------------------------------------------------------- loading
        def _load_robot(self, description: str):
            try:
                text = str(description or '').strip()
                if not text:
                    return RobotModel.from_urdf()
                if text.startswith('<'):
                    return RobotModel.from_urdf(path='robot_description parameter', text=text)
                return RobotModel.from_urdf(os.path.expanduser(text))
            except (GraspIKError, OSError) as exc:
                raise StartupError(f'cannot read the robot description: {exc}') from None

        def _examples_path(self) -> Path:
            value = str(self.get_parameter('examples').value or '').strip()
            if value:
                return Path(os.path.expanduser(value))
            try:
                return default_examples_bag()
            except GraspIKError as exc:
                raise GraspIKError(f'examples is empty and the shipped example bag is missing ({exc}); set the '
                                   'examples parameter to a bag or folder of bags') from None

        def _teach_folder(self) -> Path | None:
            value = str(self.get_parameter('teach_folder').value or '').strip()
            return Path(os.path.expanduser(value)) if value else None

        def _load_all(self) -> tuple[list, str, list[str]]:
            """Read the examples bag(s) and the teaching bags (raises GraspIKError on a bad examples bag)."""
            robot = self._robot
            path = self._examples_path()
            report = bags.load_examples(path, robot, base_frame=robot.base_frame)
            examples = list(report.examples)
            seen = {e.source.id for e in examples}
            loaded_bags = {Path(b).resolve() for b in report.bags}
            warnings = list(report.warnings)
            parts = [f'{len(examples)} from {path} ({len(report.bags)} bag(s), {len(report.skipped)} skipped)']
            folder = self._teach_folder()
            if folder is not None and folder.is_dir():
                try:
                    teach_bags = bags.find_bags(folder)
                except GraspIKError:
                    teach_bags = []  # an empty teaching folder
                taught = 0
                for bag in teach_bags:
                    if Path(bag).resolve() in loaded_bags:
                        continue
                    try:
                        rep = bags.load_examples(bag, robot, base_frame=robot.base_frame)
                    except GraspIKError as exc:
                        warnings.append(f'teaching bag skipped: {exc}')
                        continue
                    for ex in rep.examples:
                        if ex.source.id not in seen:
                            seen.add(ex.source.id)
                            examples.append(ex)
                            taught += 1
                    warnings.extend(rep.warnings)
                parts.append(f'{taught} from the teaching folder {folder} ({len(teach_bags)} bag(s))')
            with self._lock:
                session = list(self._session_examples)
            for ex in session:
                if ex.source.id not in seen:
                    seen.add(ex.source.id)
                    examples.append(ex)
            if session:
                parts.append(f'{len(session)} recorded in this session')
            return examples, '; '.join(parts), warnings

        def reload_examples(self) -> tuple[bool, str]:
            """(Re)load the examples; a failure keeps the examples loaded before.

            Returns:
                (success, one-line message).
            """
            try:
                examples, summary, warnings = self._load_all()
                database = ExampleDatabase(examples, joint_names=self._robot.joint_names)
                with self._solve_lock, self._lock:
                    self._solver.set_database(database)
                    self._database = database
                    self._examples = examples
                    self._load_error = ''
                    self._load_summary = summary
            except Exception as exc:
                reason = str(exc) if isinstance(exc, (GraspIKError, OSError)) else f'{type(exc).__name__}: {exc}'
                reason = ' '.join(reason.split())
                with self._lock:
                    kept = len(self._database) if self._database is not None else 0
                    if self._database is None:
                        self._load_error = reason
                what = (f'keeping the {kept} examples loaded before' if kept else 'no examples are loaded')
                return False, f'loading the examples failed ({what}): {reason}'
            for line in warnings[:5]:
                self.get_logger().warning(line)
            more = f', {len(warnings)} warning(s) (see the log)' if warnings else ''
            return True, f'loaded {len(examples)} examples: {summary}{more}'

        # -------------------------------------------------------------------------- inputs
        def handle_contour(self, msg) -> None:
            """Keep a contour for pairing (refused ones are logged and reported in ``~/status``)."""
            try:
                contour = ros_convert.polygon_to_contour(msg, self._robot.base_frame,
                                                         float(self.get_parameter('z_tolerance').value))
            except GraspIKError as exc:
                text = f'refused the contour at stamp {ros_convert.format_stamp(msg.header.stamp)}: {exc}'
                self.get_logger().warning(text)
                self._publish_status('refused', False, text, stamp=msg.header.stamp)
                return
            key = ros_convert.stamp_key(msg.header.stamp)
            stamp = ros_convert.copy_stamp(msg.header.stamp)
            with self._lock:
                self._contours[key] = (stamp, contour)
                self._contours.move_to_end(key)
                while len(self._contours) > CONTOUR_BUFFER:
                    self._contours.popitem(last=False)
                self._latest_contour = (key, contour, stamp)

        def handle_contacts(self, msg) -> None:
            """Convert and keep a contact set; queue it for the worker in auto_solve mode."""
            stamp = ros_convert.copy_stamp(msg.header.stamp)
            try:
                contacts = ros_convert.pose_array_to_contacts(
                    msg, self._robot.base_frame, self._robot.n_fingers,
                    z_tolerance=float(self.get_parameter('z_tolerance').value))
                error = ''
            except GraspIKError as exc:
                contacts, error = None, str(exc)
            except Exception as exc:  # anything unexpected in the conversion: refuse, keep serving
                contacts, error = None, f'cannot read the contact set: {type(exc).__name__}: {exc}'
            with self._lock:
                self._counters.received += 1
                query = Query(contacts, stamp, error, time.monotonic(), self._counters.received)
                self._latest = query
                if error:
                    self._counters.refused += 1
            if error:
                text = f'refused the contact set at stamp {ros_convert.format_stamp(stamp)}: {error}'
                self.get_logger().warning(text)
                self._publish_status('refused', False, text, stamp=stamp)
                return
            if self.get_parameter('auto_solve').value:
                replaced = self._slot.put(query)
                if replaced is not None:
                    with self._lock:
                        self._counters.dropped += 1
                        dropped = self._counters.dropped
                    self.get_logger().info(
                        f'auto_solve: dropped the contact set at stamp {ros_convert.format_stamp(replaced.stamp)} '
                        f'(superseded by {ros_convert.format_stamp(stamp)} while solving; {dropped} dropped so far)',
                        throttle_duration_sec=1.0)

        def handle_joint_state(self, msg) -> None:
            """Keep the robot's current joint values (for teaching)."""
            try:
                joints = ros_convert.joint_state_to_dict(msg, self._robot.joint_names)
            except GraspIKError as exc:
                with self._lock:
                    self._joint_state_error = str(exc)
                return
            with self._lock:
                self._joint_state = (joints, ros_convert.copy_stamp(msg.header.stamp), time.monotonic())
                self._joint_state_error = ''

        # -------------------------------------------------------------------------- solving
        def _pair_contour(self, query: Query):
            """The contact set with its contour (equal stamp, else the latest within contour_max_age)."""
            key = ros_convert.stamp_key(query.stamp)
            max_age = float(self.get_parameter('contour_max_age').value)
            with self._lock:
                exact = self._contours.get(key)
                latest = self._latest_contour
            if exact is not None:
                contour, rule = exact[1], 'contour: same stamp'
            elif latest is not None and (max_age <= 0 or abs(latest[0] - key) <= max_age * 1e9):
                contour, rule = latest[1], f'contour: latest (stamp {ros_convert.format_stamp(latest[2])})'
            else:
                return query.contacts, 'contour: none'
            cs = query.contacts
            try:
                paired = type(cs).create(cs.points, cs.normals, contour=contour, frame_id=cs.frame_id,
                                         stamp=cs.stamp)
            except GraspIKError as exc:
                return cs, f'contour: not used ({exc})'
            return paired, rule

        def solve_query(self, query: Query, source: str) -> tuple[bool, str]:
            """Solve one received contact set and publish the answer (nothing on failure but ``~/status``).

            Args:
                query: the contact set.
                source: ``'service'`` or ``'auto_solve'`` (reported in ``~/status``).

            Returns:
                (success, one-line message).
            """
            outcome = self._solve(query)
            stamp_text = ros_convert.format_stamp(query.stamp)
            message = ' '.join(f'{outcome.message} [stamp {stamp_text}; {outcome.contour_rule}]'.split())
            with self._lock:
                if outcome.success:
                    self._counters.solved += 1
                else:
                    self._counters.failed += 1
            if outcome.success:
                self._publish_answer(outcome, query)
                self.get_logger().info(f'{source}: {message}')
            else:
                self.get_logger().warning(f'{source}: {message}')
            result = outcome.result
            self._publish_status('solve', outcome.success, message, stamp=query.stamp, source=source,
                                 assignment=list(result.assignment) if outcome.success else None,
                                 time_ms=(result.stats.get('time_ms') if result is not None else None),
                                 positions=list(result.positions) if outcome.success else None)
            return outcome.success, message

        def _solve(self, query: Query) -> _Outcome:
            rule = 'contour: none'
            try:
                contacts, rule = self._pair_contour(query)
                with self._solve_lock:
                    with self._lock:
                        params = self._params
                        database = self._database
                        load_error = self._load_error
                    if database is None:
                        return _Outcome(False, f'failed: no examples loaded ({load_error}); fix the examples '
                                        'parameter and call ~/reload_examples', contour_rule=rule)
                    if self._solver.params != params:
                        self._solver = self._solver.with_params(**asdict(params))
                    result = self._solver.solve(contacts)
                return _Outcome(result.success, result.summary(), result, contacts, rule)
            except GraspIKError as exc:
                return _Outcome(False, f'failed: {exc}', contour_rule=rule)
            except Exception as exc:  # a bug in the solver must not take the node down
                self.get_logger().error(f'solver exception:\n{traceback.format_exc()}')
                return _Outcome(False, f'failed: internal error in the solver: {type(exc).__name__}: {exc}',
                                contour_rule=rule)

        def _publish_answer(self, outcome: _Outcome, query: Query) -> None:
            result = outcome.result
            try:
                markers = ros_convert.result_to_markers(result, self._robot, outcome.contacts, query.stamp)
            except Exception as exc:  # markers are a convenience: never lose the answer for them
                self.get_logger().error(f'cannot build the markers: {type(exc).__name__}: {exc}')
                markers = None
            with self._publish_lock:
                self._pub_assignment.publish(ros_convert.assignment_to_msg(result.assignment))
                if markers is not None:
                    self._pub_markers.publish(markers)
                self._pub_solution.publish(ros_convert.result_to_joint_state(result, query.stamp))

        def solve_latest(self) -> tuple[bool, str]:
            """The ``~/solve`` service: solve the latest contact set.

            Returns:
                (success, one-line message).
            """
            with self._lock:
                query = self._latest
            if query is None:
                text = (f'failed: no contact set received yet on {self._resolved("contacts_topic")} '
                        f'(geometry_msgs/PoseArray in {self._robot.base_frame!r}, one pose per finger)')
                self._publish_status('solve', False, text, source='service')
                return False, text
            if query.error:
                text = (f'failed: the latest contact set (stamp {ros_convert.format_stamp(query.stamp)}) was '
                        f'refused: {query.error}')
                self._publish_status('solve', False, text, stamp=query.stamp, source='service')
                return False, text
            return self.solve_query(query, 'service')

        def _work(self) -> None:
            while True:
                query = self._slot.take()
                if query is None:
                    return
                try:
                    self.solve_query(query, 'auto_solve')
                except Exception as exc:  # publishing after shutdown, ...
                    if not self._closed:
                        self.get_logger().error(f'auto_solve worker: {type(exc).__name__}: {exc}')
                finally:
                    self._slot.done()

        def auto_solve_idle(self) -> bool:
            """Nothing pending or being solved by the auto_solve worker."""
            return self._slot.idle()

        # -------------------------------------------------------------------------- teaching
        def record_example(self) -> tuple[bool, str]:
            """The ``~/record_example`` service: latest contacts + current joint states -> a new example.

            Returns:
                (success, one-line message).
            """
            robot = self._robot
            with self._lock:
                query = self._latest
                joint_state = self._joint_state
                js_error = self._joint_state_error
                already = self._recorded.get(query.seq) if query is not None else None
            if query is None:
                return False, 'failed: no contact set received yet: publish the contacts the fingers hold first'
            if query.error:
                return False, f'failed: the latest contact set was refused: {query.error}'
            if already is not None:
                return False, (f'failed: this contact set (stamp {ros_convert.format_stamp(query.stamp)}) is already '
                               f'recorded as example {already!r}: publish a new contact set to record another')
            if joint_state is None:
                detail = f' (the last one was refused: {js_error})' if js_error else ''
                topic = self._resolved('joint_states_topic')
                return False, (f'failed: no joint state received yet on {topic}{detail}: the robot must publish '
                               f'sensor_msgs/JointState with {list(robot.joint_names)}')
            joints = joint_state[0]
            contacts, rule = self._pair_contour(query)
            try:
                assignment, err = ros_convert.fingertip_assignment(robot, joints, contacts)
                tol = float(self.get_parameter('teach_tolerance').value)
                friction = float(self.get_parameter('friction').value)
                problems = robot.violations(robot.vector(joints), replace(contacts, contour=None), assignment,
                                            friction=friction, tol=tol)  # the taught grasp, not the object
                if problems:
                    return False, (f'failed: the hand does not hold these contacts: {"; ".join(problems[:3])} '
                                   f'(teach_tolerance {tol:g} m)')
                with self._lock:
                    k = len(self._session_examples)
                folder = self._teach_folder()
                bag_path = folder / self._session if folder is not None else None
                source = ExampleSource(f'{self._session}:{k}', '', 'taught', str(bag_path or ''),
                                       float(contacts.stamp or 0.0))
                example = Example(contacts, tuple(int(a) for a in assignment), dict(joints), source)
                with self._lock:
                    examples = list(self._examples) + [example]
                database = ExampleDatabase(examples, joint_names=robot.joint_names)
                saved = 'not saved (teach_folder is empty)'
                if bag_path is not None:
                    if self._writer is None:
                        self._writer = bags.ExampleBagWriter(bag_path)
                    self._writer.add(example)
                    saved = f'saved to {bag_path} when the node shuts down'
                with self._solve_lock, self._lock:
                    self._solver.set_database(database)
                    self._database = database
                    self._examples = examples
                    self._session_examples.append(example)
                    self._recorded[query.seq] = source.id
                    self._counters.recorded += 1
            except GraspIKError as exc:
                return False, f'failed: {exc}'
            except Exception as exc:
                self.get_logger().error(f'record_example:\n{traceback.format_exc()}')
                return False, f'failed: internal error: {type(exc).__name__}: {exc}'
            asg = ', '.join(f'{f}->contact {c}' for f, c in zip(robot.finger_names, assignment))
            return True, (f'recorded example {source.id!r}: {asg}; max tip error {err:.1e} m; {rule}; '
                          f'{len(examples)} examples now; {saved}')

        # -------------------------------------------------------------------------- services
        def _log(self, ok: bool, message: str, failure: str = 'error') -> None:
            # rclpy refuses a change of severity at one call site: one call site per severity
            if ok:
                self.get_logger().info(message)
            elif failure == 'warning':
                self.get_logger().warning(message)
            else:
                self.get_logger().error(message)

        def _guarded(self, callback, service: bool = False):
            """The callback, with any exception logged (and answered for a service): the node keeps serving."""
            def run(*args):
                try:
                    return callback(*args)
                except Exception as exc:
                    self.get_logger().error(f'{callback.__name__}: {type(exc).__name__}: {exc}\n'
                                            f'{traceback.format_exc()}')
                    if service:
                        response = args[1]
                        response.success = False
                        response.message = f'failed: internal error: {type(exc).__name__}: {exc}'
                        return response
                    return None

            run.__name__ = callback.__name__
            return run

        def _srv_solve(self, request, response):
            response.success, response.message = self.solve_latest()
            return response

        def _srv_reload(self, request, response):
            ok, message = self.reload_examples()
            self._log(ok, message)
            self._publish_status('reload', ok, message)
            response.success, response.message = ok, message
            return response

        def _srv_record(self, request, response):
            ok, message = self.record_example()
            self._log(ok, message, 'warning')
            self._publish_status('record', ok, message)
            response.success, response.message = ok, message
            return response

        # -------------------------------------------------------------------------- status
        def status(self) -> dict:
            """Counters and state (what ``~/status`` carries besides the event)."""
            with self._lock:
                return {
                    'counters': self._counters.to_dict(),
                    'examples': len(self._database) if self._database is not None else 0,
                    'auto_solve': bool(self.get_parameter('auto_solve').value),
                    'search_mode': self._params.mode,
                }

        def _publish_status(self, event: str, success: bool, message: str, stamp=None, **extra) -> None:
            body = {'event': event, 'success': bool(success), 'message': message,
                    'stamp': ros_convert.format_stamp(stamp) if stamp is not None else None}
            body.update({k: v for k, v in extra.items()})
            body.update(self.status())
            try:
                text = json.dumps(body, allow_nan=False, default=float)
            except ValueError:
                body = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in body.items()}
                text = json.dumps(body, default=str)
            try:
                with self._publish_lock:
                    self._pub_status.publish(String(data=text))
            except Exception as exc:  # after shutdown
                if not self._closed:
                    self.get_logger().error(f'cannot publish the status: {exc}')

        # -------------------------------------------------------------------------- shutdown
        def close(self) -> None:
            """Stop the worker and close the teaching bag (idempotent); call before ``destroy_node``."""
            if self._closed:
                return
            self._closed = True
            self._slot.stop()
            if self._worker is not None:
                self._worker.join(timeout=10.0)
            writer, self._writer = self._writer, None
            if writer is not None:
                try:
                    if writer.count:
                        path = writer.close()
                        self.get_logger().info(f'saved {writer.count} recorded example(s) to {path}')
                    else:
                        writer.abort()
                except Exception as exc:
                    self.get_logger().error(f'cannot close the teaching bag: {exc}')

    return GraspIKNode


_NODE_CLASS = None


def node_class():
    """The node class (imports rclpy on first use); also importable as ``grasp_ik_ros.ros.node.GraspIKNode``.

    Returns:
        :class:`GraspIKNode`.
    """
    global _NODE_CLASS
    if _NODE_CLASS is None:
        _NODE_CLASS = _node_class()
    return _NODE_CLASS


def __getattr__(name: str):
    """Module attribute ``GraspIKNode``, defined on first access (rclpy is imported then)."""
    if name == 'GraspIKNode':
        return node_class()
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')


def main(args: Sequence[str] | None = None) -> int:
    """Run the node until SIGINT or SIGTERM (or ``rclpy`` shutdown).

    Args:
        args: command-line arguments without the program name; None reads ``sys.argv[1:]``.

    Returns:
        The exit status: 0 after a clean shutdown, 2 when the node cannot start (the reason is logged).
    """
    argv = list(sys.argv[1:] if args is None else args)
    own, ros = split_ros_args(argv)
    build_parser().parse_args(own)

    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    if hasattr(faulthandler, 'register') and hasattr(signal, 'SIGUSR1'):
        faulthandler.register(signal.SIGUSR1, all_threads=True)  # `kill -USR1 <pid>`: Python stacks to stderr
    rclpy.init(args=[NODE_NAME, *ros])
    node = None
    status = 0
    try:
        node = node_class()()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        # spin with a timeout: rclpy's signal handler shuts the context down, and very rarely (a
        # race in rclpy 7.1) the wake-up of a wait without a timeout is lost; the loop sees the
        # shut-down context within SPIN_PERIOD instead of waiting forever
        while rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_PERIOD)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except StartupError as exc:
        rclpy.logging.get_logger(NODE_NAME).fatal(f'cannot start: {exc}')
        print(f'{NODE_NAME}: cannot start: {exc}', file=sys.stderr)
        status = 2
    except Exception as exc:
        if rclpy.ok():
            raise
        # a signal shut the context down while the executor was between waits (rclpy then raises
        # RCLError "the given context is not valid" instead of ExternalShutdownException): a clean stop
        rclpy.logging.get_logger(NODE_NAME).debug(f'stopped by shutdown: {type(exc).__name__}: {exc}')
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return status


if __name__ == '__main__':
    sys.exit(main())
