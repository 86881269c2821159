"""The simulated demonstrator (issue 4): valid grasps, determinism, class preferences, held-out queries."""

import math

import numpy as np
import pytest

from grasp_ik_ros.core.geometry import ContourGeometry, convex_hull
from grasp_ik_ros.errors import InvalidParameterError
from grasp_ik_ros.robots.scara.model import RobotModel
from grasp_ik_ros.sim.demonstrator import CLASS_STYLES, GRASP_TYPES, ClassStyle, Demonstrator
from grasp_ik_ros.sim.objects import OBJECT_CLASSES, make_object

ROBOT = RobotModel.from_urdf()
ROUND = ('circle', 'ellipse', 'regular_polygon', 'irregular_polygon')


@pytest.fixture(scope='module')
def recording():
    demo = Demonstrator(ROBOT, seed=0)
    examples = demo.record(60, seed=0)
    return demo, examples


@pytest.fixture(scope='module')
def boxes():
    return Demonstrator(ROBOT, seed=0).record(24, seed=5, classes=['square', 'rectangle'])


def same(a, b):
    """Two example lists are identical, value for value."""
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert x.source == y.source
        assert x.assignment == y.assignment
        assert x.joints == y.joints
        assert np.array_equal(x.contacts.points, y.contacts.points)
        assert np.array_equal(x.contacts.normals, y.contacts.normals)
        assert np.array_equal(x.contacts.contour, y.contacts.contour)
        assert x.extra == y.extra


def test_every_example_is_fk_valid_within_limits_friction_and_collision_free(recording):
    _, examples = recording
    assert len(examples) == 60
    assert {ex.source.object_class for ex in examples} == set(OBJECT_CLASSES)
    for ex in examples:
        q = ex.joint_vector(ROBOT.joint_names)
        cs = ex.contacts
        assert ROBOT.violations(q, cs, ex.assignment, friction=0.5, tol=1e-9) == [], ex.source
        tips = ROBOT.fk(q).tips
        assert np.max(np.linalg.norm(tips - cs.points[list(ex.assignment)], axis=1)) <= 1e-9
        assert np.all(q >= ROBOT.lower) and np.all(q <= ROBOT.upper)
        geo = ContourGeometry(cs.contour)
        assert geo.project(cs.points).distance.max() <= 1e-12  # the contacts lie on the contour
        assert np.allclose(geo.normal_at(cs.points), cs.normals, atol=1e-12)  # outward contour normals
        assert ex.source.object_name and ex.source.object_class and ex.source.id
        assert set(ex.joints) == set(ROBOT.joint_names)


def test_contacts_are_sorted_around_the_object_not_in_finger_order(recording):
    _, examples = recording
    for ex in examples:
        p = ex.contacts.points - ex.contacts.com
        ang = np.arctan2(p[:, 1], p[:, 0])
        assert np.all(np.diff(ang) > 0)
        assert sorted(ex.assignment) == [0, 1, 2]
    orders = {ex.assignment for ex in examples}
    assert len(orders) >= 3  # the stored order is not the finger order


def test_same_seed_same_examples_other_seed_other_examples():
    a = Demonstrator(ROBOT, seed=3).record(8, seed=4)
    demo = Demonstrator(ROBOT, seed=3)
    demo.demonstrate(make_object('circle', 1))  # the demonstrator's own stream does not affect record
    b = demo.record(8, seed=4)
    same(a, b)
    c = Demonstrator(ROBOT, seed=3).record(8, seed=5)
    assert any(not np.array_equal(x.contacts.points, y.contacts.points) for x, y in zip(a, c))
    d = Demonstrator(ROBOT, seed=9).record(8, seed=4)  # same objects, another operator's variation
    assert [x.source.object_name for x in a] == [x.source.object_name for x in d]
    assert any(x.joints != y.joints for x, y in zip(a, d))


def test_round_objects_spread_the_fingers(recording):
    _, examples = recording
    rounds = [ex for ex in examples if ex.source.object_class in ROUND]
    a = np.array([ex.joints['abduction'] for ex in rounds])
    assert np.mean(a > 0.15) >= 0.9
    assert 0.28 <= np.median(a) <= 0.36
    for ex in rounds:
        if ex.extra['grasp_type'] == 'spread':
            assert 0.25 <= ex.joints['abduction'] <= 0.40
    assert np.mean([ex.extra['grasp_type'] == 'spread' for ex in rounds]) >= 0.9


def test_boxes_get_a_parallel_grasp_across_the_narrow_side(boxes):
    parallel = [ex for ex in boxes if ex.extra['grasp_type'] == 'parallel']
    assert len(parallel) >= 0.6 * len(boxes)
    for ex in boxes:
        side = min(ex.extra['object_params'].get('side', 1.0), ex.extra['object_params'].get('length', 1.0))
        if ex.source.object_class == 'rectangle' or side >= 0.05:  # a face long enough for both fingers
            assert ex.extra['grasp_type'] == 'parallel', ex.source
        if ex.extra['grasp_type'] == 'parallel':
            assert ex.joints['abduction'] == 0.0
            # across the narrow side: thumb-to-finger distance = the box's smaller dimension
            p = ex.contacts.points[list(ex.assignment)]
            n = ex.contacts.normals[list(ex.assignment)]
            assert np.allclose(n[1], n[2]) and np.allclose(n[0], -n[1])  # fingers on one face, thumb opposite
            width = abs(np.dot(p[0] - p[1], n[0]))
            params = ex.extra['object_params']
            narrow = params.get('width', params.get('side'))
            assert width == pytest.approx(narrow, abs=1e-9)


