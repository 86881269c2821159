"""Grasp features: analytic values, invariances, missing data, and never NaN."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.features import ContourFeatures, FeatureSet, FeatureValues, evaluate
from grasp_ik_ros.core.geometry import ContourGeometry, rotation
from grasp_ik_ros.errors import InvalidContactsError, InvalidParameterError
from grasp_ik_ros.sim.objects import OBJECT_CLASSES, make_object

FEATURES = ContourFeatures()
SCALES = FEATURES.scales


def circle(radius, k=128, centre=(0.0, 0.0)):
    t = np.linspace(0.0, 2.0 * np.pi, k, endpoint=False)
    return np.stack((centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t)), axis=1)


def on_contour(contour, s):
    geo = ContourGeometry(contour)
    pts = geo.point_at(s)
    return ContactSet.create(pts, geo.normal_at(pts), contour)


def test_names_and_sizes():
    assert FEATURES.local_names == ('com_distance', 'convexity_r0.01', 'convexity_r0.02', 'convexity_r0.04')
    assert FEATURES.global_names == ('hull_com_distance', 'normal_angle_r0.01', 'normal_angle_r0.02',
                                     'normal_angle_r0.04')
    assert isinstance(FEATURES, FeatureSet)
    one = ContourFeatures(scales=(0.015,))
    assert len(one.local_names) == 2 and len(one.global_names) == 2


@pytest.mark.parametrize('scales', [(0.0,), (-0.01,), (float('nan'),), ('a',)])
def test_bad_scales_are_rejected(scales):
    with pytest.raises(InvalidParameterError):
        ContourFeatures(scales=scales)


@pytest.mark.parametrize('radius', [0.02, 0.03, 0.045])
def test_circle_convexity_is_uniform_positive_and_analytic(radius):
    c = circle(radius, 128, (0.4, 0.1))
    rng = np.random.default_rng(int(radius * 1000))
    s = rng.uniform(0, 2 * np.pi * radius, 3)
    values = FEATURES.compute(on_contour(c, s))
    local = values.local
    assert values.local_mask.all() and values.global_mask.all()
    assert local[:, 0] == pytest.approx(np.full(3, radius), rel=1e-3)
    for k, r in enumerate(SCALES):
        conv = local[:, 1 + k]
        exact = radius * (1 - math.cos(r / radius)) / r
        assert np.all(conv > 0)
        assert conv == pytest.approx(np.full(3, exact), rel=0.02)
        assert np.ptp(conv) < 0.01 * exact  # the same at every point
    # The small-scale value is close to the r / (2R) approximation.
    assert local[:, 1] == pytest.approx(np.full(3, SCALES[0] / (2 * radius)), rel=0.03)
    # Convexity grows with the scale on a circle.
    assert np.all(np.diff(local[:, 1:], axis=1) > 0)


def test_circle_symmetric_grasp_global_features():
    r = 0.03
    c = circle(r, 120)
    s = ContourGeometry(c).cumulative[[0, 40, 80]]  # three contacts 120 degrees apart, on vertices
    values = FEATURES.compute(on_contour(c, s))
    assert values.global_[0] == pytest.approx(0.0, abs=1e-9)  # hull centre at the COM
    # The outward normal points away from the hull centre: the angle is pi.
    assert values.global_[1:] == pytest.approx(np.full(3, math.pi), abs=1e-6)


def test_square_edge_point_has_zero_convexity():
    side = 0.1
    square = np.array([[0, 0], [side, 0], [side, side], [0, side]], dtype=float) + [0.3, -0.2]
    # Midpoints of three edges: every chord (up to 0.04 each way) stays on the edge.
    values = FEATURES.compute(on_contour(square, [0.05, 0.15, 0.25]))
    assert np.abs(values.local[:, 1:]).max() < 1e-12
    # 0.015 from a corner: flat at the 0.01 scale, convex at the larger ones.
    near_corner = FEATURES.compute(on_contour(square, [0.085, 0.15, 0.25])).local[0]
    assert abs(near_corner[1]) < 1e-12
    assert near_corner[2] > 0.05 and near_corner[3] > near_corner[2] * 0.5
    # A right-angle corner, centred chord: signed distance r / sqrt(2) / r.
    corner = FEATURES.compute(on_contour(square, [0.1, 0.15, 0.25])).local[0]
    assert corner[1:] == pytest.approx(np.full(3, 1 / math.sqrt(2)), rel=1e-9)


def test_concave_points_have_negative_convexity():
    # The L's inner corner: negative at every scale, the mirror image of an outer corner.
    a, t = 0.07, 0.03
    poly = np.array([[0, 0], [a, 0], [a, t], [t, t], [t, a], [0, a]], dtype=float)
    geo = ContourGeometry(poly)
    s_corner = geo.cumulative[3]
    values = FEATURES.compute(on_contour(poly, [s_corner, 0.02, s_corner + 0.2]))
    assert values.local[0, 1:] == pytest.approx(np.full(3, -1 / math.sqrt(2)), rel=1e-9)
    # The bottom of the notched disc's slot.
    disc = make_object('notched_disc', np.random.default_rng(3))
    bottom = disc.contour[-2:].mean(axis=0)  # the slot's bottom edge joins the last two vertices
    cs = disc.contact_set([bottom, disc.contour[30], disc.contour[70]])
    conv = FEATURES.compute(cs).local
    assert np.all(conv[0, 1:] < -0.1)
    assert np.all(conv[1:, 1:] > 0)  # on the rim


def random_rigid(rng):
    return rotation(rng.uniform(-np.pi, np.pi)), rng.uniform(-1, 1, 2)


@pytest.mark.parametrize('object_class', OBJECT_CLASSES)
def test_rotation_and_translation_invariance(object_class):
    rng = np.random.default_rng(17)
    obj = make_object(object_class, rng)
    s = obj.geometry.perimeter * (np.array([0.05, 0.4, 0.7]) + rng.uniform(0, 0.05, 3))
    cs = obj.contact_set(obj.geometry.point_at(s))
    base = FEATURES.compute(cs)
    R, t = random_rigid(rng)
    moved = ContactSet.create(cs.points @ R.T + t, cs.normals @ R.T, cs.contour @ R.T + t)
    other = FEATURES.compute(moved)
    assert other.local == pytest.approx(base.local, abs=1e-9)
    assert other.global_ == pytest.approx(base.global_, abs=1e-9)


def test_contact_order_permutes_local_rows_and_keeps_global():
    obj = make_object('irregular_polygon', np.random.default_rng(2))
    cs = obj.contact_set(obj.geometry.point_at(obj.geometry.perimeter * np.array([0.1, 0.45, 0.8])))
    base = FEATURES.compute(cs)
    order = [2, 0, 1]
    perm = FEATURES.compute(cs.permuted(order))
    assert perm.local == pytest.approx(base.local[order], abs=1e-12)
    assert perm.global_ == pytest.approx(base.global_, abs=1e-12)


def test_without_contour_but_with_com():
    obj = make_object('ellipse', np.random.default_rng(4))
    full = obj.contact_set(obj.geometry.point_at(obj.geometry.perimeter * np.array([0.0, 0.3, 0.6])))
    cs = ContactSet.create(full.points, full.normals, com=full.com)
    values = FEATURES.compute(cs)
    assert values.local_mask.tolist() == [True, False, False, False]
    assert values.global_mask.tolist() == [True, True, True, True]
    assert np.all(values.local[:, 1:] == 0.0)
    assert values.local[:, 0] == pytest.approx(np.linalg.norm(full.points - full.com, axis=1))
    assert values.global_[0] == pytest.approx(FEATURES.compute(full).global_[0])
    # The angle features use the given normals, so they are equal at every scale.
    h = full.points.mean(axis=0)
    v = h - full.points
    cos = np.einsum('ij,ij->i', v, full.normals) / np.linalg.norm(v, axis=1)
    expected = np.arccos(np.clip(cos, -1, 1)).mean()
    assert values.global_[1:] == pytest.approx(np.full(3, expected))
    assert FEATURES.missing(cs) == ['convexity_r0.01', 'convexity_r0.02', 'convexity_r0.04']


def test_without_contour_or_com_the_distances_are_missing_not_substituted():
    cs = ContactSet.create([[0.4, 0.0], [0.45, 0.02], [0.42, 0.05]], [[0, -1], [1, 0], [0, 1]])
    values = FEATURES.compute(cs)
    assert values.local_mask.tolist() == [False] * 4
    assert values.global_mask.tolist() == [False, True, True, True]
    assert np.all(values.local == 0.0) and values.global_[0] == 0.0
    assert FEATURES.missing(cs) == ['com_distance', 'convexity_r0.01', 'convexity_r0.02', 'convexity_r0.04',
                                    'hull_com_distance']
    lmask, gmask = FEATURES.masks(cs)
    assert lmask.tolist() == values.local_mask.tolist() and gmask.tolist() == values.global_mask.tolist()
    assert FEATURES.local(cs).shape == (3, 4) and FEATURES.global_(cs).shape == (4,)


def test_single_contact_and_contact_at_the_com():
    c = circle(0.03, 128)
    one = FEATURES.compute(on_contour(c, [0.01]))
    assert one.global_mask.tolist() == [True, False, False, False]  # no direction to the hull centre
    assert np.all(np.isfinite(one.local)) and np.all(np.isfinite(one.global_))
    # A COM given on a contact: distance 0, no division.
    cs = ContactSet.create([[0.0, 0.0], [0.1, 0.0]], [[1, 0], [-1, 0]], com=[0.0, 0.0])
    values = FEATURES.compute(cs)
    assert values.local[0, 0] == 0.0
    assert np.all(np.isfinite(values.global_))


def test_scale_longer_than_half_the_perimeter_stays_finite():
    tiny = circle(0.004, 64)  # perimeter 0.025 m, shorter than 2 x 0.04
    values = FEATURES.compute(on_contour(tiny, [0.0, 0.008, 0.016]))
    assert np.all(np.isfinite(values.local)) and np.all(np.isfinite(values.global_))
    exact_half = ContourFeatures(scales=(ContourGeometry(tiny).perimeter / 2,))
    values = exact_half.compute(on_contour(tiny, [0.0, 0.008, 0.016]))  # the chord has no length
    assert np.all(np.isfinite(values.local)) and np.all(np.isfinite(values.global_))


class ConstantFeatures:
    """A plug-in feature set without ``compute``: one local feature, one global, one of them NaN."""

    local_names = ('one',)
    global_names = ('bad',)

    def local(self, contacts):
        return np.ones((contacts.n, 1))

    def global_(self, contacts):
        return np.array([np.nan])

    def masks(self, contacts):
        return np.array([True]), np.array([True])

    def missing(self, contacts):
        return []


def test_evaluate_accepts_plug_in_feature_sets_and_masks_out_nan():
    cs = ContactSet.create([[0.4, 0.0], [0.45, 0.02]], [[0, -1], [1, 0]])
    fs = ConstantFeatures()
    assert isinstance(fs, FeatureSet)
    values = evaluate(fs, cs)
    assert isinstance(values, FeatureValues)
    assert values.local.tolist() == [[1.0], [1.0]]
    assert values.global_.tolist() == [0.0] and values.global_mask.tolist() == [False]


def test_evaluate_rejects_wrong_shapes():
    class Wrong(ConstantFeatures):
        def local(self, contacts):
            return np.ones((contacts.n + 1, 1))

    cs = ContactSet.create([[0.4, 0.0], [0.45, 0.02]], [[0, -1], [1, 0]])
    with pytest.raises(InvalidParameterError, match='expected'):
        evaluate(Wrong(), cs)


coordinate = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
point = st.tuples(coordinate, coordinate)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(points=st.lists(point, min_size=1, max_size=5),
       normals=st.lists(point, min_size=5, max_size=5),
       contour=st.one_of(st.none(), st.lists(point, min_size=3, max_size=12)),
       com=st.one_of(st.none(), point))
def test_random_contact_sets_never_give_nan_or_inf(points, normals, contour, com):
    try:
        cs = ContactSet.create(points, normals[:len(points)], contour=contour, com=com)
    except InvalidContactsError:
        assume(False)
    values = FEATURES.compute(cs)
    n = len(points)
    assert values.local.shape == (n, 4) and values.global_.shape == (4,)
    assert np.all(np.isfinite(values.local)) and np.all(np.isfinite(values.global_))
    assert np.all(values.local[:, ~values.local_mask] == 0.0)
    assert np.all(values.global_[~values.global_mask] == 0.0)
    assert np.all((values.global_[1:] >= 0) & (values.global_[1:] <= math.pi + 1e-12))
    assert values.local_mask[1:].all() == (cs.contour is not None)


@settings(max_examples=60, deadline=None)
@given(st.sampled_from(OBJECT_CLASSES), st.integers(0, 10_000),
       st.lists(st.floats(0.0, 1.0), min_size=1, max_size=4))
def test_random_contacts_on_database_objects_are_finite(object_class, seed, fractions):
    obj = make_object(object_class, np.random.default_rng(seed))
    s = obj.geometry.perimeter * np.array(fractions)
    pts = obj.geometry.point_at(s)
    try:
        cs = obj.contact_set(pts)
    except InvalidContactsError:
        assume(False)
    values = FEATURES.compute(cs)
    assert values.local_mask.all()
    assert np.all(np.isfinite(values.local)) and np.all(np.isfinite(values.global_))
    assert np.all(np.abs(values.local[:, 1:]) <= 1.0 + 1e-9)  # |distance to chord| <= r_k
