"""The part of an SRDF (MoveIt's semantic description) the collision check reads: ``<disable_collisions>``.

``<disable_collisions link1="a" link2="b" reason="Adjacent"/>`` says the pair is never checked
against each other (MoveIt's convention). Everything else of the SRDF is ignored.
"""

from __future__ import annotations

from pathlib import Path

from grasp_ik_ros.errors import RobotDescriptionError
from grasp_ik_ros.robots.urdf.description import robot_root

#: Largest SRDF read (bytes).
MAX_SRDF_BYTES = 16 * 2**20


def read_srdf_text(source: str | Path) -> tuple[str, str]:
    """``(text, name for messages)`` of an SRDF given as a path or as its XML (text starting with ``<``).

    Raises:
        RobotDescriptionError: a file that does not exist or cannot be read.
    """
    if isinstance(source, str) and source.lstrip().startswith('<'):
        return source, 'the semantic description XML'
    path = Path(source).expanduser()
    if not path.is_file():
        raise RobotDescriptionError(f'SRDF {path} does not exist (give an SRDF file or its XML)')
    try:
        data = path.read_bytes()[:MAX_SRDF_BYTES + 1]
    except OSError as exc:
        raise RobotDescriptionError(f'SRDF {path} cannot be read: {exc.strerror or exc}') from None
    if len(data) > MAX_SRDF_BYTES:
        raise RobotDescriptionError(f'SRDF {path} is larger than {MAX_SRDF_BYTES // 2**20} MiB')
    try:
        return data.decode('utf-8-sig'), str(path)
    except UnicodeDecodeError:
        raise RobotDescriptionError(f'SRDF {path} is not UTF-8 text') from None


def disabled_pairs(source: str | Path) -> frozenset[frozenset[str]]:
    """The link pairs an SRDF disables (each a frozenset of two link names).

    Raises:
        RobotDescriptionError: not XML, a root other than ``<robot>``, or a ``<disable_collisions>``
            without both link names.
    """
    text, where = read_srdf_text(source)
    root = robot_root(text, where, 'an SRDF')
    pairs = set()
    for i, element in enumerate(root.iter('disable_collisions')):
        a, b = element.get('link1'), element.get('link2')
        if not a or not b:
            raise RobotDescriptionError(f'{where}: <disable_collisions> number {i + 1} lacks link1 or link2 '
                                        '(valid: <disable_collisions link1="a" link2="b"/>)')
        pairs.add(frozenset((a, b)))
    return frozenset(pairs)
