<!-- A point mass on two slide joints over a flat 100 x 100 arena (1 unit = 1 paper unit).
     Two position servos (kp, kv critically damped for the 1 kg mass) make the PD local
     controller: a control is a plain setpoint. Puddles and the goal are added as visual
     geoms by rrtpi_mj.domains.puddle from the domain's regions, so any layout renders. -->
<mujoco model="point_mass_puddle">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.01" integrator="implicitfast"/>
  <statistic center="50 50 0" extent="80"/>
  <visual>
    <global offwidth="1280" offheight="960" azimuth="90" elevation="-75"/>
    <quality shadowsize="2048"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.3 0.3 0.3" specular="0 0 0"/>
    <map znear="0.01" zfar="50"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.86 0.88 0.90" rgb2="0.80 0.82 0.85"
             width="512" height="512" mark="edge" markrgb="0.6 0.62 0.66"/>
    <material name="grid" texture="grid" texrepeat="10 10" reflectance="0"/>
    <material name="mass" rgba="0.15 0.35 0.85 1"/>
  </asset>
  <worldbody>
    <light name="sun" pos="50 50 150" dir="0 0 -1" directional="true" diffuse="0.45 0.45 0.45" specular="0 0 0"/>
    <camera name="top" pos="50 50 135" xyaxes="1 0 0 0 1 0" fovy="45"/>
    <geom name="floor" type="plane" pos="50 50 0" size="50 50 0.1" material="grid"
          contype="0" conaffinity="0"/>
    <body name="pointmass" pos="0 0 1">
      <joint name="root_x" type="slide" axis="1 0 0"/>
      <joint name="root_y" type="slide" axis="0 1 0"/>
      <geom name="pointmass" type="sphere" size="1.2" mass="1" material="mass"
            contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <actuator>
    <!-- omega = 40 rad/s; kv a little above 2 sqrt(kp m) = 80 because MuJoCo integrates the
         kp term explicitly: with kv = 92 the discrete motion at this timestep is monotone
         (no overshoot past the setpoint) and is within 2e-5 of it after 30 steps (0.3 s). -->
    <position name="servo_x" joint="root_x" kp="1600" kv="92"/>
    <position name="servo_y" joint="root_y" kp="1600" kv="92"/>
  </actuator>
</mujoco>
