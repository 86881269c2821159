"""Faults injected into real node processes; each test failed before the fix (findings 1, 2, 8 of issue 12).

Kills after records, a signal during a long solve, a teaching folder taken away, bad start-up
arguments, and the input QoS overrides.
"""

from __future__ import annotations

import os
import shutil
import signal
import time

import pytest
from node_helpers import FAULT_INJECTION, ROBOT, examples_and_queries, read_only, running_node, wait_exit
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from grasp_ik_ros.bags.files import find_bags
from grasp_ik_ros.bags.reader import load_examples
from grasp_ik_ros.ros import demo
from grasp_ik_ros.ros.client import NodeProcess

pytestmark = pytest.mark.ros

#: The solve the SIGTERM arrives in runs this long (s; the test's fault injection): the node must exit before.
LONG_SOLVE_SECONDS = 60.0


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    return examples_and_queries(tmp_path_factory.mktemp('faults'), queries=1)[0]


def _record(client, example, timeout: float = 20.0):
    """Publish the robot holding the example's contacts and call ~/record_example until the node has both."""
    joints = JointState(name=list(example.joints), position=[float(v) for v in example.joints.values()])
    deadline = time.monotonic() + timeout
    while True:
        client.pub_joint_states.publish(joints)
        client.publish(example.contacts)
        client.spin_for(0.05)
        response = client.call(client.cli_record, timeout=5.0)  # None: lost while discovery completes (load)
        waiting = response is None or any(text in response.message for text in (
            'no joint state', 'no contact set', 'already recorded', 'does not hold'))
        if (response is not None and (response.success or not waiting)) or time.monotonic() > deadline:
            return response


def _last_start(client, timeout: float = 10.0) -> dict:
    client.spin_until(lambda: any(s.get('event') == 'start' for s in client.statuses), timeout)
    return [s for s in client.statuses if s.get('event') == 'start'][-1]


def test_sigkill_after_k_records_leaves_k_examples_and_the_next_start_says_so(tmp_path, bag):
    teach = tmp_path / 'teach'
    params = {'examples': str(bag), 'teach_folder': str(teach)}
    taught = demo.synthetic_examples(ROBOT, 4, seed=91)
    with running_node(tmp_path, params, name='killed') as (proc, client):
        for example in taught:
            response = _record(client, example)
            assert response.success and 'saved to' in response.message, response.message
        proc.process.send_signal(signal.SIGKILL)
        assert proc.process.wait(timeout=10) == -signal.SIGKILL
    with running_node(tmp_path, params, name='restarted') as (proc, client):
        start = _last_start(client)
        assert 'recovered 4 recorded example(s) of the teaching session' in start['message'], start['message']
        loaded = len(load_examples(bag, ROBOT).examples)
        assert start['success'] and start['examples'] == loaded + 4
    bags = find_bags(teach)
    assert len(bags) == 1 and len(load_examples(bags[0], ROBOT).examples) == 4  # merged into one session bag


def test_sigterm_during_a_long_solve_exits_at_once_with_the_taught_examples_saved(tmp_path, bag, ros_env):
    teach = tmp_path / 'teach'
    env = dict(ros_env, GRASP_IK_TEST_SOLVE_SECONDS=str(LONG_SOLVE_SECONDS),
               PYTHONPATH=os.pathsep.join(p for p in (str(FAULT_INJECTION), ros_env.get('PYTHONPATH')) if p))
    with running_node(tmp_path, {'examples': str(bag), 'teach_folder': str(teach)}, name='long_solve',
                      env=env) as (proc, client):
        assert _record(client, demo.synthetic_examples(ROBOT, 1, seed=92)[0]).success
        solving = client.cli_solve.call_async(client.cli_solve.srv_type.Request())
        client.spin_for(0.3)
        assert client.get_parameters('search_mode', timeout=5.0) == {'search_mode': 'imitate'}
        assert not solving.done()  # the parameters answered during the long solve, not after it
        t0 = time.monotonic()
        proc.process.send_signal(signal.SIGTERM)
        code = wait_exit(proc, LONG_SOLVE_SECONDS / 2)
        took = time.monotonic() - t0
    print(f'\nSIGTERM during a solve: exited in {took:.2f} s')
    # the solve would run LONG_SOLVE_SECONDS; the node abandons it after its grace (0.4 s). Waited for half as
    # long (a loaded machine's teardown has all that room): an exit at all shows it did not wait for the solve.
    assert code == 0, (code, took, proc.log()[-2000:])
    assert 'still runs (abandoned; every taught example is saved)' in proc.log()
    assert len(load_examples(teach, ROBOT).examples) == 1


