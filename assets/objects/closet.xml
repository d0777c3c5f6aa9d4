<!-- The rigid wooden closet of the paper (Sec. IV-A-2): 6 kg, 0.80 x 0.30 x 1.70 m, carried
     upright. Body frame at the closet's centre; x points from the human's side to the robots'.
     Site positions here are the defaults; cocarry_env/scene.py moves them to match the
     configured size and handle height. Robot grasp sites: x axis = outward approach normal. -->
<mujoco model="closet">
  <compiler angle="radian"/>
  <worldbody>
    <body name="closet">
      <freejoint name="closet"/>
      <geom name="shell" type="box" size="0.15 0.40 0.85" mass="6" rgba="0.62 0.45 0.28 1"
            contype="1" conaffinity="1" friction="0.8 0.01 0.001"/>
      <geom name="door_line" type="box" size="0.002 0.003 0.83" pos="-0.151 0 0" rgba="0.3 0.2 0.1 1"
            contype="0" conaffinity="0" mass="0"/>
      <site name="human_left" pos="-0.15 0.25 0.05" size="0.02" rgba="0.9 0.6 0.2 1"/>
      <site name="human_right" pos="-0.15 -0.25 0.05" size="0.02" rgba="0.9 0.6 0.2 1"/>
      <site name="robot_c" pos="0.15 0 0.05" size="0.02" rgba="0.2 0.6 0.9 1"/>
      <site name="robot_0" pos="0.15 -0.25 0.05" size="0.02" rgba="0.2 0.6 0.9 1"/>
      <site name="robot_1" pos="0.15 0.25 0.05" size="0.02" rgba="0.2 0.6 0.9 1"/>
      <site name="robot_2" pos="0 -0.40 0.05" quat="0.7071068 0 0 -0.7071068" size="0.02" rgba="0.2 0.6 0.9 1"/>
      <site name="robot_3" pos="0 0.40 0.05" quat="0.7071068 0 0 0.7071068" size="0.02" rgba="0.2 0.6 0.9 1"/>
    </body>
  </worldbody>
</mujoco>
