"""Mesh URIs of a URDF resolved the ROS way: ``package://``, ``file://`` and plain paths.

``package://PKG/REL`` is looked up, in this order, in

1. the package folders given (``--package-dir DIR`` of the CLI, the node's ``package_dirs``
   parameter): ``DIR/PKG``, or ``DIR`` itself when its name is ``PKG``;
2. the ament index: ``PREFIX/share/PKG`` for each ``PREFIX`` of ``AMENT_PREFIX_PATH``;
3. ``ROS_PACKAGE_PATH`` (ROS 1's): ``DIR/PKG`` or ``DIR`` named ``PKG``;
4. the folders above the URDF file: the first one named ``PKG`` (a URDF inside its own package).

``file:///abs/path`` is that path; a URI without a scheme is relative to the URDF's folder (the
working directory for a URDF given as XML text). Every miss is an :class:`UnresolvedUri` naming
the URI and the places searched.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from urllib.parse import unquote, urlparse

from grasp_ik_ros.errors import RobotDescriptionError


class UnresolvedUri(RobotDescriptionError):
    """A mesh URI that names no readable file."""


def _env_dirs(name: str) -> list[Path]:
    return [Path(p) for p in os.environ.get(name, '').split(os.pathsep) if p]


def package_roots(package_dirs: Sequence[str | Path] = ()) -> list[tuple[str, Path]]:
    """Where ``package://`` looks, in order: ``(kind, folder)`` with kind 'dir', 'ament' or 'ros'."""
    roots = [('dir', Path(d).expanduser()) for d in package_dirs]
    roots += [('ament', p / 'share') for p in _env_dirs('AMENT_PREFIX_PATH')]
    roots += [('ros', p) for p in _env_dirs('ROS_PACKAGE_PATH')]
    return roots


def find_package(name: str, package_dirs: Sequence[str | Path] = ()) -> Path | None:
    """The folder of package ``name`` (see the module docstring), or None."""
    for _kind, root in package_roots(package_dirs):
        if root.name == name and root.is_dir():
            return root
        candidate = root / name
        if candidate.is_dir():
            return candidate
    return None


def resolve_uri(uri: str, base_dir: Path | None = None, package_dirs: Sequence[str | Path] = ()) -> Path:
    """The file a URDF's mesh ``filename`` names.

    Raises:
        UnresolvedUri: an unknown scheme, a package that is not found, or a file that does not exist.
    """
    parsed = urlparse(uri)
    if parsed.scheme == 'package':
        package = parsed.netloc
        folder = find_package(package, package_dirs)
        if folder is None and base_dir is not None:
            folder = next((p for p in (base_dir, *base_dir.parents) if p.name == package), None)
        if folder is None:
            searched = [str(d) for d in package_dirs] or ['no --package-dir']
            raise UnresolvedUri(
                f'{uri}: package {package!r} not found (searched --package-dir {", ".join(searched)}, '
                f'AMENT_PREFIX_PATH share/, ROS_PACKAGE_PATH); give --package-dir DIR (the folder that holds '
                f'{package}/) or the node parameter package_dirs')
        path = folder / unquote(parsed.path).lstrip('/')
    elif parsed.scheme == 'file':
        path = Path(unquote(parsed.path))
    elif parsed.scheme == '' or (len(parsed.scheme) == 1 and os.name == 'nt'):
        path = Path(uri).expanduser()
        if not path.is_absolute():
            path = (base_dir or Path.cwd()) / path
    else:
        raise UnresolvedUri(f'{uri}: unsupported URI scheme {parsed.scheme!r}; valid: package://, file://, '
                            'or a path relative to the URDF')
    if not path.is_file():
        raise UnresolvedUri(f'{uri}: {path} does not exist')
    return path
