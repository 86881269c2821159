# An Allegro right hand on a UR5 (example-robot-data's ur5_joint_limited_robot.urdf and
# allegro_right_hand.urdf joined at tool0 by grasp_ik_ros.robots.urdf.mount.mount_hand): 22 joints.
base_frame: world
fingers:  # fingertip spheres (radius 0.012 m) touch on the flexion side (+x of the tip links)
  - {name: index, tip_link: link_3.0_tip, contact_offset: [0.012, 0, 0], pad_normal: [1, 0, 0]}
  - {name: middle, tip_link: link_7.0_tip, contact_offset: [0.012, 0, 0], pad_normal: [1, 0, 0]}
  - {name: ring, tip_link: link_11.0_tip, contact_offset: [0.012, 0, 0], pad_normal: [1, 0, 0]}
  - {name: thumb, tip_link: link_15.0_tip, contact_offset: [0.012, 0, 0], pad_normal: [1, 0, 0]}
friction: 0.5
home: {shoulder_pan_joint: 0.0, shoulder_lift_joint: -1.571, elbow_joint: 1.571, wrist_1_joint: -1.571,
       wrist_2_joint: -1.571, wrist_3_joint: 0.0,
       joint_0.0: 0.0, joint_1.0: 0.6, joint_2.0: 0.6, joint_3.0: 0.6,
       joint_4.0: 0.0, joint_5.0: 0.6, joint_6.0: 0.6, joint_7.0: 0.6,
       joint_8.0: 0.0, joint_9.0: 0.6, joint_10.0: 0.6, joint_11.0: 0.6,
       joint_12.0: 1.0, joint_13.0: 0.5, joint_14.0: 0.6, joint_15.0: 0.6}
posture_joints: [shoulder_lift_joint, elbow_joint, wrist_2_joint]
