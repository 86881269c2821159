"""Soak benchmark of ``grasp_ik_node``: many ``~/solve`` calls, then a flood of contact sets; prints numbers.

Run (from the repository, DDS kept on loopback in a domain of its own)::

    ROS_DOMAIN_ID=42 ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST .venv/bin/python -m grasp_ik_ros.bench.soak
    .venv/bin/python -m grasp_ik_ros.bench.soak --calls 10000 --flood 5000 --json bench_results/soak.json

1. **Calls**: a node process on the shipped bag (imitate mode); a client in this process publishes
   each of 10 held-out contact sets once and calls ``~/solve`` ``calls / 10`` times on it (a caller
   that only calls: it subscribes to no output). Printed: the round trip's p50/p99, the node's
   overhead (round trip minus the solve time the node reports) p50/p99, and the node's resident
   memory after a warm-up and at the end (the promise: growth < 5 %).
2. **Flood**: a second process publishes ``flood`` contact sets (one in ten malformed) at
   ``--flood-rate`` per second (0: as fast as DDS takes them) while the client keeps calling
   ``~/solve``. Printed: how fast the sets went out, how many the node received and refused (its
   ``~/status`` counters), and the calls answered during the flood with their p50/p99/max; every
   call must be answered.

The exit status is 0 when both promises hold, 1 otherwise (or when the node could not be run).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from pathlib import Path

import psutil

from grasp_ik_ros import messages
from grasp_ik_ros.bench.node_roundtrip import close_all, percentile
from grasp_ik_ros.robots.scara.model import RobotModel
from grasp_ik_ros.ros.client import GraspIKClient, NodeProcess
from grasp_ik_ros.ros.demo import examples_bag, held_out_queries, synthetic_queries

#: Largest memory growth (fraction of the resident size after the warm-up) the node promises.
RSS_GROWTH_LIMIT = 0.05
#: Calls before the memory baseline (caches, allocator arenas and DDS buffers settle).
WARM_UP_CALLS = 300


def build_parser() -> argparse.ArgumentParser:
    """The benchmark's options."""
    parser = argparse.ArgumentParser(prog='python -m grasp_ik_ros.bench.soak', description=__doc__.splitlines()[0])
    parser.add_argument('--calls', type=int, default=10_000, help='~/solve calls of the first part (default 10000)')
    parser.add_argument('--warm-up', type=int, default=WARM_UP_CALLS,
                        help=f'calls before the memory baseline (default {WARM_UP_CALLS})')
    parser.add_argument('--flood', type=int, default=5_000, help='contact sets of the flood (default 5000)')
    parser.add_argument('--seed', type=int, default=7, help='seed of the held-out contact sets')
    parser.add_argument('--json', type=Path, default=None, help='also write the numbers to this JSON file')
    parser.add_argument('--flood-rate', type=float, default=2000.0,
                        help='contact sets per second of the flood; 0: as fast as DDS takes them (default 2000)')
    parser.add_argument('--flooder', type=int, default=0, help=argparse.SUPPRESS)  # the flood's own process
    return parser


def _ms(values) -> str:
    return (f'p50 {percentile(values, 50):.2f} ms, p99 {percentile(values, 99):.2f} ms, '
            f'max {max(values) if len(values) else math.nan:.2f} ms')


def _solve_ms(message: str) -> float | None:
    """The solve time a ``~/solve`` message reports (ms)."""
    match = re.search(r'; ([0-9.]+) ms \(', message or '')
    return float(match.group(1)) if match else None


