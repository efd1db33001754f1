"""Mock backends behind the driver interfaces, all acting on one :class:`MockScene`.

The "arm" is Cartesian: its joint vector is the TCP pose [p, rotvec], so motion needs no kinematics.
Every control period advances the shared :class:`ManualClock` by 1/f; nothing sleeps.
"""

from __future__ import annotations

import numpy as np

from harvest_bt.interfaces import DONE, RUNNING, MotionStatus
from harvest_bt.method.transforms import apply_action, matrix_to_pose, pose_to_matrix
from harvest_bt.types import Detection, RGBDFrame

from .scene import BIN_HALF_SIZE, MockScene

# TCP looking along +x_B with the image's y axis pointing down (columns: x_E, y_E, z_E).
R_FORWARD = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


class ManualClock:
    """Simulated time, advanced explicitly by the drivers."""

    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t

    def advance(self, dt: float) -> None:
        self.t += dt


class MockArm:
    """Joint state = TCP pose [p (3), rotvec (3)]; commands are applied instantly."""

    joint_names = ["x", "y", "z", "rx", "ry", "rz"]
    servo_rate = 12.0

    def __init__(self, q0: np.ndarray) -> None:
        self.q = np.asarray(q0, float).copy()
        self.stopped = False

    def joint_positions(self) -> np.ndarray:
        return self.q.copy()

    def joint_velocities(self) -> np.ndarray:
        return np.zeros(6)

    def command_joint_positions(self, q: np.ndarray) -> None:
        self.q = np.asarray(q, float).copy()
        self.stopped = False

    def stop(self) -> None:
        self.stopped = True


class MockGripper:
    """Closing within ``grasp_radius`` of a hanging fruit's harvest point grabs it."""

    def __init__(self, scene: MockScene, tcp, grasp_radius: float = 0.02) -> None:
        self.scene, self.tcp, self.grasp_radius = scene, tcp, grasp_radius
        self.g = 1.0
        self.held_id: int | None = None
        self.closed_empty = False

    def set_opening(self, g: float) -> None:
        g = float(np.clip(g, 0.0, 1.0))
        if g < 0.5 <= self.g and self.held_id is None:
            p = self.tcp()
            near = [f for f in self.scene.on_tree() if np.linalg.norm(f.harvest_point() - p) <= self.grasp_radius]
            if near:
                fruit = min(near, key=lambda f: np.linalg.norm(f.harvest_point() - p))
                fruit.held = True
                self.held_id = fruit.id
            else:
                self.closed_empty = True
        if g >= 0.5 and self.held_id is not None:
            fruit = self.scene.fruit(self.held_id)
            fruit.held, fruit.attached = False, False
            fruit.in_bin = bool(np.all(np.abs(self.tcp() - self.scene.bin_centre) <= BIN_HALF_SIZE + [0, 0, 0.05]))
            self.held_id = None
        self.g = g

    def opening(self) -> float:
        return self.g

    def is_holding(self) -> bool:
        return self.held_id is not None

    def stop(self) -> None:
        """A stop keeps the current opening: never drop a held fruit."""


class HeldFruitCarrier:
    """Carries the fruit the gripper holds with the TCP (``tcp()``: its position, m): still on its stem
    until the TCP has pulled it more than ``detach_distance`` from where it was grasped, then loose.
    Call :meth:`observe` after every control period."""

    def __init__(self, scene: MockScene, gripper: MockGripper, tcp, detach_distance: float = 0.03) -> None:
        self.scene, self.gripper, self.tcp, self.detach_distance = scene, gripper, tcp, detach_distance
        self._grasp_at: np.ndarray | None = None

    def observe(self) -> None:
        if self.gripper.held_id is None:
            self._grasp_at = None
            return
        p = self.tcp()
        fruit = self.scene.fruit(self.gripper.held_id)
        if self._grasp_at is None:
            self._grasp_at = p.copy()
        if fruit.attached and np.linalg.norm(p - self._grasp_at) > self.detach_distance:
            fruit.attached = False  # pulled off the stem
        if not fruit.attached:
            fruit.centre = fruit.centre + (p - fruit.harvest_point())


