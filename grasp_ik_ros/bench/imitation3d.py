"""Imitation on the 3-D robots (issue 13): the shipped examples, held-out objects, the planar table's columns.

``python -m grasp_ik_ros.bench.imitation3d [--robots panda ur5_allegro] [--queries N]`` prints, per
robot, for held-out objects the shipped bag never saw (:meth:`Demonstrator3D.held_out_queries`,
the demonstrator's own grasp the truth, contacts shuffled): success (over the queries), assignment
match, posture match (:meth:`Robot.posture`; the UR5's 8 sign patterns, the Panda's redundancy
side ``panda_joint3+/-``), *arm posture* match (the demonstrator's label: the same classes on both
robots since the Panda's hand description names ``panda_joint3``), median joint distance (RMS of
span-normalized differences) and the median and p95 time, for the default search ``imitate``, the
paper's ``hybrid``, ``full``, the DLS baseline seeded from the nearest example (plus random seeds)
and the nearest copy. The demonstrator's own consistency on the shipped examples
(:func:`~grasp_ik_ros.sim.demonstrator3d.self_consistency`) is printed as the ceiling, and beside its
contact-order assignment share (which turns with where an object lies, so it is no ceiling of the
assignment match) the share of its assignments that its class's other examples predict, seen from
the robot (:func:`~grasp_ik_ros.evaluation.habits.side_consistency`): the ceiling of the assignment match.
The share of the held-out answers in which the demonstrator took its class's preferred arm posture
is printed too (an imitator of the class habit matches the others' postures only by chance), and
the same consistency measures on the demonstrator's grasps of the held-out objects (a second, larger
sample of the same demonstrator).

Beside each method's rates (over its successes, as in the planar table) the matches over *all*
queries (an unsolved query is a miss) and, against ``imitate``, the paired counts: on how many
queries the method matches the demonstrator where ``imitate`` does not (``+``), and the other way
round (``-``). The Panda's default is 90 held-out queries: at 30 one query is 3.3 points and the
methods that reach what the examples can predict tie by construction (the first 30 of the 90 are
the same 30 queries as with ``--queries 30``). After the tables, a blind check on seeds used for
nothing else (:data:`CHECK_SEEDS`): imitate against the nearest copy, matches over all queries.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from grasp_ik_ros.bags.solver import load_solver
from grasp_ik_ros.core.config import SolverParams
from grasp_ik_ros.core.database import ExampleDatabase
from grasp_ik_ros.core.solver import GraspSolver
from grasp_ik_ros.evaluation.baselines import JacobianBaseline, NearestCopyBaseline
from grasp_ik_ros.evaluation.habits import side_consistency
from grasp_ik_ros.evaluation.imitation import evaluate, make_query
from grasp_ik_ros.robots.urdf.examples import example_robot
from grasp_ik_ros.sim.demonstrator3d import Demonstrator3D, self_consistency

ROBOTS = ('panda', 'ur5_allegro')
#: Held-out queries per robot by default (one UR5 + Allegro query costs ~1.7 s over the methods).
DEFAULT_QUERIES = {'panda': 90, 'ur5_allegro': 24}
#: Seeds of the blind check (:func:`check`), used for nothing else: seed 1 is the table's, 2 and 4 checked the
#: changes of the round that added this, 8, 9 and 10 those of the round after (the habit deciding alone), 3, 7 and
#: 11 are the tuning seeds.
CHECK_SEEDS = (5, 6)
#: Random seeds of the DLS baseline besides the nearest example's joints.
DLS_SEEDS = 4


#: Robots whose IK tree is too deep to enumerate (the full search, the nearest copy's tree fallback): 22 joints.
DEEP_TREE_JOINTS = 12


def methods(robot, db: ExampleDatabase, params: SolverParams) -> dict:
    """``name -> solve(contacts)`` of the compared methods.

    On a robot with more than :data:`DEEP_TREE_JOINTS` joints (the UR5 + Allegro) the methods that
    enumerate every leaf of the tree (``full``; the nearest copy's fallback) would take hours per
    query: ``full`` is left out and the nearest copy is DLS from the nearest example's joints and
    assignment alone (``nearest_copy_dls``, no tree fallback).
    """
    deep = len(robot.joints) > DEEP_TREE_JOINTS
    out = {'imitate': GraspSolver(robot, db, params.replaced(mode='imitate')).solve,
           'hybrid': GraspSolver(robot, db, params.replaced(mode='hybrid')).solve}
    if not deep:
        out['full'] = GraspSolver(robot, db, params.replaced(mode='full')).solve
    out[f'dls_example+random{DLS_SEEDS}'] = JacobianBaseline(robot, db, seeds=DLS_SEEDS, use_example=True,
                                                             pick='closest', friction=robot.friction).solve
    if deep:
        out['nearest_copy_dls'] = JacobianBaseline(robot, db, seeds=0, use_example=True, pick='closest',
                                                   friction=robot.friction).solve
    else:
        out['nearest_copy'] = NearestCopyBaseline(robot, db, friction=robot.friction).solve
    return out


def run(name: str, count: int, seed: int = 1, names=None) -> dict:
    """The table of one robot: ``{'robot', 'examples', 'queries', 'consistency', 'rows': {method: summary}}``."""
    robot = example_robot(name)
    solver, report = load_solver(robot=robot)
    examples = report.examples
    db = ExampleDatabase(examples, joint_names=robot.joint_names)
    demo = Demonstrator3D(robot, seed=0)
    held = demo.held_out_queries(count, seed=seed)
    queries = [make_query(robot, h.contacts, h.example, h.object, robot.friction) for h in held]
    rows = {}
    params = solver.params
    for method, solve in methods(robot, db, params).items():
        if names and method not in names:
            continue
        t0 = time.perf_counter()
        cpu: list[float] = []
        ev = evaluate(robot, _cpu_timed(solve, cpu), queries, method, robot.friction, keep_results=True)
        arm = [demo.arm_posture(res.positions) == demo.arm_posture(qr.q)
               for res, qr, rec in zip(ev.results, queries, ev.records) if rec['success']]
        rows[method] = dict(ev.summary, arm_posture_match=float(np.mean(arm)) if arm else None,
                            wall_s=time.perf_counter() - t0, cpu_ms_median=float(np.median(cpu)) if cpu else None,
                            assignment_all=_matches(ev.records, 'assignment_match'),
                            posture_all=_matches(ev.records, 'posture_match'))
    _paired(rows)
    return {'robot': name, 'examples': len(examples), 'queries': len(queries),
            'exists': sum(q.exists for q in queries), 'consistency': self_consistency(examples),
            'side_consistency': side_consistency(examples),
            'held_out_consistency': self_consistency([h.example for h in held]),
            'held_out_side_consistency': side_consistency([h.example for h in held]),
            'held_out_preferred': float(np.mean([bool(h.example.extra.get('preferred_posture')) for h in held])),
            'held_out_examples': [h.example for h in held], 'rows': rows}


def _cpu_timed(solve, out: list):
    """``solve`` that appends each call's CPU time (ms, this thread's) to ``out``.

    Its median is inflated less than the wall time's by the load of a shared machine.
    """

    def call(contacts):
        t0 = time.thread_time()
        result = solve(contacts)
        out.append((time.thread_time() - t0) * 1e3)
        return result

    return call


def _matches(records, key: str) -> list[bool]:
    """Per query: solved and matching the demonstrator on ``key`` (an unsolved query is a miss)."""
    return [bool(r['success'] and r[key]) for r in records]


def _paired(rows: dict) -> None:
    """Each method's paired counts against ``imitate``: ``{'assignment': (+, -), 'posture': (+, -)}``."""
    ref = rows.get('imitate')
    for row in rows.values():
        row['paired'] = {}
        if ref is None or row is ref:
            continue
        for name, key in (('assignment', 'assignment_all'), ('posture', 'posture_all')):
            mine, theirs = np.array(row[key]), np.array(ref[key])
            row['paired'][name] = (int(np.sum(mine & ~theirs)), int(np.sum(theirs & ~mine)))


