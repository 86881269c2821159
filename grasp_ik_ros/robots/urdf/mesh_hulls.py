"""The convex hulls of a URDF's collision meshes, read with trimesh and kept in the package's disk cache.

A link's ``<mesh>`` (STL, DAE, OBJ, ...) is checked as its convex hull (:mod:`.collision`). Reading
the file and computing the hull need trimesh and scipy's qhull, whose import alone is most of a
robot's load (measured, the Franka Panda: 0.8-2.8 s of a 1.4-4 s load, the hulls themselves a few
ms). :func:`mesh_hull` keeps each hull in :mod:`grasp_ik_ros.cache` keyed by a SHA-1 of the file's
bytes, the scale and :data:`VERSION`, so a process that loads the same robot again imports neither.
"""

from __future__ import annotations

import hashlib
import importlib
from pathlib import Path

import numpy as np

from grasp_ik_ros import cache
from grasp_ik_ros.errors import MissingDependencyError, RobotDescriptionError

__all__ = ['hull', 'mesh_hull']

#: The cache's name for these entries.
KIND = 'hull'
#: Bumped when what is cached (the hull's definition) changes.
VERSION = b'hull-1'
#: Hulls kept in the cache (a robot has a few dozen meshes).
MAX_FILES = 256


def collision_library(module: str):
    """The collision check's library ``module`` (``fcl``, ``trimesh``) imported, or one clear error.

    Raises:
        MissingDependencyError: it is not installed (a ROS workspace installs the pip dependencies by hand).
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingDependencyError(
            f'the collision check of a URDF robot with <collision> elements needs {PYPI_NAMES.get(module, module)}, '
            f'which cannot be imported ({exc}): pip install python-fcl trimesh pycollada (the pins are in '
            'requirements.txt), or give the robot a URDF without <collision> elements (no collision check)') from None


#: The PyPI names of the collision check's modules.
PYPI_NAMES = {'fcl': 'python-fcl', 'trimesh': 'trimesh'}


def hull(vertices: np.ndarray, where: str):
    """The trimesh convex hull of ``vertices`` (at least a tetrahedron); RobotDescriptionError when it is flat."""
    trimesh = collision_library('trimesh')

    try:
        out = trimesh.Trimesh(vertices=vertices, process=False).convex_hull
    except Exception as exc:  # qhull refuses flat or degenerate point sets
        raise RobotDescriptionError(f'{where}: no convex hull ({str(exc).splitlines()[0][:80]})') from None
    if len(out.faces) < 4 or not out.volume > 0.0:
        raise RobotDescriptionError(f'{where}: the mesh is flat (no volume)')
    return out


def mesh_hull(path: Path, uri: str, scale, where: str) -> tuple[np.ndarray, np.ndarray]:
    """``(vertices (k, 3), faces (f, 3))`` of the convex hull of the mesh file at ``path``, scaled.

    Raises:
        RobotDescriptionError: the file cannot be read as a mesh, has no usable vertices, or is flat
            (the message names ``where`` and ``uri``).
    """
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise RobotDescriptionError(f'{where}: {uri} cannot be read: {exc.strerror or exc}') from None
    scale = np.asarray(scale, dtype=float)
    key = hashlib.sha1(VERSION + scale.tobytes() + Path(path).suffix.lower().encode() + data).hexdigest()
    cached = cache.load(KIND, key)
    if cached is not None and {'vertices', 'faces'} <= set(cached):
        return np.asarray(cached['vertices'], dtype=float), np.asarray(cached['faces'], dtype=np.int64)
    trimesh = collision_library('trimesh')

    try:
        loaded = trimesh.load(str(path), force='mesh')
        vertices = np.asarray(loaded.vertices, dtype=float) * scale
    except Exception as exc:  # trimesh raises many kinds on a bad file
        why = str(exc).splitlines()[0][:80] if str(exc) else type(exc).__name__
        raise RobotDescriptionError(f'{where}: {uri} cannot be read as a mesh: {why}') from None
    if len(vertices) < 4 or not np.all(np.isfinite(vertices)):
        raise RobotDescriptionError(f'{where}: {uri} has no usable vertices')
    h = hull(vertices, f'{where}: {uri}')
    verts, faces = np.asarray(h.vertices, dtype=float), np.asarray(h.faces, dtype=np.int64)
    cache.store(KIND, key, MAX_FILES, vertices=verts, faces=faces)
    return verts, faces
