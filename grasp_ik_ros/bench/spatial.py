"""Benchmark of the numeric partial IK on the spatial test robots (issue 11's targets).

``python -m grasp_ik_ros.bench.spatial`` prints, per robot (Panda, UR5 + Allegro, the SCARA through
the numeric path), over random reachable contact sets (contacts from the forward kinematics of
random in-limit configurations, normals tilted inside the friction cones): the share solved, that
every answer is FK-verified within 1e-6 m and within the limits, and the median and p95 time of
the tree search. The search is the paper's hybrid one without examples (the solver's cold start
does not exist yet): every feasible assignment, then a greedy descent of the joint levels towards
the robot's home posture (at each level the child closest to the home value).

``--kinematics`` prints instead the time of forward kinematics plus Jacobians of the contact points
with this package's batched numpy and with Pinocchio (``pin``, when installed), for batches of 1 and
100 configurations.
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass

import numpy as np

from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.tree import IKTree, Node
from grasp_ik_ros.errors import InvalidContactsError
from grasp_ik_ros.robots.urdf.examples import EXAMPLE_ROBOTS, example_robot

#: Issue 11's time targets (ms, median).
TARGET_MS = {'panda': 30.0, 'ur5_allegro': 500.0, 'scara': 30.0}
#: Issue 11's solved target.
TARGET_SOLVED = 0.98


@dataclass
class Row:
    """The benchmark's result for one robot.

    Attributes:
        robot: example robot name.
        joints: actuated joints.
        fingers: fingers.
        sets: contact sets tried.
        solved: contact sets with a verified answer.
        invalid: answers that failed the FK / limits / friction check (must be 0).
        dead_ends: descents that met a node without children (must be 0).
        times_ms: search time per contact set (wall clock).
        cpu_ms: search time per contact set (this process's CPU time: what a loaded machine does not inflate).
        assignments: feasible assignments per contact set.
    """

    robot: str
    joints: int
    fingers: int
    sets: int
    solved: int
    invalid: int
    dead_ends: int
    times_ms: list[float]
    cpu_ms: list[float]
    assignments: list[int]


def _tilt(direction: np.ndarray, angle: float, rng: np.random.Generator) -> np.ndarray:
    """``direction`` (unit) turned by ``angle`` about a random perpendicular axis."""
    axis = np.cross(direction, rng.normal(size=3))
    axis /= np.linalg.norm(axis)
    return math.cos(angle) * direction + math.sin(angle) * np.cross(axis, direction)


def random_contact_sets(robot, count: int, seed: int, friction: float, tilt: float = 0.9):
    """Reachable contact sets: FK of random in-limit configurations, normals inside the cones.

    A finger with a pad normal gets the contact normal opposite to its pressing direction, tilted
    by up to ``tilt`` times the cone half-angle; a finger without one a random normal.

    Returns:
        A list of (contact set, the configuration it came from).
    """
    rng = np.random.default_rng(seed)
    out = []
    cone = math.atan(friction)
    while len(out) < count:
        q = robot.lower + rng.random(len(robot.joints)) * (robot.upper - robot.lower)
        tips = robot.fingertips(q)
        normals = []
        for i in range(robot.n_fingers):
            if robot.padded[i]:
                normals.append(-_tilt(tips.pressing[i], rng.uniform(0.0, tilt * cone), rng))
            else:
                normals.append(_tilt(np.array([0.0, 0.0, 1.0]), rng.uniform(0, math.pi), rng))
        try:
            contacts = ContactSet.create(tips.points, np.array(normals), frame_id=robot.base_frame, spatial=True)
        except InvalidContactsError:
            continue  # coincident contacts (a closed gripper): draw again
        out.append((contacts, q))
    return out


def greedy_leaf(tree: IKTree, node: Node, target: np.ndarray) -> Node | None:
    """Descend from ``node`` taking, at each joint level, the child closest to ``target``; None at a dead end."""
    robot = tree.robot
    cur = node
    while not tree.is_leaf(cur):
        kids = tree.children(cur)
        if not kids:
            return None
        j = robot.index(tree.level_joint(cur.level + 1))
        cur = min(kids, key=lambda kid: abs(kid.value - target[j]))
    return cur


def assignment_nodes(tree: IKTree) -> list[Node]:
    """The last assignment level's nodes (every feasible assignment; the root for a one-finger hand)."""
    stack, out = [tree.root], []
    while stack:
        cur = stack.pop()
        if cur.level == tree.n - 1:
            out.append(cur)
        else:
            stack.extend(reversed(tree.children(cur)))
    return out


def hybrid_search(robot, contacts: ContactSet, friction: float, resolution: int, target: np.ndarray):
    """Every feasible assignment, a greedy descent of each towards ``target``.

    Returns:
        (answers [(assignment, q)], dead ends, feasible assignments).
    """
    tree = IKTree(robot.partial_ik(friction), contacts, resolution)
    answers, dead = [], 0
    leaves = assignment_nodes(tree)
    for node in leaves:
        leaf = greedy_leaf(tree, node, target)
        if leaf is None:
            dead += 1
            continue
        answers.append((leaf.assignment, tree.solution(leaf)))
    return answers, dead, len(leaves)


def run(name: str, count: int, seed: int, resolution: int) -> Row:
    """The benchmark of one example robot."""
    robot = example_robot(name)
    friction = robot.friction
    robot.partial_ik(friction)  # per-robot precomputation, outside the timings
    sets = random_contact_sets(robot, count, seed, friction)
    target = robot.home_vector
    row = Row(name, len(robot.joints), robot.n_fingers, len(sets), 0, 0, 0, [], [], [])
    for contacts, _q in sets:
        t0, c0 = time.perf_counter(), time.process_time()
        answers, dead, feasible = hybrid_search(robot, contacts, friction, resolution, target)
        row.times_ms.append(1e3 * (time.perf_counter() - t0))
        row.cpu_ms.append(1e3 * (time.process_time() - c0))
        row.dead_ends += dead
        row.assignments.append(feasible)
        bad = [a for a in answers if robot.violations(a[1], contacts, a[0], friction, 1e-6)]
        row.invalid += len(bad)
        row.solved += bool(answers) and len(bad) < len(answers)
    return row


def print_table(rows: list[Row], resolution: int) -> None:
    """The benchmark table with the targets."""
    print(f'numeric partial IK, hybrid search (greedy towards home), R = {resolution}')
    head = f'{"robot":<12}{"joints":>7}{"fingers":>8}{"sets":>6}{"solved":>9}{"invalid":>8}{"dead":>6}' \
           f'{"assign":>8}{"median ms":>11}{"p95 ms":>9}{"cpu ms":>8}{"target":>20}'
    print(head)
    for r in rows:
        t = np.array(r.times_ms)
        solved = r.solved / max(r.sets, 1)
        target = f'>= {TARGET_SOLVED:.0%}, <= {TARGET_MS[r.robot]:.0f} ms'
        print(f'{r.robot:<12}{r.joints:>7}{r.fingers:>8}{r.sets:>6}{solved:>9.1%}{r.invalid:>8}{r.dead_ends:>6}'
              f'{np.mean(r.assignments):>8.1f}{np.median(t):>11.1f}{np.percentile(t, 95):>9.1f}'
              f'{np.median(r.cpu_ms):>8.1f}{target:>20}')


def main(argv=None) -> int:
    """Command line: ``python -m grasp_ik_ros.bench.spatial [--robots ...] [--count N] [--kinematics]``."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--robots', nargs='+', default=list(EXAMPLE_ROBOTS), choices=EXAMPLE_ROBOTS)
    parser.add_argument('--count', type=int, default=30, help='random contact sets per robot (>= 30 for the targets)')
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--resolution', type=int, default=20, help='R')
    parser.add_argument('--kinematics', action='store_true', help='time FK + Jacobians: numpy against pin')
    args = parser.parse_args(argv)
    if args.kinematics:
        from grasp_ik_ros.bench.kinematics_timing import print_kinematics_table

        print_kinematics_table()
        return 0
    rows = [run(name, args.count, args.seed, args.resolution) for name in args.robots]
    print_table(rows, args.resolution)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
