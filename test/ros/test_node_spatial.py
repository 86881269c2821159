"""The node takes its robot (the Franka Panda) from a /robot_description publisher in another process.

One node process serves the module (the tests do not depend on a fresh node: each sends contact sets
of its own and checks their answers; the run-time refusal keeps the robot).

It answers a 3-D contact set with the shipped Panda examples, FK-verified (issues 11, 13), keeps its robot when a
bad hand description is set at run time, and pairs an object shape (Marker TRIANGLE_LIST) with the
contact set, or ignores an unusable one with the reason and solves the contacts alone (issue 13).
"""

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from node_helpers import running_node

from grasp_ik_ros import messages
from grasp_ik_ros.core.shapes import Shape, pose_matrix
from grasp_ik_ros.robots.loading import load_robot
from grasp_ik_ros.robots.urdf.examples import example_files
from grasp_ik_ros.sim.random_grasps import random_grasp

pytestmark = pytest.mark.ros

HERE = Path(__file__).resolve().parent
URDF, HAND = example_files('panda')
ROBOT = load_robot(URDF, HAND)


@pytest.fixture(scope='module')
def description_publisher():
    proc = subprocess.Popen([sys.executable, str(HERE / 'description_publisher.py'), str(URDF)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert proc.stdout.readline().strip() == 'published'
        yield proc
    finally:
        proc.terminate()
        proc.wait(timeout=10)


@pytest.fixture(scope='module')
def panda_node(tmp_path_factory, description_publisher):
    """The node on the Panda from /robot_description and the Panda hand file, with a client: (process, client)."""
    params = {'robot_description_topic': '/robot_description', 'hand_description': str(HAND)}
    with running_node(tmp_path_factory.mktemp('node_spatial'), params, name='panda') as (proc, client):
        yield proc, client


def test_the_node_takes_the_panda_from_robot_description_and_answers_a_3d_contact_set(panda_node):
    proc, client = panda_node
    _, contacts = random_grasp(ROBOT, np.random.default_rng(21))
    answer = client.solve_contacts(contacts, timeout=60.0)
    response = answer['response']
    assert response is not None and response.success, (response, proc.log()[-3000:])
    assert 'panda' in proc.log() and 'panda_examples' in proc.log()  # the shipped bag of this robot
    js = answer['joint_state']
    assert list(js.name) == list(ROBOT.joint_names)  # actuated joints only: the mimic finger left out
    q = np.array(js.position)
    assignment = tuple(answer['assignment'].data)
    assert not ROBOT.violations(q, contacts, assignment, tol=1e-6)


def test_a_bad_hand_description_at_run_time_is_refused_and_the_robot_kept(tmp_path, panda_node):
    proc, client = panda_node
    bad = tmp_path / 'bad_hand.yaml'
    bad.write_text('base_frame: panda_link0\nfingers:\n  - {name: a, tip_link: no_such_link}\n')
    results = client.set_parameters(hand_description=str(bad))
    assert not results[0].successful and 'no_such_link' in results[0].reason
    assert 'the robot is kept' in results[0].reason
    _, contacts = random_grasp(ROBOT, np.random.default_rng(22))
    answer = client.solve_contacts(contacts, timeout=60.0)
    assert answer['response'] is not None and answer['response'].success, proc.log()[-3000:]


def _sphere_through(contacts):
    """A sphere through both contacts of a Panda grasp (centred between them), in their frame."""
    centre = contacts.points.mean(axis=0)
    radius = float(np.linalg.norm(contacts.points[0] - centre))
    return Shape.sphere(radius, pose_matrix(centre), frame_id=contacts.frame_id, segments=24)


def _solve_with_shape(client, contacts, shape=None):
    """Solve a contact set published after its shape; re-solve (the same set) until the shape has arrived too.

    The two topics are delivered independently: a contact set that arrives before its shape is solved
    without it, as docs/node.md says; calling ~/solve again pairs it anew.
    """
    answer = client.solve_contacts(contacts, timeout=60.0, shape=shape)
    deadline = time.monotonic() + 20.0
    while (answer['response'] is not None and 'shape:' not in answer['response'].message
           and time.monotonic() < deadline):
        client.spin_for(0.05)
        answer['response'] = client.solve(timeout=30.0)
    return answer


def test_the_node_pairs_a_shape_with_a_3d_contact_set_and_ignores_a_bad_one_with_the_reason(panda_node):
    proc, client = panda_node
    _, contacts = random_grasp(ROBOT, np.random.default_rng(23))
    sphere = _sphere_through(contacts)
    with_shape = contacts.with_shape(sphere, 5e-3)
    answer = _solve_with_shape(client, with_shape)
    response = answer['response']
    assert response is not None and response.success, (response, proc.log()[-3000:])
    assert f'shape: same stamp, {len(sphere.faces)} triangles' in response.message
    q = np.array(answer['joint_state'].position)
    assert not ROBOT.violations(q, contacts, tuple(answer['assignment'].data), tol=1e-6)

    open_mesh = messages.marker_from_shape(sphere)
    open_mesh.points = open_mesh.points[:-3]  # one triangle missing: the mesh is open
    answer = _solve_with_shape(client, contacts, open_mesh)
    response = answer['response']
    assert response is not None and response.success, (response, proc.log()[-3000:])
    assert 'shape: same stamp, ignored (it was refused: edge' in response.message
    assert 'the mesh is open there' in response.message
    refused = [s for s in client.statuses if s['event'] == 'refused']
    assert refused and 'refused the shape at stamp' in refused[-1]['message']

    elsewhere = messages.marker_from_shape(sphere.transformed(np.eye(4), frame_id='world'))
    answer = _solve_with_shape(client, contacts, elsewhere)
    response = answer['response']
    assert response is not None and response.success, (response, proc.log()[-3000:])
    assert 'ignored (it does not fit the contacts: the shape is in frame "world"' in response.message
    assert 'without their same stamp, ignored' in proc.log()
    assert proc.alive()
