"""A robot's collision-mesh hulls come from the disk cache on a second load: the same hulls, no trimesh import."""

import subprocess
import sys

import numpy as np
import pytest

from grasp_ik_ros import cache as disk_cache
from grasp_ik_ros.errors import RobotDescriptionError
from grasp_ik_ros.robots.urdf import mesh_hulls

STL = b'solid t\n' + b''.join(
    b'facet normal 0 0 0\nouter loop\n' + b''.join(b'vertex %g %g %g\n' % v for v in tri) + b'endloop\nendfacet\n'
    for tri in [((0, 0, 0), (1, 0, 0), (0, 1, 0)), ((0, 0, 0), (0, 1, 0), (0, 0, 1)),
                ((0, 0, 0), (0, 0, 1), (1, 0, 0)), ((1, 0, 0), (0, 0, 1), (0, 1, 0))]) + b'endsolid t\n'


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv(disk_cache.ENV, str(tmp_path / 'cache'))
    return tmp_path / 'cache'


def test_a_hull_is_computed_once_and_read_back_the_same(tmp_path, cache, monkeypatch):
    mesh = tmp_path / 'tetra.stl'
    mesh.write_bytes(STL)
    first = mesh_hulls.mesh_hull(mesh, 'tetra.stl', [2.0, 1.0, 1.0], 'link a')
    assert len(list(cache.glob('hull_*.npz'))) == 1
    monkeypatch.setattr(mesh_hulls, 'hull', lambda *a: pytest.fail('computed again'))
    second = mesh_hulls.mesh_hull(mesh, 'tetra.stl', [2.0, 1.0, 1.0], 'link a')
    for a, b in zip(first, second):
        assert np.array_equal(a, b)
    assert first[0][:, 0].max() == pytest.approx(2.0)  # the scale applied


def test_another_scale_or_file_content_is_another_entry(tmp_path, cache):
    mesh = tmp_path / 'tetra.stl'
    mesh.write_bytes(STL)
    mesh_hulls.mesh_hull(mesh, 'tetra.stl', [1.0, 1.0, 1.0], 'link a')
    mesh_hulls.mesh_hull(mesh, 'tetra.stl', [3.0, 3.0, 3.0], 'link a')
    mesh.write_bytes(STL.replace(b'vertex 1 0 0', b'vertex 1.5 0 0'))
    verts, _faces = mesh_hulls.mesh_hull(mesh, 'tetra.stl', [1.0, 1.0, 1.0], 'link a')
    assert verts[:, 0].max() == pytest.approx(1.5)
    assert len(list(cache.glob('hull_*.npz'))) == 3


def test_a_bad_mesh_is_refused_and_nothing_cached(tmp_path, cache):
    mesh = tmp_path / 'bad.stl'
    mesh.write_bytes(b'solid nothing\nendsolid nothing\n')
    with pytest.raises(RobotDescriptionError, match='link b: bad.stl'):
        mesh_hulls.mesh_hull(mesh, 'bad.stl', [1.0, 1.0, 1.0], 'link b')
    assert not list(cache.glob('hull_*.npz'))


def test_a_second_process_loads_the_panda_without_trimesh(cache):
    code = ('import sys; from grasp_ik_ros.robots.urdf.examples import example_robot; '
            "example_robot('panda'); print('trimesh' in sys.modules)")
    env = {**__import__('os').environ, disk_cache.ENV: str(cache)}
    runs = [subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, env=env, timeout=300)
            for _ in range(2)]
    assert [r.returncode for r in runs] == [0, 0], runs[-1].stderr[-2000:]
    assert [r.stdout.split()[-1] for r in runs] == ['True', 'False']
