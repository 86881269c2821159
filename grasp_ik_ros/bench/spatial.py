"""Benchmark of the numeric partial IK on the spatial test robots (issue 11's targets).

``python -m grasp_ik_ros.bench.spatial`` prints, per robot (Panda, UR5 + Allegro, the SCARA through
the numeric path), over random reachable contact sets (contacts from the forward kinematics of
random in-limit configurations, normals tilted inside the friction cones): the share solved, that
every answer is FK-verified within 1e-6 m and within the limits, and the median and p95 time of
the tree search. The search is the paper's hybrid one without examples (the solver's cold start
does not exist yet): every feasible assignment, then a greedy descent of the joint levels towards
the robot's home posture (at each level the child closest to the home value).

``--kinematics`` prints instead the time of forward kinematics plus Jacobians of the contact points
(points and pad directions) with this package's batched numpy and with Pinocchio (``pin``, when
installed; it is not a dependency), for batches of 1 and 100 configurations, and the largest
difference between the two. The numeric IK works on batches (scans, multi-starts: tens to hundreds
of configurations), where numpy is an order of magnitude faster than calling Pinocchio once per
configuration from Python; for a single configuration they are within a factor of about 1.3.
"""

from __future__ import annotations

import argparse
import math
import os
import time
from dataclasses import dataclass

import numpy as np

from grasp_ik_ros.core.config import SolverParams
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.database import ExampleDatabase
from grasp_ik_ros.core.example import Example, ExampleSource
from grasp_ik_ros.core.lockstep import descend_together
from grasp_ik_ros.core.solver import GraspSolver
from grasp_ik_ros.core.tree import IKTree, Node
from grasp_ik_ros.errors import InvalidContactsError
from grasp_ik_ros.robots.urdf.examples import EXAMPLE_ROBOTS, example_robot

#: Issue 11's time targets (ms, median), from a cold start.
TARGET_MS = {'panda': 30.0, 'ur5_allegro': 500.0, 'scara': 30.0}
#: Issue 13's time target (ms, median of the solver's hybrid search with 100 examples).
TARGET_EXAMPLES_MS = {'ur5_allegro': 500.0}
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
        examples: examples the solver searched with (0: the cold start, towards the home posture).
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
    examples: int = 0


def _tilt(direction: np.ndarray, angle: float, rng: np.random.Generator) -> np.ndarray:
    """``direction`` (unit) turned by ``angle`` about a random perpendicular axis."""
    axis = np.cross(direction, rng.normal(size=3))
    axis /= np.linalg.norm(axis)
    return math.cos(angle) * direction + math.sin(angle) * np.cross(axis, direction)


