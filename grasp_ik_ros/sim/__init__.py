"""sim of grasp_ik_ros."""