def _calls(client: GraspIKClient, queries: list, total: int, per_set: int, memory: psutil.Process, warm_up: int):
    """``total`` calls of ``~/solve``, ``per_set`` on each query in turn: (round trips, overheads, RSS samples).

    Raises:
        TimeoutError: a call was not answered.
    """
    rtt, overhead, rss = [], [], []
    turn = 0
    while len(rtt) < total:
        if client.solve_contacts(queries[turn % len(queries)])['response'] is None:
            raise TimeoutError('no answer from ~/solve')
        turn += 1
        for _ in range(min(per_set, total - len(rtt))):
            t0 = time.perf_counter()
            response = client.solve()
            took = (time.perf_counter() - t0) * 1e3
            if response is None:
                raise TimeoutError('a ~/solve call timed out')
            rtt.append(took)
            solved = _solve_ms(response.message)
            overhead.append(took - solved if solved is not None else math.nan)
            if len(rtt) == warm_up or len(rtt) % 1000 == 0 or len(rtt) == total:
                rss.append((len(rtt), memory.memory_info().rss))
    return rtt, overhead, rss


def flooder(count: int, seed: int, rate: float) -> int:
    """The flood's process: publish ``count`` contact sets (one in ten malformed), ``rate`` per second (0: at once).

    The publisher keeps every sample until the node has it (reliable, keep all): the node receives
    what it can take. Prints ``start`` when it begins and a JSON line when it is done.
    """
    from geometry_msgs.msg import PoseArray
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    queries = [contacts for _, contacts in synthetic_queries(RobotModel.from_urdf(), 10, seed)]
    client = GraspIKClient(client_name=f'grasp_ik_soak_flooder_{os.getpid()}', subscribe_outputs=False)
    try:
        publisher = client.node.create_publisher(PoseArray, '/contact_points', QoSProfile(
            depth=1, history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE))
        if not client.spin_until(lambda: publisher.get_subscription_count() > 0, 30.0):
            print(json.dumps({'error': 'the node never subscribed'}), flush=True)
            return 1
        msgs = []
        for i in range(count):
            msg = messages.contacts_to_pose_array(queries[i % len(queries)], client.next_stamp())
            if i % 10 == 4:
                msg.poses[0].position.x = math.nan
            msgs.append(msg)
        print('start', flush=True)
        t0 = time.perf_counter()
        for i, msg in enumerate(msgs):
            if rate > 0:
                time.sleep(max(0.0, t0 + i / rate - time.perf_counter()))
            publisher.publish(msg)
        took = time.perf_counter() - t0
        print(json.dumps({'sent': count, 'seconds': took}), flush=True)
        client.spin_for(0.3)  # the last samples still go out
        return 0
    finally:
        client.close()


def _counters(listener: GraspIKClient, timeout: float = 10.0) -> dict:
    """The node's latest ``~/status`` counters, as a subscriber of the status topic has them."""
    listener.spin_until(lambda: any('counters' in s for s in listener.statuses), timeout)
    listener.spin_for(0.2)
    return next((s['counters'] for s in reversed(listener.statuses) if 'counters' in s), {})


def _flood(client: GraspIKClient, contacts, args) -> dict:
    """The flood from a second process while ``client`` calls ``~/solve`` on ``contacts``; the numbers."""
    listener = GraspIKClient(client_name='grasp_ik_soak_status')  # the node's counters, from its status events
    try:
        before = _counters(listener)
        flood = subprocess.Popen([sys.executable, '-m', 'grasp_ik_ros.bench.soak', '--flooder', str(args.flood),
                                  '--seed', str(args.seed), '--flood-rate', str(args.flood_rate)],
                                 stdout=subprocess.PIPE, text=True)
        client.solve_contacts(contacts)
        lines: list[str] = []
        reader = threading.Thread(target=lambda: lines.extend(flood.stdout), daemon=True)
        reader.start()
        during, unanswered = [], 0
        while flood.poll() is None and len(lines) < 2:  # from the flooder's start to its end
            t0 = time.perf_counter()
            response = client.solve(timeout=5.0)
            if response is None:
                unanswered += 1
            elif lines:
                during.append((time.perf_counter() - t0) * 1e3)
        flood.wait(30)
        reader.join(5)
        report = json.loads(lines[-1]) if lines and lines[-1].startswith('{') else {}
        after = _counters(listener)
    finally:
        listener.close()
    sent, seconds = report.get('sent', 0), report.get('seconds')
    return {'sent': sent, 'sets_per_s': sent / seconds if seconds else math.nan,
            'received': after.get('received', 0) - before.get('received', 0),
            'refused': after.get('refused', 0) - before.get('refused', 0),
            'answered': len(during), 'unanswered': unanswered, 'during': during,
            'ok': unanswered == 0 and len(during) > 0}


