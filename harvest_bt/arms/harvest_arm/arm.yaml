# Limits of harvest_arm that URDF cannot hold. Units: rad, rad/s, rad/s^2, rad/s^3.
urdf: harvest_arm.urdf
arm_joints: [joint1, joint2, joint3, joint4, joint5, joint6]
gripper_joint: finger_left_joint
gripper_max_opening: 0.045     # finger_left_joint travel at g = 1 (m); the gap is twice this
max_acceleration: [6.0, 6.0, 8.0, 10.0, 10.0, 10.0]
max_jerk: [60.0, 60.0, 80.0, 100.0, 100.0, 100.0]
