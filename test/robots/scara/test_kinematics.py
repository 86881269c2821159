"""Partial IK of the planar hand: round trips, degenerate cases, bad input, collisions, the tree invariant.

Precision (measured, see the tests): fingertips of every completion are on their contacts
within 1e-9 m (typically 1e-13); interval edges of the abduction are refined to within
``EDGE_TOL`` (1e-9 rad) on the valid side, so the original abduction of a round trip is in the
domain within that tolerance even when it sits right at a constraint boundary; in joint space a
round trip recovers the original within ``max(1e-9, 1e-12 / sigma)``, where ``sigma`` is the
smallest singular value of the fingertips' Jacobian with respect to the non-abduction joints (it
is small only for nearly parallel fingers or a nearly straight elbow; 1e-9 holds for 92 % of
random configurations, the worst measured error is 1.3e-8 at sigma 5e-6).
"""

import functools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.domain import JointDomain
from grasp_ik_ros.core.robot import all_assignments
from grasp_ik_ros.errors import GraspIKError, InvalidContactsError, InvalidParameterError
from grasp_ik_ros.resources import default_robot_description, share_file
from grasp_ik_ros.robots.scara.model import RobotModel, wrap_angle
from grasp_ik_ros.robots.scara.partial_ik import PlanarHandIK

MU = 0.5
CONE = math.atan(MU)
TIP_TOL = 1e-9
EDGE_TOL = 1e-9  # the documented precision of interval edges (kinematics.EDGE_TOL)


@functools.cache
def model_of(name: str = 'scara_gripper.urdf', hierarchy: tuple | None = None) -> RobotModel:
    return RobotModel.from_urdf(share_file(f'urdf/{name}'), hierarchy=hierarchy)


@functools.cache
def ik_of(name: str = 'scara_gripper.urdf', hierarchy: tuple | None = None) -> PlanarHandIK:
    return PlanarHandIK(model_of(name, hierarchy), friction=MU)


def rotate(v: np.ndarray, angles: np.ndarray) -> np.ndarray:
    c, s = np.cos(angles), np.sin(angles)
    return np.stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1]], axis=1)


def contacts_of(model: RobotModel, q, rng=None, tilt: float = 0.0, contour=None) -> ContactSet:
    """Fingertips as contacts, outward normals opposite to the closing directions (tilted within the cone)."""
    k = model.fk(np.asarray(q, dtype=float))
    normals = -k.directions
    if rng is not None and tilt > 0:
        normals = rotate(normals, rng.uniform(-tilt, tilt, size=len(normals)))
    return ContactSet.create(k.tips, normals, contour=contour)


def random_cases(model: RobotModel, count: int, seed: int, tilt: float = 0.9 * CONE):
    """(q, contacts) for random configurations within the limits (contacts valid as a set)."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        q = model.lower + rng.random(len(model.joints)) * (model.upper - model.lower)
        try:
            out.append((q, contacts_of(model, q, rng, tilt)))
        except InvalidContactsError:  # two fingertips within 0.1 mm of each other
            continue
    return out


def sigma_min(model: RobotModel, qs: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Smallest singular value of d(fingertips)/d(all joints but the abduction), per configuration."""
    cols = [j for j in range(len(model.joints)) if model.joint_names[j] != model.abduction_joint]
    jac = np.zeros((len(qs), 2 * model.n_fingers, len(cols)))
    for c, j in enumerate(cols):
        qp, qm = qs.copy(), qs.copy()
        qp[:, j] += h
        qm[:, j] -= h
        jac[:, :, c] = (model.fk(qp).tips - model.fk(qm).tips).reshape(len(qs), -1) / (2 * h)
    return np.linalg.svd(jac, compute_uv=False)[:, -1]


def joint_distance(q: np.ndarray, q0: np.ndarray) -> np.ndarray:
    d = np.atleast_2d(q) - q0
    d[:, :3] = wrap_angle(d[:, :3])
    return np.abs(d).max(axis=1)


def leaves(aik, prefix=(), resolution: int = 3) -> np.ndarray:
    """Every leaf of the tree below ``prefix``; fails when a domain value has no completion."""
    hierarchy = aik.robot.hierarchy
    out = []

    def rec(p, offered):
        values = aik.domain(p).discretize(resolution)
        if offered and len(values) == 0:
            raise AssertionError(f'{hierarchy[len(p) - 1]} = {p[-1]!r} was offered but has no completion {p}')
        for v in values:
            pp = p + (float(v),)
            if len(pp) == len(hierarchy):
                out.append(aik.solution(pp))
            else:
                rec(pp, True)

    rec(tuple(float(v) for v in prefix), False)
    return np.array(out).reshape(-1, len(aik.robot.joints))


