"""The rclpy node ``grasp_ik_node``: contact points in, tree-solver answers out (see docs/node.md).

Interface (names relative to the node; every name, type, QoS and rule is documented in docs/node.md):

* subscriptions ``contact_points`` (``geometry_msgs/PoseArray``, robot base frame, pose x axis =
  outward normal), ``object_contour`` (``geometry_msgs/PolygonStamped``, optional; paired with a
  contact set by equal stamp, or the latest one within a positive ``contour_max_age``), ``~/shape``
  (``visualization_msgs/Marker`` TRIANGLE_LIST, optional, 3-D robots; paired by the same rule; an
  unusable contour or shape is ignored with the reason and the contacts solved alone),
  ``joint_states`` (``sensor_msgs/JointState``, for teaching); their QoS can be set with rclpy's
  ``qos_overrides`` parameters;
* services ``~/solve``, ``~/reload_examples``, ``~/record_example`` (all ``std_srvs/Trigger``);
* latched publishers (reliable, transient local, depth 1) ``~/joint_solution``
  (``sensor_msgs/JointState``, stamp = the solved contact set's), ``~/assignment``
  (``std_msgs/Int32MultiArray``), ``~/markers`` (``visualization_msgs/MarkerArray``) and
  ``~/status`` (``std_msgs/String``, one JSON object per event, with the counters).

A failed solve publishes nothing on the three result topics (so nothing stale looks new); the
reason is the service's ``message`` and a ``~/status`` event. With ``auto_solve`` every incoming
contact set is solved by a worker thread that keeps only the newest pending set; the sets replaced
while it was busy are counted as dropped (``~/status``, log).

Threads (:class:`~grasp_ik_ros.ros.running.NodeRunner`): ``~/solve`` is served by a hidden helper node
(``_<name>_solve``, the same process and name space) on a single-threaded executor and thread of
its own, so the solve path pays no hand-off between threads and a long solve blocks nothing else;
the input subscriptions are on two more hidden nodes, each on a thread of its own
(:mod:`grasp_ik_ros.ros.intake`), which ``~/solve`` syncs with before it reads the latest set; the
node's other services and its parameter services are in callback groups of their own on a
multi-threaded executor. Outputs, status events and their log lines go through the
:class:`~grasp_ik_ros.ros.outbox.Outbox` after the service has answered.

The parameters are in :mod:`grasp_ik_ros.ros.parameters`, the message fields in
:mod:`grasp_ik_ros.messages`, the markers in :mod:`grasp_ik_ros.ros.markers`, the executors,
the signals and ``main`` in :mod:`grasp_ik_ros.ros.running`; the executable
(:mod:`grasp_ik_ros.ros.command`) answers ``--help`` before it imports them; the input callbacks
(``_receive_*``, ``handle_*``) are the mixin :class:`~grasp_ik_ros.ros.receivers.InputReceivers`.
"""

from __future__ import annotations

import sys
import threading
import time
import traceback
from collections import Counter
from dataclasses import asdict, dataclass
from functools import partial

from geometry_msgs.msg import PolygonStamped, PoseArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSPolicyKind, QoSProfile, ReliabilityPolicy
from rclpy.qos_overriding_options import QoSOverridingOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Int32MultiArray, String
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray

from grasp_ik_ros import messages
from grasp_ik_ros.bags import feature_cache
from grasp_ik_ros.core.coherence import Coherence
from grasp_ik_ros.core.config import SETTINGS_BY_NAME
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.database import ExampleDatabase
from grasp_ik_ros.core.robot import Robot
from grasp_ik_ros.core.solver import GraspSolver, SolveResult
from grasp_ik_ros.errors import GraspIKError
from grasp_ik_ros.robots.urdf import obstacles
from grasp_ik_ros.ros import loading
from grasp_ik_ros.ros.command import NODE_NAME
from grasp_ik_ros.ros.errors import StartupError, one_line
from grasp_ik_ros.ros.inputs import ContourBuffer, JointStateSlot, LatestSlot, Query, ShapeBuffer
from grasp_ik_ros.ros.intake import Intake, IntakeStats
from grasp_ik_ros.ros.markers import result_to_markers
from grasp_ik_ros.ros.outbox import LatchedOutput, Outbox
from grasp_ik_ros.ros.parameters import (
    descriptor,
    parameter_problem,
    parameter_table,
    solver_params,
    unknown_parameters,
)
from grasp_ik_ros.ros.receivers import MAX_CONTOUR_MESSAGE_VERTICES, MAX_SHAPE_MESSAGE_BYTES, InputReceivers
from grasp_ik_ros.ros.teaching import TeachingSession, check_teach_folder, extended

