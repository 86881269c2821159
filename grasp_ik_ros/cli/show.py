"""``grasp-ik show``: draw examples of a bag (object, palm, fingers, contacts, normals) to a picture.

``--answer ANSWER.json --contacts CONTACTS.json`` draws a solve answer (``grasp-ik solve --json``)
instead of a bag. For a spatial robot (``--robot panda``, ``--robot ur5_allegro``, or ``--robot URDF
--hand HAND.yaml``) the pictures are 3-D (:mod:`grasp_ik_ros.sim.plotting3d`: the object's mesh, the arm and fingers
as segments, contacts and normals).

The picture is written under a temporary name beside ``--out`` and renamed into place, so ``--out``
never holds half a picture; what is refused (a format matplotlib cannot write, a folder as ``--out``,
a picture of more than :data:`MAX_PIXELS`) is refused before the bag is read.
"""

from __future__ import annotations

import argparse

from grasp_ik_ros.cli import inputs

#: Most examples drawn in one picture.
MAX_PICTURES = 100
#: Resolution range (dots per inch).
DPI_RANGE = (10, 600)
#: Largest picture (pixels).
MAX_PIXELS = 50_000_000
#: The size (inches) of one drawing in the grid of :func:`grasp_ik_ros.sim.plotting.draw_examples`.
DRAWING_INCHES = (3.6, 3.9)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``grasp-ik show``."""
    parser.add_argument('bag', metavar='BAG', nargs='?', help='examples bag (or folder of bags)')
    parser.add_argument('--answer', metavar='ANSWER.json',
                        help='draw a solve answer instead of a bag (the JSON of grasp-ik solve --json), with '
                             '--contacts')
    parser.add_argument('--contacts', metavar='CONTACTS.json', help="the answer's contacts document (with its shape)")
    parser.add_argument('--index', '-i', type=int, nargs='+', action='extend', metavar='I',
                        help='example indices, 0-based in the loaded order (repeatable; default: 0); '
                             f'several make a grid (at most {MAX_PICTURES})')
    parser.add_argument('--out', required=True, metavar='PNG',
                        help='picture to write (.png; .svg, .pdf and the other formats of matplotlib work too)')
    parser.add_argument('--columns', type=int, default=3, help='pictures per row (default 3)')
    parser.add_argument('--dpi', type=int, default=110,
                        help=f'resolution, {DPI_RANGE[0]}..{DPI_RANGE[1]} (default 110)')
    parser.add_argument('--robot', metavar='URDF', help=inputs.ROBOT_HELP + ' (3-D pictures for a spatial robot)')
    parser.add_argument('--hand', metavar='HAND.yaml', help='hand description of a URDF robot (3-D pictures)')


def run(args: argparse.Namespace) -> int:
    """Load the bag, draw the chosen examples, write the picture; exit status 0 on success."""
    import os
    import tempfile
    from pathlib import Path

    from grasp_ik_ros.bags.reader import load_examples
    from grasp_ik_ros.errors import InvalidParameterError
    from grasp_ik_ros.sim.plotting import draw_examples
    from grasp_ik_ros.sim.plotting3d import draw_examples_3d

    idx = list(args.index) if args.index else [0]
    out = Path(args.out)
    check_options(out, idx, args.columns, args.dpi)
    if (args.bag is None) == (args.answer is None) or (args.answer is None) != (args.contacts is None):
        raise InvalidParameterError('give a BAG, or --answer ANSWER.json with --contacts CONTACTS.json')
    robot = inputs.load_cli_robot(args.robot, args.hand)
    if robot.spatial:
        draw_examples = draw_examples_3d  # noqa: F811 - a spatial robot's grasps are drawn in 3-D
    if args.answer is not None:
        exs = [answer_example(args.answer, args.contacts, robot)]
        args.bag = args.answer
    else:
        report = load_examples(args.bag, robot)
        for warning in report.warnings:
            print(f'warning: {warning}')
        exs = report.examples
    bad = [i for i in idx if not 0 <= i < len(exs)]
    if bad:
        raise InvalidParameterError(f'--index {bad[:10]} out of range: {args.bag} has {len(exs)} examples '
                                    f'(indices 0..{len(exs) - 1})')
    try:
        handle, temporary = tempfile.mkstemp(prefix=f'.{out.stem}.', suffix=out.suffix, dir=out.parent)
        os.close(handle)
    except OSError as exc:
        raise InvalidParameterError(f'cannot write {out}: {exc.strerror or exc}') from None
    try:
        draw_examples([exs[i] for i in idx], robot, temporary, columns=args.columns, dpi=args.dpi)
        os.replace(temporary, out)
    except OSError as exc:
        raise InvalidParameterError(f'cannot write {out}: {exc.strerror or exc}') from None
    finally:
        if os.path.exists(temporary):
            os.unlink(temporary)
    print(f'wrote {out} ({len(idx)} of the {len(exs)} examples of {args.bag})')
    return 0


def answer_example(answer_path: str, contacts_path: str, robot):
    """A solve answer (``grasp-ik solve --json``) and its contacts as an :class:`Example` to draw.

    Raises:
        InvalidParameterError: the answer is unreadable, failed, or does not fit the robot.
    """
    import json
    from pathlib import Path

    from grasp_ik_ros.cli.inputs import read_contacts
    from grasp_ik_ros.core.example import Example, ExampleSource
    from grasp_ik_ros.errors import InvalidParameterError

    try:
        answer = json.loads(Path(answer_path).read_text())
    except (OSError, ValueError) as exc:
        raise InvalidParameterError(f'--answer {answer_path}: cannot read the JSON answer ({exc})') from None
    if not isinstance(answer, dict) or not answer.get('success') or not isinstance(answer.get('joints'), dict):
        raise InvalidParameterError(f'--answer {answer_path}: not a successful answer of grasp-ik solve --json '
                                    '(it needs "success": true, "joints" and "assignment")')
    missing = [n for n in robot.joint_names if n not in answer['joints']]
    if missing:
        raise InvalidParameterError(f'--answer {answer_path}: its joints lack {missing}: an answer for another robot?')
    contacts = read_contacts(contacts_path, robot)
    assignment = tuple(int(a) for a in answer.get('assignment', ()))
    if sorted(assignment) != list(range(contacts.n)):
        raise InvalidParameterError(f'--answer {answer_path}: assignment {list(assignment)} does not fit the '
                                    f'{contacts.n} contacts of {contacts_path}')
    joints = {n: float(answer['joints'][n]) for n in robot.joint_names}
    example = answer.get('example') or {}
    source = ExampleSource('answer', str(example.get('object_name', '')), str(example.get('object_class', '')))
    extra = {'grasp_type': f'answer ({answer.get("mode", "?")})', 'approach': f'like {example.get("id", "?")}'}
    if robot.spatial:
        extra['arm_posture'] = robot.posture(robot.vector(joints))
    return Example(contacts, assignment, joints, source, extra)


def check_options(out, indices: list[int], columns: int, dpi: int) -> None:
    """Refuse options that cannot make a picture, before any work.

    Raises:
        InvalidParameterError: the reason, and what would be valid.
    """
    from matplotlib.figure import Figure

    from grasp_ik_ros.errors import InvalidParameterError

    if columns < 1 or not DPI_RANGE[0] <= dpi <= DPI_RANGE[1]:
        raise InvalidParameterError(f'--columns must be >= 1 and --dpi in {DPI_RANGE[0]}..{DPI_RANGE[1]}, got '
                                    f'{columns} and {dpi}')
    if len(indices) > MAX_PICTURES:
        raise InvalidParameterError(f'--index gives {len(indices)} examples; one picture draws at most '
                                    f'{MAX_PICTURES}: make several pictures')
    cols = min(columns, len(indices))
    rows = -(-len(indices) // cols)
    width, height = DRAWING_INCHES[0] * cols * dpi, DRAWING_INCHES[1] * rows * dpi
    if width * height > MAX_PIXELS:
        raise InvalidParameterError(f'the picture would be {width:.0f} x {height:.0f} pixels, more than '
                                    f'{MAX_PIXELS / 1e6:g} megapixels: lower --dpi or draw fewer examples')
    formats = Figure().canvas.get_supported_filetypes()
    if out.is_dir():
        raise InvalidParameterError(f'--out {out} is a folder: give a file name such as {out / "examples.png"}')
    if out.suffix.lstrip('.').lower() not in formats:
        raise InvalidParameterError(f'--out {out}: the suffix picks the format; give one of '
                                    f'{", ".join("." + f for f in sorted(formats))}')
    if not out.parent.is_dir():
        raise InvalidParameterError(f'cannot write {out}: the folder {out.parent} does not exist')
