"""robots of grasp_ik_ros."""
