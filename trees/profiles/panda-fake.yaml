description: "A Franka Panda (harvest_bt/arms/panda, 7 joints) behind a fake arm adapter at its 1 kHz servo rate, with a scripted scene of four oranges seen by its wrist camera (FK x hand-eye) and a servo policy: the harvest tree's motion through Pinocchio IK (redundant) and Ruckig on the Panda's URDF. For a real Panda: adapter {type: your.module:Class}, camera {type: realsense}, detector {type: learned}."
backend: harvest_bt.drivers.arm_profile:build
params:
  k: 10
config:
  arm: panda
  adapter: {type: fake}
  gripper: {type: fake, grasp_radius: 0.02}
  camera: {type: scene, width: 320, height: 240, f: 215.0}
  detector: {type: ground_truth, confidence: 0.9}
  policy: {type: servo, chunk_size: 100, step: 0.01}
  motion: {workspace: [[-0.9, -0.9, 0.05], [0.9, 0.9, 1.2]]}
  bin_position: [0.0, -0.45, 0.7]
  scene:
    bin_centre: [0.0, -0.45, 0.50]
    fruits:
      - {id: 1, centre: [0.68, 0.10, 0.74]}
      - {id: 2, centre: [0.70, -0.10, 0.66]}
      - {id: 3, centre: [0.66, 0.00, 0.84]}
      - {id: 4, centre: [0.72, 0.18, 0.62]}
