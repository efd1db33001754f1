"""Demonstrations by teleoperation: a LeRobot ``Teleoperator`` drives the tree's policy phase
(``harvest-bt collect --teleop TYPE``; docs/design.md §8.1).

The paper records its demonstrations with a leader arm of the follower's design. Here any LeRobot
teleoperator (``lerobot.teleoperators``: its leader arms, gamepad, keyboard — or one of the user's,
registered as LeRobot's own are) gives the actions of the policy phase: the tree runs as deployed —
a query every k actions, e_t held in between — with :class:`HoldChunk` answering the queries, and
:class:`Teleoperation` replaces each action the tree executes by one read from the device that control
period (12 Hz). Everything else is the scripted collection's: e_t comes from the deployed detector →
candidates → scheduler → tracking pipeline, x_t from the measured pose, and the recorder writes the
action as executed into the same LeRobotDataset. (Querying the device as the policy with k = 1
would have changed the tree: T_max counts detections, and close views miss often.)

Two mappings from the device's action dict to the tree's action [Δp, Δr, g] (docs/design.md §3):

- :class:`JointMapping` — a leader arm of the follower's design: its joint readings (``<joint>.pos``,
  degrees by default, as LeRobot's leaders report with ``use_degrees``) are the follower's joint
  targets; the action is the move from the commanded TCP pose to FK(q_leader), clamped to the
  executor's per-action steps (so the action recorded is the one executed), with the gripper's
  reading mapped from ``gripper_range`` onto 0 … 1.
- :class:`CartesianMapping` — a gamepad or keyboard (``delta_x``, ``delta_y``, ``delta_z`` in −1 … 1
  and ``gripper`` 0 close / 1 stay / 2 open, LeRobot's ``gamepad`` and ``keyboard_ee``): Δp =
  ``step`` × the deltas in the base frame, no turn, the gripper held until told otherwise.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from harvest_bt.method.transforms import matrix_to_rotvec

#: LeRobot's gamepad/keyboard_ee gripper commands (``GripperAction``)
GRIPPER_CLOSE, GRIPPER_STAY, GRIPPER_OPEN = 0, 1, 2
MAPPINGS = ("joint", "cartesian")


def _clamped(step: np.ndarray, limit: float) -> np.ndarray:
    norm = math.sqrt(float(step @ step))
    return step * (limit / norm) if norm > limit else step


class JointMapping:
    """Leader joint readings → the action that moves the follower's TCP to FK(q_leader).

    ``kinematics`` is the follower's (:class:`~harvest_bt.motion.kinematics.ArmKinematics`); ``joints``
    maps each follower arm joint to the device's key (default ``<joint>.pos``); ``unit`` "deg" or "rad";
    ``gripper_key`` and ``gripper_range`` (closed, open reading) give the opening; ``max_step`` the
    executor's per-action (translation m, rotation rad) limits.
    """

    def __init__(self, kinematics: Any, joints: Mapping[str, str] | None = None, unit: str = "deg",
                 gripper_key: str = "gripper.pos", gripper_range: tuple[float, float] = (0.0, 100.0),
                 max_step: tuple[float, float] = (0.02, 0.15)) -> None:
        if unit not in ("deg", "rad"):
            raise ValueError(f"teleop joint unit must be 'deg' or 'rad', got {unit!r}")
        names = list(kinematics.joint_names)
        joints = dict(joints or {name: f"{name}.pos" for name in names})
        if sorted(joints) != sorted(names):
            raise ValueError(f"teleop joints {sorted(joints)} must name every follower arm joint {names}")
        closed, opened = (float(v) for v in gripper_range)
        if closed == opened:
            raise ValueError(f"teleop gripper_range {gripper_range!r}: closed and open readings must differ")
        self.kinematics, self.keys = kinematics, [joints[name] for name in names]
        self.scale = math.pi / 180.0 if unit == "deg" else 1.0
        self.gripper_key, self.gripper_range, self.max_step = gripper_key, (closed, opened), max_step

    def required_keys(self) -> list[str]:
        return [*self.keys, self.gripper_key]

    def __call__(self, reading: Mapping[str, float], T_ref: np.ndarray, opening: float) -> np.ndarray:
        q = np.array([float(reading[key]) for key in self.keys]) * self.scale
        q = np.clip(q, self.kinematics.lower, self.kinematics.upper)
        T = self.kinematics.fk(q)
        action = np.empty(7)
        action[:3] = _clamped(T[:3, 3] - T_ref[:3, 3], self.max_step[0])
        action[3:6] = _clamped(matrix_to_rotvec(T[:3, :3] @ T_ref[:3, :3].T), self.max_step[1])
        closed, opened = self.gripper_range
        action[6] = min(max((float(reading[self.gripper_key]) - closed) / (opened - closed), 0.0), 1.0)
        return action


class CartesianMapping:
    """Gamepad/keyboard deltas → a base-frame step of ``step`` m at full deflection, no turn."""

    def __init__(self, step: float = 0.01) -> None:
        if not step > 0:
            raise ValueError(f"teleop step must be positive (m per control period), got {step}")
        self.step = float(step)

    def required_keys(self) -> list[str]:
        return ["delta_x", "delta_y", "delta_z"]

    def __call__(self, reading: Mapping[str, float], T_ref: np.ndarray, opening: float) -> np.ndarray:
        deltas = np.clip([float(reading[k]) for k in ("delta_x", "delta_y", "delta_z")], -1.0, 1.0)
        command = int(reading.get("gripper", GRIPPER_STAY))
        g = 0.0 if command == GRIPPER_CLOSE else 1.0 if command == GRIPPER_OPEN else opening
        return np.concatenate([self.step * deltas, np.zeros(3), [g]])


class HoldChunk:
    """The tree's policy during teleoperation: every query gets ``chunk_size`` actions that hold the
    commanded pose and opening. :class:`Teleoperation` replaces each of them, as it is executed, by
    the operator's; what the query keeps is the tree's own rhythm (a detection every k actions, e_t
    held in between), so the recorded features are formed exactly as at deployment."""

    def __init__(self, chunk_size: int, opening: Callable[[], float], name: str = "teleop") -> None:
        self.chunk_size, self.opening, self.name = int(chunk_size), opening, name

    def reset(self) -> None:
        """Stateless."""

    def predict(self, rgb: np.ndarray, x_t: np.ndarray, e_t: np.ndarray) -> np.ndarray:
        chunk = np.zeros((self.chunk_size, 7))
        chunk[:, 6] = self.opening()
        return chunk


class Teleoperation:
    """Puts a teleoperator in the tree's policy phase on ``drivers``: ``policy`` (a :class:`HoldChunk`)
    answers the queries, and while attached every ``motion.execute_action`` the tree makes executes the
    operator's action instead — read from the device, mapped (``mapping``) onto the commanded pose
    (``motion.target_pose``, else the measured one). Attach it after a recorder, so that the recorder
    records the action executed. ``attempt()`` gives the attempt in progress: when it changes the
    device is reset (when it has a ``reset``: the replaying leader starts its next recording) and the
    gripper counts as open again.
    """

    def __init__(self, device: Any, mapping: JointMapping | CartesianMapping, drivers: Any,
                 attempt: Callable[[], int] | None = None, chunk_size: int = 100) -> None:
        self.device, self.mapping, self.motion = device, mapping, drivers.motion
        self.attempt, self._attempt = attempt, None
        self._opening = 1.0
        self.policy = HoldChunk(chunk_size, lambda: self._opening,
                                name=f"teleop ({type(device).__name__}, {type(mapping).__name__})")
        self._inner: Callable[[np.ndarray], Any] | None = None

    def __enter__(self) -> Teleoperation:
        self._inner = self.motion.execute_action
        self.motion.execute_action = self._execute
        return self

    def __exit__(self, *exc: Any) -> None:
        self.motion.execute_action = self._inner
        self._inner = None

    def _reference(self) -> np.ndarray:
        target = getattr(self.motion, "target_pose", None)
        return target if target is not None else self.motion.ee_pose()

    def _execute(self, action: np.ndarray) -> Any:
        if self.attempt is not None and self.attempt() != self._attempt:
            self._attempt = self.attempt()
            self._opening = 1.0
            if hasattr(self.device, "reset"):
                self.device.reset()
        reading = self.device.get_action()
        missing = [key for key in self.mapping.required_keys() if key not in reading]
        if missing:
            raise ValueError(f"teleoperator {type(self.device).__name__} gave no {missing} "
                             f"(it gives {sorted(reading)}): another mapping, or its joint names?")
        operator = self.mapping(reading, np.asarray(self._reference(), float), self._opening)
        self._opening = float(operator[6])
        return self._inner(operator)


def teleop_config(kind: str, options: Mapping[str, Any] | None = None) -> Any:
    """LeRobot's ``TeleoperatorConfig`` of ``kind`` (a registered type: ``so101_leader``, ``gamepad``,
    ``keyboard_ee``, ``harvest_bt_replay`` …) with ``options`` as its fields; one-line ValueError."""
    from lerobot.teleoperators.config import TeleoperatorConfig

    _register_teleoperator_configs()
    known = sorted(TeleoperatorConfig.get_known_choices())
    if kind not in known:
        raise ValueError(f"unknown teleoperator type {kind!r} (LeRobot's: {', '.join(known)})")
    cls = TeleoperatorConfig.get_choice_class(kind)
    try:
        return cls(**dict(options or {}))
    except TypeError as exc:
        raise ValueError(f"teleoperator {kind!r}: {exc}") from exc


def _register_teleoperator_configs() -> None:
    """Import the config module of every LeRobot teleoperator (that registers its type; the devices'
    own modules, with their hardware libraries, are imported only when one is made), third-party
    ``lerobot_teleoperator_*`` plugins, and the replaying leader."""
    import importlib
    import pkgutil

    import lerobot.teleoperators as package
    from lerobot.utils.import_utils import register_third_party_plugins

    for sub in pkgutil.iter_modules(package.__path__):
        if not sub.ispkg:
            continue
        for module in pkgutil.iter_modules([str(Path(package.__path__[0]) / sub.name)]):
            if module.name.startswith("config"):
                try:
                    importlib.import_module(f"{package.__name__}.{sub.name}.{module.name}")
                except ImportError:  # a config that needs its hardware library: that type is unavailable
                    continue
    register_third_party_plugins()
    from . import replay_leader  # noqa: F401  (registers harvest_bt_replay)


def make_teleoperator(config: Any, name: str | None = None) -> Any:
    """The device of a ``TeleoperatorConfig`` (LeRobot's factory; the replaying leader here), connected;
    ``name`` (the type asked for) names it in a one-line ValueError when it cannot be made or connected."""
    name = name or config.type
    from .replay_leader import ReplayLeader, ReplayLeaderConfig

    if isinstance(config, ReplayLeaderConfig):
        device = ReplayLeader(config)
    else:
        from lerobot.teleoperators.utils import make_teleoperator_from_config

        try:
            device = make_teleoperator_from_config(config)
        except (ImportError, ValueError) as exc:  # its hardware library is missing
            first = str(exc).strip().splitlines()[0]
            raise ValueError(f"teleoperator {name!r} cannot be made: {first}") from exc
    try:
        device.connect()
    except ValueError:
        raise
    except Exception as exc:  # a missing port, a device that does not answer: LeRobot raises many kinds
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ValueError(f"teleoperator {name!r} does not connect: {first}") from exc
    return device


def default_mapping(kind: str) -> str:
    """The mapping a teleoperator type gets unless told: Cartesian for gamepads and keyboards, joint
    for leader arms."""
    return "cartesian" if kind in ("gamepad", "keyboard_ee", "keyboard") else "joint"


#: the ``teleop`` option of :func:`~.collect.collect`: the device and how its readings map onto actions
TELEOP_KEYS = {"type", "config", "mapping", "joints", "unit", "gripper_key", "gripper_range", "step"}


def check_teleop(teleop: Mapping[str, Any], settings: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The ``teleop`` option checked (keys, mapping; against the collection's other ``settings``: no
    learner or offset, no workers): a dict, or a one-line ValueError."""
    settings = settings or {}
    if settings.get("learner") is not None or settings.get("offset") is not None:
        raise ValueError("teleop and a learner or offset: one source of actions per collection")
    if (settings.get("workers") or 1) > 1 or settings.get("address") is not None:
        raise ValueError("teleoperated collection runs in one process (one operator, one device): no workers")
    if not isinstance(teleop, Mapping) or "type" not in teleop:
        raise ValueError(f"teleop must be a mapping with a 'type' (a LeRobot teleoperator type), got {teleop!r}")
    unknown = set(teleop) - TELEOP_KEYS
    if unknown:
        raise ValueError(f"teleop: unknown key(s) {sorted(unknown)} (allowed: {', '.join(sorted(TELEOP_KEYS))})")
    checked = {"config": {}, "mapping": default_mapping(str(teleop["type"])), **dict(teleop)}
    if checked["mapping"] not in MAPPINGS:
        raise ValueError(f"teleop mapping must be one of {', '.join(MAPPINGS)}, got {checked['mapping']!r}")
    return checked


def teleop_identity(teleop: Mapping[str, Any]) -> dict[str, Any]:
    """What of a checked ``teleop`` a collection's identity holds: the type and the mapping, not the
    device's connection (a resume may find it on another port)."""
    return {k: v for k, v in teleop.items() if k != "config"}


def teleoperation(device: Any, teleop: Mapping[str, Any], drivers: Any, attempt: Callable[[], int],
                  chunk_size: int) -> Teleoperation:
    """The :class:`Teleoperation` of ``device`` on ``drivers`` with the mapping ``teleop`` names (joint:
    the follower's kinematics and per-action limits from ``drivers.motion``)."""
    motion = drivers.motion
    if teleop["mapping"] == "joint":
        kinematics = getattr(motion, "kinematics", None)
        if kinematics is None:
            raise ValueError(f"a joint-space teleop mapping needs a motion driver with the arm's kinematics "
                             f"({type(motion).__name__} has none): use mapping: cartesian")
        mapping = JointMapping(kinematics, teleop.get("joints"), teleop.get("unit", "deg"),
                               teleop.get("gripper_key", "gripper.pos"), tuple(teleop.get("gripper_range", (0.0, 100.0))),
                               (getattr(motion, "max_step_translation", 0.02), getattr(motion, "max_step_rotation", 0.15)))
    else:
        mapping = CartesianMapping(float(teleop.get("step", 0.01)))
    return Teleoperation(device, mapping, drivers, attempt=attempt, chunk_size=chunk_size)
