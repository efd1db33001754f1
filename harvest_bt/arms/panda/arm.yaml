# Franka Emika Panda, URDF from example-robot-data 6.0.0 (franka_description, Apache-2.0; see README.md).
# Limits URDF cannot hold. Units: rad, rad/s^2, rad/s^3, Hz.
urdf: panda.urdf
arm_joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7]
tcp_frame: panda_hand_tcp      # between the fingertips, 10.3 cm past the hand
hand_eye:                      # a wrist camera, T_EC as numbers (an example mount, not a calibration)
  translation: [-0.05, 0.0, -0.10]   # 5 cm above the TCP's axis (x_E is down at home), on the hand
  rpy: [0.0, 0.0, -1.5707963267948966]  # image upright when the TCP points forward
gripper_joint: panda_finger_joint1   # panda_finger_joint2 mimics it
gripper_max_opening: 0.04      # finger travel at g = 1 (m); the gap is twice this
home: [0.408, -0.979, -0.399, -2.454, -1.571, 2.975, -1.118]   # TCP z along +x (forward), at (0.4, 0, 0.7) m
servo_rate: 1000.0             # libfranka's control rate
# Franka's published joint limits (Panda datasheet)
max_acceleration: [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]
max_jerk: [7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0]
