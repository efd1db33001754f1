<?xml version="1.0"?>
<!-- harvest_arm: the 6-DOF harvesting arm of the simulated canopy, with a parallel gripper and a
     wrist RGB-D camera. One description for both MuJoCo (physics) and Pinocchio (kinematics, IK).
     The base is a 0.35 m pedestal (shoulder at 0.45 m), so the canopy's fruits are reached with the
     wrist bent, away from the wrist singularity of a straight forearm.
     Frames (docs/design.md §3): base B = base_link (z up); E = tcp, between the fingertips, z = approach
     axis, fingers open along ±y; camera_optical = the camera frame C in the OpenCV convention
     (x right, y down, z along the optical axis), i.e. the hand-eye calibration T_C^E: 5 cm to the
     -x_E side of the hand and 10 cm behind the tcp, so with x_E pointing down (the reachable way to
     approach a fruit horizontally) the camera looks from above the gripper with the image upright.
     Joint position and velocity limits are here; acceleration and jerk limits (which URDF cannot
     hold) are in arm.yaml beside this file. The gripper opening g in [0, 1] maps to
     finger_left_joint in [0, 0.045] m; finger_right_joint mimics it. -->
<robot name="harvest_arm">
  <mujoco>
    <compiler discardvisual="false" fusestatic="false" balanceinertia="true"/>
  </mujoco>
  <material name="grey"><color rgba="0.7 0.7 0.72 1"/></material>
  <material name="blue"><color rgba="0.2 0.35 0.6 1"/></material>
  <material name="dark"><color rgba="0.15 0.15 0.15 1"/></material>

  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.175" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.009733" ixy="0" ixz="0" iyy="0.009733" iyz="0" izz="0.012800"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.175" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.35"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.175" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.35"/></geometry>
    </collision>
  </link>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.003467" ixy="0" ixz="0" iyy="0.003467" iyz="0" izz="0.003600"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.1"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.1"/></geometry>
    </collision>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0 0 0.20" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.027679" ixy="0" ixz="0" iyy="0.027679" iyz="0" izz="0.002025"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.20" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.4"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.20" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.4"/></geometry>
    </collision>
  </link>
  <link name="link3">
    <inertial>
      <origin xyz="0 0 0.125" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.008412" ixy="0" ixz="0" iyy="0.008412" iyz="0" izz="0.001200"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.25"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.25"/></geometry>
    </collision>
  </link>
  <link name="link4">
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.000912" ixy="0" ixz="0" iyy="0.000912" iyz="0" izz="0.000490"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.1"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.1"/></geometry>
    </collision>
  </link>
  <link name="link5">
    <inertial>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <mass value="0.6"/>
      <inertia ixx="0.000364" ixy="0" ixz="0" iyy="0.000364" iyz="0" izz="0.000368"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.06"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.06"/></geometry>
    </collision>
  </link>
  <link name="link6">
    <inertial>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.000571" ixy="0" ixz="0" iyy="0.000171" iyz="0" izz="0.000608"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <geometry><box size="0.05 0.11 0.04"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <geometry><box size="0.05 0.11 0.04"/></geometry>
    </collision>
  </link>
  <link name="finger_left">
    <inertial>
      <origin xyz="0 0.005 0.04" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="0.000027" ixy="0" ixz="0" iyy="0.000028" iyz="0" izz="0.000002"/>
    </inertial>
    <visual>
      <origin xyz="0 0.005 0.04" rpy="0 0 0"/>
      <geometry><box size="0.02 0.01 0.08"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0.005 0.04" rpy="0 0 0"/>
      <geometry><box size="0.02 0.01 0.08"/></geometry>
    </collision>
  </link>
  <link name="finger_right">
    <inertial>
      <origin xyz="0 -0.005 0.04" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="0.000027" ixy="0" ixz="0" iyy="0.000028" iyz="0" izz="0.000002"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.005 0.04" rpy="0 0 0"/>
      <geometry><box size="0.02 0.01 0.08"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 -0.005 0.04" rpy="0 0 0"/>
      <geometry><box size="0.02 0.01 0.08"/></geometry>
    </collision>
  </link>
  <link name="tcp"/>
  <link name="camera_optical">
    <visual>
      <origin xyz="0 0 -0.01" rpy="0 0 0"/>
      <geometry><box size="0.042 0.042 0.023"/></geometry>
      <material name="dark"/>
    </visual>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0.35" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967" upper="2.967" velocity="2.0" effort="150"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.10" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094" upper="2.094" velocity="2.0" effort="150"/>
  </joint>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0 0.40" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.618" upper="2.618" velocity="2.5" effort="80"/>
  </joint>
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0 0 0.25" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967" upper="2.967" velocity="3.0" effort="30"/>
  </joint>
  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 0 0.10" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094" upper="2.094" velocity="3.0" effort="30"/>
  </joint>
  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0 0.06" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967" upper="2.967" velocity="3.0" effort="20"/>
  </joint>
  <joint name="finger_left_joint" type="prismatic">
    <parent link="link6"/>
    <child link="finger_left"/>
    <origin xyz="0 0 0.04" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.0" upper="0.045" velocity="0.1" effort="40"/>
  </joint>
  <joint name="finger_right_joint" type="prismatic">
    <parent link="link6"/>
    <child link="finger_right"/>
    <origin xyz="0 0 0.04" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0.0" upper="0.045" velocity="0.1" effort="40"/>
    <mimic joint="finger_left_joint" multiplier="1" offset="0"/>
  </joint>
  <joint name="tcp_joint" type="fixed">
    <parent link="link6"/>
    <child link="tcp"/>
    <origin xyz="0 0 0.10" rpy="0 0 0"/>
  </joint>
  <joint name="camera_joint" type="fixed">
    <parent link="tcp"/>
    <child link="camera_optical"/>
    <origin xyz="-0.05 0 -0.10" rpy="0 0 -1.5707963"/>
  </joint>
</robot>
