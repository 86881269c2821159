"""Placeholder of the rclpy node ``grasp_ik_node`` (the node engineer replaces this module).

``--help`` is answered before rclpy is initialised; every ROS argument (``--ros-args ... [--]``)
is passed on to rclpy untouched.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

NODE_NAME = 'grasp_ik_node'


def split_ros_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """Separate the node's own arguments from the ROS ones.

    Args:
        argv: command-line arguments without the program name.

    Returns:
        ``(own, ros)``: the arguments outside and inside ``--ros-args ... [--]`` blocks (``ros``
        keeps the ``--ros-args`` markers, ready for ``rclpy.init(args=...)``).
    """
    own: list[str] = []
    ros: list[str] = []
    inside = False
    for arg in argv:
        if arg == '--ros-args':
            inside = True
            ros.append(arg)
        elif inside and arg == '--':
            inside = False
            ros.append(arg)
        elif inside:
            ros.append(arg)
        else:
            own.append(arg)
    return own, ros


def build_parser() -> argparse.ArgumentParser:
    """Build the parser of the node's non-ROS arguments.

    Returns:
        The parser.
    """
    return argparse.ArgumentParser(
        prog=NODE_NAME,
        description='Grasp IK node. ROS arguments follow --ros-args, e.g. '
        '--ros-args --params-file config/grasp_ik.yaml -p name:=value.',
    )


def main(args: Sequence[str] | None = None) -> int:
    """Run the node until it is interrupted.

    Args:
        args: command-line arguments without the program name; None reads ``sys.argv[1:]``.

    Returns:
        The exit status.
    """
    argv = list(sys.argv[1:] if args is None else args)
    own, ros = split_ros_args(argv)
    build_parser().parse_args(own)

    import rclpy
    from rclpy.executors import ExternalShutdownException

    rclpy.init(args=[NODE_NAME, *ros])
    node = None
    try:
        node = rclpy.create_node(NODE_NAME)
        node.get_logger().info('grasp_ik_node placeholder: no services yet')
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
