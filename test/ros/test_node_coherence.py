"""A node fed noisy copies of one contact set keeps one answer's choice (issue 24 item 1: coherence).

Real node process over DDS, the shipped SCARA examples: the copies (0.5 mm on every point, 1 degree on
every normal) are published one by one and ``~/solve`` answers each; with coherence on (the default)
every answer after the first keeps the first one's assignment and posture and says so, every answer is
FK-verified here; with ``coherence_tolerance`` 0 no answer says it kept a choice.
"""

import numpy as np
import pytest
from node_helpers import ROBOT, running_node

from grasp_ik_ros.bench.stability import noisy_copy
from grasp_ik_ros.sim.random_grasps import random_grasp

pytestmark = pytest.mark.ros

KEPT = 'kept the previous choice'


def _answers(client, proc, sets):
    out = []
    for contacts in sets:
        answer = client.solve_contacts(contacts, timeout=30.0)
        response = answer['response']
        assert response is not None and response.success, (response, proc.log()[-3000:])
        q = np.array(answer['joint_state'].position)
        assignment = tuple(answer['assignment'].data)
        assert not ROBOT.violations(q, contacts, assignment, tol=1e-6), response.message
        out.append((response.message, assignment, ROBOT.posture(q), q))
    return out


def test_noisy_copies_keep_one_choice_and_coherence_off_keeps_none(tmp_path):
    rng = np.random.default_rng(5)
    _, base = random_grasp(ROBOT, rng)
    sets = [noisy_copy(base, rng) for _ in range(8)]
    with running_node(tmp_path, {}, name='coherent') as (proc, client):
        answers = _answers(client, proc, sets)
        assert KEPT not in answers[0][0]
        assert all(KEPT in message for message, *_ in answers[1:]), [m for m, *_ in answers]
        assert {(a, p) for _m, a, p, _q in answers} == {answers[0][1:3]}
        results = client.set_parameters(coherence_tolerance=0.0)
        assert results[0].successful, results[0].reason
        off = _answers(client, proc, sets[:3])
        assert not any(KEPT in message for message, *_ in off), [m for m, *_ in off]
