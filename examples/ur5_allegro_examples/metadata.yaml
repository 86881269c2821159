rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 99000000000
  files:
  - duration:
      nanoseconds: 99000000000
    message_count: 500
    path: ur5_allegro_examples.mcap
    starting_time:
      nanoseconds_since_epoch: 1000000000
  message_count: 500
  relative_file_paths:
  - ur5_allegro_examples.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1000000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 100
    topic_metadata:
      name: /grasp_examples/contacts
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/PoseArray
      type_description_hash: 
        RIHS01_af0cc36d190e104d546d168d6b39df04fa4b4ccecf59cb4c9ed328d3d5004aa0
  - message_count: 0
    topic_metadata:
      name: /grasp_examples/contour
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/PolygonStamped
      type_description_hash: 
        RIHS01_b7cf07932f1523d4b4088075945c1a0141f7cd21da87cc940fc61652e9138b46
  - message_count: 100
    topic_metadata:
      name: /grasp_examples/joint_states
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 100
    topic_metadata:
      name: /grasp_examples/assignment
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Int32MultiArray
      type_description_hash: 
        RIHS01_84a7346323525d1b4dfca899df3820f245e54009dac5a6b69217d14fdefd1701
  - message_count: 100
    topic_metadata:
      name: /grasp_examples/info
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/String
      type_description_hash: 
        RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18
  - message_count: 100
    topic_metadata:
      name: /grasp_examples/shape
      offered_qos_profiles: []
      serialization_format: cdr
      type: visualization_msgs/msg/Marker
      type_description_hash: 
        RIHS01_45b13ccf791f225962bf74e746f9644518855d783a6f42ba0cc14fde2b4f3ce0
  version: 9