class MockMotion:
    """TCP motion with per-step and workspace clamps; a pose outside the workspace fails like IK would."""

    def __init__(self, arm: MockArm, gripper: MockGripper, clock: ManualClock, scene: MockScene,
                 home: np.ndarray, T_EC: np.ndarray, control_rate: float = 12.0, max_step: float = 0.02,
                 move_speed: float = 0.25, workspace: tuple[np.ndarray, np.ndarray] | None = None,
                 detach_distance: float = 0.03) -> None:
        self.arm, self.gripper, self.clock, self.scene = arm, gripper, clock, scene
        self.T_EC, self.control_rate, self.max_step, self.move_speed = T_EC, control_rate, max_step, move_speed
        self.home = home
        self.workspace = workspace or (np.array([-0.3, -0.7, 0.05]), np.array([1.0, 0.7, 1.0]))
        self._carrier = HeldFruitCarrier(scene, gripper, lambda: self.ee_pose()[:3, 3], detach_distance)
        self._goal: np.ndarray | None = None
        self.commands = 0
        self.step_observers: list = []

    def ee_pose(self) -> np.ndarray:
        q = self.arm.joint_positions()
        return pose_to_matrix(q[:3], q[3:])

    def camera_pose(self) -> np.ndarray:
        return self.ee_pose() @ self.T_EC

    def named_pose(self, name: str) -> np.ndarray:
        poses = {"home": self.home, "bin": pose_to_matrix(self.scene.bin_centre + [0, 0, 0.15], matrix_to_pose(self.home)[1])}
        if name not in poses:
            raise KeyError(f"no named pose {name!r} (have: {', '.join(poses)})")
        return poses[name]

    def _reachable(self, p: np.ndarray) -> bool:
        return bool(np.all(p >= self.workspace[0]) and np.all(p <= self.workspace[1]))

    def reachable(self, pose: np.ndarray) -> bool:
        """A pose is reachable when its position lies in the workspace box."""
        return self._reachable(np.asarray(pose, float)[:3, 3])

    def _go(self, T: np.ndarray) -> None:
        p, r = matrix_to_pose(T)
        self.arm.command_joint_positions(np.concatenate([p, r]))
        self.commands += 1
        self._carrier.observe()
        self.clock.advance(1.0 / self.control_rate)
        for observe in self.step_observers:
            observe()

    def execute_action(self, action: np.ndarray) -> MotionStatus:
        action = np.asarray(action, float)
        if action.shape != (7,) or not np.all(np.isfinite(action)):
            return MotionStatus("failed", f"rejected action {action!r}: not 7 finite numbers")
        step = action[:3]
        norm = np.linalg.norm(step)
        if norm > self.max_step:
            step = step * (self.max_step / norm)
        T = apply_action(self.ee_pose(), np.concatenate([step, action[3:6], [0.0]]))
        if not self._reachable(T[:3, 3]):
            return MotionStatus("failed", f"IK failure: {np.round(T[:3, 3], 3).tolist()} is outside the workspace")
        self._go(T)
        self.gripper.set_opening(action[6])
        return DONE

    def start_move(self, goal: np.ndarray, path: str = "line") -> MotionStatus:
        """Both paths are straight lines for the Cartesian mock arm."""
        if not self._reachable(goal[:3, 3]):
            return MotionStatus("failed", f"IK failure: {np.round(goal[:3, 3], 3).tolist()} is outside the workspace")
        self._goal = goal
        return RUNNING

    def step(self) -> MotionStatus:
        if self._goal is None:
            return DONE
        T = self.ee_pose()
        delta = self._goal[:3, 3] - T[:3, 3]
        dist = np.linalg.norm(delta)
        max_d = self.move_speed / self.control_rate
        if dist <= max_d:
            self._go(self._goal)
            self._goal = None
            return DONE
        T_next = self._goal.copy()
        T_next[:3, 3] = T[:3, 3] + delta * (max_d / dist)
        self._go(T_next)
        return RUNNING

    def hold(self) -> MotionStatus:
        self._go(self.ee_pose())
        return DONE

    def stop(self) -> None:
        self._goal = None
        self.arm.stop()


class MockCamera:
    """Renders the scene from the TCP-mounted camera; ``lost_frames`` lists capture indices that fail."""

    def __init__(self, scene: MockScene, motion: MockMotion, clock: ManualClock, K: np.ndarray,
                 shape: tuple[int, int], lost_frames: set[int] | None = None) -> None:
        self.scene, self.motion, self.clock, self.K, self.shape = scene, motion, clock, K, shape
        self.lost_frames = lost_frames or set()
        self.captures = 0
        self.last_ids: np.ndarray | None = None

    def capture(self) -> RGBDFrame | None:
        index = self.captures
        self.captures += 1
        if index in self.lost_frames:
            return None
        rgb, depth, ids = self.scene.render(self.motion.camera_pose(), self.K, self.shape)
        self.last_ids = ids
        return RGBDFrame(rgb=rgb, depth=depth, K=self.K.copy(), stamp=self.clock.now())

    def stop(self) -> None:
        """Nothing to release."""


