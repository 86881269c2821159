"""cli of grasp_ik_ros."""
