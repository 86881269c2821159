"""Benchmark: the ``~/solve`` service round trip across processes next to the solve time alone.

Run (from the repository, DDS kept on loopback in a domain of its own)::

    ROS_DOMAIN_ID=42 ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST .venv/bin/python -m grasp_ik_ros.bench.node_roundtrip
    .venv/bin/python -m grasp_ik_ros.bench.node_roundtrip --calls 200 --sets 10 --mode hybrid \
        --json bench_results/node.json

What is measured, on the same held-out contact sets (the demonstrator's when available, else
synthetic) and the same example bag (the shipped one, else a synthetic one):

* **solve alone**: ``GraspSolver.solve`` in this process (the time a caller pays without ROS);
* **round trip**: a client in this process publishes the contact set once, then calls
  ``~/solve`` (``std_srvs/Trigger``) of a ``grasp_ik_node`` process and waits for the response
  (``call_async`` + a ``spin_once`` loop); each call re-solves the latest set. The client does not
  subscribe to the node's outputs (a subscriber pays their deserialization on its side too);
* **node solve**: the solve time the node reports in the response, and the **overhead** = round
  trip - node solve (DDS both ways, the executor, the message conversions and the publishing of
  the JointState, assignment, markers and status).

The calls are spread evenly over the sets (``calls / sets`` per set). Median and 95th percentile
are printed in milliseconds.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import statistics
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from grasp_ik_ros.bags.solver import load_solver
from grasp_ik_ros.core.config import SearchMode, SolverParams
from grasp_ik_ros.robots.scara.model import RobotModel
from grasp_ik_ros.ros.client import GraspIKClient, NodeProcess, as_received
from grasp_ik_ros.ros.demo import examples_bag, held_out_queries

_TIME = re.compile(r'; ([0-9.]+) ms \(')


def percentile(values, q: float) -> float:
    """The q-th percentile (linear interpolation) of some values."""
    return float(np.percentile(np.asarray(values, dtype=float), q)) if len(values) else float('nan')


def summarize(values) -> dict:
    """Median, 95th percentile, min, max and count of some times (ms)."""
    return {'median': statistics.median(values) if values else float('nan'), 'p95': percentile(values, 95),
            'min': min(values) if values else float('nan'), 'max': max(values) if values else float('nan'),
            'count': len(values)}


def build_parser() -> argparse.ArgumentParser:
    """The benchmark's options."""
    parser = argparse.ArgumentParser(prog='python -m grasp_ik_ros.bench.node_roundtrip',
                                     description=__doc__.splitlines()[0])
    parser.add_argument('--calls', type=int, default=200, help='service calls in all (default 200)')
    parser.add_argument('--sets', type=int, default=10, help='distinct contact sets (default 10)')
    parser.add_argument('--mode', default=SolverParams().mode.value, choices=[m.value for m in SearchMode],
                        help='search mode')
    parser.add_argument('--seed', type=int, default=7, help='seed of the held-out contact sets')
    parser.add_argument('--json', type=Path, default=None, help='also write the numbers to this JSON file')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark.

    Args:
        argv: arguments without the program name.

    Returns:
        0 on success, 1 when the node could not be benchmarked.
    """
    args = build_parser().parse_args(argv)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    robot = RobotModel.from_urdf()
    workdir = Path(tempfile.mkdtemp(prefix='grasp_ik_bench_node_'))
    node = client = None
    try:
        bag, bag_text = examples_bag(workdir, robot)
        queries, query_text = held_out_queries(robot, args.sets, args.seed)
        per_set = max(1, args.calls // max(1, len(queries)))
        print(f'examples: {bag_text} ({bag}); contact sets: {len(queries)}, {query_text}')
        print(f'{per_set} calls per set, mode {args.mode}; ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "0")}')

        solver, _ = load_solver(bag, robot, SolverParams(mode=args.mode))
        node = NodeProcess({'examples': str(bag), 'search_mode': args.mode}, workdir, name='bench_node').start()
        # a caller that only calls the service (no subscriptions to the node's outputs)
        client = GraspIKClient(client_name='grasp_ik_bench_client', subscribe_outputs=False)
        if not client.wait_ready(40.0, process=node):
            print(f'the node did not become ready:\n{node.log()[-3000:]}', file=sys.stderr)
            return 1
        alone, rtt, node_ms, failures = [], [], [], 0
        for _, contacts in queries:
            answer = client.solve_contacts(contacts)  # publish once, make sure the node has this set
            if answer['response'] is None:
                print('no answer from ~/solve', file=sys.stderr)
                return 1
            seen = as_received(contacts, answer['stamp'], robot, contacts.contour)  # exactly as the node solves it
            for _ in range(per_set):
                t0 = time.perf_counter()
                solver.solve(seen)
                alone.append((time.perf_counter() - t0) * 1e3)
            for _ in range(per_set):
                t0 = time.perf_counter()
                response = client.solve()
                rtt.append((time.perf_counter() - t0) * 1e3)
                if response is None:
                    print('a ~/solve call timed out', file=sys.stderr)
                    return 1
                failures += not response.success
                match = _TIME.search(response.message)
                if match:
                    node_ms.append(float(match.group(1)))
        overhead = [r - s for r, s in zip(rtt, node_ms)] if len(node_ms) == len(rtt) else []
        rows = {'solve alone (in-process GraspSolver.solve)': summarize(alone),
                '~/solve round trip (across processes)': summarize(rtt),
                '  node-reported solve time': summarize(node_ms),
                '  overhead = round trip - node solve': summarize(overhead)}
        print(f'\n{"":46s} {"median":>8s} {"p95":>8s} {"min":>8s} {"max":>8s}   (ms, {len(rtt)} calls; '
              f'{failures} unsolved)')
        for name, s in rows.items():
            print(f'{name:46s} {s["median"]:8.2f} {s["p95"]:8.2f} {s["min"]:8.2f} {s["max"]:8.2f}')
        if args.json is not None:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps({'mode': args.mode, 'calls': len(rtt), 'sets': len(queries),
                                             'examples': bag_text, 'queries': query_text, 'unsolved': failures,
                                             'rows': rows}, indent=2) + '\n')
            print(f'\nwritten to {args.json}')
        return 0
    finally:
        if client is not None:
            client.close()
        if node is not None:
            code = node.stop(signal.SIGINT)
            if code != 0:
                print(f'the node exited with status {code}:\n{node.log()[-2000:]}', file=sys.stderr)
        shutil.rmtree(workdir, ignore_errors=True)


if __name__ == '__main__':
    sys.exit(main())