def assert_valid(model, qs, contacts, assignment):
    for q in qs:
        bad = model.violations(q, contacts, assignment, friction=MU, tol=TIP_TOL)
        assert not bad, (bad, q.tolist())


# ---------------------------------------------------------------------------- round trips
def round_trip(name: str, count: int, seed: int, resolution: int = 3):
    model, ik = model_of(name), ik_of(name)
    identity = tuple(range(model.n_fingers))
    cases = random_cases(model, count, seed)
    qs = np.array([q for q, _ in cases])
    tol_q = np.maximum(1e-9, 1e-12 / sigma_min(model, qs))
    ia = model.index(model.abduction_joint)
    worst_tip = 0.0
    misses = []
    for t, (q0, cs) in enumerate(cases):
        aik = ik.for_assignment(cs, identity)
        root = aik.domain(())
        a0 = q0[ia]
        assert root.contains(a0, tol=EDGE_TOL), (t, a0, root)
        # every leaf of the tree (resolution 3 over every range) is a valid grasp
        every = leaves(aik, (), resolution)
        assert len(every)
        assert_valid(model, every, cs, identity)
        # with the abduction fixed at its original value the original is among the completions
        found = leaves(aik, (a0,), resolution)
        assert_valid(model, found, cs, identity)
        worst_tip = max(worst_tip, float(np.abs(model.fk(np.vstack([every, found])).tips - cs.points).max()))
        d = joint_distance(found, q0).min() if len(found) else np.inf
        if d > tol_q[t]:
            misses.append((t, d, tol_q[t], q0.tolist()))
    assert not misses, misses[:5]
    assert worst_tip <= TIP_TOL
    return worst_tip


def test_round_trip_reference_hand():
    round_trip('scara_gripper.urdf', count=2000, seed=2024)


@pytest.mark.parametrize('name, count', [('scara_gripper_4f.urdf', 150), ('scara_gripper_5f.urdf', 100)])
def test_round_trip_extra_fingers(name, count):
    """With more than three fingers the extra fingers are equality constraints: isolated abductions."""
    round_trip(name, count=count, seed=99)


def test_extra_fingers_give_isolated_abductions():
    model = model_of('scara_gripper_4f.urdf')
    for q0, cs in random_cases(model, 30, seed=3):
        root = ik_of('scara_gripper_4f.urdf').for_assignment(cs, (0, 1, 2, 3)).domain(())
        assert len(root.intervals) == 0 and root.contains(q0[3], tol=1e-12)


def test_batched_assignments_equal_single_ones():
    model, ik = model_of(), ik_of()
    for _q0, cs in random_cases(model, 40, seed=8):
        together = ik.for_contacts(cs).assignments(all_assignments(3))
        for aik in together:
            alone = ik.for_assignment(cs, aik.assignment)
            a, b = aik.domain(()), alone.domain(())
            assert a.kind == b.kind and aik.feasible() == alone.feasible()
            np.testing.assert_array_equal(a.values, b.values)
            np.testing.assert_array_equal(a.intervals, b.intervals)


# ---------------------------------------------------------------------------- degenerate cases
def test_parallel_fingers_slide_as_a_family():
    model, ik = model_of(), ik_of()
    q0 = np.array([0.4, 1.1, -0.9, 0.0, 0.04, 0.05, 0.03])  # abduction 0: all finger lines parallel
    cs = contacts_of(model, q0)  # a box-like grasp: the thumb faces the two fingers
    assert abs(abs(float(np.dot(cs.normals[0], cs.normals[1]))) - 1.0) < 1e-12
    aik = ik.for_assignment(cs, (0, 1, 2))
    root = aik.domain(())
    assert root.contains(0.0, tol=0.0)
    slide = aik.domain((0.0,))
    assert slide.joint == 'finger_2_slide' and slide.kind == 'range' and slide.contains(q0[5], tol=0.0)
    lo, hi = slide.intervals[0]
    for s2 in (lo, 0.5 * (lo + hi), hi, q0[5]):
        f3 = aik.domain((0.0, s2))
        f1 = aik.domain((0.0, s2, f3.values[0]))
        assert f3.kind == 'single' and f1.kind == 'single'
        wrist = aik.domain((0.0, s2, f3.values[0], f1.values[0]))
        assert wrist.kind in ('single', 'finite') and len(wrist.values) <= 2  # elbow up / down
        # sliding the hand along the fingers changes the three slides together
        assert f3.values[0] - q0[6] == pytest.approx(s2 - q0[5], abs=1e-9)
        assert f1.values[0] - q0[4] == pytest.approx(q0[5] - s2, abs=1e-9)
    found = leaves(aik, (0.0, q0[5]))
    assert joint_distance(found, q0).min() <= 1e-9
    assert_valid(model, leaves(aik, (), 5), cs, (0, 1, 2))


