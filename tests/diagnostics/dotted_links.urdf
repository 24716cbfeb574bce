<robot name="dotted_links">
  <link name="palm"/>
  <link name="link_3.0"/>
  <link name="link_11.0_tip"/>
  <joint name="joint_3.0" type="revolute">
    <parent link="palm"/><child link="link_3.0"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" velocity="1"/>
  </joint>
  <joint name="joint_11.0" type="revolute">
    <origin xyz="0 0 0.05"/>
    <parent link="link_3.0"/><child link="link_11.0_tip"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" velocity="1"/>
  </joint>
</robot>
