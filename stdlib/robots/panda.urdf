<?xml version="1.0"?>
<!--
  Franka Emika Panda, written from Franka's published kinematic parameters
  (modified Denavit-Hartenberg, https://frankaemika.github.io/docs/control_parameters.html):

    joint   a [m]    d [m]   alpha [rad]
      1     0        0.333    0
      2     0        0       -pi/2
      3     0        0.316    pi/2
      4     0.0825   0        pi/2
      5    -0.0825   0.384   -pi/2
      6     0        0        pi/2
      7     0.088    0        pi/2
    flange  0        0.107    0

  Each DH row becomes a joint origin: translate a along x, rotate alpha about x, translate
  d along z (for joint 5 the y offset 0.384 is d expressed in the rotated frame). The hand is
  mounted on the flange rotated -pi/4 about z; the tool centre point (tcp) is 0.1034 m past
  the flange. Joint position and velocity limits are Franka's datasheet values, and so are the
  acceleration limits (q''max = 15, 7.5, 10, 12.5, 15, 20, 20 rad/s^2), written as secmpc's
  `acceleration` attribute of <limit> (other URDF readers ignore it). The fingers
  are fixed at an opening of 2 x 0.04 m: the gripper is actuated by the host through events,
  not by the controller. Collision geometry is a coarse set of capsules and boxes.
-->
<robot name="panda">
  <link name="base">
    <collision>
      <origin xyz="0 0 0.09" rpy="0 0 0"/>
      <geometry><capsule radius="0.08" length="0.1"/></geometry>
    </collision>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0.333" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87" velocity="2.175" acceleration="15"/>
  </joint>
  <link name="link1">
    <collision>
      <origin xyz="0 0 -0.1" rpy="0 0 0"/>
      <geometry><capsule radius="0.06" length="0.16"/></geometry>
    </collision>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7628" upper="1.7628" effort="87" velocity="2.175" acceleration="7.5"/>
  </joint>
  <link name="link2">
    <collision>
      <origin xyz="0 -0.1 0" rpy="1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.06" length="0.16"/></geometry>
    </collision>
  </link>

  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 -0.316 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87" velocity="2.175" acceleration="10"/>
  </joint>
  <link name="link3">
    <collision>
      <origin xyz="0.04 0 -0.06" rpy="0 0 0"/>
      <geometry><capsule radius="0.06" length="0.1"/></geometry>
    </collision>
  </link>

  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.0825 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0718" upper="-0.0698" effort="87" velocity="2.175" acceleration="12.5"/>
  </joint>
  <link name="link4">
    <collision>
      <origin xyz="-0.04 0.06 0" rpy="1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.06" length="0.1"/></geometry>
    </collision>
  </link>

  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="-0.0825 0.384 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12" velocity="2.61" acceleration="15"/>
  </joint>
  <link name="link5">
    <collision>
      <origin xyz="0 0.03 -0.2" rpy="0 0 0"/>
      <geometry><capsule radius="0.05" length="0.2"/></geometry>
    </collision>
  </link>

  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.0175" upper="3.7525" effort="12" velocity="2.61" acceleration="20"/>
  </joint>
  <link name="link6">
    <collision>
      <origin xyz="0.044 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><capsule radius="0.05" length="0.08"/></geometry>
    </collision>
  </link>

  <joint name="joint7" type="revolute">
    <parent link="link6"/>
    <child link="link7"/>
    <origin xyz="0.088 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12" velocity="2.61" acceleration="20"/>
  </joint>
  <link name="link7">
    <collision>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><capsule radius="0.05" length="0.06"/></geometry>
    </collision>
  </link>

  <joint name="flange_joint" type="fixed">
    <parent link="link7"/>
    <child link="flange"/>
    <origin xyz="0 0 0.107" rpy="0 0 0"/>
  </joint>
  <link name="flange"/>

  <joint name="hand_joint" type="fixed">
    <parent link="flange"/>
    <child link="hand"/>
    <origin xyz="0 0 0" rpy="0 0 -0.7853981633974483"/>
  </joint>
  <link name="hand">
    <collision>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><box size="0.06 0.2 0.07"/></geometry>
    </collision>
  </link>

  <joint name="tcp_joint" type="fixed">
    <parent link="hand"/>
    <child link="tcp"/>
    <origin xyz="0 0 0.1034" rpy="0 0 0"/>
  </joint>
  <link name="tcp"/>

  <joint name="left_finger_joint" type="fixed">
    <parent link="hand"/>
    <child link="left_finger"/>
    <origin xyz="0 0.04 0.0584" rpy="0 0 0"/>
  </joint>
  <link name="left_finger">
    <collision>
      <origin xyz="0 0.01 0.025" rpy="0 0 0"/>
      <geometry><box size="0.02 0.02 0.05"/></geometry>
    </collision>
  </link>

  <joint name="right_finger_joint" type="fixed">
    <parent link="hand"/>
    <child link="right_finger"/>
    <origin xyz="0 -0.04 0.0584" rpy="0 0 0"/>
  </joint>
  <link name="right_finger">
    <collision>
      <origin xyz="0 -0.01 0.025" rpy="0 0 0"/>
      <geometry><box size="0.02 0.02 0.05"/></geometry>
    </collision>
  </link>
</robot>
