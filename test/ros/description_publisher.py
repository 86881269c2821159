"""A robot_state_publisher stand-in: publishes a URDF file on /robot_description (std_msgs/String, latched).

``python description_publisher.py URDF`` publishes the file's text once and spins until it is
stopped (SIGINT or SIGTERM), as robot_state_publisher keeps its latched message available.
"""

import signal
import sys
from pathlib import Path

import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String


def main() -> int:
    """Publish and spin."""
    rclpy.init()
    node = rclpy.create_node('description_publisher')
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    pub = node.create_publisher(String, '/robot_description', qos)
    pub.publish(String(data=Path(sys.argv[1]).read_text()))
    print('published', flush=True)
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(True))
    try:
        while not stop:
            rclpy.spin_once(node, timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
