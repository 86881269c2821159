"""evaluation of grasp_ik_ros."""
