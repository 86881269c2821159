"""The node's ~/obstacles (MarkerArray, latched) and its collision parameters, on the Panda, in a node process.

A wall over a held-out grasp makes every candidate collide: the answer names the wall's marker; a bad
marker beside it is refused with its reason (a status event), the others kept; an empty array clears
them and the same set is solved, its markers drawing the links. A broken semantic_description is refused
and the robot kept.
"""

import pytest
from node_helpers import running_node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from visualization_msgs.msg import Marker, MarkerArray

from grasp_ik_ros.robots.urdf.examples import example_files, example_robot, example_robot_data_dir
from grasp_ik_ros.sim.demonstrator3d import Demonstrator3D

pytestmark = pytest.mark.ros

URDF, HAND = example_files('panda')
SRDF = example_robot_data_dir() / 'panda_description/srdf/panda.srdf'


def _box(ns, mid, size, centre, kind=Marker.CUBE):
    m = Marker(ns=ns, id=mid, type=kind, action=Marker.ADD)
    m.header.frame_id = 'panda_link0'
    m.scale.x, m.scale.y, m.scale.z = (float(v) for v in size)
    m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in centre)
    m.pose.orientation.w = 1.0
    return m


def _events(client, event):
    return [s for s in client.statuses if s.get('event') == event]


def test_obstacles_topic_walls_refusals_and_clearing(tmp_path):
    robot = example_robot('panda')
    held = Demonstrator3D(robot, seed=0).held_out_queries(1, seed=2)[0]
    contacts = held.contacts
    centre = contacts.points.mean(axis=0)
    params = {'robot_description': str(URDF), 'hand_description': str(HAND), 'semantic_description': str(SRDF)}
    with running_node(tmp_path, params, name='obstacles') as (proc, client):
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        pub = client.node.create_publisher(MarkerArray, f'{client.server}/obstacles', latched)
        wall = [_box('wall', 0, (0.6, 0.6, 0.6), centre + [0, 0, 0.33]),
                _box('wall', 1, (0.6, 0.6, 0.6), centre - [0, 0, 0.33]),
                _box('bad', 2, (1.0, 1.0, 1.0), centre, kind=Marker.ARROW)]
        pub.publish(MarkerArray(markers=wall))
        assert client.spin_until(lambda: _events(client, 'obstacles'), 30.0), proc.log()[-3000:]
        event = _events(client, 'obstacles')[-1]
        assert event['success'] is False and 'bad/2' in event['message'] and 'is not an obstacle' in event['message']
        assert '2 obstacles' in event['message'], event['message']
        answer = client.solve_contacts(contacts, timeout=90.0, outputs=False)
        response = answer['response']
        assert response is not None and not response.success, proc.log()[-3000:]
        assert 'inside wall/' in response.message and 'panda_' in response.message, response.message
        before = len(_events(client, 'obstacles'))
        pub.publish(MarkerArray(markers=[]))
        assert client.spin_until(lambda: len(_events(client, 'obstacles')) > before, 30.0)
        assert '0 obstacles' in _events(client, 'obstacles')[-1]['message']
        answer = client.solve_contacts(contacts, timeout=90.0)
        response = answer['response']
        assert response is not None and response.success, (response, proc.log()[-3000:])
        links = [m for m in answer['markers'].markers if m.ns.endswith('/links')]
        assert len(links) == len(robot.collision.geometries)
        results = client.set_parameters(semantic_description='<robot><disable_collisions link1="a"/></robot>')
        assert not results[0].successful and 'lacks link1 or link2' in results[0].reason
