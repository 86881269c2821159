"""3-D shapes: analytic volumes and centroids, closed outward meshes, surface queries, and every refusal."""

import math

import numpy as np
import pytest

from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.shapes import Shape, pose_matrix, shape_from_dict
from grasp_ik_ros.errors import GraspIKError, InvalidShapeError

POSE = pose_matrix([0.4, -0.1, 0.25], np.array([0.3, 0.2, -0.1, 0.9]) / np.linalg.norm([0.3, 0.2, -0.1, 0.9]))
TETRA = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.2, 0.0], [0.0, 0.0, 0.3]])
TETRA_FACES = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]


def primitives(segments=64):
    return {
        'box': (Shape.box([0.1, 0.06, 0.04], POSE), 0.1 * 0.06 * 0.04),
        'cylinder': (Shape.cylinder(0.03, 0.12, POSE, segments=segments), math.pi * 0.03 ** 2 * 0.12),
        'sphere': (Shape.sphere(0.05, POSE, segments=segments), 4.0 / 3.0 * math.pi * 0.05 ** 3),
        'ellipsoid': (Shape.ellipsoid([0.05, 0.03, 0.02], POSE, segments=segments),
                      4.0 / 3.0 * math.pi * 0.05 * 0.03 * 0.02),
        'capsule': (Shape.capsule(0.02, 0.08, POSE, segments=segments),
                    math.pi * 0.02 ** 2 * 0.08 + 4.0 / 3.0 * math.pi * 0.02 ** 3),
    }


def edge_counts(shape):
    f = shape.faces
    edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    return np.unique(edges, axis=0, return_counts=True)[1]


@pytest.mark.parametrize('name', list(primitives()))
def test_primitive_volume_and_centroid_are_analytic(name):
    shape, volume = primitives()[name]
    tolerance = 0.0 if name == 'box' else 4.0 * (2.0 * math.pi / 64) ** 2 / 6.0
    assert shape.volume == pytest.approx(volume, rel=tolerance + 1e-12)
    np.testing.assert_allclose(shape.centroid, POSE[:3, 3], atol=1e-12)


def test_volume_error_shrinks_with_resolution():
    errors = [abs(Shape.sphere(0.05, segments=s).volume / (4.0 / 3.0 * math.pi * 0.05 ** 3) - 1.0)
              for s in (16, 32, 64)]
    assert errors[0] > 3.0 * errors[1] > 9.0 * errors[2] > 0.0
    prism = Shape.cylinder(0.03, 0.12, segments=32)
    assert prism.volume == pytest.approx(16 * 0.03 ** 2 * math.sin(2 * math.pi / 32) * 0.12, rel=1e-12)


def test_tetrahedron_volume_centroid_and_area():
    shape = Shape.mesh(TETRA, TETRA_FACES)
    assert shape.volume == pytest.approx(0.1 * 0.2 * 0.3 / 6.0, rel=1e-12)
    np.testing.assert_allclose(shape.centroid, TETRA.mean(axis=0), atol=1e-15)
    slanted = 0.5 * np.linalg.norm(np.cross(TETRA[2] - TETRA[1], TETRA[3] - TETRA[1]))
    assert shape.area == pytest.approx(0.5 * (0.02 + 0.03 + 0.06) + slanted, rel=1e-12)
    np.testing.assert_allclose(shape.bounds, [[0, 0, 0], [0.1, 0.2, 0.3]])


@pytest.mark.parametrize('name', list(primitives(32)))
def test_primitives_are_closed_and_outward(name):
    shape, _ = primitives(32)[name]
    assert np.all(edge_counts(shape) == 2)
    centres = shape.vertices[shape.faces].mean(axis=1)
    # convex primitives: every face normal points away from the centre
    assert np.all(np.einsum('ij,ij->i', shape.face_normals, centres - POSE[:3, 3]) > 0.0)
    np.testing.assert_allclose(np.linalg.norm(shape.face_normals, axis=1), 1.0)


def test_inward_mesh_is_turned_outward():
    inward = Shape.mesh(TETRA, np.asarray(TETRA_FACES)[:, ::-1])
    assert inward.volume > 0.0
    np.testing.assert_array_equal(inward.face_normals, Shape.mesh(TETRA, TETRA_FACES).face_normals)


def test_surface_samples_are_on_the_surface_with_outward_normals():
    shape = Shape.ellipsoid([0.05, 0.03, 0.02], POSE)
    points, normals = shape.sample_surface(500, np.random.default_rng(3))
    near, near_normals, dist = shape.closest(points)
    assert dist.max() < 1e-12
    assert np.all(np.einsum('ij,ij->i', normals, points - POSE[:3, 3]) > 0.0)  # convex: outward
    assert np.mean(np.einsum('ij,ij->i', near_normals, normals) > 1.0 - 1e-9) > 0.95
    outside = points + 1e-4 * normals
    inside = points - 1e-4 * normals
    assert not shape.contains(outside).any() and shape.contains(inside).all()
    again, _ = shape.sample_surface(500, np.random.default_rng(3))
    np.testing.assert_array_equal(points, again)


