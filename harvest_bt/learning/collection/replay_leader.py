"""A leader arm that replays recorded joint positions: a LeRobot ``Teleoperator`` for testing
teleoperated collection without hardware (``collect --teleop harvest_bt_replay --teleop-config path=FILE``).

The recording is what a leader arm of the follower's design reads, one entry per control period,
one list per attempt::

    {"unit": "deg", "episodes": [[{"joint1.pos": 12.5, ..., "gripper.pos": 100.0}, ...], ...]}

:meth:`ReplayLeader.reset` starts the next recorded attempt (the teleop policy calls it when an
attempt begins); past a recording's end the last reading is held (the operator keeps still).
:func:`leader_recording` writes one from joint sequences, e.g. the follower's commanded joints
during scripted demonstrations.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from lerobot.teleoperators.config import TeleoperatorConfig
from lerobot.teleoperators.teleoperator import Teleoperator


@TeleoperatorConfig.register_subclass("harvest_bt_replay")
@dataclass
class ReplayLeaderConfig(TeleoperatorConfig):
    """``path``: the recording (JSON, module doc)."""

    path: str = ""


class ReplayLeader(Teleoperator):
    """Replays a recording made by :func:`leader_recording`, attempt by attempt."""

    config_class = ReplayLeaderConfig
    name = "harvest_bt_replay"

    def __init__(self, config: ReplayLeaderConfig) -> None:
        super().__init__(config)
        self.config = config
        self._episodes: list[list[dict[str, float]]] | None = None
        self._episode = -1
        self._step = 0

    @property
    def action_features(self) -> dict:
        first = self._episodes[0][0] if self._episodes else {}
        return {key: float for key in first}

    @property
    def feedback_features(self) -> dict:
        return {}

    @property
    def is_connected(self) -> bool:
        return self._episodes is not None

    def connect(self, calibrate: bool = True) -> None:
        path = Path(self.config.path)
        try:
            data = json.loads(path.read_text())
            episodes = data["episodes"]
            if not episodes or not all(isinstance(e, list) and e and all(isinstance(r, dict) for r in e)
                                       for e in episodes):
                raise ValueError("'episodes' must be a non-empty list of non-empty lists of readings")
        except (OSError, json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{path}: not a leader recording ({exc})") from exc
        self._episodes = [[{k: float(v) for k, v in reading.items()} for reading in e] for e in episodes]

    @property
    def is_calibrated(self) -> bool:
        return True

    def calibrate(self) -> None:
        """A recording needs no calibration."""

    def configure(self) -> None:
        """Nothing to configure."""

    def reset(self) -> None:
        """Start the next recorded attempt (the first call starts the first); past the last, the last again."""
        self._episode = min(self._episode + 1, len(self._episodes) - 1)
        self._step = 0

    def get_action(self) -> dict[str, float]:
        if self._episodes is None:
            raise RuntimeError("ReplayLeader is not connected")
        if self._episode < 0:
            self.reset()
        episode = self._episodes[self._episode]
        reading = episode[min(self._step, len(episode) - 1)]
        self._step += 1
        return dict(reading)

    def send_feedback(self, feedback: dict[str, Any]) -> None:
        """A recording takes no feedback."""

    def disconnect(self) -> None:
        self._episodes = None


def leader_recording(path: str | Path, joint_names: list[str], episodes: list[np.ndarray],
                     openings: list[np.ndarray], gripper_range: tuple[float, float] = (0.0, 100.0)) -> Path:
    """Write a recording: per attempt, joint positions (n×J, rad) and gripper openings (n, 0 … 1),
    as degrees and the gripper's reading in ``gripper_range`` (closed, open)."""
    closed, opened = gripper_range
    out = []
    for q, g in zip(episodes, openings):
        out.append([{**{f"{name}.pos": float(np.degrees(v)) for name, v in zip(joint_names, row)},
                     "gripper.pos": float(closed + (opened - closed) * o)} for row, o in zip(q, g)])
    path = Path(path)
    path.write_text(json.dumps({"unit": "deg", "episodes": out}))
    return path
