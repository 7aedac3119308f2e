<!-- ABB IRB 14000 YuMi with two Smart Grippers, from primitive geometry.
     Kinematics, limits and sources: README.md beside this file. -->
<mujoco model="yumi">
  <!-- eulerseq="XYZ" (fixed axes) makes euler="r p y" the URDF rpy of the source exactly. -->
  <compiler angle="radian" eulerseq="XYZ" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>

  <default>
    <default class="yumi">
      <joint axis="0 0 1"/>
      <!-- Axes 1, 2, 7, 3: the large shoulder/elbow drives. -->
      <default class="big">
        <joint armature="0.1" damping="1"/>
        <position kp="3000" kv="60" inheritrange="1"/>
        <default class="axis_1"><joint range="-2.94087978961 2.94087978961"/></default>
        <default class="axis_2"><joint range="-2.50454747661 0.759218224618"/></default>
        <default class="axis_7"><joint range="-2.94087978961 2.94087978961"/></default>
        <default class="axis_3"><joint range="-2.15548162621 1.3962634016"/></default>
      </default>
      <!-- Axes 4, 5, 6: the wrist drives. -->
      <default class="wrist">
        <joint armature="0.02" damping="0.2"/>
        <position kp="300" kv="6" inheritrange="1"/>
        <default class="axis_4"><joint range="-5.06145483078 5.06145483078"/></default>
        <default class="axis_5"><joint range="-1.53588974176 2.40855436775"/></default>
        <default class="axis_6"><joint range="-3.99680398707 3.99680398707"/></default>
      </default>
      <!-- Smart Gripper finger: 0 (closed) to 25 mm, grip force at most 20 N. -->
      <default class="finger">
        <joint type="slide" axis="-1 0 0" range="0 0.025" armature="0.01" damping="2"/>
        <position kp="1000" kv="20" forcerange="-20 20" inheritrange="1"/>
      </default>
      <!-- The suction cup's pneumatic stroke: 0 extended (8 mm past the fingertips, for vacuum
           work), -0.05 retracted (42 mm behind them, clear of finger work). No joint range: the
           cylinder's end stops are its actuator's control range (an IK limit on a frozen joint
           would only get in the way). A small pneumatic cylinder (about 100 N at 6 bar) holds the
           cup out against a press. -->
      <default class="vacuum_stroke">
        <joint type="slide" axis="0 0 1" limited="false" armature="0.2" damping="1"/>
        <position kp="20000" kv="130" ctrlrange="-0.05 0" forcerange="-100 100"/>
      </default>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" density="0"/>
        <default class="visual_body"><geom type="box" material="yumi_grey"/></default>
        <default class="visual_joint"><geom type="cylinder" material="yumi_dark"/></default>
        <default class="visual_link"><geom type="capsule" material="yumi_grey"/></default>
        <default class="visual_gripper"><geom material="gripper_dark"/></default>
        <default class="visual_finger"><geom material="finger_metal"/></default>
      </default>
      <!-- Collision bits: 1 body and cell, 2 right arm, 4 left arm. An arm never tests
           itself (its chain cannot fold into itself in the poses used), but it tests the
           other arm, the body and everything in the cell. -->
      <default class="collision">
        <geom type="capsule" group="3" rgba="0.8 0.3 0.3 0.4" friction="1 0.005 0.0001"/>
        <default class="collision_body"><geom type="box" contype="1" conaffinity="7"/></default>
        <default class="collision_r"><geom contype="2" conaffinity="5"/></default>
        <default class="collision_l"><geom contype="4" conaffinity="3"/></default>
        <!-- Fingers and vacuum pads: stiff contacts (solref 4 ms, critically damped; solimp
             0.99-0.999 within 1 mm), measured to hold a 4 g piece with 0.5 mm penetration where
             the defaults let the fingers sink through it (shared/facts/physics.md). -->
        <default class="grip_r">
          <geom contype="2" conaffinity="5" solref="0.004 1" solimp="0.99 0.999 0.001 0.5 2"/>
          <default class="finger_r"><geom condim="4" friction="1 0.02 0.0001"/></default>
          <default class="pad_r"><geom margin="0.001" solref="0.02 1" solimp="0.9 0.95 0.001 0.5 2"/></default>
        </default>
        <default class="grip_l">
          <geom contype="4" conaffinity="3" solref="0.004 1" solimp="0.99 0.999 0.001 0.5 2"/>
          <default class="finger_l"><geom condim="4" friction="1 0.02 0.0001"/></default>
          <default class="pad_l"><geom margin="0.001" solref="0.02 1" solimp="0.9 0.95 0.001 0.5 2"/></default>
        </default>
      </default>
    </default>
  </default>

  <asset>
    <material name="yumi_grey" rgba="0.86 0.87 0.88 1"/>
    <material name="yumi_dark" rgba="0.35 0.36 0.38 1"/>
    <material name="gripper_dark" rgba="0.2 0.2 0.22 1"/>
    <material name="finger_metal" rgba="0.65 0.66 0.68 1"/>
  </asset>

  <worldbody>
    <!-- Body frame = ORE yumi_body: origin at the underside of the base, x forward, z up. -->
    <body name="yumi_body" childclass="yumi">
      <geom class="visual_body" name="base_visual" pos="-0.07 0 0.03" size="0.1995 0.248 0.03"/>
      <geom class="visual_body" name="torso_visual" pos="-0.11 0 0.21" size="0.14 0.1 0.15"/>
      <geom class="visual_body" name="shoulder_visual" pos="-0.09 0 0.44" size="0.11 0.07 0.08"/>
      <geom class="collision_body" name="base_collision" pos="-0.07 0 0.03" size="0.1995 0.248 0.03" mass="14.9"/>
      <geom class="collision_body" name="torso_collision" pos="-0.11 0 0.21" size="0.14 0.1 0.15" mass="9.0"/>
      <geom class="collision_body" name="shoulder_collision" pos="-0.09 0 0.44" size="0.11 0.07 0.08" mass="2.0"/>
      <body name="yumi_link_1_r" pos="0.05355 -0.0725 0.41492" euler="-0.9795 -0.5682 -2.3155" gravcomp="1">
        <joint name="yumi_joint_1_r" class="axis_1"/>
        <geom class="visual_joint" size="0.050 0.045"/>
        <geom class="visual_link" fromto="0 0 0 0.03 0 0.1" size="0.044"/>
        <geom class="collision_r" fromto="0 0 0 0.03 0 0.1" size="0.050" mass="1.4"/>
        <body name="yumi_link_2_r" pos="0.03 0.0 0.1" euler="1.57079632679 0 0" gravcomp="1">
          <joint name="yumi_joint_2_r" class="axis_2"/>
          <geom class="visual_joint" size="0.045 0.041"/>
          <geom class="visual_link" fromto="0 0 0 -0.03 0.17283 0" size="0.039"/>
          <geom class="collision_r" fromto="0 0 0 -0.03 0.17283 0" size="0.045" mass="1.2"/>
          <body name="yumi_link_3_r" pos="-0.03 0.17283 0.0" euler="-1.57079632679 0 0" gravcomp="1">
            <joint name="yumi_joint_7_r" class="axis_7"/>
            <geom class="visual_joint" size="0.042 0.038"/>
            <geom class="visual_link" fromto="0 0 0 -0.04188 0 0.07873" size="0.036"/>
            <geom class="collision_r" fromto="0 0 0 -0.04188 0 0.07873" size="0.042" mass="1.0"/>
            <body name="yumi_link_4_r" pos="-0.04188 0.0 0.07873" euler="1.57079632679 -1.57079632679 0" gravcomp="1">
              <joint name="yumi_joint_3_r" class="axis_3"/>
              <geom class="visual_joint" size="0.040 0.036"/>
              <geom class="visual_link" fromto="0 0 0 0.0405 0.16461 0" size="0.034"/>
              <geom class="collision_r" fromto="0 0 0 0.0405 0.16461 0" size="0.040" mass="0.9"/>
              <body name="yumi_link_5_r" pos="0.0405 0.16461 0.0" euler="-1.57079632679 0 0" gravcomp="1">
                <joint name="yumi_joint_4_r" class="axis_4"/>
                <geom class="visual_joint" size="0.035 0.032"/>
                <geom class="visual_link" fromto="0 0 0 -0.027 0 0.10039" size="0.029"/>
                <geom class="collision_r" fromto="0 0 0 -0.027 0 0.10039" size="0.035" mass="0.6"/>
                <body name="yumi_link_6_r" pos="-0.027 0 0.10039" euler="1.57079632679 0 0" gravcomp="1">
                  <joint name="yumi_joint_5_r" class="axis_5"/>
                  <geom class="visual_joint" size="0.033 0.030"/>
                  <geom class="visual_link" fromto="0 0 0 0.027 0.029 0" size="0.027"/>
                  <geom class="collision_r" fromto="0 0 0 0.027 0.029 0" size="0.033" mass="0.45"/>
                  <body name="yumi_link_7_r" pos="0.027 0.029 0.0" euler="-1.57079632679 0 0" gravcomp="1">
                    <joint name="yumi_joint_6_r" class="axis_6"/>
                    <geom class="visual_joint" size="0.030 0.027"/>
                    <geom class="collision_r" type="cylinder" pos="0 0 0.0035" size="0.030 0.0035" mass="0.15"/>
                    <body name="gripper_r_base" pos="0 0 0.007" euler="0 0 3.14159265359" gravcomp="1">
                      <geom class="visual_gripper" type="box" pos="0 0 0.042" size="0.037 0.027 0.042"/>
                      <geom class="visual_gripper" type="cylinder" pos="0 0 0.004" size="0.03 0.004"/>
                      <geom class="collision_r" type="box" pos="0 0 0.042" size="0.04 0.03 0.042" mass="0.3"/>
                      <site name="tcp_r" pos="0 0 0.136"/>
                      <!-- Vacuum module beside the fingers: stem on the housing, pad on a pneumatic stroke: 8 mm past
                           the fingertips to pick, 42 mm behind them otherwise. -->
                      <geom class="visual_gripper" type="cylinder" pos="0 0.036 0.0775" size="0.006 0.0075"/>
                      <geom class="collision_r" type="cylinder" pos="0 0.036 0.0775" size="0.006 0.0075" mass="0.02"/>
                      <body name="gripper_r_vacuum" pos="0 0.04 0.1407" gravcomp="1">
                        <joint name="gripper_r_vacuum_stroke" class="vacuum_stroke"/>
                        <!-- the cylinder's rod, inside the stem when retracted -->
                        <geom class="visual_gripper" type="cylinder" pos="0 -0.004 -0.03" size="0.003 0.027"/>
                        <geom class="visual_gripper" type="cylinder" size="0.01 0.003" rgba="0.1 0.1 0.1 1"/>
                        <geom class="pad_r" name="gripper_r_vacuum_pad" type="cylinder" size="0.01 0.003" mass="0.005"/>
                        <site name="vacuum_r" pos="0 0 0.003"/>
                      </body>
                      <body name="gripper_r_finger_r" pos="0 -0.0065 0.0837" gravcomp="1">
                        <joint name="gripper_r_joint" class="finger"/>
                        <geom class="visual_finger" type="box" pos="-0.005 0 0.026" size="0.005 0.009 0.026"/>
                        <geom class="finger_r" type="box" pos="-0.005 0 0.026" size="0.005 0.009 0.026" mass="0.025"/>
                      </body>
                      <body name="gripper_r_finger_l" pos="0 0.0065 0.0837" euler="0 0 3.14159265359" gravcomp="1">
                        <joint name="gripper_r_joint_m" class="finger"/>
                        <geom class="visual_finger" type="box" pos="-0.005 0 0.026" size="0.005 0.009 0.026"/>
                        <geom class="finger_r" type="box" pos="-0.005 0 0.026" size="0.005 0.009 0.026" mass="0.025"/>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="yumi_link_1_l" pos="0.05355 0.07250 0.41492" euler="0.9781 -0.5716 2.3180" gravcomp="1">
        <joint name="yumi_joint_1_l" class="axis_1"/>
        <geom class="visual_joint" size="0.050 0.045"/>
        <geom class="visual_link" fromto="0 0 0 0.03 0 0.1" size="0.044"/>
        <geom class="collision_l" fromto="0 0 0 0.03 0 0.1" size="0.050" mass="1.4"/>
        <body name="yumi_link_2_l" pos="0.03 0.0 0.1" euler="1.57079632679 0 0" gravcomp="1">
          <joint name="yumi_joint_2_l" class="axis_2"/>
          <geom class="visual_joint" size="0.045 0.041"/>
          <geom class="visual_link" fromto="0 0 0 -0.03 0.17283 0" size="0.039"/>
          <geom class="collision_l" fromto="0 0 0 -0.03 0.17283 0" size="0.045" mass="1.2"/>
          <body name="yumi_link_3_l" pos="-0.03 0.17283 0.0" euler="-1.57079632679 0 0" gravcomp="1">
            <joint name="yumi_joint_7_l" class="axis_7"/>
            <geom class="visual_joint" size="0.042 0.038"/>
            <geom class="visual_link" fromto="0 0 0 -0.04188 0 0.07873" size="0.036"/>
            <geom class="collision_l" fromto="0 0 0 -0.04188 0 0.07873" size="0.042" mass="1.0"/>
            <body name="yumi_link_4_l" pos="-0.04188 0.0 0.07873" euler="1.57079632679 -1.57079632679 0" gravcomp="1">
              <joint name="yumi_joint_3_l" class="axis_3"/>
              <geom class="visual_joint" size="0.040 0.036"/>
              <geom class="visual_link" fromto="0 0 0 0.0405 0.16461 0" size="0.034"/>
              <geom class="collision_l" fromto="0 0 0 0.0405 0.16461 0" size="0.040" mass="0.9"/>
              <body name="yumi_link_5_l" pos="0.0405 0.16461 0.0" euler="-1.57079632679 0 0" gravcomp="1">
                <joint name="yumi_joint_4_l" class="axis_4"/>
                <geom class="visual_joint" size="0.035 0.032"/>
                <geom class="visual_link" fromto="0 0 0 -0.027 0 0.10039" size="0.029"/>
                <geom class="collision_l" fromto="0 0 0 -0.027 0 0.10039" size="0.035" mass="0.6"/>
                <body name="yumi_link_6_l" pos="-0.027 0 0.10039" euler="1.57079632679 0 0" gravcomp="1">
                  <joint name="yumi_joint_5_l" class="axis_5"/>
                  <geom class="visual_joint" size="0.033 0.030"/>
                  <geom class="visual_link" fromto="0 0 0 0.027 0.029 0" size="0.027"/>
                  <geom class="collision_l" fromto="0 0 0 0.027 0.029 0" size="0.033" mass="0.45"/>
                  <body name="yumi_link_7_l" pos="0.027 0.029 0.0" euler="-1.57079632679 0 0" gravcomp="1">
                    <joint name="yumi_joint_6_l" class="axis_6"/>
                    <geom class="visual_joint" size="0.030 0.027"/>
                    <geom class="collision_l" type="cylinder" pos="0 0 0.0035" size="0.030 0.0035" mass="0.15"/>
                    <body name="gripper_l_base" pos="0 0 0.007" euler="0 0 3.14159265359" gravcomp="1">
                      <geom class="visual_gripper" type="box" pos="0 0 0.042" size="0.037 0.027 0.042"/>
                      <geom class="visual_gripper" type="cylinder" pos="0 0 0.004" size="0.03 0.004"/>
                      <geom class="collision_l" type="box" pos="0 0 0.042" size="0.04 0.03 0.042" mass="0.3"/>
                      <site name="tcp_l" pos="0 0 0.136"/>
                      <!-- Vacuum module beside the fingers: stem on the housing, pad on a pneumatic stroke: 8 mm past
                           the fingertips to pick, 42 mm behind them otherwise. -->
                      <geom class="visual_gripper" type="cylinder" pos="0 0.036 0.0775" size="0.006 0.0075"/>
                      <geom class="collision_l" type="cylinder" pos="0 0.036 0.0775" size="0.006 0.0075" mass="0.02"/>
                      <body name="gripper_l_vacuum" pos="0 0.04 0.1407" gravcomp="1">
                        <joint name="gripper_l_vacuum_stroke" class="vacuum_stroke"/>
                        <!-- the cylinder's rod, inside the stem when retracted -->
                        <geom class="visual_gripper" type="cylinder" pos="0 -0.004 -0.03" size="0.003 0.027"/>
                        <geom class="visual_gripper" type="cylinder" size="0.01 0.003" rgba="0.1 0.1 0.1 1"/>
                        <geom class="pad_l" name="gripper_l_vacuum_pad" type="cylinder" size="0.01 0.003" mass="0.005"/>
                        <site name="vacuum_l" pos="0 0 0.003"/>
                      </body>
                      <body name="gripper_l_finger_r" pos="0 -0.0065 0.0837" gravcomp="1">
                        <joint name="gripper_l_joint" class="finger"/>
                        <geom class="visual_finger" type="box" pos="-0.005 0 0.026" size="0.005 0.009 0.026"/>
                        <geom class="finger_l" type="box" pos="-0.005 0 0.026" size="0.005 0.009 0.026" mass="0.025"/>
                      </body>
                      <body name="gripper_l_finger_l" pos="0 0.0065 0.0837" euler="0 0 3.14159265359" gravcomp="1">
                        <joint name="gripper_l_joint_m" class="finger"/>
                        <geom class="visual_finger" type="box" pos="-0.005 0 0.026" size="0.005 0.009 0.026"/>
                        <geom class="finger_l" type="box" pos="-0.005 0 0.026" size="0.005 0.009 0.026" mass="0.025"/>
                      </body>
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

  <contact>
    <!-- Link 1 is mounted inside the shoulder; the body is welded to the world, so MuJoCo's
         parent-child filter does not apply to it. -->
    <exclude body1="yumi_body" body2="yumi_link_1_r"/>
    <exclude body1="yumi_body" body2="yumi_link_1_l"/>
  </contact>

  <equality>
    <!-- The two fingers of each gripper move together, as the Smart Gripper's single servo drives them. -->
    <joint joint1="gripper_r_joint_m" joint2="gripper_r_joint" polycoef="0 1 0 0 0" solref="0.005 1"/>
    <joint joint1="gripper_l_joint_m" joint2="gripper_l_joint" polycoef="0 1 0 0 0" solref="0.005 1"/>
  </equality>

  <actuator>
    <position name="yumi_joint_1_r" joint="yumi_joint_1_r" class="big"/>
    <position name="yumi_joint_2_r" joint="yumi_joint_2_r" class="big"/>
    <position name="yumi_joint_7_r" joint="yumi_joint_7_r" class="big"/>
    <position name="yumi_joint_3_r" joint="yumi_joint_3_r" class="big"/>
    <position name="yumi_joint_4_r" joint="yumi_joint_4_r" class="wrist"/>
    <position name="yumi_joint_5_r" joint="yumi_joint_5_r" class="wrist"/>
    <position name="yumi_joint_6_r" joint="yumi_joint_6_r" class="wrist"/>
    <position name="gripper_r" joint="gripper_r_joint" class="finger"/>
    <position name="yumi_joint_1_l" joint="yumi_joint_1_l" class="big"/>
    <position name="yumi_joint_2_l" joint="yumi_joint_2_l" class="big"/>
    <position name="yumi_joint_7_l" joint="yumi_joint_7_l" class="big"/>
    <position name="yumi_joint_3_l" joint="yumi_joint_3_l" class="big"/>
    <position name="yumi_joint_4_l" joint="yumi_joint_4_l" class="wrist"/>
    <position name="yumi_joint_5_l" joint="yumi_joint_5_l" class="wrist"/>
    <position name="yumi_joint_6_l" joint="yumi_joint_6_l" class="wrist"/>
    <position name="gripper_l" joint="gripper_l_joint" class="finger"/>
    <!-- Vacuum: ctrl 0 off, 1 on; gain = holding force in N (README: Vacuum). Appended after the
         16 joint actuators so that ctrl[:16] stays the joints and fingers. -->
    <adhesion name="vacuum_r" body="gripper_r_vacuum" ctrlrange="0 1" gain="10"/>
    <adhesion name="vacuum_l" body="gripper_l_vacuum" ctrlrange="0 1" gain="10"/>
    <position name="vacuum_r_stroke" joint="gripper_r_vacuum_stroke" class="vacuum_stroke"/>
    <position name="vacuum_l_stroke" joint="gripper_l_vacuum_stroke" class="vacuum_stroke"/>
  </actuator>

  <!-- Datasheet speed limits (rad/s, m/s for a finger); MuJoCo has no joint speed attribute,
       so they are named numerics: max_velocity/<joint>.
       Acceleration and jerk limits (rad/s², rad/s³) are derived from the datasheet's TCP limits
       (11 m/s²; 0 to 1 m/s in 0.12 s, hence a TCP jerk of 11 / (0.12 - 1/11) = 378 m/s³):
       max_acceleration = 11 / r and max_jerk = 378 / r, r the largest distance from the joint's
       axis to the TCP over the poses of the cell (README.md, "Acceleration and jerk limits"). -->
  <custom>
    <numeric name="max_velocity/yumi_joint_1_r" data="3.14159265359"/>
    <numeric name="max_velocity/yumi_joint_2_r" data="3.14159265359"/>
    <numeric name="max_velocity/yumi_joint_7_r" data="3.14159265359"/>
    <numeric name="max_velocity/yumi_joint_3_r" data="3.14159265359"/>
    <numeric name="max_velocity/yumi_joint_4_r" data="6.98131700798"/>
    <numeric name="max_velocity/yumi_joint_5_r" data="6.98131700798"/>
    <numeric name="max_velocity/yumi_joint_6_r" data="6.98131700798"/>
    <numeric name="max_velocity/gripper_r_joint" data="0.025"/>
    <numeric name="max_acceleration/yumi_joint_1_r" data="16.71"/>
    <numeric name="max_acceleration/yumi_joint_2_r" data="17.91"/>
    <numeric name="max_acceleration/yumi_joint_7_r" data="23.06"/>
    <numeric name="max_acceleration/yumi_joint_3_r" data="24.6"/>
    <numeric name="max_acceleration/yumi_joint_4_r" data="54.72"/>
    <numeric name="max_acceleration/yumi_joint_5_r" data="62.85"/>
    <numeric name="max_acceleration/yumi_joint_6_r" data="220"/>
    <numeric name="max_jerk/yumi_joint_1_r" data="574"/>
    <numeric name="max_jerk/yumi_joint_2_r" data="615"/>
    <numeric name="max_jerk/yumi_joint_7_r" data="792"/>
    <numeric name="max_jerk/yumi_joint_3_r" data="845"/>
    <numeric name="max_jerk/yumi_joint_4_r" data="1881"/>
    <numeric name="max_jerk/yumi_joint_5_r" data="2160"/>
    <numeric name="max_jerk/yumi_joint_6_r" data="7562"/>
    <numeric name="max_velocity/yumi_joint_1_l" data="3.14159265359"/>
    <numeric name="max_velocity/yumi_joint_2_l" data="3.14159265359"/>
    <numeric name="max_velocity/yumi_joint_7_l" data="3.14159265359"/>
    <numeric name="max_velocity/yumi_joint_3_l" data="3.14159265359"/>
    <numeric name="max_velocity/yumi_joint_4_l" data="6.98131700798"/>
    <numeric name="max_velocity/yumi_joint_5_l" data="6.98131700798"/>
    <numeric name="max_velocity/yumi_joint_6_l" data="6.98131700798"/>
    <numeric name="max_velocity/gripper_l_joint" data="0.025"/>
    <numeric name="max_acceleration/yumi_joint_1_l" data="16.71"/>
    <numeric name="max_acceleration/yumi_joint_2_l" data="17.91"/>
    <numeric name="max_acceleration/yumi_joint_7_l" data="23.06"/>
    <numeric name="max_acceleration/yumi_joint_3_l" data="24.6"/>
    <numeric name="max_acceleration/yumi_joint_4_l" data="54.72"/>
    <numeric name="max_acceleration/yumi_joint_5_l" data="62.85"/>
    <numeric name="max_acceleration/yumi_joint_6_l" data="220"/>
    <numeric name="max_jerk/yumi_joint_1_l" data="574"/>
    <numeric name="max_jerk/yumi_joint_2_l" data="615"/>
    <numeric name="max_jerk/yumi_joint_7_l" data="792"/>
    <numeric name="max_jerk/yumi_joint_3_l" data="845"/>
    <numeric name="max_jerk/yumi_joint_4_l" data="1881"/>
    <numeric name="max_jerk/yumi_joint_5_l" data="2160"/>
    <numeric name="max_jerk/yumi_joint_6_l" data="7562"/>
  </custom>

  <!-- qpos per arm: joints 1 2 7 3 4 5 6, the vacuum stroke, the two fingers.
       ctrl order: the 16 joint and finger actuators, vacuum_r, vacuum_l (off), then the two
       vacuum strokes (retracted). -->
  <!-- qpos order: right joints 1 2 7 3 4 5 6, right fingers, left joints 1 2 7 3 4 5 6, left fingers. -->
  <keyframe>
    <key name="calc"
         qpos="0 -2.2689 -2.3562 0.5236 0 0.6981 0  -0.05  0 0
               0 -2.2689 2.3562 0.5236 0 0.6981 0  -0.05  0 0"
         ctrl="0 -2.2689 -2.3562 0.5236 0 0.6981 0  0
               0 -2.2689 2.3562 0.5236 0 0.6981 0  0  0 0  -0.05 -0.05"/>
    <key name="home"
         qpos="0.7 -1.7 -0.8 1.0 -2.2 1.0 0.0  -0.05  0.0125 0.0125
               -0.7 -1.7 0.8 1.0 2.2 1.0 0.0  -0.05  0.0125 0.0125"
         ctrl="0.7 -1.7 -0.8 1.0 -2.2 1.0 0.0  0.0125
               -0.7 -1.7 0.8 1.0 2.2 1.0 0.0  0.0125  0 0  -0.05 -0.05"/>
  </keyframe>
</mujoco>
