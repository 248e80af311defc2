<?xml version="1.0"?>
<!--
  fitarm: fitbench's default 7-DoF arm, written for fitbench (not a copy of any vendor file).

  Kinematic structure and magnitudes are those of the PR2's right arm
  (example-robot-data pr2_description/urdf/pr2.urdf, joints r_shoulder_pan_joint ...
  r_wrist_roll_joint): joint origins, axes, position limits, efforts, velocities, damping,
  masses and inertias are taken from there unless a comment says otherwise.
  Collision geometry is primitive (boxes, cylinders, spheres) sized to the PR2 meshes.

  Frames: `base` is the robot base on the table: a table at z = 0 in this frame; the shoulder pan
  joint sits 0.45 m above it (the PR2 torso is fixed, so there is no torso lift joint).
  Units: m, rad, kg, kg m^2, N m, rad/s, N m s/rad.

  Inertia margin: a physics engine stepping at 1 kHz is unstable with very small inertias, so no
  link is lighter than 0.1 kg and every wrist principal moment is at least 1e-3 kg m^2. Where the
  PR2 value is smaller, 1e-3 kg m^2 is added to each diagonal entry (an armature-like margin;
  adding the same constant to all three keeps the tensor physically valid). Such entries are
  marked "+1e-3 margin".