class MockDetector:
    """Ground truth from the mock renderer: visible masks, projected harvest points, scripted misses."""

    def __init__(self, scene: MockScene, camera: MockCamera, confidence: float = 0.9, min_pixels: int = 30) -> None:
        self.scene, self.camera, self.confidence, self.min_pixels = scene, camera, confidence, min_pixels

    def detect(self, frame: RGBDFrame) -> list[Detection]:
        call = self.scene.detect_calls
        self.scene.detect_calls += 1
        ids = self.camera.last_ids
        T_CB = np.linalg.inv(self.camera.motion.camera_pose())
        out = []
        for fruit in self.scene.fruits:
            if fruit.in_bin or fruit.held or call in self.scene.dropouts.get(fruit.id, ()):
                continue
            mask = ids == fruit.id
            if mask.sum() < self.min_pixels:
                continue
            P_C = T_CB[:3, :3] @ fruit.harvest_point() + T_CB[:3, 3]
            if P_C[2] <= 0:
                continue
            uv = (frame.K @ (P_C / P_C[2]))[:2]
            out.append(Detection(mask=mask, u=uv, confidence=self.confidence, source_id=fruit.id))
        return out


class ServoPolicy:
    """A chunk policy that servoes the TCP to P̂ (from e_t) and closes there: a stand-in for ACT in tests.

    Each of the H actions moves at most ``step`` m toward the harvest point; the opening is 1 until
    the point is within ``close_distance``, then 0.
    """

    name = "mock-servo"

    def __init__(self, chunk_size: int = 100, step: float = 0.01, close_distance: float = 0.01) -> None:
        self.chunk_size, self.step, self.close_distance = chunk_size, step, close_distance

    def reset(self) -> None:
        """Stateless."""

    def predict(self, rgb: np.ndarray, x_t: np.ndarray, e_t: np.ndarray) -> np.ndarray:
        p = np.asarray(x_t[:3], float).copy()
        target = np.asarray(e_t[3:6], float)
        chunk = np.zeros((self.chunk_size, 7))
        for i in range(self.chunk_size):
            delta = target - p
            dist = np.linalg.norm(delta)
            move = delta if dist <= self.step else delta * (self.step / dist)
            p = p + move
            chunk[i, :3] = move
            chunk[i, 6] = 0.0 if np.linalg.norm(target - p) <= self.close_distance else 1.0
        return chunk


class MockReferee:
    """Scores attempts from the scene's ground truth by the paper's definitions (Section IV-B)."""

    def __init__(self, scene: MockScene, gripper: MockGripper, motion: MockMotion, approach_distance: float = 0.02) -> None:
        self.scene, self.gripper, self.motion, self.approach_distance = scene, gripper, motion, approach_distance
        self.target: int | None = None
        self.binned_before: set[int] = set()
        self.min_distance = np.inf

    def begin_attempt(self, source_id: int | None, P_selected: np.ndarray | None = None) -> None:
        self.target = source_id
        self.binned_before = {f.id for f in self.scene.fruits if f.in_bin}
        self.gripper.closed_empty = False
        self.min_distance = np.inf

    def observe(self) -> None:
        """Track the TCP's closest approach to the target's surface (call every control step)."""
        if self.target is None:
            return
        fruit = self.scene.fruit(self.target)
        d = np.linalg.norm(self.motion.ee_pose()[:3, 3] - fruit.centre) - fruit.radius
        self.min_distance = min(self.min_distance, d)

    def fruits_left(self) -> list[int]:
        """Fruits still hanging on the tree."""
        return [f.id for f in self.scene.on_tree()]

    def judge(self, tree_outcome: str, tree_reason: str | None) -> dict:
        binned = {f.id for f in self.scene.fruits if f.in_bin} - self.binned_before
        success = self.target in binned
        approach = bool(self.min_distance <= self.approach_distance)
        reason = None
        if not success:
            if binned:
                reason, approach = "wrong fruit", False
            elif tree_reason:
                reason = tree_reason
            elif self.gripper.closed_empty:
                reason = "closed early/empty"
            else:
                reason = "unknown"
        return {"success": bool(success), "approach": approach, "reason": reason}