#: How long (s) a shutdown waits for the running callbacks and the outbox; SIGTERM exits within about this.
SHUTDOWN_GRACE = 0.4
__all__ = ['GraspIKNode', 'MAX_CONTOUR_MESSAGE_VERTICES', 'MAX_SHAPE_MESSAGE_BYTES', 'SHUTDOWN_GRACE']

LATCHED = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: robot_state_publisher's /robot_description: reliable, transient local, depth 1.
DESCRIPTION_QOS = LATCHED
#: Longest wait (s) at start-up for the robot description on ``robot_description_topic``.
ROBOT_DESCRIPTION_WAIT = 10.0


def input_qos() -> QoSProfile:
    """The default QoS of an input subscription: reliable, volatile, keep last 10.

    A new object each time: rclpy writes the ``qos_overrides`` into the profile it is given.
    """
    return QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


#: The input QoS policies that rclpy's ``qos_overrides.<topic>.subscription.<policy>`` parameters set.
INPUT_OVERRIDES = QoSOverridingOptions([QoSPolicyKind.RELIABILITY, QoSPolicyKind.DURABILITY,
                                        QoSPolicyKind.HISTORY, QoSPolicyKind.DEPTH])


@dataclass
class Counters:
    """What the node has seen and done since it started (reported in ``~/status``)."""

    received: int = 0
    refused: int = 0
    solved: int = 0
    failed: int = 0
    dropped: int = 0
    recorded: int = 0


@dataclass
class Outcome:
    """One solve: success, the one-line message, the result and the contact set solved (with its contour)."""

    success: bool
    message: str
    result: SolveResult | None = None
    contacts: ContactSet | None = None
    contour_rule: str = 'contour: none'


