# Parameters of grasp_ik_node (ROS 2 params-file format). Every parameter is declared with a
# descriptor (description, range); `ros2 param describe /grasp_ik_node <name>` shows it.
#   ros2 run grasp_ik_ros grasp_ik_node --ros-args --params-file $(ros2 pkg prefix --share grasp_ik_ros)/config/grasp_ik.yaml
# Doubles must be written with a decimal point (1.0, not 1): ROS parameters are typed.
# "read-only" parameters are fixed at start-up; the others can be changed at run time
# (`ros2 param set`), take effect on the next solve, and invalid values are refused with the reason.
grasp_ik_node:
  ros__parameters:
    # --- data
    # Example bag(s): a rosbag2 bag directory, a .mcap/.db3 file or a folder of bags.
    # '' = the shipped examples/default_examples. A change is used by the next ~/reload_examples.
    examples: ''
    # Teaching bags (read-only): loaded with the examples; ~/record_example writes one new bag per
    # session here, closed when the node shuts down. '' = recorded examples are not saved.
    teach_folder: ''
    # The robot (read-only): a URDF file path or the URDF XML itself. '' = the shipped URDF.
    robot_description: ''
    # --- search (the solver's parameters)
    search_mode: imitate         # imitate (default) | heuristic | hybrid (the paper's) | full
    resolution: 20               # R, values per discretized joint range, 2..1000
    examples_count: 5            # T, nearest examples, 1..(examples loaded)
    alpha: 0.5                   # d_T weight of the feature distance (eq. 11), 0..1
    joint_weight: 1.0            # weight of the joint term of a leaf's cost, 0..1000
    decay: 0.5                   # weight ratio of successive joints of the hierarchy, (0, 1]
    friction: 0.5                # friction coefficient mu, 0..10
    k_best: 1                    # solutions computed, best first (the node publishes the best), 1..100
    posture_weight: 1.0          # imitate: cost of a posture other than the examples' consensus, 0..1000
    # --- tolerances
    fingertip_tolerance: 1.0e-06  # m, largest fingertip-to-contact error of an answer (FK check), (0, 0.01]
    z_tolerance: 0.001           # m, largest |z| of a contact, normal or contour vertex, 0..0.1
    # s: a contact set without a contour of its own stamp gets the latest contour received if the
    # stamps differ by at most this; 0 = no limit (always the latest); 1.0e-09 = equal stamps only
    contour_max_age: 0.0
    teach_tolerance: 0.005       # m, largest fingertip-to-contact distance of a recorded example, 0..0.1
    # --- pipeline
    auto_solve: false            # solve every incoming contact set (drops to the latest when busy)
    # --- topics (read-only; remapping with -r works too)
    contacts_topic: contact_points
    contour_topic: object_contour
    joint_states_topic: joint_states
    solution_topic: '~/joint_solution'
    assignment_topic: '~/assignment'
    markers_topic: '~/markers'
    status_topic: '~/status'
