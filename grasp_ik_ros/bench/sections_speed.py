"""Speed and scale sections: solve time per mode, database size, finger count, tree size, the node.

``timing``  solve time (median, p95) at R = 20, T = 5 per tree mode (the default first), next to
            the paper's 0.3 s.
``dbsize``  nearest-example search and solve time for 50 to 100 000 examples (the recorded
            examples' features tiled with a small jitter).
``fingers`` 3, 4 and 5 fingers (the URDF variants): n! assignments, time, nodes.
``tree``    lazy against full tree: nodes generated, and the full tree's growth with R.
``node``    the service round trip through a real node (``grasp_ik_ros.bench.node_roundtrip``).
"""

from __future__ import annotations

import importlib.util
import json
import math
import subprocess
import sys
import time

import numpy as np

from grasp_ik_ros.bench.context import BenchContext, urdf_variants
from grasp_ik_ros.bench.machine import percentile, speed_probe
from grasp_ik_ros.bench.methods import DEFAULT_MODE, PAPER_CHOICE, TREE_MODES
from grasp_ik_ros.bench.profiles import PAPER_SECONDS
from grasp_ik_ros.bench.scaling import tiled_database
from grasp_ik_ros.core.config import DEFAULT_FRICTION
from grasp_ik_ros.core.database import ExampleDatabase
from grasp_ik_ros.core.solver import GraspSolver
from grasp_ik_ros.core.tree import IKTree
from grasp_ik_ros.evaluation.imitation import SyntheticSource, data_source, evaluate
from grasp_ik_ros.robots.scara.model import RobotModel

#: The lazy modes whose nodes and times the fingers and tree sections count.
LAZY_MODES = tuple(m for m in TREE_MODES if m != 'full')


def section_timing(bench: BenchContext) -> dict:
    """Solve time per mode at R = 20, T = 5 on the default examples (the modes section's solves).

    The time of a query is the solver's own ``stats['time_ms']``: features, the T nearest
    examples, the tree and its search, and the FK check of the answer (everything
    :meth:`GraspSolver.solve` does), the median of its solves over the passes of
    :meth:`~grasp_ik_ros.bench.context.BenchContext.mode_evaluations`. One warm-up solve per mode comes first.
    """
    probe = [speed_probe()]
    evs = bench.mode_evaluations()
    probe.append(speed_probe())
    out = {'R': bench.params.resolution, 'speed_probe_ms': probe, 'T': bench.params.examples_count,
           'examples': len(bench.db),
           'queries': len(evs[DEFAULT_MODE].records), 'solves_per_query': 1 + int(bench.cfg.get('timing_rounds') or 0),
           'modes': {}}
    for mode in TREE_MODES:
        results = evs[mode].results
        times = [r.stats['time_ms'] for r in results]
        med = float(np.median(times))
        out['modes'][mode] = {
            'time_ms_median': med, 'time_ms_p95': percentile(times, 95), 'time_ms_max': float(np.max(times)),
            'features_ms_median': percentile([r.stats.get('features_ms') for r in results], 50),
            'search_ms_median': percentile([r.stats.get('search_ms') for r in results], 50),
            'nodes_median': percentile([r.stats.get('nodes') for r in results], 50),
            'paper_over_ours': PAPER_SECONDS * 1e3 / med if med > 0 else None, 'times_ms': times,
        }
    return out


