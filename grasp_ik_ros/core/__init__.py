"""The ROS-free core: contact sets, features, the example database, the IK tree, the search and the solver.

It imports neither rclpy nor any ``*_msgs`` package and knows robots only through
:mod:`grasp_ik_ros.core.robot` (the robot interface). See docs/DESIGN.md.
"""
