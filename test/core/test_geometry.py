"""Polygon utilities: ray casting, arc length, normals, point-in-polygon, segment tests."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from grasp_ik_ros.core.geometry import (
    ContourGeometry,
    arclength_of_point,
    as_contour,
    closest_point,
    convex_hull,
    cumulative_arclength,
    distance_to_contour,
    hull_centre,
    is_ccw,
    is_convex,
    orient_ccw,
    outward_normal,
    perimeter,
    point_at_arclength,
    point_in_polygon,
    polygon_centroid,
    polygon_signed_area,
    ray_cast,
    segment_contour_distance,
    segment_intersects_polygon,
    transform_points,
    vertex_normals,
)
from grasp_ik_ros.errors import InvalidParameterError

SQUARE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
# An L: the concave corner is at (0.4, 0.4); the notch [0.4, 1] x [0.4, 1] is outside.
L_SHAPE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.4], [0.4, 0.4], [0.4, 1.0], [0.0, 1.0]])


def circle(radius=1.0, k=128, centre=(0.0, 0.0)):
    t = np.linspace(0.0, 2.0 * np.pi, k, endpoint=False)
    return np.stack((centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t)), axis=1)


def circular_gap(a, b, period):
    d = np.mod(np.asarray(a) - np.asarray(b), period)
    return np.minimum(d, period - d)


# --- validation and orientation --------------------------------------------------------------

def test_as_contour_drops_repeated_closing_vertex_and_rejects_bad_input():
    closed = np.vstack((SQUARE, SQUARE[:1]))
    assert as_contour(closed).shape == (4, 2)
    with pytest.raises(InvalidParameterError, match='shape'):
        as_contour(np.zeros((4, 3)))
    with pytest.raises(InvalidParameterError, match='at least 3'):
        as_contour(SQUARE[:2])
    with pytest.raises(InvalidParameterError, match='NaN'):
        as_contour([[0, 0], [1, np.nan], [1, 1]])


def test_orientation_and_convexity():
    assert is_ccw(SQUARE)
    assert not is_ccw(SQUARE[::-1])
    assert is_ccw(orient_ccw(SQUARE[::-1]))
    assert polygon_signed_area(orient_ccw(SQUARE[::-1])) == pytest.approx(1.0)
    assert is_convex(SQUARE)
    assert is_convex(circle())
    assert not is_convex(L_SHAPE)


# --- arc length --------------------------------------------------------------------------------

def test_perimeter_and_cumulative_arclength():
    assert perimeter(SQUARE) == pytest.approx(4.0)
    assert cumulative_arclength(SQUARE) == pytest.approx([0.0, 1.0, 2.0, 3.0, 4.0])
    k = 128
    assert perimeter(circle(2.0, k)) == pytest.approx(2 * k * 2.0 * math.sin(math.pi / k))


def test_point_at_arclength_on_square_wraps_and_vectorizes():
    assert point_at_arclength(SQUARE, 0.5) == pytest.approx([0.5, 0.0])
    assert point_at_arclength(SQUARE, 1.5) == pytest.approx([1.0, 0.5])
    assert point_at_arclength(SQUARE, 4.5) == pytest.approx([0.5, 0.0])
    assert point_at_arclength(SQUARE, -0.5) == pytest.approx([0.0, 0.5])
    assert point_at_arclength(SQUARE, 3.0) == pytest.approx([0.0, 1.0])
    s = np.array([[0.25, 1.25, 2.25], [3.25, 4.25, -1.0]])
    out = point_at_arclength(SQUARE, s)
    assert out.shape == (2, 3, 2)
    for idx in np.ndindex(s.shape):
        assert out[idx] == pytest.approx(point_at_arclength(SQUARE, float(s[idx])))


@pytest.mark.parametrize('contour', [SQUARE, L_SHAPE, circle(0.03, 128, (0.4, -0.2))],
                         ids=['square', 'L', 'circle'])
def test_arclength_round_trip(contour):
    geo = ContourGeometry(contour)
    s = np.random.default_rng(3).uniform(0.0, geo.perimeter, 500)
    points = point_at_arclength(contour, s)
    back = arclength_of_point(contour, points)
    assert back.shape == s.shape
    assert np.all((back >= 0.0) & (back < geo.perimeter))
    assert np.max(circular_gap(back, s, geo.perimeter)) < 1e-9 * max(1.0, geo.perimeter)
    assert float(arclength_of_point(contour, points[0])) == pytest.approx(float(back[0]))


def test_arclength_of_point_off_the_contour_projects_to_the_nearest_edge():
    assert arclength_of_point(SQUARE, [0.3, -0.2]) == pytest.approx(0.3)
    assert arclength_of_point(SQUARE, [1.5, 0.6]) == pytest.approx(1.6)
    assert arclength_of_point(SQUARE, [0.5, 0.9]) == pytest.approx(2.5)  # inside, nearest is the top edge
    proj = closest_point(SQUARE, [[1.5, 0.6], [0.5, 0.5]])
    assert proj.points[0] == pytest.approx([1.0, 0.6])
    assert proj.distance[0] == pytest.approx(0.5)
    assert distance_to_contour(SQUARE, [0.5, 0.5]) == pytest.approx(0.5)


# --- normals ----------------------------------------------------------------------------------

def test_outward_normals_on_square_edges_and_vertices():
    pts = np.array([[0.5, 0.0], [1.0, 0.5], [0.5, 1.0], [0.0, 0.5]])
    expected = np.array([[0, -1], [1, 0], [0, 1], [-1, 0]], dtype=float)
    assert outward_normal(SQUARE, pts) == pytest.approx(expected)
    assert outward_normal(SQUARE, [1.0, 1.0]) == pytest.approx(np.array([1.0, 1.0]) / math.sqrt(2))
    assert outward_normal(SQUARE, [1.3, 0.5]) == pytest.approx([1.0, 0.0])  # off the contour
    vn = vertex_normals(SQUARE)
    assert vn[0] == pytest.approx(np.array([-1.0, -1.0]) / math.sqrt(2))
    assert np.linalg.norm(vn, axis=1) == pytest.approx(np.ones(4))


def test_circle_normals_are_radial():
    c = circle(0.05, 128, (1.0, 2.0))
    t = np.random.default_rng(1).uniform(0, 2 * np.pi, 50)
    pts = np.array([1.0, 2.0]) + 0.05 * np.stack((np.cos(t), np.sin(t)), axis=1)
    n = outward_normal(c, pts)
    radial = np.stack((np.cos(t), np.sin(t)), axis=1)
    assert np.min(np.einsum('ij,ij->i', n, radial)) > math.cos(2 * math.pi / 128)


def test_concave_corner_normal_points_out_of_the_notch():
    n = outward_normal(L_SHAPE, [0.4, 0.4])
    assert n == pytest.approx(np.array([1.0, 1.0]) / math.sqrt(2))
    assert not point_in_polygon(L_SHAPE, np.array([0.4, 0.4]) + 1e-3 * n)


# --- ray casting ------------------------------------------------------------------------------

def test_ray_cast_square():
    assert ray_cast(SQUARE, [-1.0, 0.5], [1.0, 0.0]) == pytest.approx(1.0)
    assert ray_cast(SQUARE, [-1.0, 0.5], [2.0, 0.0]) == pytest.approx(1.0)  # metric, not in |d| units
    assert ray_cast(SQUARE, [0.5, 0.5], [1.0, 0.0]) == pytest.approx(0.5)  # from inside
    assert ray_cast(SQUARE, [-1.0, 0.5], [-1.0, 0.0]) == math.inf  # pointing away
    assert ray_cast(SQUARE, [-1.0, 2.0], [1.0, 0.0]) == math.inf  # passes above
    assert ray_cast(SQUARE, [-1.0, -1.0], [1.0, 1.0]) == pytest.approx(math.sqrt(2))  # through a corner
    dist, edge = ray_cast(SQUARE, [0.5, 2.0], [0.0, -1.0], return_edge=True)
    assert dist == pytest.approx(1.0)
    assert edge == 2
    assert ray_cast(SQUARE, [0.0, 0.5], [1.0, 0.0], t_min=1e-9) == pytest.approx(1.0)  # leaves its own edge


def test_ray_cast_is_vectorized_and_matches_single_rays():
    rng = np.random.default_rng(0)
    origins = rng.uniform(-2, 3, (200, 2))
    angles = rng.uniform(0, 2 * np.pi, 200)
    directions = np.stack((np.cos(angles), np.sin(angles)), axis=1)
    many = ray_cast(L_SHAPE, origins, directions)
    assert many.shape == (200,)
    single = [ray_cast(L_SHAPE, o, d) for o, d in zip(origins, directions, strict=True)]
    assert many == pytest.approx(np.array(single))
    assert np.isfinite(many).any() and np.isinf(many).any()
    hits = np.isfinite(many)
    points = origins[hits] + many[hits, None] * directions[hits]
    assert np.max(distance_to_contour(L_SHAPE, points)) < 1e-12
    same_origin = ray_cast(SQUARE, [0.5, 0.5], directions)
    assert same_origin.shape == (200,)
    assert np.all((same_origin >= 0.5 - 1e-12) & (same_origin <= math.sqrt(0.5) + 1e-12))


def test_ray_cast_circle_from_centre_and_outside():
    k, r = 128, 0.04
    c = circle(r, k)
    angles = np.linspace(0, 2 * np.pi, 77)
    d = ray_cast(c, np.zeros(2), np.stack((np.cos(angles), np.sin(angles)), axis=1))
    assert np.all(d <= r + 1e-12)
    assert np.all(d >= r * math.cos(math.pi / k) - 1e-12)
    assert ray_cast(c, [-1.0, 0.0], [1.0, 0.0]) == pytest.approx(1.0 - r)
    assert ray_cast(c, [-1.0, 0.0], [1.0, 0.0], t_min=1.0) == pytest.approx(1.0 + r)  # the far side


def test_ray_cast_rejects_zero_direction():
    with pytest.raises(InvalidParameterError, match='non-zero'):
        ray_cast(SQUARE, [0.0, 0.0], [0.0, 0.0])


@settings(max_examples=60, deadline=None)
@given(st.floats(0.01, 0.99), st.floats(0.01, 0.99), st.floats(0.0, 2 * math.pi))
def test_ray_from_inside_a_convex_polygon_always_hits_the_boundary(x, y, angle):
    d = ray_cast(SQUARE, [x, y], [math.cos(angle), math.sin(angle)])
    assert math.isfinite(d) and d > 0
    hit = np.array([x, y]) + d * np.array([math.cos(angle), math.sin(angle)])
    assert distance_to_contour(SQUARE, hit) < 1e-12


# --- point in polygon -------------------------------------------------------------------------

def test_point_in_polygon_square_and_concave():
    assert point_in_polygon(SQUARE, [0.5, 0.5])
    assert not point_in_polygon(SQUARE, [1.5, 0.5])
    assert not point_in_polygon(L_SHAPE, [0.7, 0.7])  # in the notch
    assert point_in_polygon(L_SHAPE, [0.2, 0.8])
    assert point_in_polygon(L_SHAPE, [0.8, 0.2])
    rng = np.random.default_rng(2)
    pts = rng.uniform(-0.2, 1.2, (500, 2))
    inside = point_in_polygon(L_SHAPE, pts)
    expected = ((pts >= 0) & (pts <= 1)).all(axis=1) & ~((pts[:, 0] > 0.4) & (pts[:, 1] > 0.4))
    assert np.array_equal(inside, expected)


def test_point_in_polygon_circle():
    c = circle(1.0, 128)
    rng = np.random.default_rng(5)
    pts = rng.uniform(-1.2, 1.2, (400, 2))
    r = np.linalg.norm(pts, axis=1)
    inside = point_in_polygon(c, pts)
    clear = (r < math.cos(math.pi / 128) - 1e-9) | (r > 1.0 + 1e-9)
    assert np.array_equal(inside[clear], r[clear] < 1.0)


# --- segments ---------------------------------------------------------------------------------

def test_segment_intersects_polygon_cases():
    assert segment_intersects_polygon([-1.0, 0.5], [2.0, 0.5], SQUARE)  # crosses
    assert not segment_intersects_polygon([-1.0, 2.0], [2.0, 2.0], SQUARE)  # passes above
    assert segment_intersects_polygon([0.2, 0.2], [0.8, 0.8], SQUARE)  # entirely inside
    assert segment_intersects_polygon([-1.0, 0.0], [2.0, 0.0], SQUARE)  # along an edge
    assert segment_intersects_polygon([1.0, 1.0], [2.0, 2.0], SQUARE)  # touches a corner
    assert not segment_intersects_polygon([-1.0, 1.001], [2.0, 1.001], SQUARE)  # 1 mm clear (palm)
    assert segment_intersects_polygon([-1.0, 1.0 + 1e-10], [2.0, 1.0 + 1e-10], SQUARE)  # within tol


def test_finger_segment_touching_only_at_its_tip():
    base, tip = np.array([0.5, -0.5]), np.array([0.5, 0.0])  # the tip is on the bottom edge
    assert segment_intersects_polygon(base, tip, SQUARE)  # the tip touches
    assert not segment_intersects_polygon(base, tip, SQUARE, exclude_end_eps=1e-3)
    through = np.array([0.5, 0.3])  # the tip has gone 0.3 into the object
    assert segment_intersects_polygon(base, through, SQUARE, exclude_end_eps=1e-3)
    # A finger reaching the concave corner of the L through the notch is fine; one that crosses an arm is not.
    assert not segment_intersects_polygon([0.9, 0.9], [0.4, 0.4], L_SHAPE, exclude_end_eps=1e-3)
    assert segment_intersects_polygon([0.9, 0.9], [0.1, 0.1], L_SHAPE, exclude_end_eps=1e-3)
    # A segment shorter than the excluded length has nothing left to test.
    assert not segment_intersects_polygon([0.5, -1e-4], [0.5, 0.0], SQUARE, exclude_end_eps=1e-3)
    with pytest.raises(InvalidParameterError):
        segment_intersects_polygon(base, tip, SQUARE, exclude_end_eps=-1.0)


def test_segment_tests_are_vectorized():
    rng = np.random.default_rng(9)
    a = rng.uniform(-0.5, 1.5, (300, 2))
    b = rng.uniform(-0.5, 1.5, (300, 2))
    many = segment_intersects_polygon(a, b, L_SHAPE)
    single = np.array([segment_intersects_polygon(p, q, L_SHAPE) for p, q in zip(a, b, strict=True)])
    assert many.shape == (300,)
    assert np.array_equal(many, single)
    # Dense sampling along each segment agrees with the exact test.
    t = np.linspace(0.0, 1.0, 2001)
    for p, q, hit in zip(a[:40], b[:40], many[:40], strict=True):
        samples = p + t[:, None] * (q - p)
        sampled = point_in_polygon(L_SHAPE, samples).any()
        if sampled:
            assert hit
    dist = segment_contour_distance(a, b, L_SHAPE)
    assert dist.shape == (300,)
    assert np.all(dist[~many] > 0)


def test_segment_contour_distance_values():
    assert segment_contour_distance([-1.0, 1.2], [2.0, 1.2], SQUARE) == pytest.approx(0.2)
    assert segment_contour_distance([2.0, 0.0], [3.0, 0.0], SQUARE) == pytest.approx(1.0)
    assert segment_contour_distance([-1.0, 0.5], [2.0, 0.5], SQUARE) == 0.0


# --- hulls and transforms ---------------------------------------------------------------------

def test_convex_hull_contains_all_points_and_is_ccw():
    rng = np.random.default_rng(4)
    pts = rng.normal(size=(60, 2))
    hull = convex_hull(pts)
    assert is_ccw(hull) and is_convex(hull)
    geo = ContourGeometry(hull)
    assert np.all(geo.contains(pts) | (geo.project(pts).distance < 1e-12))
    assert convex_hull([[0, 0], [1, 1], [2, 2]]).shape[0] == 2  # collinear: no area


def test_hull_centre():
    tri = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 3.0]])
    assert hull_centre(tri) == pytest.approx([1.0, 1.0])
    assert hull_centre([[0, 0], [1, 0], [3, 0]]) == pytest.approx([4 / 3, 0.0])  # collinear: the mean
    assert hull_centre([[2.0, 1.0]]) == pytest.approx([2.0, 1.0])
    assert hull_centre([[0, 0], [2, 0]]) == pytest.approx([1.0, 0.0])
    pts = np.vstack((SQUARE, [[0.9, 0.9], [0.8, 0.95]]))  # interior points do not move the hull centre
    assert hull_centre(pts) == pytest.approx([0.5, 0.5])
    kite = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 1.0], [0.0, 3.0]])
    assert hull_centre(kite) == pytest.approx(polygon_centroid(kite))


def test_transform_points():
    out = transform_points([[1.0, 0.0]], (1.0, 2.0, math.pi / 2))
    assert out == pytest.approx(np.array([[1.0, 3.0]]))
