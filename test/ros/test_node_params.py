"""The node in-process (unit level): parameters, descriptors, config file, robustness of loading and solving.

The cross-process behaviour is in test_node_process.py and test_node_replay.py; here the node's
handlers are called directly, in a context of its own and a namespace no other test uses.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from node_helpers import ROBOT, corrupt_bag, in_process_solver, send_contacts, through_ros
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter

from grasp_ik_ros import messages as ros_convert
from grasp_ik_ros.core.config import SETTINGS_BY_NAME
from grasp_ik_ros.core.solver import GraspSolver
from grasp_ik_ros.resources import default_params_file
from grasp_ik_ros.ros.errors import StartupError
from grasp_ik_ros.ros.parameters import parameter_table

pytestmark = pytest.mark.ros  # in-process, but a real rclpy node with DDS participants


def test_parameters_have_descriptors_and_the_config_file_lists_them(make_node, data):
    node = make_node(examples=str(data['bag']))
    table = {row[0]: row for row in parameter_table()}
    config = yaml.safe_load(Path(default_params_file()).read_text())
    shipped = config['grasp_ik_node']['ros__parameters']
    assert set(shipped) == set(table), 'config/grasp_ik.yaml must list every parameter'
    for name, (_, default, _description, constraint, read_only) in table.items():
        desc = node.describe_parameter(name)
        assert desc.description and len(desc.description) > 20, name
        assert desc.read_only == read_only, name
        assert shipped[name] == default and type(shipped[name]) is type(default), f'{name} in config'
        if isinstance(constraint, tuple):
            kind, lo, hi = constraint
            rng = desc.integer_range if kind == 'int' else desc.floating_point_range
            assert len(rng) == 1 and rng[0].from_value == lo and rng[0].to_value == hi, name
            assert desc.type == (ParameterType.PARAMETER_INTEGER if kind == 'int' else ParameterType.PARAMETER_DOUBLE)
        elif isinstance(constraint, str):
            assert desc.additional_constraints == constraint
    for name in ('search_mode', 'resolution', 'examples_count', 'alpha', 'friction', 'fingertip_tolerance',
                 'z_tolerance', 'auto_solve', 'examples', 'robot_description', 'teach_folder', 'contacts_topic'):
        assert name in table


def test_parameter_overrides_configure_the_solver(make_node, data):
    params = {'search_mode': 'full', 'resolution': 8, 'examples_count': 3, 'alpha': 0.2}
    node = make_node(examples=str(data['bag']), **params)
    contacts = data['queries'][0][1]
    stamp = send_contacts(node, contacts)
    ok, message = node.solve_latest()
    expected = in_process_solver(data['bag'], mode='full', resolution=8, examples_count=3, alpha=0.2)
    want = expected.solve(through_ros(contacts, stamp))
    assert ok == want.success, message
    assert '(full)' in message and '[stamp 100.000000000; contour: none]' in message
    assert node._solver.params == expected.params
    if want.success:
        assert f'like example {want.example["id"]} ' in message


def test_invalid_initial_parameters_stop_the_start_with_the_reason(make_node, data):
    for params, needle in [({'alpha': 1.5}, 'alpha'), ({'search_mode': 'fast'}, 'search mode'),
                           ({'resolution': 1}, 'resolution'), ({'decay': 0.0}, 'decay'),
                           ({'robot_description': '/no/such.urdf'}, 'robot description')]:
        with pytest.raises(StartupError) as info:
            make_node(examples=str(data['bag']), **params)
        assert needle in str(info.value), str(info.value)


def test_robot_description_as_urdf_text(make_node, data):
    text = Path(ROBOT.source).read_text() if ROBOT.source and Path(ROBOT.source).is_file() else None
    if text is None:
        from grasp_ik_ros.resources import default_robot_description

        text = default_robot_description().read_text()
    node = make_node(examples=str(data['bag']), robot_description=text)
    assert node._robot.joint_names == ROBOT.joint_names


def test_runtime_changes_take_effect_on_the_next_solve(make_node, data):
    node = make_node(examples=str(data['bag']))
    contacts = data['queries'][1][1]
    stamp = send_contacts(node, contacts)
    changes = {'search_mode': 'heuristic', 'alpha': 0.9, 'examples_count': 2, 'resolution': 6}
    results = node.set_parameters([Parameter(k, value=v) for k, v in changes.items()])
    assert all(r.successful for r in results), [r.reason for r in results]
    ok, message = node.solve_latest()
    expected = in_process_solver(data['bag'], mode='heuristic', alpha=0.9, examples_count=2, resolution=6)
    want = expected.solve(through_ros(contacts, stamp))
    assert ok == want.success and '(heuristic)' in message
    assert node._solver.params == expected.params
    if want.success:
        assert f'cost {want.cost:.4f}' in message


def test_invalid_runtime_values_are_rejected_with_the_reason(make_node, data):
    node = make_node(examples=str(data['bag']))
    loaded = len(node._database)
    cases = [
        ('alpha', 1.5, 'alpha'),
        ('alpha', -0.1, 'alpha'),
        ('search_mode', 'fast', 'search_mode must be one of imitate, heuristic, hybrid, full'),
        ('resolution', 1, 'resolution'),
        ('examples_count', loaded + 1, f'larger than the {loaded} examples loaded'),
        ('examples_count', 0, 'examples_count'),
        ('decay', 0.0, 'decay'),
        ('fingertip_tolerance', 0.0, 'tolerance'),
        ('friction', -1.0, 'friction'),
        ('examples', '/no/such/bag', 'no such bag or folder'),
        ('robot_description', 'x.urdf', 'x.urdf does not exist (give a URDF file) (the robot is kept)'),
        ('robot_description', '<robot name="r"><link name="a"/></robot>', 'hand description'),
        ('hand_description', 'no_hand.yaml', 'no_hand.yaml'),
        ('robot_description_topic', '/robot_description', 'read-only'),
        ('contacts_topic', 'other', 'read-only'),
        ('auto_solve', 'yes', 'type'),
        ('alpha', 1, 'type'),  # an integer for a double parameter
    ]
    before = {name: node.get_parameter(name).value for name, _, _ in cases}
    for name, value, needle in cases:
        result = node.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful, (name, value)
        assert needle.lower() in result.reason.lower(), (name, value, result.reason)
        assert node.get_parameter(name).value == before[name]
    assert node._solver.params == in_process_solver(data['bag']).params


def test_missing_and_corrupt_bags_at_start_up_and_reload(make_node, data, tmp_path):
    node = make_node(examples=str(tmp_path / 'missing_bag'))
    send_contacts(node, data['queries'][0][1])
    ok, message = node.solve_latest()
    assert not ok and 'no examples loaded' in message and 'no such bag or folder' in message
    bad = corrupt_bag(tmp_path / 'corrupt')
    assert node.set_parameters([Parameter('examples', value=str(bad))])[0].successful
    ok, message = node.reload_examples()
    assert not ok and 'no examples are loaded' in message and str(bad) in message
    assert node.set_parameters([Parameter('examples', value=str(data['bag']))])[0].successful
    ok, message = node.reload_examples()
    assert ok, message
    count = len(node._database)
    ok, _ = node.solve_latest()
    assert ok
    # a bad bag at reload keeps the examples loaded before
    assert node.set_parameters([Parameter('examples', value=str(bad))])[0].successful
    ok, message = node.reload_examples()
    assert not ok and f'keeping the {count} examples loaded before' in message
    assert len(node._database) == count
    ok, message = node.solve_latest()
    assert ok, message


def test_corrupt_bag_at_start_up_keeps_serving(make_node, data, tmp_path):
    node = make_node(examples=str(corrupt_bag(tmp_path / 'corrupt')))
    ok, message = node.solve_latest()
    assert not ok and 'no contact set received yet' in message
    send_contacts(node, data['queries'][0][1])
    ok, message = node.solve_latest()
    assert not ok and 'no examples loaded' in message and 'corrupt' in message


def test_solver_exception_is_reported_and_the_node_keeps_serving(make_node, data, monkeypatch):
    node = make_node(examples=str(data['bag']))
    send_contacts(node, data['queries'][0][1])

    def boom(self, contacts, **kw):
        raise RuntimeError('simulated solver bug')

    with monkeypatch.context() as m:
        m.setattr(GraspSolver, 'solve', boom)
        ok, message = node.solve_latest()
    assert not ok and 'internal error in the solver: RuntimeError: simulated solver bug' in message
    ok, message = node.solve_latest()
    assert ok, message
    assert node.status()['counters']['failed'] == 1 and node.status()['counters']['solved'] == 1


def test_refused_latest_contact_set_is_not_replaced_by_an_older_one(make_node, data):
    node = make_node(examples=str(data['bag']))
    send_contacts(node, data['queries'][0][1], sec=10)
    assert node.solve_latest()[0]
    bad = ros_convert.contacts_to_pose_array(data['queries'][1][1], ros_convert.seconds_to_stamp(11.0))
    bad.poses[0].position.x = math.nan
    node.handle_contacts(bad)
    ok, message = node.solve_latest()
    assert not ok and 'the latest contact set (stamp 11.000000000) was refused' in message and 'NaN' in message
    assert node.status()['counters'] == {'received': 2, 'refused': 1, 'solved': 1, 'failed': 0, 'dropped': 0,
                                         'recorded': 0}


def test_solver_fields_are_parameters():
    names = {row[0] for row in parameter_table()}
    assert set(SETTINGS_BY_NAME) <= names
    assert np.isfinite(1.0)


def test_exceptions_in_callbacks_are_answered_and_logged(make_node, data, monkeypatch):
    from std_srvs.srv import Trigger

    node = make_node(examples=str(data['bag']))

    def broken():
        raise RuntimeError('simulated bug')

    monkeypatch.setattr(node, 'solve_latest', broken)
    response = node._guarded(node._srv_solve, service=True)(Trigger.Request(), Trigger.Response())
    assert not response.success and response.message == 'failed: internal error: RuntimeError: simulated bug'
    monkeypatch.setattr(ros_convert, 'pose_array_to_contacts', lambda *a, **k: broken())
    assert node._guarded(node.handle_contacts)(ros_convert.contacts_to_pose_array(
        data['queries'][0][1], ros_convert.seconds_to_stamp(1.0))) is None
    monkeypatch.undo()
    ok, message = node.solve_latest()
    assert not ok and 'cannot read the contact set: RuntimeError: simulated bug' in message


def test_auto_solve_worker_solves_or_counts_every_set(make_node, data):
    import time

    node = make_node(examples=str(data['bag']), auto_solve=True)
    sets = [q for _, q in data['queries']] * 3
    for i, contacts in enumerate(sets):
        send_contacts(node, contacts, sec=200 + i)
    deadline = time.monotonic() + 30
    while not node.auto_solve_idle() and time.monotonic() < deadline:
        time.sleep(0.01)
    counters = node.status()['counters']
    assert counters['received'] == len(sets)
    assert counters['solved'] + counters['failed'] + counters['dropped'] == len(sets)
    assert counters['dropped'] > 0  # handed over faster than the solver


def test_a_misspelt_parameter_is_not_ignored_in_silence(make_node, data, capfd):
    node = make_node(examples=str(data['bag']), serch_mode='full', alpha=0.3)
    log = capfd.readouterr().err  # a warning in the log (and the same sentence in the start event of ~/status)
    assert "unknown parameter 'serch_mode' ignored (did you mean 'search_mode'?)" in log, log
    assert node.get_parameter('search_mode').value == 'imitate' and node.get_parameter('alpha').value == 0.3


def test_rclpy_and_qos_override_parameters_are_not_unknown():
    from grasp_ik_ros.ros.parameters import unknown_parameters

    given = ['use_sim_time', 'qos_overrides./contact_points.subscription.depth', 'examples', 'resolutoin']
    assert unknown_parameters(given) == [unknown_parameters(['resolutoin'])[0]]
    assert "(did you mean 'resolution'?)" in unknown_parameters(['resolutoin'])[0]
