"""The SCARA package reads in modules of one concern: none too long, each named in the package docstring."""

from pathlib import Path

import pytest

import grasp_ik_ros.robots.scara as scara

PACKAGE = Path(scara.__file__).parent
MODULES = sorted(p for p in PACKAGE.glob('*.py') if p.name != '__init__.py')
MAX_LINES = 800


@pytest.mark.parametrize('path', MODULES, ids=lambda p: p.name)
def test_module_is_at_most_800_lines(path):
    lines = len(path.read_text().splitlines())
    assert lines <= MAX_LINES, f'{path.name} has {lines} lines; split it (at most {MAX_LINES})'


def test_package_docstring_names_every_module():
    missing = [p.stem for p in MODULES if f':mod:`~.{p.stem}`' not in scara.__doc__]
    assert not missing, f'robots/scara/__init__.py does not describe {missing}'
