# easy_handeye's calibration format (eye on hand): the camera's optical frame in robot_effector_frame.
# An example mount, not a calibration: a D405 5 cm above the flange's axis and 2 cm behind it, image
# upright when the tool points forward (optical x = -y_tool0, y = x_tool0, z = z_tool0).
eye_on_hand: true
robot_effector_frame: tool0
tracking_base_frame: camera_color_optical_frame
transformation: {x: -0.05, y: 0.0, z: -0.02, qx: 0.0, qy: 0.0, qz: -0.7071067811865476, qw: 0.7071067811865476}
