"""``make demo``: the node answering held-out contact sets over ROS, as a client would ask.

What it does (bounded to about a minute; exit status 0 only when every step succeeded):

1. starts ``grasp_ik_node`` as its own process on the shipped example bag
   (``examples/default_examples``); when that bag is not installed it writes a synthetic one
   (random reachable configurations of the robot) to a temporary folder and says so;
2. waits for the node's services, then for each held-out contact set (from
   :class:`grasp_ik_ros.sim.demonstrator.Demonstrator` when available, else synthetic, and says which)
   publishes the ``geometry_msgs/PoseArray`` (and the ``PolygonStamped`` contour when known) and
   calls ``~/solve`` (``std_srvs/Trigger``), exactly as a ROS client does;
3. prints each answer: assignment, joints, solve time and round trip, and checks it by forward
   kinematics against the contacts it sent (and that the JointState echoes the stamp);
4. draws the grasps into a PNG (``grasp_ik_ros.sim.plotting.draw_grasp`` when available, else a
   minimal drawing made here) and shuts the node down with SIGINT, checking it exits 0.

Run: ``make demo`` or ``python -m grasp_ik_ros.ros.demo [--count 6] [--output bench_results/node_demo.png]``.

The module also holds the small client toolkit the benchmark (:mod:`grasp_ik_ros.bench.node_roundtrip`) and
the tests reuse: :class:`NodeProcess` (start/stop the node process) and :class:`GraspIKClient` (an
rclpy client of the node's topics and services).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.example import Example, ExampleSource

NODE_NAME = 'grasp_ik_node'
#: Default picture of ``make demo``.
DEFAULT_OUTPUT = Path('bench_results') / 'node_demo.png'
#: The solve message ends with ``[stamp <sec>.<nanosec>; contour: ...]``: which contact set was solved.
STAMP_PATTERN = re.compile(r'\[stamp (\d+)\.(\d{9});')


# ------------------------------------------------------------------------------ synthetic data
def synthetic_examples(robot, count: int, seed: int = 0, id_prefix: str = 'synthetic') -> list[Example]:
    """Examples from random reachable configurations (no contour): fingertips are the contacts.

    Each example's contacts are the fingertips of a random joint vector (slides 0.01-0.10 m, every
    fourth one a parallel grasp with abduction 0), recorded in shuffled order, with the closing
    directions reversed as outward normals.

    Args:
        robot: the robot model.
        count: how many.
        seed: random seed.
        id_prefix: example id prefix (``<prefix>:<k>``).

    Returns:
        The examples.
    """
    rng = np.random.default_rng(seed)
    out: list[Example] = []
    while len(out) < count:
        q = rng.uniform(robot.lower, robot.upper)
        q[4:] = rng.uniform(0.01, 0.10, robot.n_fingers)
        if len(out) % 4 == 0:
            q[3] = 0.0
        kin = robot.fk(q)
        pts = kin.tips
        gaps = np.linalg.norm(pts[:, None] - pts[None], axis=2) + np.eye(robot.n_fingers)
        if gaps.min() < 0.01:
            continue
        order = rng.permutation(robot.n_fingers)  # contact j is the tip of finger order[j]
        cs = ContactSet.create(pts[order], -kin.directions[order], com=pts.mean(axis=0))
        assignment = tuple(int(np.flatnonzero(order == i)[0]) for i in range(robot.n_fingers))
        kind = 'parallel' if q[3] == 0 else 'spread'
        src = ExampleSource(f'{id_prefix}:{len(out)}', f'{kind}_{len(out):03d}', kind)
        out.append(Example(cs, assignment, robot.as_dict(q), src))
    return out


def synthetic_queries(robot, count: int, seed: int = 1000) -> list[tuple[str, ContactSet]]:
    """Held-out contact sets from random reachable configurations (other seed than the examples).

    Args:
        robot: the robot model.
        count: how many.
        seed: random seed.

    Returns:
        ``(label, contact set)`` pairs.
    """
    return [(ex.source.object_name, ex.contacts) for ex in synthetic_examples(robot, count, seed, 'query')]


def _as_contact_set(item) -> tuple[str, ContactSet] | None:
    """A (label, ContactSet) from whatever a demonstrator returns for one query."""
    if isinstance(item, ContactSet):
        return '', item
    contacts = getattr(item, 'contacts', None)
    if isinstance(contacts, ContactSet):
        obj = getattr(item, 'object', None) or getattr(item, 'obj', None)
        source = getattr(item, 'source', None)
        label = (getattr(obj, 'name', '') or getattr(source, 'object_name', '') or getattr(item, 'name', '')
                 or '')
        return str(label), contacts
    if isinstance(item, (tuple, list)):
        sets = [x for x in item if isinstance(x, ContactSet)]
        if sets:
            labels = [getattr(x, 'name', None) or (x if isinstance(x, str) else None) for x in item]
            label = next((lb for lb in labels if lb), '')
            return str(label), sets[0]
        for x in item:
            found = _as_contact_set(x)
            if found is not None:
                return found
    return None


def held_out_queries(robot, count: int, seed: int = 7) -> tuple[list[tuple[str, ContactSet]], str]:
    """Held-out contact sets: the demonstrator's when it is available, else synthetic ones.

    Args:
        robot: the robot model.
        count: how many.
        seed: random seed.

    Returns:
        ``([(label, contact set), ...], description of the source)``.
    """
    from grasp_ik_ros.sim.demonstrator import Demonstrator

    try:
        raw = Demonstrator(robot, seed).held_out_queries(count, seed)
        queries = [q for q in (_as_contact_set(item) for item in raw) if q is not None]
    except Exception as exc:  # an unfinished demonstrator must not break the demo
        return (synthetic_queries(robot, count, seed + 1000),
                f'synthetic (the demonstrator failed: {type(exc).__name__}: {exc})')
    if not queries:
        return synthetic_queries(robot, count, seed + 1000), 'synthetic (the demonstrator gave no contact sets)'
    return queries[:count], 'held-out objects of grasp_ik_ros.sim.demonstrator'


def examples_bag(workdir: Path, robot, count: int = 60) -> tuple[Path, str]:
    """The shipped example bag, or a synthetic one written to ``workdir`` when it is not installed.

    Args:
        workdir: where to write the synthetic bag.
        robot: the robot model.
        count: synthetic examples.

    Returns:
        ``(bag path, description)``.
    """
    from grasp_ik_ros.bags.examples_bag import write_examples
    from grasp_ik_ros.resources import ResourceNotFoundError, default_examples_bag

    try:
        return default_examples_bag(), 'the shipped bag'
    except ResourceNotFoundError:
        path = write_examples(Path(workdir) / 'synthetic_examples', synthetic_examples(robot, count, seed=0))
        return path, f'a SYNTHETIC bag of {count} random reachable grasps (the shipped bag is not installed)'


# ------------------------------------------------------------------------------ the node process
def node_command() -> list[str]:
    """The command that starts the node: the console script next to this Python, else ``-m``."""
    script = Path(sys.executable).parent / NODE_NAME
    if script.is_file() and os.access(script, os.X_OK):
        return [str(script)]
    return [sys.executable, '-m', 'grasp_ik_ros.ros.node']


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
        import rclpy
        from geometry_msgs.msg import PolygonStamped, PoseArray
        from rcl_interfaces.srv import GetParameters, SetParameters
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Int32MultiArray, String
        from std_srvs.srv import Trigger
        from visualization_msgs.msg import MarkerArray

        self._rclpy = rclpy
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
        self._trigger = Trigger
        self._set_parameters = SetParameters
        self._get_parameters = GetParameters
        self._stamp_ns = time.time_ns()

    def _on_status(self, msg) -> None:
        try:
            self.statuses.append(json.loads(msg.data))
        except ValueError:
            self.statuses.append({'raw': msg.data})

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
                    and self.pub_contour.get_subscription_count() > 0)

        ok = self.spin_until(ready, timeout)
        return ok and (process is None or process.alive())

    # -- stamps
    def next_stamp(self):
        """A fresh, strictly increasing stamp (wall clock, at least 1 ms after the previous one)."""
        from builtin_interfaces.msg import Time

        self._stamp_ns = max(time.time_ns(), self._stamp_ns + 1_000_000)
        sec, nanosec = divmod(self._stamp_ns, 10**9)
        return Time(sec=sec, nanosec=nanosec)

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

    def publish(self, contacts: ContactSet, stamp=None, contour: bool = True):
        """Publish a contact set (its contour first, with the same stamp, when it has one).

        Returns:
            The stamp used.
        """
        from grasp_ik_ros.ros import messages as ros_convert

        stamp = stamp if stamp is not None else self.next_stamp()
        if contour and contacts.contour is not None:
            self.pub_contour.publish(ros_convert.contour_to_polygon(contacts.contour, contacts.frame_id, stamp))
        self.pub_contacts.publish(ros_convert.contacts_to_pose_array(contacts, stamp))
        return stamp

    def solve(self, timeout: float = 20.0):
        """Call ``~/solve`` (the latest contact set).

        Returns:
            The ``Trigger`` response, or None on timeout.
        """
        return self.call(self.cli_solve, timeout=timeout)

    def solve_contacts(self, contacts: ContactSet, timeout: float = 20.0, contour: bool = True) -> dict:
        """Publish a contact set, call ``~/solve`` until the node answers for that set, get the outputs.

        The node answers for the latest contact set it has received; the message names that set's
        stamp, so the call is repeated (briefly) until the node has the one just published.

        Returns:
            ``{'stamp', 'response', 'round_trip_ms', 'joint_state', 'assignment', 'markers'}``; the last
            three are the published messages with that stamp (None on failure or timeout).
        """
        from grasp_ik_ros.ros import messages as ros_convert

        stamp = self.publish(contacts, contour=contour)
        key = ros_convert.stamp_key(stamp)
        deadline = time.monotonic() + timeout
        response, rtt = None, float('nan')
        while time.monotonic() < deadline:
            t0 = time.perf_counter()
            response = self.solve(timeout=max(0.1, deadline - time.monotonic()))
            rtt = (time.perf_counter() - t0) * 1e3
            if response is None:
                break
            if answered_stamp(response.message) == key:
                break
            self.spin_for(0.005)
        else:
            response = None
        out = {'stamp': stamp, 'response': response, 'round_trip_ms': rtt, 'joint_state': None,
               'assignment': None, 'markers': None}
        if response is None:
            return out
        if response.success and self.subscribe_outputs:
            def have():
                return any(ros_convert.stamp_key(m.header.stamp) == key for m in self.solutions)

            if self.spin_until(have, max(0.5, deadline - time.monotonic())):
                index = max(i for i, m in enumerate(self.solutions) if ros_convert.stamp_key(m.header.stamp) == key)
                out['joint_state'] = self.solutions[index]
                self.spin_until(lambda: bool(self.assignments) and bool(self.markers), 2.0)
                out['assignment'] = self.assignments[-1] if self.assignments else None
                out['markers'] = self.markers[-1] if self.markers else None
        return out

    def set_parameters(self, timeout: float = 10.0, **values) -> list:
        """Set parameters of the node through its ``set_parameters`` service.

        Returns:
            One ``SetParametersResult`` per parameter (``successful``, ``reason``); [] on timeout.
        """
        from rclpy.parameter import Parameter

        request = self._set_parameters.Request()
        request.parameters = [Parameter(name, value=value).to_parameter_msg() for name, value in values.items()]
        response = self.call(self.cli_set, request, timeout)
        return list(response.results) if response is not None else []

    def get_parameters(self, *names: str, timeout: float = 10.0) -> dict:
        """Read parameters of the node.

        Returns:
            Name to value.
        """
        from rclpy.parameter import parameter_value_to_python

        request = self._get_parameters.Request(names=list(names))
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
        self._rclpy.try_shutdown(context=self.context)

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


def joint_state_vector(robot, msg) -> np.ndarray:
    """A published JointState as a joint vector in the robot's order."""
    values = dict(zip(msg.name, msg.position))
    return np.array([float(values[n]) for n in robot.joint_names])