def test_a_teaching_folder_made_read_only_or_removed_gives_an_error_never_saved(tmp_path, bag):
    teach = tmp_path / 'teach'
    taught = demo.synthetic_examples(ROBOT, 3, seed=93)
    with running_node(tmp_path, {'examples': str(bag), 'teach_folder': str(teach)}, name='teach_faults') as (
            proc, client):
        assert _record(client, taught[0]).success
        with read_only(teach):
            response = _record(client, taught[1])
        assert not response.success and 'cannot save the example to the teach folder' in response.message
        assert 'it is not recorded' in response.message and 'saved' not in response.message.split(':')[0]
        shutil.rmtree(teach)
        response = _record(client, taught[2])
        assert not response.success and 'does not exist any more' in response.message, response.message
        code = proc.stop(signal.SIGINT)
    # at shutdown the examples the node holds are saved all the same, in the folder made again (and said)
    assert code == 0 and 'was removed while the node ran: saved 1 recorded example(s)' in proc.log(), proc.log()
    assert [e.source.id for e in load_examples(teach, ROBOT).examples] == [f'{_session(proc)}:0']
    assert 'Failed to publish' not in proc.log()  # the node was still up when it said so


def _session(proc) -> str:
    return f"teach_{proc.log().split('teach_')[1].split(':')[0]}"


def test_start_up_errors_are_one_line_and_a_non_zero_status(tmp_path, ros_env):
    bad_yaml = tmp_path / 'bad.yaml'
    bad_yaml.write_text('grasp_ik_node:\n  ros__parameters:\n    a: [1, "x"\n')
    a_file = tmp_path / 'a_file'
    a_file.write_text('not a folder')
    cases = {
        'topic': ({}, ['-p', 'contacts_topic:=bad topic!'], "invalid parameter contacts_topic = 'bad topic!'"),
        'empty_topic': ({}, ['-p', 'solution_topic:=""'], "invalid parameter solution_topic = ''"),
        'missing_file': ({}, ['--params-file', str(tmp_path / 'none.yaml')], 'none.yaml does not exist'),
        'bad_file': ({}, ['--params-file', str(bad_yaml)], 'bad.yaml is not valid YAML'),
        'teach_file': ({'teach_folder': str(a_file)}, [], 'it is a file, not a folder'),
    }
    procs = {name: NodeProcess(params, tmp_path, env=ros_env, extra_ros_args=args, name=name).start()
             for name, (params, args, _) in cases.items()}
    codes = {name: wait_exit(proc, 90.0) for name, proc in procs.items()}  # five at once on a loaded machine
    for proc in procs.values():
        proc.stop()  # (one that started after all is stopped before anything is asserted)
    for name, proc in procs.items():
        log = proc.log()
        lines = [line for line in log.splitlines() if 'cannot start' in line]
        assert codes[name] == 2 and len(lines) == 1 and cases[name][2] in lines[0], (name, codes[name], log)
        assert 'Traceback' not in log, (name, log)


def test_input_qos_follows_the_qos_overrides_parameters(make_node, data):
    reliable = make_node(examples=str(data['bag']))
    best_effort = make_node(examples=str(data['bag']), **{
        'qos_overrides./inprocess_tests/contact_points.subscription.reliability': 'best_effort'})
    by_topic = {n: {s.topic_name: s.qos_profile.reliability  # the inputs are on the node's intake nodes (issue 24)
                    for s in [*n.subscriptions, *(s for i in n.intakes for s in i.node.subscriptions)]}
                for n in (reliable, best_effort)}
    assert by_topic[reliable]['/inprocess_tests/contact_points'] == ReliabilityPolicy.RELIABLE
    assert by_topic[best_effort]['/inprocess_tests/contact_points'] == ReliabilityPolicy.BEST_EFFORT
    assert by_topic[best_effort]['/inprocess_tests/object_contour'] == ReliabilityPolicy.RELIABLE
    # a best-effort publisher (a camera driver's default) matches the overridden subscription only
    from geometry_msgs.msg import PoseArray

    publisher = best_effort.create_publisher(PoseArray, '/inprocess_tests/contact_points',
                                             QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT))
    deadline = time.monotonic() + 5.0
    while publisher.get_subscription_count() < 1 and time.monotonic() < deadline:
        time.sleep(0.02)
    assert publisher.get_subscription_count() == 1
