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
  trip - node solve (DDS both ways, the executor, the pairing and the message; the outputs and the
  status event are published after the answer, and only for subscribers). With ``--listener`` a
  second process subscribes to every output (JointState, assignment, markers, status), so the node
  builds and publishes them all: the overhead then includes their cost on the node's CPU. With
  ``--floor`` a bare ``Trigger`` server (one node, one executor, nothing else) runs the same solves
  in its callback: its overhead is what this machine's DDS, rclpy and wake-ups cost, the part of the
  node's overhead the node cannot remove.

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
import subprocess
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
    parser.add_argument('--listener', action='store_true',
                        help='a second process subscribes to every output of the node during the calls')
    parser.add_argument('--floor', action='store_true',
                        help='also measure a bare Trigger server whose callback runs the same solves')
    parser.add_argument('--listen', action='store_true', help=argparse.SUPPRESS)  # the listener's own process
    parser.add_argument('--bare-server', type=Path, default=None, help=argparse.SUPPRESS)  # the floor's process
    return parser


def bare_server(args: argparse.Namespace) -> int:
    """The floor's process: a bare Trigger service whose callback runs the same solves as the node's."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_srvs.srv import Trigger

    robot = RobotModel.from_urdf()
    solver, _ = load_solver(args.bare_server, robot, SolverParams(mode=args.mode))
    queries = [contacts for _, contacts in held_out_queries(robot, args.sets, args.seed)[0]]
    per_set = max(1, args.calls // max(1, len(queries)))
    calls = [0]

    def callback(request, response):
        contacts = queries[calls[0] // per_set % len(queries)]
        calls[0] += 1
        t0 = time.perf_counter()
        result = solver.solve(contacts)
        response.success, response.message = result.success, f'bare; {(time.perf_counter() - t0) * 1e3:.3f} ms ('
        return response

    rclpy.init()
    node = rclpy.create_node('grasp_ik_bench_bare')
    node.create_service(Trigger, '~/solve', callback)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except Exception:  # the signal shut the context down
        pass
    return 0


def floor(bag: Path, args: argparse.Namespace) -> list[float]:
    """Round trip minus solve time of a bare Trigger server solving the same sets in its callback (ms)."""
    server = subprocess.Popen([sys.executable, '-m', 'grasp_ik_ros.bench.node_roundtrip', '--bare-server', str(bag),
                               '--mode', args.mode, '--seed', str(args.seed), '--sets', str(args.sets),
                               '--calls', str(args.calls)])
    client = GraspIKClient(node_name='/grasp_ik_bench_bare', client_name='grasp_ik_bench_floor_client',
                           subscribe_outputs=False)
    try:
        if not client.spin_until(client.cli_solve.service_is_ready, 30.0):
            return []
        out = []
        for _ in range(args.calls):
            t0 = time.perf_counter()
            response = client.solve(timeout=5.0)
            if response is not None:
                out.append((time.perf_counter() - t0) * 1e3 - float(_TIME.search(response.message).group(1)))
        return out
    finally:
        client.close()
        server.terminate()
        server.wait(10)


def listen() -> int:
    """The listener's process: subscribe to every output of the node until terminated."""
    client = GraspIKClient(client_name=f'grasp_ik_bench_listener_{os.getpid()}')
    signal.signal(signal.SIGTERM, lambda *_: client.context.try_shutdown())
    try:
        while client.context.ok():
            client.spin_for(0.1)
    except Exception:  # the context shut down while spinning
        pass
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark.

    Args:
        argv: arguments without the program name.

    Returns:
        0 on success, 1 when the node could not be benchmarked.
    """
    args = build_parser().parse_args(argv)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if args.listen:
        return listen()
    if args.bare_server is not None:
        return bare_server(args)
    robot = RobotModel.from_urdf()
    workdir = Path(tempfile.mkdtemp(prefix='grasp_ik_bench_node_'))
    node = client = listener = None
    try:
        bag, bag_text = examples_bag(workdir, robot)
        queries, query_text = held_out_queries(robot, args.sets, args.seed)
        per_set = max(1, args.calls // max(1, len(queries)))
        print(f'examples: {bag_text} ({bag}); contact sets: {len(queries)}, {query_text}')
        print(f'{per_set} calls per set, mode {args.mode}; ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "0")}'
              f'{"; a listener subscribes to every output" if args.listener else ""}')

        solver, _ = load_solver(bag, robot, SolverParams(mode=args.mode))
        node = NodeProcess({'examples': str(bag), 'search_mode': args.mode}, workdir, name='bench_node').start()
        # a caller that only calls the service (no subscriptions to the node's outputs)
        client = GraspIKClient(client_name='grasp_ik_bench_client', subscribe_outputs=False)
        if not client.wait_ready(40.0, process=node):
            print(f'the node did not become ready:\n{node.log()[-3000:]}', file=sys.stderr)
            return 1
        if args.listener:
            listener = subprocess.Popen([sys.executable, '-m', 'grasp_ik_ros.bench.node_roundtrip', '--listen'])
            time.sleep(2.0)  # discovery: the node's outputs then have a subscriber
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
        if args.floor:
            rows['  floor: a bare server solving the same'] = summarize(floor(bag, args))
        print(f'\n{"":46s} {"median":>8s} {"p95":>8s} {"min":>8s} {"max":>8s}   (ms, {len(rtt)} calls; '
              f'{failures} unsolved)')
        for name, s in rows.items():
            print(f'{name:46s} {s["median"]:8.2f} {s["p95"]:8.2f} {s["min"]:8.2f} {s["max"]:8.2f}')
        if args.json is not None:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps({'mode': args.mode, 'calls': len(rtt), 'sets': len(queries),
                                             'listener': args.listener,
                                             'examples': bag_text, 'queries': query_text, 'unsolved': failures,
                                             'rows': rows}, indent=2) + '\n')
            print(f'\nwritten to {args.json}')
        return 0
    finally:
        if listener is not None:
            listener.terminate()
            listener.wait(10)
        close_all(client, node, workdir)


def close_all(client: GraspIKClient | None, node: NodeProcess | None, workdir: Path) -> None:
    """Close the client, stop the node with SIGINT (its log is printed unless it exits cleanly), remove ``workdir``."""
    if client is not None:
        client.close()
    if node is not None:
        code = node.stop(signal.SIGINT)
        if code != 0:
            print(f'the node exited with status {code}:\n{node.log()[-2000:]}', file=sys.stderr)
    shutil.rmtree(workdir, ignore_errors=True)


if __name__ == '__main__':
    sys.exit(main())