def check_answer(robot, contacts: ContactSet, answer: dict, friction: float = 0.5, tol: float = 1e-6) -> list[str]:
    """Problems of a published answer, checked by FK against the contacts sent ([] = valid).

    Args:
        robot: the robot model.
        contacts: the contact set that was published.
        answer: what :meth:`GraspIKClient.solve_contacts` returned (successful).
        friction: friction coefficient.
        tol: fingertip tolerance (m).

    Returns:
        The problems (empty when the joint state, the assignment and the stamp are right).
    """
    from grasp_ik_ros.ros import messages as ros_convert

    problems = []
    js, asg = answer.get('joint_state'), answer.get('assignment')
    if js is None:
        return ['no JointState with the contact set stamp was published']
    if asg is None:
        return ['no assignment was published']
    if tuple(js.name) != tuple(robot.joint_names):
        problems.append(f'joint names {list(js.name)} are not the URDF joints {list(robot.joint_names)}')
    if ros_convert.stamp_key(js.header.stamp) != ros_convert.stamp_key(answer['stamp']):
        problems.append('the JointState stamp does not echo the contact set stamp')
    assignment = ros_convert.assignment_from_msg(asg)
    if not asg.layout.dim or asg.layout.dim[0].label != 'finger':
        problems.append('the assignment layout is not labelled "finger"')
    if sorted(assignment) != list(range(contacts.n)):
        return problems + [f'assignment {assignment} is not a permutation of the contacts']
    problems += robot.violations(joint_state_vector(robot, js), contacts, assignment, friction=friction, tol=tol)
    return problems


