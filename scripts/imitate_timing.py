"""Median over the held-out queries of each query's best-of-N solve time, this checkout against another.

Usage::

    python scripts/imitate_timing.py [--old DIR] [--rounds 3] [--repeat 10] [--modes imitate hybrid]

``--old DIR`` is a source tree of another version (e.g. ``git archive main | tar -x -C DIR``: the
package with its share files; the workers import ``grasp_ik_ros`` from it through PYTHONPATH).
Each round runs one worker process per version, old and new alternating, so both see the same
machine load; every worker times every mode on the 30 held-out queries of the benchmark (R = 20,
T = 5) and reports, per query, the best of ``--repeat`` solves. The script prints the median of
those per round, mode and version, and the load average.

The repeats of one query find the robot's memos of the last contour and the last FK warm (the
benchmark's timing section solves each query once, after other queries): these best-of medians run
a little below ``python -m grasp_ik_ros.bench.report --sections timing`` (about 0.1-0.2 ms on the
SCARA at 2 ms).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent


def worker(modes: list[str], repeat: int, out: str) -> None:
    """Time every mode on the held-out queries; print {mode: [best seconds per query]} as JSON."""
    from grasp_ik_ros.bench.context import BenchContext

    ctx = BenchContext(out=out, log=False)
    result = {}
    for mode in modes:
        solver = ctx.solver_with(mode=mode)
        solver.solve(ctx.queries[0].contacts)  # warm-up
        best = []
        for q in ctx.queries:
            times = []
            for _ in range(repeat):
                t0 = time.perf_counter()
                solver.solve(q.contacts)
                times.append(time.perf_counter() - t0)
            best.append(min(times))
        result[mode] = best
    print(json.dumps(result))


def run_worker(package_dir: Path, modes: list[str], repeat: int, out: str) -> dict:
    """One worker process importing grasp_ik_ros from ``package_dir`` (first on its path)."""
    env = {**os.environ, 'PYTHONPATH': str(package_dir)}
    cmd = [sys.executable, str(Path(__file__).resolve()), '--worker', '--repeat', str(repeat), '--out', out,
           '--modes', *modes]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if proc.returncode:
        raise RuntimeError(f'worker for {package_dir} failed:\n{proc.stderr}')
    return json.loads(proc.stdout.strip().splitlines()[-1])


def median(values: list[float]) -> float:
    """The median."""
    s = sorted(values)
    n = len(s)
    return s[n // 2] if n % 2 else 0.5 * (s[n // 2 - 1] + s[n // 2])


def main() -> None:
    """Parse the arguments, alternate the versions, print the medians."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--old', type=Path, default=None, help='directory holding the other version of the package')
    ap.add_argument('--rounds', type=int, default=3)
    ap.add_argument('--repeat', type=int, default=10)
    ap.add_argument('--modes', nargs='+', default=['imitate', 'hybrid'])
    ap.add_argument('--out', default='/tmp/imitate_timing', help='results folder (the recordings cache)')
    ap.add_argument('--worker', action='store_true', help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        import grasp_ik_ros
        print(f'grasp_ik_ros from {grasp_ik_ros.__file__}', file=sys.stderr)
        worker(args.modes, args.repeat, args.out)
        return
    versions = {'new': HERE}
    if args.old is not None:
        versions = {'old': args.old.resolve(), 'new': HERE}
    print(f'load average before: {os.getloadavg()}')
    rounds: dict[str, dict[str, list[float]]] = {name: {m: [] for m in args.modes} for name in versions}
    for r in range(args.rounds):
        for name, path in versions.items():
            res = run_worker(path, args.modes, args.repeat, args.out)
            for m, v in res.items():
                rounds[name][m].append(median(v))
            cols = '  '.join(f'{m} {1e3 * median(v):.2f} ms' for m, v in res.items())
            print(f'round {r + 1} {name:>3}: {cols}', flush=True)
    print(f'load average after: {os.getloadavg()}')
    for m in args.modes:
        line = '  '.join(f'{name} {1e3 * median(rounds[name][m]):.2f} ms' for name in versions)
        if 'old' in versions:
            ratios = [n / o for n, o in zip(rounds['new'][m], rounds['old'][m])]
            line += f'  (new / old per round: median {median(ratios):.3f}, {min(ratios):.3f}-{max(ratios):.3f})'
        print(f'median over the rounds, {m}: {line}')


if __name__ == '__main__':
    main()
