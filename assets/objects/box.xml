<!-- The bulky box of the paper (Sec. IV-A-1): 12 kg, 1.20 x 1.10 x 0.90 m, hanging on
     crisscross forklift moving straps. Body frame at the box's centre. Each strap is split
     in two tendons pinned to the box (NOTES.md): human side = shoulder -> top edge -> bottom
     edge; robot side = bottom edge -> top edge -> hand. Site positions are the defaults;
     cocarry_env/scene.py moves them to match the configured size. -->
<mujoco model="box">
  <compiler angle="radian"/>
  <worldbody>
    <body name="box">
      <freejoint name="box"/>
      <geom name="shell" type="box" size="0.60 0.55 0.45" mass="12" rgba="0.76 0.62 0.42 1"
            contype="1" conaffinity="1" friction="0.8 0.01 0.001"/>
      <!-- where the robots hold the straps' ends (above and outside these points); x axis =
           outward approach normal. robot_c serves a lone robot holding both straps. -->
      <site name="robot_c" pos="0.60 0 0.45" size="0.015" rgba="0.2 0.6 0.9 1"/>
      <site name="robot_0" pos="0.60 -0.35 0.45" size="0.015" rgba="0.2 0.6 0.9 1"/>
      <site name="robot_1" pos="0.60 0.35 0.45" size="0.015" rgba="0.2 0.6 0.9 1"/>
      <site name="robot_2" pos="0.30 -0.55 0.45" quat="0.7071068 0 0 -0.7071068" size="0.015" rgba="0.2 0.6 0.9 1"/>
      <site name="robot_3" pos="0.30 0.55 0.45" quat="0.7071068 0 0 0.7071068" size="0.015" rgba="0.2 0.6 0.9 1"/>
      <!-- strap i: robot_top_i/robot_bottom_i on the robots' side, human_top_i/human_bottom_i on the human's -->
      <site name="robot_top_0" pos="0.60 -0.35 0.45" size="0.015" rgba="0.1 0.1 0.6 1"/>
      <site name="robot_bottom_0" pos="0.60 -0.35 -0.45" size="0.015" rgba="0.1 0.1 0.6 1"/>
      <site name="robot_top_1" pos="0.60 0.35 0.45" size="0.015" rgba="0.1 0.1 0.6 1"/>
      <site name="robot_bottom_1" pos="0.60 0.35 -0.45" size="0.015" rgba="0.1 0.1 0.6 1"/>
      <site name="robot_top_2" pos="0.30 -0.55 0.45" size="0.015" rgba="0.1 0.1 0.6 1"/>
      <site name="robot_bottom_2" pos="0.30 -0.55 -0.45" size="0.015" rgba="0.1 0.1 0.6 1"/>
      <site name="robot_top_3" pos="0.30 0.55 0.45" size="0.015" rgba="0.1 0.1 0.6 1"/>
      <site name="robot_bottom_3" pos="0.30 0.55 -0.45" size="0.015" rgba="0.1 0.1 0.6 1"/>
      <site name="human_top_0" pos="-0.60 0.35 0.45" size="0.015" rgba="0.6 0.1 0.1 1"/>
      <site name="human_bottom_0" pos="-0.60 0.35 -0.45" size="0.015" rgba="0.6 0.1 0.1 1"/>
      <site name="human_top_1" pos="-0.60 -0.35 0.45" size="0.015" rgba="0.6 0.1 0.1 1"/>
      <site name="human_bottom_1" pos="-0.60 -0.35 -0.45" size="0.015" rgba="0.6 0.1 0.1 1"/>
      <site name="human_top_2" pos="-0.60 0.15 0.45" size="0.015" rgba="0.6 0.1 0.1 1"/>
      <site name="human_bottom_2" pos="-0.60 0.15 -0.45" size="0.015" rgba="0.6 0.1 0.1 1"/>
      <site name="human_top_3" pos="-0.60 -0.15 0.45" size="0.015" rgba="0.6 0.1 0.1 1"/>
      <site name="human_bottom_3" pos="-0.60 -0.15 -0.45" size="0.015" rgba="0.6 0.1 0.1 1"/>
    </body>
  </worldbody>
</mujoco>