# ------------------------------------------------------------------------------ picture
def _draw_minimal(ax, robot, q, contacts: ContactSet, title: str) -> None:
    """A minimal drawing of a grasp: arm, palm, fingers, contacts and normals."""
    kin = robot.fk(np.asarray(q, dtype=float))
    x, y, phi = kin.palm
    side = np.array([-np.sin(phi), np.cos(phi)]) * robot.palm_half_width
    centre = np.array([x, y])
    chain = np.array([[0.0, 0.0], kin.elbow_point, kin.wrist_point, centre])
    ax.plot(chain[:, 0], chain[:, 1], '-o', color='0.55', lw=3, ms=4)
    plate = np.array([centre - side, centre + side])
    ax.plot(plate[:, 0], plate[:, 1], '-', color='0.3', lw=4)
    colours = ('tab:red', 'tab:green', 'tab:blue')
    for i in range(robot.n_fingers):
        seg = np.array([kin.bases[i], kin.tips[i]])
        ax.plot(seg[:, 0], seg[:, 1], '-', color=colours[i % 3], lw=2.5)
    if contacts.contour is not None:
        poly = np.vstack([contacts.contour, contacts.contour[:1]])
        ax.plot(poly[:, 0], poly[:, 1], '-', color='k', lw=1)
    ax.plot(contacts.points[:, 0], contacts.points[:, 1], 'ko', ms=4)
    ax.quiver(contacts.points[:, 0], contacts.points[:, 1], contacts.normals[:, 0], contacts.normals[:, 1],
              color='goldenrod', angles='xy', scale_units='xy', scale=1 / 0.03, width=0.006)
    ax.set_aspect('equal')
    ax.set_title(title, fontsize=8)
    ax.grid(True, alpha=0.3)


