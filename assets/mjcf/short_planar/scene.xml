<mujoco model="short_planar scene">
  <include file="short_planar.xml"/>
  <statistic center="0 0 0" extent="0.12"/>
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3"/>
    <global azimuth="120" elevation="-20"/>
  </visual>
  <worldbody>
    <light pos="0 -0.3 0.3" dir="0 1 -1"/>
    <!-- PaCMag's cylindrical workspace (radius = height = 65 mm), drawn only -->
    <geom name="workspace" type="cylinder" size="0.065 0.0325" contype="0" conaffinity="0"
          group="2" rgba="0.3 0.5 0.9 0.08"/>
  </worldbody>
</mujoco>
