"""The policy run-time stands apart: importing harvest_bt.policy imports neither torch nor LeRobot,
and loading and querying the shipped checkpoint imports no training, collection or evaluation code
(harvest_bt.learning), no driver and no leaf. Run in a fresh interpreter (this one has them all)."""

from __future__ import annotations

import json
import subprocess
import sys

SCRIPT = """
import json, sys
import harvest_bt.policy, harvest_bt.policy.action_frames, harvest_bt.policy.checkpoints
import harvest_bt.policy.features, harvest_bt.policy.lerobot
heavy_at_import = sorted(m for m in ("torch", "lerobot") if m in sys.modules)
import numpy as np
from harvest_bt.policy.lerobot import LeRobotPolicy
policy = LeRobotPolicy.from_checkpoint("shipped:hp-act")
chunk = policy.predict(np.zeros((480, 640, 3), np.uint8), np.r_[np.zeros(6), 1.0], np.r_[np.zeros(6), 1.0, 0.9])
print(json.dumps({"heavy_at_import": heavy_at_import, "shape": list(chunk.shape),
                  "modules": sorted(m for m in sys.modules if m.startswith("harvest_bt"))}))
"""


def test_the_policy_run_time_imports_no_learning_driver_or_leaf_code():
    out = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, check=True)
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["heavy_at_import"] == []
    assert result["shape"] == [100, 7]
    outside = [m for m in result["modules"]
               if m.startswith(("harvest_bt.learning", "harvest_bt.drivers", "harvest_bt.behaviours"))]
    assert outside == [], outside
    assert "harvest_bt.policy.lerobot" in result["modules"]
