"""bags of grasp_ik_ros."""
