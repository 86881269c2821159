"""Benchmark: how soon ``grasp_ik_node`` takes its inputs, idle and while it solves, and whose set ``~/solve`` answers.

Run (from the repository; DDS on loopback, a domain of its own)::

    ROS_DOMAIN_ID=190 .venv/bin/python -m grasp_ik_ros.bench.input_latency
    .venv/bin/python -m grasp_ik_ros.bench.input_latency --robots scara --order-calls 1000 --json out.json

For each robot (the SCARA, the Panda, the UR5 + Allegro), a node process is started and this
process (a client subscribing to ``~/status`` only) measures:

* **publish then ~/solve**: publish a contact set (the SCARA's with its contour, a 3-D robot's with
  its shape, and a joint state; ``--contacts-only``: the set alone), wait ``--gap`` (20 ms), call
  ``~/solve``; counted right when the answer names the stamp just published. The node is not
  solving when these sets arrive ("idle").
* **during solves**: a second process calls ``~/solve`` back to back while this one publishes sets
  at random times (1.5 solve times apart on average): most arrive while a solve runs.

"Taken" is the node's own record (``~/status``'s solve event, ``taken``): the time its callback
took the set, after the publisher sent it (the DDS source timestamp) and after the node's DDS
reader received it; one clock (CLOCK_REALTIME) on one machine. The node's ``intake`` summary gives
the same for the contours, shapes and joint states. Percentiles in milliseconds; timings are this
machine's at this time (a loaded machine's scheduler shows in the tails).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from grasp_ik_ros import messages

ROBOTS = ('scara', 'panda', 'ur5_allegro')
#: Calls of "publish then ~/solve" per robot by default (the SCARA's is the issue's 1000).
ORDER_CALLS = {'scara': 1000, 'panda': 300, 'ur5_allegro': 100}
#: Sets published during the back-to-back solves, per robot.
BUSY_SETS = {'scara': 300, 'panda': 150, 'ur5_allegro': 80}


def build_parser() -> argparse.ArgumentParser:
    """The benchmark's options."""
    parser = argparse.ArgumentParser(prog='python -m grasp_ik_ros.bench.input_latency',
                                     description=__doc__.splitlines()[0])
    parser.add_argument('--robots', nargs='+', default=list(ROBOTS), choices=ROBOTS, help='robots (default all)')
    parser.add_argument('--order-calls', type=int, default=None,
                        help='"publish then ~/solve" calls per robot (default SCARA 1000, Panda 300, UR5 100)')
    parser.add_argument('--busy-sets', type=int, default=None,
                        help='sets published during back-to-back solves (default SCARA 300, Panda 150, UR5 80)')
    parser.add_argument('--gap', type=float, default=0.02, help='seconds between publish and ~/solve (0.02)')
    parser.add_argument('--contacts-only', action='store_true',
                        help='publish the contact sets alone (no contour, shape or joint state before each)')
    parser.add_argument('--json', type=Path, default=None, help='also write the numbers to this JSON file')
    parser.add_argument('--load', default=None, help=argparse.SUPPRESS)  # the loader's process: the server name
    return parser


def stats(values) -> dict:
    """p50, p99, max and count of some latencies (ms)."""
    values = np.asarray([v for v in values if v is not None], dtype=float)
    if not values.size:
        return {'p50': float('nan'), 'p99': float('nan'), 'max': float('nan'), 'count': 0}
    p50, p99 = np.percentile(values, [50, 99])
    return {'p50': float(p50), 'p99': float(p99), 'max': float(values.max()), 'count': int(values.size)}


# ------------------------------------------------------------------------------ robots and their inputs
def robot_setup(name: str, workdir: Path):
    """(robot, node parameters, contact sets) of a robot: the SCARA's shipped bag, the 3-D robots' shipped ones."""
    if name == 'scara':
        from grasp_ik_ros.robots.scara.model import RobotModel
        from grasp_ik_ros.ros.demo import examples_bag, held_out_queries

        robot = RobotModel.from_urdf()
        bag, _ = examples_bag(workdir, robot)
        return robot, {'examples': str(bag)}, [c for _, c in held_out_queries(robot, 20, 7)[0]]
    from grasp_ik_ros.robots.urdf.examples import example_files, example_robot
    from grasp_ik_ros.sim.demonstrator3d import Demonstrator3D

    robot = example_robot(name)
    urdf, hand = example_files(name)
    queries = Demonstrator3D(robot, seed=0).held_out_queries(12, seed=7)
    return robot, {'robot_description': str(urdf), 'hand_description': str(hand)}, [q.contacts for q in queries]


