<!--
  The 3-link planar arm of Sutar et al. (2013), Section V and Table III.

  Links of 0.044 m and 0.01 kg with the mass at each link's midpoint; rotational
  inertia of a uniform thin rod about its CG, m*L^2/12 = 1.6133e-6 kg*m^2 about
  the axes perpendicular to the link (the axial moment, which no z hinge can
  excite, is 1/1000 of that to keep the inertia positive definite). Joint
  inertia 0.001 kg*m^2 (armature) and joint resistance 0.001 N*m*s/rad
  (damping) on every joint, one unlimited torque motor per joint.

  The arm moves in the x-y plane about z hinges. Gravity is along -z, i.e. along
  the hinge axes, so it does no work: this is the "horizontal" plane of motion.
  models/planar_n.xml.j2 renders this same arm (and the vertical plane, and N
  links); tests/test_model.py holds the two to the same dynamics.
-->
<mujoco model="planar3">
  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>
  <option timestep="0.0001" integrator="RK4" gravity="0 0 -9.81">
    <flag contact="disable"/>
  </option>

  <default>
    <joint type="hinge" axis="0 0 1" armature="0.001" damping="0.001" limited="false"/>
    <geom type="capsule" size="0.002" contype="0" conaffinity="0" rgba="0.3 0.5 0.8 1"/>
    <motor ctrllimited="false" gear="1"/>
  </default>

  <worldbody>
    <body name="link1" pos="0 0 0">
      <joint name="joint1"/>
      <inertial pos="0.022 0 0" mass="0.01" diaginertia="1.6133333333333333e-09 1.6133333333333333e-06 1.6133333333333333e-06"/>
      <geom name="link1" fromto="0 0 0 0.044 0 0"/>
      <body name="link2" pos="0.044 0 0">
        <joint name="joint2"/>
        <inertial pos="0.022 0 0" mass="0.01" diaginertia="1.6133333333333333e-09 1.6133333333333333e-06 1.6133333333333333e-06"/>
        <geom name="link2" fromto="0 0 0 0.044 0 0"/>
        <body name="link3" pos="0.044 0 0">
          <joint name="joint3"/>
          <inertial pos="0.022 0 0" mass="0.01" diaginertia="1.6133333333333333e-09 1.6133333333333333e-06 1.6133333333333333e-06"/>
          <geom name="link3" fromto="0 0 0 0.044 0 0"/>
          <site name="tip" pos="0.044 0 0" size="0.003"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="motor1" joint="joint1"/>
    <motor name="motor2" joint="joint2"/>
    <motor name="motor3" joint="joint3"/>
  </actuator>

  <keyframe>
    <key name="initial" qpos="0.69813 0.69813 0.69813"/>
  </keyframe>
</mujoco>
