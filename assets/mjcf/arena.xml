<mujoco model="arena">
  <!-- The lab floor and light shared by every scene: scene.xml of a robot includes it, the platoon composes on it. -->
  <!-- A handful of geoms: the bounding-volume midphase costs more than it saves here. -->
  <option>
    <flag midphase="disable"/>
  </option>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <quality shadowsize="1024"/>
    <global offwidth="1280" offheight="960"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.45 0.6 0.8" rgb2="0.1 0.1 0.15" width="256" height="256"/>
    <texture type="2d" name="grid" builtin="checker" mark="edge" rgb1="0.82 0.82 0.82" rgb2="0.72 0.72 0.72"
      markrgb="0.55 0.55 0.55" width="300" height="300"/>
    <material name="floor" texture="grid" texuniform="true" texrepeat="2 2" reflectance="0"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 4" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="floor"/>
  </worldbody>
</mujoco>
