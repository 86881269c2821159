"""An independent collision reference for the tests: the URDF's own collision meshes (not hulls), sampled.

Link poses come from yourdfpy, the geometry from the URDF read again here with ElementTree and
trimesh (meshes as they are, primitives as trimesh's), each sampled on its surface; depths are
measured against boxes analytically and against closed shapes with ``Shape.contains`` /
``Shape.closest``. Nothing here uses python-fcl or the package's collision module.
"""

from __future__ import annotations

import io
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import trimesh
import yourdfpy

from grasp_ik_ros.robots.urdf.description import transform

#: Surface samples per geometry.
SAMPLES = 400


def _resolve(uri: str, share: Path) -> Path:
    assert uri.startswith('package://'), uri
    return share / uri[len('package://'):]


class Reference:
    """Sampled collision surfaces of a URDF, placed by yourdfpy."""

    def __init__(self, urdf_text: str, share: Path, base: str):
        self.base = base
        self.urdf = yourdfpy.URDF.load(io.StringIO(urdf_text), build_scene_graph=True, load_meshes=False)
        rng = np.random.default_rng(0)
        self.parts: list[tuple[str, np.ndarray, np.ndarray]] = []  # (link, T_link_geom, points)
        for link in ET.fromstring(urdf_text).findall('link'):
            for col in link.findall('collision'):
                origin = col.find('origin')
                xyz = [float(v) for v in (origin.get('xyz', '0 0 0') if origin is not None else '0 0 0').split()]
                rpy = [float(v) for v in (origin.get('rpy', '0 0 0') if origin is not None else '0 0 0').split()]
                g = col.find('geometry')
                if g.find('mesh') is not None:
                    mesh = trimesh.load(str(_resolve(g.find('mesh').get('filename'), share)), force='mesh')
                    scale = g.find('mesh').get('scale')
                    if scale:
                        mesh.apply_scale([float(v) for v in scale.split()])
                elif g.find('box') is not None:
                    mesh = trimesh.creation.box([float(v) for v in g.find('box').get('size').split()])
                elif g.find('sphere') is not None:
                    mesh = trimesh.creation.icosphere(3, float(g.find('sphere').get('radius')))
                else:
                    c = g.find('cylinder')
                    mesh = trimesh.creation.cylinder(float(c.get('radius')), float(c.get('length')), sections=48)
                pts, _ = trimesh.sample.sample_surface(mesh, SAMPLES, seed=int(rng.integers(1 << 30)))
                self.parts.append((link.get('name'), transform(xyz, rpy), np.vstack([mesh.vertices, pts])))

    def points(self, joints: dict) -> list[tuple[str, np.ndarray]]:
        """Each collision geometry's sampled points in the base frame for named joint values."""
        self.urdf.update_cfg(joints)
        out = []
        for link, local, pts in self.parts:
            t = self.urdf.get_transform(link, self.base) @ local
            out.append((link, pts @ t[:3, :3].T + t[:3, 3]))
        return out


def box_depth(points: np.ndarray, size, pose: np.ndarray) -> float:
    """How deep (m) the deepest point is inside a box at ``pose`` (negative: all outside)."""
    local = (points - pose[:3, 3]) @ pose[:3, :3]
    inside = 0.5 * np.asarray(size) - np.abs(local)
    return float(np.max(np.min(inside, axis=1)))


def shape_depth(points: np.ndarray, shape) -> float:
    """How deep (m) the deepest point is inside a closed Shape (0 when none is inside)."""
    inside = shape.contains(points)
    if not np.any(inside):
        return 0.0
    _closest, _normals, dist = shape.closest(points[inside])
    return float(np.max(dist))
