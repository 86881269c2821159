"""Features on surfaces: the planar features are the 2-D case of the general definition; 3-D values and geodesics."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from grasp_ik_ros.bags import reader as bags
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.features import ContourFeatures, evaluate
from grasp_ik_ros.core.shapes import Shape, pose_matrix
from grasp_ik_ros.core.surface import MeshPatches, hull_centre_3d
from grasp_ik_ros.errors import InvalidParameterError
from grasp_ik_ros.resources import default_examples_bag
from grasp_ik_ros.robots.scara.model import RobotModel

FEATURES = ContourFeatures()
SCALES = np.array(FEATURES.scales)
GOLDEN = json.loads((Path(__file__).parent / 'data' / 'golden_answers.json').read_text())
POSE = pose_matrix([0.45, -0.1, 0.3], np.array([0.3, 0.2, -0.1, 0.9]) / np.linalg.norm([0.3, 0.2, -0.1, 0.9]))


@pytest.fixture(scope='module')
def shipped_contacts():
    robot = RobotModel.from_urdf()
    examples = bags.load_examples(default_examples_bag(), robot).examples
    held_out = [ContactSet.from_dict(entry['contacts']) for entry in GOLDEN['held_out']]
    return [ex.contacts for ex in examples] + held_out


def test_planar_features_are_the_general_definition_in_2d(shipped_contacts):
    """The closed form on contours equals the general definition (plane fit, vector area) on the shipped sets.

    Every shipped SCARA example and every held-out query of the golden file.
    """
    assert len(shipped_contacts) == 80
    for cs in shipped_contacts:
        assert cs.contour is not None
        fast, general = FEATURES.compute(cs), FEATURES.compute_general(cs)
        np.testing.assert_allclose(general.local, fast.local, rtol=0, atol=1e-12)
        np.testing.assert_allclose(general.global_, fast.global_, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(general.local_mask, fast.local_mask)
        np.testing.assert_array_equal(general.global_mask, fast.global_mask)


def test_general_definition_on_a_contour_without_chord_shortcut():
    """A square: corner +1/sqrt(2), edge 0, by the general path too."""
    square = np.array([[0.0, 0.0], [0.1, 0.0], [0.1, 0.1], [0.0, 0.1]])
    cs = ContactSet.create([[0.1, 0.1], [0.05, 0.0]], [[1, 1], [0, -1]], square)
    values = FEATURES.compute_general(cs)
    np.testing.assert_allclose(values.local[0, 1:], 1.0 / math.sqrt(2.0), atol=1e-12)
    np.testing.assert_allclose(values.local[1, 1:3], 0.0, atol=1e-12)


def sphere_contacts(radius=0.03, pose=None):
    shape = Shape.sphere(radius, pose, segments=46)
    dirs = np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0.0], [-0.6, 0, -0.8]])
    t = np.eye(4) if pose is None else pose
    return ContactSet.create(dirs * radius @ t[:3, :3].T + t[:3, 3], dirs @ t[:3, :3].T, spatial=True, shape=shape,
                             contour_tolerance=5e-3)


def test_sphere_convexity_is_the_circle_formula():
    cs = sphere_contacts()
    values = FEATURES.compute(cs)
    expected = 0.03 * (1.0 - np.cos(SCALES / 0.03)) / SCALES
    np.testing.assert_allclose(values.local[:, 1:], np.broadcast_to(expected, (4, 3)), rtol=0.06)
    np.testing.assert_allclose(values.local[:, 0], 0.03, rtol=1e-3)
    assert values.local_mask.all() and values.global_mask.all() and FEATURES.missing(cs) == []
    # the estimated normals of a sphere point along the radius: angle to the hull centre ~ pi - small
    centre_dirs = hull_centre_3d(cs.points) - cs.points
    expected_angle = np.mean(np.arccos(np.einsum('ij,ij->i', cs.normals, centre_dirs)
                                       / np.linalg.norm(centre_dirs, axis=1)))
    np.testing.assert_allclose(values.global_[1:], expected_angle, atol=0.03)


def test_features_do_not_depend_on_where_the_object_is():
    here, there = FEATURES.compute(sphere_contacts()), FEATURES.compute(sphere_contacts(pose=POSE))
    np.testing.assert_allclose(there.local, here.local, atol=0.01)
    np.testing.assert_allclose(there.global_, here.global_, atol=0.01)


def test_box_flat_edge_and_corner():
    box = Shape.box([0.1, 0.08, 0.06], POSE)
    local = np.array([[0.0, 0.0, 0.03], [0.05, 0.0, 0.0], [0.05, 0.04, 0.03], [0.01, -0.04, 0.01]])
    normals = np.array([[0, 0, 1], [1, 0, 0], [1, 1, 1], [0, -1, 0.0]])
    cs = ContactSet.create(local @ POSE[:3, :3].T + POSE[:3, 3], normals @ POSE[:3, :3].T, spatial=True, shape=box,
                           contour_tolerance=5e-3)
    values = FEATURES.compute(cs)
    np.testing.assert_allclose(values.local[0, 1:3], 0.0, atol=1e-9)  # a face centre: flat within 3 cm
    assert values.local[0, 3] > 0.0  # at 4 cm the patch wraps over the edges
    assert values.local[2, 1:].min() > 0.6  # the corner bulges out most
    assert 0.0 < values.local[1, 3] < values.local[2, 3]
    np.testing.assert_allclose(values.local[:, 0], np.linalg.norm(local, axis=1), atol=1e-12)


def test_a_dent_is_concave():
    sphere = Shape.sphere(0.03, segments=46)
    v = sphere.vertices.copy()
    top = v[:, 2] > 0.024
    v[top, 2] = 0.048 - v[top, 2]
    dent = Shape.mesh(v, sphere.faces)
    cs = ContactSet.create([[0, 0, 0.018], [0.03, 0, 0]], [[0, 0, 1], [1, 0, 0]], spatial=True, shape=dent)
    values = FEATURES.compute(cs)
    assert values.local[0, 1] == pytest.approx(-0.165, rel=0.06)  # the inverted sphere cap
    assert values.local[1, 1] > 0.1


def test_without_a_shape_the_contacts_alone_and_the_missing_named():
    cs = sphere_contacts()
    alone = ContactSet.create(cs.points, cs.normals, spatial=True)
    values = evaluate(FEATURES, alone)
    assert FEATURES.missing(alone) == ['com_distance', 'convexity_r0.01', 'convexity_r0.02', 'convexity_r0.04',
                                       'hull_com_distance']
    assert values.global_mask[1:].all() and len(set(values.global_[1:])) == 1
    with_com = ContactSet.create(cs.points, cs.normals, com=[0, 0, 0], spatial=True)
    assert FEATURES.missing(with_com) == ['convexity_r0.01', 'convexity_r0.02', 'convexity_r0.04']
    np.testing.assert_allclose(evaluate(FEATURES, with_com).local[:, 0], FEATURES.compute(cs).local[:, 0])


def test_hull_centre_3d():
    cube = np.array([[x, y, z] for x in (0, 1) for y in (0, 2) for z in (0, 3)], dtype=float)
    np.testing.assert_allclose(hull_centre_3d(np.vstack([cube, [[0.1, 0.1, 0.1]]])), [0.5, 1.0, 1.5], atol=1e-12)
    np.testing.assert_allclose(hull_centre_3d(cube[:4]), [0.0, 1.0, 1.5])  # a rectangle: its area centroid
    tetra = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    np.testing.assert_allclose(hull_centre_3d(tetra), tetra.mean(axis=0))
    kite = np.array([[0, 0, 0], [4, 0, 0], [1, 1, 0], [1, -1, 0], [2, 0, 0.0]])  # coplanar, one point inside
    np.testing.assert_allclose(hull_centre_3d(kite), [5.0 / 3.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(hull_centre_3d([[0, 0, 0], [1, 1, 1], [2, 2, 2.0]]), [1, 1, 1])
    rng = np.random.default_rng(4)
    blob = rng.normal(size=(12, 3))
    hull = Shape.sphere(1.0, segments=16)  # a volume centroid check against a mesh of the same hull
    assert hull.volume > 0
    centre = hull_centre_3d(np.vstack([hull.vertices, 0.3 * blob]))
    np.testing.assert_allclose(centre, hull.centroid, atol=1e-9)


def test_mesh_geodesic_error():
    """Graph geodesics on a plane: the boundary found at r lies within 5 % of r (the module docstring's numbers)."""
    box = Shape.box([0.5, 0.5, 0.5])
    points = np.array([[0.0, 0.0, 0.25], [0.1, 0.05, 0.25], [0.03, -0.02, 0.25]])
    patches = MeshPatches(box)(points, SCALES)
    errors = np.concatenate([np.linalg.norm(patches.boundaries[i][k] - points[i], axis=1) / r - 1.0
                             for i in range(3) for k, r in enumerate(SCALES)])
    assert -0.05 < errors.min() and errors.max() <= 1e-12 and -0.025 < np.median(errors) < 0.0


def test_mesh_patches_resolution_is_validated():
    for bad in (1, 2.5, True):
        with pytest.raises(InvalidParameterError):
            MeshPatches(Shape.box([1, 1, 1]), bad)


def test_a_patch_larger_than_the_object_stays_finite():
    tiny = Shape.sphere(0.005, segments=16)
    cs = ContactSet.create([[0, 0, 0.005], [0, 0, -0.005]], [[0, 0, 1], [0, 0, -1]], spatial=True, shape=tiny)
    values = FEATURES.compute(cs)
    assert np.all(np.isfinite(values.local)) and np.all(np.isfinite(values.global_))
    assert values.local[0, 3] > 0.0


def _shaped(contacts):
    centre = contacts.points.mean(axis=0)
    radius = float(np.linalg.norm(contacts.points[0] - centre))
    return contacts.with_shape(Shape.sphere(radius, pose_matrix(centre), frame_id=contacts.frame_id), 5e-3)


def test_a_spatial_database_and_query_use_the_shapes():
    """Examples and queries with shapes: the solver's answer lacks no feature; without a shape it names them."""
    from grasp_ik_ros.core.database import ExampleDatabase
    from grasp_ik_ros.core.example import Example, ExampleSource
    from grasp_ik_ros.core.solver import GraspSolver
    from grasp_ik_ros.robots.loading import load_robot
    from grasp_ik_ros.robots.urdf.examples import example_files
    from grasp_ik_ros.sim.random_grasps import random_grasp

    robot = load_robot(*example_files('panda'))
    rng = np.random.default_rng(31)
    examples = []
    for i in range(6):
        q, contacts = random_grasp(robot, rng)
        examples.append(Example(_shaped(contacts), (0, 1), robot.as_dict(q), ExampleSource(f'shaped:{i}')))
    database = ExampleDatabase(examples, joint_names=robot.joint_names)
    assert database.local_mask.all() and database.global_mask.all()
    solver = GraspSolver(robot, database)
    _, query = random_grasp(robot, rng)
    with_shape = solver.solve(_shaped(query))
    assert with_shape.success and with_shape.missing_features == ()
    alone = solver.solve(ContactSet.create(query.points, query.normals, frame_id=query.frame_id, spatial=True))
    assert alone.success
    assert set(alone.missing_features) >= {'convexity_r0.01', 'convexity_r0.02', 'convexity_r0.04'}


def test_the_lattice_points_are_einsums_bit_for_bit():
    # the triangles' barycentric lattices are summed in np.einsum's order (the patches' samples, hence the features,
    # unchanged by the faster products)
    from grasp_ik_ros.core.surface import _lattice, _lattice_points

    rng = np.random.default_rng(7)
    for divisions in (1, 2, 3, 6, 7, 13):
        corners = rng.normal(scale=rng.choice([1e-3, 0.05, 3.0]), size=(int(rng.integers(1, 40)), 3, 3))
        weights = _lattice(divisions)
        assert np.array_equal(_lattice_points(weights, corners), np.einsum('pc,tcd->tpd', weights, corners))


def test_cross3_is_np_cross_bit_for_bit():
    # the features' cross products (shape descriptors, sharp edges, large triangles' grids, angles) without np.cross's
    # overhead: the same products and differences, so the same bits
    from grasp_ik_ros.core.surface import cross3

    rng = np.random.default_rng(11)
    for shape_a, shape_b in (((50, 3), (50, 3)), ((3,), (20, 3)), ((7, 4, 3), (4, 3)), ((3,), (3,))):
        a = rng.normal(scale=rng.choice([1e-4, 1.0, 1e3]), size=shape_a)
        b = rng.normal(size=shape_b)
        assert np.array_equal(cross3(a, b), np.cross(a, b))
