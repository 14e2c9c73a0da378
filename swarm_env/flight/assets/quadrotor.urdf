<?xml version="1.0"?>
<!--
  Intel Aero-class quadrotor for swarm_env (our own model, not a vendor file).

  One rigid link: PyBullet only integrates the base; rotor thrusts are turned into one force and one
  torque on it by swarm_env.flight.mixer, so rotors need no links or joints (their geometry is in the
  visual/collision shapes below and their physics in <rotor_model>).

  Mass and inertia, X configuration, 360 mm motor-to-motor diagonal (arm 0.18 m):
    core (flight controller, compute board, battery): 0.80 kg box 0.16 x 0.10 x 0.08 m
    4 motors + props: 0.07 kg each, point masses at (+-0.1273, +-0.1273, 0)
    4 arms: 0.03 kg each, thin rods 0.18 m from the centre along the diagonals
    total 1.20 kg;  Ixx = 0.001093 + 0.004536 + 0.000648 = 0.006277 kg m^2
                    Iyy = 0.002133 + 0.004536 + 0.000648 = 0.007317 kg m^2
                    Izz = 0.002373 + 0.009072 + 0.001296 = 0.012741 kg m^2
  Rotors (9-inch class): T = k_f w^2 with k_f = 5.37e-6 N/(rad/s)^2 and w_max = 1100 rad/s, so
  T_max = 6.5 N per rotor and thrust/weight = 2.2; yaw reaction torque k_m w^2 with
  k_m / k_f = 0.016 m; first-order motor lag 30 ms.
  Airframe drag F = -c (1 + |v|) v with c = 0.10 N s/m (0.2 N at 1 m/s): PyBullet's multibody
  linear damping has exactly this form (force m d (1 + |v|) v), so it is applied by the engine with
  linearDamping = c / m.
-->
<robot name="swarm_env_quadrotor">
  <rotor_model
      arm_length_m="0.18"
      thrust_coeff_n_per_radps2="5.37e-6"
      torque_coeff_nm_per_radps2="8.592e-8"
      max_rotor_speed_radps="1100.0"
      motor_time_constant_s="0.03"
      drag_coeff_n_s_per_m="0.10"
      spin_directions="1 1 -1 -1"/>

  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.20"/>
      <inertia ixx="0.006277" ixy="0" ixz="0" iyy="0.007317" iyz="0" izz="0.012741"/>
    </inertial>

    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.16 0.10 0.08"/></geometry>
      <material name="aero_blue"><color rgba="0.10 0.30 0.70 1.0"/></material>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0.7854"/>
      <geometry><box size="0.36 0.02 0.02"/></geometry>
      <material name="arm_grey"><color rgba="0.25 0.25 0.25 1.0"/></material>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 -0.7854"/>
      <geometry><box size="0.36 0.02 0.02"/></geometry>
      <material name="arm_grey"><color rgba="0.25 0.25 0.25 1.0"/></material>
    </visual>
    <!-- rotor discs, order as in the mixer: front-right, rear-left, front-left, rear-right -->
    <visual>
      <origin xyz="0.1273 -0.1273 0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.115" length="0.005"/></geometry>
      <material name="prop"><color rgba="0.8 0.8 0.8 0.5"/></material>
    </visual>
    <visual>
      <origin xyz="-0.1273 0.1273 0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.115" length="0.005"/></geometry>
      <material name="prop"><color rgba="0.8 0.8 0.8 0.5"/></material>
    </visual>
    <visual>
      <origin xyz="0.1273 0.1273 0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.115" length="0.005"/></geometry>
      <material name="prop"><color rgba="0.8 0.8 0.8 0.5"/></material>
    </visual>
    <visual>
      <origin xyz="-0.1273 -0.1273 0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.115" length="0.005"/></geometry>
      <material name="prop"><color rgba="0.8 0.8 0.8 0.5"/></material>
    </visual>

    <!-- collision: one box around core, arms and rotor discs (0.59 m span, 0.10 m tall); a single
         convex shape keeps contact generation cheap and is conservative for drone-drone contact -->
    <collision>
      <origin xyz="0 0 0.005" rpy="0 0 0"/>
      <geometry><box size="0.59 0.59 0.10"/></geometry>
    </collision>
  </link>
</robot>
