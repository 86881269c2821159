"""The 3-D demonstrator and its objects (issue 13): grasps on the surface, FK-verified, consistent, seeded."""

import math

import numpy as np
import pytest

from grasp_ik_ros.errors import InvalidParameterError
from grasp_ik_ros.robots.scara.model import RobotModel
from grasp_ik_ros.robots.urdf.examples import example_robot
from grasp_ik_ros.sim.demonstrator3d import CLASS_STYLES_3D, Demonstrator3D, self_consistency
from grasp_ik_ros.sim.objects3d import OBJECT_CLASSES_3D, make_object_3d, ray_cast

ROBOTS = ('panda', 'ur5_allegro')


@pytest.fixture(scope='module', params=ROBOTS)
def recording(request, recordings_3d):
    """``Demonstrator3D(robot, seed=0).record(6, seed=...)``: the session's (test/conftest.py; test_bags3d reads it)."""
    return recordings_3d(request.param)


def test_examples_lie_on_the_surface_and_pass_the_fk_check(recording):
    robot, demo, examples, _seed = recording
    assert len(examples) == 6
    for ex in examples:
        cs = ex.contacts
        assert cs.spatial and cs.shape is not None and cs.frame_id == robot.base_frame
        q = ex.joint_vector(robot.joint_names)
        tips = robot.fingertips(q).points
        assert np.max(np.linalg.norm(tips - cs.points[list(ex.assignment)], axis=1)) < 1e-6
        _, normals, dist = cs.shape.closest(cs.points)
        assert np.max(dist) < 1e-6
        assert np.all(np.sum(normals * cs.normals, axis=1) > 1 - 1e-9)  # the outward face normal
        assert np.allclose(cs.com, cs.shape.centroid)
        assert robot.violations(q, cs, ex.assignment, robot.friction, tol=1e-6) == []
        assert np.all(robot.within_limits(q))
        # no arm or hand joint point inside the object (the contact points themselves are on it)
        inner = [chain[:-1] for _name, chain in robot.skeleton(q)]
        assert not np.any(cs.shape.contains(np.vstack(inner)))
        assert ex.extra['arm_posture'] == demo.arm_posture(q)
        assert ex.extra['preferred_posture'] == (ex.extra['arm_posture'] == demo.preferred_posture(
            ex.source.object_class))


def test_the_hand_comes_from_the_approach_the_example_names(recording):
    robot, demo, examples, _seed = recording
    for ex in examples:
        q = ex.joint_vector(robot.joint_names)
        _c, a_loc, _row, _tips = demo.hand.grasp_axes(q)
        a = demo.hand.palm_pose(q)[:3, :3] @ a_loc
        elevation = math.degrees(math.asin(-a[2]))
        want = {'top': 90.0, 'oblique': 40.0, 'side': 0.0}[ex.extra['approach']]
        assert abs(elevation - want) < 50.0, (ex.source.object_name, elevation)


def test_recording_is_deterministic_and_consistency_is_measured(recording):
    robot, _demo, examples, seed = recording
    again = Demonstrator3D(robot, seed=0).record(6, seed=seed)
    assert len(again) == len(examples)
    for a, b in zip(examples, again):
        assert np.array_equal(a.contacts.points, b.contacts.points) and a.joints == b.joints
    c = self_consistency(examples)
    assert set(c['classes']) == {ex.source.object_class for ex in examples}
    for key in ('posture', 'grasp_type', 'assignment', 'preferred_posture'):
        assert 0.0 < c[key] <= 1.0
    one = [examples[0]] * 3
    assert self_consistency(one)['posture'] == 1.0


def test_objects_fit_the_hand_and_sit_above_the_base_plane():
    robot = example_robot('panda')
    demo = Demonstrator3D(robot, seed=0)
    rng = np.random.default_rng(5)
    for cls in OBJECT_CLASSES_3D:
        obj = make_object_3d(cls, rng, demo.size, demo.workspace, frame_id=robot.base_frame)
        assert obj.shape.frame_id == robot.base_frame
        assert obj.shape.vertices[:, 2].min() > 0.0
        widths = [obj.width(d) for d in np.eye(3) @ obj.pose[:3, :3].T]
        assert min(widths) <= 0.75 * 1.4 * demo.size.span + 1e-9  # GRASP_WIDTH[1] times the sphere's 1.4
        assert obj.shape.volume > 0
        # a ray through the centre meets the surface with an outward normal facing it
        dist, point, normal = ray_cast(obj.shape, [obj.com + np.array([0, 0, 1.0])], [[0, 0, -1.0]])
        assert np.isfinite(dist[0]) and normal[0, 2] > 0 and point[0, 2] > obj.com[2]


def test_bad_use_is_refused():
    with pytest.raises(InvalidParameterError, match='spatial URDF robot'):
        Demonstrator3D(RobotModel.from_urdf())
    robot = example_robot('panda')
    with pytest.raises(InvalidParameterError, match='unknown'):
        Demonstrator3D(robot, styles={'box': CLASS_STYLES_3D['box'].__class__(('fist',), ('top',))})
    with pytest.raises(InvalidParameterError, match='no style'):
        Demonstrator3D(robot).record(1, classes=['teapot'])
