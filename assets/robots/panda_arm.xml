<!--
  7-DoF arm like the Franka Emika Panda (FER), written from published numbers only
  (no meshes). Sources, with the numbers, in /work/shared/ROBOT_DATA.md section 1.

  Kinematics: Franka's modified (Craig) DH table (Franka docs, control_parameters,
  "dh-parameters.csv"): T_{i-1,i} = RotX(alpha_i) TransX(a_i) RotZ(q_i) TransZ(d_i).
  Because RotX and TransX commute, and RotZ and TransZ commute, this equals
  Trans(a_i, -d_i sin(alpha_i), d_i cos(alpha_i)) RotX(alpha_i) RotZ(q_i), so body i has
  pos = (a_i, -d_i sin alpha_i, d_i cos alpha_i), quat = RotX(alpha_i) and a hinge about its
  own z axis through its origin: every body frame IS the DH link frame i. That is what lets the
  Gaz et al. (RA-L 2019, supplementary Tables VIII/IX, column p-hat) CoMs and barycentric
  inertias, which are expressed in DH frame i, be written below unchanged.

  Root body link0 is the arm base at the model origin; this file is attached to the mobile
  base's arm_mount site with mujoco.MjSpec.attach.

  Every geom is visual only (contype=conaffinity=0): robots do not collide in cocarry; only the
  carried object collides with the floor (a documented simplification).
