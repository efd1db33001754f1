description: "A UR5 (harvest_bt/arms/ur5) behind a fake arm adapter at its 125 Hz servo rate, with a scripted scene of four oranges seen by its wrist camera (FK x hand-eye) and a servo policy: the harvest tree's motion through Pinocchio IK and Ruckig on the UR5's URDF. For a real UR5: adapter {type: your.module:Class}, camera {type: realsense}, detector {type: learned}."
backend: harvest_bt.drivers.arm_profile:build
params:
  k: 10                 # shorter chunks so persistence acts within the attempt budget (as the mock profile)
config:
  arm: ur5
  adapter: {type: fake}           # servo_rate from arm.yaml; a setpoint past any limit is a protective stop
  gripper: {type: fake, grasp_radius: 0.02}
  camera: {type: scene, width: 320, height: 240, f: 215.0}
  detector: {type: ground_truth, confidence: 0.9}
  policy: {type: servo, chunk_size: 100, step: 0.01}
  motion: {workspace: [[-0.9, -0.9, 0.05], [0.9, 0.9, 1.0]]}
  bin_position: [0.0, -0.45, 0.5]
  scene:
    bin_centre: [0.0, -0.45, 0.30]
    fruits:
      - {id: 1, centre: [0.66, 0.18, 0.48]}
      - {id: 2, centre: [0.68, -0.02, 0.40]}
      - {id: 3, centre: [0.64, 0.08, 0.58]}
      - {id: 4, centre: [0.70, 0.26, 0.38]}
