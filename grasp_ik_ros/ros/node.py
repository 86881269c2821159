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

The parameters are in :mod:`grasp_ik_ros.ros.parameters`, the message fields in
:mod:`grasp_ik_ros.ros.messages`, the markers in :mod:`grasp_ik_ros.ros.markers`; the executable
(:mod:`grasp_ik_ros.ros.command`) answers ``--help`` before it imports this module.
"""

from __future__ import annotations

import faulthandler
import signal
import sys
import threading
import time
import traceback
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import rclpy
from geometry_msgs.msg import PolygonStamped, PoseArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Int32MultiArray, String
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from grasp_ik_ros.core.config import SETTINGS_BY_NAME
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.database import ExampleDatabase
from grasp_ik_ros.core.example import Example
from grasp_ik_ros.core.solver import GraspSolver, SolveResult
from grasp_ik_ros.errors import GraspIKError
from grasp_ik_ros.ros import loading, messages
from grasp_ik_ros.ros.command import NODE_NAME, build_parser, split_ros_args
from grasp_ik_ros.ros.errors import StartupError
from grasp_ik_ros.ros.inputs import ContourBuffer, LatestSlot, Query
from grasp_ik_ros.ros.markers import result_to_markers
from grasp_ik_ros.ros.parameters import descriptor, parameter_problem, parameter_table, solver_params
from grasp_ik_ros.ros.teaching import TeachingSession

#: Longest wait (s) of one executor turn in ``main`` (bounds the reaction to a shutdown).
SPIN_PERIOD = 0.25

LATCHED = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
INPUTS = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)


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
        return asdict(self)


@dataclass
class Outcome:
    """One solve: success, the one-line message, the result and the contact set solved (with its contour)."""

    success: bool
    message: str
    result: SolveResult | None = None
    contacts: ContactSet | None = None
    contour_rule: str = 'contour: none'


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
        self._contours = ContourBuffer()
        self._joint_state = None  # (joints dict, stamp, monotonic receive time) or None
        self._joint_state_error = ''
        self._examples: list[Example] = []
        self._teaching = TeachingSession()
        self._database: ExampleDatabase | None = None
        self._load_error = 'the examples were not loaded yet'
        self._closed = False
        self._slot = LatestSlot()
        self._worker: threading.Thread | None = None
        for row in parameter_table():
            try:
                self.declare_parameter(row.name, row.default, descriptor(row))
            except Exception as exc:  # rclpy's range or type check of an override
                raise StartupError(f'invalid parameter {row.name}: {exc}') from None
        self._robot = loading.load_robot(self.get_parameter('robot_description').value)
        try:
            self._params = solver_params(self._value)
        except GraspIKError as exc:
            raise StartupError(f'invalid parameter: {exc}') from None
        self._solver = GraspSolver(self._robot, None, self._params)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        ok, message = self.reload_examples()
        self._log(ok, message)
        topic = self._value
        self._pub_solution = self.create_publisher(JointState, topic('solution_topic'), LATCHED)
        self._pub_assignment = self.create_publisher(Int32MultiArray, topic('assignment_topic'), LATCHED)
        self._pub_markers = self.create_publisher(MarkerArray, topic('markers_topic'), LATCHED)
        self._pub_status = self.create_publisher(String, topic('status_topic'), LATCHED)
        guard = self._guarded
        self.create_subscription(PolygonStamped, topic('contour_topic'), guard(self.handle_contour), INPUTS)
        self.create_subscription(PoseArray, topic('contacts_topic'), guard(self.handle_contacts), INPUTS)
        self.create_subscription(JointState, topic('joint_states_topic'), guard(self.handle_joint_state), INPUTS)
        self.create_service(Trigger, '~/solve', guard(self._srv_solve, service=True))
        self.create_service(Trigger, '~/reload_examples', guard(self._srv_reload, service=True))
        self.create_service(Trigger, '~/record_example', guard(self._srv_record, service=True))
        self._worker = threading.Thread(target=self._work, name='grasp_ik_auto_solve', daemon=True)
        self._worker.start()
        self._publish_status('start', ok, message)
        self.get_logger().info(
            f'ready: robot {self._robot.name!r} ({self._robot.n_fingers} fingers, base frame '
            f'{self._robot.base_frame!r}); contacts on {self._resolved("contacts_topic")}; '
            f'auto_solve={self._value("auto_solve")}')

    # -------------------------------------------------------------------------- parameters
    def _value(self, name: str):
        return self.get_parameter(name).value

    def _resolved(self, name: str) -> str:
        try:
            return self.resolve_topic_name(str(self._value(name)))
        except Exception:
            return str(self._value(name))

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        changes = {p.name: p.value for p in parameters}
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
        return SetParametersResult(successful=True)

    # -------------------------------------------------------------------------- loading
    def reload_examples(self) -> tuple[bool, str]:
        """(Re)load the examples; a failure keeps the examples loaded before.

        Returns:
            (success, one-line message).
        """
        try:
            examples, summary, warnings = loading.load_all(
                self._robot, loading.examples_path(self._value('examples')),
                loading.teach_folder(self._value('teach_folder')), self._teaching.examples)
            database = ExampleDatabase(examples, joint_names=self._robot.joint_names)
            with self._solve_lock, self._lock:
                self._solver.set_database(database)
                self._database = database
                self._examples = examples
                self._load_error = ''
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
            contour = messages.polygon_to_contour(msg, self._robot.base_frame, float(self._value('z_tolerance')))
        except GraspIKError as exc:
            text = f'refused the contour at stamp {messages.format_stamp(msg.header.stamp)}: {exc}'
            self.get_logger().warning(text)
            self._publish_status('refused', False, text, stamp=msg.header.stamp)
            return
        self._contours.add(messages.copy_stamp(msg.header.stamp), contour)

    def handle_contacts(self, msg) -> None:
        """Convert and keep a contact set; queue it for the worker in auto_solve mode."""
        stamp = messages.copy_stamp(msg.header.stamp)
        try:
            contacts = messages.pose_array_to_contacts(
                msg, self._robot.base_frame, self._robot.n_fingers,
                z_tolerance=float(self._value('z_tolerance')), spatial=self._robot.spatial)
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
            text = f'refused the contact set at stamp {messages.format_stamp(stamp)}: {error}'
            self.get_logger().warning(text)
            self._publish_status('refused', False, text, stamp=stamp)
            return
        if self._value('auto_solve'):
            replaced = self._slot.put(query)
            if replaced is not None:
                with self._lock:
                    self._counters.dropped += 1
                    dropped = self._counters.dropped
                self.get_logger().info(
                    f'auto_solve: dropped the contact set at stamp {messages.format_stamp(replaced.stamp)} '
                    f'(superseded by {messages.format_stamp(stamp)} while solving; {dropped} dropped so far)',
                    throttle_duration_sec=1.0)

    def handle_joint_state(self, msg) -> None:
        """Keep the robot's current joint values (for teaching)."""
        try:
            joints = messages.joint_state_to_dict(msg, self._robot.joint_names)
        except GraspIKError as exc:
            with self._lock:
                self._joint_state_error = str(exc)
            return
        with self._lock:
            self._joint_state = (joints, messages.copy_stamp(msg.header.stamp), time.monotonic())
            self._joint_state_error = ''

    def _pair_contour(self, query: Query) -> tuple[ContactSet, str]:
        return self._contours.pair(query.contacts, query.stamp, float(self._value('contour_max_age')))

    # -------------------------------------------------------------------------- solving
    def solve_query(self, query: Query, source: str) -> tuple[bool, str]:
        """Solve one received contact set and publish the answer (nothing on failure but ``~/status``).

        Args:
            query: the contact set.
            source: ``'service'`` or ``'auto_solve'`` (reported in ``~/status``).

        Returns:
            (success, one-line message).
        """
        outcome = self._solve(query)
        result = outcome.result
        posture = self._robot.posture(result.positions) if outcome.success else None
        text = f'{outcome.message}; posture {posture}' if posture else outcome.message
        message = ' '.join(f'{text} [stamp {messages.format_stamp(query.stamp)}; {outcome.contour_rule}]'.split())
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
        self._publish_status('solve', outcome.success, message, stamp=query.stamp, source=source,
                             assignment=list(result.assignment) if outcome.success else None,
                             time_ms=(result.stats.get('time_ms') if result is not None else None),
                             positions=list(result.positions) if outcome.success else None, posture=posture)
        return outcome.success, message

    def _solve(self, query: Query) -> Outcome:
        rule = 'contour: none'
        try:
            contacts, rule = self._pair_contour(query)
            with self._solve_lock:
                with self._lock:
                    params = self._params
                    database = self._database
                    load_error = self._load_error
                if database is None:
                    return Outcome(False, f'failed: no examples loaded ({load_error}); fix the examples '
                                   'parameter and call ~/reload_examples', contour_rule=rule)
                if self._solver.params != params:
                    self._solver = self._solver.with_params(**asdict(params))
                result = self._solver.solve(contacts)
            return Outcome(result.success, result.summary(), result, contacts, rule)
        except GraspIKError as exc:
            return Outcome(False, f'failed: {exc}', contour_rule=rule)
        except Exception as exc:  # a bug in the solver must not take the node down
            self.get_logger().error(f'solver exception:\n{traceback.format_exc()}')
            return Outcome(False, f'failed: internal error in the solver: {type(exc).__name__}: {exc}',
                           contour_rule=rule)

    def _publish_answer(self, outcome: Outcome, query: Query) -> None:
        result = outcome.result
        try:
            markers = result_to_markers(result, self._robot, outcome.contacts, query.stamp)
        except Exception as exc:  # markers are a convenience: never lose the answer for them
            self.get_logger().error(f'cannot build the markers: {type(exc).__name__}: {exc}')
            markers = None
        with self._publish_lock:
            self._pub_assignment.publish(messages.assignment_to_msg(result.assignment))
            if markers is not None:
                self._pub_markers.publish(markers)
            self._pub_solution.publish(messages.result_to_joint_state(result, query.stamp))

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
            text = (f'failed: the latest contact set (stamp {messages.format_stamp(query.stamp)}) was '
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
        if query is None:
            return False, 'failed: no contact set received yet: publish the contacts the fingers hold first'
        if query.error:
            return False, f'failed: the latest contact set was refused: {query.error}'
        already = self._teaching.recorded_as(query.seq)
        if already is not None:
            return False, (f'failed: this contact set (stamp {messages.format_stamp(query.stamp)}) is already '
                           f'recorded as example {already!r}: publish a new contact set to record another')
        if joint_state is None:
            detail = f' (the last one was refused: {js_error})' if js_error else ''
            return False, (f'failed: no joint state received yet on {self._resolved("joint_states_topic")}'
                           f'{detail}: the robot must publish sensor_msgs/JointState with {list(robot.joint_names)}')
        contacts, rule = self._pair_contour(query)
        try:
            folder = loading.teach_folder(self._value('teach_folder'))
            example, error = self._teaching.example(robot, joint_state[0], contacts,
                                                    float(self._value('teach_tolerance')),
                                                    float(self._value('friction')), folder)
            with self._lock:
                examples = [*self._examples, example]
            database = ExampleDatabase(examples, joint_names=robot.joint_names)
            saved = self._teaching.save(example, folder)
            with self._solve_lock, self._lock:
                self._solver.set_database(database)
                self._database = database
                self._examples = examples
                self._teaching.add(example, query.seq)
                self._counters.recorded += 1
        except GraspIKError as exc:
            return False, f'failed: {exc}'
        except Exception as exc:
            self.get_logger().error(f'record_example:\n{traceback.format_exc()}')
            return False, f'failed: internal error: {type(exc).__name__}: {exc}'
        held = ', '.join(f'{f}->contact {c}' for f, c in zip(robot.finger_names, example.assignment))
        return True, (f'recorded example {example.source.id!r}: {held}; max tip error {error:.1e} m; {rule}; '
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
                'auto_solve': bool(self._value('auto_solve')),
                'search_mode': self._params.mode.value,
            }

    def _publish_status(self, event: str, success: bool, message: str, stamp=None, **extra) -> None:
        body = {'event': event, 'success': bool(success), 'message': message,
                'stamp': messages.format_stamp(stamp) if stamp is not None else None, **extra, **self.status()}
        try:
            with self._publish_lock:
                self._pub_status.publish(messages.status_to_msg(body))
        except Exception as exc:  # after shutdown
            if not self._closed:
                self.get_logger().error(f'cannot publish the status: {exc}')

    # -------------------------------------------------------------------------- shutdown
    def close(self) -> None:
        """Stop the worker and close the teaching bag (idempotent; :meth:`destroy_node` calls it)."""
        if self._closed:
            return
        self._closed = True
        self._slot.stop()
        if self._worker is not None:
            self._worker.join(timeout=10.0)
        try:
            saved = self._teaching.close()
        except Exception as exc:
            self.get_logger().error(f'cannot close the teaching bag: {exc}')
        else:
            if saved:
                self.get_logger().info(saved)

    def destroy_node(self) -> None:
        """Close (worker, teaching bag), then destroy the node."""
        self.close()
        super().destroy_node()


def main(args: Sequence[str] | None = None) -> int:
    """Run the node until SIGINT or SIGTERM (or ``rclpy`` shutdown).

    Args:
        args: command-line arguments without the program name; None reads ``sys.argv[1:]``.

    Returns:
        The exit status: 0 after a clean shutdown, 2 when the node cannot start (the reason is logged).
    """
    own, ros_args = split_ros_args(list(sys.argv[1:] if args is None else args))
    build_parser().parse_args(own)
    if hasattr(faulthandler, 'register') and hasattr(signal, 'SIGUSR1'):
        faulthandler.register(signal.SIGUSR1, all_threads=True)  # `kill -USR1 <pid>`: Python stacks to stderr
    rclpy.init(args=[NODE_NAME, *ros_args])
    node = None
    status = 0
    try:
        node = GraspIKNode()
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
            node.destroy_node()
        rclpy.try_shutdown()
    return status


if __name__ == '__main__':
    sys.exit(main())
