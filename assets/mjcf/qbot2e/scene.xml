<mujoco model="qbot2e scene">
  <include file="qbot2e.xml"/>
  <include file="../arena.xml"/>

  <keyframe>
    <key name="home" qpos="0 0 0.0102 1 0 0 0 0 0"/>
  </keyframe>
</mujoco>
