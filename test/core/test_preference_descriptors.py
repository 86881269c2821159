"""The preference model's descriptors of a grasp's reach and of a planar contour's form."""

import math

import numpy as np
import pytest

from grasp_ik_ros.bags.solver import load_solver
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.database import ExampleDatabase
from grasp_ik_ros.core.example import Example, ExampleSource
from grasp_ik_ros.core.preferences import PreferenceModel, describe
from grasp_ik_ros.core.preferences.descriptors import contour_form
from grasp_ik_ros.sim.random_grasps import random_grasp


def _disc(n: int, a: float = 1.0, b: float = 1.0) -> np.ndarray:
    t = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    return np.c_[a * np.cos(t), b * np.sin(t)]


def _resampled(polygon: np.ndarray, per_edge: int) -> np.ndarray:
    """The same outline with ``per_edge`` points along each edge."""
    s = np.linspace(0.0, 1.0, per_edge, endpoint=False)[:, None]
    return np.vstack([p + s * (q - p) for p, q in zip(polygon, np.roll(polygon, -1, axis=0))])


SQUARE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
L_SHAPE = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [1.0, 1.0], [1.0, 2.0], [0.0, 2.0]])


@pytest.mark.parametrize('outline, expected', [
    (SQUARE, (1.0, 0.0, math.pi / 4.0, 1.0)),
    (_disc(256), (1.0, 0.0, 1.0, 0.0)),
    (_disc(256, 2.0, 1.0), (0.5, 0.0, None, 0.0)),
    (L_SHAPE, (None, 1.0 / 6.0, None, 1.0)),
])
def test_contour_form_of_known_outlines(outline, expected):
    form = contour_form(outline)
    for value, want in zip(form, expected):
        if want is not None:
            assert value == pytest.approx(want, rel=2e-3, abs=2e-3)


@pytest.mark.parametrize('outline', [SQUARE, L_SHAPE, _disc(64, 1.5, 1.0)])
def test_contour_form_ignores_size_place_turn_direction_and_sampling(outline):
    form = contour_form(outline)
    turn = np.array([[math.cos(0.7), -math.sin(0.7)], [math.sin(0.7), math.cos(0.7)]])
    moved = (outline * 0.07) @ turn.T + np.array([0.4, -0.2])
    for other in (moved, moved[::-1]):
        np.testing.assert_allclose(contour_form(other), form, rtol=1e-9, atol=1e-12)
    if len(outline) < 10:  # a polygon sampled along its edges is the same polygon
        np.testing.assert_allclose(contour_form(_resampled(outline, 16)), form, rtol=1e-9, atol=1e-12)


def test_contour_form_in_plain_floats_is_the_array_paths(monkeypatch):
    """A contour of a few vertices is described in plain floats: the same numbers as the array path's."""
    from grasp_ik_ros.core.preferences import descriptors

    rng = np.random.default_rng(4)
    outlines = [SQUARE, L_SHAPE, L_SHAPE[::-1], _disc(7, 2.0, 1.0), np.vstack([SQUARE, SQUARE[:1]])]
    for _ in range(40):  # star-shaped outlines, some with collinear and repeated vertices (rounded)
        m = int(rng.integers(3, descriptors.SMALL_CONTOUR + 1))
        t = np.sort(rng.uniform(0.0, 2.0 * math.pi, m))
        c = rng.uniform(0.2, 1.0, m)[:, None] * np.c_[np.cos(t), np.sin(t)]
        outlines.append(np.round(c * 8.0) / 8.0 if len(outlines) % 3 == 0 else c)
    small = [contour_form(c) for c in outlines]
    monkeypatch.setattr(descriptors, 'SMALL_CONTOUR', 0)
    for c, form in zip(outlines, small):
        np.testing.assert_allclose(form, contour_form(c), rtol=1e-9, atol=1e-12)


def test_a_degenerate_contour_has_no_form():
    assert np.isnan(contour_form(np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]))).all()
    contacts = ContactSet(np.array([[0.3, 0.0], [0.35, 0.0]]), np.array([[-1.0, 0.0], [1.0, 0.0]]))
    d = describe(contacts, groups=('form', 'reach'))
    assert not d.masks['form'].any()
    np.testing.assert_allclose(d.values['reach'], [0.325, 0.325])


def test_a_posture_that_follows_the_reach_is_learnt():
    """Elbow up exactly when the grasp is farther than the examples' median reach from the base."""
    solver = load_solver()[0]
    robot = solver.robot
    rng = np.random.default_rng(5)
    grasps = [random_grasp(robot, rng) for _ in range(400)]
    reach = np.array([float(np.linalg.norm(c.points.mean(axis=0)[:2])) for _q, c in grasps])
    cut = float(np.median(reach))
    kept = [(q, c) for (q, c), r in zip(grasps, reach) if (robot.posture(q) == 'elbow_up') == (r > cut)]
    examples = [Example(c, tuple(range(robot.n_fingers)), robot.as_dict(q), ExampleSource(f'reach:{i}'))
                for i, (q, c) in enumerate(kept)]
    train, held = examples[:30], examples[30:90]  # few examples: the place's (x, y) alone predicted 22 of the 60
    assert len(held) == 60
    db = ExampleDatabase(train, joint_names=robot.joint_names)
    model = PreferenceModel.fit(robot, db)
    hits = sum(model.predict(db.prepare(ex.contacts)).posture == robot.posture(ex.joint_vector(robot.joint_names))
               for ex in held)
    assert hits >= 54, model.report['posture']


def test_a_form_habit_is_learnt_and_a_query_without_contour_still_gets_preferences():
    """Examples with contours whose posture follows the object's form; a query may come without its contour."""
    from grasp_ik_ros.robots.scara.model import RobotModel
    from grasp_ik_ros.sim.demonstrator import Demonstrator
    from grasp_ik_ros.sim.profiles import profile

    robot = RobotModel.from_urdf()
    demo = Demonstrator(robot, 0, profile=profile('scara_form_noclass'))
    examples = demo.record(40, seed=0)
    db = ExampleDatabase(examples, joint_names=robot.joint_names)
    model = PreferenceModel.fit(robot, db)
    assert 'form' in model.report['posture']['groups']  # the precondition of what follows
    bare = ContactSet(examples[0].contacts.points, examples[0].contacts.normals)
    assert bare.contour is None
    prefs = model.predict(db.prepare(bare))
    assert sum(prefs.postures.values()) == pytest.approx(1.0)
    assert set(prefs.postures) == set(robot.postures_of(db.joints))
