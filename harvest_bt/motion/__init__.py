"""Motion: Pinocchio kinematics and IK, Ruckig smoothing, ACT-chunk execution (DESIGN §3, §6)."""
