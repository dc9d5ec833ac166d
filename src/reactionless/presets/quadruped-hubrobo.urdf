<?xml version="1.0"?>
<!--
  quadruped-hubrobo: HubRobo, the quadruped free-climbing robot of the Space Robotics Laboratory,
  Tohoku University, written for this package from the figures published in the public ClimbLab
  repository (github.com/Space-Robotics-Laboratory/ClimbLab), file
  src/robot/ini_HubRobo_v3_2_grip_to_palm_LP.m (HubRobo CAD v3.2; "last link length is defined as the
  distance from joint 3 to the centre of the palm of the gripper"). This URDF is our own transcription
  of those numbers, not ClimbLab code. ClimbLab names in brackets: m0, inertia0, c0, m, inertia, Qi,
  cc, ce, joint_limit.

  Frames follow ClimbLab's SpaceDyn link frames, so its cc vectors and inertia matrices are used as
  published: each link's frame sits at its own joint with z along that joint's axis.
  * base: frame at the base COM; hip joint i at c0 (+-0.054, +-0.054, 0).
  * coxa (link 1): Qi = (0, 0, k pi/4), k = 1, 3, 5, 7 for legs 1..4, so each leg's x points radially
    outward; hip joint (joint 1) about the base normal z.
  * femur (link 2): Qi = (pi/2, 0, 0): the frame is turned by +pi/2 about the coxa's x, so joint 2's
    axis (femur z) is horizontal, along the coxa's -y; the femur lies along its x. Positive joint 2
    lifts the femur.
  * tibia (link 3): Qi = 0: joint 3 parallel to joint 2; the tibia lies along its x; joint 3 in
    [-160, 0] deg bends it down.
  * grip point (legN_grip): massless leaf at the palm centre = tibia COM + ce = joint 3 +
    (0.1463 0.0011938 0.0007909) in the tibia frame. Its z axis is the tibia's +x axis (out of the gripper, into the
    surface when gripping), its x the tibia's -z. (ClimbLab's end frame, Qe = 0, is the tibia frame
    itself; ours differs by +pi/2 about y.)
  Notes: the tibia mass includes the gripper (0.111252512707499 + 0.10891073026 kg), but, as
  ClimbLab's own comment says, its inertia is the tibia's alone and the COM stays at the tibia's;
  kept as published. ClimbLab lists the coxa products of inertia with mirrored signs for legs 2 and 4
  and a garbled tibia entry for leg 4; all four legs here use leg 1's figures. Gravity plays no part.
