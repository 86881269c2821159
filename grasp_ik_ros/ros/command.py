"""The ``grasp_ik_node`` executable: its own arguments are parsed before ROS is imported.

``grasp_ik_node --help`` therefore works where rclpy is not installed (a plain ``pip install``);
everything inside ``--ros-args ... [--]`` is passed on to rclpy untouched, and the node itself
runs in :func:`grasp_ik_ros.ros.node.main`.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

#: The node's name: its executable's, its default node name, the key of its parameters file.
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
    """The parser of the node's non-ROS arguments."""
    return argparse.ArgumentParser(
        prog=NODE_NAME,
        description='Grasp IK node: subscribes to contact_points (geometry_msgs/PoseArray), answers '
        '~/solve (std_srvs/Trigger) with the tree solver, publishes ~/joint_solution, ~/assignment, '
        '~/markers and ~/status. ROS arguments follow --ros-args, e.g. '
        '--ros-args --params-file config/grasp_ik.yaml -p auto_solve:=true. See docs/node.md.',
    )


def main(args: Sequence[str] | None = None) -> int:
    """Answer ``--help`` (and refuse unknown options) without ROS, then run the node.

    Args:
        args: command-line arguments without the program name; None reads ``sys.argv[1:]``.

    Returns:
        The node's exit status (see :func:`grasp_ik_ros.ros.node.main`).
    """
    argv = list(sys.argv[1:] if args is None else args)
    build_parser().parse_args(split_ros_args(argv)[0])
    from grasp_ik_ros.ros.node import main as run_node  # rclpy is imported here, after --help

    return run_node(argv)


if __name__ == '__main__':
    sys.exit(main())
