<?xml version="1.0"?>
<!--
  spatial-dual-arm: the paper's rough-terrain dual-arm robot (SPEC section 6, Table 2) made spatial,
  7 revolute joints per arm (S-R-S: shoulder yaw-pitch-roll, elbow pitch, wrist roll-pitch-roll).
  Chain: gripper a - 7 joints - base - 7 joints - gripper b; the URDF tree is base -> arm a, base -> arm b.

  Sources: masses and inertias from the paper's Table 2 (links 2, 3, 5, 6: 0.30 kg, 0.0001675 kg m^2;
  base 2.0 kg, 0.003333 kg m^2; gripper inertia 0.0001167 kg m^2). INFERRED (SPEC section 7): every
  Table 2 inertia fits a uniform rod m (3 r^2 + L^2) / 12 with r = 0.01 m: arm links L = 0.08 m, base a
  0.1 m square plate, gripper m = 0.5 kg, L = 0.05 m. INFERRED here: the plate thickness 0.02 m, the
  three-joint shoulder and wrist clusters with small 0.05 kg links, all joint limits.

  Frames: base frame at the plate centre, x along the line of the two shoulders, z the plate normal.
  Every arm link frame sits at its inner joint with x along the link (the arm direction at zero angles),
  y the pitch axis. At all-zero angles both arms stick straight out along the base x (arm a to -x,
  arm b to +x), horizontal. Arm a's shoulder frame is turned by pi about z, so equal joint angles give
  mirror-image arms. Positive pitch turns a link down (about +y).

  Grip-point frames (a_grip, b_grip): massless leaves at the far end of each gripper; their origin is the
  point that touches the surface, their z axis points OUT of the gripper along the gripper's length
  (into the surface when gripping), their x axis is the gripper link's -z.
  Gravity plays no part (microgravity); no meshes.
