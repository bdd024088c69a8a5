<?xml version="1.0"?>
<!--
  Robossis 3-RRPS fracture-reduction robot (DESIGN.md section 6).

  The published robot's dimensions are not public: every number here is a documented
  assumption (ring radius 0.20 m, rings 0.28 m apart at home, stroke 0.20-0.42 m, revolute
  ranges +-45 deg, spherical cone 40 deg, ratings 1500 N / 80 N m, 10 mm/s / 10 deg/s).
  Replace them with measured values; robot_model validates whatever this file says.

  Deviation from DESIGN.md section 6, which puts the actuated swing axis tangent to the ring:
  with parallel arms at home that makes home an exact singularity (a rotation of the moving
  ring about z moves every ball centre tangentially, which only the passive joints follow;
  inverse condition number 0). With the actuated axis radial, home has an inverse condition
  number of 0.30 and the workspace is symmetric in axial rotation.

  Frames: base = fixed_ring; z along the femur, distally; x towards the rings' open side.
  All joint values zero is the home pose, with the three loops closed.

  URDF is a tree and the robot a closed chain: each arm is a chain from the fixed ring
  (swing: revolute, actuated, axis radial, so it swings the arm tangentially; tilt: revolute,
  passive, axis tangent, intersecting swing's; extend: prismatic, actuated), the moving ring hangs off the fixed ring by a floating joint,
  and the three spherical joints at the moving ring are the <loop_closure> elements at the end,
  which standard URDF parsers skip. Each names the rod link and the point (xyz, rpy) in it,
  the moving-ring link and the matching point in it, and the cone half-angle (rad).

  Inertias: rings are 270-degree arcs (open towards +x) of radius 0.2 m with a 30 mm (radial)
  x 20 mm (axial) section, to first order in the section; arm bodies are solid cylinders;
  the cardan cross a solid cube.
-->
<robot name="robossis">
  <material name="ring"><color rgba="0.75 0.75 0.78 1"/></material>
  <material name="cylinder"><color rgba="0.20 0.35 0.70 1"/></material>
  <material name="rod"><color rgba="0.85 0.85 0.88 1"/></material>
  <link name="fixed_ring">
    <inertial>
      <origin xyz="-0.060021088 0 0" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.0972598606" ixy="0" ixz="0" iyy="0.04889668217" iyz="0" izz="0.1458898761"/>
    </inertial>
    <visual>
      <origin xyz="0.100000 0.173205 0" rpy="0 0 1.047197551"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
      <material name="ring"/>
    </visual>
    <visual>
      <origin xyz="0.000000 0.200000 0" rpy="0 0 1.570796327"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
      <material name="ring"/>
    </visual>
    <visual>
      <origin xyz="-0.100000 0.173205 0" rpy="0 0 2.094395102"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
      <material name="ring"/>
    </visual>
    <visual>
      <origin xyz="-0.173205 0.100000 0" rpy="0 0 2.617993878"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
      <material name="ring"/>
    </visual>
    <visual>
      <origin xyz="-0.200000 0.000000 0" rpy="0 0 3.141592654"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
      <material name="ring"/>
    </visual>
    <visual>
      <origin xyz="-0.173205 -0.100000 0" rpy="0 0 3.665191429"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
      <material name="ring"/>
    </visual>
    <visual>
      <origin xyz="-0.100000 -0.173205 0" rpy="0 0 4.188790205"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
      <material name="ring"/>
    </visual>
    <visual>
      <origin xyz="-0.000000 -0.200000 0" rpy="0 0 4.712388980"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
      <material name="ring"/>
    </visual>
    <visual>
      <origin xyz="0.100000 -0.173205 0" rpy="0 0 5.235987756"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
      <material name="ring"/>
    </visual>
    <collision>
      <origin xyz="0.100000 0.173205 0" rpy="0 0 1.047197551"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.000000 0.200000 0" rpy="0 0 1.570796327"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.100000 0.173205 0" rpy="0 0 2.094395102"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.173205 0.100000 0" rpy="0 0 2.617993878"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.200000 0.000000 0" rpy="0 0 3.141592654"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.173205 -0.100000 0" rpy="0 0 3.665191429"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.100000 -0.173205 0" rpy="0 0 4.188790205"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.000000 -0.200000 0" rpy="0 0 4.712388980"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.100000 -0.173205 0" rpy="0 0 5.235987756"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
    </collision>
  </link>
  <link name="moving_ring">
    <inertial>
      <origin xyz="-0.060021088 0 0" rpy="0 0 0"/>
      <mass value="2.5"/>
      <inertia ixx="0.06078741287" ixy="0" ixz="0" iyy="0.03056042636" iyz="0" izz="0.09118117257"/>
    </inertial>
    <visual>
      <origin xyz="0.100000 0.173205 0" rpy="0 0 1.047197551"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
      <material name="ring"/>
    </visual>
    <visual>
      <origin xyz="0.000000 0.200000 0" rpy="0 0 1.570796327"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
      <material name="ring"/>
    </visual>
    <visual>
      <origin xyz="-0.100000 0.173205 0" rpy="0 0 2.094395102"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
      <material name="ring"/>
    </visual>
    <visual>
      <origin xyz="-0.173205 0.100000 0" rpy="0 0 2.617993878"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
      <material name="ring"/>
    </visual>
    <visual>
      <origin xyz="-0.200000 0.000000 0" rpy="0 0 3.141592654"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
      <material name="ring"/>
    </visual>
    <visual>
      <origin xyz="-0.173205 -0.100000 0" rpy="0 0 3.665191429"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
      <material name="ring"/>
    </visual>
    <visual>
      <origin xyz="-0.100000 -0.173205 0" rpy="0 0 4.188790205"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
      <material name="ring"/>
    </visual>
    <visual>
      <origin xyz="-0.000000 -0.200000 0" rpy="0 0 4.712388980"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
      <material name="ring"/>
    </visual>
    <visual>
      <origin xyz="0.100000 -0.173205 0" rpy="0 0 5.235987756"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
      <material name="ring"/>
    </visual>
    <collision>
      <origin xyz="0.100000 0.173205 0" rpy="0 0 1.047197551"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.000000 0.200000 0" rpy="0 0 1.570796327"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.100000 0.173205 0" rpy="0 0 2.094395102"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.173205 0.100000 0" rpy="0 0 2.617993878"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.200000 0.000000 0" rpy="0 0 3.141592654"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.173205 -0.100000 0" rpy="0 0 3.665191429"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.100000 -0.173205 0" rpy="0 0 4.188790205"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.000000 -0.200000 0" rpy="0 0 4.712388980"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.100000 -0.173205 0" rpy="0 0 5.235987756"/>
      <geometry><box size="0.03 0.104 0.02"/></geometry>
    </collision>
  </link>
  <joint name="moving_ring_float" type="floating">
    <origin xyz="0 0 0.28" rpy="0 0 0"/>
    <parent link="fixed_ring"/>
    <child link="moving_ring"/>
  </joint>
  <link name="arm1_cardan">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="2.666666667e-05" ixy="0" ixz="0" iyy="2.666666667e-05" iyz="0" izz="2.666666667e-05"/>
    </inertial>
    <visual><geometry><box size="0.04 0.04 0.04"/></geometry><material name="ring"/></visual>
  </link>
  <link name="arm1_cylinder">
    <inertial>
      <origin xyz="0 0 0.11" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.003351666667" ixy="0" ixz="0" iyy="0.003351666667" iyz="0" izz="0.00025"/>
    </inertial>
    <visual><origin xyz="0 0 0.11"/><geometry><cylinder radius="0.025" length="0.22"/></geometry><material name="cylinder"/></visual>
    <collision><origin xyz="0 0 0.11"/><geometry><cylinder radius="0.025" length="0.22"/></geometry></collision>
  </link>
  <link name="arm1_rod">
    <inertial>
      <origin xyz="0 0 0.18" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.001679166667" ixy="0" ixz="0" iyy="0.001679166667" iyz="0" izz="2.5e-05"/>
    </inertial>
    <visual><origin xyz="0 0 0.18"/><geometry><cylinder radius="0.01" length="0.2"/></geometry><material name="rod"/></visual>
    <collision><origin xyz="0 0 0.18"/><geometry><cylinder radius="0.01" length="0.2"/></geometry></collision>
  </link>
  <joint name="arm1_swing" type="revolute">
    <origin xyz="0.000000 0.200000 0" rpy="0 0 1.570796326794897"/>
    <parent link="fixed_ring"/>
    <child link="arm1_cardan"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.785398163397448" upper="0.785398163397448" effort="80" velocity="0.174532925199433"/>
  </joint>
  <joint name="arm1_tilt" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="arm1_cardan"/>
    <child link="arm1_cylinder"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.785398163397448" upper="0.785398163397448" effort="0" velocity="0"/>
  </joint>
  <joint name="arm1_extend" type="prismatic">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="arm1_cylinder"/>
    <child link="arm1_rod"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.08" upper="0.14" effort="1500" velocity="0.01"/>
  </joint>
  <link name="arm2_cardan">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="2.666666667e-05" ixy="0" ixz="0" iyy="2.666666667e-05" iyz="0" izz="2.666666667e-05"/>
    </inertial>
    <visual><geometry><box size="0.04 0.04 0.04"/></geometry><material name="ring"/></visual>
  </link>
  <link name="arm2_cylinder">
    <inertial>
      <origin xyz="0 0 0.11" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.003351666667" ixy="0" ixz="0" iyy="0.003351666667" iyz="0" izz="0.00025"/>
    </inertial>
    <visual><origin xyz="0 0 0.11"/><geometry><cylinder radius="0.025" length="0.22"/></geometry><material name="cylinder"/></visual>
    <collision><origin xyz="0 0 0.11"/><geometry><cylinder radius="0.025" length="0.22"/></geometry></collision>
  </link>
  <link name="arm2_rod">
    <inertial>
      <origin xyz="0 0 0.18" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.001679166667" ixy="0" ixz="0" iyy="0.001679166667" iyz="0" izz="2.5e-05"/>
    </inertial>
    <visual><origin xyz="0 0 0.18"/><geometry><cylinder radius="0.01" length="0.2"/></geometry><material name="rod"/></visual>
    <collision><origin xyz="0 0 0.18"/><geometry><cylinder radius="0.01" length="0.2"/></geometry></collision>
  </link>
  <joint name="arm2_swing" type="revolute">
    <origin xyz="-0.200000 0.000000 0" rpy="0 0 3.141592653589793"/>
    <parent link="fixed_ring"/>
    <child link="arm2_cardan"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.785398163397448" upper="0.785398163397448" effort="80" velocity="0.174532925199433"/>
  </joint>
  <joint name="arm2_tilt" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="arm2_cardan"/>
    <child link="arm2_cylinder"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.785398163397448" upper="0.785398163397448" effort="0" velocity="0"/>
  </joint>
  <joint name="arm2_extend" type="prismatic">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="arm2_cylinder"/>
    <child link="arm2_rod"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.08" upper="0.14" effort="1500" velocity="0.01"/>
  </joint>
  <link name="arm3_cardan">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="2.666666667e-05" ixy="0" ixz="0" iyy="2.666666667e-05" iyz="0" izz="2.666666667e-05"/>
    </inertial>
    <visual><geometry><box size="0.04 0.04 0.04"/></geometry><material name="ring"/></visual>
  </link>
  <link name="arm3_cylinder">
    <inertial>
      <origin xyz="0 0 0.11" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.003351666667" ixy="0" ixz="0" iyy="0.003351666667" iyz="0" izz="0.00025"/>
    </inertial>
    <visual><origin xyz="0 0 0.11"/><geometry><cylinder radius="0.025" length="0.22"/></geometry><material name="cylinder"/></visual>
    <collision><origin xyz="0 0 0.11"/><geometry><cylinder radius="0.025" length="0.22"/></geometry></collision>
  </link>
  <link name="arm3_rod">
    <inertial>
      <origin xyz="0 0 0.18" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.001679166667" ixy="0" ixz="0" iyy="0.001679166667" iyz="0" izz="2.5e-05"/>
    </inertial>
    <visual><origin xyz="0 0 0.18"/><geometry><cylinder radius="0.01" length="0.2"/></geometry><material name="rod"/></visual>
    <collision><origin xyz="0 0 0.18"/><geometry><cylinder radius="0.01" length="0.2"/></geometry></collision>
  </link>
  <joint name="arm3_swing" type="revolute">
    <origin xyz="0.000000 -0.200000 0" rpy="0 0 4.71238898038469"/>
    <parent link="fixed_ring"/>
    <child link="arm3_cardan"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.785398163397448" upper="0.785398163397448" effort="80" velocity="0.174532925199433"/>
  </joint>
  <joint name="arm3_tilt" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="arm3_cardan"/>
    <child link="arm3_cylinder"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.785398163397448" upper="0.785398163397448" effort="0" velocity="0"/>
  </joint>
  <joint name="arm3_extend" type="prismatic">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="arm3_cylinder"/>
    <child link="arm3_rod"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.08" upper="0.14" effort="1500" velocity="0.01"/>
  </joint>
  <transmission name="arm1_swing_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="arm1_swing"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="arm1_swing_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="arm1_extend_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="arm1_extend"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="arm1_extend_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="arm2_swing_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="arm2_swing"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="arm2_swing_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="arm2_extend_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="arm2_extend"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="arm2_extend_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="arm3_swing_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="arm3_swing"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="arm3_swing_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="arm3_extend_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="arm3_extend"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="arm3_extend_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <loop_closure name="arm1_ball" type="spherical">
    <parent link="arm1_rod" xyz="0 0 0.28" rpy="0 0 0"/>
    <child link="moving_ring" xyz="0.000000 0.200000 0" rpy="0 0 1.570796326794897"/>
    <limit cone="0.698131700797732"/>
  </loop_closure>
  <loop_closure name="arm2_ball" type="spherical">
    <parent link="arm2_rod" xyz="0 0 0.28" rpy="0 0 0"/>
    <child link="moving_ring" xyz="-0.200000 0.000000 0" rpy="0 0 3.141592653589793"/>
    <limit cone="0.698131700797732"/>
  </loop_closure>
  <loop_closure name="arm3_ball" type="spherical">
    <parent link="arm3_rod" xyz="0 0 0.28" rpy="0 0 0"/>
    <child link="moving_ring" xyz="0.000000 -0.200000 0" rpy="0 0 4.71238898038469"/>
    <limit cone="0.698131700797732"/>
  </loop_closure>
</robot>