def random_contact_sets(robot, count: int, seed: int, friction: float, tilt: float = 0.9):
    """Reachable contact sets: FK of random in-limit configurations, normals inside the cones.

    A robot with collision geometry keeps only configurations its check accepts (no self-collision).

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
        if getattr(robot, 'collision', None) is not None and robot.collision.violations(q):
            continue  # a self-colliding configuration is no grasp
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


def hybrid_search(robot, contacts: ContactSet, friction: float, resolution: int, target: np.ndarray,
                  lockstep: bool = True, seeds: np.ndarray | None = None):
    """Every feasible assignment, a greedy descent of each towards ``target``.

    With ``lockstep`` the descents go down one level at a time together
    (:func:`~grasp_ik_ros.core.lockstep.descend_together`: the numeric IK computes each level of
    every assignment at once), as the solver's hybrid search does; the answers are those of
    descending one assignment after the other. ``seeds`` (k, m) warm-start the numeric IK (the
    solver passes the T nearest examples' joints).

    Returns:
        (answers [(assignment, q)], dead ends, feasible assignments).
    """
    tree = IKTree(robot.partial_ik(friction), contacts, resolution, seeds=seeds)
    leaves = assignment_nodes(tree)
    if lockstep:
        ends = descend_together(tree, leaves, [target] * len(leaves))
    else:
        ends = [greedy_leaf(tree, node, target) for node in leaves]
    answers = [(leaf.assignment, tree.solution(leaf)) for leaf in ends if leaf is not None]
    return answers, sum(leaf is None for leaf in ends), len(leaves)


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
        # the tree alone knows no collision geometry (the solver checks it): FK, limits, cones here
        plain = robot.without_collision() if hasattr(robot, 'without_collision') else robot
        bad = [a for a in answers if plain.violations(a[1], contacts, a[0], friction, 1e-6)]
        row.invalid += len(bad)
        row.solved += bool(answers) and len(bad) < len(answers)
    return row


def fk_examples(robot, count: int, seed: int) -> ExampleDatabase:
    """A stand-in example database: ``count`` grasps from the FK of random in-limit configurations.

    Each is a reachable contact set (:func:`random_contact_sets`) with the configuration it came
    from (finger i on contact i). Not a demonstrator: no object, no preferences; it gives the
    search what examples give it (the T nearest examples' joints as warm starts and as the
    descent's target) until the 3-D demonstrator exists.
    """
    ident = tuple(range(robot.n_fingers))
    return ExampleDatabase([Example(contacts, ident, robot.as_dict(q), ExampleSource(f'fk:{i}'))
                            for i, (contacts, q) in enumerate(random_contact_sets(robot, count, seed, robot.friction))])


def run_examples(name: str, count: int, seed: int, resolution: int, examples: int) -> Row:
    """The solver's hybrid search (T = 5) with ``examples`` FK examples (:func:`fk_examples`) on one robot."""
    robot = example_robot(name)
    friction = robot.friction
    solver = GraspSolver(robot, fk_examples(robot, examples, seed + 1000),
                         SolverParams(mode='hybrid', resolution=resolution, friction=friction))
    sets = random_contact_sets(robot, count, seed, friction)
    row = Row(name, len(robot.joints), robot.n_fingers, len(sets), 0, 0, 0, [], [], [], examples)
    for contacts, _q in sets:
        t0, c0 = time.perf_counter(), time.process_time()
        res = solver.solve(contacts)
        row.times_ms.append(1e3 * (time.perf_counter() - t0))
        row.cpu_ms.append(1e3 * (time.process_time() - c0))
        row.assignments.append(int(res.stats.get('feasible_assignments', 0)))
        if res.success:
            bad = robot.violations(robot.vector(res.joints), contacts, res.assignment, friction, 1e-6)
            row.invalid += bool(bad)
            row.solved += not bad
    return row


def print_table(rows: list[Row], resolution: int) -> None:
    """The benchmark table with the targets."""
    print(f'numeric partial IK, hybrid search, R = {resolution}; examples 0: the cold start (greedy towards home, '
          'the tree search alone); examples > 0: GraspSolver.solve in hybrid mode, T = 5, FK stand-in examples')
    head = f'{"robot":<12}{"joints":>7}{"fingers":>8}{"examples":>9}{"sets":>6}{"solved":>9}{"invalid":>8}' \
           f'{"dead":>6}{"assign":>8}{"median ms":>11}{"p95 ms":>9}{"cpu ms":>8}{"target":>22}'
    print(head)
    for r in rows:
        t = np.array(r.times_ms)
        solved = r.solved / max(r.sets, 1)
        limit = TARGET_EXAMPLES_MS.get(r.robot) if r.examples else TARGET_MS[r.robot]
        target = f'>= {TARGET_SOLVED:.0%}' + (f', <= {limit:.0f} ms' if limit else '')
        print(f'{r.robot:<12}{r.joints:>7}{r.fingers:>8}{r.examples:>9}{r.sets:>6}{solved:>9.1%}{r.invalid:>8}'
              f'{r.dead_ends:>6}{np.mean(r.assignments):>8.1f}{np.median(t):>11.1f}{np.percentile(t, 95):>9.1f}'
              f'{np.median(r.cpu_ms):>8.1f}{target:>22}')


class PinocchioContacts:
    """FK and Jacobians of a robot's contact points with Pinocchio (for the timing comparison only).

    The model is built with every joint independent (``mimic=False``) and the actuated joint vector
    is mapped onto it through the robot's mimic matrix, which sidesteps Pinocchio's rule that a
    mimic joint come after its leader in the model (pinocchio#2676). One contact frame is added per
    finger.
    """

    def __init__(self, robot, urdf_text: str):
        import pinocchio as pin

        self.pin = pin
        km = robot.kinematics
        self.model = pin.buildModelFromXML(urdf_text)
        self.frames = []
        for c in km.contacts:
            parent = self.model.frames[self.model.getFrameId(c.tip_link)]
            placement = parent.placement * pin.SE3(np.eye(3), np.array(c.offset))
            self.frames.append(self.model.addFrame(pin.Frame(f'contact_{c.tip_link}', parent.parentJoint,
                                                             self.model.getFrameId(c.tip_link), placement,
                                                             pin.FrameType.OP_FRAME)))
        self.data = self.model.createData()
        self.normals = [np.array(c.pad_normal if c.pad_normal is not None else (0.0, 0.0, 0.0)) for c in km.contacts]
        nv, m = self.model.nv, len(km.joints)
        self.gain, self.offset = np.zeros((nv, m)), np.zeros(nv)
        for i, name in enumerate(km.frame_names):
            column = self.model.joints[self.model.getJointId(name)].idx_v
            self.gain[column, km.frame_leader[i]] = km.frame_gain[i]
            self.offset[column] = km.frame_offset[i]

    def evaluate(self, q: np.ndarray):
        """(points, directions, jacobian, direction jacobian) like :meth:`KinematicModel.evaluate`."""
        pin, model, data = self.pin, self.model, self.data
        b, n, m = len(q), len(self.frames), q.shape[1]
        points, dirs = np.empty((b, n, 3)), np.empty((b, n, 3))
        jac, djac = np.empty((b, n, 3, m)), np.empty((b, n, 3, m))
        for i in range(b):
            pin.computeJointJacobians(model, data, self.gain @ q[i] + self.offset)
            pin.updateFramePlacements(model, data)
            for k, f in enumerate(self.frames):
                full = pin.getFrameJacobian(model, data, f, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED) @ self.gain
                placement = data.oMf[f]
                points[i, k] = placement.translation
                dirs[i, k] = placement.rotation @ self.normals[k]
                jac[i, k] = full[:3]
                djac[i, k] = np.cross(full[3:].T, dirs[i, k]).T
        return points, dirs, jac, djac


def _microseconds(call, repeat: int) -> float:
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(repeat):
            call()
        best = min(best, (time.perf_counter() - t0) / repeat)
    return 1e6 * best


def print_kinematics_table() -> None:
    """FK plus Jacobians of the contact points (points and pad directions): batched numpy against pin."""
    from grasp_ik_ros.robots.urdf.examples import example_files

    try:
        import pinocchio  # noqa: F401
    except ImportError:
        pinocchio = None
    print('FK + Jacobians of the contact points (points and pad directions), best of 3, microseconds per call')
    print(f'{"robot":<12}{"joints":>7}{"contacts":>9}{"batch":>7}{"numpy":>10}{"pin":>10}{"pin/numpy":>11}'
          f'{"max diff":>10}')
    for name in ('panda', 'ur5_allegro'):
        robot = example_robot(name)
        urdf, _hand = example_files(name)
        text = urdf if isinstance(urdf, str) else urdf.read_text()
        km = robot.kinematics
        pinned = PinocchioContacts(robot, text) if pinocchio is not None else None
        rng = np.random.default_rng(0)
        for batch in (1, 100):
            q = robot.lower + rng.random((batch, len(robot.joints))) * (robot.upper - robot.lower)
            repeat = 400 if batch == 1 else 40

            def ours(q=q, km=km):
                ev = km.evaluate(q)
                return ev.points, ev.directions, ev.jacobian, ev.direction_jacobian

            numpy_us = _microseconds(ours, repeat)
            if pinned is None:
                print(f'{name:<12}{len(robot.joints):>7}{robot.n_fingers:>9}{batch:>7}{numpy_us:>10.0f}'
                      f'{"(no pin)":>10}')
                continue
            pin_us = _microseconds(lambda q=q, pinned=pinned: pinned.evaluate(q), max(repeat // 4, 5))
            diff = max(float(np.abs(a - b).max()) for a, b in zip(ours(), pinned.evaluate(q)))
            print(f'{name:<12}{len(robot.joints):>7}{robot.n_fingers:>9}{batch:>7}{numpy_us:>10.0f}{pin_us:>10.0f}'
                  f'{pin_us / numpy_us:>11.2f}{diff:>10.1e}')


def main(argv=None) -> int:
    """Command line: ``python -m grasp_ik_ros.bench.spatial [--robots ...] [--count N] [--kinematics]``."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--robots', nargs='+', default=list(EXAMPLE_ROBOTS), choices=EXAMPLE_ROBOTS)
    parser.add_argument('--count', type=int, default=30, help='random contact sets per robot (>= 30 for the targets)')
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--resolution', type=int, default=20, help='R')
    parser.add_argument('--examples', type=int, default=100,
                        help='FK stand-in examples for the rows through the solver (0: cold start only)')
    parser.add_argument('--kinematics', action='store_true', help='time FK + Jacobians: numpy against pin')
    args = parser.parse_args(argv)
    if args.kinematics:
        print_kinematics_table()
        return 0
    load = os.getloadavg()[0]
    rows = [run(name, args.count, args.seed, args.resolution) for name in args.robots]
    if args.examples:
        rows += [run_examples(name, args.count, args.seed, args.resolution, args.examples) for name in args.robots]
    print_table(rows, args.resolution)
    print(f'load average (1 min, {os.cpu_count()} cores): {load:.2f} at the start, {os.getloadavg()[0]:.2f} at the end '
          "(wall times grow with it; cpu ms is this process's CPU time)")
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
