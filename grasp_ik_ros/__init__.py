"""grasp_ik_ros: tree-based grasp inverse kinematics with redundancy resolution by imitation."""

__version__ = '0.1.0'
