"""bench of grasp_ik_ros."""
