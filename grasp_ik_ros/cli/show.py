"""``grasp-ik show``: draw examples of a bag (object, palm, fingers, contacts, normals) to a picture."""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``grasp-ik show``."""
    parser.add_argument('bag', metavar='BAG', help='examples bag (or folder of bags)')
    parser.add_argument('--index', '-i', type=int, nargs='+', action='extend', metavar='I',
                        help='example indices, 0-based in the loaded order (repeatable; default: 0); '
                             'several make a grid')
    parser.add_argument('--out', required=True, metavar='PNG', help='picture to write (.png; .svg and .pdf work too)')
    parser.add_argument('--columns', type=int, default=3, help='pictures per row (default 3)')
    parser.add_argument('--dpi', type=int, default=110, help='resolution (default 110)')
    parser.add_argument('--robot', metavar='URDF', help='robot description (default: the shipped URDF)')


def run(args: argparse.Namespace) -> int:
    """Load the bag, draw the chosen examples, write the picture; exit status 0 on success."""
    from pathlib import Path

    from grasp_ik_ros.bags.reader import load_examples
    from grasp_ik_ros.errors import InvalidParameterError
    from grasp_ik_ros.robots.scara.model import RobotModel
    from grasp_ik_ros.sim.plotting import draw_examples

    if args.columns < 1 or args.dpi < 10:
        raise InvalidParameterError(f'--columns must be >= 1 and --dpi >= 10, got {args.columns} and {args.dpi}')
    out = Path(args.out)
    if not out.parent.is_dir():
        raise InvalidParameterError(f'cannot write {out}: the folder {out.parent} does not exist')
    robot = RobotModel.from_urdf(args.robot)
    report = load_examples(args.bag, robot)
    for warning in report.warnings:
        print(f'warning: {warning}')
    exs = report.examples
    idx = list(args.index) if args.index else [0]
    bad = [i for i in idx if not 0 <= i < len(exs)]
    if bad:
        raise InvalidParameterError(f'--index {bad} out of range: {args.bag} has {len(exs)} examples '
                                    f'(indices 0..{len(exs) - 1})')
    draw_examples([exs[i] for i in idx], robot, out, columns=args.columns, dpi=args.dpi)
    print(f'wrote {out} ({len(idx)} of the {len(exs)} examples of {args.bag})')
    return 0
