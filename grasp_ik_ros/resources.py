"""Find the files shipped with the package (config, robot description, example bags).

The same call works in every way the package can be installed:

- a source checkout or ``pip install -e .``: the code is imported from
  ``<root>/grasp_ik_ros/`` and the files are at ``<root>/config``, ``<root>/urdf``,
  ``<root>/examples`` (``<root>`` holds ``package.xml`` and ``setup.py``);
- a colcon install (``install/grasp_ik_ros/lib/python3.X/site-packages/grasp_ik_ros/``, or a
  merged install): the files are in ``<prefix>/share/grasp_ik_ros``, found by walking up from
  this file to ``<prefix>``, or through ``ament_index_python`` when ``AMENT_PREFIX_PATH`` is set;
- a non-editable ``pip install``: ``data_files`` go to ``<prefix>/share/grasp_ik_ros``, found the
  same way (``<prefix>`` is ``sys.prefix`` for a venv, or the ``--prefix``/``--user`` base).

Candidates are tried in that order; the first directory whose ``package.xml`` names this package
wins, so the files always come from the same place as the code that asks for them. Nothing from
ROS is imported at module import time.
"""

from __future__ import annotations

import os
import site
import sys
import sysconfig
from collections.abc import Iterator
from pathlib import Path

from grasp_ik_ros.errors import GraspIKError

PACKAGE_NAME = 'grasp_ik_ros'

#: Relative path (inside the share directory) of the shipped robot description.
ROBOT_DESCRIPTION = 'urdf/scara_gripper.urdf'
#: Relative path of the shipped ROS 2 parameters file of ``grasp_ik_node``.
PARAMS_FILE = 'config/grasp_ik.yaml'
#: Relative path of the shipped default example bag (a rosbag2 directory).
EXAMPLES_BAG = 'examples/default_examples'

_PACKAGE_DIR = Path(__file__).resolve().parent


class ResourceNotFoundError(FileNotFoundError, GraspIKError):
    """A shipped file or the package's share directory cannot be found.

    It is a :class:`FileNotFoundError` (an installation problem) and a
    :class:`~grasp_ik_ros.errors.GraspIKError`, so either ``except`` catches it.
    """


def _is_share_dir(path: Path) -> bool:
    """Whether ``path`` holds the ``package.xml`` of this package.

    Args:
        path: candidate directory.

    Returns:
        True when ``path/package.xml`` exists and names ``grasp_ik_ros``.
    """
    manifest = path / 'package.xml'
    try:
        return manifest.is_file() and f'<name>{PACKAGE_NAME}</name>' in manifest.read_text(encoding='utf-8')
    except OSError:
        return False


def _ament_share_dir() -> Path | None:
    """The share directory that ``ament_index_python`` reports, if it can.

    Returns:
        The share directory of ``grasp_ik_ros`` in the ament index of ``AMENT_PREFIX_PATH``, or None
        when the variable is unset, ``ament_index_python`` is not installed or the package is not
        in the index.
    """
    if not os.environ.get('AMENT_PREFIX_PATH'):
        return None
    try:
        from ament_index_python.packages import get_package_share_directory
    except ImportError:
        return None
    try:
        return Path(get_package_share_directory(PACKAGE_NAME))
    except (LookupError, ValueError, OSError):
        return None


def _interpreter_prefixes() -> list[Path]:
    """Data prefixes of the running interpreter (venv, system, user base).

    Returns:
        ``sys.prefix``, ``sysconfig``'s data path and the user base, in that order.
    """
    prefixes = [Path(sys.prefix), Path(sysconfig.get_paths()['data'])]
    user_base = site.getuserbase() if hasattr(site, 'getuserbase') else site.USER_BASE
    if user_base:
        prefixes.append(Path(user_base))
    return prefixes


def _candidates() -> Iterator[tuple[str, Path]]:
    """Every place a share directory may be, in the order they are tried.

    Lazy, so ``ament_index_python`` is imported only when the earlier places fail.

    Yields:
        ``(how it was found, directory)`` pairs.
    """
    yield 'source checkout or pip install -e', _PACKAGE_DIR.parent
    for prefix in _PACKAGE_DIR.parents:
        yield 'install prefix above the code', prefix / 'share' / PACKAGE_NAME
    ament = _ament_share_dir()
    if ament is not None:
        yield 'ament index (AMENT_PREFIX_PATH)', ament
    for prefix in _interpreter_prefixes():
        yield 'interpreter prefix', prefix / 'share' / PACKAGE_NAME


def share_dir() -> Path:
    """The directory that holds the package's shipped files.

    In a source checkout (or ``pip install -e``) it is the repository root; in a colcon or pip
    install it is ``<prefix>/share/grasp_ik_ros``.

    Returns:
        An absolute directory containing ``package.xml`` of ``grasp_ik_ros`` and the ``config/``,
        ``urdf/`` and ``examples/`` folders.

    Raises:
        ResourceNotFoundError: no candidate holds this package's ``package.xml``; the message lists
            every place looked at.
    """
    looked: dict[Path, str] = {}
    for how, path in _candidates():
        if path in looked:
            continue
        looked[path] = how
        if _is_share_dir(path):
            return path.resolve()
    listing = '\n'.join(f'  - {path} ({how})' for path, how in looked.items())
    raise ResourceNotFoundError(
        f'cannot find the share directory of {PACKAGE_NAME} (a folder with its package.xml). '
        f'Looked in:\n{listing}\n'
        'Install the package (pip install ., or colcon build and source install/setup.bash), '
        'or run from a source checkout.'
    )


def share_file(relative_path: str | os.PathLike[str]) -> Path:
    """A shipped file or directory, by its path relative to the share directory.

    Args:
        relative_path: e.g. ``'urdf/scara_gripper.urdf'`` or ``'examples/default_examples'``.

    Returns:
        The absolute path; it exists.

    Raises:
        ResourceNotFoundError: the share directory cannot be found, or it has no such entry.
        ValueError: ``relative_path`` is absolute or leaves the share directory.
    """
    relative = Path(relative_path)
    if relative.is_absolute() or '..' in relative.parts:
        raise ValueError(
            f'relative_path must be relative and stay inside the share directory, got {relative_path!r}'
        )
    base = share_dir()
    path = base / relative
    if not path.exists():
        raise ResourceNotFoundError(f'{PACKAGE_NAME} ships no {relative.as_posix()!r}: {path} does not exist')
    return path


def default_robot_description() -> Path:
    """The shipped robot description.

    Returns:
        Path of ``urdf/scara_gripper.urdf`` in the share directory.

    Raises:
        ResourceNotFoundError: the file is not installed.
    """
    return share_file(ROBOT_DESCRIPTION)


def default_params_file() -> Path:
    """The shipped ROS 2 parameters file of ``grasp_ik_node``.

    Returns:
        Path of ``config/grasp_ik.yaml`` in the share directory.

    Raises:
        ResourceNotFoundError: the file is not installed.
    """
    return share_file(PARAMS_FILE)


def default_examples_bag() -> Path:
    """The shipped default example bag.

    Returns:
        Path of the rosbag2 directory ``examples/default_examples`` in the share directory.

    Raises:
        ResourceNotFoundError: the bag is not installed.
    """
    return share_file(EXAMPLES_BAG)
