"""ros of grasp_ik_ros."""