-->
<robot name="fitarm">

  <!-- Static base: a torso block behind and left of the shoulder (the PR2 torso_lift_link is
       about 0.3 m deep). Its inertial is nominal (the base never moves; nothing uses it). -->
  <link name="base">
    <inertial>
      <origin xyz="0.1 0.1 0.4"/>
      <mass value="20.0"/>
      <inertia ixx="1.0" ixy="0" ixz="0" iyy="1.0" iyz="0" izz="1.0"/>
    </inertial>
    <collision>
      <!-- x in [-0.10, 0.10], y in [0.00, 0.50], z in [0.10, 0.80]: behind and left of the shoulder -->
      <origin xyz="0.0 0.25 0.45"/>
      <geometry><box size="0.2 0.5 0.7"/></geometry>
    </collision>
  </link>

  <!-- PR2 r_shoulder_pan_joint: axis z, limits, effort 30, velocity 2.088, damping 10.
       Origin: placed (0.2, -0.1, 0.45) in the base so the table workspace x in [0.35, 0.85],
       y in [-0.45, 0.25] is reachable palm-down (PR2: 0 -0.188 0 from torso_lift_link). -->
  <joint name="shoulder_pan_joint" type="revolute">
    <origin xyz="0.2 -0.1 0.45" rpy="0 0 0"/>
    <parent link="base"/>
    <child link="shoulder_pan_link"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.2853981634" upper="0.714601836603" effort="30" velocity="2.088"/>
    <dynamics damping="10.0"/>
  </joint>

  <!-- PR2 r_shoulder_pan_link: 25.8 kg (it carries the shoulder motors). -->
  <link name="shoulder_pan_link">
    <inertial>
      <origin xyz="-0.001201 0.024513 -0.098231"/>
      <mass value="25.799322"/>
      <inertia ixx="0.866179142480" ixy="-0.06086507933" ixz="-0.12118061183"
               iyy="0.87421714893" iyz="-0.05886609911" izz="0.27353821674"/>
    </inertial>
    <collision>
      <!-- the PR2 shoulder_pan.stl is about 0.2 m wide and hangs 0.25 m below the joint -->
      <origin xyz="0 0 -0.1"/>
      <geometry><cylinder radius="0.1" length="0.3"/></geometry>
    </collision>
  </link>

  <!-- PR2 r_shoulder_lift_joint: 0.1 m along x from the pan joint, axis y. -->
  <joint name="shoulder_lift_joint" type="revolute">
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
    <parent link="shoulder_pan_link"/>
    <child link="shoulder_lift_link"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.5236" upper="1.3963" effort="30" velocity="2.082"/>
    <dynamics damping="10.0"/>
  </joint>

  <!-- PR2 r_shoulder_lift_link. -->
  <link name="shoulder_lift_link">
    <inertial>
      <origin xyz="0.02195 -0.02664 -0.03127"/>
      <mass value="2.74988"/>
      <inertia ixx="0.02105584615" ixy="0.00496704022" ixz="-0.00194808955"
               iyy="0.02127223737" iyz="0.00110425490" izz="0.01975753814"/>
    </inertial>
    <collision>
      <geometry><sphere radius="0.08"/></geometry>
    </collision>
  </link>

  <!-- PR2 r_upper_arm_roll_joint: axis x, limits -3.9 .. 0.8, effort 30, velocity 3.27. -->
  <joint name="upper_arm_roll_joint" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="shoulder_lift_link"/>
    <child link="upper_arm_roll_link"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.9" upper="0.8" effort="30" velocity="3.27"/>
    <dynamics damping="0.1"/>
  </joint>

  <!-- PR2 r_upper_arm_roll_link: a 0.1 kg dummy in the PR2 (inertia 0.01); 1e-3 here. -->
  <link name="upper_arm_roll_link">
    <inertial>
      <mass value="0.1"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
  </link>

  <!-- PR2 r_upper_arm_joint (fixed): the upper arm proper. -->
  <joint name="upper_arm_joint" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="upper_arm_roll_link"/>
    <child link="upper_arm_link"/>
  </joint>

  <!-- PR2 r_upper_arm_link: 6.0 kg, 0.4 m long (elbow at x = 0.4). -->
  <link name="upper_arm_link">
    <inertial>
      <origin xyz="0.21398 -0.01621 -0.0002"/>
      <mass value="6.01769"/>
      <inertia ixx="0.01537748957" ixy="0.00375711247" ixz="-0.00070852914"
               iyy="0.0747367044" iyz="-0.0001793645" izz="0.07608763307"/>
    </inertial>
    <collision>
      <!-- x in [0.06, 0.34]: clear of the shoulder sphere and the elbow -->
      <origin xyz="0.2 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.06" length="0.28"/></geometry>
    </collision>
  </link>

  <!-- PR2 r_elbow_flex_joint: 0.4 m along the upper arm, axis y, -2.3213 .. 0. -->
  <joint name="elbow_flex_joint" type="revolute">
    <origin xyz="0.4 0 0" rpy="0 0 0"/>
    <parent link="upper_arm_link"/>
    <child link="elbow_flex_link"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.3213" upper="0.0" effort="30" velocity="3.3"/>
    <dynamics damping="1.0"/>
  </joint>

  <!-- PR2 r_elbow_flex_link. -->
  <link name="elbow_flex_link">
    <inertial>
      <origin xyz="0.01014 0.00032 -0.01211"/>
      <mass value="1.90327"/>
      <inertia ixx="0.00346541989" ixy="0.00004066825" ixz="0.00043171614"
               iyy="0.00441606455" iyz="-0.00003968914" izz="0.00359156824"/>
    </inertial>
    <collision>
      <geometry><sphere radius="0.055"/></geometry>
    </collision>
  </link>

  <!-- PR2 r_forearm_roll_joint: axis x, effort 30, velocity 3.6. The PR2's is continuous; it is
       bounded to [-pi, pi] here so samplers and the simulator's joint limits are finite. -->
  <joint name="forearm_roll_joint" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="elbow_flex_link"/>
    <child link="forearm_roll_link"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="30" velocity="3.6"/>
    <dynamics damping="0.1"/>
  </joint>

  <!-- PR2 r_forearm_roll_link: 0.1 kg dummy (inertia 0.01 in the PR2); 1e-3 here. -->
  <link name="forearm_roll_link">
    <inertial>
      <mass value="0.1"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
  </link>

  <!-- PR2 r_forearm_joint (fixed). -->
  <joint name="forearm_joint" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="forearm_roll_link"/>
    <child link="forearm_link"/>
  </joint>

  <!-- PR2 r_forearm_link: 2.6 kg, 0.321 m to the wrist. -->
  <link name="forearm_link">
    <inertial>
      <origin xyz="0.18791 -0.00017 -0.00912"/>
      <mass value="2.57968"/>
      <inertia ixx="0.00364857222" ixy="0.00005215877" ixz="0.00071534842"
               iyy="0.01507736897" iyz="-0.00001310770" izz="0.01659310749"/>
    </inertial>
    <collision>
      <!-- x in [0.06, 0.27]: clear of the elbow sphere and the wrist -->
      <origin xyz="0.165 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.21"/></geometry>
    </collision>
  </link>

  <!-- PR2 r_wrist_flex_joint: 0.321 m along the forearm, axis y, -2.094 .. 0, effort 10. -->
  <joint name="wrist_flex_joint" type="revolute">
    <origin xyz="0.321 0 0" rpy="0 0 0"/>
    <parent link="forearm_link"/>
    <child link="wrist_flex_link"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094" upper="0.0" effort="10" velocity="3.078"/>
    <dynamics damping="0.1"/>
  </joint>

  <!-- PR2 r_wrist_flex_link: 0.614 kg; moments 6.5e-4, 2.0e-4, 6.4e-4 +1e-3 margin. -->
  <link name="wrist_flex_link">
    <inertial>
      <origin xyz="-0.00157 0.0 -0.00075"/>
      <mass value="0.61402"/>
      <inertia ixx="0.00165165722" ixy="0.00000028864" ixz="0.00000303477"
               iyy="0.00119824443" iyz="-0.00000022645" izz="0.00164450498"/>
    </inertial>
    <collision>
      <geometry><sphere radius="0.045"/></geometry>
    </collision>
  </link>

  <!-- PR2 r_wrist_roll_joint: axis x, effort 10, velocity 3.6; continuous in the PR2, bounded to
       [-pi, pi] here (see the forearm roll). -->
  <joint name="wrist_roll_joint" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="wrist_flex_link"/>
    <child link="wrist_roll_link"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="10" velocity="3.6"/>
    <dynamics damping="0.1"/>
  </joint>

  <!-- PR2 r_wrist_roll_link: 0.1 kg dummy (inertia 0.01 in the PR2); 1e-3 here. -->
  <link name="wrist_roll_link">
    <inertial>
      <mass value="0.1"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
  </link>

  <!-- The palm: 0.12 m along x from the wrist roll joint, where the grasped part is held
       (between the PR2's r_gripper_palm_link and its tool frame at 0.18 m). -->
  <joint name="palm_joint" type="fixed">
    <origin xyz="0.12 0 0" rpy="0 0 0"/>
    <parent link="wrist_roll_link"/>
    <child link="palm"/>
  </joint>

  <!-- The whole PR2 gripper lumped: r_gripper_palm_link 0.580 kg (centre 0.066 m from the wrist)
       plus the two fingers 0.171 + 0.174 kg and the two finger tips 0.044 + 0.044 kg, about
       1.01 kg with its centre 0.091 m from the wrist (x = -0.029 in this frame). Moments: the
       palm's own (3.5e-4, 6.8e-4, 8.7e-4) plus the fingers' own and their offsets from the
       centre (about 2.6e-4, 1.7e-3, 1.5e-3), +1e-3 margin. -->
  <link name="palm">
    <inertial>
      <origin xyz="-0.029 0 0"/>
      <mass value="1.01"/>
      <inertia ixx="0.0016" ixy="0" ixz="0" iyy="0.0034" iyz="0" izz="0.0034"/>
    </inertial>
    <collision>
      <!-- A slim tool flange between the wrist and the fingers: x in [-0.10, -0.015], 20 x 20 mm
           in cross-section. The 15 mm in front of it (x in [-0.015, 0], around the palm frame)
           is the finger zone: the fingers hold the part there and are not modelled as collision
           geometry, because the grasped part is welded to the palm (the grasp itself is not
           simulated). The slim flange lets a top grasp reach past a shaft that rises through a
           gear and past the arms of the fixed U. -->
      <origin xyz="-0.0575 0 0"/>
      <geometry><box size="0.085 0.02 0.02"/></geometry>
    </collision>
  </link>
</robot>
