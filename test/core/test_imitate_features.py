"""The 3-D features the imitate mode's neighbours and assignment votes rest on: sides seen from the robot, form."""

import math

import numpy as np
import pytest

from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.database import ExampleDatabase
from grasp_ik_ros.core.example import Example, ExampleSource
from grasp_ik_ros.core.features import SHAPE_NAMES, SIDE_NAMES, ContourFeatures, SurfaceFeatures, default_features
from grasp_ik_ros.core.shapes import Shape, pose_matrix
from grasp_ik_ros.core.surface import egocentric_frame, shape_descriptors, sharp_edges

FEATURES = SurfaceFeatures()


def _turn_z(angle):
    c, s = math.cos(angle), math.sin(angle)
    t = np.eye(4)
    t[:2, :2] = [[c, -s], [s, c]]
    return t


def box_grasp(turn=0.0, shape=True):
    """Two contacts across a box at (0.5, 0, 0.2), the first on its +y face (left, seen from the robot), turned."""
    t = _turn_z(turn)
    box = Shape.box([0.04, 0.06, 0.1], t @ pose_matrix([0.5, 0.0, 0.2]))
    points = (np.array([[0.5, 0.03, 0.21, 1.0], [0.5, -0.03, 0.19, 1.0]]) @ t.T)[:, :3]
    normals = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]]) @ t[:3, :3].T
    return ContactSet.create(points, normals, spatial=True, shape=box if shape else None)


def test_the_frame_seen_from_the_robot():
    frame = egocentric_frame([0.0, 2.0, 0.7])
    np.testing.assert_allclose(frame, [[0, 1, 0], [-1, 0, 0], [0, 0, 1]], atol=1e-12)
    assert egocentric_frame([0.0, 0.0, 0.5]) is None  # on the base's z axis: no direction from the base


def test_sides_tell_the_two_contacts_of_a_symmetric_grasp_apart():
    values = FEATURES.compute(box_grasp())
    side = values.local[:, -len(SIDE_NAMES):]
    assert side[0, 1] > 0.9 and side[1, 1] < -0.9  # left and right of the robot's view
    assert side[0, 2] > 0 > side[1, 2]  # the first a little higher
    # the invariant features alone hardly do (a point-symmetric grasp): both contacts' distances to the COM are equal
    plain = ContourFeatures().compute(box_grasp())
    np.testing.assert_allclose(plain.local[0, 0], plain.local[1, 0], atol=1e-12)


def test_the_added_features_do_not_change_when_the_scene_turns_about_the_base_axis():
    a, b = FEATURES.compute(box_grasp()), FEATURES.compute(box_grasp(turn=2.1))
    k, g = len(SIDE_NAMES), len(SHAPE_NAMES)
    np.testing.assert_allclose(b.local[:, -k:], a.local[:, -k:], atol=1e-9)
    np.testing.assert_allclose(b.global_[-g:], a.global_[-g:], atol=1e-9)
    # the sides are the contacts': reordering the contacts reorders their rows
    tilted = FEATURES.compute(box_grasp().permuted([1, 0]))
    np.testing.assert_allclose(tilted.local[:, -k:], a.local[::-1, -k:], atol=1e-12)


def test_shape_descriptors_of_primitives():
    box = shape_descriptors(Shape.box([0.02, 0.04, 0.08]))
    np.testing.assert_allclose(box[2], 1.0, atol=1e-12)  # a box fills its principal box
    np.testing.assert_allclose(box[:2], [0.5, 0.25], atol=1e-12)  # sqrt of the variance ratios: side ratios
    assert abs(box[3] - 1.0) < 1e-12  # the longest side is vertical
    sphere = shape_descriptors(Shape.sphere(0.03, segments=32))
    np.testing.assert_allclose(sphere[:2], 1.0, atol=0.02)
    np.testing.assert_allclose(sphere[2], math.pi / 6, atol=0.02)
    lying = shape_descriptors(Shape.cylinder(0.02, 0.12, pose_matrix([0.4, 0.1, 0.1], [0.0, math.sqrt(0.5), 0.0,
                                                                                         math.sqrt(0.5)])))
    np.testing.assert_allclose(lying[2], math.pi / 4, atol=0.02)
    assert lying[3] < 1e-9  # its axis lies


