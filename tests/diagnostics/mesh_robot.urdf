<robot name="m">
  <link name="a"><collision><geometry><mesh filename="meshes/missing.stl"/></geometry></collision></link>
  <link name="b"><collision><geometry><mesh filename="broken.stl" scale="0.001 0.001 0.001"/></geometry></collision></link>
  <joint name="j" type="fixed"><parent link="a"/><child link="b"/></joint>
</robot>