def tangent_case():
    """A hand with non-concurrent finger lines, and contacts where its two palm angles merge.

    The thumb is moved to x = 0.09; the palm angles merge at the abduction ``a_star``
    (A^2 + B^2 = C^2 there). For three finger lines the determinant is
    A cos(theta) + B sin(theta) + C; its derivative at a solution vanishes exactly when
    sum_i c_i (s_i + d_i . b_i) = 0 (c_i: the cross products of the other two finger normals),
    so solving that for one slide gives a double root. (For the reference
    hand the three lines always meet in one point, so C = 0 and the two palm angles are always pi
    apart: the tangent case cannot occur there.)
    """
    reference = default_robot_description().read_text()
    thumb = '<origin xyz="0.08 -0.06 0" rpy="0 0 1.5707963267948966"/>'
    assert thumb in reference, 'the thumb of the reference URDF moved: update this test'
    model = RobotModel.from_urdf(text=reference.replace(thumb, thumb.replace('0.08', '0.09')))
    rng = np.random.default_rng(17)
    while True:
        q = model.lower + rng.random(7) * (model.upper - model.lower)
        q[1] = rng.choice([-1, 1]) * rng.uniform(0.6, 2.0)
        a = q[3] = rng.uniform(0.15, 0.4)
        bases, dirs = model.finger_lines(a)
        ang = np.arctan2(dirs[:, 1], dirs[:, 0])
        c = np.sin(ang[[2, 0, 1]] - ang[[1, 2, 0]])  # c_i = m_{i+1} x m_{i+2}
        k = int(np.argmax(np.abs(c)))
        db = np.sum(dirs * bases, axis=1)
        s = q[4:].copy()
        s[k] = 0.0
        s[k] = -(np.dot(c, s) + np.dot(c, db)) / c[k]
        if 0.02 <= s[k] <= 0.09 and np.all((q[4:] > 0.02) & (q[4:] < 0.09)):
            q[4:] = s
            return model, q


def test_one_palm_angle_where_two_roots_merge():
    model, q0 = tangent_case()
    ik = PlanarHandIK(model, friction=MU)
    cs = contacts_of(model, q0)
    aik = ik.for_assignment(cs, (0, 1, 2))
    a_star = q0[3]
    root = aik.domain(())
    assert root.contains(a_star, tol=EDGE_TOL)
    edges = np.concatenate([root.intervals.ravel(), root.values])
    assert np.min(np.abs(edges - a_star)) <= EDGE_TOL  # the merge is the edge of the valid abductions
    at = aik.domain((a_star,))
    assert at.kind == 'single', at  # one palm angle: one value of each slide
    found = leaves(aik, (a_star,))
    assert_valid(model, found, cs, (0, 1, 2))
    palm = model.fk(found).palm[:, 2]
    assert np.abs(wrap_angle(palm - palm[0])).max() <= 1e-9
    assert joint_distance(found, q0).min() <= 1e-9
    # on one side of the merge two palm angles, on the other none
    sides = [aik.domain((a_star + d,)) for d in (-1e-5, 1e-5)]
    assert sorted(d.kind for d in sides) == ['empty', 'finite'], sides
    two = next(d for d in sides if d.kind == 'finite')
    assert len(two.values) == 2 and np.ptp(two.values) > 1e-7


