"""Robots: implementations of :class:`grasp_ik_ros.core.robot.Robot`, one sub-package each."""
