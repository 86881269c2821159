"""core of grasp_ik_ros."""