def section_dbsize(bench: BenchContext) -> dict:
    """Nearest-example search and default-mode solve time against the database size."""
    pool = bench.pool(max(min(bench.cfg['examples'][-1], 1000), 50))
    base = ExampleDatabase(pool, joint_names=bench.robot.joint_names)
    rng = np.random.default_rng(3)
    queries = bench.queries[: bench.cfg['db_queries']]
    rows = []
    for size in bench.cfg['db_sizes']:
        t0 = time.perf_counter()
        if size <= len(pool):
            db = ExampleDatabase(pool[:size], joint_names=bench.robot.joint_names)
            kind = 'recorded'
        else:
            db = tiled_database(base, size, rng)
            kind = f'{len(pool)} recorded, tiled with jitter 1e-4'
        build = time.perf_counter() - t0
        solver = GraspSolver(bench.robot, db, bench.params)
        t0 = time.perf_counter()
        solver.prepare()  # the preference model, fitted when the examples are loaded (as the node does)
        prepare = time.perf_counter() - t0
        near, solve = [], []
        for q in queries:
            t1 = time.perf_counter()
            db.nearest(q.contacts, 5)
            near.append((time.perf_counter() - t1) * 1e3)
            t1 = time.perf_counter()
            solver.solve(q.contacts)
            solve.append((time.perf_counter() - t1) * 1e3)
        rows.append({'examples': size, 'kind': kind, 'build_s': build, 'prepare_s': prepare,
                     'nearest_ms_median': percentile(near, 50), 'nearest_ms_p95': percentile(near, 95),
                     'solve_ms_median': percentile(solve, 50), 'solve_ms_p95': percentile(solve, 95)})
        bench.log(f'  N={size}: nearest {rows[-1]["nearest_ms_median"]:.2f} ms, '
                  f'solve {rows[-1]["solve_ms_median"]:.1f} ms')
    return {'queries': len(queries), 'T': 5, 'mode': bench.params.mode.value, 'rows': rows}


