<mujoco model="qbot2e_look">
  <!--
    The QBot 2e as it looks, for pictures alone: massless visual geoms (group 2, no contact) that the renderer and
    the viewer add to each robot's base. The simulated model never loads this file, so no run and no run's model
    digest depends on it. Shapes follow README.md "Look": the Kobuki shell with its bumper, a colour band and a
    marker plate (set per robot to its colour in the plots), the QBot 2e's two-deck frame on four posts with the
    computer between the decks, and the Kinect (the model's own box at z = 0.248 m) on its mast.
  -->
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="look">
      <geom contype="0" conaffinity="0" group="2" mass="0"/>
      <default class="post">
        <geom type="cylinder" size="0.006 0.0275" rgba="0.62 0.63 0.66 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="look" childclass="look">
      <!-- Kobuki base: the collision cylinder's shape, drawn, with a lighter bumper and a dark top cover -->
      <geom name="shell" type="cylinder" size="0.176 0.0547" pos="0 0 0.0595" rgba="0.14 0.14 0.15 1"/>
      <geom name="bumper" type="cylinder" size="0.1785 0.021" pos="0 0 0.034" rgba="0.3 0.3 0.32 1"/>
      <geom name="band" type="cylinder" size="0.1775 0.010" pos="0 0 0.092" rgba="1 1 1 1"/>
      <geom name="cover" type="cylinder" size="0.168 0.002" pos="0 0 0.1155" rgba="0.07 0.07 0.08 1"/>
      <!-- QBot 2e frame: lower deck on the base, upper deck (the model's own "frame" plate at z = 0.19 m) -->
      <geom name="lower_deck" type="cylinder" size="0.155 0.004" pos="0 0 0.124" rgba="0.86 0.86 0.88 1"/>
      <geom name="post_1" class="post" pos="0.085 0.095 0.1555"/>
      <geom name="post_2" class="post" pos="0.085 -0.095 0.1555"/>
      <geom name="post_3" class="post" pos="-0.085 0.095 0.1555"/>
      <geom name="post_4" class="post" pos="-0.085 -0.095 0.1555"/>
      <geom name="computer" type="box" size="0.055 0.075 0.018" pos="-0.035 0 0.146" rgba="0.1 0.1 0.11 1"/>
      <!-- Kinect mast from the upper deck to the Kinect's underside -->
      <geom name="mast" type="box" size="0.012 0.02 0.009" pos="0.05 0 0.2045" rgba="0.1 0.1 0.1 1"/>
      <geom name="kinect_face" type="box" size="0.002 0.125 0.016" pos="0.0825 0 0.248" rgba="0.22 0.22 0.25 1"/>
      <!-- a marker plate on the upper deck in the robot's colour, as labs tag robots for tracking: seen from above -->
      <geom name="marker" type="box" size="0.045 0.07 0.002" pos="-0.075 0 0.197" rgba="1 1 1 1"/>
    </body>
  </worldbody>
</mujoco>