def test_samples_are_uniform_by_area():
    shape = Shape.box([0.3, 0.1, 0.1])
    points, normals = shape.sample_surface(20000, 1)
    on_big_faces = np.mean(np.abs(normals[:, 0]) < 0.5)  # the four 0.3 x 0.1 faces carry 12 of 14 parts
    assert on_big_faces == pytest.approx(12.0 / 14.0, abs=0.01)
    assert np.all(np.abs(points) <= [0.15 + 1e-12, 0.05 + 1e-12, 0.05 + 1e-12])


def test_closest_point_on_a_box():
    box = Shape.box([0.2, 0.1, 0.1])
    queries = np.array([[0.3, 0.0, 0.0], [0.0, 0.01, 0.2], [0.2, 0.1, 0.1], [0.09, 0.0, 0.0]])
    points, normals, dist = box.closest(queries)
    np.testing.assert_allclose(points, [[0.1, 0, 0], [0, 0.01, 0.05], [0.1, 0.05, 0.05], [0.1, 0, 0]], atol=1e-15)
    np.testing.assert_allclose(dist, [0.2, 0.15, math.sqrt(0.01 + 0.0025 + 0.0025), 0.01], atol=1e-15)
    np.testing.assert_allclose(normals[[0, 1, 3]], [[1, 0, 0], [0, 0, 1], [1, 0, 0]])


def test_closest_point_on_a_sphere_matches_the_radial_projection():
    sphere = Shape.sphere(0.05, segments=128)
    q = np.random.default_rng(5).normal(size=(50, 3)) * 0.1
    points, normals, dist = sphere.closest(q)
    radial = np.linalg.norm(q, axis=1)
    np.testing.assert_allclose(dist, np.abs(radial - 0.05), atol=2e-4)
    assert np.all(np.einsum('ij,ij->i', normals, q / radial[:, None]) > 0.99)


def test_contains():
    cyl = Shape.cylinder(0.03, 0.1, POSE)
    local = np.array([[0, 0, 0], [0.025, 0, 0.04], [0.035, 0, 0], [0, 0, 0.06], [0.02, 0.02, 0.0]])
    world = local @ POSE[:3, :3].T + POSE[:3, 3]
    np.testing.assert_array_equal(cyl.contains(world), [True, True, False, False, True])


def test_transformed_and_triangle_list_round_trip():
    box = Shape.box([0.1, 0.2, 0.3])
    moved = box.transformed(POSE, frame_id='world')
    assert moved.frame_id == 'world'
    np.testing.assert_allclose(moved.centroid, POSE[:3, 3], atol=1e-15)
    assert moved.volume == pytest.approx(box.volume)
    again = Shape.from_triangle_list(moved.triangle_list(), 'world')
    assert again.vertices.shape == (8, 3) and again.faces.shape == (12, 3)
    np.testing.assert_allclose(again.triangle_list(), moved.triangle_list())
    with pytest.raises(ValueError):
        moved.vertices[0, 0] = 1.0


def test_json_forms():
    box = shape_from_dict({'box': {'size': [0.1, 0.1, 0.2], 'pose': {'position': [0.5, 0, 0.1]}}}, 'base')
    assert box.frame_id == 'base'
    np.testing.assert_allclose(box.centroid, [0.5, 0, 0.1], atol=1e-15)
    cyl = shape_from_dict({'cylinder': {'radius': 0.02, 'length': 0.1, 'segments': 16}, 'frame_id': 'obj'})
    assert cyl.frame_id == 'obj' and cyl.faces.shape[0] > 16
    mesh = shape_from_dict(Shape.mesh(TETRA, TETRA_FACES).to_dict())
    np.testing.assert_array_equal(mesh.faces, TETRA_FACES)
    for bad in ([1, 2], {'box': {'size': [1, 1]}}, {'box': {}}, {'sphere': {'radius': 1}, 'box': {'size': [1, 1, 1]}},
                {'vertices': TETRA.tolist()}, {'sphere': {'radius': 0.1, 'pose': {'orientation': [0, 0, 0, 2]}}},
                {'box': {'size': [1, 1, 1], 'segments': 8}}, {'sphere': {'radius': 0.1, 'segments': 3}}):
        with pytest.raises(InvalidShapeError):
            shape_from_dict(bad)


