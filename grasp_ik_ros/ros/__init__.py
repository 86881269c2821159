"""The ROS 2 layer: the ``grasp_ik_node`` node, its parameters, message conversions, markers and clients."""
