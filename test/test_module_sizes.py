"""Every module of the package reads in one sitting: none over 800 lines (one idea a room)."""

from pathlib import Path

import pytest

import grasp_ik_ros

PACKAGE = Path(grasp_ik_ros.__file__).parent
MODULES = sorted(PACKAGE.rglob('*.py'))
MAX_LINES = 800


def test_the_walk_sees_every_sub_package():
    folders = {p.parent.relative_to(PACKAGE).parts[0] for p in MODULES if p.parent != PACKAGE}
    assert {'core', 'ros', 'bags', 'robots', 'sim', 'bench', 'cli', 'evaluation'} <= folders
    assert any(p.parent.name == 'preferences' for p in MODULES)


@pytest.mark.parametrize('path', MODULES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_module_is_at_most_800_lines(path):
    lines = len(path.read_text().splitlines())
    assert lines <= MAX_LINES, f'{path.relative_to(PACKAGE)} has {lines} lines; split it (at most {MAX_LINES})'
