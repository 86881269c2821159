"""The object database (Fig. 8): shapes, sizes, poses, normals, reproducibility."""

import math

import numpy as np
import pytest

from grasp_ik_ros.core.contacts import polygon_centroid, polygon_signed_area
from grasp_ik_ros.core.geometry import ContourGeometry, is_convex
from grasp_ik_ros.errors import InvalidParameterError
from grasp_ik_ros.sim.objects import (
    CONCAVE_CLASSES,
    MAX_DIAMETER,
    MIN_WIDTH_RANGE,
    OBJECT_CLASSES,
    POSE_RADIUS_RANGE,
    WRIST_REACH,
    WRIST_TO_OBJECT,
    approach_deviation_limit,
    make_object,
    object_database,
    place,
    random_object,
    random_pose,
)

ROUND = ('circle', 'ellipse', 'notched_disc')


def is_simple(contour: np.ndarray) -> bool:
    """No two non-adjacent edges intersect (brute force, vectorized)."""
    a = contour
    b = np.roll(contour, -1, axis=0)
    k = a.shape[0]

    def orient(p, q, r):
        return (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0])

    i, j = np.triu_indices(k, 2)
    keep = ~((i == 0) & (j == k - 1))
    i, j = i[keep], j[keep]
    o1 = orient(a[i], b[i], a[j])
    o2 = orient(a[i], b[i], b[j])
    o3 = orient(a[j], b[j], a[i])
    o4 = orient(a[j], b[j], b[i])
    return not np.any((o1 * o2 < 0) & (o3 * o4 < 0))


@pytest.mark.parametrize('object_class', OBJECT_CLASSES)
def test_every_class_is_a_closed_ccw_simple_contour_of_the_right_size(object_class):
    rng = np.random.default_rng(11)
    for _ in range(25):
        obj = make_object(object_class, rng)
        c = obj.contour
        assert obj.object_class == object_class
        assert c.ndim == 2 and c.shape[1] == 2 and c.shape[0] >= 3
        assert np.all(np.isfinite(c))
        assert not np.allclose(c[0], c[-1]), 'the first vertex must not be repeated'
        assert polygon_signed_area(c) > 0, 'contour must be counter-clockwise'
        assert is_simple(c)
        assert MIN_WIDTH_RANGE[0] - 1e-12 <= obj.min_width <= MIN_WIDTH_RANGE[1] + 1e-12
        assert obj.diameter <= MAX_DIAMETER + 1e-12
        assert obj.com == pytest.approx(np.array(obj.pose[:2]), abs=1e-12)
        assert obj.area > 0


@pytest.mark.parametrize('object_class', OBJECT_CLASSES)
def test_concave_classes_are_concave_and_the_others_convex(object_class):
    rng = np.random.default_rng(5)
    for _ in range(10):
        obj = make_object(object_class, rng)
        assert obj.is_convex == (object_class not in CONCAVE_CLASSES)
        assert is_convex(obj.contour) == obj.is_convex


@pytest.mark.parametrize('object_class', ROUND)
def test_round_shapes_are_sampled_densely(object_class):
    obj = make_object(object_class, np.random.default_rng(0))
    assert obj.contour.shape[0] >= 96
    arc = ContourGeometry(obj.contour).lengths
    if object_class == 'notched_disc':
        arc = arc[:-3]  # the slot's three straight sides
    assert arc.max() < 0.003  # round edges shorter than 3 mm, under a third of the smallest feature scale


def test_circle_and_ellipse_parameters_match_the_contour():
    circle = make_object('circle', np.random.default_rng(2))
    r = circle.params['radius']
    assert np.linalg.norm(circle.contour - circle.com, axis=1) == pytest.approx(np.full(128, r))
    ellipse = make_object('ellipse', np.random.default_rng(2))
    assert ellipse.min_width == pytest.approx(2 * ellipse.params['semi_minor'], rel=1e-3)
    assert ellipse.diameter == pytest.approx(2 * ellipse.params['semi_major'], rel=1e-6)
    rectangle = make_object('rectangle', np.random.default_rng(2))
    assert rectangle.min_width == pytest.approx(rectangle.params['width'])
    assert rectangle.width(rectangle.pose[2]) == pytest.approx(rectangle.params['length'])


@pytest.mark.parametrize('object_class', OBJECT_CLASSES)
def test_reproducible_with_a_seed(object_class):
    a = make_object(object_class, np.random.default_rng(42))
    b = make_object(object_class, np.random.default_rng(42))
    c = make_object(object_class, np.random.default_rng(43))
    assert np.array_equal(a.contour, b.contour)
    assert a.pose == b.pose and a.params == b.params
    assert not np.array_equal(a.contour, c.contour) or a.pose != c.pose


def test_object_database_is_balanced_named_and_reproducible():
    objs = object_database(50, 0)
    again = object_database(50, np.random.default_rng(0))
    assert [o.name for o in objs] == [o.name for o in again]
    assert all(np.array_equal(a.contour, b.contour) for a, b in zip(objs, again, strict=True))
    counts = {c: sum(o.object_class == c for o in objs) for c in OBJECT_CLASSES}
    assert set(counts.values()) == {5}
    assert len({o.name for o in objs}) == 50
    assert {o.name for o in objs if o.object_class == 'ellipse'} == {f'ellipse_{k:02d}' for k in range(5)}
    assert object_database(0, 1) == []


