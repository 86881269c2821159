"""The node takes its robot (the Franka Panda) from a /robot_description publisher in another process.

It answers a 3-D contact set from a cold start, FK-verified (issue 11), and keeps its robot when a
bad hand description is set at run time.
"""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from node_helpers import running_node

from grasp_ik_ros.robots.loading import load_robot
from grasp_ik_ros.robots.urdf.examples import example_files
from grasp_ik_ros.sim.random_grasps import random_grasp

pytestmark = pytest.mark.ros

HERE = Path(__file__).resolve().parent
URDF, HAND = example_files('panda')
ROBOT = load_robot(URDF, HAND)


@pytest.fixture
def description_publisher():
    proc = subprocess.Popen([sys.executable, str(HERE / 'description_publisher.py'), str(URDF)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert proc.stdout.readline().strip() == 'published'
        yield proc
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def test_the_node_takes_the_panda_from_robot_description_and_answers_a_3d_contact_set(tmp_path,
                                                                                      description_publisher):
    params = {'robot_description_topic': '/robot_description', 'hand_description': str(HAND)}
    with running_node(tmp_path, params, name='panda') as (proc, client):
        _, contacts = random_grasp(ROBOT, np.random.default_rng(21))
        answer = client.solve_contacts(contacts, timeout=60.0)
        response = answer['response']
        assert response is not None and response.success, (response, proc.log()[-3000:])
        assert 'panda' in proc.log() and 'cold start' in proc.log()
        js = answer['joint_state']
        assert list(js.name) == list(ROBOT.joint_names)  # actuated joints only: the mimic finger left out
        q = np.array(js.position)
        assignment = tuple(answer['assignment'].data)
        assert not ROBOT.violations(q, contacts, assignment, tol=1e-6)


def test_a_bad_hand_description_at_run_time_is_refused_and_the_robot_kept(tmp_path, description_publisher):
    params = {'robot_description_topic': '/robot_description', 'hand_description': str(HAND)}
    bad = tmp_path / 'bad_hand.yaml'
    bad.write_text('base_frame: panda_link0\nfingers:\n  - {name: a, tip_link: no_such_link}\n')
    with running_node(tmp_path, params, name='panda_bad') as (proc, client):
        results = client.set_parameters(hand_description=str(bad))
        assert not results[0].successful and 'no_such_link' in results[0].reason
        assert 'the robot is kept' in results[0].reason
        _, contacts = random_grasp(ROBOT, np.random.default_rng(22))
        answer = client.solve_contacts(contacts, timeout=60.0)
        assert answer['response'] is not None and answer['response'].success, proc.log()[-3000:]