def _share(values: list[bool]) -> str:
    return f'{sum(values)}/{len(values)}'


def _pct(value) -> str:
    return '-' if value is None else f'{100 * value:.0f} %'


def print_table(result: dict) -> None:
    """The table of one robot."""
    c = result['consistency']
    print(f'\n{result["robot"]}: {result["examples"]} shipped examples, {result["queries"]} held-out queries '
          f'({result["exists"]} with a valid demonstrated answer); the demonstrator itself, per class: arm posture '
          f'{_pct(c["posture"])}, grasp type {_pct(c["grasp_type"])}, contact-order assignment '
          f'{_pct(c["assignment"])}, assignment seen from the robot {_pct(result["side_consistency"]["assignment"])}; '
          f'(mean habit {_pct(result["side_consistency"]["assignment_mean"])}, soft signs '
          f'{_pct(result["side_consistency"]["assignment_sign"])}, one axis\'s '
          f'{_pct(result["side_consistency"]["assignment_axis"])}); on the held-out objects it took its preferred arm '
          f'posture {_pct(result["held_out_preferred"])}, and measured the same way on its grasps of them: arm posture '
          f'{_pct(result["held_out_consistency"]["posture"])}, assignment seen from the robot '
          f'{_pct(result["held_out_side_consistency"]["assignment"])}')
    head = f'{"method":<22}{"success":>9}{"assign":>8}{"posture":>9}{"arm post.":>10}{"joint d.":>9}' \
           f'{"median ms":>11}{"p95 ms":>9}{"cpu ms":>8}{"assign/all":>12}{"posture/all":>13}{"vs imitate":>18}'
    print(head)
    for method, s in result['rows'].items():
        jd = '-' if s['joint_distance_median'] is None else f'{s["joint_distance_median"]:.3f}'
        med = '-' if s['time_ms_median'] is None else f'{s["time_ms_median"]:.0f}'
        p95 = '-' if s['time_ms_p95'] is None else f'{s["time_ms_p95"]:.0f}'
        cpu = '-' if s.get('cpu_ms_median') is None else f'{s["cpu_ms_median"]:.0f}'
        print(f'{method:<22}{_pct(s["success_rate"]):>9}{_pct(s["assignment_match"]):>8}'
              f'{_pct(s["posture_match"]):>9}{_pct(s["arm_posture_match"]):>10}{jd:>9}{med:>11}{p95:>9}{cpu:>8}'
              f'{_share(s["assignment_all"]):>12}{_share(s["posture_all"]):>13}{_vs(s["paired"]):>18}')
    print('median ms, p95 ms: wall times of a solve; cpu ms: the median CPU time of a solve (the load of a shared '
          'machine inflates it less)')
    print('assign/all, posture/all: matches over all the queries (unsolved = miss); vs imitate: a +b -c '
          'p +d -e = on b queries the method matches the assignment where imitate does not, on c the other '
          'way round; d, e the same for the posture')


