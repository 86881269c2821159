"""Habit profiles (issue 22): rules of observables, consistency, no classes, the default."""

import math

import numpy as np
import pytest

from grasp_ik_ros.errors import InvalidParameterError
from grasp_ik_ros.robots.scara.model import RobotModel
from grasp_ik_ros.robots.urdf.examples import example_robot
from grasp_ik_ros.sim.demonstrator import Demonstrator
from grasp_ik_ros.sim.demonstrator3d import Demonstrator3D
from grasp_ik_ros.sim.objects import make_object
from grasp_ik_ros.sim.profiles import (
    PROFILES,
    ByValue,
    Const,
    HabitProfile,
    Split,
    describe,
    observe,
    planar_side,
    profile,
    profiles_for,
    spatial_closing,
)

ROBOT = RobotModel.from_urdf()
REACH = HabitProfile('test_reach', 'scara', Split('distance', 0.5, 'down', 'up'), Const('right'))


def same_but_habit(a, b):
    """Two example lists are identical value for value, ``extra['habit']`` aside."""
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert x.source == y.source and x.assignment == y.assignment and x.joints == y.joints
        assert np.array_equal(x.contacts.points, y.contacts.points)
        assert np.array_equal(x.contacts.normals, y.contacts.normals)
        if x.contacts.contour is not None:
            assert np.array_equal(x.contacts.contour, y.contacts.contour)
        assert {k: v for k, v in y.extra.items() if k != 'habit'} == x.extra


@pytest.fixture(scope='module')
def reach_examples():
    return Demonstrator(ROBOT, seed=0, profile=REACH).record(16, seed=3)


def test_the_today_profile_is_todays_demonstrator_bit_for_bit():
    plain = Demonstrator(ROBOT, seed=0).record(12, seed=0)
    today = Demonstrator(ROBOT, seed=0, profile=profile('scara_today')).record(12, seed=0)
    same_but_habit(plain, today)
    assert all(
        ex.extra['habit']['posture'] == ex.extra['posture'].removeprefix('elbow_')
        or not ex.extra['preferred_posture']
        for ex in today
    )
    panda = example_robot('panda')
    plain3 = Demonstrator3D(panda, seed=0).record(3, seed=0)
    today3 = Demonstrator3D(panda, seed=0, profile=profile('panda_today')).record(3, seed=0)
    same_but_habit(plain3, today3)


def test_a_place_profile_switches_posture_at_its_boundary(reach_examples):
    near, far = [], []
    for ex in reach_examples:
        x, y = ex.extra['object_pose'][:2]
        habit = ex.extra['habit']
        assert habit['posture'] == ('down' if math.hypot(x, y) < 0.5 else 'up')
        if habit['preferred_posture']:
            (near if math.hypot(x, y) < 0.5 else far).append(ex.extra['posture'])
    assert near and far and set(near) == {'elbow_down'} and set(far) == {'elbow_up'}
    assert len(near) + len(far) >= 0.8 * len(reach_examples)


def test_consistency_one_always_intends_the_preferred_choice(reach_examples):
    for ex in reach_examples:
        habit = ex.extra['habit']
        assert habit['intended_posture'] == habit['posture'] and habit['intended_side'] == 'right'
        assert habit['preferred_side'] or habit['side_fallback']  # no face on the side: any face
        if not habit['preferred_posture']:  # only where the preferred posture was infeasible
            assert ex.extra['rejections'].get('preferred posture out of reach or limits', 0) > 0


def test_consistency_080_deviates_about_one_time_in_five():
    p = HabitProfile('test_080', 'scara', Const('up'), Const('far'), consistency=0.8)
    obs = observe(make_object('circle', 0))
    rng = np.random.default_rng(7)
    choices = [p.choose(obs, rng, 'down', 'right') for _ in range(4000)]
    posture = np.mean([c.postures[0] == 'up' for c in choices])
    side = np.mean([c.sides[0] == 'far' for c in choices])
    assert 0.77 < posture < 0.83 and 0.77 < side < 0.83
    assert {c.sides[0] for c in choices} == {'far', 'near', 'right'}
    assert all(c.postures[-1] == 'up' and c.sides[-1] == 'far' for c in choices)  # preferred last
    examples = Demonstrator(ROBOT, seed=0, profile=p).record(12, seed=2)
    intended = [ex.extra['habit']['intended_posture'] == 'up' for ex in examples]
    assert 0.5 <= np.mean(intended) < 1.0  # a few deviations, drawn from the seed
    again = Demonstrator(ROBOT, seed=0, profile=p).record(12, seed=2)
    assert [ex.extra['habit'] for ex in again] == [ex.extra['habit'] for ex in examples]


