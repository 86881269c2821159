"""``make demo``: the node answering held-out contact sets over ROS, as a client would ask.

What it does (bounded to about a minute; exit status 0 only when every step succeeded):

1. starts ``grasp_ik_node`` as its own process on the shipped example bag
   (``examples/default_examples``); when that bag is not installed it writes a synthetic one
   (random reachable grasps of the robot) to a temporary folder and says so;
2. waits for the node's services, then for each held-out contact set of
   :class:`grasp_ik_ros.sim.demonstrator.Demonstrator` publishes the ``geometry_msgs/PoseArray``
   (and the ``PolygonStamped`` contour) and calls ``~/solve`` (``std_srvs/Trigger``), exactly as a
   ROS client does (:class:`grasp_ik_ros.ros.client.GraspIKClient`);
3. prints each answer: assignment, joints, solve time and round trip, and checks it by forward
   kinematics against the contacts it sent (and that the JointState echoes the stamp);
4. draws the grasps into a PNG (:func:`grasp_ik_ros.sim.plotting.draw_examples`) and shuts the
   node down with SIGINT, checking it exits 0;
5. then the same with a real robot (:mod:`grasp_ik_ros.ros.demo3d`; the Franka Panda by default):
   the node started on its URDF and hand description, 3-D contact sets and the objects' shapes in,
   answers FK-checked, a picture of the whole robot and its hand written.

Run: ``make demo`` or ``python -m grasp_ik_ros.ros.demo [--count 6] [--robot3d panda|ur5_allegro|none]``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from grasp_ik_ros.bags.writer import write_examples
from grasp_ik_ros.core.config import SearchMode, SolverParams
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.example import Example, ExampleSource
from grasp_ik_ros.core.robot import Robot
from grasp_ik_ros.resources import ResourceNotFoundError, default_examples_bag
from grasp_ik_ros.robots.scara.model import RobotModel
from grasp_ik_ros.ros.client import GraspIKClient, NodeProcess, check_answer, joint_state_vector
from grasp_ik_ros.ros.command import NODE_NAME
from grasp_ik_ros.ros.demo3d import DEMO_ROBOTS, run_spatial_demo
from grasp_ik_ros.sim.demonstrator import Demonstrator
from grasp_ik_ros.sim.plotting import draw_examples
from grasp_ik_ros.sim.random_grasps import random_grasp

#: Default picture of ``make demo``.
DEFAULT_OUTPUT = Path('bench_results') / 'node_demo.png'
#: Default picture of the 3-D robot's answers (``<robot>`` replaced by its name).
DEFAULT_OUTPUT_3D = Path('bench_results') / 'node_demo_<robot>.png'


# ------------------------------------------------------------------------------ data
def synthetic_examples(robot: Robot, count: int, seed: int = 0, id_prefix: str = 'synthetic') -> list[Example]:
    """Random reachable grasps (:func:`~grasp_ik_ros.sim.random_grasps.random_grasp`) as examples, contacts shuffled.

    Args:
        robot: the robot.
        count: how many.
        seed: random seed.
        id_prefix: example id prefix (``<prefix>:<k>``).

    Returns:
        The examples (no contour; the fingertips are the contacts).
    """
    rng = np.random.default_rng(seed)
    out: list[Example] = []
    for k in range(count):
        q, contacts = random_grasp(robot, rng)
        order = rng.permutation(robot.n_fingers)  # contact j is held by finger order[j]
        assignment = tuple(int(np.flatnonzero(order == i)[0]) for i in range(robot.n_fingers))
        source = ExampleSource(f'{id_prefix}:{k}', f'random_{k:03d}', 'random')
        out.append(Example(contacts.permuted(order), assignment, robot.as_dict(q), source))
    return out


def synthetic_queries(robot: Robot, count: int, seed: int = 1000) -> list[tuple[str, ContactSet]]:
    """Contact sets from random reachable configurations (another seed than the examples): ``(label, set)``."""
    return [(ex.source.object_name, ex.contacts) for ex in synthetic_examples(robot, count, seed, 'query')]


def held_out_queries(robot: RobotModel, count: int, seed: int = 7) -> tuple[list[tuple[str, ContactSet]], str]:
    """The demonstrator's held-out contact sets: ``([(object name, contact set), ...], where they come from)``."""
    queries = Demonstrator(robot, seed).held_out_queries(count, seed)
    source = 'held-out objects of grasp_ik_ros.sim.demonstrator'
    return [(query.object.name, query.contacts) for query in queries], source


