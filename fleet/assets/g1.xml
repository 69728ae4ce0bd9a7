<!--
  SafeGuard Fleet's own Unitree G1 (29 DoF) model, primitive geometry only.

  Kinematic tree, body frames, inertials, joint axes/ranges and actuator torque
  limits are the real robot's (Unitree g1_29dof MJCF, BSD-3-Clause); the geometry
  is simplified to capsules/boxes/spheres so the file needs no meshes.

  Collision bits: robot geoms have contype=2 (bit 1, "robot"), conaffinity=1
  (bit 0, "world"). MuJoCo collides two geoms when
  (contype_a & conaffinity_b) || (contype_b & conaffinity_a), so
    robot vs world geoms (default contype=conaffinity=1): 1 & 1 -> collide
    robot vs robot (this or another G1):                 2 & 1 = 0 -> no contact
  i.e. the robot touches floor and obstacles but never itself; robots keep apart
  by navigation (body radius), not by contact.

  The pelvis sits at Unitree's 0.793 m, where the straight-legged zero pose
  (qpos0) has the soles 1 mm above z=0. With the slightly bent default pose the
  standing pelvis height is G1_STANDING_HEIGHT in shared/g1.py (0.7842 m).

  Attachable via mujoco.MjSpec.attach(prefix=...): names are unprefixed and there
  is no floor or light here.
