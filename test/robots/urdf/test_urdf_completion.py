"""The compiled Levenberg-Marquardt completion (robots/urdf/compiled.py) against the numpy one.

Both run the same algorithm; they may differ only by rounding. On real robots (the Panda: prismatic
fingers, a mimic joint, pad normals; the UR5 + Allegro: 22 joints, 4 tips; the SCARA), with starts
on the joint limits (the active set) and targets whose friction cones pull (the cone rows), they
must take the same steps: the same rows converge, after the same number of evaluations, to the
same joint vectors, and each converged row is on its targets by the forward kinematics.
"""

from __future__ import annotations

import numpy as np
import pytest

from grasp_ik_ros.robots.urdf import compiled
from grasp_ik_ros.robots.urdf.completion import CompletionSettings, CompletionTargets, complete, friction_cosine
from grasp_ik_ros.robots.urdf.examples import example_robot

pytestmark = pytest.mark.skipif(compiled.numba is None, reason='numba is not installed')


def _problem(name: str, rows: int, seed: int):
    robot = example_robot(name)
    km = robot.kinematics
    rng = np.random.default_rng(seed)
    lo, hi = km.lower, km.upper
    goal = lo + rng.random((rows, len(lo))) * (hi - lo)
    ev = km.evaluate(goal, jacobian=False)
    start = np.clip(goal + rng.normal(scale=0.15, size=goal.shape), lo, hi)
    start[::4, -3:] = np.where(rng.random(3) < 0.5, lo[-3:], hi[-3:])  # every 4th: 3 joints on limits
    free = np.ones(len(lo), dtype=bool)
    free[0] = False  # a level: the joints above are fixed
    start[:, 0] = goal[:, 0]
    # inward normals: the pad direction turned by up to ~50 degrees, so some cones bind at the start
    tilt = ev.directions + rng.normal(scale=0.35, size=ev.directions.shape)
    inward = tilt / np.maximum(np.linalg.norm(tilt, axis=-1, keepdims=True), 1e-12)
    return km, start, free, CompletionTargets(ev.points, inward, friction_cosine(0.5))


def _both(monkeypatch, km, start, free, targets, settings):
    fast = complete(km, start, free, targets, settings)
    monkeypatch.setenv(compiled.NUMPY_SWITCH, '1')
    slow = complete(km, start, free, targets, settings)
    monkeypatch.delenv(compiled.NUMPY_SWITCH)
    return fast, slow


@pytest.mark.parametrize('name', ['panda', 'ur5_allegro', 'scara'])
@pytest.mark.parametrize('factors', [(1.0,), (1.0, 10.0)])
def test_compiled_and_numpy_completions_take_the_same_steps(monkeypatch, name, factors):
    km, start, free, targets = _problem(name, 48, seed=3)
    settings = CompletionSettings(iterations=25, stall_iterations=4, damping_factors=factors)
    (q_fast, ok_fast, ev_fast), (q_slow, ok_slow, ev_slow) = _both(monkeypatch, km, start, free, targets, settings)
    assert ok_fast.sum() >= 4, 'the problem should let many rows converge'
    assert (~ok_fast).sum() >= 1, 'the problem should have rows that do not converge (cones, limits)'
    assert np.array_equal(ok_fast, ok_slow)
    assert ev_fast == ev_slow
    assert np.max(np.abs(q_fast[ok_fast] - q_slow[ok_fast])) < 1e-8
    assert np.all(q_fast[:, ~free] == np.clip(start, km.lower, km.upper)[:, ~free])  # fixed joints untouched
    assert np.all((q_fast >= km.lower) & (q_fast <= km.upper))
    points = km.evaluate(q_fast[ok_fast], jacobian=False).points
    assert np.max(np.abs(points - targets.points[ok_fast])) <= settings.tolerance


def test_the_numpy_switch_and_the_kernel_cache(monkeypatch):
    km = example_robot('panda').kinematics
    monkeypatch.delenv(compiled.NUMPY_SWITCH, raising=False)
    assert compiled.enabled()
    kernel = compiled.kernel_for(km)
    assert kernel is not None and compiled.kernel_for(km) is kernel  # built once per model
    for off in ('1', 'yes'):
        monkeypatch.setenv(compiled.NUMPY_SWITCH, off)
        assert not compiled.enabled() and compiled.kernel_for(km) is None
    monkeypatch.setenv(compiled.NUMPY_SWITCH, '0')
    assert compiled.enabled()


def test_read_only_and_broadcast_targets_are_accepted(monkeypatch):
    km, start, free, targets = _problem('panda', 1, seed=5)
    shared = CompletionTargets.repeat(targets.points[0], targets.inward[0], targets.cos_mu, 6)  # read-only views
    q, ok, _ = complete(km, np.repeat(start, 6, axis=0), free, shared)
    assert q.shape == (6, len(km.lower)) and len(set(ok.tolist())) == 1  # six equal rows, one answer


def test_the_solver_of_a_numeric_robot_loads_its_compiled_completion_before_the_first_solve():
    from grasp_ik_ros.core.solver import GraspSolver
    from grasp_ik_ros.robots.urdf.examples import example_files
    from grasp_ik_ros.ros.loading import load_robot

    urdf, hand = example_files('panda')
    robot = load_robot(str(urdf), str(hand))  # a robot of its own: nothing loaded for it yet
    assert getattr(robot.kinematics, '_compiled_completion', None) is None
    GraspSolver(robot, None)  # what the node and the CLI make before they answer
    assert getattr(robot.kinematics, '_compiled_completion', None) is not None


@pytest.mark.parametrize('name', ['panda', 'ur5_allegro'])
def test_compiled_contact_kinematics_match_numpys(monkeypatch, name):
    km = example_robot(name).kinematics
    rng = np.random.default_rng(4)
    q = km.lower + rng.random((9, len(km.lower))) * (km.upper - km.lower)
    free = rng.random(len(km.lower)) < 0.6
    inward = rng.normal(size=(9, km.n_contacts, 3))

    def evaluate(compiled):
        return (km.evaluate(q, compiled=compiled), km.evaluate(q, free=free, compiled=compiled),
                km.evaluate(q[:1], jacobian=False, compiled=compiled))

    fast, plain = evaluate(True), evaluate(False)
    assert km._compiled_completion is not None  # the compiled kernel was made and used
    monkeypatch.setenv(compiled.NUMPY_SWITCH, '1')
    switched = evaluate(True)
    for a, b, c in zip(fast, plain, switched):
        assert np.array_equal(c.points, b.points)  # the switch: numpy's
        assert a.points.shape == b.points.shape
        assert np.max(np.abs(a.points - b.points)) <= 1e-12 * float(np.max(np.abs(b.points)))
        assert np.max(np.abs(a.directions - b.directions)) <= 1e-12
        if b.jacobian_cm is not None:
            assert a.jacobian_cm.shape == b.jacobian_cm.shape
            assert np.max(np.abs(a.jacobian_cm - b.jacobian_cm)) <= 1e-12 * float(np.max(np.abs(b.jacobian_cm)))
            assert np.allclose(a.alignment_gradient(inward), b.alignment_gradient(inward), rtol=0, atol=1e-12)
            assert np.allclose(a.direction_jacobian_cm(), b.direction_jacobian_cm(), rtol=0, atol=1e-12)
