# The package's planar SCARA with its 3-finger gripper (urdf/scara_gripper.urdf). Its fingers press
# along their prismatic axes (x of the tip links). partial_ik: closed_form names the planar robot's
# own closed-form partial IK; grasp_ik_ros.robots.urdf.robot.UrdfRobot serves it numerically.
base_frame: base_link
fingers:
  - {name: finger_1, tip_link: finger_1_tip, pad_normal: [1, 0, 0]}
  - {name: finger_2, tip_link: finger_2_tip, pad_normal: [1, 0, 0]}
  - {name: finger_3, tip_link: finger_3_tip, pad_normal: [1, 0, 0]}
friction: 0.5
hierarchy: [abduction, finger_2_slide, finger_3_slide, finger_1_slide, wrist, elbow, shoulder]
posture_joints: [elbow]
partial_ik: closed_form
