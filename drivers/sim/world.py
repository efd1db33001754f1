"""The running simulated canopy (docs/design.md §7): step it, command the arm and gripper, read it.

:class:`SimWorld` is a :class:`~.assembly.CanopyModel` (the MuJoCo model of the arm, the tree, the
oranges and the bin, built from a layout) with its :class:`mujoco.MjData`:

- **Magnets.** After every physics step each fruit's weld constraint force (the translational rows
  of ``efc_force`` for that equality), low-pass filtered with time constant ``magnet_tau``, is
  compared with the fruit's ``pull_force``; above it the weld is switched off (``eq_active = 0``)
  and the time recorded. A gripper pulling the fruit, the arm pushing it, or a fruit knocked by
  another all break it the same way. Idle, the fruits settle ≈ 0.1 mm under their weight (the weld
  is a soft constraint), then hang still, attached.
- **Arm.** ``set_arm_targets(q, qd)`` sets the position and velocity servos' references; tracking
  has about one physics step of lag (≈ 3 mrad at 1.5 rad/s) with velocity feed-forward and
  ``duration=period``. The servos are stiff, so pushing into the static trunk or branches produces
  large contact forces.
- **Gripper.** ``set_gripper_opening(g)``: the finger setpoint slews to g · gripper_max_opening at
  the URDF's finger velocity limit.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from numpy.typing import ArrayLike

from harvest_bt.motion.config import ArmConfig

from .assembly import BIN_CENTRE, BIN_INNER_HALF, BIN_RIM, CanopyModel
from .home import home_q
from .layout import Layout
from .appearance import Appearance
from .dressing import SceneDressing
from .render import CameraConfig


@dataclass
class FruitState:
    """What the world knows of one fruit now.

    ``centre``: B, m. ``attached``: its magnet (weld) is on. ``detached_at``: sim time the magnet let go
    (None while attached). ``in_bin``: centre inside the bin volume (within the inner walls, below the
    rim). ``on_ground``: off the tree, resting on the floor outside the bin. ``touching_fingers``: both
    finger pads in contact with it. ``touching_arm``: an arm geom other than the finger pads touches it.
    """

    id: int
    centre: np.ndarray
    velocity: np.ndarray
    attached: bool
    detached_at: float | None
    in_bin: bool
    on_ground: bool
    touching_fingers: bool
    touching_arm: bool


class SimWorld(CanopyModel):
    """The MuJoCo canopy for one layout: step, read and reset it.

    Args:
        layout, arm_config, timestep, camera, appearance, dressing: as :class:`~.assembly.CanopyModel`.
        seed: seeds the world's RNG (``self.rng``), for callers that want world-level randomness.
        initial_q: arm configuration at reset (default :func:`~.home.home_q`); the gripper starts open.
        magnet_tau: time constant (s) of the low-pass filter on the weld force before it is compared
            with the pull force, so a single-step contact spike does not break a magnet; 0 = raw force.
    """

    def __init__(self, layout: Layout, arm_config: ArmConfig | str | Path | None = None, timestep: float = 0.002,
                 camera: CameraConfig | None = None, seed: int = 0, initial_q: ArrayLike | None = None,
                 magnet_tau: float = 0.01, appearance: Appearance | None = None,
                 dressing: SceneDressing | None = None) -> None:
        super().__init__(layout, arm_config, timestep, camera, appearance, dressing)
        self.seed = int(seed)
        self.rng = np.random.default_rng(seed)
        self.magnet_tau = float(magnet_tau)
        self._magnet_alpha = min(1.0, self.model.opt.timestep / self.magnet_tau) if self.magnet_tau > 0 else 1.0
        self.initial_q = np.array(home_q() if initial_q is None else initial_q, dtype=float)
        self.data = mujoco.MjData(self.model)
        self.reset()

    # ------------------------------------------------------------------------------------------------
    # Running
    # ------------------------------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Simulated time since the last reset (s)."""
        return float(self.data.time)

    def reset(self) -> None:
        """Back to the layout's initial state: arm at ``initial_q`` holding it, gripper open, leaves at
        rest, every fruit on its magnet."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.eq_active[:] = m.eq_active0
        d.qpos[self._arm_qadr] = self.initial_q
        d.ctrl[self._arm_pos_act] = self.initial_q
        d.ctrl[self._arm_vel_act] = 0.0
        d.qpos[self._grip_qadr] = self.gripper_max_opening
        for name, adr in zip(self._mimic_joints, self._finger_qadr[1:]):
            multiplier, offset = self._mimic_coef[name]
            d.qpos[adr] = offset + multiplier * self.gripper_max_opening
        self._grip_goal = self.gripper_max_opening
        d.ctrl[self._grip_act] = self.gripper_max_opening
        self._arm_ramp = None
        self._detached_at = {i: None for i in self.fruit_ids}
        self._weld_force = np.zeros(len(self.fruit_ids))
        mujoco.mj_forward(m, d)

    def step(self, n: int = 1) -> None:
        """``n`` physics steps, each followed by the magnet check (and the setpoint ramps)."""
        m, d = self.model, self.data
        ctrl = d.ctrl
        g = self._grip_act
        slew = self._finger_velocity_limit * m.opt.timestep
        for _ in range(int(n)):
            ramp = self._arm_ramp
            if ramp is not None:
                ramp[2] += 1
                q0, q1, k, total = ramp
                ctrl[self._arm_pos_act] = q0 + (q1 - q0) * (k / total)
                if k >= total:
                    self._arm_ramp = None
            c = ctrl[g]
            if c != self._grip_goal:
                ctrl[g] = c + min(max(self._grip_goal - c, -slew), slew)
            mujoco.mj_step(m, d)
            self._check_magnets()

    def _check_magnets(self) -> None:
        d = self.data
        active = d.eq_active[self._weld_ids].astype(bool)
        if not active.any():
            return
        force = np.zeros(len(self._weld_ids))
        ne = d.ne  # equality rows come first in the efc arrays, each constraint's rows contiguous
        if ne:
            ids = d.efc_id[:ne]
            starts = np.flatnonzero(np.concatenate(([True], ids[1:] != ids[:-1])))
            k = self._weld_index[ids[starts]]
            sel = k >= 0
            # A weld's 6 rows: 3 translation (the force at the anchor, N, world axes), then 3 rotation.
            f = d.efc_force[starts[sel][:, None] + self._xyz]
            force[k[sel]] = np.sqrt(np.einsum("ij,ij->i", f, f))
        if self.magnet_tau > 0:
            self._weld_force += self._magnet_alpha * (force - self._weld_force)
        else:
            self._weld_force = force
        broken = active & (self._weld_force > self._weld_pull)
        if broken.any():
            for k in np.flatnonzero(broken):
                self._release(self.fruit_ids[k])

    def _release(self, fruit_id: int) -> None:
        self.data.eq_active[self._weld[fruit_id]] = 0
        if self._detached_at[fruit_id] is None:
            self._detached_at[fruit_id] = float(self.data.time)

    def magnet_force(self, fruit_id: int) -> float:
        """The (filtered) force on the fruit's magnet at the last step (N); 0 once it let go."""
        if not self.data.eq_active[self._weld[fruit_id]]:
            return 0.0
        return float(self._weld_force[self.fruit_ids.index(fruit_id)])

    def place_fruit(self, fruit_id: int, centre: ArrayLike, velocity: ArrayLike | None = None) -> None:
        """Teleport a fruit (its magnet switched off first), at rest or with ``velocity``; mj_forward."""
        self._release(fruit_id)
        q, v = self._fruit_qadr[fruit_id], self._fruit_dadr[fruit_id]
        self.data.qpos[q:q + 3] = centre
        self.data.qpos[q + 3:q + 7] = [1.0, 0.0, 0.0, 0.0]
        self.data.qvel[v:v + 6] = 0.0
        if velocity is not None:
            self.data.qvel[v:v + 3] = velocity
        mujoco.mj_forward(self.model, self.data)

    # ------------------------------------------------------------------------------------------------
    # Arm and gripper
    # ------------------------------------------------------------------------------------------------
    def arm_q(self) -> np.ndarray:
        """Arm joint positions (rad), joint1…joint6."""
        return self.data.qpos[self._arm_qadr].copy()

    def arm_qd(self) -> np.ndarray:
        """Arm joint velocities (rad/s)."""
        return self.data.qvel[self._arm_dadr].copy()

    def set_arm_targets(self, q: ArrayLike, qd: ArrayLike | None = None, duration: float | None = None) -> None:
        """Joint-position setpoints (clipped to the URDF limits) and, optionally, the matching joint
        velocities as the velocity servo's reference (feed-forward: no tracking lag; without ``qd`` the
        velocity reference is 0, a plain PD servo that lags a moving setpoint by about kv/kp·q̇).

        ``duration`` (s): ramp the position setpoint linearly from the current one to ``q`` over that
        much simulated time (the next round(duration/timestep) physics steps), as a servo drive
        interpolates between streamed setpoints; pass the streaming period (e.g. 1/120) to remove
        the zero-order-hold sawtooth (≈ q̇·period/2 of error). None: the setpoint jumps now.
        """
        q = np.clip(np.asarray(q, float), self.arm_lower, self.arm_upper)
        d = self.data
        d.ctrl[self._arm_vel_act] = 0.0 if qd is None else np.asarray(qd, float)
        n = 0 if duration is None else int(round(float(duration) / self.model.opt.timestep))
        if n <= 1:
            d.ctrl[self._arm_pos_act] = q
            self._arm_ramp = None
        else:
            self._arm_ramp = [d.ctrl[self._arm_pos_act].copy(), q, 0, n]

    def set_arm_q(self, q: ArrayLike) -> None:
        """Teleport the arm (setup/tests): joint positions and setpoints, zero arm velocity, mj_forward."""
        q = np.asarray(q, float)
        self.data.qpos[self._arm_qadr] = q
        self.data.qvel[self._arm_dadr] = 0.0
        self.data.ctrl[self._arm_pos_act] = np.clip(q, self.arm_lower, self.arm_upper)
        self.data.ctrl[self._arm_vel_act] = 0.0
        self._arm_ramp = None
        mujoco.mj_forward(self.model, self.data)

    def set_gripper_opening(self, g: float, instant: bool = False) -> None:
        """Gripper target g ∈ [0, 1] (0 closed, 1 open) → finger target g·gripper_max_opening. The
        finger setpoint moves there at the URDF finger velocity limit (0.1 m/s: ≈ 0.45 s from open to
        closed); ``instant`` jumps the setpoint (the fingers still take time to follow)."""
        g = min(max(float(g), 0.0), 1.0)
        self._grip_goal = g * self.gripper_max_opening
        if instant:
            self.data.ctrl[self._grip_act] = self._grip_goal

    def gripper_target(self) -> float:
        """The commanded opening, 0 (closed) … 1 (open)."""
        return self._grip_goal / self.gripper_max_opening

    def gripper_opening(self) -> float:
        """Measured opening, 0 (closed) … 1 (open): finger_left_joint / gripper_max_opening."""
        return float(min(max(self.data.qpos[self._grip_qadr] / self.gripper_max_opening, 0.0), 1.0))

    def tcp_pose(self) -> np.ndarray:
        """T_BE (4×4) of the ``tcp`` frame, from MuJoCo (to cross-check Pinocchio's FK)."""
        return self._body_pose(self._tcp_body)

    def camera_pose(self) -> np.ndarray:
        """T_BC (4×4) of the optical frame ``camera_optical`` (OpenCV convention), from MuJoCo."""
        return self._body_pose(self._cam_body)

    def _body_pose(self, b: int) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = self.data.xmat[b].reshape(3, 3)
        T[:3, 3] = self.data.xpos[b]
        return T

    # ------------------------------------------------------------------------------------------------
    # Fruits and leaves
    # ------------------------------------------------------------------------------------------------
    def _contacts(self) -> tuple[np.ndarray, np.ndarray]:
        n = self.data.ncon
        c = self.data.contact
        return np.asarray(c.geom1[:n]), np.asarray(c.geom2[:n])

    def fruit_state(self, fruit_id: int) -> FruitState:
        """The fruit now (:class:`FruitState`)."""
        d = self.data
        spec = self._fruit_spec[fruit_id]
        b = self._fruit_body[fruit_id]
        centre = d.xpos[b].copy()
        v = self._fruit_dadr[fruit_id]
        attached = bool(d.eq_active[self._weld[fruit_id]])
        in_bin = bool(np.all(np.abs(centre[:2] - BIN_CENTRE[:2]) < BIN_INNER_HALF) and BIN_CENTRE[2] < centre[2] < BIN_RIM)
        on_ground = (not attached) and (not in_bin) and centre[2] < spec.radius + 0.01
        g1, g2 = self._contacts()
        fg = self._fruit_geom[fruit_id]
        other = np.concatenate([g2[g1 == fg], g1[g2 == fg]])
        fingers = {int(self.model.geom_bodyid[o]) for o in other if self.finger_geom_mask[o]}
        touching_fingers = len(fingers) >= 2
        touching_arm = bool(np.any(self.arm_geom_mask[other] & ~self.finger_geom_mask[other])) if other.size else False
        return FruitState(id=fruit_id, centre=centre, velocity=d.qvel[v:v + 3].copy(), attached=attached,
                          detached_at=self._detached_at[fruit_id], in_bin=in_bin, on_ground=bool(on_ground),
                          touching_fingers=touching_fingers, touching_arm=touching_arm)

    def fruit_in_gripper(self) -> int | None:
        """The fruit both finger pads touch now (the nearest to the tcp if several), else None."""
        held = [i for i in self.fruit_ids if self.fruit_state(i).touching_fingers]
        if not held:
            return None
        tcp = self.tcp_pose()[:3, 3]
        return min(held, key=lambda i: float(np.linalg.norm(self.fruit_centre(i) - tcp)))

    def tcp_fruit_distance(self, fruit_id: int) -> float:
        """Distance from the tcp to the fruit's surface (m; negative inside it): docs/design.md §4's
        approach-success test is this ≤ 0.02 at some point of the attempt."""
        return float(np.linalg.norm(self.tcp_pose()[:3, 3] - self.fruit_centre(fruit_id)) - self.fruit_radius(fruit_id))

    def fruits_in_bin(self) -> list[int]:
        """Ids of the fruits inside the bin."""
        return [i for i in self.fruit_ids if self.fruit_state(i).in_bin]

    def is_attached(self, fruit_id: int) -> bool:
        """Whether the fruit's magnet (weld) is still on."""
        return bool(self.data.eq_active[self._weld[fruit_id]])

    def fruits_attached(self) -> list[int]:
        """Ids of the fruits still on their magnet."""
        return [i for i in self.fruit_ids if self.data.eq_active[self._weld[i]]]

    def fruit_centre(self, fruit_id: int) -> np.ndarray:
        """The fruit's centre now (B, m)."""
        return self.data.xpos[self._fruit_body[fruit_id]].copy()

    def fruit_radius(self, fruit_id: int) -> float:
        """The fruit's radius (m)."""
        return float(self._fruit_spec[fruit_id].radius)

    def fruit_body_axes(self, fruit_id: int) -> tuple[np.ndarray, np.ndarray]:
        """(semi-axes (3, m), orientation R_B (3×3)) of the fruit's body: a sphere's three semi-axes
        are its radius; a randomised look (:mod:`.appearance`) may make it an ellipsoid."""
        radius = self.fruit_radius(fruit_id)
        elongation = self.appearance.fruit_elongation.get(fruit_id, 1.0) if self.appearance else 1.0
        b = self._fruit_body[fruit_id]
        return np.array([radius, radius, radius * elongation]), self.data.xmat[b].reshape(3, 3).copy()

    def fruit_stem_anchor(self, fruit_id: int) -> np.ndarray:
        """Where the stem meets the branch; moves with the fruit once it is off the magnet."""
        spec = self._fruit_spec[fruit_id]
        b = self._fruit_body[fruit_id]
        rel = np.asarray(spec.stem_anchor) - np.asarray(spec.centre)
        return self.data.xpos[b] + self.data.xmat[b].reshape(3, 3) @ rel

    def leaf_angles(self) -> np.ndarray:
        """Flap-hinge angle of every leaf (rad; equals LeafSpec.rest_angle at rest)."""
        return self.data.qpos[self._leaf_qadr].copy()

    def leaf_swing_angles(self) -> np.ndarray:
        """Swing-hinge angle (about the blade normal) of every leaf (rad; 0 at rest)."""
        return self.data.qpos[self._leaf_swing_qadr].copy()

    def leaf_body_id(self, leaf_index: int) -> int:
        """MuJoCo body id of leaf ``leaf_index`` (its index in the layout)."""
        return int(self._leaf_body[leaf_index])

    def fruit_body_id(self, fruit_id: int) -> int:
        """MuJoCo body id of the fruit."""
        return int(self._fruit_body[fruit_id])