-->
<mujoco model="g1_29dof_fleet">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <!-- armature/damping/frictionloss as in Unitree's g1_12dof model -->
    <joint armature="0.01" damping="0.001" frictionloss="0.1"/>
    <geom contype="2" conaffinity="1" condim="3" group="0"/>
    <motor ctrllimited="true"/>
  </default>

  <worldbody>
    <body name="pelvis" pos="0 0 0.793">
      <inertial pos="0 0 -0.07605" quat="1 0 -0.000399148 0" mass="3.813" diaginertia="0.010549 0.0093089 0.0079184"/>
      <freejoint name="floating_base_joint"/>
      <geom type="box" pos="0 0 -0.07" size="0.06 0.11 0.06" rgba="0.15 0.15 0.17 1"/>
      <site name="imu" pos="0.04525 0 -0.08339" size="0.01" group="4"/>
      <body name="left_hip_pitch_link" pos="0 0.064452 -0.1027">
        <inertial pos="0.002741 0.047791 -0.02606" quat="0.954862 0.293964 0.0302556 0.030122" mass="1.35" diaginertia="0.00181517 0.00153422 0.00116212"/>
        <joint name="left_hip_pitch_joint" axis="0 1 0" range="-2.5307 2.8798" actuatorfrcrange="-88 88"/>
        <geom type="cylinder" pos="0 0.035 -0.02" size="0.045 0.03" quat="0.707107 0.707107 0 0" rgba="0.15 0.15 0.17 1"/>
        <body name="left_hip_roll_link" pos="0 0.052 -0.030465" quat="0.996179 0 -0.0873386 0">
          <inertial pos="0.029812 -0.001045 -0.087934" quat="0.977808 -1.97119e-05 0.205576 -0.0403793" mass="1.52" diaginertia="0.00254986 0.00241169 0.00148755"/>
          <joint name="left_hip_roll_joint" axis="1 0 0" range="-0.5236 2.9671" actuatorfrcrange="-88 88"/>
          <geom type="capsule" fromto="0.01 0 -0.02 0.025 0 -0.1" size="0.045" rgba="0.75 0.75 0.78 1"/>
          <body name="left_hip_yaw_link" pos="0.025001 0 -0.12412">
            <inertial pos="-0.057709 -0.010981 -0.15078" quat="0.600598 0.15832 0.223482 0.751181" mass="1.702" diaginertia="0.00776166 0.00717575 0.00160139"/>
            <joint name="left_hip_yaw_joint" axis="0 0 1" range="-2.7576 2.7576" actuatorfrcrange="-88 88"/>
            <geom type="capsule" fromto="0.0 0 -0.02 -0.07 0 -0.16" size="0.055" rgba="0.75 0.75 0.78 1"/>
            <body name="left_knee_link" pos="-0.078273 0.0021489 -0.17734" quat="0.996179 0 0.0873386 0">
              <inertial pos="0.005457 0.003964 -0.12074" quat="0.923418 -0.0327699 0.0158246 0.382067" mass="1.932" diaginertia="0.0113804 0.0112778 0.00146458"/>
              <joint name="left_knee_joint" axis="0 1 0" range="-0.087267 2.8798" actuatorfrcrange="-139 139"/>
              <geom type="capsule" fromto="0 0 -0.03 0 0 -0.26" size="0.045" rgba="0.75 0.75 0.78 1"/>
              <body name="left_ankle_pitch_link" pos="0 -9.4445e-05 -0.30001">
                <inertial pos="-0.007269 0 0.011137" quat="0.603053 0.369225 0.369225 0.603053" mass="0.074" diaginertia="1.89e-05 1.40805e-05 6.9195e-06"/>
                <joint name="left_ankle_pitch_joint" axis="0 1 0" range="-0.87267 0.5236" actuatorfrcrange="-50 50"/>
                <geom type="sphere" pos="0 0 0" size="0.02" rgba="0.15 0.15 0.17 1"/>
                <body name="left_ankle_roll_link" pos="0 0 -0.017558">
                  <inertial pos="0.026505 0 -0.016425" quat="-0.000481092 0.728482 -0.000618967 0.685065" mass="0.608" diaginertia="0.00167218 0.0016161 0.000217621"/>
                  <joint name="left_ankle_roll_joint" axis="1 0 0" range="-0.2618 0.2618" actuatorfrcrange="-50 50"/>
                  <geom name="left_foot" type="box" pos="0.035 0 -0.025" size="0.09 0.037 0.01" rgba="0.15 0.15 0.17 1" friction="1 0.01 0.001"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="right_hip_pitch_link" pos="0 -0.064452 -0.1027">
        <inertial pos="0.002741 -0.047791 -0.02606" quat="0.954862 -0.293964 0.0302556 -0.030122" mass="1.35" diaginertia="0.00181517 0.00153422 0.00116212"/>
        <joint name="right_hip_pitch_joint" axis="0 1 0" range="-2.5307 2.8798" actuatorfrcrange="-88 88"/>
        <geom type="cylinder" pos="0 -0.035 -0.02" size="0.045 0.03" quat="0.707107 0.707107 0 0" rgba="0.15 0.15 0.17 1"/>
        <body name="right_hip_roll_link" pos="0 -0.052 -0.030465" quat="0.996179 0 -0.0873386 0">
          <inertial pos="0.029812 0.001045 -0.087934" quat="0.977808 1.97119e-05 0.205576 0.0403793" mass="1.52" diaginertia="0.00254986 0.00241169 0.00148755"/>
          <joint name="right_hip_roll_joint" axis="1 0 0" range="-2.9671 0.5236" actuatorfrcrange="-88 88"/>
          <geom type="capsule" fromto="0.01 0 -0.02 0.025 0 -0.1" size="0.045" rgba="0.75 0.75 0.78 1"/>
          <body name="right_hip_yaw_link" pos="0.025001 0 -0.12412">
            <inertial pos="-0.057709 0.010981 -0.15078" quat="0.751181 0.223482 0.15832 0.600598" mass="1.702" diaginertia="0.00776166 0.00717575 0.00160139"/>
            <joint name="right_hip_yaw_joint" axis="0 0 1" range="-2.7576 2.7576" actuatorfrcrange="-88 88"/>
            <geom type="capsule" fromto="0.0 0 -0.02 -0.07 0 -0.16" size="0.055" rgba="0.75 0.75 0.78 1"/>
            <body name="right_knee_link" pos="-0.078273 -0.0021489 -0.17734" quat="0.996179 0 0.0873386 0">
              <inertial pos="0.005457 -0.003964 -0.12074" quat="0.923439 0.0345276 0.0116333 -0.382012" mass="1.932" diaginertia="0.011374 0.0112843 0.00146452"/>
              <joint name="right_knee_joint" axis="0 1 0" range="-0.087267 2.8798" actuatorfrcrange="-139 139"/>
              <geom type="capsule" fromto="0 0 -0.03 0 0 -0.26" size="0.045" rgba="0.75 0.75 0.78 1"/>
              <body name="right_ankle_pitch_link" pos="0 9.4445e-05 -0.30001">
                <inertial pos="-0.007269 0 0.011137" quat="0.603053 0.369225 0.369225 0.603053" mass="0.074" diaginertia="1.89e-05 1.40805e-05 6.9195e-06"/>
                <joint name="right_ankle_pitch_joint" axis="0 1 0" range="-0.87267 0.5236" actuatorfrcrange="-50 50"/>
                <geom type="sphere" pos="0 0 0" size="0.02" rgba="0.15 0.15 0.17 1"/>
                <body name="right_ankle_roll_link" pos="0 0 -0.017558">
                  <inertial pos="0.026505 0 -0.016425" quat="0.000481092 0.728482 0.000618967 0.685065" mass="0.608" diaginertia="0.00167218 0.0016161 0.000217621"/>
                  <joint name="right_ankle_roll_joint" axis="1 0 0" range="-0.2618 0.2618" actuatorfrcrange="-50 50"/>
                  <geom name="right_foot" type="box" pos="0.035 0 -0.025" size="0.09 0.037 0.01" rgba="0.15 0.15 0.17 1" friction="1 0.01 0.001"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="waist_yaw_link">
        <inertial pos="0.003964 0 0.018769" quat="-0.0178291 0.628464 0.0282471 0.777121" mass="0.244" diaginertia="0.000158561 0.000124229 9.67669e-05"/>
        <joint name="waist_yaw_joint" axis="0 0 1" range="-2.618 2.618" actuatorfrcrange="-88 88"/>
        <geom type="cylinder" pos="0 0 0.018" size="0.04 0.018" rgba="0.15 0.15 0.17 1"/>
        <body name="waist_roll_link" pos="-0.0039635 0 0.035">
          <inertial pos="0 -0.000236 0.010111" quat="0.99979 0.020492 0 0" mass="0.047" diaginertia="7.515e-06 6.40206e-06 3.98394e-06"/>
          <joint name="waist_roll_joint" axis="1 0 0" range="-0.52 0.52" actuatorfrcrange="-50 50"/>
          <body name="torso_link" pos="0 0 0.019">
            <inertial pos="0.00331658 0.000261533 0.179856" quat="0.999831 0.000376204 0.0179895 -0.00377704" mass="9.598" diaginertia="0.12407 0.111951 0.0325382"/>
            <joint name="waist_pitch_joint" axis="0 1 0" range="-0.52 0.52" actuatorfrcrange="-50 50"/>
            <geom type="box" pos="0 0 0.17" size="0.065 0.095 0.14" rgba="0.75 0.75 0.78 1"/>
            <geom type="capsule" fromto="-0.005 0 0.3 -0.005 0 0.36" size="0.03" rgba="0.15 0.15 0.17 1"/>
            <geom type="sphere" pos="-0.005 0 0.42" size="0.06" rgba="0.15 0.15 0.17 1"/>
            <!-- Head RealSense D435: Unitree's d435_link origin in torso_link; tilted 15 deg down (the real mount is 47.6 deg) so patrol views see ahead. MuJoCo cameras look along -z. -->
            <site name="head_camera" pos="0.0576 0.0175 0.4299" xyaxes="0 -1 0 0.258819 0 0.965926" size="0.01" group="4"/>
            <camera name="head_camera" pos="0.0576 0.0175 0.4299" xyaxes="0 -1 0 0.258819 0 0.965926" fovy="58"/>
            <body name="left_shoulder_pitch_link" pos="0.0039563 0.10022 0.23778" quat="0.990264 0.139201 1.38722e-05 -9.86868e-05">
              <inertial pos="0 0.035892 -0.011628" quat="0.654152 0.0130458 -0.326267 0.68225" mass="0.718" diaginertia="0.000465864 0.000432842 0.000406394"/>
              <joint name="left_shoulder_pitch_joint" axis="0 1 0" range="-3.0892 2.6704" actuatorfrcrange="-25 25"/>
              <geom type="cylinder" pos="0 0.04 -0.01" size="0.03 0.025" quat="0.707107 0 0.707107 0" rgba="0.75 0.75 0.78 1"/>
              <body name="left_shoulder_roll_link" pos="0 0.038 -0.013831" quat="0.990268 -0.139172 0 0">
                <inertial pos="-0.000227 0.00727 -0.063243" quat="0.701256 -0.0196223 -0.00710317 0.712604" mass="0.643" diaginertia="0.000691311 0.000618011 0.000388977"/>
                <joint name="left_shoulder_roll_joint" axis="1 0 0" range="-1.5882 2.2515" actuatorfrcrange="-25 25"/>
                <geom type="cylinder" pos="-0.004 0.006 -0.053" size="0.03 0.015" rgba="0.75 0.75 0.78 1"/>
                <body name="left_shoulder_yaw_link" pos="0 0.00624 -0.1032">
                  <inertial pos="0.010773 -0.002949 -0.072009" quat="0.716879 -0.0964829 -0.0679942 0.687134" mass="0.734" diaginertia="0.00106187 0.00103217 0.000400661"/>
                  <joint name="left_shoulder_yaw_joint" axis="0 0 1" range="-2.618 2.618" actuatorfrcrange="-25 25"/>
                  <geom type="capsule" fromto="0 0 0.03 0.012 0 -0.07" size="0.035" rgba="0.75 0.75 0.78 1"/>
                  <body name="left_elbow_link" pos="0.015783 0 -0.080518">
                    <inertial pos="0.064956 0.004454 -0.010062" quat="0.541765 0.636132 0.388821 0.388129" mass="0.6" diaginertia="0.000443035 0.000421612 0.000259353"/>
                    <joint name="left_elbow_joint" axis="0 1 0" range="-1.0472 2.0944" actuatorfrcrange="-25 25"/>
                    <geom type="capsule" fromto="0 0 0 0.09 0.002 -0.01" size="0.03" rgba="0.75 0.75 0.78 1"/>
                    <body name="left_wrist_roll_link" pos="0.1 0.00188791 -0.01">
                      <inertial pos="0.0171394 0.000537591 4.8864e-07" quat="0.575338 0.411667 -0.574906 0.411094" mass="0.085445" diaginertia="5.48211e-05 4.96646e-05 3.57798e-05"/>
                      <joint name="left_wrist_roll_joint" axis="1 0 0" range="-1.97222 1.97222" actuatorfrcrange="-25 25"/>
                      <geom type="capsule" fromto="0 0 0 0.03 0 0" size="0.028" rgba="0.15 0.15 0.17 1"/>
                      <body name="left_wrist_pitch_link" pos="0.038 0 0">
                        <inertial pos="0.0229999 -0.00111685 -0.00111658" quat="0.249998 0.661363 0.293036 0.643608" mass="0.48405" diaginertia="0.000430353 0.000429873 0.000164648"/>
                        <joint name="left_wrist_pitch_joint" axis="0 1 0" range="-1.61443 1.61443" actuatorfrcrange="-5 5"/>
                        <geom type="capsule" fromto="0 0 0 0.04 0 0" size="0.026" rgba="0.15 0.15 0.17 1"/>
                        <body name="left_wrist_yaw_link" pos="0.046 0 0">
                          <inertial pos="0.0708244 0.000191745 0.00161742" quat="0.510571 0.526295 0.468078 0.493188" mass="0.254576" diaginertia="0.000646113 0.000559993 0.000147566"/>
                          <joint name="left_wrist_yaw_joint" axis="0 0 1" range="-1.61443 1.61443" actuatorfrcrange="-5 5"/>
                          <geom type="box" pos="0.08 0.003 0" size="0.045 0.012 0.035" rgba="0.15 0.15 0.17 1"/>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
            <body name="right_shoulder_pitch_link" pos="0.0039563 -0.10021 0.23778" quat="0.990264 -0.139201 1.38722e-05 9.86868e-05">
              <inertial pos="0 -0.035892 -0.011628" quat="0.68225 -0.326267 0.0130458 0.654152" mass="0.718" diaginertia="0.000465864 0.000432842 0.000406394"/>
              <joint name="right_shoulder_pitch_joint" axis="0 1 0" range="-3.0892 2.6704" actuatorfrcrange="-25 25"/>
              <geom type="cylinder" pos="0 -0.04 -0.01" size="0.03 0.025" quat="0.707107 0 0.707107 0" rgba="0.75 0.75 0.78 1"/>
              <body name="right_shoulder_roll_link" pos="0 -0.038 -0.013831" quat="0.990268 0.139172 0 0">
                <inertial pos="-0.000227 -0.00727 -0.063243" quat="0.712604 -0.00710317 -0.0196223 0.701256" mass="0.643" diaginertia="0.000691311 0.000618011 0.000388977"/>
                <joint name="right_shoulder_roll_joint" axis="1 0 0" range="-2.2515 1.5882" actuatorfrcrange="-25 25"/>
                <geom type="cylinder" pos="-0.004 -0.006 -0.053" size="0.03 0.015" rgba="0.75 0.75 0.78 1"/>
                <body name="right_shoulder_yaw_link" pos="0 -0.00624 -0.1032">
                  <inertial pos="0.010773 0.002949 -0.072009" quat="0.687134 -0.0679942 -0.0964829 0.716879" mass="0.734" diaginertia="0.00106187 0.00103217 0.000400661"/>
                  <joint name="right_shoulder_yaw_joint" axis="0 0 1" range="-2.618 2.618" actuatorfrcrange="-25 25"/>
                  <geom type="capsule" fromto="0 0 0.03 0.012 0 -0.07" size="0.035" rgba="0.75 0.75 0.78 1"/>
                  <body name="right_elbow_link" pos="0.015783 0 -0.080518">
                    <inertial pos="0.064956 -0.004454 -0.010062" quat="0.388129 0.388821 0.636132 0.541765" mass="0.6" diaginertia="0.000443035 0.000421612 0.000259353"/>
                    <joint name="right_elbow_joint" axis="0 1 0" range="-1.0472 2.0944" actuatorfrcrange="-25 25"/>
                    <geom type="capsule" fromto="0 0 0 0.09 -0.002 -0.01" size="0.03" rgba="0.75 0.75 0.78 1"/>
                    <body name="right_wrist_roll_link" pos="0.1 -0.00188791 -0.01">
                      <inertial pos="0.0171394 -0.000537591 4.8864e-07" quat="0.411667 0.575338 -0.411094 0.574906" mass="0.085445" diaginertia="5.48211e-05 4.96646e-05 3.57798e-05"/>
                      <joint name="right_wrist_roll_joint" axis="1 0 0" range="-1.97222 1.97222" actuatorfrcrange="-25 25"/>
                      <geom type="capsule" fromto="0 0 0 0.03 0 0" size="0.028" rgba="0.15 0.15 0.17 1"/>
                      <body name="right_wrist_pitch_link" pos="0.038 0 0">
                        <inertial pos="0.0229999 0.00111685 -0.00111658" quat="0.643608 0.293036 0.661363 0.249998" mass="0.48405" diaginertia="0.000430353 0.000429873 0.000164648"/>
                        <joint name="right_wrist_pitch_joint" axis="0 1 0" range="-1.61443 1.61443" actuatorfrcrange="-5 5"/>
                        <geom type="capsule" fromto="0 0 0 0.04 0 0" size="0.026" rgba="0.15 0.15 0.17 1"/>
                        <body name="right_wrist_yaw_link" pos="0.046 0 0">
                          <inertial pos="0.0708244 -0.000191745 0.00161742" quat="0.493188 0.468078 0.526295 0.510571" mass="0.254576" diaginertia="0.000646113 0.000559993 0.000147566"/>
                          <joint name="right_wrist_yaw_joint" axis="0 0 1" range="-1.61443 1.61443" actuatorfrcrange="-5 5"/>
                          <geom type="box" pos="0.08 -0.003 0" size="0.045 0.012 0.035" rgba="0.15 0.15 0.17 1"/>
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
    </body>
  </worldbody>

  <!-- Torque motors (ctrl = joint torque in N m, limited to the real actuator range).
       Actuator names equal joint names, in G1_JOINT_NAMES order. -->
  <actuator>
    <motor name="left_hip_pitch_joint" joint="left_hip_pitch_joint" ctrlrange="-88 88"/>
    <motor name="left_hip_roll_joint" joint="left_hip_roll_joint" ctrlrange="-88 88"/>
    <motor name="left_hip_yaw_joint" joint="left_hip_yaw_joint" ctrlrange="-88 88"/>
    <motor name="left_knee_joint" joint="left_knee_joint" ctrlrange="-139 139"/>
    <motor name="left_ankle_pitch_joint" joint="left_ankle_pitch_joint" ctrlrange="-50 50"/>
    <motor name="left_ankle_roll_joint" joint="left_ankle_roll_joint" ctrlrange="-50 50"/>
    <motor name="right_hip_pitch_joint" joint="right_hip_pitch_joint" ctrlrange="-88 88"/>
    <motor name="right_hip_roll_joint" joint="right_hip_roll_joint" ctrlrange="-88 88"/>
    <motor name="right_hip_yaw_joint" joint="right_hip_yaw_joint" ctrlrange="-88 88"/>
    <motor name="right_knee_joint" joint="right_knee_joint" ctrlrange="-139 139"/>
    <motor name="right_ankle_pitch_joint" joint="right_ankle_pitch_joint" ctrlrange="-50 50"/>
    <motor name="right_ankle_roll_joint" joint="right_ankle_roll_joint" ctrlrange="-50 50"/>
    <motor name="waist_yaw_joint" joint="waist_yaw_joint" ctrlrange="-88 88"/>
    <motor name="waist_roll_joint" joint="waist_roll_joint" ctrlrange="-50 50"/>
    <motor name="waist_pitch_joint" joint="waist_pitch_joint" ctrlrange="-50 50"/>
    <motor name="left_shoulder_pitch_joint" joint="left_shoulder_pitch_joint" ctrlrange="-25 25"/>
    <motor name="left_shoulder_roll_joint" joint="left_shoulder_roll_joint" ctrlrange="-25 25"/>
    <motor name="left_shoulder_yaw_joint" joint="left_shoulder_yaw_joint" ctrlrange="-25 25"/>
    <motor name="left_elbow_joint" joint="left_elbow_joint" ctrlrange="-25 25"/>
    <motor name="left_wrist_roll_joint" joint="left_wrist_roll_joint" ctrlrange="-25 25"/>
    <motor name="left_wrist_pitch_joint" joint="left_wrist_pitch_joint" ctrlrange="-5 5"/>
    <motor name="left_wrist_yaw_joint" joint="left_wrist_yaw_joint" ctrlrange="-5 5"/>
    <motor name="right_shoulder_pitch_joint" joint="right_shoulder_pitch_joint" ctrlrange="-25 25"/>
    <motor name="right_shoulder_roll_joint" joint="right_shoulder_roll_joint" ctrlrange="-25 25"/>
    <motor name="right_shoulder_yaw_joint" joint="right_shoulder_yaw_joint" ctrlrange="-25 25"/>
    <motor name="right_elbow_joint" joint="right_elbow_joint" ctrlrange="-25 25"/>
    <motor name="right_wrist_roll_joint" joint="right_wrist_roll_joint" ctrlrange="-25 25"/>
    <motor name="right_wrist_pitch_joint" joint="right_wrist_pitch_joint" ctrlrange="-5 5"/>
    <motor name="right_wrist_yaw_joint" joint="right_wrist_yaw_joint" ctrlrange="-5 5"/>
  </actuator>
</mujoco>
