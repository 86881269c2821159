"""Forward kinematics against yourdfpy (1e-9 m on thousands of configurations), Jacobians against finite differences."""

import io

import numpy as np
import pytest
import yourdfpy
from urdf_helpers import ALL_KINDS, example_robot, in_limits, urdf

from grasp_ik_ros.robots.urdf.description import parse_urdf
from grasp_ik_ros.robots.urdf.examples import example_files
from grasp_ik_ros.robots.urdf.kinematics import ContactPoint, KinematicModel

#: Configurations compared with yourdfpy per robot (yourdfpy takes about a millisecond each).
COUNTS = {'panda': 2000, 'ur5_allegro': 1000, 'scara': 2000}
NO_FLOATING = '\n'.join(line for line in ALL_KINDS.split('\n') if 'floating' not in line)


def yourdfpy_of(source) -> yourdfpy.URDF:
    text = source if isinstance(source, str) else source.read_text()
    return yourdfpy.URDF.load(io.StringIO(text), build_scene_graph=True, load_meshes=False)


def assert_fk_equals_yourdfpy(model: KinematicModel, reference: yourdfpy.URDF, qs: np.ndarray) -> None:
    # yourdfpy resolves the mimic joints itself: its actuated joints are exactly ours
    assert sorted(reference.actuated_joint_names) == sorted(model.joint_names)
    ev = model.evaluate(qs, jacobian=False)
    worst_point = worst_direction = 0.0
    for q, points, directions in zip(qs, ev.points, ev.directions):
        reference.update_cfg(dict(zip(model.joint_names, q)))
        for k, c in enumerate(model.contacts):
            t = reference.get_transform(c.tip_link, model.base_frame)
            worst_point = max(worst_point, float(np.abs(t[:3, :3] @ c.offset + t[:3, 3] - points[k]).max()))
            if c.pad_normal is not None:
                worst_direction = max(worst_direction, float(np.abs(t[:3, :3] @ c.pad_normal - directions[k]).max()))
    assert worst_point <= 1e-9, f'contact points differ by {worst_point:.3g} m'
    assert worst_direction <= 1e-9, f'pad directions differ by {worst_direction:.3g}'


@pytest.mark.parametrize('name', list(COUNTS))
def test_fk_of_the_test_robots_equals_yourdfpy(name):
    robot = example_robot(name)
    urdf_source, _hand = example_files(name)
    assert_fk_equals_yourdfpy(robot.kinematics, yourdfpy_of(urdf_source), in_limits(robot, COUNTS[name], seed=3))


def test_fk_of_every_joint_kind_equals_yourdfpy():
    model = KinematicModel(parse_urdf(urdf(NO_FLOATING)), 'base',
                           [ContactPoint('tip1', (0.01, 0.02, -0.03), (0.0, 0.6, 0.8)),
                            ContactPoint('tip2', (-0.02, 0.0, 0.01), (1.0, 0.0, 0.0))])
    assert_fk_equals_yourdfpy(model, yourdfpy_of(urdf(NO_FLOATING)), in_limits(model, 1000, seed=4))


@pytest.mark.parametrize('name', ['panda', 'ur5_allegro', 'scara'])
def test_jacobians_equal_finite_differences(name):
    model = example_robot(name).kinematics
    qs = in_limits(model, 20, seed=5)[:20]
    ev = model.evaluate(qs)
    h = 1e-6
    for j in range(len(model.joints)):
        dq = np.zeros(len(model.joints))
        dq[j] = h
        hi, lo = model.evaluate(qs + dq, jacobian=False), model.evaluate(qs - dq, jacobian=False)
        np.testing.assert_allclose((hi.points - lo.points) / (2 * h), ev.jacobian[..., j], atol=1e-8)
        np.testing.assert_allclose((hi.directions - lo.directions) / (2 * h), ev.direction_jacobian[..., j],
                                   atol=1e-8)


def test_jacobian_of_free_joints_is_the_matching_columns():
    model = example_robot('ur5_allegro').kinematics
    qs = in_limits(model, 5, seed=6)
    free = np.zeros(len(model.joints), dtype=bool)
    free[[0, 7, 21]] = True
    full, part = model.evaluate(qs), model.evaluate(qs, free=free)
    np.testing.assert_array_equal(part.jacobian, full.jacobian[..., free])
    np.testing.assert_array_equal(part.direction_jacobian, full.direction_jacobian[..., free])


def test_a_batch_equals_its_rows():
    model = example_robot('panda').kinematics
    qs = in_limits(model, 7, seed=8)
    batch = model.evaluate(qs)
    for i, q in enumerate(qs):
        one = model.evaluate(q[None])
        np.testing.assert_allclose(one.points[0], batch.points[i], atol=1e-15)
        np.testing.assert_allclose(one.jacobian[0], batch.jacobian[i], atol=1e-15)