class GraspIKNode(InputReceivers, Node):
    """The grasp IK node (see the module docstring and docs/node.md).

    Args:
        node_name: the node's name.
        **kwargs: passed to :class:`rclpy.node.Node` (e.g. ``parameter_overrides``, ``context``).

    Raises:
        StartupError: the robot description cannot be read, an initial parameter is invalid (a topic
            name, the teaching folder, a range), or an entity cannot be created.
    """

    def __init__(self, node_name: str = NODE_NAME, **kwargs):
        super().__init__(node_name, **kwargs)
        self._lock = threading.RLock()  # state: latest contact set, database, counters
        self._solve_lock = threading.Lock()  # one solve at a time (service and worker)
        self._examples_lock = threading.Lock()  # one change of the examples at a time (reload, record)
        self._activity = threading.Condition()
        self._running: Counter[str] = Counter()  # callbacks running now, by name
        self._counters = Counters()
        self._latest: Query | None = None
        self._contours, self._shapes = ContourBuffer(), ShapeBuffer()
        self._obstacles: tuple[tuple, tuple[str, ...]] = ((), ())  # ~/obstacles: (shapes, names), base frame
        self._joint_states = JointStateSlot()
        self._database: ExampleDatabase | None = None
        self._load_error = 'the examples were not loaded yet'
        self._closed = False
        self.close_error = ''
        self._slot = LatestSlot()
        self._intakes: tuple[Intake, ...] = ()  # the input subscriptions' nodes and threads (ros/intake.py)
        self._intake_stats = IntakeStats()
        self._worker: threading.Thread | None = None
        self._outbox = Outbox(self._outbox_failed)
        for row in parameter_table():
            try:
                self.declare_parameter(row.name, row.default, descriptor(row))
            except Exception as exc:  # rclpy's range or type check of an override
                raise StartupError(f'invalid parameter {row.name}: {exc}') from None
        self._topic_description = ''  # the last URDF received on robot_description_topic
        self._robot = self.load_robot()
        try:
            self._params = solver_params(self._value)
        except GraspIKError as exc:
            raise StartupError(f'invalid parameter: {exc}') from None
        self._solver = GraspSolver(self._robot, None, self._params)
        #: The last answer: a close contact set keeps its choice (coherence_tolerance, core/coherence.py).
        self._coherence = Coherence()
        folder = loading.teach_folder(self._value('teach_folder'))
        check_teach_folder(folder)
        self._teaching = TeachingSession(folder)
        recovered = self._teaching.recover(self._robot)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        ok, message = self.reload_examples()
        unknown = unknown_parameters(self._parameter_overrides)  # a misspelt one is never ignored in silence
        for line in unknown:
            self.get_logger().warning(line)
        message = '; '.join([*recovered, message, *unknown])
        self._create_entities()
        self._worker = threading.Thread(target=self._work, name='grasp_ik_auto_solve', daemon=True)
        self._worker.start()
        self._log(ok, message)
        self._publish_status('start', ok, message)
        self.get_logger().info(
            f'ready: robot {self._robot.name!r} ({self._robot.n_fingers} fingers, base frame '
            f'{self._robot.base_frame!r}); contacts on {self._resolved("contacts_topic")}; '
            f'auto_solve={self._value("auto_solve")}')

    def load_robot(self, description: str | None = None, hand: str | None = None, semantic: str | None = None,
                   package_dirs: str | None = None) -> Robot:
        """The robot of the ``robot_description`` and ``hand_description`` parameters (or of the values given).

        With ``robot_description_topic`` set and no description given, the node waits (up to
        :data:`ROBOT_DESCRIPTION_WAIT` s) for the URDF on that topic.

        Raises:
            StartupError: the description cannot be read (or did not arrive).
        """
        if description is None or not str(description).strip():
            description = self.get_parameter('robot_description').value if description is None else description
            topic = str(self._value('robot_description_topic') or '')
            if topic and not str(description or '').strip():
                if not self._topic_description:
                    self._topic_description = self._wait_for_description(topic)
                description = self._topic_description
        if hand is None:
            hand = self.get_parameter('hand_description').value
        semantic = self._value('semantic_description') if semantic is None else semantic
        package_dirs = self._value('package_dirs') if package_dirs is None else package_dirs
        return loading.load_robot(description, hand, semantic, package_dirs)

    def _wait_for_description(self, topic: str) -> str:
        received: list[str] = []
        sub = self.create_subscription(String, self._topic('robot_description_topic'),
                                       lambda msg: received.append(msg.data), DESCRIPTION_QOS)
        executor = SingleThreadedExecutor(context=self.context)
        executor.add_node(self)
        try:
            deadline = time.monotonic() + ROBOT_DESCRIPTION_WAIT
            while not received and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
        finally:
            executor.remove_node(self)
            executor.shutdown(timeout_sec=0)
            self.destroy_subscription(sub)
        if not received:
            raise StartupError(f'no robot description arrived on {self.resolve_topic_name(topic)} within '
                               f'{ROBOT_DESCRIPTION_WAIT:g} s (robot_description_topic); is robot_state_publisher '
                               'running?')
        return received[-1]

    def _switch_robot(self, robot: Robot) -> tuple[bool, str]:
        """Use another robot: a new solver, and the examples reloaded for it (a cold start when there are none)."""
        with self._solve_lock, self._lock:
            self._robot = robot
            self._solver = GraspSolver(robot, None, self._params)
            self._database = None
            self._load_error = 'the examples of the new robot were not loaded'
        ok, message = self.reload_examples()
        text = f'robot {robot.name!r} ({robot.n_fingers} fingers, base frame {robot.base_frame!r}); {message}'
        self._log(ok, text)
        self._publish_status('robot', ok, text)
        return ok, text

    def _receive_description(self, msg) -> None:
        try:
            robot = self.load_robot(msg.data)
            if not str(self._value('robot_description') or '').strip():
                self._topic_description = msg.data
        except GraspIKError as exc:
            text = f'refused the robot description from {self._resolved("robot_description_topic")} (keeping ' \
                   f'robot {self._robot.name!r}): {exc}'
            self.get_logger().warning(text)
            self._publish_status('refused', False, text)
            return
        if robot != self._robot:
            self._switch_robot(robot)

    def _create_entities(self) -> None:
        topic = self._topic
        try:
            if str(self._value('robot_description_topic') or ''):
                self.create_subscription(String, topic('robot_description_topic'),
                                         self._guarded(self._receive_description), DESCRIPTION_QOS,
                                         callback_group=MutuallyExclusiveCallbackGroup())
            self._out_solution, self._out_assignment, self._out_markers, self._out_status = (
                LatchedOutput(self, msgtype, topic(name), LATCHED, self._outbox) for msgtype, name in (
                    (JointState, 'solution_topic'), (Int32MultiArray, 'assignment_topic'),
                    (MarkerArray, 'markers_topic'), (String, 'status_topic')))
            guard, self._intakes = self._guarded, (Intake(self, 'inputs'), Intake(self, 'objects'))
            # on nodes and threads of their own, taken at once whatever runs, the objects (slow to decode) apart;
            # contacts, contours and shapes arrive undecoded: their size is checked before they are decoded
            for msgtype, name, callback, raw, intake in (
                    (PolygonStamped, 'contour_topic', self._receive_contour, True, self._intakes[1]),
                    (PoseArray, 'contacts_topic', self._receive_contacts, True, self._intakes[0]),
                    (Marker, 'shape_topic', self._receive_shape, True, self._intakes[1]),
                    (JointState, 'joint_states_topic', self.handle_joint_state, False, self._intakes[0])):
                intake.subscribe(msgtype, topic(name), guard(callback), input_qos(), INPUT_OVERRIDES, raw)
            self.create_subscription(MarkerArray, topic('obstacles_topic'), guard(self._receive_obstacles), LATCHED,
                                     callback_group=MutuallyExclusiveCallbackGroup())
            for name, callback in (('~/reload_examples', self._srv_reload), ('~/record_example', self._srv_record)):
                self.create_service(Trigger, name, guard(callback, service=True),
                                    callback_group=MutuallyExclusiveCallbackGroup())
            self.solve_node = Node(f'_{self.get_name()}_solve', namespace=self.get_namespace(), context=self.context,
                                   use_global_arguments=False, enable_rosout=False, start_parameter_services=False,
                                   parameter_overrides=[Parameter('start_type_description_service', value=False)])
            self.solve_node.create_service(Trigger, self.resolve_service_name('~/solve'),
                                           guard(self._srv_solve, service=True))
        except StartupError:
            raise
        except Exception as exc:  # an invalid QoS override, ...
            raise StartupError(one_line(exc)) from None

    def _receive_obstacles(self, msg) -> None:
        """``~/obstacles``: the whole set, in the base frame; a bad marker refused with its reason, the others kept."""
        shapes, names, refused = messages.obstacles_from_marker_array(msg, self._robot.base_frame)
        with self._lock:
            self._obstacles = (shapes, names)
        text = f'{len(shapes)} obstacles kept ({", ".join(names) or "none"})'
        if refused:
            text += '; ' + '; '.join(refused)
            self.get_logger().warning(text)
        if getattr(self._robot, 'collision', None) is None:
            text += '; this robot has no collision geometry: they are not checked'
        self._publish_status('obstacles', not refused, text)

    # -------------------------------------------------------------------------- parameters
    def _value(self, name: str):
        return self.get_parameter(name).value

    def _topic(self, name: str) -> str:
        value = str(self._value(name))
        try:
            self.resolve_topic_name(value)
        except Exception as exc:
            reason = one_line(exc).removeprefix('failed to resolve name: ')
            raise StartupError(f'invalid parameter {name} = {value!r}: {reason}') from None
        return value

    def _resolved(self, name: str) -> str:
        try:
            return self.resolve_topic_name(str(self._value(name)))
        except Exception:
            return str(self._value(name))

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        changes = {p.name: p.value for p in parameters}
        if {'robot_description', 'hand_description', 'semantic_description', 'package_dirs'} & set(changes):
            try:
                robot = self.load_robot(changes.get('robot_description'),
                                        changes.get('hand_description', self._value('hand_description')),
                                        changes.get('semantic_description'), changes.get('package_dirs'))
            except GraspIKError as exc:
                self.get_logger().warning(f'rejected the robot ({exc}); keeping robot {self._robot.name!r}')
                return SetParametersResult(successful=False, reason=f'{exc} (the robot is kept)')
            self._pending_robot = robot
        with self._lock:
            loaded = len(self._database) if self._database is not None else None
        for name, value in changes.items():
            reason = parameter_problem(name, value, loaded)
            if reason:
                self.get_logger().warning(f'rejected {name} = {value!r}: {reason}')
                return SetParametersResult(successful=False, reason=reason)
        solver_changes = {k: v for k, v in changes.items() if k in SETTINGS_BY_NAME}
        if solver_changes:
            try:
                params = solver_params(self._value, solver_changes)
            except GraspIKError as exc:
                self.get_logger().warning(f'rejected {solver_changes}: {exc}')
                return SetParametersResult(successful=False, reason=str(exc))
            with self._lock:
                self._params = params
            self.get_logger().info(f'parameters changed ({", ".join(f"{k}={v!r}" for k, v in changes.items())}):'
                                   ' used from the next solve')
        robot, self._pending_robot = getattr(self, '_pending_robot', None), None
        if robot is not None:  # after the new values are in place (the switch reads them)
            self._timer_once(lambda: self._switch_robot(robot))
        return SetParametersResult(successful=True)

    def _timer_once(self, action) -> None:
        """Run ``action`` once, soon, on the executor (after the parameter callback has returned)."""
        def fire():
            timer.cancel()
            self.destroy_timer(timer)
            action()

        timer = self.create_timer(0.0, fire)

    # -------------------------------------------------------------------------- loading
    def reload_examples(self) -> tuple[bool, str]:
        """(Re)load the examples; a failure keeps the examples loaded before.

        Returns:
            (success, one-line message).
        """
        with self._examples_lock:
            try:
                examples, summary, warnings = loading.load_all(
                    self._robot, loading.examples_path(self._value('examples'), self._robot), self._teaching.folder,
                    self._teaching.examples)
                database = feature_cache.database(examples, self._robot.joint_names) if examples else None
                self._use(database)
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
        count = self._params.examples_count
        clamp = (f'; examples_count T = {count} is larger than the {len(examples)} examples loaded: solves use '
                 f'T = {len(examples)} and say so') if count > len(examples) else ''
        return True, f'loaded {len(examples)} examples: {summary}{more}{clamp}'

    def _use(self, database: ExampleDatabase | None) -> None:
        """Solve with these examples (None: none, a cold start that imitates the home posture)."""
        with self._solve_lock, self._lock:
            self._solver.set_database(database)
            self._solver.prepare()  # the votes' left-out tests of the examples now, not in the first request
            self._database = database
            self._load_error = ''

    # -------------------------------------------------------------------------- solving
    def solve_query(self, query: Query, source: str) -> tuple[bool, str]:
        """Solve one received contact set; queue the answer's publishing (nothing on failure but ``~/status``).

        Args:
            query: the contact set.
            source: ``'service'`` or ``'auto_solve'`` (reported in ``~/status``).

        Returns:
            (success, one-line message).
        """
        outcome = self._solve(query)
        result = outcome.result
        posture = self._robot.posture(result.positions) if outcome.success else None
        notes = ''.join(f'; note: {note}' for note in (result.stats.get('notes', ()) if result is not None else ()))
        text = f'{outcome.message}; posture {posture}' if posture else outcome.message
        message = ' '.join(f'{text}{notes} [stamp {messages.format_stamp(query.stamp)}; {outcome.contour_rule}]'
                           .split())
        with self._lock:
            if outcome.success:
                self._counters.solved += 1
            else:
                self._counters.failed += 1
        self._publish_status('solve', outcome.success, message, stamp=query.stamp, source=source,
                             assignment=list(result.assignment) if outcome.success else None,
                             time_ms=(result.stats.get('time_ms') if result is not None else None),
                             coherence=result.coherence if result is not None else '',
                             positions=list(result.positions) if outcome.success else None, posture=posture,
                             log=f'{source}: {message}', answer=(outcome, query) if outcome.success else None,
                             taken=query.arrival.report() if query.arrival is not None else None)
        return outcome.success, message

    def _solve(self, query: Query) -> Outcome:
        rule = 'contour: none'
        try:
            # one rule for the optional inputs: an unusable contour or shape is ignored with the reason (in the
            # answer's message, ~/status and the log), the contacts solved alone
            pairing = self._contours.pair(query, float(self._value('contour_max_age')))
            shaped = self._shapes.pair(query, float(self._value('contour_max_age')), pairing.contacts)
            rule = pairing.rule if shaped.rule == 'shape: none' else f'{pairing.rule}; {shaped.rule}'
            for kind, paired in (('contour', pairing), ('shape', shaped)):
                if paired.ignored:
                    self.get_logger().warning(f'solving the contacts at stamp {messages.format_stamp(query.stamp)} '
                                              f'without their {paired.rule.removeprefix(f"{kind}: ")}')
            pairing = shaped
            with self._solve_lock:
                with self._lock:
                    params = self._params
                    database = self._database
                    load_error = self._load_error
                if database is None and load_error:
                    return Outcome(False, f'failed: no examples loaded ({load_error}); fix the examples '
                                   'parameter and call ~/reload_examples', contour_rule=rule)
                if self._solver.params != params:
                    self._solver = self._solver.with_params(**asdict(params))
                with self._lock:
                    shapes, names = self._obstacles
                if shapes:
                    obstacles.attach(pairing.contacts, shapes, names)
                started = time.perf_counter()
                result = self._coherence.solve(pairing.contacts, solver=self._solver)
                # the solve time reported is the whole call, as a caller of GraspSolver.solve pays it (the
                # solver's own time_ms leaves out the check of its answer)
                result.stats['time_ms'] = (time.perf_counter() - started) * 1e3
            return Outcome(result.success, result.summary(), result, pairing.contacts, rule)
        except GraspIKError as exc:
            return Outcome(False, f'failed: {exc}', contour_rule=rule)
        except Exception as exc:  # a bug in the solver must not take the node down
            self.get_logger().error(f'solver exception:\n{traceback.format_exc()}')
            return Outcome(False, f'failed: internal error in the solver: {type(exc).__name__}: {exc}',
                           contour_rule=rule)

    def _publish_answer(self, outcome: Outcome, query: Query) -> None:
        result = outcome.result
        self._out_assignment.publish(partial(messages.assignment_to_msg, result.assignment))
        self._out_markers.publish(partial(self._markers, outcome, query))
        self._out_solution.publish(partial(messages.result_to_joint_state, result, query.stamp))

    def _markers(self, outcome: Outcome, query: Query) -> MarkerArray | None:
        try:
            return result_to_markers(outcome.result, self._robot, outcome.contacts, query.stamp)
        except Exception as exc:  # markers are a convenience: never lose the answer for them
            self.get_logger().error(f'cannot build the markers: {type(exc).__name__}: {exc}')
            return None

    def solve_latest(self) -> tuple[bool, str]:
        """The ``~/solve`` service: solve the latest contact set.

        Returns:
            (success, one-line message).
        """
        self.sync_inputs()
        with self._lock:
            query = self._latest
        if query is None:
            text = (f'failed: no contact set received yet on {self._resolved("contacts_topic")} '
                    f'(geometry_msgs/PoseArray in {self._robot.base_frame!r}, one pose per finger)')
            self._publish_status('solve', False, text, source='service')
            return False, text
        if query.error:
            text = (f'failed: the latest contact set (stamp {messages.format_stamp(query.stamp)}) was '
                    f'refused: {query.error}')
            self._publish_status('solve', False, text, stamp=query.stamp, source='service')
            return False, text
        return self.solve_query(query, 'service')

    @property
    def intakes(self) -> tuple[Intake, ...]:
        """The input subscriptions' nodes and executors (each spun on a thread of its own by the runner)."""
        return self._intakes

    def sync_inputs(self, intakes: tuple[Intake, ...] | None = None) -> bool:
        """Take every input that has arrived before reading the latest (see :meth:`Intake.sync`)."""
        intakes = self._intakes if intakes is None else intakes
        return all([intake.sync() for intake in intakes])

    def _work(self) -> None:
        for query in iter(self._slot.take, None):
            try:
                self.sync_inputs(self._intakes[1:])  # the contour or shape sent before the set is paired
                self.solve_query(query, 'auto_solve')
            except Exception as exc:  # publishing after shutdown, ...
                if not self._closed:
                    self.get_logger().error(f'auto_solve worker: {type(exc).__name__}: {exc}')
            finally:
                self._slot.done()

    def auto_solve_idle(self) -> bool:
        """Nothing pending and nothing being solved by the auto_solve worker."""
        return self._slot.idle()

    # -------------------------------------------------------------------------- teaching
    def record_example(self) -> tuple[bool, str]:
        """The ``~/record_example`` service: latest contacts + current joint states -> a new example.

        The example is on the disk (with ``teach_folder``) before the answer says "saved"; if it cannot
        be saved, it is not recorded and the answer says why.

        Returns:
            (success, one-line message).
        """
        robot = self._robot
        self.sync_inputs()
        with self._lock:
            query = self._latest
        if query is None:
            return False, 'failed: no contact set received yet: publish the contacts the fingers hold first'
        if query.error:
            return False, f'failed: the latest contact set was refused: {query.error}'
        already = self._teaching.recorded_as(query.seq)
        if already is not None:
            return False, (f'failed: this contact set (stamp {messages.format_stamp(query.stamp)}) is already '
                           f'recorded as example {already!r}: publish a new contact set to record another')
        joints, why = self._joint_states.current(float(self._value('joint_state_max_age')))
        if joints is None:
            return False, (f'failed: no joint state to record on {self._resolved("joint_states_topic")}: '
                           f'{why or "none received yet"}; the robot must publish sensor_msgs/JointState with '
                           f'{list(robot.joint_names)}')
        pairing = self._contours.pair(query, float(self._value('contour_max_age')))
        try:
            with self._examples_lock:
                example, error, note = self._teaching.example(robot, joints, pairing.contacts,
                                                              float(self._value('teach_tolerance')),
                                                              float(self._value('friction')))
                with self._lock:
                    database = extended(self._database, example, robot.joint_names)
                saved = self._teaching.record(example, query.seq)
                self._use(database)
            with self._lock:
                self._counters.recorded += 1
        except GraspIKError as exc:
            return False, f'failed: {exc}'
        except Exception as exc:
            self.get_logger().error(f'record_example:\n{traceback.format_exc()}')
            return False, f'failed: internal error: {type(exc).__name__}: {exc}'
        held = ', '.join(f'{f}->contact {c}' for f, c in zip(robot.finger_names, example.assignment))
        note = f'; {note}' if note else ''
        return True, (f'recorded example {example.source.id!r}: {held}; max tip error {error:.1e} m; '
                      f'{pairing.rule}{note}; {len(database)} examples now; {saved}')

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
        """The callback, counted while it runs, with any exception logged (and answered for a service)."""
        name = callback.__name__

        def run(*args):
            with self._activity:
                self._running[name] += 1
            try:
                return callback(*args)
            except Exception as exc:
                self.get_logger().error(f'{name}: {type(exc).__name__}: {exc}\n{traceback.format_exc()}')
                if service:
                    response = args[1]
                    response.success = False
                    response.message = f'failed: internal error: {type(exc).__name__}: {exc}'
                    return response
                return None
            finally:
                with self._activity:
                    self._running[name] -= 1
                    self._activity.notify_all()

        run.__name__ = name
        return run

    def _srv_solve(self, request, response):
        response.success, response.message = self.solve_latest()
        return response

    def _srv_reload(self, request, response):
        ok, message = self.reload_examples()
        self._outbox.put(partial(self._log, ok, message))
        self._publish_status('reload', ok, message)
        response.success, response.message = ok, message
        return response

    def _srv_record(self, request, response):
        ok, message = self.record_example()
        self._outbox.put(partial(self._log, ok, message, 'warning'))
        self._publish_status('record', ok, message)
        response.success, response.message = ok, message
        return response

    # -------------------------------------------------------------------------- status
    def status(self) -> dict:
        """Counters and state (what ``~/status`` carries besides the event)."""
        with self._lock:
            return {
                'counters': dict(vars(self._counters)),
                'examples': len(self._database) if self._database is not None else 0,
                'auto_solve': bool(self._value('auto_solve')),
                'search_mode': self._params.mode.value,
            }

    def _publish_status(self, event: str, success: bool, message: str, stamp=None, log: str = '',
                        answer: tuple[Outcome, Query] | None = None, **extra) -> None:
        """Queue a status event (one job of the outbox: the answer's outputs first, the log line, the event)."""
        body = {'event': event, 'success': bool(success), 'message': message,
                'stamp': messages.format_stamp(stamp) if stamp is not None else None, **extra, **self.status()}
        self._outbox.put(partial(self._send_status, body, log, answer))

    def _send_status(self, body: dict, log: str, answer: tuple[Outcome, Query] | None) -> None:
        if answer is not None:
            self._publish_answer(*answer)
        if log and body['success']:  # a solved set is a debug line (~/status has it); a failure a warning
            self.get_logger().debug(log)
        elif log:
            self.get_logger().warning(log)
        self._out_status.publish(partial(self._status_msg, body))

    def _status_msg(self, body: dict):
        """The status message (built only for a subscriber): the body and how soon the inputs were taken."""
        return messages.status_to_msg({**body, 'intake': self._intake_stats.summary()})

    def _outbox_failed(self, exc: Exception) -> None:
        if not self._closed:
            self.get_logger().error(f'cannot publish: {type(exc).__name__}: {exc}')

    def flush(self, timeout: float = 5.0) -> bool:
        """Wait until everything queued for publishing is published; whether it was within ``timeout`` s."""
        return self._outbox.flush(timeout)

    # -------------------------------------------------------------------------- shutdown
    def running(self) -> list[str]:
        """The callbacks running now (their names)."""
        with self._activity:
            return sorted(name for name, count in self._running.items() if count > 0)

    def close(self, timeout: float = SHUTDOWN_GRACE) -> bool:
        """Save the teaching bag, stop the worker, wait for the running callbacks and the outbox.

        Idempotent (:meth:`destroy_node` calls it). A failure to save the teaching bag is logged and
        kept in :attr:`close_error`.

        Args:
            timeout: how long to wait for the running callbacks and the outbox (s).

        Returns:
            Whether every callback and the outbox finished within ``timeout``.
        """
        if self._closed:
            return True
        self._closed = True
        deadline = time.monotonic() + timeout
        self._slot.stop()
        try:
            saved, text = self._teaching.close()
        except GraspIKError as exc:
            self.close_error = str(exc)
            self.get_logger().error(self.close_error)
        else:
            if not saved:
                self.get_logger().warning(text)
            elif text:
                self.get_logger().info(text)
        with self._activity:
            self._activity.wait_for(lambda: not any(self._running.values()),
                                    max(0.0, deadline - time.monotonic()))
        if self._worker is not None:
            self._worker.join(max(0.0, deadline - time.monotonic()))
        flushed = self._outbox.stop(max(0.0, deadline - time.monotonic()))
        return flushed and not self.running() and not (self._worker is not None and self._worker.is_alive())

    def destroy_node(self) -> None:
        """Close (teaching bag, worker, outbox), then destroy the node and its solve node."""
        self.close()
        if getattr(self, 'solve_node', None) is not None:
            self.solve_node.destroy_node()
        for intake in self._intakes:
            intake.destroy()
        super().destroy_node()


if __name__ == '__main__':
    from grasp_ik_ros.ros.running import main

    sys.exit(main())