def test_random_object_respects_classes():
    rng = np.random.default_rng(8)
    classes = {random_object(rng, classes=('square', 'l_shape')).object_class for _ in range(30)}
    assert classes == {'square', 'l_shape'}
    with pytest.raises(InvalidParameterError):
        random_object(rng, classes=())


def test_unknown_class_and_bad_pose_are_rejected():
    with pytest.raises(InvalidParameterError, match='unknown object class'):
        make_object('banana', np.random.default_rng(0))
    with pytest.raises(InvalidParameterError, match='pose'):
        make_object('circle', np.random.default_rng(0), pose=(0.4, np.nan, 0.0))


def test_random_poses_are_in_the_workspace_annulus():
    rng = np.random.default_rng(3)
    poses = np.array([random_pose(rng) for _ in range(2000)])
    radius = np.hypot(poses[:, 0], poses[:, 1])
    assert radius.min() >= POSE_RADIUS_RANGE[0] and radius.max() <= POSE_RADIUS_RANGE[1]
    assert np.all(np.abs(poses[:, 2]) <= math.pi)
    angles = np.arctan2(poses[:, 1], poses[:, 0])
    assert angles.min() < -3.0 and angles.max() > 3.0  # the whole circle around the base
    # A radial approach always keeps the wrist joint within reach, with margin.
    wrist = radius - WRIST_TO_OBJECT
    assert wrist.min() > WRIST_REACH[0] + 0.05 and wrist.max() < WRIST_REACH[1] - 0.05


def test_approach_deviation_limit():
    assert approach_deviation_limit(0.35) == pytest.approx((0.0, math.pi))
    lo, hi = approach_deviation_limit(0.62)
    assert lo == 0.0
    assert math.degrees(hi) == pytest.approx(54.2, abs=0.1)
    wrist = math.sqrt(0.62 ** 2 + WRIST_TO_OBJECT ** 2 - 2 * 0.62 * WRIST_TO_OBJECT * math.cos(hi))
    assert wrist == pytest.approx(WRIST_REACH[1])
    lo, hi = approach_deviation_limit(2.0)
    assert lo > hi  # unreachable from any direction


def test_place_moves_the_object_rigidly():
    obj = make_object('t_shape', np.random.default_rng(6))
    moved = place(obj, (0.5, -0.1, 1.0))
    assert moved.pose == (0.5, -0.1, 1.0)
    assert moved.com == pytest.approx([0.5, -0.1])
    assert moved.local_contour == pytest.approx(obj.local_contour, abs=1e-12)
    assert moved.area == pytest.approx(obj.area)
    back = place(moved, obj.pose)
    assert back.contour == pytest.approx(obj.contour, abs=1e-12)
    d_obj = np.linalg.norm(obj.contour - obj.contour[0], axis=1)
    d_moved = np.linalg.norm(moved.contour - moved.contour[0], axis=1)
    assert d_moved == pytest.approx(d_obj, abs=1e-12)


@pytest.mark.parametrize('object_class', OBJECT_CLASSES)
def test_normals_point_outward(object_class):
    obj = make_object(object_class, np.random.default_rng(4))
    geo = obj.geometry
    # Edge midpoints: a small step along the normal leaves the object, a step against it enters.
    mid = obj.contour + 0.5 * geo.edges
    n = obj.normal_at(mid)
    assert np.linalg.norm(n, axis=1) == pytest.approx(np.ones(len(mid)))
    step = 1e-4
    assert not obj.contains(mid + step * n).any()
    assert obj.contains(mid - step * n).all()
    assert obj.normal_at(mid[0]).shape == (2,)
    assert obj.vertex_normals().shape == obj.contour.shape


def test_circle_normals_are_radial():
    obj = make_object('circle', np.random.default_rng(9))
    t = np.linspace(0.0, 2 * np.pi, 40)
    pts = obj.com + obj.params['radius'] * np.stack((np.cos(t), np.sin(t)), axis=1)
    radial = np.stack((np.cos(t), np.sin(t)), axis=1)
    assert np.einsum('ij,ij->i', obj.normal_at(pts), radial).min() > math.cos(2 * math.pi / 128)


def test_contact_set_from_an_object():
    obj = make_object('ellipse', np.random.default_rng(1))
    pts = obj.geometry.point_at([0.0, 0.05, 0.1])
    cs = obj.contact_set(pts + 1e-6)  # points just off the contour are projected onto it
    assert cs.n == 3
    assert cs.com == pytest.approx(polygon_centroid(obj.contour))
    assert cs.contour.shape == obj.contour.shape
    assert np.max(ContourGeometry(obj.contour).project(cs.points).distance) < 1e-12
    assert cs.normals == pytest.approx(obj.normal_at(cs.points))
    assert cs.meta['object_class'] == 'ellipse'
