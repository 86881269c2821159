"""``grasp-ik solve``: answer one contact set from a JSON file with the examples of a bag."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from grasp_ik_ros.cli import inputs
from grasp_ik_ros.core.config import SOLVER_SETTINGS, SolverParams
from grasp_ik_ros.errors import GraspIKError, InvalidContactsError

#: Further spellings of some solver options (each setting's own is ``--<name with dashes>``).
OPTION_ALIASES = {'search_mode': ('--search',), 'resolution': ('-R',), 'examples_count': ('-T',)}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``grasp-ik solve`` (the solver's from :data:`~grasp_ik_ros.core.config.SOLVER_SETTINGS`)."""
    parser.add_argument('--examples', metavar='BAG',
                        help='examples bag, or folder of bags (default: the shipped default bag)')
    parser.add_argument('--contacts', metavar='FILE.json', required=True,
                        help='contact set: {"frame_id", "points": [[x,y,z],...], "normals": [[x,y,z],...], '
                             '"contour": [[x,y],...] (optional)}; "-" reads standard input')
    parser.add_argument('--robot', metavar='URDF', help='robot description (default: the shipped URDF)')
    for setting in SOLVER_SETTINGS:
        valid = f'one of {", ".join(setting.choices)}' if setting.choices else setting.range_text().strip()
        parser.add_argument(f'--{setting.name.replace("_", "-")}', *OPTION_ALIASES.get(setting.name, ()),
                            dest=setting.name, type=setting.kind, default=setting.default,
                            choices=setting.choices or None,
                            help=f'{setting.description} ({valid}; default {setting.default})'.replace('%', '%%'))
    parser.add_argument('--hierarchy', metavar='J1,J2,...',
                        help="joint hierarchy, most relevant first (default: the robot's; for the shipped URDF "
                             "the paper's)")
    parser.add_argument('--json', action='store_true', help='print the whole result as JSON')


def read_contacts(path: str):
    """Read a contacts JSON document (see the README) into a ContactSet."""
    from grasp_ik_ros.core.contacts import ContactSet

    try:
        text = sys.stdin.read() if path == '-' else Path(path).read_text()
    except OSError as exc:
        raise InvalidContactsError(f'cannot read contacts file {path}: {exc.strerror}') from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InvalidContactsError(f'{path} is not valid JSON: {exc}') from None
    return ContactSet.from_dict(data)


def run(args: argparse.Namespace) -> int:
    """Solve and print; exit status 0 on success, 3 when no solution exists."""
    from grasp_ik_ros.bags.solver import load_solver
    from grasp_ik_ros.robots.scara.model import RobotModel

    params = SolverParams.from_settings({setting.name: getattr(args, setting.name) for setting in SOLVER_SETTINGS})
    contacts = inputs.read_contacts(args.contacts)
    hierarchy = [j.strip() for j in args.hierarchy.split(',')] if args.hierarchy else None
    robot = RobotModel.from_urdf(args.robot, hierarchy=hierarchy)
    solver, report = load_solver(args.examples, robot, params)
    for warning in report.warnings:
        print(f'warning: {warning}', file=sys.stderr)
    try:
        result = solver.solve(contacts)
    except GraspIKError as exc:
        if args.json:
            print(json.dumps({'success': False, 'reason': str(exc)}, indent=2))
            return 3
        raise
    if args.json:
        print(json.dumps(result.to_dict(), indent=2))
    else:
        print(result.summary())
        if result.success:
            for name, value in result.joints.items():
                print(f'  {name:16s} {value: .6f}')
    return 0 if result.success else 3