def test_no_solution_is_empty_not_an_error():
    model, ik = model_of(), ik_of()
    q0 = np.array([0.2, 0.9, -0.5, 0.2, 0.05, 0.05, 0.05])
    far = contacts_of(model, q0)
    far = ContactSet.create(far.points + [2.0, 0.0], far.normals)  # out of the arm's reach
    wide = ContactSet.create([[0.4, 0.0], [0.6, 0.3], [0.2, 0.3]], [[0, -1], [1, 0], [-1, 0]])  # wider than the hand
    for cs in (far, wide):
        for aik in ik.for_contacts(cs).assignments(all_assignments(3)):
            assert not aik.feasible()
            assert aik.domain(()).kind == 'empty'
            assert aik.domain((0.25,)).kind == 'empty'
            assert len(aik.all_solutions(5)) == 0


def test_elbow_up_and_down():
    model, ik = model_of(), ik_of()
    rng = np.random.default_rng(23)
    done = 0
    while done < 5:
        q0 = model.lower + rng.random(7) * (model.upper - model.lower)
        q0[1] = rng.choice([-1, 1]) * rng.uniform(0.5, 2.0)
        arm = model.arm_ik(model.fk(q0).palm)
        other = 1 if q0[1] < 0 else 0
        q1 = q0.copy()
        q1[:3] = arm.shoulder[other], arm.elbow[other], arm.wrist[other]
        if not model.within_limits(q1):
            continue
        cs = contacts_of(model, q0)
        aik = ik.for_assignment(cs, (0, 1, 2))
        prefix = tuple(q0[model.index(n)] for n in model.hierarchy[:4])
        wrist = aik.domain(prefix)
        assert wrist.joint == 'wrist' and wrist.kind == 'finite' and len(wrist.values) == 2, wrist
        sols = np.array([leaves(aik, prefix + (w,))[0] for w in wrist.values])
        assert np.sign(sols[0, 1]) == -np.sign(sols[1, 1])  # one elbow up (< 0), one elbow down
        assert joint_distance(sols, q0).min() <= 1e-9 and joint_distance(sols, q1).min() <= 1e-9
        palms = model.fk(sols).palm
        assert np.abs(palms[0, :2] - palms[1, :2]).max() <= 1e-9
        assert abs(float(wrap_angle(palms[0, 2] - palms[1, 2]))) <= 1e-9
        done += 1


@pytest.mark.parametrize('joint, value', [('finger_2_slide', 0.0), ('finger_1_slide', 0.11), ('finger_3_slide', 0.11),
                                          ('finger_3_slide', 0.0)])
def test_finger_at_its_stroke_limit_is_found(joint, value):
    model, ik = model_of(), ik_of()
    for q0, _ in random_cases(model, 10, seed=41):
        q0[model.index(joint)] = value
        cs = contacts_of(model, q0)
        aik = ik.for_assignment(cs, (0, 1, 2))
        assert aik.domain(()).contains(q0[3], tol=EDGE_TOL)
        found = leaves(aik, (q0[3],))
        assert joint_distance(found, q0).min() <= 1e-9
        assert_valid(model, found, cs, (0, 1, 2))
        assert np.all(found[:, model.index(joint)] >= 0.0) and np.all(found[:, model.index(joint)] <= 0.11)


# ---------------------------------------------------------------------------- bad input
GOOD_POINTS = [[0.40, 0.0], [0.45, 0.05], [0.35, 0.06]]
GOOD_NORMALS = [[0.0, -1.0], [1.0, 0.0], [-1.0, 0.0]]


@pytest.mark.parametrize('points, normals, words', [
    ([[0.4, math.nan], [0.45, 0.05], [0.35, 0.06]], GOOD_NORMALS, ['points[0]', 'NaN or infinite']),
    (GOOD_POINTS, [[0.0, -1.0], [math.inf, 0.0], [-1.0, 0.0]], ['normals[1]', 'NaN or infinite']),
    ([[0.4, 0.0, 0.0], [0.45, 0.05, 0.02], [0.35, 0.06, 0.0]], GOOD_NORMALS, ['points[1]', 'off the plane', '|z|']),
    (GOOD_POINTS, [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [-1.0, 0.0, 0.5]], ['normals[2]', 'off the plane']),
    ([[0.4, 0.0], [0.4, 0.0], [0.35, 0.06]], GOOD_NORMALS, ['contacts 0 and 1 coincide', 'at least']),
    (GOOD_POINTS, [[0.0, -1.0], [0.0, 0.0], [-1.0, 0.0]], ['normals[1]', 'zero length']),
    (GOOD_POINTS, GOOD_NORMALS[:2], ['3 points but 2 normals']),
    ([[0.4, 'x'], [0.45, 0.05], [0.35, 0.06]], GOOD_NORMALS, ['numeric']),
])
def test_invalid_contacts_are_refused_with_a_reason(points, normals, words):
    with pytest.raises(InvalidContactsError) as info:
        ContactSet.create(points, normals)
    assert isinstance(info.value, GraspIKError)
    for w in words:
        assert w in str(info.value), str(info.value)


