"""``grasp-ik record``: let the simulated demonstrator grasp random objects and write an examples bag.

The shipped default bag is made by::

    grasp-ik record --objects 50 --seed 0 --out examples/default_examples --force

Progress goes to standard error (a line per example), the summary to standard output.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from grasp_ik_ros.core.config import DEFAULT_FRICTION


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``grasp-ik record``."""
    parser.add_argument('--objects', type=int, default=50, metavar='N', help='number of examples (default 50)')
    parser.add_argument('--seed', type=int, default=0, help='seed of the objects and of the demonstrator (default 0)')
    parser.add_argument('--out', metavar='PATH', required=True, help='bag directory to create')
    parser.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap', help='rosbag2 storage (default mcap)')
    parser.add_argument('--force', action='store_true', help='replace an existing bag at PATH')
    parser.add_argument('--classes', nargs='+', metavar='CLASS',
                        help='object classes to draw (default all: circle, ellipse, square, rectangle, triangle, '
                             'regular_polygon, irregular_polygon, l_shape, t_shape, notched_disc)')
    parser.add_argument('--robot', metavar='URDF', help='robot description (default: the shipped URDF)')
    parser.add_argument('--friction', type=float, default=DEFAULT_FRICTION,
                        help=f'friction coefficient (default {DEFAULT_FRICTION})')
    parser.add_argument('--quiet', action='store_true', help='no progress lines')


def run(args: argparse.Namespace) -> int:
    """Record and write the bag; exit status 0 on success."""
    from grasp_ik_ros.bags.files import check_target
    from grasp_ik_ros.bags.writer import write_examples
    from grasp_ik_ros.errors import InvalidParameterError
    from grasp_ik_ros.robots.scara.model import RobotModel
    from grasp_ik_ros.sim.demonstrator import Demonstrator
    from grasp_ik_ros.sim.objects import OBJECT_CLASSES

    if args.objects < 1:
        raise InvalidParameterError(f'--objects must be >= 1, got {args.objects}')
    unknown = [c for c in args.classes or () if c not in OBJECT_CLASSES]
    if unknown:
        raise InvalidParameterError(f'--classes: unknown object classes {unknown}; choose from '
                                    f'{", ".join(OBJECT_CLASSES)}')
    out = Path(args.out)
    check_target(out, args.force)  # refuse before spending time recording
    robot = RobotModel.from_urdf(args.robot)
    demonstrator = Demonstrator(robot, seed=args.seed, friction=args.friction)
    t0 = time.perf_counter()

    def progress(done: int, total: int, example) -> None:
        if args.quiet:
            return
        extra = example.extra
        print(f'recorded {done}/{total}  {example.source.object_name:24s} {extra.get("grasp_type", "?"):14s} '
              f'abduction {example.joints[robot.abduction_joint]:.3f}  {extra.get("posture", "?")}',
              file=sys.stderr, flush=True)

    examples = demonstrator.record(args.objects, seed=args.seed, classes=args.classes, progress=progress,
                                   id_prefix=out.name)
    if not args.quiet:
        print(f'writing {len(examples)} examples to {out} ({args.storage}) ...', file=sys.stderr, flush=True)
    path = write_examples(out, examples, storage=args.storage, force=args.force)
    size = sum(f.stat().st_size for f in path.rglob('*') if f.is_file())
    print(f'wrote {len(examples)} examples to {path} ({args.storage}, {size / 1024:.1f} KB) in '
          f'{time.perf_counter() - t0:.1f} s')
    if demonstrator.failures:
        names = ', '.join(f'{f.object_name} ({", ".join(sorted(f.rejections))})' for f in demonstrator.failures)
        print(f'{len(demonstrator.failures)} objects could not be grasped and were replaced: {names}')
    return 0
