# The Franka Panda with its hand (example-robot-data: panda_description/urdf/panda.urdf).
# A parallel gripper: two pads that face each other; panda_finger_joint2 mimics panda_finger_joint1.
base_frame: panda_link0
fingers:
  - name: left
    tip_link: panda_leftfinger
    contact_offset: [0, 0, 0.04525]  # the middle of the rubber pad's inner face
    pad_normal: [0, -1, 0]           # the left finger closes along -y of its frame
  - name: right
    tip_link: panda_rightfinger
    contact_offset: [0, 0, 0.04525]
    pad_normal: [0, 1, 0]
friction: 0.5
# The posture class of the 7-DOF arm is its redundancy side: the sign of panda_joint3 (the elbow's
# swivel, range [-2.90, 2.90], middle 0). The arm has no elbow-like joint for the default rule.
posture_joints: [panda_joint3]
# the "ready" posture, fingers half open
home: {panda_joint1: 0.0, panda_joint2: -0.785, panda_joint3: 0.0, panda_joint4: -2.356, panda_joint5: 0.0,
       panda_joint6: 1.571, panda_joint7: 0.785, panda_finger_joint1: 0.02}
