"""Building the MuJoCo model of the simulated canopy (docs/design.md §7): arm, tree, oranges, bin.

:class:`CanopyModel` builds one MuJoCo model with :class:`mujoco.MjSpec` from the arm's URDF (the one
Pinocchio reads too, named by ``arm.yaml``) and a :class:`~.layout.Layout`, and indexes it; the
running world (:class:`~.world.SimWorld`) is a :class:`CanopyModel` with a state.

- **Arm.** Loaded from ``harvest_arm.urdf`` (its ``<mujoco><compiler discardvisual="false"
  fusestatic="false"/>`` keeps the visual geoms and every link, so the ``tcp`` and ``camera_optical``
  frames exist as bodies). Base fixed at the origin. Each of joint1…joint6 has a position servo plus a
  velocity servo (torque = kp·(q* − q) + kv·(q̇* − q̇), clamped to the URDF effort), joint armature
  and damping; every arm body has ``gravcomp`` so the servos do not sag. The servo gains, armature
  and damping are this simulated drive's, not the arm description's. The gripper is one DOF: a
  position servo on ``finger_left_joint`` (target = g · gripper_max_opening), the joints that
  ``<mimic>`` it coupled by one joint equality each (MuJoCo 4's URDF loader already makes it from
  ``<mimic>``; it is added when a loader does not); the finger joints, their coupling and velocity
  limit come from the URDF through Pinocchio (:func:`harvest_bt.motion.kinematics.gripper_joints`).
  Finger friction 1.5 holds a 0.15 kg fruit against the magnet. No arm self-collision (the arm's
  geoms collide with the tree, fruits, bin and floor only).
- **Wrist camera** ``"wrist"`` on the ``camera_optical`` body: the MuJoCo camera frame is the optical
  frame rotated 180° about x (MuJoCo looks along −z with +y up); intrinsics are exact (MuJoCo's
  focal/principal-pixel camera model, plus the equivalent ``fovy``).
- **Tree.** Trunk and branches are static capsules; leaves are thin ellipsoid blades on two spring
  hinges at their base: the flap hinge of :class:`~.layout.LeafSpec` (``springref`` = rest angle,
  the joint's ``ref`` too, so its angle *is* the blade angle θ) and a swing hinge about the blade
  normal (rest 0), both with the leaf's stiffness and damping, plus gravity compensation. The arm
  and fruits push them aside; they swing back. (With the flap alone, a leaf pushed by the gripper
  wedges against the fruit behind it and knocks it off nearly every time; with both, a straight
  scripted approach to each of the 25 preset fruits knocks off 3 of them — leaf-occluded ones.)
- **Oranges.** Top-level bodies with a free joint (spheres, 0.15 kg) held to the tree by a weld
  equality anchored at the stem anchor — the "magnet" (the world breaks it above the fruit's
  ``pull_force``).
- **Bin.** An open box of static geoms beside the base (inner 0.30 × 0.30 m centred at (0, −0.45), rim
  at 0.30 m).

Physics: implicit-fast integrator, elliptic friction cones, the timestep the caller gives (0.002 s
tested; 1/480 s is as stable and makes step(4) exactly one 120 Hz servo period). The servos are
stiff (kp 600–4000 N·m/rad), as a position-controlled arm is; the velocity servo's gain gives a
damping ratio of 1 with the joint-space inertia at the home configuration. The camera housing is
visual only (it has no collision geom).

Contact groups (contype / conaffinity bits): arm 1, fruits 2, leaves 4, static (tree, bin, floor) 8;
arm ↔ fruits, leaves, static; fruits ↔ everything; leaves ↔ arm, fruits only (never each other or the
branches, so overlapping foliage does not fight); static ↔ arm, fruits.
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np

from harvest_bt.motion.config import ArmConfig, load_arm_config
from harvest_bt.motion.kinematics import gripper_joints

from .home import home_q
from .layout import Layout, leaf_mass
from .appearance import DEFAULT_SKY, Appearance
from .dressing import SceneDressing
from .render import CameraConfig

#: Collision bits.
ARM_BIT, FRUIT_BIT, LEAF_BIT, STATIC_BIT = 1, 2, 4, 8
#: Geom groups: 0 tree/fruits/bin/floor (rendered), 1 arm visuals (rendered), 3 arm collision (hidden).
ARM_COLLISION_GROUP = 3

#: Bin: inner half extents (x, y), centre of its floor, rim height (m).
BIN_CENTRE = np.array([0.0, -0.45, 0.0])
BIN_INNER_HALF = np.array([0.15, 0.15])
BIN_RIM = 0.30
BIN_WALL = 0.01

FRUIT_MASS = 0.15
FRUIT_RGBA = (1.0, 0.48, 0.05, 1.0)

# Per-joint servo and joint parameters (joint1…joint6).
_ARM_KP = np.array([4000.0, 4000.0, 3000.0, 800.0, 800.0, 600.0])   # N·m/rad
_ARM_DAMPRATIO = 1.0                                                  # of the velocity servo gain
_ARM_ARMATURE = np.array([0.25, 0.25, 0.15, 0.04, 0.04, 0.03])        # kg·m² (reflected rotor inertia)
_ARM_DAMPING = np.array([1.0, 1.0, 0.6, 0.1, 0.1, 0.08])              # N·m·s/rad
_FINGER_KP = 600.0      # N/m: ≈ 21 N of grip on a 70 mm fruit (URDF effort caps it at 40 N)
_FINGER_DAMPRATIO = 1.0
_FINGER_ARMATURE = 0.02  # kg
_FINGER_FRICTION = (1.5, 0.01, 0.0001)
_FRUIT_FRICTION = (1.0, 0.005, 0.0001)


def _quat_from_matrix(R: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).reshape(9))
    return q


def _leaf_rgba(i: int) -> tuple[float, float, float, float]:
    # Deterministic shade variation, no RNG: a few greens.
    shades = [(0.16, 0.42, 0.12), (0.20, 0.50, 0.15), (0.13, 0.36, 0.10), (0.24, 0.46, 0.14), (0.18, 0.55, 0.20)]
    r, g, b = shades[i % len(shades)]
    return (r, g, b, 1.0)


class CanopyModel:
    """The compiled MuJoCo model of the canopy for one layout, and where everything is in it.

    Args:
        layout: the arrangement of fruits, leaves and branches.
        arm_config: an :class:`harvest_bt.motion.config.ArmConfig`, a path to ``arm.yaml``, or None
            for the shipped one; it names the URDF, the arm joints, the gripper joint and its travel.
        timestep: physics step (s). 0.002 is the tested value.
        camera: the wrist camera's intrinsics and noise (:class:`~.render.CameraConfig`).
        appearance: a randomised look (:class:`~.appearance.Appearance`: light, sky, colours, fruit
            elongation), or None for the default one. Sizes are the layout's: pass the layout of
            :func:`~.appearance.randomised_layout`.
        dressing: render-frames' render-only dressing (:class:`~.dressing.SceneDressing`: textures,
            materials, shadows, scenery and hard negatives that collide with nothing), or None. The
            physics is the same with or without it.

    Attributes a caller reads: ``model`` (:class:`mujoco.MjModel`), ``spec``, ``layout``,
    ``camera_config``, ``arm_config``, ``urdf``, ``arm_joint_names``, ``gripper_joint``,
    ``gripper_max_opening``, ``timestep``, ``arm_lower``/``arm_upper`` (the URDF's joint limits, as
    MuJoCo compiled them), ``arm_kp``/``arm_kv`` (servo gains), ``camera_id``/``camera_name``,
    ``fruit_ids``, and the per-geom lookups ``geom_fruit_id``, ``leaf_geom_mask``,
    ``branch_geom_mask``, ``arm_geom_mask``, ``finger_geom_mask``.
    """

    def __init__(self, layout: Layout, arm_config: ArmConfig | str | Path | None = None, timestep: float = 0.002,
                 camera: CameraConfig | None = None, appearance: Appearance | None = None,
                 dressing: SceneDressing | None = None) -> None:
        self.layout = layout
        self.appearance = appearance
        self.dressing = dressing
        self.camera_config = camera if camera is not None else CameraConfig()
        config = arm_config if isinstance(arm_config, ArmConfig) else load_arm_config(arm_config)
        self.arm_config = config
        self.urdf = Path(config.urdf)
        self.arm_joint_names = list(config.arm_joints)
        self.gripper_joint = str(config.gripper_joint)
        self.gripper_max_opening = float(config.gripper_max_opening)
        self.timestep = float(timestep)
        self.spec = self._build_spec()
        self.model = self.spec.compile()
        self._index()

    def _build_spec(self) -> mujoco.MjSpec:
        spec = mujoco.MjSpec.from_file(str(self.urdf))
        spec.modelname = "harvest_canopy"
        spec.compiler.degree = False
        opt = spec.option
        opt.timestep = self.timestep
        opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        opt.impratio = 5.0
        cam = self.camera_config
        vis = spec.visual
        vis.global_.offwidth = max(640, int(cam.width))
        vis.global_.offheight = max(480, int(cam.height))
        vis.quality.offsamples = 0  # no MSAA: segmentation ids must not be blended at edges
        spec.stat.extent = 2.0
        spec.stat.center = [0.5, 0.0, 0.5]
        vis.map.znear = 0.01 / spec.stat.extent   # GL near plane 1 cm: the camera's own housing is culled
        vis.map.zfar = 4.0 / spec.stat.extent     # GL far plane 4 m, beyond the camera's range
        look = self.appearance
        vis.headlight.ambient = list(look.headlight_ambient) if look else [0.35, 0.35, 0.35]
        vis.headlight.diffuse = list(look.headlight_diffuse) if look else [0.45, 0.45, 0.45]
        vis.headlight.specular = [0.05, 0.05, 0.05]

        sky = (look.sky_rgb1, look.sky_rgb2) if look else DEFAULT_SKY
        spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                         builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, rgb1=list(sky[0]),
                         rgb2=list(sky[1]), width=64, height=64)
        wb = spec.worldbody
        wb.add_light(name="sun", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, pos=[0.0, 0.0, 3.0],
                     dir=list(look.sun_dir) if look else [0.35, 0.15, -1.0],
                     diffuse=list(look.sun_diffuse) if look else [0.55, 0.55, 0.52], specular=[0.1, 0.1, 0.1],
                     castshadow=False)
        wb.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3.0, 3.0, 0.05],
                    rgba=list(look.floor_rgba) if look else [0.55, 0.55, 0.52, 1.0], contype=STATIC_BIT, conaffinity=ARM_BIT | FRUIT_BIT,
                    friction=[0.8, 0.005, 0.0001])

        self._configure_arm(spec)
        self._add_bin(spec)
        self._add_tree(spec)
        self._add_fruits(spec)
        if self.dressing is not None:
            self.dressing.apply(spec)   # last: the dressing's body and geoms come after the canopy's
        return spec

    def _configure_arm(self, spec: mujoco.MjSpec) -> None:
        gripper = gripper_joints(self.urdf, self.gripper_joint)
        mimics, self._finger_velocity_limit = dict(gripper.mimics), gripper.velocity_limit
        finger_joints = {self.gripper_joint, *mimics}
        arm_bodies = {b.name for b in spec.bodies if b.name != "world"}
        finger_bodies = {b.name for b in spec.bodies if any(j.name in finger_joints for j in b.joints)}
        for b in spec.bodies:
            if b.name not in arm_bodies:
                continue
            b.gravcomp = 1.0
            for g in b.geoms:
                if g.contype == 0 and g.conaffinity == 0:
                    continue  # visual
                g.group = ARM_COLLISION_GROUP
                g.contype = ARM_BIT
                g.conaffinity = FRUIT_BIT | LEAF_BIT | STATIC_BIT
                if b.name in finger_bodies:  # the finger pads
                    g.friction = list(_FINGER_FRICTION)
                    g.condim = 4
                    g.priority = 1
        self._arm_body_names = sorted(arm_bodies)
        self._finger_body_names = sorted(finger_bodies)

        for i, name in enumerate(self.arm_joint_names):
            j = spec.joint(name)
            j.armature = float(_ARM_ARMATURE[i])
            j.damping = [float(_ARM_DAMPING[i]), 0.0, 0.0]
            a = spec.add_actuator(name=f"{name}_pos", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            a.set_to_position(kp=float(_ARM_KP[i]), kv=0.0)
            a.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
            a.ctrlrange = list(j.range)
            # Velocity servo; its gain is set after compiling, from the joint-space inertia at home.
            v = spec.add_actuator(name=f"{name}_vel", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            v.set_to_velocity(kv=1.0)
        fj = spec.joint(self.gripper_joint)
        fj.armature = _FINGER_ARMATURE
        fj.damping = [1.0, 0.0, 0.0]
        g = spec.add_actuator(name="gripper", target=self.gripper_joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        g.set_to_position(kp=_FINGER_KP, kv=0.0)
        g.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        g.ctrlrange = [0.0, self.gripper_max_opening]
        # The mimic joint(s) follow the gripper joint as the URDF says (here: one to one).
        self._mimic_joints = []
        for name, (multiplier, offset) in mimics.items():
            j = spec.joint(name)
            j.armature = _FINGER_ARMATURE
            j.damping = [1.0, 0.0, 0.0]
            # MuJoCo 4's URDF loader turns <mimic> into this joint equality; older ones drop it.
            # Either way exactly one equality couples the finger to the gripper joint.
            eq = next((e for e in spec.equalities if e.type == mujoco.mjtEq.mjEQ_JOINT
                       and e.name1 == name and e.name2 == self.gripper_joint), None)
            if eq is None:
                eq = spec.add_equality(type=mujoco.mjtEq.mjEQ_JOINT, objtype=mujoco.mjtObj.mjOBJ_JOINT,
                                       name1=name, name2=self.gripper_joint)
            eq.name = f"{name}_mimic"
            eq.data = [offset, multiplier, 0.0, 0.0, 0.0, 0, 0, 0, 0, 0, 0, 0]  # q = offset + multiplier·q_g
            eq.solref = [0.005, 1.0]
            eq.active = True
            self._mimic_joints.append(name)
        self._mimic_coef = dict(mimics)
        # Wrist camera on the optical frame: MuJoCo camera = optical frame rotated 180° about x.
        cam = self.camera_config
        body = spec.body("camera_optical")
        c = body.add_camera(name="wrist", pos=[0.0, 0.0, 0.0], quat=[0.0, 1.0, 0.0, 0.0])
        c.fovy = cam.fovy
        c.resolution = [int(cam.width), int(cam.height)]
        c.sensor_size = [cam.width * 1e-5, cam.height * 1e-5]
        c.focal_pixel = [cam.fx, cam.fy]
        c.principal_pixel = [(cam.width - 1) / 2.0 - cam.cx, (cam.height - 1) / 2.0 - cam.cy]
        spec.body("tcp").add_site(name="tcp", size=[0.004, 0.004, 0.004], group=5)

    def _add_bin(self, spec: mujoco.MjSpec) -> None:
        wb = spec.worldbody
        bx, by = BIN_CENTRE[:2]
        hx, hy = BIN_INNER_HALF
        t = BIN_WALL
        rgba = [0.25, 0.35, 0.55, 1.0]
        kw = dict(type=mujoco.mjtGeom.mjGEOM_BOX, rgba=rgba, contype=STATIC_BIT, conaffinity=ARM_BIT | FRUIT_BIT,
                  friction=[0.8, 0.005, 0.0001])
        wb.add_geom(name="bin_floor", size=[hx + 2 * t, hy + 2 * t, t / 2], pos=[bx, by, t / 2], **kw)
        h = BIN_RIM / 2
        wb.add_geom(name="bin_wall_xp", size=[t / 2, hy + 2 * t, h], pos=[bx + hx + t / 2, by, h], **kw)
        wb.add_geom(name="bin_wall_xn", size=[t / 2, hy + 2 * t, h], pos=[bx - hx - t / 2, by, h], **kw)
        wb.add_geom(name="bin_wall_yp", size=[hx, t / 2, h], pos=[bx, by + hy + t / 2, h], **kw)
        wb.add_geom(name="bin_wall_yn", size=[hx, t / 2, h], pos=[bx, by - hy - t / 2, h], **kw)

    def _add_tree(self, spec: mujoco.MjSpec) -> None:
        wb = spec.worldbody
        look = self.appearance
        bark = list(look.bark_rgba) if look else [0.40, 0.27, 0.15, 1.0]
        static = dict(contype=STATIC_BIT, conaffinity=ARM_BIT | FRUIT_BIT, friction=[0.8, 0.005, 0.0001])
        t = self.layout.trunk
        wb.add_geom(name="trunk", type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[*t.p0, *t.p1], size=[t.radius, 0, 0],
                    rgba=bark, **static)
        for i, b in enumerate(self.layout.branches):
            wb.add_geom(name=f"branch_{i}", type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[*b.p0, *b.p1],
                        size=[b.radius, 0, 0], rgba=bark, **static)
        for i, leaf in enumerate(self.layout.leaves):
            body = wb.add_body(name=f"leaf_{i}", pos=list(leaf.hinge_pos),
                               quat=list(_quat_from_matrix(leaf.rest_rotation())))
            body.gravcomp = 1.0
            length, width, thick = leaf.size
            # Flap hinge (LeafSpec.hinge_axis = body y): ref = springref = rest angle, so qpos is the
            # blade angle θ of LeafSpec. Swing hinge (the blade normal = body z): rest 0. The second
            # DOF (a petiole bends both ways) lets a blade pressed onto a fruit slide off its curved
            # surface instead of wedging between the gripper and the fruit.
            j = body.add_joint(name=f"leaf_{i}_hinge", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0.0, 1.0, 0.0],
                               pos=[0.0, 0.0, 0.0])
            j.ref = float(leaf.rest_angle)
            j.springref = float(leaf.rest_angle)
            j.range = [float(leaf.rest_angle) - 1.5, float(leaf.rest_angle) + 1.5]
            j2 = body.add_joint(name=f"leaf_{i}_swing", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0.0, 0.0, 1.0],
                                pos=[0.0, 0.0, 0.0])
            j2.range = [-1.2, 1.2]
            for jj in (j, j2):
                jj.stiffness = [float(leaf.stiffness), 0.0, 0.0]  # MuJoCo 4: linear + polynomial coefficients
                jj.damping = [float(leaf.damping), 0.0, 0.0]
                jj.armature = 2e-6
                jj.limited = mujoco.mjtLimited.mjLIMITED_TRUE
            body.add_geom(name=f"leaf_{i}", type=mujoco.mjtGeom.mjGEOM_ELLIPSOID,
                          size=[length / 2, width / 2, thick / 2], pos=[length / 2, 0.0, 0.0],
                          mass=leaf_mass(leaf.size),
                          rgba=list(look.leaf_rgba[i] if look and i < len(look.leaf_rgba) else _leaf_rgba(i)), contype=LEAF_BIT,
                          conaffinity=ARM_BIT | FRUIT_BIT, friction=[0.5, 0.005, 0.0001])

    def _add_fruits(self, spec: mujoco.MjSpec) -> None:
        wb = spec.worldbody
        look = self.appearance
        for f in self.layout.fruits:
            body = wb.add_body(name=f"fruit_{f.id}", pos=list(f.centre))
            body.add_freejoint(name=f"fruit_{f.id}_free")
            elongation = look.fruit_elongation.get(f.id, 1.0) if look else 1.0
            shape = (dict(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[f.radius, 0, 0]) if elongation == 1.0 else
                     dict(type=mujoco.mjtGeom.mjGEOM_ELLIPSOID, size=[f.radius, f.radius, f.radius * elongation]))
            body.add_geom(name=f"fruit_{f.id}", **shape,
                          mass=FRUIT_MASS, rgba=list(look.fruit_rgba.get(f.id, FRUIT_RGBA) if look else FRUIT_RGBA),
                          contype=FRUIT_BIT,
                          conaffinity=ARM_BIT | FRUIT_BIT | LEAF_BIT | STATIC_BIT, condim=4,
                          friction=list(_FRUIT_FRICTION))
            anchor_rel = np.asarray(f.stem_anchor) - np.asarray(f.centre)
            top = anchor_rel / max(np.linalg.norm(anchor_rel), 1e-9) * f.radius * 0.9
            body.add_geom(name=f"fruit_{f.id}_stem", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                          fromto=[*top, *anchor_rel], size=[0.0025, 0, 0], rgba=[0.30, 0.38, 0.12, 1.0],
                          contype=0, conaffinity=0, density=0.0)
            # The magnet: weld fruit (body1) to the world (body2) at the stem anchor. eq data = anchor in
            # body2's frame (3), the matching point in body1's frame (3), relative quat (4), torquescale.
            spec.add_equality(name=f"magnet_{f.id}", type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_BODY,
                              name1=f"fruit_{f.id}", name2="world",
                              data=[*f.stem_anchor, *anchor_rel, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0],
                              solref=[0.01, 1.0])

    # ------------------------------------------------------------------------------------------------
    # Indexing
    # ------------------------------------------------------------------------------------------------
    def _index(self) -> None:
        m = self.model
        name = lambda objtype, i: mujoco.mj_id2name(m, objtype, i)  # noqa: E731
        jid = [m.joint(n).id for n in self.arm_joint_names]
        self._arm_jid = np.array(jid)
        self._arm_qadr = m.jnt_qposadr[jid].copy()
        self._arm_dadr = m.jnt_dofadr[jid].copy()
        self._arm_pos_act = np.array([m.actuator(f"{n}_pos").id for n in self.arm_joint_names])
        self._arm_vel_act = np.array([m.actuator(f"{n}_vel").id for n in self.arm_joint_names])
        self.arm_lower = m.jnt_range[jid, 0].copy()
        self.arm_upper = m.jnt_range[jid, 1].copy()
        self._grip_act = m.actuator("gripper").id
        gj = m.joint(self.gripper_joint).id
        self._grip_qadr = int(m.jnt_qposadr[gj])
        self._finger_dadr = [int(m.jnt_dofadr[gj])] + [int(m.jnt_dofadr[m.joint(n).id]) for n in self._mimic_joints]
        self._finger_qadr = [self._grip_qadr] + [int(m.jnt_qposadr[m.joint(n).id]) for n in self._mimic_joints]
        self._tcp_body = m.body("tcp").id
        self._cam_body = m.body("camera_optical").id
        self.camera_id = m.camera("wrist").id
        self.camera_name = "wrist"

        # Velocity-servo gains from the joint-space inertia at the home configuration (damping ratio
        # _ARM_DAMPRATIO).
        d = mujoco.MjData(m)
        d.qpos[self._arm_qadr] = home_q()
        mujoco.mj_forward(m, d)
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        inertia = M[self._arm_dadr, self._arm_dadr]
        kv = 2.0 * _ARM_DAMPRATIO * np.sqrt(_ARM_KP * inertia)
        for a, k in zip(self._arm_vel_act, kv):
            m.actuator_gainprm[a, 0] = k
            m.actuator_biasprm[a, 2] = -k
        self.arm_kp = _ARM_KP.copy()
        self.arm_kv = kv
        fm = M[self._finger_dadr[0], self._finger_dadr[0]] * (1 + len(self._mimic_joints))
        kvf = 2.0 * _FINGER_DAMPRATIO * math.sqrt(_FINGER_KP * fm)
        m.actuator_gainprm[self._grip_act, 0] = _FINGER_KP
        m.actuator_biasprm[self._grip_act, 1] = -_FINGER_KP
        m.actuator_biasprm[self._grip_act, 2] = -kvf

        # Geom classification.
        ng = m.ngeom
        self.geom_fruit_id = np.full(ng, -1, dtype=np.int32)   # fruit id of the fruit's sphere geom
        self.leaf_geom_mask = np.zeros(ng, dtype=bool)
        self.branch_geom_mask = np.zeros(ng, dtype=bool)       # branches and trunk
        self.arm_geom_mask = np.zeros(ng, dtype=bool)          # arm collision geoms (not visuals)
        self.finger_geom_mask = np.zeros(ng, dtype=bool)       # finger pads (collision)
        arm_bodies = {m.body(n).id for n in self._arm_body_names}
        finger_bodies = {m.body(n).id for n in self._finger_body_names}
        fruit_ids = {f"fruit_{f.id}": f.id for f in self.layout.fruits}
        for g in range(ng):
            gname = name(mujoco.mjtObj.mjOBJ_GEOM, g) or ""
            b = int(m.geom_bodyid[g])
            if gname in fruit_ids:
                self.geom_fruit_id[g] = fruit_ids[gname]
            elif gname.startswith("leaf_"):
                self.leaf_geom_mask[g] = True
            elif gname == "trunk" or gname.startswith("branch_"):
                self.branch_geom_mask[g] = True
            elif b in arm_bodies and m.geom_contype[g] != 0:
                self.arm_geom_mask[g] = True
                if b in finger_bodies:
                    self.finger_geom_mask[g] = True
        self.fruit_ids = [f.id for f in self.layout.fruits]
        self._fruit_body = {f.id: m.body(f"fruit_{f.id}").id for f in self.layout.fruits}
        self._fruit_geom = {f.id: m.geom(f"fruit_{f.id}").id for f in self.layout.fruits}
        self._fruit_qadr = {f.id: int(m.jnt_qposadr[m.joint(f"fruit_{f.id}_free").id]) for f in self.layout.fruits}
        self._fruit_dadr = {f.id: int(m.jnt_dofadr[m.joint(f"fruit_{f.id}_free").id]) for f in self.layout.fruits}
        self._fruit_spec = {f.id: f for f in self.layout.fruits}
        self._weld = {f.id: m.equality(f"magnet_{f.id}").id for f in self.layout.fruits}
        self._weld_ids = np.array([self._weld[i] for i in self.fruit_ids], dtype=np.int64)
        self._weld_pull = np.array([self._fruit_spec[i].pull_force for i in self.fruit_ids])
        self._weld_fruit = np.full(m.neq, -1, dtype=np.int64)   # equality id -> fruit id
        self._weld_index = np.full(m.neq, -1, dtype=np.int64)   # equality id -> index in fruit_ids
        for k, i in enumerate(self.fruit_ids):
            self._weld_fruit[self._weld[i]] = i
            self._weld_index[self._weld[i]] = k
        self._xyz = np.arange(3)
        nl = len(self.layout.leaves)
        self._leaf_jid = np.array([m.joint(f"leaf_{i}_hinge").id for i in range(nl)], dtype=int)
        self._leaf_swing_jid = np.array([m.joint(f"leaf_{i}_swing").id for i in range(nl)], dtype=int)
        self._leaf_qadr = m.jnt_qposadr[self._leaf_jid].copy() if nl else np.zeros(0, int)
        self._leaf_swing_qadr = m.jnt_qposadr[self._leaf_swing_jid].copy() if nl else np.zeros(0, int)
        self._leaf_body = np.array([m.body(f"leaf_{i}").id for i in range(len(self.layout.leaves))], dtype=int)