@pytest.mark.parametrize('vertices, faces, reason', [
    (TETRA, np.zeros((0, 3), int), 'no triangles'),
    (TETRA, [], 'no triangles'),
    (TETRA, TETRA_FACES[:3], 'at least 4'),
    (TETRA, TETRA_FACES + [[0, 1, 2]], 'belongs to 3'),
    (np.vstack([TETRA, [[0.5, 0.5, 0.5]]]), TETRA_FACES[:3] + [[1, 2, 4]], 'open'),
    (TETRA, [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 3, 2]], 'inconsistent'),
    (np.vstack([TETRA[:3], [[0.03, 0.03, 0.0]]]), TETRA_FACES, 'no volume'),
    (np.where(np.arange(12).reshape(4, 3) == 4, np.nan, TETRA), TETRA_FACES, 'NaN'),
    (TETRA, [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 9]], 'valid are 0..3'),
    (TETRA, [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 2.5]], 'non-integer'),
    (TETRA[:, :2], TETRA_FACES, r'shape \(m, 3\)'),
])
def test_bad_meshes_are_refused_with_the_reason(vertices, faces, reason):
    with pytest.raises(InvalidShapeError, match=reason) as info:
        Shape.mesh(vertices, faces)
    assert isinstance(info.value, GraspIKError)


def test_degenerate_triangle_is_named():
    # an octahedron-like closed mesh with a collinear triangle: vertex 4 on the edge 0-1
    v = np.vstack([TETRA, [[0.05, 0.0, 0.0]]])
    faces = [[0, 2, 4], [4, 2, 1], [0, 4, 3], [4, 1, 3], [0, 3, 2], [1, 2, 3], [0, 4, 4]]
    with pytest.raises(InvalidShapeError, match='triangle 6 .* zero area'):
        Shape.mesh(v, faces)
    sliver = [[0, 2, 4], [4, 2, 1], [0, 4, 3], [4, 1, 3], [0, 3, 2], [1, 2, 3], [0, 1, 4], [0, 4, 1]]
    with pytest.raises(InvalidShapeError, match='triangle 6 .* zero area'):
        Shape.mesh(v, sliver)


def test_bad_primitives_and_triangle_lists():
    for make in (lambda: Shape.box([0.1, 0, 0.1]), lambda: Shape.sphere(-1.0),
                 lambda: Shape.cylinder(0.1, float('nan')),
                 lambda: Shape.box([1, 1, 1], np.diag([1.0, 1.0, -1.0, 1.0])),
                 lambda: Shape.from_triangle_list(np.zeros((0, 3))),
                 lambda: Shape.from_triangle_list(TETRA[:2]), lambda: Shape.from_triangle_list(TETRA[[0, 1, 1]] * 1.0)):
        with pytest.raises(InvalidShapeError):
            make()


def test_contact_set_carries_the_shape():
    box = Shape.box([0.1, 0.1, 0.1], pose_matrix([0.5, 0.0, 0.2]))
    points = [[0.55, 0.0, 0.2], [0.45, 0.01, 0.21]]
    normals = [[1, 0, 0], [-1, 0, 0]]
    cs = ContactSet.create(points, normals, spatial=True, shape=box, contour_tolerance=5e-3)
    assert cs.shape is box
    np.testing.assert_allclose(cs.com, [0.5, 0.0, 0.2], atol=1e-15)
    assert cs.permuted([1, 0]).shape is box
    again = ContactSet.from_dict(cs.to_dict(), spatial=True, contour_tolerance=5e-3)
    np.testing.assert_allclose(again.shape.vertices, box.vertices)
    given_com = ContactSet.create(points, normals, com=[0.5, 0.0, 0.0], spatial=True, shape=box)
    np.testing.assert_allclose(given_com.com, [0.5, 0.0, 0.0])
    with pytest.raises(InvalidShapeError, match='frame "obj" but the contacts are in "base_link"'):
        ContactSet.create(points, normals, spatial=True, shape=box.transformed(np.eye(4), frame_id='obj'))
    with pytest.raises(InvalidShapeError, match='contact 1 is 0.1 m from the surface of the shape'):
        ContactSet.create([[0.55, 0, 0.2], [0.35, 0, 0.2]], normals, spatial=True, shape=box, contour_tolerance=5e-3)
    with pytest.raises(InvalidShapeError, match='planar set takes a contour'):
        ContactSet.create([[0.55, 0.0], [0.45, 0.0]], [[1, 0], [-1, 0]], shape=box)


@pytest.mark.parametrize('make', [
    lambda big: Shape.mesh([[0, 0, 0], [big, 0, 0], [0, 1, 0], [0, 0, 1]],
                           [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]),
    lambda big: Shape.from_triangle_list([[0, 0, 0], [0, 1, 0], [big, 0, 0], [0, 0, 0], [big, 0, 0], [0, 0, 1],
                                          [0, 0, 0], [0, 0, 1], [0, 1, 0], [big, 0, 0], [0, 1, 0], [0, 0, 1]]),
    lambda big: Shape.box([big, 1.0, 1.0]),
])
def test_a_vertex_beyond_the_coordinate_bound_is_refused_in_one_line(make):
    """Finite but absurd coordinates (a fuzzed marker's 1e300) are refused before welding or distances overflow."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter('error', RuntimeWarning)
        for big in (1e300, 3e4):
            with pytest.raises(InvalidShapeError, match='MAX_COORDINATE'):
                make(big)
    assert make(2.0).volume > 0  # (metres: a 2 m object is fine)