def _vs(paired: dict) -> str:
    if not paired:
        return '-'
    (ap, am), (pp, pm) = paired['assignment'], paired['posture']
    return f'a +{ap} -{am} p +{pp} -{pm}'


def main(argv=None) -> int:
    """Command line (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--robots', nargs='+', default=list(ROBOTS), choices=ROBOTS)
    parser.add_argument('--queries', type=int, nargs='+',
                        help='held-out queries per robot, in --robots order (default: panda 90, ur5_allegro 24; '
                             'the first N of a larger count are the N queries of the smaller)')
    parser.add_argument('--seed', type=int, default=1, help='seed of the held-out objects')
    parser.add_argument('--methods', nargs='+', help='only these methods')
    parser.add_argument('--check-seeds', type=int, nargs='*', default=list(CHECK_SEEDS),
                        help='seeds of a blind check after the tables: imitate against the nearest copy only, '
                             f'the counts summed (default {" ".join(map(str, CHECK_SEEDS))}; none to skip)')
    args = parser.parse_args(argv)
    print('imitation on the 3-D robots (held-out objects; shipped examples bags)')
    load = os.getloadavg()[0]
    counts = {}
    for i, name in enumerate(args.robots):
        counts[name] = DEFAULT_QUERIES[name] if not args.queries else args.queries[min(i, len(args.queries) - 1)]
        t0 = time.perf_counter()
        print_table(run(name, counts[name], args.seed, args.methods))
        print(f'({time.perf_counter() - t0:.0f} s)', flush=True)
    for name in args.robots if args.check_seeds else ():
        t0 = time.perf_counter()
        print_check(name, check(name, counts[name], args.check_seeds), args.check_seeds)
        print(f'({time.perf_counter() - t0:.0f} s)', flush=True)
    print(f'load average (1 min, {os.cpu_count()} cores): {load:.2f} at the start, {os.getloadavg()[0]:.2f} at the end '
          '(the times are wall times: they grow with it)')
    return 0


def check(name: str, count: int, seeds) -> dict:
    """Imitate and the nearest copy over ``seeds``: ``{method: {'assignment', 'posture': hits, 'queries': n}}``.

    Also ``'(demonstrator: consistency)'``: the demonstrator's own consistency measured on its grasps of these
    queries' objects, all seeds pooled (:func:`self_consistency`'s arm posture, :func:`side_consistency`'s
    assignment, as counts of the queries): a larger sample of the ceiling than the shipped examples.
    """
    names = ('imitate', 'nearest_copy', 'nearest_copy_dls')
    out: dict = {}
    grasps: list = []
    for seed in seeds:
        result = run(name, count, seed, names)
        grasps.extend(result['held_out_examples'])
        demo = out.setdefault('(demonstrator: preferred posture)', {'assignment': 0, 'posture': 0, 'queries': 0})
        demo['posture'] += round(result['held_out_preferred'] * result['queries'])
        demo['assignment'] = None
        demo['queries'] += result['queries']
        for method, row in result['rows'].items():
            acc = out.setdefault(method, {'assignment': 0, 'posture': 0, 'queries': 0})
            acc['assignment'] += sum(row['assignment_all'])
            acc['posture'] += sum(row['posture_all'])
            acc['queries'] += len(row['assignment_all'])
    if grasps:
        side = side_consistency(grasps)['assignment']
        out['(demonstrator: consistency)'] = {
            'assignment': None if side is None else round(side * len(grasps)),
            'posture': round(self_consistency(grasps)['posture'] * len(grasps)), 'queries': len(grasps)}
    return out


def print_check(name: str, result: dict, seeds) -> None:
    """One line per method of the blind check."""
    print(f'\n{name}: blind check on seeds {", ".join(map(str, seeds))} (matches over all queries)')
    for method, r in result.items():
        assign = '' if r['assignment'] is None else f'assignment {r["assignment"]}/{r["queries"]}  '
        print(f'{method:<34} {assign}posture {r["posture"]}/{r["queries"]}')


if __name__ == '__main__':
    raise SystemExit(main())