def test_contact_count_must_match_the_fingers():
    cs = ContactSet.create(GOOD_POINTS[:2], GOOD_NORMALS[:2])
    with pytest.raises(InvalidContactsError, match='2 contacts given but the hand has 3 fingers'):
        ik_of().for_contacts(cs)
    four = ContactSet.create(GOOD_POINTS + [[0.5, 0.1]], GOOD_NORMALS + [[1.0, 0.0]])
    with pytest.raises(InvalidContactsError, match='exactly 3'):
        ik_of().for_assignment(four, (0, 1, 2))
    ik_of('scara_gripper_4f.urdf').for_assignment(four, (0, 1, 2, 3))  # the 4-finger hand takes them


@pytest.mark.parametrize('assignment', [(0, 0, 1), (0, 1), (0, 1, 3), (1.5, 0, 2), ('a', 'b', 'c'), 7, (True, 0, 2)])
def test_assignment_must_be_a_permutation(assignment):
    cs = ContactSet.create(GOOD_POINTS, GOOD_NORMALS)
    ctx = ik_of().for_contacts(cs)
    with pytest.raises(InvalidContactsError, match='permutation of 0..2'):
        ctx.assignment(assignment)
    with pytest.raises(InvalidContactsError, match='permutation'):
        ctx.assignments([(0, 1, 2), assignment])
    assert ctx.assignment((2.0, 0, np.int64(1))).assignment == (2, 0, 1)


@pytest.mark.parametrize('friction', [-0.1, math.nan, math.inf, 'x', None, True])
def test_bad_friction_is_refused(friction):
    with pytest.raises(InvalidParameterError, match='friction coefficient must be a finite number >= 0'):
        PlanarHandIK(model_of(), friction=friction)


def test_bad_tree_requests_are_refused():
    model = model_of()
    q0 = np.array([0.2, 0.9, -0.5, 0.2, 0.05, 0.05, 0.05])
    aik = ik_of().for_assignment(contacts_of(model, q0), (0, 1, 2))
    with pytest.raises(InvalidParameterError, match='resolution'):
        aik.domain(()).discretize(1)
    with pytest.raises(InvalidParameterError, match='already fixes every joint'):
        aik.domain(tuple(q0))
    with pytest.raises(InvalidParameterError, match='needs all 7'):
        aik.solution((0.2,))
    with pytest.raises(InvalidParameterError, match='no solution'):
        aik.solution((0.2, 0.05, 0.05, 0.05, 0.0, 0.0, 0.0))


# ---------------------------------------------------------------------------- collisions
def palm_to_world(model, q, pts):
    x, y, phi = model.fk(q).palm
    return rotate(np.asarray(pts, dtype=float), np.full(len(pts), phi)) + [x, y]


def test_finger_through_a_concave_object_is_rejected():
    model = model_of()
    q0 = np.array([0.3, 1.2, -0.8, 0.2, 0.03, 0.05, 0.05])
    tips_palm = model.fk(np.array([0.0, 0.0, 0.0] + q0[3:].tolist())).tips - [model.link_lengths[0]
                                                                             + model.link_lengths[1]
                                                                             + model.palm_offset, 0.0]
    t1 = tips_palm[0]  # the thumb's tip, below
    left, right = sorted(tips_palm[1:], key=lambda t: t[0])  # the two fingers' tips, above
    y0 = left[1]
    assert abs(right[1] - y0) < 1e-12  # the fingers' tips are level (equal slides, symmetric abduction)
    # convex: the triangle of the fingertips; the fingers reach it from outside
    triangle = palm_to_world(model, q0, [t1, right, left])
    # concave: the same triangle with a bar on a stem rising from its top edge, across the body
    # of the finger holding the right contact (the stem stays clear of the left finger)
    sl, sr, br = left[0] + 0.005, left[0] + 0.009, right[0] + 0.04
    concave = palm_to_world(model, q0, [t1, right, [sr, y0], [sr, 0.025], [br, 0.025], [br, 0.035], [sl, 0.035],
                                        [sl, y0], left])
    ik = ik_of()
    plain = contacts_of(model, q0)
    with_triangle = contacts_of(model, q0, contour=triangle)
    with_bar = contacts_of(model, q0, contour=concave)
    assert model.violations(q0, with_triangle, (0, 1, 2), tol=TIP_TOL) == []
    assert model.violations(q0, with_bar, (0, 1, 2), tol=TIP_TOL) == ['a finger or the palm passes through the object']
    for cs in (plain, with_triangle):
        found = leaves(ik.for_assignment(cs, (0, 1, 2)), (q0[3],))
        assert joint_distance(found, q0).min() <= 1e-9
    blocked = ik.for_assignment(with_bar, (0, 1, 2))
    at = leaves(blocked, (q0[3],))
    assert len(at) == 0 or joint_distance(at, q0).min() > 1e-3
    everything = leaves(blocked, (), 5)
    assert_valid(model, everything, with_bar, (0, 1, 2))
    assert np.all(joint_distance(everything, q0) > 1e-3)


