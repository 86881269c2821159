"""robots scara of grasp_ik_ros."""