-->
<mujoco model="panda_arm">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="panda">
      <!-- Armature (reflected rotor inertia) and viscous damping are model choices, not Franka
           data: they make the joint-space dynamics well conditioned at dt = 1 ms and stand in
           for the motor/gear inertia the rigid-body identification does not contain. -->
      <joint type="hinge" axis="0 0 1" damping="1.0" armature="0.1"/>
      <geom contype="0" conaffinity="0" group="2" density="0"/>
      <site group="4"/>
      <default class="wrist">
        <joint armature="0.05"/>
      </default>
      <default class="white">
        <geom type="capsule" rgba="0.95 0.95 0.95 1"/>
      </default>
      <default class="dark">
        <geom type="cylinder" rgba="0.15 0.15 0.17 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="link0" childclass="panda">
      <!-- link0 is not in Gaz et al.; franka_ros inertial.yaml (marked "not official") value.
           It only matters when the arm rides on a moving base. -->
      <inertial pos="-0.041018 -0.00014 0.049974" mass="0.629769"
                fullinertia="3.15e-3 3.88e-3 4.285e-3 8.29e-7 1.5e-4 8.23e-6"/>
      <geom class="dark" fromto="0 0 0 0 0 0.14" size="0.075"/>
      <geom class="dark" type="box" pos="-0.08 0 0.05" size="0.05 0.06 0.05"/>

      <body name="link1" pos="0 0 0.333">
        <!-- Gaz link 1: m, cx, cy, Izz, Ixy identified. cz does not enter the fixed-base
             dynamics ("*" in the paper): -0.04762 m from franka_ros inertial.yaml.
             Ixx = Iyy = 0.7034/0.7066 kg m^2 in Gaz are not identifiable for a vertical joint 1
             and implausible (a 5 kg, ~0.26 m link); replaced by a solid-cylinder estimate
             r = 0.06 m, L = 0.26 m: m (3 r^2 + L^2) / 12 = 0.0325 kg m^2 (its m r^2 / 2 =
             0.0089 agrees with the identified Izz = 0.0091). The products Ixz, Iyz (also
             unidentifiable) are set to 0: with the geometric Ixx/Iyy, Gaz's Iyz = 0.0192 would
             make the tensor indefinite. -->
        <inertial pos="3.875e-3 2.081e-3 -0.04762" mass="4.970684"
                  fullinertia="0.0325 0.0325 9.1170e-3 -1.3900e-4 0 0"/>
        <joint name="joint1" range="-2.8973 2.8973" actuatorfrcrange="-87 87"/>
        <geom class="white" fromto="0 0 -0.19 0 0 -0.06" size="0.06"/>
        <geom class="dark" fromto="0 -0.065 0 0 0.065 0" size="0.06"/>

        <body name="link2" quat="0.7071067811865476 -0.7071067811865476 0 0">
          <inertial pos="-3.141e-3 -2.872e-2 3.495e-3" mass="0.646926"
                    fullinertia="7.9620e-3 2.8110e-2 2.5995e-2 -3.9250e-3 1.0254e-2 7.0400e-4"/>
          <joint name="joint2" range="-1.7628 1.7628" actuatorfrcrange="-87 87"/>
          <geom class="white" fromto="0 0 0 0 -0.2 0" size="0.06"/>

          <body name="link3" pos="0 -0.316 0" quat="0.7071067811865476 0.7071067811865476 0 0">
            <inertial pos="2.7518e-2 3.9252e-2 -6.6502e-2" mass="3.228604"
                      fullinertia="3.7242e-2 3.6155e-2 1.0830e-2 -4.7610e-3 -1.1396e-2 -1.2805e-2"/>
            <joint name="joint3" range="-2.8973 2.8973" actuatorfrcrange="-87 87"/>
            <geom class="white" fromto="0 0 -0.14 0 0 -0.05" size="0.06"/>
            <geom class="white" fromto="0 0 -0.05 0.0825 0 0" size="0.055"/>

            <body name="link4" pos="0.0825 0 0" quat="0.7071067811865476 0.7071067811865476 0 0">
              <inertial pos="-5.317e-2 1.04419e-1 2.7454e-2" mass="3.587895"
                        fullinertia="2.5853e-2 1.9552e-2 2.8323e-2 7.7960e-3 -1.3320e-3 8.6410e-3"/>
              <joint name="joint4" range="-3.0718 -0.0698" actuatorfrcrange="-87 87"/>
              <geom class="dark" fromto="0 0 -0.06 0 0 0.06" size="0.06"/>
              <geom class="white" fromto="0 0 0 -0.0825 0.1 0" size="0.055"/>
              <geom class="white" fromto="-0.0825 0.1 0 -0.0825 0.26 0" size="0.05"/>

              <body name="link5" pos="-0.0825 0.384 0" quat="0.7071067811865476 -0.7071067811865476 0 0">
                <inertial pos="-1.1953e-2 4.1065e-2 -3.8437e-2" mass="1.225946"
                          fullinertia="3.5549e-2 2.9474e-2 8.6270e-3 -2.1170e-3 -4.0370e-3 2.2900e-4"/>
                <joint name="joint5" class="wrist" range="-2.8973 2.8973" actuatorfrcrange="-12 12"/>
                <geom class="white" fromto="0 0 -0.12 0 0 -0.02" size="0.05"/>
                <geom class="dark" fromto="0 -0.055 0 0 0.055 0" size="0.05"/>

                <body name="link6" quat="0.7071067811865476 0.7071067811865476 0 0">
                  <inertial pos="6.0149e-2 -1.4117e-2 -1.0517e-2" mass="1.666555"
                            fullinertia="1.9640e-3 4.3540e-3 5.4330e-3 1.0900e-4 -1.1580e-3 3.4100e-4"/>
                  <joint name="joint6" class="wrist" range="-0.0175 3.7525" actuatorfrcrange="-12 12"/>
                  <geom class="white" fromto="0 0 -0.05 0 0 0.02" size="0.05"/>
                  <geom class="white" fromto="0 0 0 0.088 0 0" size="0.045"/>

                  <body name="link7" pos="0.088 0 0" quat="0.7071067811865476 0.7071067811865476 0 0">
                    <!-- Gaz link 7 is the link without the Franka Hand (franka_ros adds the hand
                         separately), so the SoftHand + sensor below are added on top. -->
                    <inertial pos="1.0517e-2 -4.252e-3 6.1597e-2" mass="0.735522"
                              fullinertia="1.2516e-2 1.0027e-2 4.8150e-3 -4.2800e-4 -1.1960e-3 -7.4100e-4"/>
                    <joint name="joint7" class="wrist" range="-2.8973 2.8973" actuatorfrcrange="-12 12"/>
                    <geom class="dark" fromto="0 0 -0.03 0 0 0.09" size="0.045"/>
                    <geom class="dark" fromto="0 0 0.09 0 0 0.107" size="0.032"/>

                    <!-- Flange: d = 0.107 m along link-7 z (DH "Flange" row); the -pi/4 turn
                         about z is the real flange's (franka_ros panda_hand joint rpy). -->
                    <body name="hand" pos="0 0 0.107" quat="0.9238795325112867 0 0 -0.3826834323650898">
                      <!-- Pisa/IIT SoftHand ~0.5 kg (Catalano et al. IJRR 2014, [U]) + ATI
                           Axia80 tool side 0.28 kg (ros2_net_ft_driver) = 0.78 kg, CoM 0.05 m
                           out along the approach axis; inertia of a solid 0.09 x 0.05 x 0.16 m
                           box (estimate). -->
                      <inertial pos="0 0 0.05" mass="0.78" diaginertia="1.83e-3 2.19e-3 0.69e-3"/>
                      <!-- F/T sensor frame between flange and hand: the force/torque sensors
                           below read the interaction between "hand" and link7 here. -->
                      <site name="ft_sensor" pos="0 0 0" size="0.01"/>
                      <geom class="dark" fromto="0 0 0 0 0 0.0254" size="0.04"/>
                      <geom type="box" pos="0 0 0.09" size="0.045 0.022 0.065" rgba="0.2 0.2 0.22 1"/>
                      <!-- Palm centre; its z axis is the approach direction. -->
                      <site name="grasp" pos="0 0 0.12" size="0.015" rgba="1 0.3 0.1 1"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!-- Joint torque actuators, limits = Franka tau_max (87 N m joints 1-4, 12 N m joints 5-7). -->
  <actuator>
    <motor name="joint1" joint="joint1" gear="1" ctrlrange="-87 87"/>
    <motor name="joint2" joint="joint2" gear="1" ctrlrange="-87 87"/>
    <motor name="joint3" joint="joint3" gear="1" ctrlrange="-87 87"/>
    <motor name="joint4" joint="joint4" gear="1" ctrlrange="-87 87"/>
    <motor name="joint5" joint="joint5" gear="1" ctrlrange="-12 12"/>
    <motor name="joint6" joint="joint6" gear="1" ctrlrange="-12 12"/>
    <motor name="joint7" joint="joint7" gear="1" ctrlrange="-12 12"/>
  </actuator>

  <sensor>
    <force name="ft_force" site="ft_sensor"/>
    <torque name="ft_torque" site="ft_sensor"/>
  </sensor>

  <custom>
    <!-- Elbow-up home, from IK: grasp site at (0.45, 0, 0.35) m in link0, joints 1, 3, 5 at 0 (arm in
         the x-z plane), hand z (approach) in that plane pointing forward and 60 deg below the
         horizontal, hand x up-forward, hand y = -y of link0; joint 7 = pi/4 (mid-range).
         A horizontal approach (hand z = +x) is NOT reachable at this point within Franka's limits:
         it needs q6 = q2 - q4 + pi/2 <= 3.7525, and the 0.227 m from link 7 to the grasp site
         puts the wrist within 0.23 m of the shoulder, which needs q4 ~ -3 and then q2 ~ 0.1,
         q6 ~ 4.6. In the x-z plane a horizontal approach at x = 0.45 m needs z >= ~0.6 m; at
         z = 0.35 m it needs x >= ~0.9 m; off-plane IK found only contorted poses (q5 ~ +-2.7).
         60 deg keeps every joint >= 0.33 rad inside its limits (45 deg: 0.165 rad, at joint 4). -->
    <numeric name="q_home" data="0 -0.589396 0 -2.733435 0 2.667638 0.785398"/>
    <!-- Joint speed limits dq_max [rad/s], Franka control-parameters-joint-panda.csv (current
         FER table; an older revision lists about 10 % more). -->
    <numeric name="v_max" data="2.175 2.175 2.175 2.175 2.61 2.61 2.61"/>
  </custom>
</mujoco>