def test_triangles_and_concave_shapes_have_their_own_grasps(recording):
    _, examples = recording
    for ex in examples:
        cls, kind, a = ex.source.object_class, ex.extra['grasp_type'], ex.joints['abduction']
        if cls == 'triangle':
            assert kind == 'pinch' and 0.08 <= a <= 0.16
            # thumb on a corner of the triangle
            thumb = ex.contacts.points[ex.assignment[0]]
            assert np.min(np.linalg.norm(ex.contacts.contour - thumb, axis=1)) < 1e-9
        if kind in ('hook', 'notch'):  # the thumb presses inside the concavity
            thumb = ex.contacts.points[ex.assignment[0]]
            hull = ContourGeometry(convex_hull(ex.contacts.contour))
            assert hull.project(thumb[None]).distance[0] > 1e-3
            assert hull.contains(thumb[None])[0]
    kinds = {ex.source.object_class: set() for ex in examples}
    for ex in examples:
        kinds[ex.source.object_class].add(ex.extra['grasp_type'])
    assert kinds['l_shape'] & {'hook'} and kinds['t_shape'] & {'tee', 'tee_mirror'} and kinds['triangle'] == {'pinch'}


def test_posture_and_approach_side_are_consistent(recording):
    _, examples = recording
    preferred = [ex.extra['preferred_posture'] for ex in examples]
    assert np.mean(preferred) >= 0.85
    for ex in examples:
        style = CLASS_STYLES[ex.source.object_class]
        up = ex.joints['elbow'] < 0
        assert ex.extra['posture'] == ('elbow_up' if up else 'elbow_down')
        assert ex.extra['preferred_posture'] == (up == (style.elbow == 'up'))
        if GRASP_TYPES[ex.extra['grasp_type']].orientation == 'radial':
            # the palm comes from the side facing the robot base
            assert abs(ex.extra['approach_deviation']) <= 0.6 + 4 * 0.05
            palm = ROBOT.fk(ex.joint_vector(ROBOT.joint_names)).palm
            assert np.linalg.norm(palm[:2]) < np.linalg.norm(ex.contacts.com)


def test_spread_from_one_demonstration_to_the_next_is_small(recording):
    _, examples = recording
    for cls in OBJECT_CLASSES:
        pref = CLASS_STYLES[cls].grasp_types[0]
        a = [ex.joints['abduction'] for ex in examples if ex.source.object_class == cls
             and ex.extra['grasp_type'] == pref]
        if len(a) >= 2:
            assert np.std(a) <= 0.04, cls


def test_ungraspable_objects_are_reported_and_replaced():
    styles = dict(CLASS_STYLES, circle=ClassStyle(('parallel',), 'up'))  # fingers on one edge of a 128-gon
    demo = Demonstrator(ROBOT, seed=0, styles=styles, attempts=2)
    assert demo.demonstrate(make_object('circle', 0)) is None
    assert demo.last_rejections and sum(demo.last_rejections.values()) >= 2
    examples = demo.record(4, seed=0, classes=['circle', 'rectangle'])
    assert len(examples) == 4
    assert all(ex.source.object_class == 'rectangle' for ex in examples)
    assert demo.failures and all(f.object_class == 'circle' for f in demo.failures)
    with pytest.raises(InvalidParameterError, match='could not grasp'):
        demo.record(1, seed=0, classes=['circle'])


def test_held_out_queries_have_the_demonstrators_answer(recording):
    demo, examples = recording
    queries = demo.held_out_queries(12, seed=1)
    assert len(queries) == 12
    train = {ex.contacts.contour.tobytes() for ex in examples}
    shuffled = 0
    for obj, cs, ex in queries:
        assert obj.name.startswith('heldout_')
        assert obj.contour.tobytes() not in train
        assert ex.contacts is cs
        q = ex.joint_vector(ROBOT.joint_names)
        assert ROBOT.violations(q, cs, ex.assignment, friction=0.5, tol=1e-9) == []
        p = cs.points - cs.com
        shuffled += not np.all(np.diff(np.arctan2(p[:, 1], p[:, 0])) > 0)
    assert shuffled >= 3
    assert {obj.object_class for obj, _, _ in queries} == set(OBJECT_CLASSES)
    again = Demonstrator(ROBOT, seed=0).held_out_queries(12, seed=1)
    same([q.example for q in queries], [q.example for q in again])


def test_bad_parameters_are_refused():
    with pytest.raises(InvalidParameterError, match='friction'):
        Demonstrator(ROBOT, friction=-1)
    with pytest.raises(InvalidParameterError, match='unknown grasp types'):
        Demonstrator(ROBOT, styles={'circle': ClassStyle(('fist',), 'up')})
    with pytest.raises(InvalidParameterError, match='elbow'):
        Demonstrator(ROBOT, styles={'circle': ClassStyle(('spread',), 'sideways')})
    demo = Demonstrator(ROBOT, styles={'circle': CLASS_STYLES['circle']})
    with pytest.raises(InvalidParameterError, match='no style'):
        demo.record(2, classes=['square'])
    with pytest.raises(InvalidParameterError, match='count'):
        demo.record(-1)
    assert math.isfinite(Demonstrator(ROBOT, friction=0.8).record(2, seed=0)[0].joints['abduction'])
