<!--
  teleop-console MuJoCo scene: a UR5e-class arm, a two-finger parallel gripper with a wrist
  force/torque sensor, a table and the fixtures of every task (pick-place cylinder,
  peg-in-hole peg and hole block).

  Frames. The world frame IS the robot base frame B of the console (x forward, z up); the
  robot base sits on the table top, which is the plane z = 0. Units: m, kg, s, rad.

  Arm kinematics: UR's published DH parameters for the UR5e
  ("DH parameters for calculations of kinematics and dynamics", Universal Robots):
      d1 = 0.1625  a2 = -0.425  a3 = -0.3922  d4 = 0.1333  d5 = 0.0997  d6 = 0.0996 (m)
      alpha = (pi/2, 0, 0, pi/2, -pi/2, 0)
  Body i carries joint i and its frame is the DH frame i-1 turned by theta_i about z, so
  the child of body i sits at pos = (a_i, 0, d_i), quat = Rx(alpha_i) (standard DH:
  T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)). At q = 0 this is UR's zero pose (arm
  stretched along -x of B); FK equals the DH product exactly (tests/test_mujoco_kinematics.py).

  Link masses (kg) and centres of mass: the same UR page, masses 3.761, 8.058, 2.846,
  1.37, 1.3, 0.365; CoM given there in DH frame i, c_i, converted to body i as
  (a_i, 0, d_i) + Rx(alpha_i) c_i:
      c1 = (0, -0.02561, 0.00193)  -> ( 0,      -0.00193, 0.13689)
      c2 = (0.2125, 0, 0.11336)    -> (-0.2125,  0,       0.11336)
      c3 = (0.15, 0, 0.0265)       -> (-0.2422,  0,       0.0265 )
      c4 = (0, -0.0018, 0.01634)   -> ( 0,      -0.01634, 0.1315 )
      c5 = (0, 0.0018, 0.01634)    -> ( 0,       0.01634, 0.0979 )
      c6 = (0, 0, -0.001159)       -> ( 0,       0,       0.098441)
  UR does not publish inertia tensors; the diagonal inertias below are the uniform-cylinder
  approximations of UR's ROS description (ur_description), turned so the long axis of
  each link lies along its body axis here.
  Joint limits: +-2 pi, elbow +-pi (UR5e datasheet: +-360 deg, elbow limited by the
  controller's self-collision envelope to +-180 deg). Speed limit pi rad/s (UR5e
  datasheet: 180 deg/s on every joint; enforced by the IK, console/ik.py). Torque limits
  150 N m (base, shoulder, elbow) and 28 N m (wrists), the UR5e joint sizes 3 and 1.
  Rotor inertia (armature) 0.1 kg m^2 per joint, a harmonic-drive figure, for stability.

  Joint servo: each arm actuator is a PD servo  tau = kp (q_ref - q) + kv (qd_ref - qd)
  written as a MuJoCo affine actuator with ctrl = q_ref + (kv/kp) qd_ref (the backend
  computes ctrl); kp 2000 / kv 400 (sizes 3), kp 500 / kv 100 (wrists). Gravity is
  compensated on the arm links (gravcomp = 1) as a UR controller does. The servo
  stiffness makes the arm a stiff position-controlled robot (about 1e4 N/m at the TCP).

  Gripper: Robotiq 2F-85 class. Stroke 85 mm (each finger slides 0 .. 42.5 mm), mass
  0.925 kg (datasheet), length flange -> fingertip 0.175 m, TCP between the pad centres
  0.150 m from the flange. Pads 22 x 50 mm, friction 1.5 with torsional friction
  (condim 4); grip force per finger limited to 40 N (forcerange), finger servo kp 2000 N/m
  (the backend ramps the target at 0.1 m/s per finger, the 2F-85's closing speed range).

  F/T sensor: site "ft" on the gripper body at the flange; MuJoCo's force/torque sensors
  report the interaction between the gripper subtree and the wrist in the site frame. An
  accelerometer at the gripper's centre of mass lets the backend remove the gripper's own
  weight and inertia (as an F/T sensor with IMU-based tool compensation does) and return
  the wrench the environment exerts on the tool, in B.

  Collision: the arm and gripper geoms (contype 1, conaffinity 0) collide with the
  environment (contype 2, conaffinity 3) but not with each other; the base and shoulder
  geoms are visual only. Geom names prefix the backend's contact classes:
  robot (bodies under "base"), object ("cylinder", "peg"), table, fixture ("hole").

  Task fixtures: the cylinder (diameter 40 mm, 80 mm tall, 0.1 kg) for pick-place; the peg
  (20 x 20 x 100 mm, 0.08 kg) and the hole block (mocap body, 100 x 100 x 40 mm with a
  22 x 22 mm square hole: 1.0 mm clearance per side) for peg-in-hole. Tasks place them
  through TaskSetup; the backend compiles the scene without the ones a task does not use
  (their body poses here keep them clear of the arm when the file is viewed on its own).

  Physics: timestep 2 ms (the UR e-series RTDE period), implicitfast integrator, elliptic
  friction cones with impratio 10 (recommended by MuJoCo for grasping: no slip creep).
  Contacts of the pads and of the environment use solref 0.005 s (2.5 steps, MuJoCo's
  stiffest robust time constant at 2 ms): the pads sink 0.5 mm into the cylinder at
  40 N instead of 4 mm with the default 0.02 s.
-->
<mujoco model="teleop_ur5e_scene">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10">
    <!-- no body-level bounding-volume midphase: with a geom or two per body it costs more
         than it prunes (the same contacts are found) -->
    <flag midphase="disable"/>
  </option>

  <default>
    <default class="robot">
      <geom contype="1" conaffinity="0" rgba="0.7 0.75 0.8 1" friction="0.8 0.005 0.0001"/>
      <joint armature="0.1" damping="1" range="-6.283185307179586 6.283185307179586"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" rgba="0.4 0.45 0.5 1"/>
      </default>
      <default class="pad">
        <geom condim="4" friction="1.5 0.01 0.0001" solref="0.005 1" rgba="0.15 0.15 0.15 1"/>
      </default>
    </default>
    <default class="env">
      <geom contype="2" conaffinity="3" friction="1.0 0.005 0.0001" solref="0.005 1"/>
    </default>
    <general gaintype="fixed" biastype="affine"/>
  </default>

  <worldbody>
    <light pos="0.3 0 1.5" dir="0 0 -1"/>
    <!-- the table top collides as the plane z = 0 (an analytic contact for every object on
         it, not the general convex one of a box: a seventh of the step's cost); the slab
         shows the table's 1.2 x 1.4 m extent and 40 mm thickness -->
    <geom name="table" class="env" type="plane" pos="0.3 0 0" size="0.6 0.7 0.01"
          rgba="0.55 0.45 0.35 1"/>
    <geom name="slab" class="visual" type="box" pos="0.3 0 -0.0201" size="0.6 0.7 0.02"
          rgba="0.55 0.45 0.35 1"/>

    <body name="base" pos="0 0 0">
      <geom name="robot_base" class="visual" type="cylinder" pos="0 0 0.045" size="0.075 0.045"/>
      <body name="shoulder_link" pos="0 0 0" gravcomp="1" childclass="robot">
        <inertial pos="0 -0.00193 0.13689" mass="3.761" diaginertia="0.0102675 0.0102675 0.00666"/>
        <joint name="shoulder_pan" axis="0 0 1"/>
        <geom name="robot_shoulder" class="visual" type="cylinder" pos="0 0 0.12" size="0.06 0.06"/>
        <body name="upper_arm_link" pos="0 0 0.1625" quat="0.7071067811865476 0.7071067811865476 0 0"
              gravcomp="1">
          <inertial pos="-0.2125 0 0.11336" mass="8.058" diaginertia="0.0151074 0.133886 0.133886"/>
          <joint name="shoulder_lift" axis="0 0 1"/>
          <geom name="robot_upper_arm" type="capsule" fromto="0 0 0.138 -0.425 0 0.138" size="0.054"/>
          <body name="forearm_link" pos="-0.425 0 0" gravcomp="1">
            <inertial pos="-0.2422 0 0.0265" mass="2.846" diaginertia="0.004095 0.0312168 0.0312168"/>
            <joint name="elbow" axis="0 0 1" range="-3.141592653589793 3.141592653589793"/>
            <geom name="robot_forearm" type="capsule" fromto="0 0 0.007 -0.3922 0 0.007" size="0.04"/>
            <body name="wrist_1_link" pos="-0.3922 0 0" gravcomp="1">
              <inertial pos="0 -0.01634 0.1315" mass="1.37" diaginertia="0.0025599 0.0025599 0.0021942"/>
              <joint name="wrist_1" axis="0 0 1"/>
              <geom name="robot_wrist_1" type="cylinder" pos="0 0 0.1333" size="0.04 0.05"/>
              <body name="wrist_2_link" pos="0 0 0.1333" quat="0.7071067811865476 0.7071067811865476 0 0"
                    gravcomp="1">
                <inertial pos="0 0.01634 0.0979" mass="1.3" diaginertia="0.0025599 0.0025599 0.0021942"/>
                <joint name="wrist_2" axis="0 0 1"/>
                <geom name="robot_wrist_2" type="cylinder" pos="0 0 0.0997" size="0.04 0.045"/>
                <body name="wrist_3_link" pos="0 0 0.0997" quat="0.7071067811865476 -0.7071067811865476 0 0"
                      gravcomp="1">
                  <inertial pos="0 0 0.098441" mass="0.365" diaginertia="0.000136 0.000136 0.0001792"/>
                  <joint name="wrist_3" axis="0 0 1"/>
                  <geom name="robot_wrist_3" type="cylinder" pos="0 0 0.075" size="0.04 0.02"/>
                  <site name="flange" pos="0 0 0.0996"/>

                  <!-- gripper: its own body so the F/T sensor measures wrist <-> gripper -->
                  <body name="gripper" pos="0 0 0.0996" gravcomp="1">
                    <inertial pos="0 0 0.05" mass="0.725" diaginertia="0.0012 0.0012 0.0006"/>
                    <site name="ft" pos="0 0 0"/>
                    <site name="tcp" pos="0 0 0.150"/>
                    <!-- accelerometer at the gripper subtree's centre of mass (open fingers):
                         (0.725 * 0.05 + 2 * 0.1 * 0.14) / 0.925 = 0.0695 m from the flange -->
                    <site name="grip_imu" pos="0 0 0.0695"/>
                    <geom name="robot_gripper_housing" type="cylinder" pos="0 0 0.03" size="0.0375 0.03"/>
                    <geom name="robot_gripper_palm" type="box" pos="0 0 0.075" size="0.02 0.055 0.015"/>
                    <body name="left_finger" pos="0 0.0425 0.09" gravcomp="1">
                      <inertial pos="0 0.006 0.05" mass="0.1" diaginertia="0.00005 0.00005 0.00001"/>
                      <joint name="left_finger" type="slide" axis="0 -1 0" range="0 0.0425"
                             armature="0" damping="5"/>
                      <geom name="robot_left_knuckle" type="box" pos="0 0.012 0.0175" size="0.011 0.004 0.0175"/>
                      <geom name="robot_left_pad" class="pad" type="box" pos="0 0.004 0.06" size="0.011 0.004 0.025"/>
                    </body>
                    <body name="right_finger" pos="0 -0.0425 0.09" gravcomp="1">
                      <inertial pos="0 -0.006 0.05" mass="0.1" diaginertia="0.00005 0.00005 0.00001"/>
                      <joint name="right_finger" type="slide" axis="0 1 0" range="0 0.0425"
                             armature="0" damping="5"/>
                      <geom name="robot_right_knuckle" type="box" pos="0 -0.012 0.0175" size="0.011 0.004 0.0175"/>
                      <geom name="robot_right_pad" class="pad" type="box" pos="0 -0.004 0.06" size="0.011 0.004 0.025"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>

    <!-- pick-place object: cylinder, diameter 40 mm, height 80 mm, 0.1 kg -->
    <body name="cylinder" pos="-0.2 0.45 0.04">
      <freejoint name="cylinder"/>
      <geom name="object_cylinder" class="env" type="cylinder" size="0.02 0.04" mass="0.1"
            condim="4" rgba="0.85 0.2 0.2 1"/>
    </body>
    <!-- peg-in-hole peg: 20 x 20 x 100 mm, 0.08 kg -->
    <body name="peg" pos="-0.2 -0.45 0.05">
      <freejoint name="peg"/>
      <geom name="object_peg" class="env" type="box" size="0.01 0.01 0.05" mass="0.08"
            condim="4" rgba="0.2 0.4 0.85 1"/>
    </body>
    <!-- peg-in-hole block: 22 x 22 mm square hole, 40 mm deep, in a 100 x 100 mm block -->
    <body name="hole" mocap="true" pos="-0.2 -0.3 0">
      <geom name="fixture_hole_px" class="env" type="box" pos=" 0.0305 0 0.02" size="0.0195 0.05 0.02"
            rgba="0.5 0.5 0.5 1"/>
      <geom name="fixture_hole_nx" class="env" type="box" pos="-0.0305 0 0.02" size="0.0195 0.05 0.02"
            rgba="0.5 0.5 0.5 1"/>
      <geom name="fixture_hole_py" class="env" type="box" pos="0  0.0305 0.02" size="0.011 0.0195 0.02"
            rgba="0.5 0.5 0.5 1"/>
      <geom name="fixture_hole_ny" class="env" type="box" pos="0 -0.0305 0.02" size="0.011 0.0195 0.02"
            rgba="0.5 0.5 0.5 1"/>
    </body>
  </worldbody>

  <!-- home_q: the arm's home posture (rad, joints shoulder_pan .. wrist_3): TCP at
       (0.40, 0, 0.25) m in B, tool z pointing down, fingers closing along B y (solved once
       with Pinocchio, rounded to 1e-4 rad). A <custom> numeric rather than a <keyframe>,
       because pinocchio.buildModelFromMJCF reads keyframes as its own (arm-only) q. -->
  <custom>
    <numeric name="home_q" data="2.8018 -1.827 2.0169 -1.7607 -1.5708 1.231"/>
  </custom>


  <actuator>
    <general name="shoulder_pan" joint="shoulder_pan" gainprm="2000" biasprm="0 -2000 -400"
             forcerange="-150 150"/>
    <general name="shoulder_lift" joint="shoulder_lift" gainprm="2000" biasprm="0 -2000 -400"
             forcerange="-150 150"/>
    <general name="elbow" joint="elbow" gainprm="2000" biasprm="0 -2000 -400"
             forcerange="-150 150"/>
    <general name="wrist_1" joint="wrist_1" gainprm="500" biasprm="0 -500 -100" forcerange="-28 28"/>
    <general name="wrist_2" joint="wrist_2" gainprm="500" biasprm="0 -500 -100" forcerange="-28 28"/>
    <general name="wrist_3" joint="wrist_3" gainprm="500" biasprm="0 -500 -100" forcerange="-28 28"/>
    <position name="left_finger" joint="left_finger" kp="2000" kv="40" ctrlrange="0 0.0425"
              forcerange="-40 40"/>
    <position name="right_finger" joint="right_finger" kp="2000" kv="40" ctrlrange="0 0.0425"
              forcerange="-40 40"/>
  </actuator>

  <sensor>
    <force name="ft_force" site="ft"/>
    <torque name="ft_torque" site="ft"/>
    <accelerometer name="grip_acc" site="grip_imu"/>
  </sensor>
</mujoco>
