<?xml version="1.0"?>
<!-- Franka Emika Panda for the lfgp simulator, written for this project from Franka's published
     kinematics (modified DH table, joint limits, finger travel) with primitive collision shapes.
     Link masses: Gaz et al. 2019 (RA-L, "Dynamic identification of the Franka Emika Panda robot");
     inertias: solid cylinders of those masses along each link's collision segment. The arm is
     gravity-compensated and position-controlled in simulation, so inertia details barely matter. -->
<robot name="panda">
  <link name="panda_link0">
    <inertial><origin xyz="0 0 0.1665" rpy="0 0 0"/><mass value="2.814271"/><inertia ixx="0.028539" ixy="0" ixz="0" iyy="0.028539" iyz="0" izz="0.005066"/></inertial>
    <collision><origin xyz="0 0 0.1665" rpy="0 0 0"/><geometry><cylinder radius="0.06" length="0.333"/></geometry></collision>
  </link>
  <link name="panda_link1">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="4.970684"/><inertia ixx="0.007158" ixy="0" ixz="0" iyy="0.007158" iyz="0" izz="0.007158"/></inertial>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.06"/></geometry></collision>
  </link>
  <link name="panda_link2">
    <inertial><origin xyz="0 -0.158 0" rpy="0 0 0"/><mass value="0.646926"/><inertia ixx="0.005966" ixy="0" ixz="0" iyy="0.001164" iyz="0" izz="0.005966"/></inertial>
    <collision><origin xyz="0 -0.158 0" rpy="0 1.570796 -1.570796"/><geometry><cylinder radius="0.06" length="0.316"/></geometry></collision>
  </link>
  <link name="panda_link3">
    <inertial><origin xyz="0.04125 0 0" rpy="0 0 0"/><mass value="3.228604"/><inertia ixx="0.005811" ixy="0" ixz="0" iyy="0.004737" iyz="0" izz="0.004737"/></inertial>
    <collision><origin xyz="0.04125 0 0" rpy="0 1.570796 0"/><geometry><cylinder radius="0.06" length="0.0825"/></geometry></collision>
  </link>
  <link name="panda_link4">
    <inertial><origin xyz="-0.04125 0.192 0" rpy="0 0 0"/><mass value="3.587895"/><inertia ixx="0.048836" ixy="0" ixz="0" iyy="0.005427" iyz="0" izz="0.048836"/></inertial>
    <collision><origin xyz="-0.04125 0.192 0" rpy="0 1.570796 1.782423"/><geometry><cylinder radius="0.055" length="0.392762"/></geometry></collision>
  </link>
  <link name="panda_link5">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="1.225946"/><inertia ixx="0.001226" ixy="0" ixz="0" iyy="0.001226" iyz="0" izz="0.001226"/></inertial>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.05"/></geometry></collision>
  </link>
  <link name="panda_link6">
    <inertial><origin xyz="0.044 0 0" rpy="0 0 0"/><mass value="1.666555"/><inertia ixx="0.002083" ixy="0" ixz="0" iyy="0.002117" iyz="0" izz="0.002117"/></inertial>
    <collision><origin xyz="0.044 0 0" rpy="0 1.570796 0"/><geometry><cylinder radius="0.05" length="0.088"/></geometry></collision>
  </link>
  <link name="panda_link7">
    <inertial><origin xyz="0 0 0.0535" rpy="0 0 0"/><mass value="0.735522"/><inertia ixx="0.001074" ixy="0" ixz="0" iyy="0.001074" iyz="0" izz="0.000745"/></inertial>
    <collision><origin xyz="0 0 0.0535" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.107"/></geometry></collision>
  </link>
  <joint name="panda_joint1" type="revolute">
    <parent link="panda_link0"/><child link="panda_link1"/>
    <origin xyz="0 0 0.333" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.175" effort="87"/>
  </joint>
  <joint name="panda_joint2" type="revolute">
    <parent link="panda_link1"/><child link="panda_link2"/>
    <origin xyz="0 0 0" rpy="-1.570796 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.7628" upper="1.7628" velocity="2.175" effort="87"/>
  </joint>
  <joint name="panda_joint3" type="revolute">
    <parent link="panda_link2"/><child link="panda_link3"/>
    <origin xyz="0 -0.316 0" rpy="1.570796 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.175" effort="87"/>
  </joint>
  <joint name="panda_joint4" type="revolute">
    <parent link="panda_link3"/><child link="panda_link4"/>
    <origin xyz="0.0825 0 0" rpy="1.570796 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.0718" upper="-0.0698" velocity="2.175" effort="87"/>
  </joint>
  <joint name="panda_joint5" type="revolute">
    <parent link="panda_link4"/><child link="panda_link5"/>
    <origin xyz="-0.0825 0.384 0" rpy="-1.570796 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.61" effort="12"/>
  </joint>
  <joint name="panda_joint6" type="revolute">
    <parent link="panda_link5"/><child link="panda_link6"/>
    <origin xyz="0 0 0" rpy="1.570796 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-0.0175" upper="3.7525" velocity="2.61" effort="12"/>
  </joint>
  <joint name="panda_joint7" type="revolute">
    <parent link="panda_link6"/><child link="panda_link7"/>
    <origin xyz="0.088 0 0" rpy="1.570796 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.61" effort="12"/>
  </joint>
  <joint name="panda_joint8" type="fixed">
    <parent link="panda_link7"/><child link="panda_link8"/>
    <origin xyz="0 0 0.107" rpy="0 0 0"/>
  </joint>
  <!-- The flange frame: the wrist force/torque is reported in it. -->
  <link name="panda_link8"/>
  <joint name="panda_hand_joint" type="fixed">
    <parent link="panda_link8"/><child link="panda_hand"/>
    <origin xyz="0 0 0" rpy="0 0 -0.785398163397"/>
  </joint>
  <link name="panda_hand">
    <inertial><origin xyz="0 0 0.03" rpy="0 0 0"/><mass value="0.73"/><inertia ixx="0.00254" ixy="0" ixz="0" iyy="0.000426" iyz="0" izz="0.002617"/></inertial>
    <!-- Gripper body: 6 x 20 x 5.3 cm, from just below the flange to the finger roots. -->
    <collision><origin xyz="0 0 0.0317" rpy="0 0 0"/><geometry><box size="0.06 0.2 0.053"/></geometry></collision>
  </link>
  <!-- Fingers slide along +y (left) and -y (right) of the hand, 0 to 4 cm each; 0 = closed.
       Each is one box pad, 20 mm wide, 12 mm thick, 62.6 mm long, whose inner face is at the joint position. -->
  <joint name="panda_finger_joint1" type="prismatic">
    <parent link="panda_hand"/><child link="panda_leftfinger"/>
    <origin xyz="0 0 0.0584" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="0.0" upper="0.04" velocity="0.2" effort="20"/>
  </joint>
  <link name="panda_leftfinger">
    <inertial><origin xyz="0 0.006 0.0313" rpy="0 0 0"/><mass value="0.015"/><inertia ixx="0.0000052" ixy="0" ixz="0" iyy="0.0000050" iyz="0" izz="0.0000007"/></inertial>
    <collision><origin xyz="0 0.006 0.0313" rpy="0 0 0"/><geometry><box size="0.02 0.012 0.0626"/></geometry></collision>
  </link>
  <joint name="panda_finger_joint2" type="prismatic">
    <parent link="panda_hand"/><child link="panda_rightfinger"/>
    <origin xyz="0 0 0.0584" rpy="0 0 0"/><axis xyz="0 -1 0"/>
    <limit lower="0.0" upper="0.04" velocity="0.2" effort="20"/>
    <mimic joint="panda_finger_joint1"/>
  </joint>
  <link name="panda_rightfinger">
    <inertial><origin xyz="0 -0.006 0.0313" rpy="0 0 0"/><mass value="0.015"/><inertia ixx="0.0000052" ixy="0" ixz="0" iyy="0.0000050" iyz="0" izz="0.0000007"/></inertial>
    <collision><origin xyz="0 -0.006 0.0313" rpy="0 0 0"/><geometry><box size="0.02 0.012 0.0626"/></geometry></collision>
  </link>
  <!-- The tool centre point between the finger pads (PyBullet's panda_grasptarget, 10.5 cm below the flange). -->
  <joint name="panda_grasptarget_hand" type="fixed">
    <parent link="panda_hand"/><child link="panda_grasptarget"/>
    <origin xyz="0 0 0.105" rpy="0 0 0"/>
  </joint>
  <link name="panda_grasptarget"/>
</robot>
