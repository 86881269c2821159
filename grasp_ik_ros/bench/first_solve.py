"""The first solve of a process against the warm ones (issue 24: the first solve within 1.5x of the warm median).

``python -m grasp_ik_ros.bench.first_solve [--robots scara panda] [--processes 5] [--sets 20]`` starts, per
robot, ``--processes`` fresh Python processes. Each loads the solver as a library user does
(:func:`~grasp_ik_ros.bags.solver.load_solver`, the shipped examples, which warms the solver up by default),
solves one random reachable contact set first (:func:`~grasp_ik_ros.sim.random_grasps.random_grasp`, process
p's first set is set p), then every one of the ``--sets`` sets in turn. Printed per robot: the load time, the
first solve, the same set's warm solve in the same process, their ratio (median and worst over the processes),
and the warm median over the sets. Coherence is off (``coherence_tolerance: 0``) so that no solve is a stream's
warm start; times are this process's CPU time (a shared machine's load inflates them less than the wall
clock's), medians of one run.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

__all__ = ['main', 'measure']

#: Robots measured by default (the issue's target names the SCARA and the Panda).
DEFAULT_ROBOTS = ('scara', 'panda')
#: Seed of the random contact sets.
SEED = 24
#: The target: the first solve within this factor of the same set's warm solve.
TARGET = 1.5


def measure(name: str, first: int, sets: int) -> dict:
    """In this process: load the solver, solve set ``first`` first, then every set; the times (ms, CPU)."""
    from grasp_ik_ros.sim.random_grasps import random_grasp

    t0 = time.process_time()
    from grasp_ik_ros.bags.solver import load_solver
    from grasp_ik_ros.core.config import SolverParams

    robot = None
    if name != 'scara':
        from grasp_ik_ros.robots.urdf.examples import example_robot

        robot = example_robot(name)
    solver, _report = load_solver(robot=robot, params=SolverParams().replaced(coherence_tolerance=0.0))
    load_ms = 1e3 * (time.process_time() - t0)
    rng = np.random.default_rng(SEED)
    batch = [random_grasp(solver.robot, rng)[1] for _ in range(sets)]

    def timed(contacts) -> tuple[float, bool]:
        c0 = time.process_time()
        result = solver.solve(contacts)
        return 1e3 * (time.process_time() - c0), bool(result.success)

    first_ms, first_ok = timed(batch[first])
    warm = [timed(c) for c in batch]
    return {'robot': name, 'load_ms': load_ms, 'first': first, 'first_ms': first_ms, 'first_ok': first_ok,
            'warm_ms': [t for t, _ok in warm], 'solved': sum(ok for _t, ok in warm)}


def run(name: str, processes: int, sets: int) -> list[dict]:
    """``processes`` fresh processes' :func:`measure` of one robot."""
    out = []
    for p in range(processes):
        code = (f'import json; from grasp_ik_ros.bench.first_solve import measure; '
                f'print(json.dumps(measure({name!r}, {p % sets}, {sets})))')
        done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, check=False,
                              timeout=1800)
        if done.returncode != 0:
            raise RuntimeError(f'{name}: process {p} failed:\n{done.stderr[-2000:]}')
        out.append(json.loads(done.stdout.strip().splitlines()[-1]))
    return out


def print_table(rows: dict[str, list[dict]]) -> None:
    """One line per robot (see the module docstring)."""
    print(f'first solve of a fresh process (load_solver, shipped examples) against the same set solved warm; '
          f'CPU ms, medians over the processes; target: within {TARGET}x')
    print(f'{"robot":<12}{"processes":>10}{"load ms":>10}{"first ms":>10}{"same warm":>10}{"ratio":>8}'
          f'{"worst":>8}{"warm median":>13}{"solved":>9}')
    for name, runs in rows.items():
        ratios = [r['first_ms'] / max(r['warm_ms'][r['first']], 1e-9) for r in runs]
        warm = [t for r in runs for t in r['warm_ms']]
        solved = sum(r['solved'] for r in runs)
        total = sum(len(r['warm_ms']) for r in runs)
        print(f'{name:<12}{len(runs):>10}{np.median([r["load_ms"] for r in runs]):>10.0f}'
              f'{np.median([r["first_ms"] for r in runs]):>10.1f}'
              f'{np.median([r["warm_ms"][r["first"]] for r in runs]):>10.1f}{np.median(ratios):>7.2f}x'
              f'{max(ratios):>7.2f}x{np.median(warm):>13.1f}{f"{solved}/{total}":>9}')
    print('ratio: the first solve of a process / its warm solve of the same set (the median and the worst process); '
          'warm median: every warm solve of every process')


def main(argv=None) -> int:
    """Command line (module docstring)."""
    parser = argparse.ArgumentParser(prog='python -m grasp_ik_ros.bench.first_solve',
                                     description=__doc__.split('\n\n')[0])
    parser.add_argument('--robots', nargs='+', default=list(DEFAULT_ROBOTS), choices=['scara', 'panda', 'ur5_allegro'])
    parser.add_argument('--processes', type=int, default=5, help='fresh processes per robot (>= 1)')
    parser.add_argument('--sets', type=int, default=20, help='random contact sets each process solves (>= 1)')
    args = parser.parse_args(argv)
    if args.processes < 1 or args.sets < 1:
        parser.error('--processes and --sets must be >= 1')
    t0 = time.perf_counter()
    rows = {name: run(name, args.processes, args.sets) for name in args.robots}
    print_table(rows)
    print(f'({time.perf_counter() - t0:.0f} s; load average {os.getloadavg()[0]:.2f} at the end)')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
