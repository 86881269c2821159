"""Client helpers of ``grasp_ik_node``, shared by the demo, the benchmark and the tests.

:class:`NodeProcess` starts and stops the node as a child process; :class:`GraspIKClient` is an
rclpy client of its topics and services (its own context and executor; waiting is a
``spin_once`` loop); :func:`check_answer` verifies a published answer by forward kinematics;
:func:`as_received` is a contact set exactly as the node solves it (through its messages).
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import rclpy
from geometry_msgs.msg import PolygonStamped, PoseArray
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Int32MultiArray, String
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray

from grasp_ik_ros import messages
from grasp_ik_ros.core.config import DEFAULT_FRICTION, SolverParams
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.robot import Robot
from grasp_ik_ros.ros.command import NODE_NAME
from grasp_ik_ros.ros.inputs import with_contour

#: The solve message ends with ``[stamp <sec>.<nanosec>; contour: ...]``: which contact set was solved.
STAMP_PATTERN = re.compile(r'\[stamp (\d+)\.(\d{9});')


# ------------------------------------------------------------------------------ the node process
def node_command() -> list[str]:
    """The command that starts the node: the console script next to this Python, else ``-m``."""
    script = Path(sys.executable).parent / NODE_NAME
    if script.is_file() and os.access(script, os.X_OK):
        return [str(script)]
    return [sys.executable, '-m', 'grasp_ik_ros.ros.command']


def write_params_file(path: Path, params: dict, node_name: str = NODE_NAME) -> Path:
    """Write a ROS 2 parameters file (YAML; written as JSON, which YAML parsers read).

    Args:
        path: the file.
        params: parameter name to value.
        node_name: the node's name.

    Returns:
        The path.
    """
    path = Path(path)
    path.write_text(json.dumps({node_name: {'ros__parameters': params}}, indent=2) + '\n', encoding='utf-8')
    return path


class NodeProcess:
    """``grasp_ik_node`` as a child process (its output goes to a log file).

    Args:
        params: parameters, written to a params file passed with ``--params-file``.
        workdir: folder of the params file and the log.
        env: the child's environment (default: this process's).
        extra_ros_args: more ROS arguments (e.g. ``['-p', 'auto_solve:=true']``).
        command: the command (default :func:`node_command`).
        name: label of the log file.
    """

    def __init__(self, params: dict, workdir, env: dict | None = None, extra_ros_args: Sequence[str] = (),
                 command: Sequence[str] | None = None, name: str = 'node'):
        self.workdir = Path(workdir)
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.params_file = write_params_file(self.workdir / f'{name}_params.yaml', params)
        self.log_path = self.workdir / f'{name}.log'
        self.env = dict(os.environ if env is None else env)
        self.env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        self.env.setdefault('PYTHONUNBUFFERED', '1')
        self.command = list(command or node_command()) + ['--ros-args', '--params-file', str(self.params_file),
                                                          *extra_ros_args]
        self.process: subprocess.Popen | None = None
        self._log = None

    def start(self) -> NodeProcess:
        """Start the process."""
        self._log = open(self.log_path, 'wb')
        self.process = subprocess.Popen(self.command, stdout=self._log, stderr=subprocess.STDOUT, env=self.env,
                                        stdin=subprocess.DEVNULL)
        return self

    @property
    def pid(self) -> int:
        """The process id."""
        return self.process.pid

    def alive(self) -> bool:
        """Whether the process is running."""
        return self.process is not None and self.process.poll() is None

    def stop(self, sig: int = signal.SIGINT, timeout: float = 15.0) -> int:
        """Send ``sig`` and wait for the exit (SIGKILL after ``timeout``).

        Returns:
            The exit status (negative: killed by that signal).
        """
        if self.process is None:
            return 0
        if self.process.poll() is None:
            self.process.send_signal(sig)
            try:
                self.process.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout=5)
        if self._log is not None:
            self._log.close()
            self._log = None
        return self.process.returncode

    def log(self) -> str:
        """The process's output so far."""
        try:
            return self.log_path.read_text(encoding='utf-8', errors='replace')
        except OSError:
            return ''

    def __enter__(self) -> NodeProcess:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


