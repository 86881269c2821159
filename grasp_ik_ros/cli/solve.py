"""``grasp-ik solve``: answer contact sets from a JSON file (or one per line of a JSONL file) with a bag's examples.

The robot is the shipped SCARA, a URDF of the SCARA family (``--robot``), or any URDF with a hand
description (``--robot URDF --hand HAND.yaml``). ``--contacts SETS.jsonl`` answers every line's set,
one JSON line each, streamed and in input order, from this process or ``--workers N`` / ``--ray``
(:mod:`grasp_ik_ros.cli.batch`).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from grasp_ik_ros.cli import batch, inputs
from grasp_ik_ros.core.config import SOLVER_SETTINGS, SolverParams
from grasp_ik_ros.errors import GraspIKError

#: Further spellings of some solver options (each setting's own is ``--<name with dashes>``).
OPTION_ALIASES = {'search_mode': ('--search',), 'resolution': ('-R',), 'examples_count': ('-T',)}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``grasp-ik solve`` (the solver's from :data:`~grasp_ik_ros.core.config.SOLVER_SETTINGS`)."""
    parser.add_argument('--examples', metavar='BAG',
                        help='examples bag, or folder of bags (default: the shipped default bag)')
    parser.add_argument('--contacts', metavar='FILE.json', required=True,
                        help='contact set: {"frame_id", "points": [[x,y,z],...], "normals": [[x,y,z],...], '
                             '"contour": [[x,y],...] (optional), "shape": {"vertices": [[x,y,z],...], "faces": '
                             '[[i,j,k],...]} or {"box": {"size": [x,y,z]}} ... (optional, 3-D robots)}; "-" reads '
                             'standard input; a .jsonl file (one set per line) answers one JSON line per set')
    parser.add_argument('--robot', metavar='URDF', help=inputs.ROBOT_HELP)
    parser.add_argument('--hand', metavar='HAND.yaml',
                        help='hand description: which links touch the object (needed for any robot other than '
                             'the SCARA family; see the README, "Your robot")')
    for setting in SOLVER_SETTINGS:
        valid = f'one of {", ".join(setting.choices)}' if setting.choices else setting.range_text().strip()
        parser.add_argument(f'--{setting.name.replace("_", "-")}', *OPTION_ALIASES.get(setting.name, ()),
                            dest=setting.name, type=setting.kind, default=setting.default,
                            choices=setting.choices or None,
                            help=f'{setting.description} ({valid}; default {setting.default})'.replace('%', '%%'))
    parser.add_argument('--hierarchy', metavar='J1,J2,...',
                        help="joint hierarchy, most relevant first (default: the robot's; for the shipped URDF "
                             "the paper's)")
    parser.add_argument('--package-dir', metavar='DIR', action='append', default=[], dest='package_dirs',
                        help="a folder holding the packages of the URDF's package:// mesh URIs (searched before "
                             'AMENT_PREFIX_PATH and ROS_PACKAGE_PATH; repeatable)')
    parser.add_argument('--srdf', metavar='ROBOT.srdf',
                        help='semantic description whose <disable_collisions> link pairs are not checked for '
                             "self-collision (MoveIt's convention)")
    parser.add_argument('--json', action='store_true', help='print the whole result as JSON')
    batch.add_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Solve and print; exit status 0 when every set is solved, 3 when one has no solution."""
    batch.check_options(args)
    params = SolverParams.from_settings({setting.name: getattr(args, setting.name) for setting in SOLVER_SETTINGS})
    hierarchy = [j.strip() for j in args.hierarchy.split(',')] if args.hierarchy else None
    spec = batch.SolverSpec.of(args.robot, args.hand, args.examples, hierarchy, params)
    spec = dataclasses.replace(spec, package_dirs=tuple(str(Path(d).resolve()) for d in args.package_dirs),
                               srdf=str(Path(args.srdf).resolve()) if args.srdf and Path(args.srdf).exists()
                               else args.srdf)
    robot = spec.load_robot()
    for note in getattr(getattr(robot, 'collision', None), 'notes', ()):
        print(f'warning: collision check: {note}', file=sys.stderr)
    if not batch.is_batch(args.contacts):
        contacts = inputs.read_contacts(args.contacts, robot)
        from grasp_ik_ros.core.contacts import ignored_inputs

        for line in ignored_inputs(contacts):  # an unusable contour, centre of mass or shape: solved without it
            print(f'warning: {line}', file=sys.stderr)
        if 'obstacles_note' in contacts.meta:
            print(f'warning: {contacts.meta["obstacles_note"]}', file=sys.stderr)
    solver, report = spec.load_solver(robot)
    for warning in report.warnings:
        print(f'warning: {warning}', file=sys.stderr)
    for note in report.notes:
        if note.startswith('cold start'):
            print(f'note: {note}', file=sys.stderr)
    if batch.is_batch(args.contacts):
        return batch.run(args, spec, robot, solver)
    try:
        result = solver.solve(contacts)
    except GraspIKError as exc:
        if args.json:
            print(json.dumps({'success': False, 'reason': str(exc)}, indent=2))
            return 3
        raise
    if args.json:
        print(json.dumps(batch.answer_of(result, contacts), indent=2))
    else:
        print(result.summary())
        if result.success:
            for name, value in result.joints.items():
                print(f'  {name:16s} {value: .6f}')
        for note in plain_notes(result, contacts):
            print(f'note: {note}')
    return 0 if result.success else 3


def plain_notes(result, contacts) -> list[str]:
    """The answer's notes for the plain output: the solver's (a cold start, a clamped T, ...), the inputs ignored."""
    notes = [str(note) for note in result.stats.get('notes', ())]
    for key in ('contour', 'com', 'shape', 'obstacles_note'):
        value = contacts.meta.get(key)
        if isinstance(value, str) and value.startswith('ignored'):
            notes.append(f'{key.removesuffix("_note")} {value}')
    return notes
