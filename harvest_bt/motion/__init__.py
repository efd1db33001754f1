"""Motion: Pinocchio kinematics and IK, Ruckig smoothing, ACT-chunk execution (docs/design.md §3, §6)."""
