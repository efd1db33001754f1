# Parameters of HarvestPoint-ACT shared by every shipped tree (docs/design.md §4). Set once here; trees
# reference them as $name, and a Subtree call (or `harvest-bt run --set name=value`) overrides them.
# The method's parameters equal the code's defaults (harvest_bt/method/params.py); a test keeps them so.
params:
  # Perception, eq. (4)-(7)
  c_min: 0.5            # detection confidence floor
  tau_z: 0.015          # depth consistency threshold of eq. (5), m
  W: 21                 # search window side of eq. (5), px
  lambda_d: 1.0         # EDT weight of eq. (5), per px
  lambda_z: 200.0       # depth weight of eq. (5), per m
  delta: 0.01           # occluder depth margin of eq. (7), m
  r: 3                  # boundary dilation of eq. (7), px
  # Scheduling, eq. (8)
  w_o: 1.0
  w_d: 0.5
  standoff: 0.10        # pre-grasp standoff, m
  workspace_diameter: 1.6
  max_failures: 2       # failed attempts after which a fruit is no longer scheduled
  # Persistence, eq. (10) and Section III-F
  tau_iou: 0.3
  tau_p: 0.03           # m
  alpha: 0.5
  gamma: 0.8
  T_max: 5              # misses tolerated before abort, cycles
  # Policy execution (paper: H = 100, k = 50 at 12 Hz) and budgets
  control_rate: 12.0    # f: control and observation rate, Hz (one action per period; the drivers and the policy run at it)
  k: 50                 # actions executed per policy query
  attempt_budget: 10.0  # policy phase of one attempt, s (run clock)
  max_attempts: 30      # attempts per episode
  max_duration: 900.0   # episode budget, s (run clock)
  retract_distance: 0.40  # pull-back along the tool axis (stops at the home pose's distance from the base), m
  backoff_distance: 0.08  # back-off before a rescan, m
  reacquire_radius: 0.05  # distance within which a rescan finds the held target again, m
  # Faults
  lost_frames: 5        # frames lost in a row before a capture fails (the camera is gone; one retry per tick)