# ------------------------------------------------------------------------------ the loader process
def load(server: str) -> int:
    """The loader's process: call ``~/solve`` back to back until terminated."""
    from grasp_ik_ros.ros.client import GraspIKClient

    client = GraspIKClient(node_name=server, client_name=f'grasp_ik_bench_loader_{os.getpid()}',
                           subscribe_outputs=False)
    signal.signal(signal.SIGTERM, lambda *_: client.context.try_shutdown())
    try:
        client.spin_until(client.cli_solve.service_is_ready, 60.0)
        while client.context.ok():
            client.solve(timeout=10.0)
    except Exception:  # the context shut down during a call
        pass
    return 0


# ------------------------------------------------------------------------------ one robot
class Bench:
    """A node process of one robot and this process's client (status only)."""

    def __init__(self, name: str, workdir: Path, contacts_only: bool = False):
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from std_msgs.msg import String

        from grasp_ik_ros.ros.client import GraspIKClient, NodeProcess

        self.name = name
        self.contacts_only = contacts_only
        self.robot, params, self.sets = robot_setup(name, workdir)
        self.node = NodeProcess(params, workdir, name=f'input_latency_{name}').start()
        self.client = GraspIKClient(client_name=f'grasp_ik_bench_input_{os.getpid()}', subscribe_outputs=False)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
        self.events: dict[str, dict] = {}  # stamp -> the first solve event that answered it
        self.last_status: dict = {}
        self.client.node.create_subscription(String, f'{self.client.server}/status', self._on_status, qos)

    def _on_status(self, msg) -> None:
        body = messages.status_from_msg(msg)
        self.last_status = body
        if body.get('event') == 'solve' and body.get('stamp'):
            self.events.setdefault(body['stamp'], body)

    def ready(self) -> bool:
        """Wait for the node (its services and subscriptions)."""
        return self.client.wait_ready(120.0, process=self.node)

    def publish(self, index: int):
        """Publish set ``index`` (its contour or shape, a joint state, then the contacts); its stamp."""
        contacts = self.sets[index % len(self.sets)]
        stamp = self.client.next_stamp()
        if self.contacts_only:
            self.client.pub_contacts.publish(messages.contacts_to_pose_array(contacts, stamp))
            return stamp
        from sensor_msgs.msg import JointState

        msg = JointState(name=list(self.robot.joint_names), position=[float(v) for v in self.robot.home()])
        msg.header.stamp = messages.copy_stamp(stamp)
        self.client.pub_joint_states.publish(msg)
        self.client.publish(contacts, stamp=stamp)
        return stamp

    def order(self, calls: int, gap: float) -> dict:
        """Publish, wait ``gap``, call ``~/solve``: how many answers name the set just published."""
        from grasp_ik_ros.ros.client import answered_stamp

        right, stamps, solve_ms = 0, [], []
        for i in range(calls):
            stamp = self.publish(i)
            self.client.spin_for(gap)
            response = self.client.solve(timeout=30.0)
            if response is not None and answered_stamp(response.message) == messages.stamp_key(stamp):
                right += 1
            stamps.append(messages.format_stamp(stamp))
        self.client.spin_until(lambda: all(s in self.events for s in stamps[-5:]), 5.0)
        for event in self.events.values():
            if event.get('time_ms') is not None:
                solve_ms.append(event['time_ms'])
        taken = [self.events[s]['taken'] for s in stamps if s in self.events and self.events[s].get('taken')]
        return {'calls': calls, 'right': right, 'solve_ms': float(np.median(solve_ms)) if solve_ms else float('nan'),
                'after_publish': stats(t['after_publish_ms'] for t in taken),
                'after_arrival': stats(t['after_arrival_ms'] for t in taken)}

    def busy(self, count: int, solve_ms: float, seed: int = 0) -> dict:
        """Sets published at random times while a loader process calls ``~/solve`` back to back."""
        loader = subprocess.Popen([sys.executable, '-m', 'grasp_ik_ros.bench.input_latency', '--load',
                                   self.client.server], env=dict(os.environ))
        rng = np.random.default_rng(seed)
        stamps = []
        try:
            solves = len(self.events)
            self.client.spin_until(lambda: len(self.events) > solves, 30.0)  # the loader's first answer
            # the loader answers each set published (it solves the latest set back to back)
            mean_gap = max(0.03, 1.5 * solve_ms * 1e-3)
            for i in range(count):
                stamps.append(messages.format_stamp(self.publish(i)))
                self.client.spin_for(float(rng.uniform(0.5, 1.5)) * mean_gap)
            self.client.spin_until(lambda: stamps[-1] in self.events, 10.0)
        finally:
            loader.send_signal(signal.SIGTERM)
            try:
                loader.wait(10)
            except subprocess.TimeoutExpired:
                loader.kill()
                loader.wait()
        taken = [self.events[s]['taken'] for s in stamps if s in self.events and self.events[s].get('taken')]
        return {'sets': count, 'answered': len(taken), 'after_publish': stats(t['after_publish_ms'] for t in taken),
                'after_arrival': stats(t['after_arrival_ms'] for t in taken)}

    def intake(self) -> dict:
        """The node's own summary of every input taken (``~/status``'s ``intake``), after one more event."""
        before = len(self.events)
        self.client.solve(timeout=30.0)
        self.client.spin_until(lambda: len(self.events) > before or self.last_status.get('intake'), 5.0)
        self.client.spin_for(0.2)
        return self.last_status.get('intake', {})

    def close(self) -> None:
        """Close the client, stop the node."""
        self.client.close()
        self.node.stop()


