"""``grasp-ik show``: draw examples of a bag (object, palm, fingers, contacts, normals) to a picture.

For a spatial robot (``--robot panda``, ``--robot ur5_allegro``, or ``--robot URDF --hand HAND.yaml``)
the pictures are 3-D (:mod:`grasp_ik_ros.sim.plotting3d`: the object's mesh, the arm and fingers
as segments, contacts and normals).

The picture is written under a temporary name beside ``--out`` and renamed into place, so ``--out``
never holds half a picture; what is refused (a format matplotlib cannot write, a folder as ``--out``,
a picture of more than :data:`MAX_PIXELS`) is refused before the bag is read.
"""

from __future__ import annotations

import argparse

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
    parser.add_argument('bag', metavar='BAG', help='examples bag (or folder of bags)')
    parser.add_argument('--index', '-i', type=int, nargs='+', action='extend', metavar='I',
                        help='example indices, 0-based in the loaded order (repeatable; default: 0); '
                             f'several make a grid (at most {MAX_PICTURES})')
    parser.add_argument('--out', required=True, metavar='PNG',
                        help='picture to write (.png; .svg, .pdf and the other formats of matplotlib work too)')
    parser.add_argument('--columns', type=int, default=3, help='pictures per row (default 3)')
    parser.add_argument('--dpi', type=int, default=110,
                        help=f'resolution, {DPI_RANGE[0]}..{DPI_RANGE[1]} (default 110)')
    parser.add_argument('--robot', metavar='URDF',
                        help='robot description (default: the shipped URDF); "panda" or "ur5_allegro" for the '
                             'example robots (3-D pictures)')
    parser.add_argument('--hand', metavar='HAND.yaml', help='hand description of a URDF robot (3-D pictures)')


def run(args: argparse.Namespace) -> int:
    """Load the bag, draw the chosen examples, write the picture; exit status 0 on success."""
    import os
    import tempfile
    from pathlib import Path

    from grasp_ik_ros.bags.reader import load_examples
    from grasp_ik_ros.cli.record import _robot
    from grasp_ik_ros.errors import InvalidParameterError
    from grasp_ik_ros.sim.plotting import draw_examples
    from grasp_ik_ros.sim.plotting3d import draw_examples_3d

    idx = list(args.index) if args.index else [0]
    out = Path(args.out)
    check_options(out, idx, args.columns, args.dpi)
    robot = _robot(args)
    if robot.spatial:
        draw_examples = draw_examples_3d  # noqa: F811 - a spatial robot's grasps are drawn in 3-D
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
