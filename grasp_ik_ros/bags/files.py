"""Bags on disk: finding the bags of a path, and the checks that make writing one safe."""

from __future__ import annotations

import os
from pathlib import Path

from grasp_ik_ros.bags.topics import STORAGE_SUFFIXES
from grasp_ik_ros.errors import BagError


def find_bags(path) -> list[Path]:
    """The bags at ``path``: a bag directory, a bare ``.mcap``/``.db3`` file, or a folder of bags.

    A folder is searched recursively for directories holding ``metadata.yaml`` (hidden entries,
    such as the temporary bags of a writer, are skipped). Loose storage files are read only when
    given directly.

    Raises:
        BagError: nothing there, not a bag, a bag directory without ``metadata.yaml``, or no bags.
    """
    path = Path(path)
    if not path.exists():
        raise BagError(f'no such bag or folder: {path}')
    if path.is_file():
        if path.name == 'metadata.yaml':
            return [path.parent]
        if path.suffix in STORAGE_SUFFIXES:
            return [path]
        raise BagError(f'{path} is not a bag: give a rosbag2 bag directory (with metadata.yaml), '
                       'a .mcap or .db3 file, or a folder of bags')
    if (path / 'metadata.yaml').is_file():
        return [path]
    bags: list[Path] = []
    _scan(path, bags)
    if not bags:
        raise BagError(f'{path} holds no rosbag2 bags (directories with metadata.yaml)')
    return bags


def _scan(folder: Path, bags: list[Path]) -> None:
    entries = sorted(folder.iterdir(), key=lambda p: p.name)
    storage_files = [p for p in entries if p.is_file() and p.suffix in STORAGE_SUFFIXES]
    if storage_files:
        names = ', '.join(p.name for p in storage_files)
        raise BagError(f'bag {folder} is incomplete: it holds {names} but no metadata.yaml (was the '
                       'recording interrupted?); `ros2 bag reindex` can rebuild it, or give the storage '
                       'file itself')
    for entry in entries:
        if entry.name.startswith('.') or not entry.is_dir():
            continue
        if (entry / 'metadata.yaml').is_file():
            bags.append(entry)
        elif not entry.is_symlink():
            _scan(entry, bags)


def check_target(path: Path, force: bool) -> None:
    """Refuse to write a bag at ``path`` unless it is free, or (``force``) an existing bag directory.

    Raises:
        BagError: ``path`` has a storage suffix, exists without ``force``, or is not a bag directory.
    """
    if path.suffix in STORAGE_SUFFIXES:
        raise BagError(f'cannot write bag {path}: a rosbag2 bag is a directory; give its name without the '
                       f'{path.suffix} suffix (the storage file inside is named after it)')
    if os.path.lexists(path):
        if not force:
            raise BagError(f'cannot write bag {path}: it exists already; refusing to overwrite it '
                           '(use --force, or force=True, to replace it)')
        if not path.is_dir() or path.is_symlink() or not (path / 'metadata.yaml').is_file():
            raise BagError(f'cannot replace {path}: it is not a rosbag2 bag directory (no metadata.yaml); '
                           'refusing to delete it even with --force: remove or rename it yourself')


def fsync_tree(root: Path) -> None:
    """Flush every file under ``root``, ``root`` itself and its parent to the disk."""
    for path in sorted(root.rglob('*')):
        if path.is_file():
            with open(path, 'rb') as handle:
                os.fsync(handle.fileno())
    for path in (root, root.parent):
        try:
            fd = os.open(path, os.O_RDONLY)
        except OSError:
            continue
        try:
            os.fsync(fd)
        except OSError:
            pass
        finally:
            os.close(fd)
