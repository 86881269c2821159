"""Spatial robots from their URDF: kinematics, hand descriptions, mounting, and a numeric partial IK.

* :mod:`~grasp_ik_ros.robots.urdf.description` -- a URDF read into plain values (no meshes).
* :mod:`~grasp_ik_ros.robots.urdf.kinematics` -- batched FK and Jacobians of the contact points.
* :mod:`~grasp_ik_ros.robots.urdf.hand` -- the hand description (YAML): fingers, pads, hierarchy, home.
* :mod:`~grasp_ik_ros.robots.urdf.mount` -- one URDF from an arm and a hand.
* :mod:`~grasp_ik_ros.robots.urdf.robot` -- :class:`~grasp_ik_ros.robots.urdf.robot.UrdfRobot`, the robot interface.
* :mod:`~grasp_ik_ros.robots.urdf.completion` -- batched Levenberg-Marquardt completions.
* :mod:`~grasp_ik_ros.robots.urdf.pruning` -- the cheap tests of the finger assignments.
* :mod:`~grasp_ik_ros.robots.urdf.placement` -- starts that carry the hand to the contacts.
* :mod:`~grasp_ik_ros.robots.urdf.partial_ik` -- the levels of the IK tree, numerically.
* :mod:`~grasp_ik_ros.robots.urdf.scan` -- the scan of a level whose joint varies.
* :mod:`~grasp_ik_ros.robots.urdf.examples` -- the test robots (Panda, UR5 + Allegro, the SCARA).
* :mod:`~grasp_ik_ros.robots.urdf.collision` -- the links' collision geometry and the check (python-fcl).
* :mod:`~grasp_ik_ros.robots.urdf.packages` -- ``package://`` and ``file://`` URIs resolved the ROS way.
* :mod:`~grasp_ik_ros.robots.urdf.srdf` -- an SRDF's ``<disable_collisions>`` pairs.
* :mod:`~grasp_ik_ros.robots.urdf.obstacles` -- obstacles carried by a contact set.
"""
