<!-- A planar three-link arm (hinges about z; j1 continuous) beside a wall: the packaged example
     of `rrtpi-mj run mjcf` (the "three_link" preset of rrtpi_mj.domains.arm.MjcfArm). The site
     "tip" must reach the target; geoms named wall_* are the hazards; every link counts. -->
<mujoco model="three-link">
  <compiler angle="radian"/>
  <option timestep="0.01"/>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1" contype="0" conaffinity="0"/>
    <camera name="top" pos="0 0 3"/>
    <body name="l1" pos="0 0 0.1">
      <joint name="j1" type="hinge" axis="0 0 1"/>
      <geom name="g1" type="capsule" fromto="0 0 0 0.3 0 0" size="0.02"/>
      <body name="l2" pos="0.3 0 0">
        <joint name="j2" type="hinge" axis="0 0 1" range="-2.5 2.5"/>
        <geom name="g2" type="capsule" fromto="0 0 0 0.3 0 0" size="0.02"/>
        <body name="l3" pos="0.3 0 0">
          <joint name="j3" type="hinge" axis="0 0 1" range="-2.5 2.5"/>
          <geom name="g3" type="capsule" fromto="0 0 0 0.2 0 0" size="0.02"/>
          <site name="tip" pos="0.2 0 0"/>
        </body>
      </body>
    </body>
    <geom name="wall_a" type="box" pos="0.45 0.35 0.1" size="0.05 0.2 0.1"/>
  </worldbody>
</mujoco>
