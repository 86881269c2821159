"""The refinement's settle rule (core/refine.py): it stops the slow tail of the IRLS steps, near the same optimum."""

import numpy as np
import pytest

from grasp_ik_ros.core.refine import REFINE_ITERATIONS, refine_leaves, settle_tolerances
from grasp_ik_ros.sim.random_grasps import random_grasp


class _Counted:
    """The robot, its Jacobian calls counted."""

    def __init__(self, robot):
        self._robot, self.calls = robot, 0

    def fingertip_jacobian(self, q):
        self.calls += 1
        return self._robot.fingertip_jacobian(q)

    def __getattr__(self, name):
        return getattr(self._robot, name)


@pytest.fixture(scope='module')
def panda():
    from grasp_ik_ros.robots.urdf.examples import example_robot

    return example_robot('panda')


def _problems(robot, count=12):
    """Leaves on their contacts (random grasps) and references half a radian's noise away."""
    rng = np.random.default_rng(3)
    span = robot.upper - robot.lower
    out = []
    for _ in range(count):
        q, contacts = random_grasp(robot, rng)
        ref = np.clip(q + rng.normal(scale=0.08, size=q.shape) * span, robot.lower, robot.upper)
        out.append((q[None], ref[None], contacts.points[None]))
    return out


def test_a_settled_refinement_stops_sooner_near_the_converged_one(panda):
    settle = settle_tolerances(panda)
    assert settle.shape == (len(panda.lower),) and np.all(settle > 0)
    w = 1.0 / (panda.upper - panda.lower)
    saved, nearest = 0, []
    for q, ref, pts in _problems(panda):
        full, settled = _Counted(panda), _Counted(panda)
        qf, ef = refine_leaves(full, q, ref, pts, w, iterations=REFINE_ITERATIONS, with_error=True)
        qs, es = refine_leaves(settled, q, ref, pts, w, iterations=REFINE_ITERATIONS, with_error=True, settle=settle)
        assert settled.calls <= full.calls
        saved += full.calls - settled.calls
        if ef[0] <= 1e-9 and es[0] <= 1e-9 and full.calls < REFINE_ITERATIONS + 1:  # the full one converged
            nearest.append(float(np.max(np.abs(qs[0] - qf[0]) / settle)))
    assert saved > 0  # some leaves walked a slow tail the settle rule cuts
    assert nearest and max(nearest) <= 1.0  # within the settle tolerance of the converged leaf



def test_a_joint_on_its_limit_is_held_where_the_step_would_push_it_past(panda):
    # leaves with panda_joint3 on its upper limit: a step clipped there would leave the contacts (the IRLS steps
    # drifted up to 0.3 m off them, and the last projection did not always bring them back)
    rng = np.random.default_rng(5)
    span = panda.upper - panda.lower
    w = 1.0 / span
    for _ in range(10):
        q, contacts = random_grasp(panda, rng, fixed={'panda_joint3': float(panda.upper[2])})
        ref = np.clip(q + rng.normal(scale=0.1, size=q.shape) * span, panda.lower, panda.upper)
        qr, error = refine_leaves(panda, q[None], ref[None], contacts.points[None], w, with_error=True)
        assert error[0] <= 1e-9
        assert np.all(qr[0] >= panda.lower) and np.all(qr[0] <= panda.upper)
        assert np.abs(qr[0] - ref) @ w <= np.abs(q - ref) @ w * (1 + 1e-9)
