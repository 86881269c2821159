"""How fast the preference model learns and answers.

The targets (issue 22): a refit after a record at 500 examples <= 50 ms, or incremental; a prediction
<= 0.2 ms.

``python -m grasp_ik_ros.bench.preference_speed [--robots scara panda] [--sizes 50 100 200 500]`` prints,
per robot, for databases of each size (the shipped examples repeated, each copy moved 1 cm so no two
coincide): the full fit (every choice made by leave-one-out), the extension by one recorded example
(the node's record path: the choices kept; median over 50 records), and one prediction (20 queries, the
query's features prepared beforehand as a solve has them, predicted in 50 passes: the median pass's time a
query, by the wall clock and by this process's CPU time, which the machine's other work disturbs less).
Medians of one run.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from grasp_ik_ros.bags.solver import load_solver
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.database import ExampleDatabase
from grasp_ik_ros.core.preferences import PreferenceModel
from grasp_ik_ros.robots.urdf.examples import example_robot

__all__ = ['main', 'measure']

#: Passes over the queries a prediction's time is the median of.
PREDICT_PASSES = 50


def _moved(example, k: int):
    """The example with its contacts moved by k cm along x (a distinct example of the same grasp)."""
    c = example.contacts
    shift = np.zeros(c.points.shape[1])
    shift[0] = 0.01 * k
    contacts = ContactSet(c.points + shift, c.normals, c.contour + shift[:2] if c.contour is not None else None,
                          c.com + shift if c.com is not None else None, c.frame_id, c.stamp, c.meta,
                          c.shape)  # (the shape's form and size do not change with a shift)
    source = dataclasses.replace(example.source, id=f'{example.source.id}+{k}')
    return dataclasses.replace(example, contacts=contacts, source=source)


def _pool(examples, count: int) -> list:
    return [_moved(examples[i % len(examples)], i // len(examples)) for i in range(count)]


def _median_ms(fn, repeat: int, clock=time.perf_counter) -> float:
    times = []
    for _ in range(repeat):
        t0 = clock()
        fn()
        times.append((clock() - t0) * 1e3)
    return float(np.median(times))


def measure(name: str, sizes) -> list[dict]:
    """Per size: ``{'examples', 'fit_ms', 'extend_ms', 'extend_max_ms', 'predict_ms', 'predict_cpu_ms', 'choices'}``."""
    robot = None if name == 'scara' else example_robot(name)
    solver, report = load_solver(robot=robot)
    robot = solver.robot
    base = list(report.examples)
    rows = []
    for size in sizes:
        pool = _pool(base, size + 50)
        db = ExampleDatabase(pool[:size], joint_names=robot.joint_names)
        t0 = time.perf_counter()
        model = PreferenceModel.fit(robot, db)
        fit_ms = (time.perf_counter() - t0) * 1e3
        from grasp_ik_ros.ros.teaching import extended  # the node's record path (no ROS import)

        ext = []
        grown = db
        current = model
        for example in pool[size:size + 50]:
            grown = extended(grown, example, robot.joint_names)
            t0 = time.perf_counter()
            current = PreferenceModel.fit(robot, grown, previous=current)
            ext.append((time.perf_counter() - t0) * 1e3)
        queries = [db.prepare(ex.contacts) for ex in base[:20]]
        for q in queries:
            model.predict(q)  # (warm)

        def passes(m=model, qs=queries):
            return [m.predict(q) for q in qs]

        predict_ms = _median_ms(passes, PREDICT_PASSES) / len(queries)
        predict_cpu_ms = _median_ms(passes, PREDICT_PASSES, time.process_time) / len(queries)
        rows.append({'examples': size, 'fit_ms': fit_ms, 'extend_ms': float(np.median(ext)),
                     'extend_max_ms': float(np.max(ext)), 'predict_ms': predict_ms, 'predict_cpu_ms': predict_cpu_ms,
                     'choices': {k: model.report[k] for k in ('class', 'posture', 'assignment')}})
    return rows


def main(argv=None) -> int:
    """Print the table."""
    ap = argparse.ArgumentParser(prog='python -m grasp_ik_ros.bench.preference_speed',
                                 description=__doc__.split('\n\n')[0])
    ap.add_argument('--robots', nargs='+', default=['scara', 'panda'], choices=['scara', 'panda', 'ur5_allegro'])
    ap.add_argument('--sizes', nargs='+', type=int, default=[50, 100, 200, 500])
    args = ap.parse_args(argv)
    print('preference model speed (medians of one run; ms)')
    print(f'{"robot":12s} {"examples":>8s} {"full fit":>9s} {"extend (median, max)":>22s} {"predict":>8s} '
          f'{"(cpu)":>7s}')
    for name in args.robots:
        for row in measure(name, args.sizes):
            print(f'{name:12s} {row["examples"]:8d} {row["fit_ms"]:9.1f} {row["extend_ms"]:12.2f} '
                  f'{row["extend_max_ms"]:9.1f} {row["predict_ms"]:8.3f} {row["predict_cpu_ms"]:7.3f}', flush=True)
    print('full fit: every choice made again by leave-one-out (at loading, and after 25 % growth); extend: one '
          'recorded example added, the choices kept (the max is a re-choice when the growth passes 25 %)')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
