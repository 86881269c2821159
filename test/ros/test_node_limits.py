"""The node and descriptions over the stated limits (issue 24 item 3): refused in one line naming the limit.

A ``robot_description`` parameter over MAX_URDF_JOINTS stops the start with the reason; set at run time it is
refused and the robot kept (the node answers on); a hand description over MAX_FINGERS likewise; a shape Marker
of more than MAX_TRIANGLES triangles is refused before any array is made of its points.
"""

import pytest
from description_limits import chain_urdf, hand_yaml, over_limit_urdf
from geometry_msgs.msg import Point
from node_helpers import examples_and_queries, running_node, wait_exit
from visualization_msgs.msg import Marker

from grasp_ik_ros import messages
from grasp_ik_ros.core.shapes import MAX_TRIANGLES
from grasp_ik_ros.errors import InvalidShapeError
from grasp_ik_ros.robots.urdf.description import MAX_URDF_BYTES, MAX_URDF_JOINTS, MAX_URDF_LINKS
from grasp_ik_ros.robots.urdf.hand import MAX_FINGERS
from grasp_ik_ros.ros.client import NodeProcess

pytestmark = pytest.mark.ros

OVER = chain_urdf(MAX_URDF_JOINTS + 1)
LIMIT = f'{MAX_URDF_JOINTS + 1} <joint> elements, more than the {MAX_URDF_JOINTS} accepted (MAX_URDF_JOINTS'


@pytest.mark.parametrize('what', ['joints', 'links', 'bytes'])
def test_a_robot_description_over_a_limit_stops_the_start_with_the_reason(tmp_path, ros_env, what):
    """The XML text itself (joints), or a path to a URDF file (links, bytes: checked before it is read)."""
    hand = tmp_path / 'hand.yaml'
    hand.write_text(hand_yaml([f'l{MAX_URDF_JOINTS + 1}' if what == 'joints' else 'l3']))
    urdf = tmp_path / 'over.urdf'
    urdf.write_text(over_limit_urdf(what))
    description = OVER if what == 'joints' else str(urdf)
    proc = NodeProcess({'robot_description': description, 'hand_description': str(hand), 'examples': str(tmp_path)},
                       tmp_path, env=ros_env, name=f'over_{what}').start()
    code = wait_exit(proc, 60.0)
    proc.stop()
    assert code == 2, proc.log()[-3000:]
    lines = [line for line in proc.log().splitlines() if 'cannot start' in line]
    needle = {'joints': LIMIT, 'links': f'more than the {MAX_URDF_LINKS} accepted (MAX_URDF_LINKS',
              'bytes': f'more than the {MAX_URDF_BYTES} read (MAX_URDF_BYTES'}[what]
    assert len(lines) == 1 and needle in lines[0], proc.log()[-3000:]


def test_descriptions_over_the_limits_at_run_time_are_refused_and_the_robot_kept(tmp_path, ros_env):
    bag, queries, _ = examples_and_queries(tmp_path, queries=1)
    many = tmp_path / 'many_fingers.yaml'
    many.write_text(hand_yaml([f'l{i}' for i in range(1, MAX_FINGERS + 2)]))
    with running_node(tmp_path, {'examples': str(bag)}, name='limits', env=ros_env) as (proc, client):
        results = client.set_parameters(robot_description=OVER)  # the SCARA family's reader: no hand description
        assert results and not results[0].successful, proc.log()[-3000:]
        assert LIMIT in results[0].reason and 'the robot is kept' in results[0].reason, results[0].reason
        assert '\n' not in results[0].reason
        results = client.set_parameters(hand_description=str(many))
        assert results and not results[0].successful
        assert f'more than the {MAX_FINGERS} accepted (MAX_FINGERS' in results[0].reason, results[0].reason
        answer = client.solve_contacts(queries[0][1], timeout=60.0)
        assert answer['response'] is not None and answer['response'].success, proc.log()[-3000:]
        assert proc.alive()


def test_a_shape_marker_over_the_triangle_limit_is_refused_naming_the_limit():
    triangle = [Point(x=0.0, y=0.0, z=0.0), Point(x=0.1, y=0.0, z=0.0), Point(x=0.0, y=0.1, z=0.0)]
    msg = Marker(type=Marker.TRIANGLE_LIST, action=Marker.ADD, points=triangle * (MAX_TRIANGLES + 1))
    msg.header.frame_id = 'panda_link0'
    msg.scale.x = msg.scale.y = msg.scale.z = 1.0
    msg.pose.orientation.w = 1.0
    # as it arrives: rclpy hands a subscriber the points as a list of Point, as made here (a CDR round trip of
    # these 600 003 points cost 4.7 s and changed nothing the converter sees)
    with pytest.raises(InvalidShapeError) as info:
        messages.shape_from_marker(msg)
    message = str(info.value)
    assert f'{MAX_TRIANGLES + 1} triangles; at most {MAX_TRIANGLES} are accepted (MAX_TRIANGLES)' in message
    assert '\n' not in message
