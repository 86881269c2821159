"""A 3-D examples bag's held-out contact sets replayed into a node running the Panda (issue 13).

The node starts on the Panda's URDF and hand description with no ``examples`` parameter, so it
loads the shipped Panda bag (examples/panda_examples, picked by joint names). Held-out contact sets
of the 3-D demonstrator are written to a rosbag2 bag (3-D PoseArrays in ``panda_link0``, the
outward normal as each pose's x axis, and each object's shape as a Marker TRIANGLE_LIST with the same
stamp, logged 0.1 s before its contacts) and replayed in time order into the node in ``auto_solve``
mode, each object once the node has answered the one before (so auto_solve has nothing to drop,
however slow the machine); every answer must be FK-valid and equal what GraspSolver gives in-process on the same input
(the contacts through the PoseArray, the shape paired).
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from geometry_msgs.msg import PoseArray
from rclpy.serialization import deserialize_message
from rosbags.rosbag2 import Reader, Writer
from rosbags.typesys import Stores, get_typestore
from visualization_msgs.msg import Marker

from grasp_ik_ros import messages as ros_convert
from grasp_ik_ros.bags.solver import load_solver
from grasp_ik_ros.bags.topics import ROSBAGS
from grasp_ik_ros.core.contacts import CONTOUR_CONTACT_TOLERANCE
from grasp_ik_ros.robots.urdf.examples import example_files, example_robot
from grasp_ik_ros.ros.client import GraspIKClient, NodeProcess
from grasp_ik_ros.sim.demonstrator3d import Demonstrator3D

pytestmark = pytest.mark.ros

TS = get_typestore(Stores.ROS2_JAZZY)
NS = 10**9
CONTACTS = '/contact_points'
SHAPE = '/grasp_ik_node/shape'
SPACING_NS = 500_000_000
SHAPE_LEAD_NS = 100_000_000  # a shape is logged this long before its contact set (same header stamp)
ROBOT = example_robot('panda')
#: A generous bound (s) of the wait for each answer: a loaded machine takes longer, never a different path.
ANSWER_TIMEOUT = 60.0


def solved_stamps(client) -> set[str]:
    """The stamps of the contact sets whose ``solve`` event the client has."""
    return {s['stamp'] for s in client.statuses if s.get('event') == 'solve'}


def write_replay_bag(path, queries, start_ns=100 * NS):
    stamps = []
    with Writer(path, version=9) as writer:
        conn = writer.add_connection(CONTACTS, 'geometry_msgs/msg/PoseArray', typestore=TS)
        shapes = writer.add_connection(SHAPE, ros_convert.MARKER, typestore=TS)
        for i, q in enumerate(queries):
            ns = start_ns + i * SPACING_NS
            stamp = ros_convert.make_stamp(ns, ROSBAGS)
            marker = ros_convert.marker_from_shape(q.contacts.shape, stamp, ROSBAGS)
            writer.write(shapes, ns - SHAPE_LEAD_NS, TS.serialize_cdr(marker, ros_convert.MARKER))
            msg = ros_convert.contacts_to_pose_array(q.contacts, stamp, ROSBAGS)
            writer.write(conn, ns, TS.serialize_cdr(msg, 'geometry_msgs/msg/PoseArray'))
            stamps.append(ns)
    return stamps


def test_a_3d_bag_replayed_into_a_panda_node_is_answered_like_the_in_process_solver(tmp_path):
    urdf, hand = example_files('panda')
    queries = Demonstrator3D(ROBOT, seed=0).held_out_queries(5, seed=7)
    bag = tmp_path / 'held_out_3d'
    stamps = write_replay_bag(bag, queries)
    solver, report = load_solver(robot=ROBOT)
    assert len(report.examples) == 50
    params = {'robot_description': str(urdf), 'hand_description': str(hand), 'auto_solve': True,
              'coherence_tolerance': 0.0}  # the answers are compared with fresh in-process solves
    proc = NodeProcess(params, tmp_path, name='panda_replay').start()
    client = GraspIKClient(client_name='test_node_replay3d_client')
    try:
        assert client.wait_ready(60.0, process=proc), proc.log()[-4000:]
        with Reader(bag) as reader:
            last_wall = last_log = None
            pending = None  # the stamp of the contact set last sent, until the node has answered it
            for conn, log_ns, raw in reader.messages():
                if pending is not None:
                    # the next object only once the node has answered this one: a solve longer than the recorded
                    # gap (a loaded machine) would otherwise have auto_solve drop the set as superseded
                    assert client.spin_until(lambda p=pending: p in solved_stamps(client), ANSWER_TIMEOUT), \
                        proc.log()[-3000:]
                    pending = None
                if last_wall is not None:
                    delay = (log_ns - last_log) / NS - (time.monotonic() - last_wall)
                    if delay > 0:
                        client.spin_for(delay)
                if conn.topic == SHAPE:
                    client.pub_shape.publish(deserialize_message(bytes(raw), Marker))
                else:
                    msg = deserialize_message(bytes(raw), PoseArray)
                    client.pub_contacts.publish(msg)
                    pending = ros_convert.format_stamp(msg.header.stamp)
                last_wall, last_log = time.monotonic(), log_ns
        keys = {f'{k // NS}.{k % NS:09d}' for k in stamps}
        assert client.spin_until(lambda: keys <= solved_stamps(client), ANSWER_TIMEOUT), proc.log()[-3000:]
        assert 'auto_solve: dropped' not in proc.log(), proc.log()[-3000:]  # one set at a time: none superseded
        client.spin_for(0.3)
        solutions = {ros_convert.stamp_key(m.header.stamp): m for m in client.solutions}
        events = {s['stamp']: s for s in client.statuses if s.get('event') == 'solve'}
        solved = paired = 0
        for q, ns in zip(queries, stamps):
            msg = ros_convert.contacts_to_pose_array(q.contacts, ros_convert.make_stamp(ns))
            seen = ros_convert.pose_array_to_contacts(msg, ROBOT.base_frame, ROBOT.n_fingers, spatial=True)
            # the node pairs the shape sent 0.1 s ahead; on a loaded machine it may come after its contacts
            # (two subscriptions), and the node then solves the contacts alone, as its message says
            if 'triangles' in events[f'{ns // NS}.{ns % NS:09d}']['message']:
                paired += 1
                marker = ros_convert.marker_from_shape(q.contacts.shape, ros_convert.make_stamp(ns))
                seen = seen.with_shape(ros_convert.shape_from_marker(marker), CONTOUR_CONTACT_TOLERANCE)
            want = solver.solve(seen)
            if not want.success:
                assert ns not in solutions
                continue
            solved += 1
            js = solutions[ns]
            assert list(js.name) == list(ROBOT.joint_names)
            got = np.array(js.position)
            assert np.allclose(got, want.positions, atol=1e-9)
            assert ROBOT.violations(got, seen, want.assignment, ROBOT.friction, tol=1e-6) == []
        assert solved >= 4 and paired >= 3, (solved, paired)
        assert 'panda_examples' in proc.log() and 'cold start' not in proc.log(), proc.log()[-3000:]
    finally:
        client.close()
        proc.stop()
