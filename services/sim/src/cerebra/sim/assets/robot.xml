<!-- TurtleBot3-Waffle-class differential-drive robot (docs/CONTRACTS.md).
     Frame origin = centre of the wheel axle; the free base sits at axle height.
     Footprint x in [-0.205, 0.077], y in [-0.155, 0.155]; wheel radius 0.033, separation 0.287.
     Collision geoms: chassis box (contype 2: touches walls/obstacles, never the floor),
     sphere wheels and a frictionless caster (contype 1: the floor only). -->
<mujoco>
  <worldbody>
    <body name="base" pos="0 0 0.033">
      <freejoint name="base_free"/>
      <geom name="chassis" type="box" pos="-0.064 0 0.047" size="0.141 0.155 0.045" mass="1.4"
            material="robot_body" contype="2" conaffinity="2" group="1"/>
      <geom name="deck" type="box" pos="-0.064 0 0.096" size="0.13 0.14 0.004" mass="0.05"
            material="robot_deck" contype="0" conaffinity="0" group="1"/>
      <geom name="lidar_housing" type="cylinder" pos="0 0 0.115" size="0.035 0.015" mass="0.1"
            material="robot_dark" contype="0" conaffinity="0" group="1"/>
      <geom name="caster" type="sphere" pos="-0.177 0 -0.018" size="0.015" mass="0.05" condim="1" priority="1"
            material="robot_dark" contype="1" conaffinity="1" group="1"/>
      <geom name="camera_housing" type="box" pos="0.07 0 0.08" size="0.008 0.04 0.012" mass="0.02"
            material="robot_dark" contype="0" conaffinity="0" group="1"/>
      <site name="lidar" pos="0 0 0.135" size="0.005"/>
      <camera name="front" pos="0.079 0 0.08" xyaxes="0 -1 0 0 0 1" fovy="48"/>
      <body name="wheel_left" pos="0 0.1435 0">
        <joint name="wheel_left" type="hinge" axis="0 1 0" damping="0.001" armature="0.002"/>
        <geom name="wheel_left" type="sphere" size="0.033" mass="0.1" friction="1.2 0.005 0.0001"
              rgba="0 0 0 0" contype="1" conaffinity="1" group="3"/>
        <geom name="wheel_left_visual" type="cylinder" size="0.033 0.009" zaxis="0 1 0" mass="0"
              material="robot_tyre" contype="0" conaffinity="0" group="1"/>
      </body>
      <body name="wheel_right" pos="0 -0.1435 0">
        <joint name="wheel_right" type="hinge" axis="0 1 0" damping="0.001" armature="0.002"/>
        <geom name="wheel_right" type="sphere" size="0.033" mass="0.1" friction="1.2 0.005 0.0001"
              rgba="0 0 0 0" contype="1" conaffinity="1" group="3"/>
        <geom name="wheel_right_visual" type="cylinder" size="0.033 0.009" zaxis="0 1 0" mass="0"
              material="robot_tyre" contype="0" conaffinity="0" group="1"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <velocity name="wheel_left" joint="wheel_left" kv="3" forcerange="-0.5 0.5" ctrlrange="-20 20"/>
    <velocity name="wheel_right" joint="wheel_right" kv="3" forcerange="-0.5 0.5" ctrlrange="-20 20"/>
  </actuator>
</mujoco>