# ---------------------------------------------------------------------------- every value has a completion
HIERARCHIES = [
    None,  # the default (the paper's Fig. 6 order)
    ('wrist', 'abduction', 'finger_1_slide', 'finger_2_slide', 'finger_3_slide', 'shoulder', 'elbow'),
    ('finger_1_slide', 'finger_2_slide', 'abduction', 'finger_3_slide', 'wrist', 'elbow', 'shoulder'),
]


@settings(max_examples=120, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), hierarchy=st.sampled_from(HIERARCHIES), data=st.data())
def test_every_domain_value_has_a_completion(seed, hierarchy, data):
    model, ik = model_of(hierarchy=hierarchy), ik_of(hierarchy=hierarchy)
    q0, cs = random_cases(model, 1, seed)[0]
    assignment = data.draw(st.sampled_from(all_assignments(3)), label='assignment')
    aik = ik.for_assignment(cs, assignment if data.draw(st.booleans(), label='any assignment') else (0, 1, 2))
    prefix = ()
    while len(prefix) < len(model.hierarchy):
        dom = aik.domain(prefix)
        resolution = data.draw(st.integers(2, 8), label='R')
        values = dom.discretize(resolution)
        if not prefix and len(values) == 0:
            return  # an assignment without solutions
        assert len(values), f'{model.hierarchy[len(prefix) - 1]} = {prefix[-1]} was offered without completion'
        assert all(dom.contains(v, tol=0.0) for v in values)
        prefix += (float(values[data.draw(st.integers(0, len(values) - 1), label='pick')]),)
    q = aik.solution(prefix)
    for name, v in zip(model.hierarchy, prefix):
        assert abs(float(wrap_angle(q[model.index(name)] - v))) <= 1e-9
    assert model.violations(q, cs, aik.assignment, friction=MU, tol=TIP_TOL) == []


@pytest.mark.parametrize('hierarchy', HIERARCHIES[1:] + [
    ('shoulder', 'elbow', 'wrist', 'abduction', 'finger_1_slide', 'finger_2_slide', 'finger_3_slide')])
def test_custom_hierarchy_round_trip(hierarchy):
    """In any joint order, the original configuration's values are in every domain along its own path."""
    model, ik = model_of(hierarchy=hierarchy), ik_of(hierarchy=hierarchy)
    cases = random_cases(model, 150, seed=32)
    tol_q = np.maximum(1e-9, 1e-12 / sigma_min(model, np.array([q for q, _ in cases])))
    for (q0, cs), tol in zip(cases, tol_q):
        aik = ik.for_assignment(cs, (0, 1, 2))
        path = tuple(float(q0[model.index(n)]) for n in hierarchy)
        for depth in range(len(path)):
            dom = aik.domain(path[:depth])
            assert dom.contains(path[depth], tol=max(EDGE_TOL, tol)), (hierarchy[depth], path[depth], dom)
        assert joint_distance(aik.solution(path), q0)[0] <= tol
        assert_valid(model, leaves(aik, (), 4), cs, (0, 1, 2))


def test_every_value_has_a_completion_on_whole_trees():
    model, ik = model_of(), ik_of()
    for _q0, cs in random_cases(model, 30, seed=5):
        for aik in ik.for_contacts(cs).assignments(all_assignments(3)):
            for resolution in (2, 5, 8):
                assert_valid(model, leaves(aik, (), resolution), cs, aik.assignment)