def examples_bag(workdir: Path, robot: Robot, count: int = 60) -> tuple[Path, str]:
    """The shipped example bag, or a synthetic one written to ``workdir`` when it is not installed.

    Returns:
        ``(bag path, description)``.
    """
    try:
        return default_examples_bag(), 'the shipped bag'
    except ResourceNotFoundError:
        path = write_examples(Path(workdir) / 'synthetic_examples', synthetic_examples(robot, count, seed=0))
        return path, f'a SYNTHETIC bag of {count} random reachable grasps (the shipped bag is not installed)'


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
    parser.add_argument('--mode', default=SolverParams().mode.value, choices=[m.value for m in SearchMode],
                        help='search mode')
    parser.add_argument('--robot3d', default='panda', choices=(*DEMO_ROBOTS, 'none'),
                        help='the real robot shown after the SCARA (default panda; none: the SCARA only)')
    parser.add_argument('--count3d', type=int, default=3, help="the real robot's held-out objects (default 3)")
    parser.add_argument('--output3d', type=Path, default=DEFAULT_OUTPUT_3D,
                        help=f"the real robot's picture (default {DEFAULT_OUTPUT_3D})")
    return parser


def _stop(node: NodeProcess) -> list[str]:
    """Stop the SCARA's node with SIGINT; the failure when it does not exit 0."""
    code = node.stop(signal.SIGINT, timeout=8.0)
    print(f'{NODE_NAME} stopped with SIGINT: exit status {code}')
    if code == 0:
        return []
    print(node.log()[-3000:], file=sys.stderr)
    return [f'the node exited with status {code}']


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
        node = NodeProcess(params, workdir, name=NODE_NAME).start()
        print(f'started {NODE_NAME} (pid {node.pid}): {" ".join(node.command)}')
        client = GraspIKClient()
        if not client.wait_ready(max(1.0, min(30.0, deadline - time.monotonic())), process=node):
            failures.append('the node did not become ready (services and subscriptions)')
            print(node.log()[-3000:], file=sys.stderr)
            return 1
        print(f'node ready after {time.monotonic() - t_start:.1f} s\n')
        grasps: list[Example] = []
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
                assignment = tuple(int(c) for c in answer['assignment'].data)
                grasps.append(Example(contacts, assignment, robot.as_dict(joint_state_vector(robot, js)),
                                      ExampleSource(f'{name}: {list(assignment)}', name)))
        if grasps:
            args.output.parent.mkdir(parents=True, exist_ok=True)
            draw_examples(grasps, robot, args.output, titles=[g.source.id for g in grasps],
                          suptitle=f'{NODE_NAME} answers (via ROS: PoseArray + ~/solve)')
            print(f'\npicture of {len(grasps)} grasps: {args.output}')
        else:
            failures.append('no grasp to draw')
        if args.robot3d != 'none':
            client.close()
            failures += _stop(node)  # one robot at a time on 2 cores
            client = node = None
            output3d = Path(str(args.output3d).replace('<robot>', args.robot3d))
            spatial = run_spatial_demo(args.robot3d, args.count3d, args.seed, output3d, workdir,
                                       time.monotonic() + args.timeout, args.mode)
            failures += spatial.failures
    except Exception as exc:  # report, then clean up
        failures.append(f'{type(exc).__name__}: {exc}')
    finally:
        if client is not None:
            client.close()
        if node is not None:
            failures += _stop(node)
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
