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
    # '' = the shipped bag of the robot (default_examples, panda_examples, ur5_allegro_examples).
    # A change is used by the next ~/reload_examples.
    examples: ''
    # Teaching bags (read-only; created when missing, must be writable): loaded with the examples;
    # ~/record_example saves each example to disk before it answers. '' = recorded examples are not saved.
    teach_folder: ''
    # The robot: a URDF file path or the URDF XML itself. '' = the shipped URDF (or the topic below).
    # A change loads the new robot and its examples; an invalid one is refused, the robot kept.
    robot_description: ''
    # The hand description (YAML): which links touch the object (README, "Your robot").
    # '' = the robot is of the planar SCARA family (closed-form partial IK).
    hand_description: ''
    # Read-only: take the URDF from this topic (std_msgs/String, transient local), e.g.
    # /robot_description from robot_state_publisher; the node waits up to 10 s for it at start.
    robot_description_topic: ''
    # The semantic description (SRDF path or XML): its <disable_collisions> link pairs are not checked.
    semantic_description: ''
    # Folders holding the packages of the URDF's package:// meshes, separated by ':' (before AMENT_PREFIX_PATH).
    package_dirs: ''
    # --- search (the solver's parameters)
    search_mode: imitate         # imitate (default) | heuristic | hybrid (the paper's) | full
    resolution: 20               # R, values per discretized joint range, 2..1000
    examples_count: 5            # T, nearest examples, 1..(examples loaded)
    alpha: 0.5                   # d_T weight of the feature distance (eq. 11), 0..1
    joint_weight: 1.0            # weight of the joint term of a leaf's cost, 0..1000
    decay: 0.5                   # weight ratio of successive joints of the hierarchy, (0, 1]
    friction: 0.5                # friction coefficient mu, 0..10
    k_best: 1                    # solutions computed, best first (the node publishes the best), 1..100
    posture_weight: 1.0          # imitate: weight of the learnt posture and assignment preferences, 0..1000
    refine: 0                    # imitate: 1 refines the cheapest leaves continuously on the cost, 0 grid leaves
    # --- coherence (a stream of contact sets): a set within coherence_tolerance (m, every point; normals
    # within 5 degrees) of the last one solved keeps the last assignment and posture unless another is
    # cheaper by coherence_margin (cost); 0 = off, every solve fresh
    coherence_tolerance: 0.005   # m, 0..1
    coherence_margin: 0.05       # cost, 0..1000
    # --- tolerances
    fingertip_tolerance: 1.0e-06  # m, largest fingertip-to-contact error of an answer (FK check), (0, 0.01]
    z_tolerance: 0.001           # m, largest |z| of a contact, normal or contour vertex, 0..0.1
    # s: a contact set gets the contour of its own stamp; when this is positive, one without gets the
    # latest contour received if the stamps differ by at most this; 0 = equal stamps only (safe default)
    contour_max_age: 0.0
    teach_tolerance: 0.005       # m, largest fingertip-to-contact distance of a recorded example, 0..0.1
    joint_state_max_age: 1.0     # s, ~/record_example needs a joint state at most this old; 0 = any age
    # --- pipeline
    auto_solve: false            # solve every incoming contact set (drops to the latest when busy)
    # --- topics (read-only; remapping with -r works too)
    contacts_topic: contact_points
    contour_topic: object_contour
    shape_topic: '~/shape'
    obstacles_topic: '~/obstacles'  # Read-only: obstacles (MarkerArray, latched) in the base frame
    joint_states_topic: joint_states
    solution_topic: '~/joint_solution'
    assignment_topic: '~/assignment'
    markers_topic: '~/markers'
    status_topic: '~/status'
    # --- input QoS (read-only), rclpy's standard overrides, e.g. to hear best-effort publishers:
    # qos_overrides:
    #   /contact_points:
    #     subscription:
    #       reliability: best_effort
