description: "MuJoCo simulated canopy: the harvest arm with a wrist RGB-D camera (D405-like, 640x480), an artificial citrus tree with sprung leaves and magnet-held oranges, a bin; the shipped learned detector (Mask R-CNN with the harvest-point keypoint, --detector ground_truth: the sim's own masks and harvest points, degraded); the shipped HarvestPoint-ACT checkpoint as the policy (--policy demonstrator: the scripted demonstrator)."
backend: harvest_bt.drivers.sim.profile:build
params: {}                  # the paper's k = 50, 12 Hz, 10 s attempt budget (trees/params.yaml)
config:
  layout: moderate          # a preset (sparse, moderate, dense, clustered); omit it to generate one from --seed
  timestep: 0.0020833333333333333   # 1/480 s: 4 physics steps per servo period
  servo_rate: 120.0         # Hz, Ruckig-smoothed joint setpoints
  camera: {width: 640, height: 480, fx: 386.0, fy: 386.0, cx: 320.0, cy: 240.0, near: 0.07, far: 1.5,
           depth_noise: 0.001, edge_holes: 2}
  detector: {type: learned, checkpoint: "shipped:hp-detector"}  # harvest_bt/models/hp-detector (MODEL_CARD.md); or
                            # {type: ground_truth}: the renderer's masks and harvest points, 1 px noise, 5 % dropout
  lost_frame_rate: 0.0
  policy: {type: act, checkpoint: "shipped:hp-act"}   # harvest_bt/models/hp-act (MODEL_CARD.md); or {type: demonstrator}
  demonstrator: {speed: 0.08, noise: 0.0, rot_speed: 0.2, turn_zone: 0.08, part_at: 0.04}  # the scripted demonstrator's options
                            # (collect, --policy demonstrator): it turns the hand slowly on the way in, never within 8 cm of the grasp;
                            # it comes in nearly closed and opens 4 cm before the harvest point, parting the leaves
