<robot name="unknown_mimic">
  <link name="a"/>
  <link name="b"/>
  <joint name="j" type="revolute">
    <parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" velocity="1"/>
    <mimic joint="no_such_joint" multiplier="2"/>
  </joint>
</robot>