def main(argv: Sequence[str] | None = None) -> int:
    """Run the soak benchmark.

    Args:
        argv: arguments without the program name.

    Returns:
        0 when the memory and flood promises hold, 1 otherwise.
    """
    args = build_parser().parse_args(argv)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if args.flooder:
        return flooder(args.flooder, args.seed, args.flood_rate)
    robot = RobotModel.from_urdf()
    workdir = Path(tempfile.mkdtemp(prefix='grasp_ik_soak_'))
    node = client = None
    try:
        bag, bag_text = examples_bag(workdir, robot)
        queries = [contacts for _, contacts in held_out_queries(robot, 10, args.seed)[0]]
        print(f'examples: {bag_text}; {len(queries)} held-out contact sets; '
              f'ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "0")}', flush=True)
        node = NodeProcess({'examples': str(bag)}, workdir, name='soak_node').start()
        client = GraspIKClient(client_name='grasp_ik_soak_client', subscribe_outputs=False)
        if not client.wait_ready(40.0, process=node):
            print(f'the node did not become ready:\n{node.log()[-3000:]}', file=sys.stderr)
            return 1
        per_set = max(1, args.calls // len(queries))
        try:
            rtt, overhead, rss = _calls(client, queries, args.warm_up + args.calls, per_set,
                                        psutil.Process(node.pid), args.warm_up)
        except TimeoutError as exc:
            print(exc, file=sys.stderr)
            return 1
        calls, overhead = rtt[args.warm_up:], [v for v in overhead[args.warm_up:] if not math.isnan(v)]
        base = next(v for n, v in rss if n >= args.warm_up)
        growth = (rss[-1][1] - base) / base
        memory_ok = growth < RSS_GROWTH_LIMIT
        print(f'\n{len(calls)} ~/solve calls after {args.warm_up} to warm up:')
        print(f'  round trip                     {_ms(calls)}')
        print(f'  overhead (round trip - solve)  {_ms(overhead)}')
        print(f'  node RSS {base / 2**20:.1f} MiB -> {rss[-1][1] / 2**20:.1f} MiB: growth {100 * growth:+.2f} % '
              f'(promise < {100 * RSS_GROWTH_LIMIT:g} %): {"ok" if memory_ok else "EXCEEDED"}')
        print(f'  RSS by calls: {", ".join(f"{n}: {v / 2**20:.1f}" for n, v in rss)} MiB', flush=True)

        flood = _flood(client, queries[0], args) if args.flood > 0 else {'ok': True}
        flood['ok'] = flood['ok'] and node.alive()
        if args.flood > 0:
            print(f'\nflood of {flood["sent"]} contact sets ({flood["sets_per_s"]:.0f} sets/s, one in ten malformed): '
                  f'the node received {flood["received"]} (what it could take: it keeps the newest) and refused '
                  f'{flood["refused"]}')
            print(f'  ~/solve during the flood: {flood["answered"]} answered, {flood["unanswered"]} unanswered; '
                  f'{_ms(flood["during"]) if flood["during"] else "-"}: {"ok" if flood["ok"] else "FAILED"}')
        if args.json is not None:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            during = flood.pop('during', [])
            flood['round_trip_ms'] = {q: percentile(during, q) for q in (50, 99)} if during else {}
            args.json.write_text(json.dumps({
                'calls': len(calls), 'round_trip_ms': {q: percentile(calls, q) for q in (50, 99)},
                'overhead_ms': {q: percentile(overhead, q) for q in (50, 99)},
                'rss_mib': {n: v / 2**20 for n, v in rss}, 'rss_growth': growth, 'flood': flood,
            }, indent=2) + '\n')
            print(f'\nwritten to {args.json}')
        return 0 if memory_ok and flood['ok'] else 1
    finally:
        close_all(client, node, workdir)


if __name__ == '__main__':
    sys.exit(main())