def draw_grasps(path: Path, robot, grasps: list[tuple[np.ndarray, ContactSet, str]]) -> str:
    """Draw the solved grasps into one PNG.

    Args:
        path: the PNG.
        robot: the robot model.
        grasps: ``(q, contacts, title)`` of each solved grasp.

    Returns:
        Which drawing function was used.
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    try:
        from grasp_ik_ros.sim.plotting import draw_grasp

        how = 'grasp_ik_ros.sim.plotting.draw_grasp'
    except ImportError:
        draw_grasp = _draw_minimal
        how = 'the minimal drawing of grasp_ik_ros.ros.demo (grasp_ik_ros.sim.plotting is not available)'
    n = max(1, len(grasps))
    cols = min(3, n)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 4.0 * rows), squeeze=False)
    for ax in axes.flat[len(grasps):]:
        ax.axis('off')
    for ax, (q, contacts, title) in zip(axes.flat, grasps):
        try:
            draw_grasp(ax, robot, q, contacts, title)
        except Exception as exc:  # a broken plotting module must not lose the picture
            ax.clear()
            _draw_minimal(ax, robot, q, contacts, f'{title}\n(draw_grasp failed: {type(exc).__name__})')
    fig.suptitle('grasp_ik_node answers (via ROS: PoseArray + ~/solve)', fontsize=10)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return how


# ------------------------------------------------------------------------------ main
def build_parser() -> argparse.ArgumentParser:
    """The demo's options."""
    parser = argparse.ArgumentParser(prog='python -m grasp_ik_ros.ros.demo', description=__doc__.splitlines()[0])
    parser.add_argument('--count', type=int, default=6, help='held-out contact sets to send (default 6)')
    parser.add_argument('--seed', type=int, default=7, help='seed of the held-out contact sets')
    parser.add_argument('--output', type=Path, default=DEFAULT_OUTPUT, help=f'picture (default {DEFAULT_OUTPUT})')
    parser.add_argument('--timeout', type=float, default=50.0,
                        help='time limit in seconds for starting the node and the queries (default 50; the '
                        'shutdown adds at most 10)')
    parser.add_argument('--mode', default='hybrid', choices=('heuristic', 'hybrid', 'full'), help='search mode')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the demo (see the module docstring).

    Args:
        argv: arguments without the program name.

    Returns:
        0 when every contact set was answered, solved and verified and the node exited cleanly; else 1.
    """
    args = build_parser().parse_args(argv)
    t_start = time.monotonic()
    deadline = t_start + args.timeout
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    from grasp_ik_ros.robots.scara.model import RobotModel

    robot = RobotModel.from_urdf()
    workdir = Path(tempfile.mkdtemp(prefix='grasp_ik_demo_'))
    failures: list[str] = []
    node = None
    client = None
    try:
        bag, bag_text = examples_bag(workdir, robot)
        queries, query_text = held_out_queries(robot, args.count, args.seed)
        print(f'examples: {bag_text}: {bag}')
        print(f'queries:  {len(queries)} contact sets, {query_text}')
        print(f'ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "0")} '
              f'ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"]}')
        params = {'examples': str(bag), 'search_mode': args.mode, 'teach_folder': ''}
        node = NodeProcess(params, workdir, name='grasp_ik_node').start()
        print(f'started grasp_ik_node (pid {node.pid}): {" ".join(node.command)}')
        client = GraspIKClient()
        if not client.wait_ready(max(1.0, min(30.0, deadline - time.monotonic())), process=node):
            failures.append('the node did not become ready (services and subscriptions)')
            print(node.log()[-3000:], file=sys.stderr)
            return 1
        print(f'node ready after {time.monotonic() - t_start:.1f} s\n')
        grasps = []
        for i, (label, contacts) in enumerate(queries):
            remaining = deadline - time.monotonic() - 5.0
            if remaining <= 0:
                failures.append(f'out of time before query {i}')
                break
            answer = client.solve_contacts(contacts, timeout=min(20.0, remaining))
            response = answer['response']
            name = label or f'query {i}'
            if response is None:
                failures.append(f'{name}: no answer from ~/solve')
                print(f'[{i}] {name}: NO ANSWER')
                continue
            print(f'[{i}] {name}: {response.message}')
            if not response.success:
                failures.append(f'{name}: {response.message}')
                continue
            problems = check_answer(robot, contacts, answer)
            js = answer['joint_state']
            if js is not None:
                joints = ', '.join(f'{n} {v:+.4f}' for n, v in zip(js.name, js.position))
                print(f'     assignment {list(answer["assignment"].data) if answer["assignment"] else None}; '
                      f'joints: {joints}')
            print(f'     round trip {answer["round_trip_ms"]:.1f} ms; FK check: '
                  f'{"ok" if not problems else "; ".join(problems)}')
            if problems:
                failures.append(f'{name}: ' + '; '.join(problems))
            else:
                grasps.append((joint_state_vector(robot, js), contacts, f'{name}: {list(answer["assignment"].data)}'))
        if grasps:
            how = draw_grasps(args.output, robot, grasps)
            print(f'\npicture of {len(grasps)} grasps: {args.output} (drawn with {how})')
        else:
            failures.append('no grasp to draw')
    except Exception as exc:  # report, then clean up
        failures.append(f'{type(exc).__name__}: {exc}')
    finally:
        if client is not None:
            client.close()
        if node is not None:
            code = node.stop(signal.SIGINT, timeout=8.0)
            print(f'grasp_ik_node stopped with SIGINT: exit status {code}')
            if code != 0:
                failures.append(f'the node exited with status {code}')
                print(node.log()[-3000:], file=sys.stderr)
        shutil.rmtree(workdir, ignore_errors=True)
    elapsed = time.monotonic() - t_start
    if failures:
        print(f'\nDEMO FAILED after {elapsed:.1f} s:', file=sys.stderr)
        for line in failures:
            print(f'  - {line}', file=sys.stderr)
        return 1
    print(f'demo done in {elapsed:.1f} s: every contact set solved over ROS and verified by FK')
    return 0


if __name__ == '__main__':
    sys.exit(main())