def run_robot(name: str, args, workdir: Path) -> dict:
    """The three measurements of one robot."""
    bench = Bench(name, workdir, args.contacts_only)
    try:
        if not bench.ready():
            return {'error': f'the node did not become ready: {bench.node.log()[-2000:]}'}
        bench.order(3, args.gap)  # warm: the first answers, the status subscription matched
        calls = args.order_calls if args.order_calls is not None else ORDER_CALLS[name]
        order = bench.order(calls, args.gap)
        sets = args.busy_sets if args.busy_sets is not None else BUSY_SETS[name]
        busy = bench.busy(sets, order['solve_ms'])
        return {'order': order, 'busy': busy, 'intake': bench.intake()}
    finally:
        bench.close()


def _row(label: str, s: dict) -> str:
    return f'| {label} | {s["p50"]:.2f} | {s["p99"]:.2f} | {s["max"]:.2f} | {s["count"]} |'


def report(results: dict, gap: float) -> str:
    """The results as Markdown tables."""
    lines = ['Contact sets: time from publish (and from arrival at the node) to taken, ms', '',
             '| robot, when | p50 | p99 | max | sets |', '|---|---|---|---|---|']
    for name, r in results.items():
        if 'error' in r:
            lines.append(f'| {name} | {r["error"][:80]} | | | |')
            continue
        for phase, label in (('order', 'idle'), ('busy', 'during back-to-back solves')):
            lines.append(_row(f'{name}, {label}: after publish', r[phase]['after_publish']))
            lines.append(_row(f'{name}, {label}: after arrival', r[phase]['after_arrival']))
    lines += ['', f'publish, then ~/solve {gap * 1e3:g} ms later: the set published is the one answered', '',
              '| robot | right | of | median solve ms |', '|---|---|---|---|']
    for name, r in results.items():
        if 'error' not in r:
            o = r['order']
            lines.append(f'| {name} | {o["right"]} | {o["calls"]} | {o["solve_ms"]:.2f} |')
    lines += ['', "The node's own summary of every input (all phases): taken after arrival, ms", '',
              '| robot, input | p50 | p99 | max | taken |', '|---|---|---|---|---|']
    for name, r in results.items():
        for kind, entry in (r.get('intake') or {}).items():
            s = entry.get('after_arrival_ms')
            if s:
                lines.append(f'| {name}, {kind} | {s["p50"]:.2f} | {s["p99"]:.2f} | {s["max"]:.2f} | '
                             f'{entry["taken"]} |')
    return '\n'.join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; 0, or 1 when a node could not be measured."""
    args = build_parser().parse_args(argv)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if args.load is not None:
        return load(args.load)
    print(f'ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "0")}; {os.cpu_count()} CPUs; load average '
          f'{os.getloadavg()[0]:.2f}', flush=True)
    workdir = Path(tempfile.mkdtemp(prefix='grasp_ik_bench_input_'))
    results = {}
    started = time.monotonic()
    for name in args.robots:
        results[name] = run_robot(name, args, workdir)
        print(f'{name}: done ({time.monotonic() - started:.0f} s)', flush=True)
    print(report(results, args.gap))
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=2) + '\n', encoding='utf-8')
    return 1 if any('error' in r for r in results.values()) else 0


if __name__ == '__main__':
    sys.exit(main())
