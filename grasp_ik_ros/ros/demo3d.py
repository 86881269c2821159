"""The second half of ``make demo``: a real robot (the Franka Panda, or the UR5 + Allegro) through the same node.

It starts ``grasp_ik_node`` on the robot's URDF (example-robot-data's) and hand description
(``config/hands/``), with the robot's shipped 3-D examples bag, then for each held-out object of the
3-D demonstrator (:class:`grasp_ik_ros.sim.demonstrator3d.Demonstrator3D`) publishes the contact set
(a 3-D ``PoseArray``) and the object's shape (a ``Marker`` TRIANGLE_LIST) with one stamp, the table
the object stands on as an obstacle (``~/obstacles``, a latched ``MarkerArray``), and calls ``~/solve``,
as a ROS client does. Each answer is checked by forward kinematics against the contacts
sent; the grasps are drawn (:func:`grasp_ik_ros.sim.plotting3d.draw_examples_3d`: the whole robot and
its hand enlarged).
"""

from __future__ import annotations

import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from visualization_msgs.msg import MarkerArray

from grasp_ik_ros.bags.solver import shipped_bag_for
from grasp_ik_ros.core.example import Example, ExampleSource
from grasp_ik_ros.messages import marker_from_shape
from grasp_ik_ros.robots.urdf.examples import example_files, example_robot
from grasp_ik_ros.ros.client import GraspIKClient, NodeProcess, check_answer, joint_state_vector
from grasp_ik_ros.sim.demonstrator3d import Demonstrator3D
from grasp_ik_ros.sim.plotting3d import draw_examples_3d

#: The robots the 3-D demo can show (names of :func:`grasp_ik_ros.robots.urdf.examples.example_files`).
DEMO_ROBOTS = ('panda', 'ur5_allegro')


@dataclass
class SpatialDemo:
    """What one robot's part of the demo did: lines printed, failures, the picture."""

    failures: list[str] = field(default_factory=list)
    solved: int = 0
    unsolved: int = 0  # answered "no solution" with the reason (the benchmarks count how often)
    picture: Path | None = None


def run_spatial_demo(name: str, count: int, seed: int, output: Path, workdir: Path, deadline: float,
                     mode: str) -> SpatialDemo:
    """Start the node for robot ``name``, send ``count`` held-out 3-D contact sets with their shapes, check, draw.

    Args:
        name: one of :data:`DEMO_ROBOTS`.
        count: held-out objects to send.
        seed: seed of the held-out objects.
        output: the picture to write.
        workdir: a scratch folder (the node's parameter file).
        deadline: ``time.monotonic()`` by which the queries must be done.
        mode: the search mode.

    Returns:
        The outcome: failures empty when every set was answered, every success verified and the node
        exited 0. A set the solver answers with no solution (e.g. every candidate collides) is counted,
        not a failure; none solved is one.
    """
    outcome = SpatialDemo()
    urdf, hand = example_files(name)
    robot = example_robot(name)
    bag = shipped_bag_for(robot)
    queries = Demonstrator3D(robot, seed=0).held_out_queries(count, seed=seed)
    print(f'\n--- {name}: {len(robot.joint_names)} joints, {robot.n_fingers} fingers; examples: {bag}')
    print(f'queries:  {len(queries)} held-out objects of grasp_ik_ros.sim.demonstrator3d (contacts + shape; '
          'the table under each on ~/obstacles)')
    params = {'robot_description': str(urdf), 'hand_description': str(hand), 'examples': str(bag or ''),
              'search_mode': mode, 'teach_folder': ''}
    t_start = time.monotonic()
    node = NodeProcess(params, workdir / name).start()
    client = GraspIKClient()
    grasps: list[Example] = []
    try:
        if not client.wait_ready(max(1.0, min(60.0, deadline - time.monotonic())), process=node):
            outcome.failures.append(f'{name}: the node did not become ready')
            print(node.log()[-3000:], file=sys.stderr)
            return outcome
        print(f'node ready after {time.monotonic() - t_start:.1f} s')
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        obstacles = client.node.create_publisher(MarkerArray, f'{client.server}/obstacles', latched)
        for i, query in enumerate(queries):
            remaining = deadline - time.monotonic() - 3.0
            if remaining <= 0:
                outcome.failures.append(f'{name}: out of time before query {i}')
                break
            label = query.object.name
            if not _publish_table(client, obstacles, query.object.table, i + 1, remaining):
                outcome.failures.append(f'{label}: the node did not take the table on ~/obstacles')
                continue
            answer = client.solve_contacts(query.contacts, timeout=min(30.0, remaining))
            response = answer['response']
            if response is None:
                outcome.failures.append(f'{label}: no answer from ~/solve')
                print(f'[{i}] {label}: NO ANSWER')
                continue
            if not response.success:  # an honest "no solution" (its reason said) is an answer, not a failure
                outcome.unsolved += 1
                print(f'[{i}] {label}: {response.message}')
                continue
            print(f'[{i}] {label}: {response.message}')
            problems = check_answer(robot, query.contacts, answer)
            print(f'     round trip {answer["round_trip_ms"]:.1f} ms; FK check: '
                  f'{"ok" if not problems else "; ".join(problems)}')
            if problems:
                outcome.failures.append(f'{label}: ' + '; '.join(problems))
                continue
            outcome.solved += 1
            assignment = tuple(int(c) for c in answer['assignment'].data)
            q = joint_state_vector(robot, answer['joint_state'])
            grasps.append(Example(query.contacts, assignment, robot.as_dict(q),
                                  ExampleSource(f'{label}: {robot.posture(q)}', label)))
    finally:
        client.close()
        code = node.stop(signal.SIGINT, timeout=8.0)
        print(f'{name} node stopped with SIGINT: exit status {code}')
        print(f'{name}: {outcome.solved} of {len(queries)} sets solved and verified, {outcome.unsolved} answered '
              'with no solution (the reason above)')
        if code != 0:
            outcome.failures.append(f'{name}: the node exited with status {code}')
            print(node.log()[-3000:], file=sys.stderr)
    if not grasps:
        outcome.failures.append(f'{name}: no set solved')
    else:
        output.parent.mkdir(parents=True, exist_ok=True)
        outcome.picture = draw_examples_3d(grasps, robot, output, columns=min(3, len(grasps)),
                                           titles=[g.source.id for g in grasps])
        print(f'picture of {len(grasps)} {name} grasps: {output}')
    return outcome


def _publish_table(client: GraspIKClient, publisher, table, count: int, timeout: float) -> bool:
    """Publish the table as the node's obstacles and wait for its ``obstacles`` status event (the ``count``-th)."""
    publisher.publish(MarkerArray(markers=[marker_from_shape(table, ns='table')]))

    def taken() -> bool:
        return sum(1 for s in client.statuses if s.get('event') == 'obstacles') >= count

    return client.spin_until(taken, min(20.0, timeout))

