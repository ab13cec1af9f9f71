<!--
  A HOAP-2-class humanoid written from primitives to the published figures (../shared/robot/hoap2.md;
  the chosen values are documented in docs/robot.md).  Units: m, kg, rad, s, N.
  Frame: x forward, y left, z up.  Joint and actuator names follow npimitate.sim.joints.JOINT_NAMES.
  Only the eight sole pads collide (with the floor); self-collision is out of scope.
-->
<mujoco model="hoap2">
  <compiler angle="radian" autolimits="true" inertiafromgeom="true"/>
  <!-- 4 ms steps, 8 per 32 ms control period; implicitfast treats the servo damping implicitly. -->
  <option timestep="0.004" integrator="implicitfast" solver="Newton" iterations="30"
          ls_iterations="10" tolerance="1e-10" cone="pyramidal">
    <!-- a diverged state must stay visible (non-finite) instead of being silently reset -->
    <flag autoreset="disable"/>
  </option>
  <size memory="2M"/>

  <default>
    <!-- geared servo: reflected rotor inertia (armature) and a little viscous gear friction -->
    <joint type="hinge" armature="0.01" damping="0.05"/>
    <geom contype="0" conaffinity="0" rgba="0.75 0.77 0.80 1"/>
    <site group="3" rgba="1 0.2 0.2 0.5"/>
    <!-- 9 N m rated servo: stiffness 40 N m/rad; velocity gain 2 N m s/rad (about rated torque / rated speed) -->
    <position kp="40" kv="2" forcerange="-9 9" inheritrange="1"/>
    <default class="grip">
      <joint armature="0.001" damping="0.01"/>
      <position kp="2" kv="0.05" forcerange="-1 1" inheritrange="1"/>
    </default>
    <default class="pad">
      <geom type="sphere" size="0.004" contype="2" conaffinity="0" condim="3" friction="1.0 0.005 0.0001"
            mass="0" rgba="0.1 0.1 0.1 1"/>
    </default>
    <default class="touch_site">
      <site type="sphere" size="0.008" group="3"/>
    </default>
  </default>

  <visual>
    <global offwidth="640" offheight="480"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" width="256" height="256" rgb1="0.85 0.85 0.85"
             rgb2="0.7 0.7 0.7"/>
    <material name="grid" texture="grid" texrepeat="8 8"/>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.65 0.8" rgb2="0.95 0.95 0.97"
             width="64" height="64"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0.5 -0.5 1.5" dir="-0.3 0.3 -1" directional="true"/>
    <geom name="floor" type="plane" size="2 2 0.05" material="grid" contype="0" conaffinity="2"
          friction="1.0 0.005 0.0001"/>
    <camera name="side" pos="0.08 -0.75 0.3" xyaxes="1 0.1 0 0 0 1"/>
    <camera name="front_left" pos="0.6 -0.45 0.4" xyaxes="0.6 0.8 0 -0.2 0.15 1"/>
    <!-- floating base: the pelvis origin stands about 0.29 m above the floor -->
    <body name="pelvis" pos="0 0 0.29">
      <freejoint name="root"/>
      <geom name="pelvis_geom" type="box" size="0.035 0.065 0.03" pos="-0.034 0 -0.02" mass="0.498"/>
      <site name="pelvis_site" pos="-0.034 0 0"/>
      <body name="chest" pos="0 0 0.02">
        <joint name="waist_pitch" pos="-0.034 0 0" axis="0 1 0" range="-0.017 1.571"/>
        <geom name="chest_geom" type="box" size="0.045 0.075 0.06" pos="-0.034 0 0.045" mass="2.376"
              rgba="0.2 0.35 0.7 1"/>
        <site name="imu_site" pos="-0.034 0 0.045"/>
        <body name="neck_link" pos="-0.034 0 0.09">
          <joint name="neck_pan" axis="0 0 1" range="-1.047 1.047"/>
          <geom name="neck_geom" type="cylinder" size="0.01 0.03" pos="0 0 0.03" mass="0.02"/>
          <body name="head" pos="0 0 0.081">
            <joint name="neck_tilt" axis="0 1 0" range="-0.262 1.047"/>
            <geom name="head_geom" type="box" size="0.03 0.035 0.025" pos="0.005 0 0.0" mass="0.068"
                  rgba="0.2 0.35 0.7 1"/>
          </body>
        </body>
        <body name="l_shoulder_pitch_link" pos="-0.034 0.0995 0.09">
          <joint name="l_shoulder_pitch" axis="0 -1 0" range="-1.588 2.635"/>
          <geom name="l_shoulder_geom" type="cylinder" size="0.02 0.015" euler="1.5708 0 0" mass="0.199"/>
          <body name="l_shoulder_roll_link">
            <joint name="l_shoulder_roll" axis="1 0 0" range="-0.0175 1.676"/>
            <geom name="l_shoulder_roll_geom" type="capsule" fromto="0 0 0 0 0 -0.03" size="0.018" mass="0.201"/>
            <body name="l_upperarm">
              <joint name="l_upperarm_yaw" axis="0 0 1" range="-1.588 1.588"/>
              <geom name="l_upperarm_geom" type="capsule" fromto="0 0 -0.03 0 0 -0.09" size="0.016"
                    mass="0.218"/>
              <body name="l_forearm" pos="0 0 -0.101">
                <joint name="l_elbow" axis="0 1 0" range="-2.007 0.017"/>
                <geom name="l_forearm_geom" type="capsule" fromto="0 0 -0.005 0 0 -0.075" size="0.015"
                      mass="0.168"/>
                <body name="l_hand" pos="0 0 -0.1">
                  <geom name="l_palm_geom" type="box" size="0.012 0.006 0.025" pos="0 -0.004 -0.02"
                        mass="0.037"/>
                  <site name="l_hand_site" pos="0 -0.012 -0.03"/>
                  <body name="l_finger" pos="0 -0.012 -0.045">
                    <joint name="l_hand_grip" class="grip" axis="1 0 0" range="0 1"/>
                    <geom name="l_finger_geom" type="capsule" fromto="0 0 0 0 0 -0.02" size="0.004" mass="0.01"/>
                  </body>
                <body name="object" pos="0 -0.0995 -0.03">
                  <!-- mass and inertia are set per episode (0 kg allowed); see robot.set_object_mass -->
                  <inertial pos="0 0 0" mass="0" diaginertia="0 0 0"/>
                  <geom name="object_geom" type="sphere" size="0.065" mass="0" rgba="0.9 0.45 0.1 1"/>
                  <site name="object_site"/>
                </body>
                </body>
              </body>
            </body>
          </body>
        </body>
        <body name="r_shoulder_pitch_link" pos="-0.034 -0.0995 0.09">
          <joint name="r_shoulder_pitch" axis="0 -1 0" range="-1.588 2.635"/>
          <geom name="r_shoulder_geom" type="cylinder" size="0.02 0.015" euler="1.5708 0 0" mass="0.199"/>
          <body name="r_shoulder_roll_link">
            <joint name="r_shoulder_roll" axis="1 0 0" range="-1.676 0.0175"/>
            <geom name="r_shoulder_roll_geom" type="capsule" fromto="0 0 0 0 0 -0.03" size="0.018" mass="0.201"/>
            <body name="r_upperarm">
              <joint name="r_upperarm_yaw" axis="0 0 1" range="-1.588 1.588"/>
              <geom name="r_upperarm_geom" type="capsule" fromto="0 0 -0.03 0 0 -0.09" size="0.016"
                    mass="0.218"/>
              <body name="r_forearm" pos="0 0 -0.101">
                <joint name="r_elbow" axis="0 1 0" range="-2.007 0.017"/>
                <geom name="r_forearm_geom" type="capsule" fromto="0 0 -0.005 0 0 -0.075" size="0.015"
                      mass="0.168"/>
                <body name="r_hand" pos="0 0 -0.1">
                  <geom name="r_palm_geom" type="box" size="0.012 0.006 0.025" pos="0 0.004 -0.02"
                        mass="0.037"/>
                  <site name="r_hand_site" pos="0 0.012 -0.03"/>
                  <body name="r_finger" pos="0 0.012 -0.045">
                    <joint name="r_hand_grip" class="grip" axis="-1 0 0" range="0 1"/>
                    <geom name="r_finger_geom" type="capsule" fromto="0 0 0 0 0 -0.02" size="0.004" mass="0.01"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="l_hip_yaw_link" pos="-0.034 0.0390 -0.055">
        <joint name="l_hip_yaw" axis="0 0 1" range="-0.541 1.588"/>
        <geom name="l_hip_yaw_geom" type="cylinder" size="0.015 0.006" pos="0 0 0.01" mass="0.039"/>
        <body name="l_hip_roll_link">
          <joint name="l_hip_roll" axis="1 0 0" range="-0.367 0.541"/>
          <geom name="l_hip_roll_geom" type="box" size="0.025 0.02 0.015" mass="0.439"/>
          <body name="l_thigh">
            <joint name="l_hip_pitch" axis="0 -1 0" range="-1.431 1.239"/>
            <geom name="l_thigh_geom" type="capsule" fromto="0 0 -0.015 0 0 -0.085" size="0.018"
                  mass="0.173" rgba="0.85 0.85 0.9 1"/>
            <body name="l_shank" pos="0 0 -0.1">
              <joint name="l_knee_pitch" axis="0 1 0" range="-0.017 2.269"/>
              <geom name="l_shank_geom" type="capsule" fromto="0 0 -0.01 0 0 -0.085" size="0.018"
                    mass="0.286" rgba="0.85 0.85 0.9 1"/>
              <body name="l_ankle_link" pos="0 0 -0.1">
                <joint name="l_ankle_pitch" axis="0 -1 0" range="-1.065 1.065"/>
                <geom name="l_ankle_geom" type="box" size="0.018 0.016 0.012" mass="0.171"/>
                <body name="l_foot">
                  <joint name="l_ankle_roll" axis="1 0 0" range="-0.436 0.436"/>
                  <geom name="l_foot_geom" type="box" size="0.03 0.022 0.006" pos="0.01 0 -0.018" mass="0.137"/>
                  <!-- the 0.10 x 0.06 m sensor plate (sole); its corner pads carry the touch sites -->
                  <geom name="l_sole_geom" type="box" size="0.05 0.03 0.003" pos="0.01 0 -0.028" mass="0.02"
                        rgba="0.3 0.3 0.35 1"/>
                  <site name="l_sole_site" pos="0.01 0 -0.031"/>
                  <geom name="l_front_outer_pad" class="pad" pos="0.055 0.025 -0.031"/>
                  <site name="l_front_outer_touch_site" class="touch_site" pos="0.055 0.025 -0.031"/>
                  <geom name="l_front_inner_pad" class="pad" pos="0.055 -0.025 -0.031"/>
                  <site name="l_front_inner_touch_site" class="touch_site" pos="0.055 -0.025 -0.031"/>
                  <geom name="l_back_outer_pad" class="pad" pos="-0.035 0.025 -0.031"/>
                  <site name="l_back_outer_touch_site" class="touch_site" pos="-0.035 0.025 -0.031"/>
                  <geom name="l_back_inner_pad" class="pad" pos="-0.035 -0.025 -0.031"/>
                  <site name="l_back_inner_touch_site" class="touch_site" pos="-0.035 -0.025 -0.031"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="r_hip_yaw_link" pos="-0.034 -0.0390 -0.055">
        <joint name="r_hip_yaw" axis="0 0 1" range="-1.588 0.541"/>
        <geom name="r_hip_yaw_geom" type="cylinder" size="0.015 0.006" pos="0 0 0.01" mass="0.039"/>
        <body name="r_hip_roll_link">
          <joint name="r_hip_roll" axis="1 0 0" range="-0.541 0.367"/>
          <geom name="r_hip_roll_geom" type="box" size="0.025 0.02 0.015" mass="0.439"/>
          <body name="r_thigh">
            <joint name="r_hip_pitch" axis="0 -1 0" range="-1.431 1.239"/>
            <geom name="r_thigh_geom" type="capsule" fromto="0 0 -0.015 0 0 -0.085" size="0.018"
                  mass="0.173" rgba="0.85 0.85 0.9 1"/>
            <body name="r_shank" pos="0 0 -0.1">
              <joint name="r_knee_pitch" axis="0 1 0" range="-0.017 2.269"/>
              <geom name="r_shank_geom" type="capsule" fromto="0 0 -0.01 0 0 -0.085" size="0.018"
                    mass="0.286" rgba="0.85 0.85 0.9 1"/>
              <body name="r_ankle_link" pos="0 0 -0.1">
                <joint name="r_ankle_pitch" axis="0 -1 0" range="-1.065 1.065"/>
                <geom name="r_ankle_geom" type="box" size="0.018 0.016 0.012" mass="0.171"/>
                <body name="r_foot">
                  <joint name="r_ankle_roll" axis="1 0 0" range="-0.436 0.436"/>
                  <geom name="r_foot_geom" type="box" size="0.03 0.022 0.006" pos="0.01 0 -0.018" mass="0.137"/>
                  <!-- the 0.10 x 0.06 m sensor plate (sole); its corner pads carry the touch sites -->
                  <geom name="r_sole_geom" type="box" size="0.05 0.03 0.003" pos="0.01 0 -0.028" mass="0.02"
                        rgba="0.3 0.3 0.35 1"/>
                  <site name="r_sole_site" pos="0.01 0 -0.031"/>
                  <geom name="r_front_outer_pad" class="pad" pos="0.055 -0.025 -0.031"/>
                  <site name="r_front_outer_touch_site" class="touch_site" pos="0.055 -0.025 -0.031"/>
                  <geom name="r_front_inner_pad" class="pad" pos="0.055 0.025 -0.031"/>
                  <site name="r_front_inner_touch_site" class="touch_site" pos="0.055 0.025 -0.031"/>
                  <geom name="r_back_outer_pad" class="pad" pos="-0.035 -0.025 -0.031"/>
                  <site name="r_back_outer_touch_site" class="touch_site" pos="-0.035 -0.025 -0.031"/>
                  <geom name="r_back_inner_pad" class="pad" pos="-0.035 0.025 -0.031"/>
                  <site name="r_back_inner_touch_site" class="touch_site" pos="-0.035 0.025 -0.031"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <equality>
    <!-- the object is a child of the left hand; this weld closes the grasp on the right hand -->
    <weld name="object_in_r_hand" body1="object" body2="r_hand"/>
  </equality>

  <actuator>
    <position name="waist_pitch" joint="waist_pitch"/>
    <position name="l_hip_yaw" joint="l_hip_yaw"/>
    <position name="l_hip_roll" joint="l_hip_roll"/>
    <position name="l_hip_pitch" joint="l_hip_pitch"/>
    <position name="l_knee_pitch" joint="l_knee_pitch"/>
    <position name="l_ankle_pitch" joint="l_ankle_pitch"/>
    <position name="l_ankle_roll" joint="l_ankle_roll"/>
    <position name="r_hip_yaw" joint="r_hip_yaw"/>
    <position name="r_hip_roll" joint="r_hip_roll"/>
    <position name="r_hip_pitch" joint="r_hip_pitch"/>
    <position name="r_knee_pitch" joint="r_knee_pitch"/>
    <position name="r_ankle_pitch" joint="r_ankle_pitch"/>
    <position name="r_ankle_roll" joint="r_ankle_roll"/>
    <position name="l_shoulder_pitch" joint="l_shoulder_pitch"/>
    <position name="l_shoulder_roll" joint="l_shoulder_roll"/>
    <position name="l_upperarm_yaw" joint="l_upperarm_yaw"/>
    <position name="l_elbow" joint="l_elbow"/>
    <position name="r_shoulder_pitch" joint="r_shoulder_pitch"/>
    <position name="r_shoulder_roll" joint="r_shoulder_roll"/>
    <position name="r_upperarm_yaw" joint="r_upperarm_yaw"/>
    <position name="r_elbow" joint="r_elbow"/>
    <position name="neck_pan" joint="neck_pan"/>
    <position name="neck_tilt" joint="neck_tilt"/>
    <position name="l_hand_grip" joint="l_hand_grip" class="grip"/>
    <position name="r_hand_grip" joint="r_hand_grip" class="grip"/>
  </actuator>

  <sensor>
    <!-- seen by the learner: torso gyro and the eight sole pressures -->
    <gyro name="torso_gyro" site="imu_site"/>
    <touch name="l_front_outer_touch" site="l_front_outer_touch_site"/>
    <touch name="l_front_inner_touch" site="l_front_inner_touch_site"/>
    <touch name="l_back_outer_touch" site="l_back_outer_touch_site"/>
    <touch name="l_back_inner_touch" site="l_back_inner_touch_site"/>
    <touch name="r_front_outer_touch" site="r_front_outer_touch_site"/>
    <touch name="r_front_inner_touch" site="r_front_inner_touch_site"/>
    <touch name="r_back_outer_touch" site="r_back_outer_touch_site"/>
    <touch name="r_back_inner_touch" site="r_back_inner_touch_site"/>
    <!-- evaluation only (failure detection) -->
    <framezaxis name="torso_zaxis" objtype="site" objname="imu_site"/>
    <framezaxis name="pelvis_zaxis" objtype="site" objname="pelvis_site"/>
    <framezaxis name="l_foot_zaxis" objtype="site" objname="l_sole_site"/>
    <framezaxis name="r_foot_zaxis" objtype="site" objname="r_sole_site"/>
    <framepos name="l_sole_pos" objtype="site" objname="l_sole_site"/>
    <framepos name="r_sole_pos" objtype="site" objname="r_sole_site"/>
    <subtreecom name="robot_com" body="pelvis"/>
  </sensor>
</mujoco>
