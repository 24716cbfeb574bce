<robot name="m">
  <link name="a"><collision><geometry><mesh filename="a.stl"/></geometry></collision></link>
</robot>