def test_a_full_consistency_profile_draws_nothing():
    p = HabitProfile('test_one', 'scara', Const('up'), Const('near'))
    rng = np.random.default_rng(3)
    state = rng.bit_generator.state
    p.choose(observe(make_object('square', 1)), rng, 'down', 'right')
    assert rng.bit_generator.state == state


def test_examples_without_classes_carry_no_class():
    p = HabitProfile('test_noclass', 'scara', Const('down'), Const('right'), with_classes=False)
    examples = Demonstrator(ROBOT, seed=0, profile=p).record(6, seed=1)
    for ex in examples:
        assert ex.source.object_class == '' and ex.source.object_name == ''
        assert 'object_class' not in ex.contacts.meta and 'object_name' not in ex.contacts.meta
        assert set(ex.extra) == {'posture', 'habit'}


def test_the_near_side_puts_the_thumb_towards_the_base():
    p = HabitProfile('test_near', 'scara', Const('up'), Const('near'))
    examples = Demonstrator(ROBOT, seed=0, profile=p).record(12, seed=4)
    towards = []
    for ex in examples:
        tips = ROBOT.fk(ex.joint_vector(ROBOT.joint_names)).tips
        centre = tips.mean(axis=0)
        if ex.extra['habit']['preferred_side']:  # the thumb (finger 1) on the base's side
            towards.append(float(np.dot(tips[0] - centre, centre)) < 0)
    assert len(towards) >= 8 and all(towards)


def test_spatial_sides_sign_the_closing_axis():
    radial, left, up = np.eye(3)
    c = np.array([0.6, 0.8, 0.0])  # mostly along left
    assert np.dot(-spatial_closing(c, 'left', radial, left), left) > 0  # the thumb is on -c
    assert np.dot(-spatial_closing(c, 'right', radial, left), left) < 0
    assert np.dot(-spatial_closing(c, 'near', radial, left), radial) < 0
    assert np.dot(-spatial_closing(c, 'far', radial, left), radial) > 0
    assert np.array_equal(
        spatial_closing(c, '!far', radial, left), -spatial_closing(c, 'far', radial, left)
    )
    horizontal = np.array([0.0, 1.0, 0.0])  # square to up: 'above' falls back to far, then left
    assert np.dot(-spatial_closing(horizontal, 'above', radial, left), left) > 0
    assert (
        planar_side(0.3) == 'right' and planar_side(-1.4) == 'near' and planar_side(1.7) == 'far'
    )


def test_rules_read_observations_and_describe_themselves():
    obs = observe(make_object('t_shape', 2))
    rule = ByValue('object_class', (('t_shape', Split('size', 1.0, 'down', 'up')),), 'up')
    assert rule(obs) == 'down' and obs.fill < 0.97
    assert 'size < 1 m' in describe(rule) and describe(None) == 'as the class styles say'
    for bad in (
        dict(posture=Const('sideways')),
        dict(consistency=0.5),
        dict(side=Split('colour', 1, 'near', 'far')),
    ):
        with pytest.raises(InvalidParameterError):
            HabitProfile('bad', 'scara', **bad)
    with pytest.raises(InvalidParameterError):
        Demonstrator(ROBOT, profile=profile('panda_today'))
    with pytest.raises(InvalidParameterError):
        Demonstrator3D(example_robot('panda'), profile=REACH)


def test_the_family_has_eight_profiles_a_family_half_held_out():
    names = [p.name for p in PROFILES]
    assert len(names) == len(set(names))
    for family in (('scara',), ('panda', 'ur5_allegro')):
        members = [p for p in PROFILES if p.robot in family]
        assert len(members) >= 8 and 2 * sum(p.held_out for p in members) == len(members)
        assert any(not p.with_classes for p in members if p.held_out)
        assert any(p.consistency < 1 for p in members if p.held_out)
    assert all(
        p.consistency == 1.0 and p.posture is None for p in PROFILES if p.name.endswith('_today')
    )
    assert {p.robot for p in profiles_for('panda') + profiles_for('ur5_allegro')} == {
        'panda',
        'ur5_allegro',
    }