# ------------------------------------------------------------------------------ the ROS client
class GraspIKClient:
    """An rclpy client of ``grasp_ik_node``: publishes contact sets, calls its services, keeps its outputs.

    It runs its own context and executor; waiting is a ``spin_once`` loop.

    Args:
        node_name: the server node's fully qualified name.
        contacts_topic: where to publish the contact sets.
        contour_topic: where to publish the contours.
        joint_states_topic: where to publish the robot's joint states (teaching).
        client_name: this client's node name.
        subscribe_outputs: subscribe to the node's outputs (joint solution, assignment, markers,
            status); without them the client only publishes and calls services.
    """

    def __init__(self, node_name: str = f'/{NODE_NAME}', contacts_topic: str = '/contact_points',
                 contour_topic: str = '/object_contour', joint_states_topic: str = '/joint_states',
                 client_name: str = 'grasp_ik_client', subscribe_outputs: bool = True):
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(client_name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        # transient local: the latest answer at once; a deep reader queue: no event lost in a burst (a
        # depth-1 reader keeps only the newest of the messages that arrive between two spins)
        latched = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.server = node_name.rstrip('/')
        self.pub_contacts = self.node.create_publisher(PoseArray, contacts_topic, 10)
        self.pub_contour = self.node.create_publisher(PolygonStamped, contour_topic, 10)
        self.pub_shape = self.node.create_publisher(Marker, f'{self.server}/shape', 10)
        self.pub_joint_states = self.node.create_publisher(JointState, joint_states_topic, 10)
        self.solutions: list = []
        self.assignments: list = []
        self.markers: list = []
        self.statuses: list[dict] = []
        self.subscribe_outputs = subscribe_outputs
        if subscribe_outputs:
            sub = self.node.create_subscription
            sub(JointState, f'{self.server}/joint_solution', self.solutions.append, latched)
            sub(Int32MultiArray, f'{self.server}/assignment', self.assignments.append, latched)
            sub(MarkerArray, f'{self.server}/markers', self.markers.append, latched)
            sub(String, f'{self.server}/status', self._on_status, latched)
        self.cli_solve = self.node.create_client(Trigger, f'{self.server}/solve')
        self.cli_reload = self.node.create_client(Trigger, f'{self.server}/reload_examples')
        self.cli_record = self.node.create_client(Trigger, f'{self.server}/record_example')
        self.cli_set = self.node.create_client(SetParameters, f'{self.server}/set_parameters')
        self.cli_get = self.node.create_client(GetParameters, f'{self.server}/get_parameters')
        self._stamp_ns = time.time_ns()

    def _on_status(self, msg) -> None:
        self.statuses.append(messages.status_from_msg(msg))

    # -- waiting
    def spin_until(self, predicate, timeout: float) -> bool:
        """Spin until ``predicate()`` is true or ``timeout`` seconds pass.

        Returns:
            Whether the predicate became true.
        """
        deadline = time.monotonic() + timeout
        while not predicate():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            self.executor.spin_once(timeout_sec=min(0.01, remaining))
        return True

    def spin_for(self, seconds: float) -> None:
        """Spin for a while (to let messages arrive)."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.01, max(0.0, deadline - time.monotonic())))

    def wait_ready(self, timeout: float = 30.0, process: NodeProcess | None = None) -> bool:
        """Wait for the node's services and for the node to subscribe to the contact sets.

        Args:
            timeout: seconds.
            process: when given, stop waiting as soon as it exits.

        Returns:
            Whether the node is ready.
        """
        def ready():
            if process is not None and not process.alive():
                return True
            return (self.cli_solve.service_is_ready() and self.cli_reload.service_is_ready()
                    and self.cli_record.service_is_ready() and self.cli_set.service_is_ready()
                    and self.pub_contacts.get_subscription_count() > 0
                    and self.pub_contour.get_subscription_count() > 0
                    and self.pub_shape.get_subscription_count() > 0)

        ok = self.spin_until(ready, timeout)
        return ok and (process is None or process.alive())

    # -- stamps
    def next_stamp(self):
        """A fresh, strictly increasing stamp (wall clock, at least 1 ms after the previous one)."""
        self._stamp_ns = max(time.time_ns(), self._stamp_ns + 1_000_000)
        return messages.make_stamp(self._stamp_ns)

    # -- calls
    def call(self, client, request=None, timeout: float = 20.0):
        """Call a service and wait for the response (None on timeout)."""
        if request is None:
            request = client.srv_type.Request()
        future = client.call_async(request)
        if not self.spin_until(future.done, timeout):
            client.remove_pending_request(future)
            return None
        return future.result()

    def publish(self, contacts: ContactSet, stamp=None, contour: bool = True, shape=None):
        """Publish a contact set (its contour or shape first, with the same stamp, when it has one).

        Args:
            contacts: the contact set.
            stamp: the stamp (default: :meth:`next_stamp`).
            contour: publish the set's contour.
            shape: a ``visualization_msgs/Marker`` to publish as the set's shape (its stamp is set to the
                set's), instead of the set's own shape.

        Returns:
            The stamp used.
        """
        stamp = stamp if stamp is not None else self.next_stamp()
        if contour and contacts.contour is not None:
            self.pub_contour.publish(messages.contour_to_polygon(contacts.contour, contacts.frame_id, stamp))
        if shape is not None:
            shape.header.stamp = messages.copy_stamp(stamp)
            self.pub_shape.publish(shape)
        elif contacts.shape is not None:
            self.pub_shape.publish(messages.marker_from_shape(contacts.shape, stamp))
        self.pub_contacts.publish(messages.contacts_to_pose_array(contacts, stamp))
        return stamp

    def solve(self, timeout: float = 20.0):
        """Call ``~/solve`` (the latest contact set).

        Returns:
            The ``Trigger`` response, or None on timeout.
        """
        return self.call(self.cli_solve, timeout=timeout)

    def solve_contacts(self, contacts: ContactSet, timeout: float = 20.0, contour: bool = True, shape=None,
                       outputs: bool = True) -> dict:
        """Publish a contact set, call ``~/solve`` until the node answers for that set, get the outputs.

        The node answers for the latest contact set it has received; the message names that set's
        stamp, so the call is repeated (briefly) until the node has the one just published (and, when a
        shape was sent, until the message names the shape's pairing: the node has the shape too).

        Args:
            contacts: the contact set to publish.
            timeout: how long to try in all (s).
            contour: publish the contact set's contour too (when it has one).
            shape: a ``visualization_msgs/Marker`` to publish as the set's shape (None: its own, if any).
            outputs: wait for the published outputs too (False: the answer alone; for a caller that
                remapped or does not subscribe them, which would otherwise wait out the timeout).

        Returns:
            ``{'stamp', 'response', 'round_trip_ms', 'joint_state', 'assignment', 'markers'}``; the last
            three are the published messages with that stamp (None on failure or timeout, or without ``outputs``).
        """
        assignments = len(self.assignments)  # the node publishes one assignment per successful solve
        stamp = self.publish(contacts, contour=contour, shape=shape)
        sent_shape = shape is not None or contacts.shape is not None
        key = messages.stamp_key(stamp)
        deadline = time.monotonic() + timeout
        response, rtt = None, float('nan')
        matched = 0  # successful answers for this stamp (each publishes a joint state with it)
        while time.monotonic() < deadline:
            t0 = time.perf_counter()
            response = self.solve(timeout=max(0.1, deadline - time.monotonic()))
            rtt = (time.perf_counter() - t0) * 1e3
            if response is None:
                break
            assignments += response.success
            matched += response.success and answered_stamp(response.message) == key
            # with a shape sent, also until the node has it: the shape and the contacts are two subscriptions,
            # and the node may take the (small) contact set before the (large) shape
            if answered_stamp(response.message) == key and (not sent_shape or 'shape: ' in response.message):
                break
            self.spin_for(0.005)
        else:
            response = None
        out = {'stamp': stamp, 'response': response, 'round_trip_ms': rtt, 'joint_state': None,
               'assignment': None, 'markers': None}
        if response is None:
            return out
        if response.success and self.subscribe_outputs and outputs:
            # the outputs follow the answer, each topic in order (the assignment has no stamp: it is counted)
            def stamped(received):
                return [m for m in received if messages.stamp_key(m.header.stamp) == key]

            def have():  # every answer for this stamp has arrived: the last one's outputs go together
                drawn = bool(self.markers) and bool(stamped(self.markers[-1].markers[:1]))
                return len(stamped(self.solutions)) >= matched and drawn and len(self.assignments) >= assignments

            if self.spin_until(have, max(0.5, deadline - time.monotonic())):
                out['joint_state'] = stamped(self.solutions)[-1]
                out['assignment'] = self.assignments[assignments - 1]
                out['markers'] = self.markers[-1]
        return out

    def set_parameters(self, timeout: float = 10.0, **values) -> list:
        """Set parameters of the node through its ``set_parameters`` service.

        Returns:
            One ``SetParametersResult`` per parameter (``successful``, ``reason``); [] on timeout.
        """
        request = SetParameters.Request()
        request.parameters = [Parameter(name, value=value).to_parameter_msg() for name, value in values.items()]
        response = self.call(self.cli_set, request, timeout)
        return list(response.results) if response is not None else []

    def get_parameters(self, *names: str, timeout: float = 10.0) -> dict:
        """Read parameters of the node.

        Returns:
            Name to value.
        """
        request = GetParameters.Request(names=list(names))
        response = self.call(self.cli_get, request, timeout)
        if response is None:
            return {}
        return {n: parameter_value_to_python(v) for n, v in zip(names, response.values)}

    def close(self) -> None:
        """Destroy the client node and shut its context down."""
        try:
            self.executor.shutdown(timeout_sec=1.0)
        except Exception:
            pass
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def __enter__(self) -> GraspIKClient:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def answered_stamp(message: str) -> int | None:
    """The stamp (ns) of the contact set a ``~/solve`` message answers, or None."""
    match = STAMP_PATTERN.search(message or '')
    if match is None:
        return None
    return int(match.group(1)) * 10**9 + int(match.group(2))


def joint_state_vector(robot: Robot, msg) -> np.ndarray:
    """A published JointState as a joint vector in the robot's order."""
    return robot.vector(dict(zip(msg.name, msg.position)))


def check_answer(robot: Robot, contacts: ContactSet, answer: dict, friction: float = DEFAULT_FRICTION,
                 tol: float = SolverParams().tolerance) -> list[str]:
    """Problems of a published answer, checked by FK against the contacts sent ([] = valid).

    Args:
        robot: the robot.
        contacts: the contact set that was published.
        answer: what :meth:`GraspIKClient.solve_contacts` returned (successful).
        friction: friction coefficient.
        tol: fingertip tolerance (m).

    Returns:
        The problems (empty when the joint state, the assignment and the stamp are right).
    """
    problems = []
    js, asg = answer.get('joint_state'), answer.get('assignment')
    if js is None:
        return ['no JointState with the contact set stamp was published']
    if asg is None:
        return ['no assignment was published']
    if tuple(js.name) != tuple(robot.joint_names):
        problems.append(f'joint names {list(js.name)} are not the URDF joints {list(robot.joint_names)}')
    if messages.stamp_key(js.header.stamp) != messages.stamp_key(answer['stamp']):
        problems.append('the JointState stamp does not echo the contact set stamp')
    assignment = messages.assignment_from_msg(asg)
    if not asg.layout.dim or asg.layout.dim[0].label != 'finger':
        problems.append('the assignment layout is not labelled "finger"')
    if sorted(assignment) != list(range(contacts.n)):
        return problems + [f'assignment {assignment} is not a permutation of the contacts']
    problems += robot.violations(joint_state_vector(robot, js), contacts, assignment, friction=friction, tol=tol)
    return problems


def as_received(contacts: ContactSet, stamp, robot: Robot, contour=None) -> ContactSet:
    """A contact set exactly as the node solves it: through its ``PoseArray`` (and ``PolygonStamped``).

    Args:
        contacts: the contact set a client publishes.
        stamp: the stamp it is published with.
        robot: the node's robot.
        contour: (k, 2) the contour published with the same stamp, paired as the node pairs it; or None.
    """
    seen = messages.pose_array_to_contacts(messages.contacts_to_pose_array(contacts, stamp), robot.base_frame,
                                           robot.n_fingers, spatial=robot.spatial)
    if contour is None:
        return seen
    polygon = messages.contour_to_polygon(contour, robot.base_frame, stamp)
    return with_contour(seen, messages.polygon_to_contour(polygon, robot.base_frame))