-->
<robot name="spatial-dual-arm">
  <link name="base">
    <inertial>  <!-- paper Table 2: 2.0 kg; 0.1 m x 0.1 m plate (SPEC sec. 7, INFERRED); thickness 0.02 m INFERRED -->
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.001733333333" ixy="0" ixz="0" iyy="0.001733333333" iyz="0" izz="0.003333333333"/>
    </inertial>
  </link>
  <!-- arm a: shoulder yaw about the base normal z, at the base edge x = -0.05 m (frame turned by pi about z so the arm's local +x points to world -x: arm a mirrors arm b); limits +-170 deg INFERRED -->
  <joint name="a_shoulder_yaw" type="revolute">
    <parent link="base"/>
    <child link="a_shoulder_yaw_link"/>
    <origin xyz="-0.05 0 0" rpy="0 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967059728" upper="2.967059728" effort="10" velocity="3.14"/>
  </joint>
  <link name="a_shoulder_yaw_link">
    <inertial>  <!-- INFERRED: small link between co-located joints, 0.05 kg rod L = 0.02 m, r = 0.01 m, centred on the joint point (so the joints stay co-located); only so that every moving body has mass -->
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="2.5e-06" ixy="0" ixz="0" iyy="2.916666667e-06" iyz="0" izz="2.916666667e-06"/>
    </inertial>
  </link>
  <!-- shoulder pitch about local y (co-located with the yaw; positive pitch turns the arm down); +-120 deg INFERRED -->
  <joint name="a_shoulder_pitch" type="revolute">
    <parent link="a_shoulder_yaw_link"/>
    <child link="a_shoulder_pitch_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395102" upper="2.094395102" effort="10" velocity="3.14"/>
  </joint>
  <link name="a_shoulder_pitch_link">
    <inertial>  <!-- INFERRED: small link between co-located joints, 0.05 kg rod L = 0.02 m, r = 0.01 m, centred on the joint point (so the joints stay co-located); only so that every moving body has mass -->
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="2.5e-06" ixy="0" ixz="0" iyy="2.916666667e-06" iyz="0" izz="2.916666667e-06"/>
    </inertial>
  </link>
  <!-- upper-arm roll about the upper arm's own axis x (co-located with the shoulder); +-170 deg INFERRED -->
  <joint name="a_upper_arm_roll" type="revolute">
    <parent link="a_shoulder_pitch_link"/>
    <child link="a_upper_arm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.967059728" upper="2.967059728" effort="10" velocity="3.14"/>
  </joint>
  <link name="a_upper_arm">
    <inertial>  <!-- paper Table 2 links 3/5: 0.30 kg; L = 0.08 m, r = 0.01 m INFERRED (SPEC sec. 7, the rod fit of 0.0001675); COM at the midpoint -->
      <origin xyz="0.04 0 0" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="1.5e-05" ixy="0" ixz="0" iyy="0.0001675" iyz="0" izz="0.0001675"/>
    </inertial>
  </link>
  <!-- elbow pitch about local y at the upper arm's outer end; +-120 deg INFERRED -->
  <joint name="a_elbow_pitch" type="revolute">
    <parent link="a_upper_arm"/>
    <child link="a_forearm"/>
    <origin xyz="0.08 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395102" upper="2.094395102" effort="10" velocity="3.14"/>
  </joint>
  <link name="a_forearm">
    <inertial>  <!-- paper Table 2 links 2/6: 0.30 kg; L = 0.08 m, r = 0.01 m INFERRED (SPEC sec. 7); COM at the midpoint -->
      <origin xyz="0.04 0 0" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="1.5e-05" ixy="0" ixz="0" iyy="0.0001675" iyz="0" izz="0.0001675"/>
    </inertial>
  </link>
  <!-- forearm roll about the forearm axis x, at the wrist centre (forearm's outer end); +-170 deg INFERRED -->
  <joint name="a_forearm_roll" type="revolute">
    <parent link="a_forearm"/>
    <child link="a_wrist_roll_link"/>
    <origin xyz="0.08 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.967059728" upper="2.967059728" effort="10" velocity="3.14"/>
  </joint>
  <link name="a_wrist_roll_link">
    <inertial>  <!-- INFERRED: small link between co-located joints, 0.05 kg rod L = 0.02 m, r = 0.01 m, centred on the joint point (so the joints stay co-located); only so that every moving body has mass -->
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="2.5e-06" ixy="0" ixz="0" iyy="2.916666667e-06" iyz="0" izz="2.916666667e-06"/>
    </inertial>
  </link>
  <!-- wrist pitch about local y (co-located, wrist centre); +-120 deg INFERRED -->
  <joint name="a_wrist_pitch" type="revolute">
    <parent link="a_wrist_roll_link"/>
    <child link="a_wrist_pitch_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395102" upper="2.094395102" effort="10" velocity="3.14"/>
  </joint>
  <link name="a_wrist_pitch_link">
    <inertial>  <!-- INFERRED: small link between co-located joints, 0.05 kg rod L = 0.02 m, r = 0.01 m, centred on the joint point (so the joints stay co-located); only so that every moving body has mass -->
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="2.5e-06" ixy="0" ixz="0" iyy="2.916666667e-06" iyz="0" izz="2.916666667e-06"/>
    </inertial>
  </link>
  <!-- wrist roll about the gripper axis x (co-located, wrist centre); +-170 deg INFERRED -->
  <joint name="a_wrist_roll" type="revolute">
    <parent link="a_wrist_pitch_link"/>
    <child link="a_gripper"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.967059728" upper="2.967059728" effort="10" velocity="3.14"/>
  </joint>
  <link name="a_gripper">
    <inertial>  <!-- paper Table 2 link 7 inertia 0.0001167; m = 0.5 kg, L = 0.05 m, r = 0.01 m INFERRED (SPEC sec. 7 rod fit); COM at the midpoint -->
      <origin xyz="0.025 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="2.5e-05" ixy="0" ixz="0" iyy="0.0001166666667" iyz="0" izz="0.0001166666667"/>
    </inertial>
  </link>
  <!-- grip point of gripper a: the gripper's far end. Rotated by pi/2 about y so that its z axis is the
       gripper's +x (out of the gripper, into the surface when gripping); its x is the gripper's -z. -->
  <joint name="a_grip_joint" type="fixed">
    <parent link="a_gripper"/>
    <child link="a_grip"/>
    <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
  </joint>
  <link name="a_grip"/>  <!-- massless leaf: the grip-point frame -->
  <!-- arm b: shoulder yaw about the base normal z, at the base edge x = +0.05 m; limits +-170 deg INFERRED -->
  <joint name="b_shoulder_yaw" type="revolute">
    <parent link="base"/>
    <child link="b_shoulder_yaw_link"/>
    <origin xyz="0.05 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967059728" upper="2.967059728" effort="10" velocity="3.14"/>
  </joint>
  <link name="b_shoulder_yaw_link">
    <inertial>  <!-- INFERRED: small link between co-located joints, 0.05 kg rod L = 0.02 m, r = 0.01 m, centred on the joint point (so the joints stay co-located); only so that every moving body has mass -->
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="2.5e-06" ixy="0" ixz="0" iyy="2.916666667e-06" iyz="0" izz="2.916666667e-06"/>
    </inertial>
  </link>
  <!-- shoulder pitch about local y (co-located with the yaw; positive pitch turns the arm down); +-120 deg INFERRED -->
  <joint name="b_shoulder_pitch" type="revolute">
    <parent link="b_shoulder_yaw_link"/>
    <child link="b_shoulder_pitch_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395102" upper="2.094395102" effort="10" velocity="3.14"/>
  </joint>
  <link name="b_shoulder_pitch_link">
    <inertial>  <!-- INFERRED: small link between co-located joints, 0.05 kg rod L = 0.02 m, r = 0.01 m, centred on the joint point (so the joints stay co-located); only so that every moving body has mass -->
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="2.5e-06" ixy="0" ixz="0" iyy="2.916666667e-06" iyz="0" izz="2.916666667e-06"/>
    </inertial>
  </link>
  <!-- upper-arm roll about the upper arm's own axis x (co-located with the shoulder); +-170 deg INFERRED -->
  <joint name="b_upper_arm_roll" type="revolute">
    <parent link="b_shoulder_pitch_link"/>
    <child link="b_upper_arm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.967059728" upper="2.967059728" effort="10" velocity="3.14"/>
  </joint>
  <link name="b_upper_arm">
    <inertial>  <!-- paper Table 2 links 3/5: 0.30 kg; L = 0.08 m, r = 0.01 m INFERRED (SPEC sec. 7, the rod fit of 0.0001675); COM at the midpoint -->
      <origin xyz="0.04 0 0" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="1.5e-05" ixy="0" ixz="0" iyy="0.0001675" iyz="0" izz="0.0001675"/>
    </inertial>
  </link>
  <!-- elbow pitch about local y at the upper arm's outer end; +-120 deg INFERRED -->
  <joint name="b_elbow_pitch" type="revolute">
    <parent link="b_upper_arm"/>
    <child link="b_forearm"/>
    <origin xyz="0.08 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395102" upper="2.094395102" effort="10" velocity="3.14"/>
  </joint>
  <link name="b_forearm">
    <inertial>  <!-- paper Table 2 links 2/6: 0.30 kg; L = 0.08 m, r = 0.01 m INFERRED (SPEC sec. 7); COM at the midpoint -->
      <origin xyz="0.04 0 0" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="1.5e-05" ixy="0" ixz="0" iyy="0.0001675" iyz="0" izz="0.0001675"/>
    </inertial>
  </link>
  <!-- forearm roll about the forearm axis x, at the wrist centre (forearm's outer end); +-170 deg INFERRED -->
  <joint name="b_forearm_roll" type="revolute">
    <parent link="b_forearm"/>
    <child link="b_wrist_roll_link"/>
    <origin xyz="0.08 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.967059728" upper="2.967059728" effort="10" velocity="3.14"/>
  </joint>
  <link name="b_wrist_roll_link">
    <inertial>  <!-- INFERRED: small link between co-located joints, 0.05 kg rod L = 0.02 m, r = 0.01 m, centred on the joint point (so the joints stay co-located); only so that every moving body has mass -->
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="2.5e-06" ixy="0" ixz="0" iyy="2.916666667e-06" iyz="0" izz="2.916666667e-06"/>
    </inertial>
  </link>
  <!-- wrist pitch about local y (co-located, wrist centre); +-120 deg INFERRED -->
  <joint name="b_wrist_pitch" type="revolute">
    <parent link="b_wrist_roll_link"/>
    <child link="b_wrist_pitch_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395102" upper="2.094395102" effort="10" velocity="3.14"/>
  </joint>
  <link name="b_wrist_pitch_link">
    <inertial>  <!-- INFERRED: small link between co-located joints, 0.05 kg rod L = 0.02 m, r = 0.01 m, centred on the joint point (so the joints stay co-located); only so that every moving body has mass -->
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="2.5e-06" ixy="0" ixz="0" iyy="2.916666667e-06" iyz="0" izz="2.916666667e-06"/>
    </inertial>
  </link>
  <!-- wrist roll about the gripper axis x (co-located, wrist centre); +-170 deg INFERRED -->
  <joint name="b_wrist_roll" type="revolute">
    <parent link="b_wrist_pitch_link"/>
    <child link="b_gripper"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.967059728" upper="2.967059728" effort="10" velocity="3.14"/>
  </joint>
  <link name="b_gripper">
    <inertial>  <!-- paper Table 2 link 7 inertia 0.0001167; m = 0.5 kg, L = 0.05 m, r = 0.01 m INFERRED (SPEC sec. 7 rod fit); COM at the midpoint -->
      <origin xyz="0.025 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="2.5e-05" ixy="0" ixz="0" iyy="0.0001166666667" iyz="0" izz="0.0001166666667"/>
    </inertial>
  </link>
  <!-- grip point of gripper b: the gripper's far end. Rotated by pi/2 about y so that its z axis is the
       gripper's +x (out of the gripper, into the surface when gripping); its x is the gripper's -z. -->
  <joint name="b_grip_joint" type="fixed">
    <parent link="b_gripper"/>
    <child link="b_grip"/>
    <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
  </joint>
  <link name="b_grip"/>  <!-- massless leaf: the grip-point frame -->
</robot>
