"""The package's disk cache: derived data a process would otherwise compute again at every start.

Two users: the examples' features (:mod:`grasp_ik_ros.bags.feature_cache`) and the convex hulls of
a robot's collision meshes (:mod:`grasp_ik_ros.robots.urdf.collision`). Each entry is one ``.npz``
file named by a SHA-1 of everything it is computed from, so an entry is never stale; a file that
cannot be read is ignored by the caller (and replaced), a folder that cannot be written leaves the
data computed. Files are written atomically (a temporary file renamed): processes that start
together cannot corrupt them. Each kind keeps its :data:`MAX_FILES` newest files.

``GRASP_IK_CACHE_DIR`` sets the folder (default ``$XDG_CACHE_HOME/grasp_ik_ros``, else
``~/.cache/grasp_ik_ros``); an empty value turns the cache off.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

__all__ = ['ENV', 'MAX_FILES', 'cache_dir', 'load', 'store']

#: The environment variable naming the cache folder ('' turns the cache off).
ENV = 'GRASP_IK_CACHE_DIR'
#: Files kept per kind (the most recently written).
MAX_FILES = 32


def cache_dir() -> Path | None:
    """The cache folder (module docstring); None when the cache is off."""
    if ENV in os.environ:
        value = os.environ[ENV].strip()
        return Path(value) if value else None
    base = os.environ.get('XDG_CACHE_HOME') or os.path.join(os.path.expanduser('~'), '.cache')
    return Path(base) / 'grasp_ik_ros'


def _path(kind: str, key: str) -> Path | None:
    folder = cache_dir()
    return None if folder is None else folder / f'{kind}_{key}.npz'


def load(kind: str, key: str) -> dict[str, np.ndarray] | None:
    """The arrays of an entry, or None (the cache off, no entry, or a file that cannot be read)."""
    path = _path(kind, key)
    if path is None:
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            return {name: data[name] for name in data.files}
    except Exception:  # noqa: BLE001 - no file, or a file that is not ours: the caller computes the data
        return None


def store(kind: str, key: str, max_files: int | None = None, **arrays: np.ndarray) -> None:
    """Write an entry atomically and keep the kind's ``max_files`` newest (default :data:`MAX_FILES`); never raises."""
    path = _path(kind, key)
    if path is None:
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f'.{kind}_', suffix='.npz', dir=path.parent)
        try:
            with os.fdopen(fd, 'wb') as fh:
                np.savez(fh, **arrays)
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
        files = sorted(path.parent.glob(f'{kind}_*.npz'), key=lambda f: f.stat().st_mtime, reverse=True)
        for old in files[MAX_FILES if max_files is None else max_files:]:
            old.unlink(missing_ok=True)
    except OSError:
        pass
