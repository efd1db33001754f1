# Universal Robots UR5 (CB3), URDF from example-robot-data 6.0.0 (ur_description, BSD; see README.md).
# Limits URDF cannot hold. Units: rad, rad/s^2, rad/s^3, Hz.
urdf: ur5_robot.urdf
arm_joints: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]
tcp_frame: tool0               # the flange (z out of it); a gripper's TCP would be a frame of its own URDF
hand_eye: hand_eye.yaml        # a wrist camera, as an easy_handeye calibration file (an example mount)
gripper_joint: null            # the URDF has no gripper: the gripper is a driver of its own
home: [-0.034, -1.807, 2.191, -3.526, -1.536, 1.571]   # tool z along +x (forward), at (0.35, 0.1, 0.45) m
servo_rate: 125.0              # CB3 RTDE servoj rate (e-Series: 500)
# UR publishes no per-joint acceleration or jerk limits: these are chosen, well inside what the arm does
max_acceleration: [4.0, 4.0, 4.0, 8.0, 8.0, 8.0]
max_jerk: [40.0, 40.0, 40.0, 80.0, 80.0, 80.0]