def section_fingers(bench: BenchContext) -> dict:
    """3 to 5 fingers (each URDF variant): n! assignments, time and nodes per lazy mode.

    The quick profile uses synthetic grasps (random configurations of each variant); the full
    one the demonstrator's (cached), which takes a few seconds per grasp on the 4- and 5-finger
    hands, whose extra fingers make most placements infeasible.
    """
    variants = urdf_variants()
    rows, notes, kinds = [], [], set()
    for n in (3, 4, 5):
        if n not in variants:
            notes.append(f'no {n}-finger variant (urdf/*_{n}f.urdf): skipped')
            continue
        robot = RobotModel.from_urdf(variants[n])
        choice = 'synthetic' if bench.source_choice == 'synthetic' else bench.cfg['finger_source']
        src = data_source(robot, bench.out, choice)
        try:
            examples = src.examples(bench.cfg['finger_examples'], seed=0)
            queries = src.queries(bench.cfg['finger_queries'], seed=1000)
        except Exception as exc:  # noqa: BLE001 - e.g. the demonstrator cannot grasp with this hand
            notes.append(f'{n} fingers: the {src.name} source failed ({type(exc).__name__}: {exc}); '
                         'synthetic grasps instead')
            src = SyntheticSource(robot)
            examples = src.examples(bench.cfg['finger_examples'], seed=0)
            queries = src.queries(bench.cfg['finger_queries'], seed=1000)
        kinds.add(src.name)
        db = ExampleDatabase(examples, joint_names=robot.joint_names)
        row = {'fingers': robot.n_fingers, 'urdf': variants[n].name, 'assignments': math.factorial(robot.n_fingers),
               'queries': len(queries), 'data': src.name}
        for mode in LAZY_MODES:
            ev = evaluate(robot, GraspSolver(robot, db, bench.params.replaced(mode=mode)).solve, queries, mode,
                          keep_results=True)
            row[mode] = {**ev.summary,
                         'nodes_median': percentile([r.stats.get('nodes') for r in ev.results], 50),
                         'feasible_assignments_median': percentile(
                             [r.stats.get('feasible_assignments') for r in ev.results], 50)}
        ik = robot.partial_ik(DEFAULT_FRICTION)
        t_full, n_full = [], []
        for q in queries[: max(3, len(queries) // 2)]:
            t0 = time.perf_counter()
            st = IKTree(ik, q.contacts, 20).build_full()
            t_full.append((time.perf_counter() - t0) * 1e3)
            n_full.append(st.nodes)
        row['full_tree'] = {'build_ms_median': percentile(t_full, 50), 'nodes_median': percentile(n_full, 50)}
        rows.append(row)
        bench.log(f'  n={robot.n_fingers}: {DEFAULT_MODE} {row[DEFAULT_MODE]["time_ms_median"]:.1f} ms')
    return {'rows': rows, 'notes': notes, 'data': ', '.join(sorted(kinds)), 'modes': list(LAZY_MODES),
            'examples': bench.cfg['finger_examples']}


def section_tree(bench: BenchContext) -> dict:
    """Nodes generated by the lazy searches against the full tree, and the full tree against R."""
    queries = bench.queries[: bench.cfg['tree_queries']]
    ik = bench.solver.ik
    per_r = []
    for r in bench.cfg['tree_R']:
        nodes, leaves, build, lazy = [], [], [], {m: [] for m in LAZY_MODES}
        for q in queries:
            t0 = time.perf_counter()
            st = IKTree(ik, q.contacts, r).build_full()
            build.append((time.perf_counter() - t0) * 1e3)
            nodes.append(st.nodes)
            leaves.append(st.leaves)
            for m in lazy:
                lazy[m].append(bench.solver_with(mode=m, resolution=r).solve(q.contacts).stats.get('nodes', 0))
        full_nodes = percentile(nodes, 50)
        per_r.append({'R': r, 'full_nodes_median': full_nodes, 'full_leaves_median': percentile(leaves, 50),
                      'full_build_ms_median': percentile(build, 50),
                      **{f'{m}_nodes_median': percentile(v, 50) for m, v in lazy.items()},
                      'default_over_full_nodes': (percentile(lazy[DEFAULT_MODE], 50) / full_nodes
                                                  if full_nodes else None)})
    levels = {}
    for m, ev in bench.mode_evaluations().items():
        arr = np.array([r.stats['nodes_per_level'] for r in ev.results if r.stats.get('nodes_per_level')])
        if arr.size:
            levels[m] = np.median(arr, axis=0).tolist()
    names = next((r.stats['level_names'] for r in bench.mode_evaluations()[DEFAULT_MODE].results
                  if r.stats.get('level_names')), [])
    return {'queries': len(queries), 'modes': list(LAZY_MODES), 'by_R': per_r, 'nodes_per_level_median': levels,
            'level_names': names}


def _round_trip(bench: BenchContext, mode: str) -> tuple[list[str], subprocess.CompletedProcess]:
    path = bench.out / 'node.json'
    path.unlink(missing_ok=True)
    cmd = [sys.executable, '-m', 'grasp_ik_ros.bench.node_roundtrip', '--calls', str(bench.cfg['node_requests']),
           '--sets', str(min(10, bench.cfg['node_requests'])), '--mode', mode, '--json', str(path)]
    return cmd, subprocess.run(cmd, capture_output=True, text=True, timeout=300)


def section_node(bench: BenchContext) -> dict:
    """The service round trip through a real node (grasp_ik_ros.bench.node_roundtrip as a subprocess).

    It runs the default mode when the round-trip tool accepts it, else the paper's choice (said).
    """
    if importlib.util.find_spec('grasp_ik_ros.bench.node_roundtrip') is None:
        return {'skipped': 'grasp_ik_ros.bench.node_roundtrip is not there'}
    path = bench.out / 'node.json'
    try:
        cmd, proc = _round_trip(bench, DEFAULT_MODE)
        refused = None
        if proc.returncode == 2 and 'invalid choice' in proc.stderr:
            refused = f'the round-trip tool does not offer mode {DEFAULT_MODE!r}: measured with {PAPER_CHOICE!r}'
            cmd, proc = _round_trip(bench, PAPER_CHOICE)
    except subprocess.TimeoutExpired as exc:
        return {'skipped': f'{" ".join(exc.cmd)} timed out after 300 s'}
    res = {'command': ' '.join(cmd[1:]), 'returncode': proc.returncode, 'stderr_tail': proc.stderr[-2000:]}
    if refused:
        res['note'] = refused
    if path.is_file():
        res['result'] = json.loads(path.read_text())
    else:
        try:
            res['result'] = json.loads(proc.stdout)
        except ValueError:
            res['stdout_tail'] = proc.stdout[-2000:]
    if proc.returncode != 0 and 'result' not in res:
        res['skipped'] = f'the node round trip failed (exit {proc.returncode})'
    return res
