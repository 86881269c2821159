"""Throughput of ``grasp-ik solve --contacts SETS.jsonl``: 1 and 2 local workers, a local Ray cluster of 2 CPUs.

``python -m grasp_ik_ros.bench.throughput`` writes random reachable contact sets (the fingertips of
random in-limit configurations, :func:`~grasp_ik_ros.sim.random_grasps.random_grasp`) of the SCARA
and the Panda to a JSONL file and runs the real command on it, as a user would, once per round for
each engine: ``--workers 1`` (this process: the serial reference), ``--workers 2`` and ``--ray
--workers 2`` (a local cluster of 2 CPUs, started by the command). It reads the answers as they
are written and prints per engine: the time from the command's start to its first answer, the
steady rate (answers after the first over the time from the first to the last, in sets/s), the
ratio of that rate to the serial one in the same round, and that every run's answers are the
serial run's (timing fields aside). Medians over the rounds and the spread (min-max) are printed;
the machine's load average is printed before and after (timings on a shared machine are noisy), and
the cores each run got (CPU time over wall time): Linux's autogroup scheduler shares the CPUs between
sessions, not processes, so on a machine busy with other sessions two workers get no more CPU than one.

``--memory N`` instead answers N SCARA sets (the random sets repeated) in one streaming run with
``--workers 2`` and prints the resident memory of the command and of its workers (RSS and PSS,
polled) at the start and at the end: the memory does not grow with the file.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

#: Issue 26's targets: throughput ratios to one worker, and the first answer of the local workers (s).
TARGET_WORKERS_RATIO = 1.8
TARGET_RAY_RATIO = 1.7
TARGET_FIRST_S = 2.0
TARGET_MEMORY_MB = 500.0
#: Contact sets per robot: each run lasts several seconds (at ~440 SCARA sets/s a run of 2000 gave 2 workers' rate
#: from ~2 s of answers, ratios swinging 1.5-2.5x between rounds; a Panda set is ~40 ms).
SETS = {'scara': 4000, 'panda': 400}
#: The engines compared, as options of grasp-ik solve.
ENGINES = {'1 worker': ['--workers', '1'], '2 workers': ['--workers', '2'], 'ray 2 CPUs': ['--ray', '--workers', '2']}


def write_sets(robot_name: str | None, count: int, path: Path, seed: int = 26, distinct: int | None = None) -> None:
    """``count`` random reachable contact sets of a robot as JSONL (``distinct`` of them, repeated in turn)."""
    from grasp_ik_ros.cli.inputs import load_cli_robot
    from grasp_ik_ros.sim.random_grasps import random_grasp

    robot = load_cli_robot(robot_name, None)
    rng = np.random.default_rng(seed)
    lines = []
    for _ in range(min(count, distinct or count)):
        _, contacts = random_grasp(robot, rng)
        doc = contacts.to_dict()
        doc.pop('com', None)
        lines.append(json.dumps(doc))
    with open(path, 'w', encoding='utf-8') as handle:
        for i in range(count):
            handle.write(lines[i % len(lines)] + '\n')


def comparable(line: str) -> str:
    """An answer line without its timing fields (``stats.*_ms``: what must be the same whoever solved it)."""
    answer = json.loads(line)
    stats = answer.get('stats', {})
    for key in [k for k in stats if k.endswith('_ms')]:
        del stats[key]
    return json.dumps(answer, sort_keys=True)


def command(robot_name: str | None, sets: Path, *options: str) -> list[str]:
    """The ``grasp-ik solve`` command line of a robot (None: the SCARA) and a JSONL file."""
    robot = ['--robot', robot_name] if robot_name else []
    return [sys.executable, '-m', 'grasp_ik_ros.cli.main', 'solve', *robot, '--contacts', str(sets), *options]


def timed_run(cmd: list[str]) -> dict:
    """Run a command, timestamp each answer line; start to first answer, steady rate, the answers, stderr.

    ``cores``: the CPU time of the command and its reaped children (the local workers; not a Ray cluster's
    processes) over its wall time: how much of the machine the run got.
    """
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    errors: list[str] = []
    reader = threading.Thread(target=lambda: errors.append(proc.stderr.read()), daemon=True)
    reader.start()
    lines, stamps = [], []
    for line in proc.stdout:
        stamps.append(time.perf_counter())
        lines.append(line)
    proc.wait()
    reader.join()
    if proc.returncode not in (0, 3) or not lines:
        raise RuntimeError(f'{" ".join(cmd)} failed ({proc.returncode}): {errors[0][-2000:]}')
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    steady = (len(lines) - 1) / (stamps[-1] - stamps[0]) if len(lines) > 1 and stamps[-1] > stamps[0] else float('nan')
    total = time.perf_counter() - started
    return {'first_s': stamps[0] - started, 'total_s': total, 'rate': steady, 'cores': cpu / total,
            'lines': lines, 'stderr': errors[0]}


def load_average() -> str:
    """The 1, 5 and 15 minute load averages."""
    try:
        return ', '.join(f'{v:.2f}' for v in os.getloadavg())
    except OSError:
        return 'n/a'


def throughput(robots: list[str], rounds: int, scale: float) -> int:
    """Print the engines' first answer, rate and ratio per robot; 1 when a run's answers differ."""
    print(f'# grasp-ik solve --contacts SETS.jsonl: throughput ({os.cpu_count()} CPUs; load average '
          f'{load_average()} before)')
    ok = True
    with tempfile.TemporaryDirectory() as folder:
        for name in robots:
            count = max(20, int(SETS[name] * scale))
            sets = Path(folder) / f'{name}.jsonl'
            write_sets(None if name == 'scara' else name, count, sets)
            results: dict[str, list[dict]] = {engine: [] for engine in ENGINES}
            reference = None
            for _ in range(rounds):
                for engine, options in ENGINES.items():
                    run = timed_run(command(None if name == 'scara' else name, sets, *options))
                    answers = [comparable(line) for line in run['lines']]
                    reference = reference or answers
                    run['same'] = answers == reference
                    run.pop('lines')
                    results[engine].append(run)
            serial_rates = [r['rate'] for r in results['1 worker']]
            print(f'\n## {name}: {count} contact sets, {rounds} rounds (median, min-max)')
            print(f'{"engine":12s} {"first answer s":>18s} {"sets/s":>18s} {"x 1 worker":>16s} {"cores used":>16s}  '
                  'same answers')
            for engine, runs in results.items():
                ratios = [r['rate'] / s for r, s in zip(runs, serial_rates)]
                first = [r['first_s'] for r in runs]
                rates = [r['rate'] for r in runs]
                same = all(r['same'] for r in runs)
                ok &= same
                cores = [r['cores'] for r in runs]
                print(f'{engine:12s} {_spread(first, 2):>18s} {_spread(rates, 1):>18s} {_spread(ratios, 2):>16s} '
                      f'{_spread(cores, 2):>16s}  {"yes" if same else "NO"}')
                if engine.startswith('ray'):
                    startup = [line for line in runs[-1]['stderr'].splitlines() if line.startswith('ray:')]
                    print(f'{"":12s} (start-up, last round) {startup[0] if startup else "not reported"}')
            w2 = statistics.median(r['rate'] / s for r, s in zip(results['2 workers'], serial_rates))
            ray = statistics.median(r['rate'] / s for r, s in zip(results['ray 2 CPUs'], serial_rates))
            first = statistics.median(r['first_s'] for r in results['2 workers'])
            print(f'targets: 2 workers >= {TARGET_WORKERS_RATIO}x: {_verdict(w2 >= TARGET_WORKERS_RATIO)} ({w2:.2f}x); '
                  f'Ray >= {TARGET_RAY_RATIO}x: {_verdict(ray >= TARGET_RAY_RATIO)} ({ray:.2f}x); first answer of 2 '
                  f'workers <= {TARGET_FIRST_S} s: {_verdict(first <= TARGET_FIRST_S)} ({first:.2f} s)')
    print(f'\nload average {load_average()} after')
    return 0 if ok else 1


def memory(count: int) -> int:
    """One streaming run of ``count`` SCARA sets with 2 workers, the memory polled; 1 when not all answered."""
    import psutil

    print(f'# grasp-ik solve --workers 2: {count} SCARA sets in one streaming run (load average {load_average()})')
    with tempfile.TemporaryDirectory() as folder:
        sets, out = Path(folder) / 'sets.jsonl', Path(folder) / 'answers.jsonl'
        write_sets(None, count, sets, distinct=2000)
        started = time.perf_counter()
        proc = subprocess.Popen(command(None, sets, '--workers', '2', '--output', str(out), '--quiet'))
        parent = psutil.Process(proc.pid)
        samples = []  # (seconds, lines answered, RSS MB of each process, PSS MB summed)
        while proc.poll() is None:
            try:
                procs = [parent, *parent.children(recursive=True)]
                rss = [p.memory_info().rss / 2**20 for p in procs]
                pss = sum(p.memory_full_info().pss for p in procs) / 2**20
            except (psutil.NoSuchProcess, psutil.AccessDenied):
                time.sleep(0.5)
                continue
            samples.append((time.perf_counter() - started, _lines(out), rss, pss))
            time.sleep(2.0)
        seconds = time.perf_counter() - started
        answered = _lines(out)
    if not samples:
        print('no memory sample taken')
        return 1
    for label, sample in (('start', samples[min(2, len(samples) - 1)]), ('end', samples[-1])):
        t, lines, rss, pss = sample
        print(f'{label}: {t:6.1f} s, {lines} answered, RSS MB per process {[round(v) for v in rss]}, PSS sum '
              f'{pss:.0f} MB')
    peak_rss = max(max(s[2]) for s in samples)
    peak_pss = max(s[3] for s in samples)
    print(f'{answered} of {count} answered in {seconds:.0f} s ({answered / seconds:.0f} sets/s, exit '
          f'{proc.returncode}); peak RSS of one process {peak_rss:.0f} MB, peak PSS of all {peak_pss:.0f} MB: '
          f'target < {TARGET_MEMORY_MB:.0f} MB {_verdict(peak_pss < TARGET_MEMORY_MB and answered == count)}')
    return 0 if answered == count else 1


def _lines(path: Path) -> int:
    try:
        with open(path, 'rb') as handle:
            return sum(block.count(b'\n') for block in iter(lambda: handle.read(1 << 20), b''))
    except OSError:
        return 0


def _spread(values: list[float], digits: int) -> str:
    return f'{statistics.median(values):.{digits}f} ({min(values):.{digits}f}-{max(values):.{digits}f})'


def _verdict(met: bool) -> str:
    return 'met' if met else 'MISSED'


def main(argv: list[str] | None = None) -> int:
    """``python -m grasp_ik_ros.bench.throughput``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--robots', default='scara,panda', help='comma-separated: scara, panda (default both)')
    parser.add_argument('--rounds', type=int, default=3, help='runs of each engine (default 3)')
    parser.add_argument('--quick', action='store_true', help='a fifth of the sets, 1 round (a smoke run)')
    parser.add_argument('--memory', type=int, metavar='N', help='instead: N SCARA sets in one run, memory polled')
    args = parser.parse_args(argv)
    if args.memory:
        return memory(args.memory)
    robots = [r.strip() for r in args.robots.split(',') if r.strip()]
    unknown = [r for r in robots if r not in SETS]
    if unknown:
        parser.error(f'unknown robot(s) {unknown}; valid: {", ".join(SETS)}')
    return throughput(robots, 1 if args.quick else args.rounds, 0.2 if args.quick else 1.0)


if __name__ == '__main__':
    sys.exit(main())
