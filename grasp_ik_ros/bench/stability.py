"""Stability of the answers under sensor noise (issue 24 item 1): one-shot and with coherence.

``python -m grasp_ik_ros.bench.stability`` prints, per robot (the shipped examples of each):

* **one-shot**: over random reachable contact sets (``sim/random_grasps.py``), the share whose
  answer keeps its assignment and posture, and its joints within 0.05 rad / 5 mm, when every point
  moves 0.5 mm and every normal turns 1 degree (:func:`noisy_copy`); for each ``refine`` setting
  asked (0, the default: the winner refined alone; 1: the cheapest leaves refined, ``core/refine.py``);
  of the sets whose joints moved, those where the contacts force it (:func:`forced`); the median time of
  the solves;
* **why**: of the unstable answers not forced, those where one solve missed an answer cheaper than its
  own (the other's put onto its contacts, :func:`missed`) and those where the cost's optimum itself
  moved; and over all sets, how often the inputs of the search changed with the noise (the T nearest
  examples, the preference model's posture probabilities by more than 0.1, its most probable posture);
* **stream**: 300 noisy copies of one set (a pipeline at 30 Hz for 10 s), solved one after the
  other with coherence off (``coherence_tolerance: 0``) and on (the default), each copy by both in
  turn (the same load for both): how often the choice (assignment, posture) changes from one answer
  to the next, how many distinct choices, how far the joints move from the first answer and from one
  answer to the next, and the median solve time of each (one run, one machine: the ratio is what to
  read); and the plain ``solver.solve`` median, which coherence off must match.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from grasp_ik_ros.core.coherence import Coherence
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.refine import onto_contacts
from grasp_ik_ros.core.robot import JointKind
from grasp_ik_ros.sim.random_grasps import random_grasp

#: The noise of one copy: every point moved this far (m), every normal turned this much (degrees).
NOISE_M = 0.0005
NOISE_DEG = 1.0
#: Stable: the same assignment and posture, every revolute joint within this (rad), every prismatic within 5 mm.
JOINT_RAD = 0.05
JOINT_M = 0.005


def noisy_copy(contacts: ContactSet, rng: np.random.Generator, move: float = NOISE_M,
               degrees: float = NOISE_DEG) -> ContactSet:
    """The set with every point moved by ``move`` (m) in a random direction and every normal turned by ``degrees``.

    A planar normal turns in the plane (either way); a spatial one about a random axis perpendicular to it.
    The centre of mass is the new points' mean, as :func:`~grasp_ik_ros.sim.random_grasps.random_grasp` sets it.
    """
    pts = np.array(contacts.points, dtype=float)
    v = rng.normal(size=pts.shape)
    pts = pts + move * v / np.linalg.norm(v, axis=1, keepdims=True)
    n = contacts.normals / np.linalg.norm(contacts.normals, axis=1, keepdims=True)
    a = np.radians(degrees)
    if pts.shape[1] == 2:
        s = a * rng.choice([-1.0, 1.0], size=len(pts))
        turned = np.stack([np.cos(s) * n[:, 0] - np.sin(s) * n[:, 1], np.sin(s) * n[:, 0] + np.cos(s) * n[:, 1]], 1)
    else:
        p = rng.normal(size=n.shape)
        p -= np.sum(p * n, axis=1, keepdims=True) * n
        p /= np.linalg.norm(p, axis=1, keepdims=True)
        turned = np.cos(a) * n + np.sin(a) * p
    return ContactSet.create(pts, turned, com=pts.mean(axis=0), frame_id=contacts.frame_id, spatial=contacts.spatial)


def _tolerances(robot) -> np.ndarray:
    return np.array([JOINT_M if j.kind is JointKind.PRISMATIC else JOINT_RAD for j in robot.joints])


def choice(robot, result) -> tuple | None:
    """(assignment, posture) of a successful answer, None for a failed one."""
    return (tuple(result.assignment), robot.posture(result.positions)) if result.success else None


def one_shot(solver, count: int, seed: int) -> dict:
    """The one-shot stability of ``count`` random sets (see the module docstring), and where the rest went.

    Besides the table's counts: ``posture_flips``, sets whose most probable posture (the preference model's) differs
    from their noisy copy's, and ``p_jumps``, those whose posture probabilities differ by more than 0.1; ``refs``,
    sets whose T nearest examples differ from the copy's; and of the unstable answers (any kind), ``missed``: one of
    the two solves returned a dearer answer than the other's put onto its contacts (:func:`missed`: the search did
    not find that answer), and ``moved_optimum``: neither (each is the cheaper of the two on its own contacts).
    """
    robot = solver.robot
    tol = _tolerances(robot)
    rng = np.random.default_rng(seed)
    out = {'sets': 0, 'stable': 0, 'same_choice': 0, 'assignment_changed': 0, 'posture_changed': 0,
           'joints_moved': 0, 'forced': 0, 'failed': 0, 'posture_flips': 0, 'p_jumps': 0, 'refs': 0, 'missed': 0,
           'moved_optimum': 0}
    times = []
    while out['sets'] < count:
        _q, contacts = random_grasp(robot, rng)
        t0 = time.perf_counter()
        first = solver.solve(contacts)
        times.append(time.perf_counter() - t0)
        if not first.success:
            continue
        out['sets'] += 1
        noisy = noisy_copy(contacts, rng)
        t0 = time.perf_counter()
        second = solver.solve(noisy)
        times.append(time.perf_counter() - t0)
        out['median_ms'] = float(np.median(times)) * 1e3
        pa, pb = solver.preferences(contacts), solver.preferences(noisy)
        out['posture_flips'] += pa.posture != pb.posture
        out['p_jumps'] += max((abs(pa.postures.get(k, 0.0) - pb.postures.get(k, 0.0))
                               for k in set(pa.postures) | set(pb.postures)), default=0.0) > 0.1
        if not second.success:
            out['failed'] += 1
            continue
        out['refs'] += set(first.stats['references']) != set(second.stats['references'])
        if first.assignment != second.assignment:
            out['assignment_changed'] += 1
        elif choice(robot, first) != choice(robot, second):
            out['posture_changed'] += 1
        else:
            out['same_choice'] += 1
            if np.all(np.abs(np.array(first.positions) - np.array(second.positions)) <= tol):
                out['stable'] += 1
                continue
            out['joints_moved'] += 1
            if forced(solver, first, noisy):
                out['forced'] += 1
                continue
        out['missed' if missed(solver, (contacts, first), (noisy, second)) else 'moved_optimum'] += 1
    return out


def forced(solver, first, contacts: ContactSet) -> bool:
    """True when the contacts themselves move the joints beyond the tolerance.

    The first answer's joints put onto the noisy contacts (Gauss-Newton steps of minimum norm in joints scaled by
    their tolerances, :func:`~grasp_ik_ros.core.refine.onto_contacts`) move by more than the tolerance or fail the
    check (near a singular arm, 0.5 mm of the contacts can turn an elbow by 0.1 rad). An estimate: the smallest move
    in the largest scaled joint can be a little smaller than the scaled minimum norm's.
    """
    robot = solver.robot
    q0 = np.array(first.positions)[None, :]
    tol = _tolerances(robot)
    q, error = onto_contacts(robot, q0, contacts.points[list(first.assignment)][None], robot.lower, robot.upper, 20,
                             scale=tol)
    if error[0] > solver.params.tolerance or robot.violations(q[0], contacts, first.assignment, solver.params.friction,
                                                               solver.params.tolerance):
        return True
    return bool(np.any(np.abs(q[0] - q0[0]) > tol))


def missed(solver, one, other) -> bool:
    """True when one of two answers ``(contacts, result)`` costs more than the other's put onto its contacts.

    The other answer's joints are put onto this one's contacts (as :func:`forced` does) and scored as a fresh solve of
    them would (:meth:`~grasp_ik_ros.core.solver.GraspSolver.leaf_cost`); a verified projection cheaper than this
    answer by more than 1e-9 relative is one this solve's search did not find.
    """
    robot = solver.robot
    for (contacts, mine), (_c, theirs) in ((one, other), (other, one)):
        pts = contacts.points[list(theirs.assignment)][None]
        q, error = onto_contacts(robot, np.array(theirs.positions)[None], pts, robot.lower, robot.upper, 20,
                                 scale=_tolerances(robot))
        if error[0] > solver.params.tolerance or robot.violations(q[0], contacts, theirs.assignment,
                                                                   solver.params.friction, solver.params.tolerance):
            continue
        if solver.leaf_cost(contacts, theirs.assignment, q[0]) < mine.cost - 1e-9 * max(1.0, abs(mine.cost)):
            return True
    return False


def stream(solver, copies: int, seed: int, budget: float | None = None, only_on: bool = False) -> dict:
    """``copies`` noisy copies of one random set, solved with coherence off, on, and by plain solves.

    The set: the first of ``random_grasp(robot, default_rng(seed))``'s sets that a fresh solve answers (within
    ``budget`` seconds when given: the UR5 + Allegro's solves take 1-20 s); ``rows['set']`` is its index in that
    sequence. ``only_on``: coherence on alone (no off solves; a plain solve of every tenth copy beside its coherent).
    """
    robot = solver.robot
    rng = np.random.default_rng(seed)
    index = -1
    while True:
        _q, base = random_grasp(robot, rng)
        index += 1
        t0 = time.perf_counter()
        ok = solver.solve(base).success
        if ok and (budget is None or time.perf_counter() - t0 <= budget):
            break
    sets = [noisy_copy(base, rng) for _ in range(copies)]
    rows = {}
    labels = (('off', 0.0), ('on', solver.params.coherence_tolerance or 0.005))[1 if only_on else 0:]
    trackers = {label: Coherence(solver.with_params(coherence_tolerance=tol)) for label, tol in labels}
    timed = {label: ([], []) for label, _tol in labels}
    plain = []
    for i, c in enumerate(sets):  # interleaved, so that both see the same load of a shared machine
        for label, _tol in labels:
            times, results = timed[label]
            t0 = time.perf_counter()
            results.append(trackers[label].solve(c))
            times.append(time.perf_counter() - t0)
        if only_on and i % 10 == 0:  # the plain solves beside the coherent ones, the same load
            t0 = time.perf_counter()
            solver.solve(c)
            plain.append(time.perf_counter() - t0)
    for label, _tol in labels:
        times, results = timed[label]
        choices = [choice(robot, r) for r in results]
        q0 = np.array(results[0].positions) if results[0].success else None
        moved = max((float(np.max(np.abs(np.array(r.positions) - q0)))
                     for r in results if r.success and q0 is not None), default=float('nan'))
        qs = [np.array(r.positions) for r in results if r.success]
        step = max((float(np.max(np.abs(a - b))) for a, b in zip(qs, qs[1:])), default=float('nan'))
        at = [i + 1 for i, (a, b) in enumerate(zip(choices, choices[1:])) if a != b]
        rows[label] = {'changes': len(at), 'at': at, 'distinct': len(set(choices)),
                       'failed': sum(not r.success for r in results),
                       'kept': sum(r.coherence == 'kept' for r in results),
                       'max_move': moved, 'max_step': step, 'median_ms': float(np.median(times)) * 1e3}
    rows['set'] = index
    times = plain
    for c in ([] if only_on else sets[: max(1, copies // 3)]):  # after the stream: plain solves, for off to match
        t0 = time.perf_counter()
        solver.solve(c)
        times.append(time.perf_counter() - t0)
    rows['plain_median_ms'] = float(np.median(times)) * 1e3
    return rows


def load(name: str):
    """The solver of an example robot with its shipped examples, warmed up."""
    from grasp_ik_ros.bags.solver import load_solver

    robot = None
    if name != 'scara':
        from grasp_ik_ros.robots.urdf.examples import example_robot

        robot = example_robot(name)
    solver, _report = load_solver(robot=robot)
    solver.prepare()
    return solver


def main(argv=None) -> int:
    """Print the tables."""
    ap = argparse.ArgumentParser(prog='python -m grasp_ik_ros.bench.stability', description=__doc__.split('\n\n')[0])
    ap.add_argument('--robots', nargs='+', default=['scara', 'panda', 'ur5_allegro'],
                    choices=['scara', 'panda', 'ur5_allegro'])
    ap.add_argument('--sets', type=int, default=100, help='one-shot random sets per robot (SCARA; 3-D robots a half)')
    ap.add_argument('--one-shot-robots', nargs='*', default=['scara', 'panda'],
                    choices=['scara', 'panda', 'ur5_allegro'], help='robots of the one-shot table')
    ap.add_argument('--refine', nargs='+', type=int, default=[0, 1], choices=[0, 1], help='refine settings compared')
    ap.add_argument('--copies', type=int, default=300, help='noisy copies of the stream')
    ap.add_argument('--stream-budget', type=float, default=5.0,
                    help='the stream set: the first random set a fresh solve answers within this many seconds '
                         '(0: the first it answers; a UR5 + Allegro set can take 20 s a solve)')
    ap.add_argument('--stream-on-only', action='store_true',
                    help='the stream with coherence on alone (a plain solve of every tenth copy beside it)')
    ap.add_argument('--seed', type=int, default=0)
    args = ap.parse_args(argv)
    print(f'noise: {NOISE_M * 1e3:g} mm on every point, {NOISE_DEG:g} degree on every normal; stable: same '
          f'assignment and posture, joints within {JOINT_RAD:g} rad / {JOINT_M * 1e3:g} mm')
    solvers = {}
    for name in args.robots:
        solvers[name] = load(name)
    print('\none-shot (fresh solves of a set and of one noisy copy)')
    print(f'{"robot":12s} {"refine":>6s} {"sets":>5s} {"stable":>7s} {"same choice":>12s} {"assignment":>11s} '
          f'{"posture":>8s} {"joints moved":>13s} {"forced":>7s} {"failed":>7s} {"median ms":>10s}')
    whys = []
    for name in args.one_shot_robots:
        if name not in solvers:
            continue
        count = args.sets if name == 'scara' else max(1, args.sets // 2)
        for refine in args.refine:
            s = solvers[name].with_params(refine=refine)
            row = one_shot(s, count, args.seed)
            ms = row['median_ms']
            print(f'{name:12s} {refine:6d} {row["sets"]:5d} {100 * row["stable"] / row["sets"]:6.1f}% '
                  f'{100 * row["same_choice"] / row["sets"]:11.1f}% {row["assignment_changed"]:11d} '
                  f'{row["posture_changed"]:8d} {row["joints_moved"]:13d} {row["forced"]:7d} {row["failed"]:7d} '
                  f'{ms:10.2f}', flush=True)
            whys.append((name, refine, row))
    print('same choice: assignment and posture kept; joints moved: kept, but a joint beyond the tolerance; forced: of '
          'those, where the first answer put onto the noisy contacts moves that far too (the contacts force it)')
    if whys:
        print(f'\nwhy (the unstable answers not forced; and over all sets, what changed in the inputs of the search)\n'
              f'{"robot":12s} {"refine":>6s} {"unstable":>9s} {"missed":>7s} {"moved optimum":>14s} '
              f'{"refs changed":>13s} {"P(posture) jump":>16s} {"posture flip":>13s}')
        for name, refine, row in whys:
            print(f'{name:12s} {refine:6d} {row["sets"] - row["stable"] - row["failed"]:9d} {row["missed"]:7d} '
                  f'{row["moved_optimum"]:14d} {row["refs"]:13d} {row["p_jumps"]:16d} {row["posture_flips"]:13d}')
        print("missed: one of the two solves returned a dearer answer than the other's put onto its contacts (its "
              'search did not find it); moved optimum: each answer is the cheaper of the two on its own contacts; refs '
              "changed: the T nearest examples differ; P(posture) jump: the preference model's posture probabilities "
              'differ by more than 0.1; posture flip: its most probable posture differs')
    print(f'\nstream: {args.copies} noisy copies of one set, solved in turn (coherence off / on)')
    print(f'{"robot":12s} {"coherence":>9s} {"changes":>8s} {"distinct":>9s} {"kept":>5s} {"failed":>7s} '
          f'{"max joint move":>15s} {"max step":>9s} {"ms a solve":>10s}')
    for name, solver in solvers.items():
        rows = stream(solver, args.copies, args.seed + 1, args.stream_budget or None, args.stream_on_only)
        print(f'{name:12s} (set {rows["set"]} of random_grasp seed {args.seed + 1})')
        for label in ('on',) if args.stream_on_only else ('off', 'on'):
            r = rows[label]
            print(f'{name:12s} {label:>9s} {r["changes"]:8d} {r["distinct"]:9d} {r["kept"]:5d} {r["failed"]:7d} '
                  f'{r["max_move"]:15.4f} {r["max_step"]:9.4f} {r["median_ms"]:10.2f}'
                  + (f'   (changes at copies {r["at"][:10]})' if r['at'] else ''), flush=True)
        ratio = rows['on']['median_ms'] / (rows['plain_median_ms'] if args.stream_on_only else rows['off']['median_ms'])
        print(f'{name:12s} {"plain":>9s} {"":8s} {"":9s} {"":5s} {"":7s} {"":15s} {"":9s} '
              f'{rows["plain_median_ms"]:10.2f}'
              f'   (solver.solve; coherence on / {"plain" if args.stream_on_only else "off"} = {ratio:.2f})')
    print('\nchanges: answers whose (assignment, posture) differs from the one before; kept: answers that kept the '
          'last choice (SolveResult.coherence); max joint move: the largest joint difference from the first answer '
          '(rad or m); max step: the largest between consecutive answers; ms: medians of one run')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