def test_the_sharp_edges_tell_a_prism_from_a_cylinder():
    """Edge length where faces meet at more than 40 degrees, over sqrt(area): the formulas of each primitive."""
    assert sharp_edges(Shape.box([0.02, 0.04, 0.08])) == pytest.approx(4 * 0.14 / math.sqrt(2 * 0.0056))
    assert shape_descriptors(Shape.box([0.02, 0.04, 0.08]))[4] == pytest.approx(4 * 0.14 / math.sqrt(2 * 0.0056))
    assert sharp_edges(Shape.sphere(0.03, segments=32)) == 0.0
    assert sharp_edges(Shape.capsule(0.02, 0.06, segments=24)) == 0.0
    r, h, m = 0.02, 0.06, 24  # a 24-facet cylinder: only its two rims (15 degrees between its side's facets)
    chord = 2 * r * math.sin(math.pi / m)
    area = 2 * 0.5 * m * r * r * math.sin(2 * math.pi / m) + m * chord * h
    cylinder = Shape.cylinder(r, h, segments=m)
    assert sharp_edges(cylinder) == pytest.approx(2 * m * chord / math.sqrt(area))
    moved = cylinder.transformed(pose_matrix([0.4, -0.2, 0.3], [0.3, 0.1, -0.2, math.sqrt(1 - 0.14)]))
    assert sharp_edges(moved) == pytest.approx(sharp_edges(cylinder))  # pose-free
    assert sharp_edges(Shape.cylinder(2 * r, 2 * h, segments=m)) == pytest.approx(sharp_edges(cylinder))  # unit-free
    k = 6  # a hexagonal prism of the same size: its rims and its 6 side edges
    ring = np.array([[r * math.cos(2 * math.pi * i / k), r * math.sin(2 * math.pi * i / k)] for i in range(k)])
    verts = np.vstack([np.c_[ring, np.full(k, -h / 2)], np.c_[ring, np.full(k, h / 2)],
                       [[0, 0, -h / 2], [0, 0, h / 2]]])
    faces = [f for i in range(k) for j in [(i + 1) % k]
             for f in ((i, j, k + j), (i, k + j, k + i), (2 * k, j, i), (2 * k + 1, k + i, k + j))]
    prism = Shape.mesh(verts, np.array(faces))
    side = r  # a regular hexagon's side is its radius
    hex_area = 2 * 1.5 * math.sqrt(3) * r * r + k * side * h
    assert sharp_edges(prism) == pytest.approx((2 * k * side + k * h) / math.sqrt(hex_area))
    assert sharp_edges(prism) > 2 * sharp_edges(cylinder)


def test_without_a_shape_the_form_is_missing_and_named():
    values = FEATURES.compute(box_grasp(shape=False))
    assert not values.global_mask[-len(SHAPE_NAMES):].any() and values.local_mask[-len(SIDE_NAMES):].all()
    assert set(SHAPE_NAMES) <= set(FEATURES.missing(box_grasp(shape=False)))


def test_spatial_examples_get_the_surface_features_and_planar_ones_keep_theirs():
    assert isinstance(default_features(True), SurfaceFeatures)
    assert type(default_features(False)) is ContourFeatures
    cs = box_grasp()
    examples = [Example(cs, (0, 1), {'j': 0.0}, ExampleSource('a')), Example(box_grasp(0.5), (1, 0), {'j': 1.0},
                                                                             ExampleSource('b'))]
    db = ExampleDatabase(examples)
    assert isinstance(db.features, SurfaceFeatures)
    # the query of example a's contacts, swapped: its best ordering puts finger 1 on the left contact again
    nb = db.nearest(cs.permuted([1, 0]), 1)[0]
    assert nb.example.source.id == 'a' and nb.ordering == (1, 0)
