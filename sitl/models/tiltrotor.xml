<mujoco model="tiltrotor">
  <!-- Plus-configuration quadcopter with each rotor on a tilt servo (Deshpande et al., DSCC 2020, Table 1).
       Nominal values equal vectorpilot/vehicles/tiltrotor.yaml; sitl.model applies that file on load.
       Body frame: x forward, y left, z up. Rotors: front (+x), left (+y), back (-x), right (-y). -->
  <compiler angle="radian" autolimits="true"/>
  <!-- implicit (not implicitfast): its Coriolis derivatives keep fast spins (over 50 rad/s) stable at 0.01 s -->
  <option timestep="0.01" integrator="implicit"/>
  <default>
    <default class="tiltrotor">
      <geom type="box" contype="0" conaffinity="0" group="2" density="0" rgba="0.25 0.25 0.3 1"/>
      <site group="5" size="0.005"/>
      <default class="collision">
        <geom contype="1" conaffinity="1" group="3" friction="0.8" rgba="0.6 0.2 0.2 0.3"/>
      </default>
      <default class="propeller">
        <geom type="cylinder" size="0.06 0.002" pos="0 0 0.025" rgba="0.8 0.8 0.85 0.5"/>
      </default>
      <default class="motor">
        <geom type="cylinder" size="0.014 0.012" pos="0 0 0.01" rgba="0.1 0.1 0.1 1"/>
      </default>
      <default class="thrust">
        <!-- ctrl is thrust in newtons; first-order lag with tau = 0.05 s (dyntype filterexact),
             the 6th gear entry is the drag moment per newton, k_m/k_f, signed by spin direction. -->
        <general dyntype="filterexact" dynprm="0.05" gaintype="fixed" gainprm="1" biastype="none"
                 ctrlrange="0 15" actearly="true"/>
      </default>
      <default class="tilt">
        <joint type="hinge" range="-1.0471975511965976 1.0471975511965976" damping="0" armature="0.001"/>
        <!-- velocity servo: torque = kv (rate command - rate); ctrl is the tilt rate in rad/s -->
        <velocity kv="0.2" ctrlrange="-6.283185307179586 6.283185307179586"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="core" pos="0 0 1" childclass="tiltrotor">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="1.3" diaginertia="0.006 0.006 0.010"/>
      <geom name="core_shell" size="0.05 0.05 0.02"/>
      <geom name="arm_x" size="0.13 0.008 0.005"/>
      <geom name="arm_y" size="0.008 0.13 0.005"/>
      <geom name="landing_gear" class="collision" size="0.06 0.06 0.04"/>
      <site name="imu"/>
      <body name="rotor_front" pos="0.13 0 0">
        <inertial pos="0 0 0" mass="0.05" diaginertia="2e-5 2e-5 3e-5"/>
        <joint name="tilt_front" class="tilt" axis="1 0 0"/>
        <geom name="motor_front" class="motor"/>
        <geom name="propeller_front" class="propeller"/>
        <site name="thrust_front"/>
      </body>
      <body name="rotor_left" pos="0 0.13 0">
        <inertial pos="0 0 0" mass="0.05" diaginertia="2e-5 2e-5 3e-5"/>
        <joint name="tilt_left" class="tilt" axis="0 1 0"/>
        <geom name="motor_left" class="motor"/>
        <geom name="propeller_left" class="propeller"/>
        <site name="thrust_left"/>
      </body>
      <body name="rotor_back" pos="-0.13 0 0">
        <inertial pos="0 0 0" mass="0.05" diaginertia="2e-5 2e-5 3e-5"/>
        <joint name="tilt_back" class="tilt" axis="1 0 0"/>
        <geom name="motor_back" class="motor"/>
        <geom name="propeller_back" class="propeller"/>
        <site name="thrust_back"/>
      </body>
      <body name="rotor_right" pos="0 -0.13 0">
        <inertial pos="0 0 0" mass="0.05" diaginertia="2e-5 2e-5 3e-5"/>
        <joint name="tilt_right" class="tilt" axis="0 1 0"/>
        <geom name="motor_right" class="motor"/>
        <geom name="propeller_right" class="propeller"/>
        <site name="thrust_right"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <general name="thrust_front" class="thrust" site="thrust_front" gear="0 0 1 0 0 -0.025"/>
    <general name="thrust_left" class="thrust" site="thrust_left" gear="0 0 1 0 0 0.025"/>
    <general name="thrust_back" class="thrust" site="thrust_back" gear="0 0 1 0 0 -0.025"/>
    <general name="thrust_right" class="thrust" site="thrust_right" gear="0 0 1 0 0 0.025"/>
    <velocity name="tilt_front" class="tilt" joint="tilt_front"/>
    <velocity name="tilt_left" class="tilt" joint="tilt_left"/>
    <velocity name="tilt_back" class="tilt" joint="tilt_back"/>
    <velocity name="tilt_right" class="tilt" joint="tilt_right"/>
  </actuator>

  <sensor>
    <gyro name="gyro" site="imu"/>
    <accelerometer name="accelerometer" site="imu"/>
    <framequat name="orientation" objtype="site" objname="imu"/>
    <framepos name="position" objtype="site" objname="imu"/>
    <framelinvel name="velocity" objtype="site" objname="imu"/>
    <jointpos name="tilt_angle_front" joint="tilt_front"/>
    <jointpos name="tilt_angle_left" joint="tilt_left"/>
    <jointpos name="tilt_angle_back" joint="tilt_back"/>
    <jointpos name="tilt_angle_right" joint="tilt_right"/>
  </sensor>

  <keyframe>
    <!-- act holds the lagged rotor thrusts; hover thrust is m g / 4 -->
    <key name="hover" qpos="0 0 1 1 0 0 0 0 0 0 0" act="3.67875 3.67875 3.67875 3.67875" ctrl="3.67875 3.67875 3.67875 3.67875 0 0 0 0"/>
    <key name="landed" qpos="0 0 0.04 1 0 0 0 0 0 0 0" act="0 0 0 0" ctrl="0 0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
