<mujoco model="qbot2e">
  <!--
    Quanser QBot 2e: a Yujin Kobuki base with the QBot 2e frame and Kinect.
    Every number is derived in README.md beside this file, with its source.
  -->
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.005" integrator="implicitfast"/>

  <default>
    <default class="qbot2e">
      <default class="wheel">
        <joint type="hinge" axis="0 1 0"/>
        <!-- The tyre: its mass and inertia, drawn as a cylinder. -->
        <geom type="cylinder" size="0.035 0.0103" euler="1.5707963267948966 0 0" mass="0.1" contype="0"
          conaffinity="0" group="2" rgba="0.15 0.15 0.15 1"/>
        <!-- Its contact: a sphere of the wheel's radius touches the floor at one point under the axle. -->
        <default class="tyre">
          <geom type="sphere" size="0.035" mass="0" contype="1" conaffinity="1" group="3" friction="1.0 0.005 0.0001"/>
        </default>
      </default>
      <default class="caster">
        <geom type="sphere" size="0.017" condim="1" priority="1" mass="0" rgba="0.6 0.6 0.6 1"/>
      </default>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2"/>
      </default>
      <default class="collision">
        <geom group="3"/>
      </default>
      <!-- Kobuki drive motor (assumed constants, README.md "Drive"): voltage input, 3 A current limit. -->
      <dcmotor gear="49.5833" motorconst="0.014925 0.014925" resistance="1.5" armature="2e-6" saturation="0 3 0"
        ctrlrange="-14.8 14.8"/>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="qbot2e" pos="0 0 0.0102">
      <freejoint name="root"/>
      <!-- Kobuki body: 2.15 kg (2.35 kg base less its two wheels), radius 0.176 m, height 0.10938 m. -->
      <geom name="base" class="collision" type="cylinder" size="0.176 0.05469" pos="0 0 0.05949" mass="2.15"
        rgba="0.2 0.2 0.2 1"/>
      <geom name="front_caster" class="caster" pos="0.115 0 0.0078"/>
      <geom name="back_caster" class="caster" pos="-0.135 0 0.0078"/>
      <site name="imu" pos="0 0 0.05"/>
      <body name="left_wheel" pos="0 0.1175 0.025">
        <joint name="left_wheel" class="wheel"/>
        <geom name="left_wheel" class="wheel"/>
        <geom name="left_tyre" class="tyre"/>
      </body>
      <body name="right_wheel" pos="0 -0.1175 0.025">
        <joint name="right_wheel" class="wheel"/>
        <geom name="right_wheel" class="wheel"/>
        <geom name="right_tyre" class="tyre"/>
      </body>
      <!-- QBot 2e frame, computer and Kinect: 2.15 kg, bringing the robot to 4.5 kg. -->
      <body name="frame">
        <geom name="frame" class="visual" type="cylinder" size="0.16 0.005" pos="0 0 0.19" mass="1.6"
          rgba="0.75 0.75 0.78 1"/>
        <geom name="kinect" class="visual" type="box" size="0.032 0.14 0.025" pos="0.05 0 0.248" mass="0.55"
          rgba="0.05 0.05 0.05 1"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <dcmotor name="left_wheel" joint="left_wheel" class="qbot2e"/>
    <dcmotor name="right_wheel" joint="right_wheel" class="qbot2e"/>
  </actuator>
</mujoco>
