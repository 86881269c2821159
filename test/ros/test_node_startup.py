"""Start-up of the node process: refused parameters, a missing bag at start-up, ``-m``, the demo and the bench."""

from __future__ import annotations

import json
import signal
import struct
import subprocess
import sys

import pytest
from node_helpers import corrupt_bag, examples_and_queries, running_node, wait_exit

from grasp_ik_ros.ros.client import GraspIKClient, NodeProcess, node_command

pytestmark = pytest.mark.ros


def test_help_needs_no_ros(ros_env):
    out = subprocess.run([*node_command(), '--help'], env=ros_env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.startswith('usage:') and '~/solve' in out.stdout


def test_an_invalid_parameter_stops_the_start_with_the_reason(tmp_path, ros_env):
    proc = NodeProcess({'search_mode': 'fast', 'examples': str(tmp_path)}, tmp_path, env=ros_env,
                            name='bad_param').start()
    code = wait_exit(proc, 30.0)
    proc.stop()
    assert code == 2, proc.log()
    assert "cannot start: invalid parameter: search mode must be one of imitate, heuristic, hybrid, full; got 'fast'" \
        in proc.log()


def test_missing_bag_at_start_up_then_fixed_by_a_reload(tmp_path, ros_env):
    bag, queries, _ = examples_and_queries(tmp_path, queries=1)
    params = {'examples': str(tmp_path / 'not_there')}
    # python -m grasp_ik_ros.ros.node works as well as the console script
    command = [sys.executable, '-m', 'grasp_ik_ros.ros.node']
    proc = NodeProcess(params, tmp_path, env=ros_env, name='missing_bag', command=command).start()
    client = GraspIKClient(client_name='test_startup_client')
    try:
        assert client.wait_ready(40.0, process=proc), proc.log()[-3000:]
        answer = client.solve_contacts(queries[0][1])
        response = answer['response']
        assert not response.success
        assert 'no examples loaded (no such bag or folder' in response.message and 'reload_examples' in response.message
        bad = corrupt_bag(tmp_path / 'corrupt')
        assert client.set_parameters(examples=str(bad))[0].successful
        response = client.call(client.cli_reload)
        assert not response.success and 'no examples are loaded' in response.message
        assert client.set_parameters(examples=str(bag))[0].successful
        response = client.call(client.cli_reload)
        assert response.success, response.message
        answer = client.solve_contacts(queries[0][1])
        assert answer['response'].success, answer['response'].message
    finally:
        client.close()
        code = proc.stop(signal.SIGINT)  # also after a failure: no node is left to answer the next tests
    assert code == 0, proc.log()[-3000:]


def test_remapped_solution_topic(tmp_path, ros_env):
    """The solution can be remapped onto joint_states (to drive robot_state_publisher)."""
    bag, queries, _ = examples_and_queries(tmp_path, queries=1)
    args = ['-r', '/grasp_ik_node/joint_solution:=/solved_joint_states']
    with running_node(tmp_path, {'examples': str(bag)}, name='remapped', env=ros_env, extra_ros_args=args) as (
            proc, client):
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState

        got = []
        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        client.node.create_subscription(JointState, '/solved_joint_states', got.append, qos)
        result = client.solve_contacts(queries[0][1], timeout=30.0, outputs=False)  # its outputs are remapped
        assert result['response'] is not None and result['response'].success, result
        stamp = result['stamp']
        assert client.spin_until(lambda: got, 5.0)
        assert (got[0].header.stamp.sec, got[0].header.stamp.nanosec) == (stamp.sec, stamp.nanosec)
        assert not client.solutions  # nothing on the default name


@pytest.mark.slow
def test_make_demo_main_job(tmp_path, ros_env, repo_root):
    output, output3d = tmp_path / 'demo.png', tmp_path / 'demo_<robot>.png'
    out = subprocess.run([sys.executable, '-m', 'grasp_ik_ros.ros.demo', '--count', '3', '--output', str(output),
                          '--count3d', '2', '--output3d', str(output3d)],
                         env=ros_env, capture_output=True, text=True, timeout=180, cwd=repo_root)
    assert out.returncode == 0, out.stdout + out.stderr
    assert 'every contact set solved over ROS and verified by FK' in out.stdout
    assert 'grasp_ik_node stopped with SIGINT: exit status 0' in out.stdout
    assert 'panda node stopped with SIGINT: exit status 0' in out.stdout
    assert output.is_file() and output.stat().st_size > 10_000
    assert out.stdout.count('FK check: ok') >= 3 + 1  # the SCARA's 3, then the Panda's (contacts + shape)
    assert 'FK check: ' not in out.stdout.replace('FK check: ok', '')  # every success verified
    assert out.stdout.count('shape: same stamp') == 2
    panda = tmp_path / 'demo_panda.png'
    width, height = struct.unpack('>II', panda.read_bytes()[16:24])  # the PNG's IHDR
    assert width >= 1000 and height >= 500


@pytest.mark.slow
def test_bench_node_runs(tmp_path, ros_env, repo_root):
    path = tmp_path / 'bench.json'
    out = subprocess.run([sys.executable, '-m', 'grasp_ik_ros.bench.node_roundtrip', '--calls', '20', '--sets', '2',
                          '--json', str(path)], env=ros_env, capture_output=True, text=True, timeout=90, cwd=repo_root)
    assert out.returncode == 0, out.stdout + out.stderr
    data = json.loads(path.read_text())
    rows = data['rows']
    assert rows['~/solve round trip (across processes)']['count'] == 20
    assert rows['~/solve round trip (across processes)']['median'] >= rows['  node-reported solve time']['median']


@pytest.mark.slow
def test_soak_runs(tmp_path, ros_env, repo_root):
    path = tmp_path / 'soak.json'
    out = subprocess.run([sys.executable, '-m', 'grasp_ik_ros.bench.soak', '--calls', '60', '--warm-up', '20',
                          '--flood', '0', '--json', str(path)], env=ros_env,
                         capture_output=True, text=True, timeout=120, cwd=repo_root)
    # 60 calls say nothing about the memory promise (the first calls grow the heap); it is the
    # benchmark's, over 10 000 calls: here the script must run and report (exit 1 = a promise missed)
    assert out.returncode in (0, 1), out.stdout + out.stderr
    data = json.loads(path.read_text())
    assert data['calls'] == 60 and data['flood']['ok'] and data['overhead_ms']['50'] > 0
    assert 'rss_growth' in data
    assert 'round trip' in out.stdout and 'RSS' in out.stdout
