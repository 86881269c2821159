#!/usr/bin/env python3
"""How consistent is the simulated demonstrator? Per object class: grasp types, the top joint, posture.

Records ``--objects`` examples exactly as ``grasp-ik record --objects N --seed S`` does (the
shipped default bag is ``--objects 50 --seed 0``), or reads them from ``--bag``, and prints per
object class: the number of examples, the share of the class's preferred grasp type, the mean
and spread (standard deviation) of the hierarchy's most relevant joint (``robot.hierarchy[0]``,
the abduction on the shipped hand; over all examples of the class and over those of the preferred
type), how often the preferred posture was used, the rejected
attempts and the objects that could not be grasped (replaced by others).

Usage::

    .venv/bin/python scripts/demonstrator_consistency.py               # the default bag's recording
    .venv/bin/python scripts/demonstrator_consistency.py --objects 500
    .venv/bin/python scripts/demonstrator_consistency.py --bag examples/default_examples
"""

from __future__ import annotations

import argparse
import collections
import sys

import numpy as np

from grasp_ik_ros.robots.scara.model import RobotModel
from grasp_ik_ros.sim.demonstrator import Demonstrator
from grasp_ik_ros.sim.objects import OBJECT_CLASSES


def table(examples, robot, demonstrator, failures) -> list[str]:
    """The per-class table as text lines."""
    by_class = collections.defaultdict(list)
    for ex in examples:
        by_class[ex.source.object_class].append(ex)
    failed = collections.Counter(f.object_class for f in failures)
    top = robot.hierarchy[0]
    head = (f'{"class":18s} {"n":>4s}  {"preferred type":14s} {"pref%":>6s}  {(top + " mean")[:14]:>14s} '
            f'{"std":>6s}  {"pref-type std":>13s}  {"posture":>7s} {"pref%":>6s}  {"rejected":>8s} {"/ex":>5s}  '
            f'{"not grasped":>11s}')
    lines = [head, '-' * len(head)]
    tot = collections.Counter()
    for cls in [c for c in OBJECT_CLASSES if c in by_class or c in failed] + \
            sorted(set(by_class) - set(OBJECT_CLASSES)):
        exs = by_class.get(cls, [])
        style = demonstrator.styles.get(cls)
        pref = style.grasp_types[0] if style else '?'
        a = np.array([ex.joints[top] for ex in exs])
        a_pref = np.array([ex.joints[top] for ex in exs if ex.extra.get('grasp_type') == pref])
        n = len(exs)
        ptype = sum(bool(ex.extra.get('preferred_grasp_type')) for ex in exs)
        ppost = sum(bool(ex.extra.get('preferred_posture')) for ex in exs)
        rej = sum(int(ex.extra.get('rejected_attempts', 0)) for ex in exs)
        tot.update(n=n, ptype=ptype, ppost=ppost, rej=rej, failed=failed.get(cls, 0))

        def pct(k: int, n: int = n) -> str:
            return f'{100.0 * k / n:5.1f}%' if n else '    -'
        lines.append(
            f'{cls:18s} {n:4d}  {pref:14s} {pct(ptype):>6s}  {a.mean() if n else float("nan"):14.3f} '
            f'{a.std() if n else float("nan"):6.3f}  {a_pref.std() if len(a_pref) else float("nan"):13.3f}  '
            f'{(style.elbow if style else "?"):>7s} {pct(ppost):>6s}  {rej:8d} {rej / n if n else 0:5.2f}  '
            f'{failed.get(cls, 0):11d}')
    n = tot['n']
    lines += ['-' * len(head),
              f'{"all":18s} {n:4d}  {"":14s} {100.0 * tot["ptype"] / max(n, 1):5.1f}%  {"":14s} {"":6s}  {"":13s}  '
              f'{"":>7s} {100.0 * tot["ppost"] / max(n, 1):5.1f}%  {tot["rej"]:8d} {tot["rej"] / max(n, 1):5.2f}  '
              f'{tot["failed"]:11d}']
    types = collections.Counter((ex.source.object_class, ex.extra.get('grasp_type', '?')) for ex in examples)
    lines += ['', 'grasp types used: ' + ', '.join(f'{c}/{t} {k}' for (c, t), k in sorted(types.items()))]
    if failures:
        lines += ['not grasped (replaced): ' + ', '.join(
            f'{f.object_name} ({", ".join(f"{r} x{k}" for r, k in sorted(f.rejections.items()))})' for f in failures)]
    return lines


def main(argv=None) -> int:
    """Run and print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--objects', type=int, default=50, help='examples to record (default 50, as the default bag)')
    ap.add_argument('--seed', type=int, default=0, help='seed (default 0, as the default bag)')
    ap.add_argument('--bag', help='read the examples from this bag instead of recording')
    ap.add_argument('--robot', metavar='URDF', help='robot description (default: the shipped URDF)')
    args = ap.parse_args(argv)
    robot = RobotModel.from_urdf(args.robot)
    demonstrator = Demonstrator(robot, seed=args.seed)
    if args.bag:
        from grasp_ik_ros.bags.reader import load_examples

        examples = load_examples(args.bag, robot).examples
        failures = []
        print(f'{len(examples)} examples read from {args.bag}')
    else:
        examples = demonstrator.record(args.objects, seed=args.seed)
        failures = demonstrator.failures
        print(f'{len(examples)} examples recorded (grasp-ik record --objects {args.objects} --seed {args.seed})')
    print('\n'.join(table(examples, robot, demonstrator, failures)))
    return 0


if __name__ == '__main__':
    sys.exit(main())