# ---------------------------------------------------------------------------- domains
def test_joint_domain_kinds_and_discretization():
    empty = JointDomain('j', np.zeros(0), np.zeros((0, 2)))
    single = JointDomain('j', np.array([0.3]), np.zeros((0, 2)))
    finite = JointDomain('j', np.array([0.1, 0.3]), np.zeros((0, 2)))
    ranged = JointDomain('j', np.array([0.9]), np.array([[0.0, 0.2], [0.4, 0.5]]))
    assert [d.kind for d in (empty, single, finite, ranged)] == ['empty', 'single', 'finite', 'range']
    assert empty.empty and len(empty.discretize(5)) == 0
    v = ranged.discretize(6)
    assert {0.0, 0.2, 0.4, 0.5, 0.9} <= set(v.tolist()) and np.all(np.diff(v) > 0)
    assert all(ranged.contains(x, tol=0.0) for x in v)
    assert ranged.contains(0.1) and not ranged.contains(0.3) and finite.contains(0.1 + 5e-10)
    assert not empty.contains(0.0)


# ---------------------------------------------------------------------------- the two evaluation paths
def offset_model() -> RobotModel:
    """The shipped hand with its finger bases off their pivots (the closed form's other base formula)."""
    from dataclasses import replace

    model = model_of()
    shifts = [(0.004, -0.003), (-0.002, 0.005), (0.003, 0.002)]
    return replace(model, fingers=tuple(replace(f, offset=s) for f, s in zip(model.fingers, shifts)))


@pytest.mark.parametrize('name, contour', [('scara_gripper.urdf', False), ('scara_gripper.urdf', True),
                                           ('scara_gripper_5f.urdf', False), ('offset', True)])
def test_single_point_and_batch_evaluations_agree(name, contour):
    """The plain-float single-point evaluation and the numpy batch one give the same answers."""
    if name == 'offset':
        model = offset_model()
        assert model.partial_ik(MU).hand.has_offset
        ik = model.partial_ik(MU)
    else:
        model, ik = model_of(name), ik_of(name)
    rng = np.random.default_rng(12)
    for q0, cs in random_cases(model, 8, seed=13):
        if contour:
            cs = contacts_of(model, q0, contour=cs.points.mean(axis=0) + 0.9 * (cs.points - cs.points.mean(axis=0)))
        ctx = ik.for_contacts(cs)
        ctx.assignments(all_assignments(model.n_fingers)[:6])
        xs = np.concatenate([rng.uniform(ik.a_lo, ik.a_hi, 30), [q0[3], 0.0, 1e-7, ik.a_hi]])
        for row in range(6):
            batch = ctx._spread_eval(np.concatenate([xs, xs]), np.full(2 * len(xs), row))
            paths = [ctx._point_general] + ([ctx._point3] if model.n_fingers == 3 else [])
            for path in paths:
                for k, x in enumerate(xs):
                    roots = path(row, float(x), (0, 1))
                    ok = np.array(roots[0][2] + roots[1][2])
                    margin = np.array(roots[0][1] + roots[1][1])
                    q = np.array(roots[0][0] + roots[1][0])
                    np.testing.assert_array_equal(ok, batch.ok[k])
                    np.testing.assert_array_equal(np.isfinite(margin), np.isfinite(batch.margin[k]))
                    fin = np.isfinite(margin)
                    scale = np.maximum(1.0, np.abs(margin[fin]))
                    assert np.all(np.abs(margin[fin] - batch.margin[k][fin]) <= 1e-12 * scale)
                    if ok.any():
                        assert np.abs(q[ok] - batch.q[k][ok]).max() <= 1e-12


def test_single_configuration_fk_is_the_batched_one():
    from grasp_ik_ros.bench.context import urdf_variants

    rng = np.random.default_rng(12)
    for path in urdf_variants().values():
        robot = RobotModel.from_urdf(str(path))
        qs = robot.lower + rng.random((300, len(robot.joints))) * (robot.upper - robot.lower)
        batch = robot.fk(qs)
        for k, q in enumerate(qs):
            one = robot.fk(q)  # the plain-float path
            for name, value in vars(one).items():
                assert np.array_equal(value, getattr(batch, name)[k]), (path.name, name)
