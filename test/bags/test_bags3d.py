"""3-D example bags (issue 13): round trip in both storages, the shipped bag per robot, bad 3-D data refused."""

import numpy as np
import pytest

import grasp_ik_ros.bags.writer as writer_module
from grasp_ik_ros.bags.reader import load_examples
from grasp_ik_ros.bags.solver import load_solver, shipped_bag_for
from grasp_ik_ros.bags.writer import write_examples
from grasp_ik_ros.errors import BagError
from grasp_ik_ros.robots.scara.model import RobotModel
from grasp_ik_ros.robots.urdf.examples import example_robot
from grasp_ik_ros.sim.demonstrator3d import Demonstrator3D


@pytest.fixture(scope='module', params=('panda', 'ur5_allegro'))
def recorded(request, recordings_3d):
    """6 recorded examples of the robot: the session's recording (test/conftest.py), shared with test_demonstrator3d."""
    robot, _demo, examples, _seed = recordings_3d(request.param)
    return robot, examples


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_3d_examples_round_trip_with_their_shapes(tmp_path, recorded, storage):
    robot, examples = recorded
    path = write_examples(tmp_path / 'bag', examples, storage=storage)
    report = load_examples(path, robot)
    assert report.warnings == [] and report.skipped == []
    assert len(report.examples) == len(examples)
    for a, b in zip(examples, report.examples):
        assert np.array_equal(a.contacts.points, b.contacts.points)
        assert np.array_equal(a.contacts.normals, b.contacts.normals)  # the float64 copies of the info
        assert np.allclose(b.contacts.shape.vertices[b.contacts.shape.faces],
                           a.contacts.shape.vertices[a.contacts.shape.faces])
        assert np.allclose(b.contacts.com, a.contacts.shape.centroid)
        assert b.assignment == a.assignment and b.joints == a.joints
        q = b.joint_vector(robot.joint_names)
        assert robot.violations(q, b.contacts, b.assignment, robot.friction, tol=1e-9) == []


def test_the_shipped_bag_of_each_robot_is_picked_and_loads():
    panda, ur5 = example_robot('panda'), example_robot('ur5_allegro')
    assert shipped_bag_for(panda).name == 'panda_examples'
    assert shipped_bag_for(ur5).name == 'ur5_allegro_examples'
    assert shipped_bag_for(RobotModel.from_urdf()).name == 'default_examples'
    assert shipped_bag_for(example_robot('scara')) is None  # the SCARA through the numeric path: 3-D, no bag
    for robot, count in ((panda, 50), (ur5, 100)):
        solver, report = load_solver(robot=robot)
        assert len(report.examples) == count and report.warnings == []
        for ex in report.examples:
            q = ex.joint_vector(robot.joint_names)
            assert robot.violations(q, ex.contacts, ex.assignment, robot.friction, tol=1e-6) == []
            assert ex.contacts.shape is not None
    _solver, report = load_solver(robot=example_robot('scara'))
    assert report.examples == [] and 'cold start' in report.notes[0]


def _bad_marker(change):
    original = writer_module.marker_from_shape

    def build(shape, stamp, types, **kwargs):
        msg = original(shape, stamp, types, **kwargs)
        change(msg, types)
        return msg

    return build


@pytest.mark.parametrize('change, reason', [
    (lambda m, t: setattr(m, 'type', 4), 'shape is unusable.*TRIANGLE_LIST'),
    (lambda m, t: setattr(m, 'points', m.points[:-1]), '3 points per triangle'),
    (lambda m, t: setattr(m, 'points', m.points[:-3]), 'shape is unusable.*edge'),
    (lambda m, t: setattr(m.header, 'frame_id', 'camera'), 'differs from the contact set'),
    (lambda m, t: setattr(m.pose.position, 'x', m.pose.position.x + 0.5), 'm from the surface of the shape'),
    (lambda m, t: setattr(m.points[0], 'x', float('nan')), 'NaN|finite'),
])
def test_bad_shapes_are_refused_with_the_reason(tmp_path, recorded, monkeypatch, change, reason):
    robot, examples = recorded
    monkeypatch.setattr(writer_module, 'marker_from_shape', _bad_marker(change))
    path = write_examples(tmp_path / 'bad', examples[:1])
    with pytest.raises(BagError, match=reason):
        load_examples(path, robot)


def test_a_planar_robot_reads_no_3d_bag_and_a_3d_robot_no_planar_one(recorded):
    robot, _examples = recorded
    from grasp_ik_ros.resources import default_examples_bag

    with pytest.raises(BagError, match='joint'):
        load_examples(default_examples_bag(), robot)
    with pytest.raises(BagError):
        load_examples(shipped_bag_for(robot), RobotModel.from_urdf())


def test_the_shipped_panda_bag_is_current():
    """The shipped Panda bag equals a fresh recording (``grasp-ik record --robot panda --objects 50 --seed 0``).

    Joint values to 1e-6 rad: the completion converges to 1e-11 m, and the compiled and the numpy
    completions (robots/urdf/compiled.py) round differently; every discrete choice must be the same.
    """
    robot = example_robot('panda')
    fresh = Demonstrator3D(robot, seed=0).record(50, seed=0, id_prefix='panda_examples')
    shipped = load_examples(shipped_bag_for(robot), robot).examples
    assert len(shipped) == len(fresh) == 50
    for a, b in zip(fresh, shipped):
        assert a.source.id == b.source.id and a.source.object_name == b.source.object_name
        assert np.allclose(a.contacts.points, b.contacts.points, rtol=0.0, atol=1e-9)
        assert a.joints.keys() == b.joints.keys()
        assert max(abs(a.joints[k] - b.joints[k]) for k in a.joints) < 1e-6
        assert a.assignment == b.assignment
        assert {k: a.extra[k] for k in ('grasp_type', 'approach', 'arm_posture', 'rejected_attempts')} == \
            {k: b.extra[k] for k in ('grasp_type', 'approach', 'arm_posture', 'rejected_attempts')}
