"""``grasp-ik record``: let the simulated demonstrator grasp random objects and write an examples bag.

The shipped bags are made by::

    grasp-ik record --objects 50 --seed 0 --out examples/default_examples --force
    grasp-ik record --robot panda --objects 50 --seed 0 --out examples/panda_examples --force
    grasp-ik record --robot ur5_allegro --objects 100 --seed 0 --out examples/ur5_allegro_examples --force

With ``--hand HAND.yaml`` (any URDF robot: the spatial path) or ``--robot panda`` / ``--robot
ur5_allegro`` (the test robots of example-robot-data with the shipped hand descriptions) the 3-D
demonstrator (:mod:`grasp_ik_ros.sim.demonstrator3d`) grasps 3-D objects
(:mod:`grasp_ik_ros.sim.objects3d`); the bag then holds the shapes too.

Progress goes to standard error (a line per example), the summary to standard output.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from grasp_ik_ros.cli import inputs
from grasp_ik_ros.core.config import DEFAULT_FRICTION


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``grasp-ik record``."""
    parser.add_argument('--objects', type=int, default=50, metavar='N', help='number of examples (default 50)')
    parser.add_argument('--seed', type=int, default=0, help='seed of the objects and of the demonstrator (default 0)')
    parser.add_argument('--out', metavar='PATH', required=True, help='bag directory to create')
    parser.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap', help='rosbag2 storage (default mcap)')
    parser.add_argument('--force', action='store_true', help='replace an existing bag at PATH')
    parser.add_argument('--classes', nargs='+', metavar='CLASS',
                        help='object classes to draw (default all; planar: circle, ellipse, square, rectangle, '
                             'triangle, regular_polygon, irregular_polygon, l_shape, t_shape, notched_disc; 3-D: box, '
                             'cylinder, sphere, ellipsoid, capsule, prism)')
    parser.add_argument('--robot', metavar='URDF', help=inputs.ROBOT_HELP)
    parser.add_argument('--hand', metavar='HAND.yaml', help='hand description of a URDF robot (3-D demonstrations)')
    parser.add_argument('--friction', type=float, default=DEFAULT_FRICTION,
                        help=f'friction coefficient (default {DEFAULT_FRICTION})')
    parser.add_argument('--quiet', action='store_true', help='no progress lines')


def run(args: argparse.Namespace) -> int:
    """Record and write the bag; exit status 0 on success."""
    from grasp_ik_ros.bags.files import check_target
    from grasp_ik_ros.bags.writer import write_examples
    from grasp_ik_ros.errors import InvalidParameterError

    if args.objects < 1:
        raise InvalidParameterError(f'--objects must be >= 1, got {args.objects}')
    robot = inputs.load_cli_robot(args.robot, args.hand)
    if robot.spatial:
        from grasp_ik_ros.sim.demonstrator3d import Demonstrator3D
        from grasp_ik_ros.sim.objects3d import OBJECT_CLASSES_3D as classes
    else:
        from grasp_ik_ros.sim.demonstrator import Demonstrator
        from grasp_ik_ros.sim.objects import OBJECT_CLASSES as classes
    unknown = [c for c in args.classes or () if c not in classes]
    if unknown:
        raise InvalidParameterError(f'--classes: unknown object classes {unknown}; choose from {", ".join(classes)}')
    out = Path(args.out)
    check_target(out, args.force)  # refuse before spending time recording
    if robot.spatial:
        if args.friction != DEFAULT_FRICTION:
            raise InvalidParameterError("--friction is the hand description's (friction:) for a URDF robot")
        demonstrator = Demonstrator3D(robot, seed=args.seed)
    else:
        demonstrator = Demonstrator(robot, seed=args.seed, friction=args.friction)
    t0 = time.perf_counter()

    def progress(done: int, total: int, example) -> None:
        if args.quiet:
            return
        extra = example.extra
        detail = (f'{extra.get("approach", "?"):8s} {extra.get("arm_posture", "?")}' if robot.spatial else
                  f'abduction {example.joints[robot.abduction_joint]:.3f}  {extra.get("posture", "?")}')
        print(f'recorded {done}/{total}  {example.source.object_name:24s} {extra.get("grasp_type", "?"):14s} '
              f'{detail}', file=sys.stderr, flush=True)

    examples = demonstrator.record(args.objects, seed=args.seed, classes=args.classes, progress=progress,
                                   id_prefix=out.name)
    if not args.quiet:
        print(f'writing {len(examples)} examples to {out} ({args.storage}) ...', file=sys.stderr, flush=True)
    path = write_examples(out, examples, storage=args.storage, force=args.force)
    size = sum(f.stat().st_size for f in path.rglob('*') if f.is_file())
    print(f'wrote {len(examples)} examples to {path} ({args.storage}, {size / 1024:.1f} KB) in '
          f'{time.perf_counter() - t0:.1f} s')
    if demonstrator.failures:
        failures = [f if isinstance(f, tuple) else (f.object_name, f.object_class, f.rejections)
                    for f in demonstrator.failures]
        names = ', '.join(f'{name} ({", ".join(sorted(why))})' for name, _cls, why in failures)
        print(f'{len(failures)} objects could not be grasped and were replaced: {names}')
    if robot.spatial:
        from grasp_ik_ros.sim.demonstrator3d import self_consistency

        c = self_consistency(examples)
        print(f'self-consistency per class: posture {c["posture"]:.0%}, grasp type {c["grasp_type"]:.0%}, '
              f'assignment {c["assignment"]:.0%}; preferred posture {c["preferred_posture"]:.0%}')
    return 0
