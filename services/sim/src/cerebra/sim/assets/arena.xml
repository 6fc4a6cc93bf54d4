<!-- Arena template: lights, sky, textured floor and the robot (robot.xml).
     scenarios.py fills $offwidth, $offheight and $world (walls, obstacles, target) per episode. -->
<mujoco model="cerebra_arena">
  <compiler angle="radian"/>
  <option timestep="0.002" integrator="implicitfast"/>
  <visual>
    <global offwidth="$offwidth" offheight="$offheight"/>
    <quality shadowsize="0" offsamples="0"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.45 0.45 0.45" specular="0.05 0.05 0.05"/>
    <map znear="0.01" zfar="30"/>
  </visual>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.50 0.66 0.88" rgb2="0.78 0.85 0.93"
             width="256" height="256"/>
    <texture name="floor" type="2d" builtin="checker" rgb1="0.42 0.40 0.37" rgb2="0.52 0.50 0.46"
             width="256" height="256" mark="edge" markrgb="0.35 0.33 0.30"/>
    <material name="floor" texture="floor" texrepeat="8 8" texuniform="true" reflectance="0"/>
    <material name="wall" rgba="0.72 0.62 0.50 1" specular="0.1"/>
    <material name="inner_wall" rgba="0.60 0.55 0.48 1" specular="0.1"/>
    <material name="obstacle" rgba="0.20 0.35 0.65 1" specular="0.2"/>
    <material name="moving_obstacle" rgba="0.75 0.30 0.20 1" specular="0.2"/>
    <material name="target" rgba="1 1 1 1" emission="0.6" specular="0.1"/>
    <material name="robot_body" rgba="0.25 0.25 0.27 1"/>
    <material name="robot_deck" rgba="0.15 0.15 0.16 1"/>
    <material name="robot_dark" rgba="0.08 0.08 0.08 1"/>
    <material name="robot_tyre" rgba="0.05 0.05 0.05 1"/>
  </asset>
  <worldbody>
    <light name="sun" directional="true" pos="0 0 6" dir="0.3 0.2 -1" diffuse="0.55 0.55 0.55"
           specular="0.1 0.1 0.1" castshadow="false"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="floor" contype="1" conaffinity="1" group="2"/>
$world
  </worldbody>
  <include file="robot.xml"/>
</mujoco>
