"""The ``grasp-ik`` command: one top-level parser and a registry of subcommands.

A subcommand lives in its own module, which defines ``add_arguments(parser)`` (its options) and
``run(args) -> int`` (its exit status), and is registered in :data:`COMMANDS`. Such a module must
be cheap to import: heavy imports (matplotlib, the solver) go inside ``run``.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from grasp_ik_ros import __version__
from grasp_ik_ros.errors import GraspIKError

PROG = 'grasp-ik'

#: Subcommands: name -> (module with ``add_arguments`` and ``run``, one-line help).
COMMANDS: dict[str, tuple[str, str]] = {
    'solve': ('grasp_ik_ros.cli.solve', 'solve one contact set (JSON) with the examples of a bag'),
    'record': ('grasp_ik_ros.cli.record', 'let the simulated demonstrator grasp random objects; write an examples bag'),
    'show': ('grasp_ik_ros.cli.show', 'draw examples of a bag (object, hand, contacts, normals) to a PNG'),
}


def build_parser() -> argparse.ArgumentParser:
    """Build the parser of ``grasp-ik`` with every registered subcommand.

    Returns:
        The top-level parser; the chosen subcommand's module is in ``args.command_module``.
    """
    parser = argparse.ArgumentParser(
        prog=PROG,
        description='Grasp inverse kinematics by imitation: solve, record and show grasps (no ROS needed).',
    )
    parser.add_argument('--version', action='version', version=f'%(prog)s {__version__}')
    subparsers = parser.add_subparsers(dest='command', metavar='COMMAND', title='commands')
    for name, (module_name, help_text) in COMMANDS.items():
        module = importlib.import_module(module_name)
        sub = subparsers.add_parser(name, help=help_text, description=help_text)
        module.add_arguments(sub)
        sub.set_defaults(command_module=module)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``grasp-ik``.

    Args:
        argv: arguments without the program name; None reads ``sys.argv[1:]``.

    Returns:
        The exit status: 0 on success, 1 when the input was refused or a file could not be read or
        written (the reason is one line on standard error), 2 on a usage error, 130 when interrupted.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    module = getattr(args, 'command_module', None)
    if module is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(module.run(args) or 0)
    except GraspIKError as exc:
        print(f'{PROG} {args.command}: error: {exc}', file=sys.stderr)
        return 1
    except OSError as exc:  # a file the command's own checks did not see coming (a disk full, ...)
        where = f': {exc.filename}' if exc.filename else ''
        print(f'{PROG} {args.command}: error: {exc.strerror or exc}{where}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f'{PROG} {args.command}: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