-->
<robot name="quadruped-hubrobo">
  <link name="base">
    <inertial>  <!-- ClimbLab m0, inertia0 (from CAD), about the base COM = base frame origin -->
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.4417225774"/>
      <inertia ixx="0.0009254132" ixy="5.1036e-05" ixz="0.0001792838" iyy="0.0014081514" iyz="-1.40803e-05" izz="0.0012652109"/>
    </inertial>
  </link>

  <!-- ===== leg 1: hip at c0 = (0.054, 0.054, 0), leg frame turned by pi/4 about z ===== -->
  <joint name="leg1_coxa_joint" type="revolute">  <!-- ClimbLab joint 1 (base -> coxa), hip yaw; limits [-60, 60] deg -->
    <parent link="base"/>
    <child link="leg1_coxa"/>
    <origin xyz="0.054 0.054 0" rpy="0 0 0.7853981633974483"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.0471975511965976" upper="1.0471975511965976" effort="3" velocity="5"/>
  </joint>
  <link name="leg1_coxa">
    <inertial>  <!-- ClimbLab link 1: m, inertia; COM = joint 1 - cc(:,1,1) -->
      <origin xyz="0.014224 -0.00045844232 0.0087645" rpy="0 0 0"/>
      <mass value="0.205573522155681"/>
      <inertia ixx="4.17250591050379e-05" ixy="-3.280237461361e-07" ixz="-3.28017174197894e-07" iyy="2.75916233673388e-05" iyz="6.28753118367121e-07" izz="2.75915908175676e-05"/>
    </inertial>
  </link>
  <joint name="leg1_femur_joint" type="revolute">  <!-- ClimbLab joint 2 (coxa -> femur), pitch; Qi = (pi/2, 0, 0); limits [-60, 90] deg -->
    <parent link="leg1_coxa"/>
    <child link="leg1_femur"/>
    <origin xyz="0.028448 -0.00091688464 0.017529" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.0471975511965976" upper="1.5707963267948966" effort="3" velocity="5"/>
  </joint>
  <link name="leg1_femur">
    <inertial>  <!-- ClimbLab link 2: m, inertia; COM = joint 2 - cc(:,2,2); femur length 2 x 0.053575 = 0.10715 m -->
      <origin xyz="0.053575 0 0" rpy="0 0 0"/>
      <mass value="0.0273056120035877"/>
      <inertia ixx="1.53134966250451e-05" ixy="1.56836205467462e-14" ixz="3.77019535347995e-15" iyy="2.40171123385755e-05" iyz="6.33438629632886e-16" izz="3.67324197182656e-05"/>
    </inertial>
  </link>
  <joint name="leg1_tibia_joint" type="revolute">  <!-- ClimbLab joint 3 (femur -> tibia), pitch, parallel to joint 2; limits [-160, 0] deg -->
    <parent link="leg1_femur"/>
    <child link="leg1_tibia"/>
    <origin xyz="0.10715 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.792526803190927" upper="0" effort="3" velocity="5"/>
  </joint>
  <link name="leg1_tibia">
    <inertial>  <!-- ClimbLab link 3: m = tibia 0.111252512707499 + gripper 0.10891073026 kg; inertia of the tibia alone (ClimbLab's note); COM = joint 3 - cc(:,3,3) -->
      <origin xyz="0.07315 0.0005969 0.00039545" rpy="0 0 0"/>
      <mass value="0.220163242967499"/>
      <inertia ixx="2.20258150957412e-05" ixy="-3.2869671194301e-07" ixz="-3.31326402019975e-07" iyy="1.76456846672338e-05" iyz="-3.14370002187497e-07" izz="1.19815307988945e-05"/>
    </inertial>
  </link>
  <joint name="leg1_grip_joint" type="fixed">  <!-- palm centre, ClimbLab ce; +pi/2 about y: grip z = tibia +x -->
    <parent link="leg1_tibia"/>
    <child link="leg1_grip"/>
    <origin xyz="0.1463 0.0011938 0.0007909" rpy="0 1.5707963267948966 0"/>
  </joint>
  <link name="leg1_grip"/>  <!-- massless leaf: the grip-point frame of gripper a -->

  <!-- ===== leg 2: hip at c0 = (-0.054, 0.054, 0), leg frame turned by 3pi/4 about z ===== -->
  <joint name="leg2_coxa_joint" type="revolute">  <!-- ClimbLab joint 1 (base -> coxa), hip yaw; limits [-60, 60] deg -->
    <parent link="base"/>
    <child link="leg2_coxa"/>
    <origin xyz="-0.054 0.054 0" rpy="0 0 2.356194490192345"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.0471975511965976" upper="1.0471975511965976" effort="3" velocity="5"/>
  </joint>
  <link name="leg2_coxa">
    <inertial>  <!-- ClimbLab link 1: m, inertia; COM = joint 1 - cc(:,1,1) -->
      <origin xyz="0.014224 -0.00045844232 0.0087645" rpy="0 0 0"/>
      <mass value="0.205573522155681"/>
      <inertia ixx="4.17250591050379e-05" ixy="-3.280237461361e-07" ixz="-3.28017174197894e-07" iyy="2.75916233673388e-05" iyz="6.28753118367121e-07" izz="2.75915908175676e-05"/>
    </inertial>
  </link>
  <joint name="leg2_femur_joint" type="revolute">  <!-- ClimbLab joint 2 (coxa -> femur), pitch; Qi = (pi/2, 0, 0); limits [-60, 90] deg -->
    <parent link="leg2_coxa"/>
    <child link="leg2_femur"/>
    <origin xyz="0.028448 -0.00091688464 0.017529" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.0471975511965976" upper="1.5707963267948966" effort="3" velocity="5"/>
  </joint>
  <link name="leg2_femur">
    <inertial>  <!-- ClimbLab link 2: m, inertia; COM = joint 2 - cc(:,2,2); femur length 2 x 0.053575 = 0.10715 m -->
      <origin xyz="0.053575 0 0" rpy="0 0 0"/>
      <mass value="0.0273056120035877"/>
      <inertia ixx="1.53134966250451e-05" ixy="1.56836205467462e-14" ixz="3.77019535347995e-15" iyy="2.40171123385755e-05" iyz="6.33438629632886e-16" izz="3.67324197182656e-05"/>
    </inertial>
  </link>
  <joint name="leg2_tibia_joint" type="revolute">  <!-- ClimbLab joint 3 (femur -> tibia), pitch, parallel to joint 2; limits [-160, 0] deg -->
    <parent link="leg2_femur"/>
    <child link="leg2_tibia"/>
    <origin xyz="0.10715 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.792526803190927" upper="0" effort="3" velocity="5"/>
  </joint>
  <link name="leg2_tibia">
    <inertial>  <!-- ClimbLab link 3: m = tibia 0.111252512707499 + gripper 0.10891073026 kg; inertia of the tibia alone (ClimbLab's note); COM = joint 3 - cc(:,3,3) -->
      <origin xyz="0.07315 0.0005969 0.00039545" rpy="0 0 0"/>
      <mass value="0.220163242967499"/>
      <inertia ixx="2.20258150957412e-05" ixy="-3.2869671194301e-07" ixz="-3.31326402019975e-07" iyy="1.76456846672338e-05" iyz="-3.14370002187497e-07" izz="1.19815307988945e-05"/>
    </inertial>
  </link>
  <joint name="leg2_grip_joint" type="fixed">  <!-- palm centre, ClimbLab ce; +pi/2 about y: grip z = tibia +x -->
    <parent link="leg2_tibia"/>
    <child link="leg2_grip"/>
    <origin xyz="0.1463 0.0011938 0.0007909" rpy="0 1.5707963267948966 0"/>
  </joint>
  <link name="leg2_grip"/>  <!-- massless leaf: the grip-point frame of gripper b -->

  <!-- ===== leg 3: hip at c0 = (-0.054, -0.054, 0), leg frame turned by 5pi/4 about z ===== -->
  <joint name="leg3_coxa_joint" type="revolute">  <!-- ClimbLab joint 1 (base -> coxa), hip yaw; limits [-60, 60] deg -->
    <parent link="base"/>
    <child link="leg3_coxa"/>
    <origin xyz="-0.054 -0.054 0" rpy="0 0 3.9269908169872414"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.0471975511965976" upper="1.0471975511965976" effort="3" velocity="5"/>
  </joint>
  <link name="leg3_coxa">
    <inertial>  <!-- ClimbLab link 1: m, inertia; COM = joint 1 - cc(:,1,1) -->
      <origin xyz="0.014224 -0.00045844232 0.0087645" rpy="0 0 0"/>
      <mass value="0.205573522155681"/>
      <inertia ixx="4.17250591050379e-05" ixy="-3.280237461361e-07" ixz="-3.28017174197894e-07" iyy="2.75916233673388e-05" iyz="6.28753118367121e-07" izz="2.75915908175676e-05"/>
    </inertial>
  </link>
  <joint name="leg3_femur_joint" type="revolute">  <!-- ClimbLab joint 2 (coxa -> femur), pitch; Qi = (pi/2, 0, 0); limits [-60, 90] deg -->
    <parent link="leg3_coxa"/>
    <child link="leg3_femur"/>
    <origin xyz="0.028448 -0.00091688464 0.017529" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.0471975511965976" upper="1.5707963267948966" effort="3" velocity="5"/>
  </joint>
  <link name="leg3_femur">
    <inertial>  <!-- ClimbLab link 2: m, inertia; COM = joint 2 - cc(:,2,2); femur length 2 x 0.053575 = 0.10715 m -->
      <origin xyz="0.053575 0 0" rpy="0 0 0"/>
      <mass value="0.0273056120035877"/>
      <inertia ixx="1.53134966250451e-05" ixy="1.56836205467462e-14" ixz="3.77019535347995e-15" iyy="2.40171123385755e-05" iyz="6.33438629632886e-16" izz="3.67324197182656e-05"/>
    </inertial>
  </link>
  <joint name="leg3_tibia_joint" type="revolute">  <!-- ClimbLab joint 3 (femur -> tibia), pitch, parallel to joint 2; limits [-160, 0] deg -->
    <parent link="leg3_femur"/>
    <child link="leg3_tibia"/>
    <origin xyz="0.10715 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.792526803190927" upper="0" effort="3" velocity="5"/>
  </joint>
  <link name="leg3_tibia">
    <inertial>  <!-- ClimbLab link 3: m = tibia 0.111252512707499 + gripper 0.10891073026 kg; inertia of the tibia alone (ClimbLab's note); COM = joint 3 - cc(:,3,3) -->
      <origin xyz="0.07315 0.0005969 0.00039545" rpy="0 0 0"/>
      <mass value="0.220163242967499"/>
      <inertia ixx="2.20258150957412e-05" ixy="-3.2869671194301e-07" ixz="-3.31326402019975e-07" iyy="1.76456846672338e-05" iyz="-3.14370002187497e-07" izz="1.19815307988945e-05"/>
    </inertial>
  </link>
  <joint name="leg3_grip_joint" type="fixed">  <!-- palm centre, ClimbLab ce; +pi/2 about y: grip z = tibia +x -->
    <parent link="leg3_tibia"/>
    <child link="leg3_grip"/>
    <origin xyz="0.1463 0.0011938 0.0007909" rpy="0 1.5707963267948966 0"/>
  </joint>
  <link name="leg3_grip"/>  <!-- massless leaf: the grip-point frame of gripper c -->

  <!-- ===== leg 4: hip at c0 = (0.054, -0.054, 0), leg frame turned by 7pi/4 about z ===== -->
  <joint name="leg4_coxa_joint" type="revolute">  <!-- ClimbLab joint 1 (base -> coxa), hip yaw; limits [-60, 60] deg -->
    <parent link="base"/>
    <child link="leg4_coxa"/>
    <origin xyz="0.054 -0.054 0" rpy="0 0 5.497787143782138"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.0471975511965976" upper="1.0471975511965976" effort="3" velocity="5"/>
  </joint>
  <link name="leg4_coxa">
    <inertial>  <!-- ClimbLab link 1: m, inertia; COM = joint 1 - cc(:,1,1) -->
      <origin xyz="0.014224 -0.00045844232 0.0087645" rpy="0 0 0"/>
      <mass value="0.205573522155681"/>
      <inertia ixx="4.17250591050379e-05" ixy="-3.280237461361e-07" ixz="-3.28017174197894e-07" iyy="2.75916233673388e-05" iyz="6.28753118367121e-07" izz="2.75915908175676e-05"/>
    </inertial>
  </link>
  <joint name="leg4_femur_joint" type="revolute">  <!-- ClimbLab joint 2 (coxa -> femur), pitch; Qi = (pi/2, 0, 0); limits [-60, 90] deg -->
    <parent link="leg4_coxa"/>
    <child link="leg4_femur"/>
    <origin xyz="0.028448 -0.00091688464 0.017529" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.0471975511965976" upper="1.5707963267948966" effort="3" velocity="5"/>
  </joint>
  <link name="leg4_femur">
    <inertial>  <!-- ClimbLab link 2: m, inertia; COM = joint 2 - cc(:,2,2); femur length 2 x 0.053575 = 0.10715 m -->
      <origin xyz="0.053575 0 0" rpy="0 0 0"/>
      <mass value="0.0273056120035877"/>
      <inertia ixx="1.53134966250451e-05" ixy="1.56836205467462e-14" ixz="3.77019535347995e-15" iyy="2.40171123385755e-05" iyz="6.33438629632886e-16" izz="3.67324197182656e-05"/>
    </inertial>
  </link>
  <joint name="leg4_tibia_joint" type="revolute">  <!-- ClimbLab joint 3 (femur -> tibia), pitch, parallel to joint 2; limits [-160, 0] deg -->
    <parent link="leg4_femur"/>
    <child link="leg4_tibia"/>
    <origin xyz="0.10715 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.792526803190927" upper="0" effort="3" velocity="5"/>
  </joint>
  <link name="leg4_tibia">
    <inertial>  <!-- ClimbLab link 3: m = tibia 0.111252512707499 + gripper 0.10891073026 kg; inertia of the tibia alone (ClimbLab's note); COM = joint 3 - cc(:,3,3) -->
      <origin xyz="0.07315 0.0005969 0.00039545" rpy="0 0 0"/>
      <mass value="0.220163242967499"/>
      <inertia ixx="2.20258150957412e-05" ixy="-3.2869671194301e-07" ixz="-3.31326402019975e-07" iyy="1.76456846672338e-05" iyz="-3.14370002187497e-07" izz="1.19815307988945e-05"/>
    </inertial>
  </link>
  <joint name="leg4_grip_joint" type="fixed">  <!-- palm centre, ClimbLab ce; +pi/2 about y: grip z = tibia +x -->
    <parent link="leg4_tibia"/>
    <child link="leg4_grip"/>
    <origin xyz="0.1463 0.0011938 0.0007909" rpy="0 1.5707963267948966 0"/>
  </joint>
  <link name="leg4_grip"/>  <!-- massless leaf: the grip-point frame of gripper d -->
</robot>
