<!--
  posa model: humanoid (3D biped with arms, free-floating torso).

  Reproduces the physical figures of the Gymnasium v4 Humanoid benchmark
  model:
    nq 24, nv 23, nu 17; total body mass 42.12 kg (capsules and spheres,
    density 1000, mass from geometry); motor gears
    100 100 100 (abdomen y z x), 100 100 300 200 (right hip x z y, knee),
    100 100 300 200 (left hip x z y, knee), 25 x 6 (shoulders, elbows),
    control range [-0.4, 0.4]; timestep 0.003 s with RK4 (env frame skip 5),
    PGS solver with 50 iterations.
  Generalized coordinates, in order: root free joint (x y z, quaternion),
  abdomen_z abdomen_y abdomen_x, right_hip_x right_hip_z right_hip_y
  right_knee, left_hip_x left_hip_z left_hip_y left_knee, right_shoulder1
  right_shoulder2 right_elbow, left_shoulder1 left_shoulder2 left_elbow.
  Joint springs, dampers and armatures are per joint (below). All geoms
  collide with each other (conaffinity 1), margin 1 mm; body geoms have
  condim 1 (frictionless self-contacts), the floor condim 3 and friction 1
  (a contact takes the larger condim, so floor contacts have friction).
  Coordinates local to the parent body; angles in degrees.
-->
<mujoco model="humanoid">
  <compiler angle="degree" inertiafromgeom="true"/>
  <option timestep="0.003" integrator="RK4" solver="PGS" iterations="50"/>

  <default>
    <joint type="hinge" limited="true" armature="1" damping="1"/>
    <geom material="self" type="capsule" contype="1" conaffinity="1" condim="1" margin="0.001"/>
    <motor ctrllimited="true" ctrlrange="-0.4 0.4"/>
    <!-- abdomen and hips: damped springs -->
    <default class="trunk">
      <joint damping="5" armature="0.02"/>
    </default>
    <default class="hip">
      <joint damping="5" armature="0.01" pos="0 0 0"/>
    </default>
  </default>

  <!-- Visual only, for posa record: a sky, a checked floor, colours and the
       headlight. None of it is in mjData (cameras and lights would be, and
       checkpoints save mjData whole), so the dynamics and saved states are
       as they were. The camera that tracks the torso is posa's own. -->
  <visual>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.8 0.8 0.8" specular="0.1 0.1 0.1"/>
    <quality offsamples="0"/>
  </visual>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.45 0.6 0.75" rgb2="0.05 0.05 0.1"
             width="256" height="256"/>
    <texture name="checker" type="2d" builtin="checker" rgb1="0.35 0.42 0.5" rgb2="0.22 0.27 0.33"
             width="256" height="256" mark="edge" markrgb="0.4 0.45 0.5"/>
    <material name="floor" texture="checker" texrepeat="40 40"/>
    <material name="self" rgba="0.85 0.6 0.35 1"/>
  </asset>

  <worldbody>
    <geom name="floor" material="floor" type="plane" size="20 20 0.125" pos="0 0 0" condim="3" friction="1 0.1 0.1"/>

    <body name="torso" pos="0 0 1.4">
      <joint name="root" type="free" pos="0 0 0" limited="false" armature="0" damping="0" stiffness="0"/>
      <geom name="torso1" size="0.07" fromto="0 -0.07 0  0 0.07 0"/>
      <geom name="head" type="sphere" size="0.09" pos="0 0 0.19"/>
      <geom name="uwaist" size="0.06" fromto="-0.01 -0.06 -0.12  -0.01 0.06 -0.12"/>

      <body name="lwaist" pos="-0.01 0 -0.26" quat="1 0 -0.002 0">
        <geom name="lwaist" size="0.06" fromto="0 -0.06 0  0 0.06 0"/>
        <joint name="abdomen_z" class="trunk" axis="0 0 1" pos="0 0 0.065" range="-45 45" stiffness="20"/>
        <joint name="abdomen_y" class="trunk" axis="0 1 0" pos="0 0 0.065" range="-75 30" stiffness="10"/>

        <body name="pelvis" pos="0 0 -0.165" quat="1 0 -0.002 0">
          <joint name="abdomen_x" class="trunk" axis="1 0 0" pos="0 0 0.1" range="-35 35" stiffness="10"/>
          <geom name="butt" size="0.09" fromto="-0.02 -0.07 0  -0.02 0.07 0"/>

          <body name="right_thigh" pos="0 -0.1 -0.04">
            <joint name="right_hip_x" class="hip" axis="1 0 0" range="-25 5" stiffness="10"/>
            <joint name="right_hip_z" class="hip" axis="0 0 1" range="-60 35" stiffness="10"/>
            <joint name="right_hip_y" class="hip" axis="0 1 0" range="-110 20" stiffness="20" armature="0.008"/>
            <geom name="right_thigh1" size="0.06" fromto="0 0 0  0 0.01 -0.34"/>
            <body name="right_shin" pos="0 0.01 -0.403">
              <joint name="right_knee" axis="0 -1 0" pos="0 0 0.02" range="-160 -2" armature="0.006"/>
              <geom name="right_shin1" size="0.049" fromto="0 0 0  0 0 -0.3"/>
              <body name="right_foot" pos="0 0 -0.45">
                <geom name="right_foot" type="sphere" size="0.075" pos="0 0 0.1"/>
              </body>
            </body>
          </body>

          <body name="left_thigh" pos="0 0.1 -0.04">
            <joint name="left_hip_x" class="hip" axis="-1 0 0" range="-25 5" stiffness="10"/>
            <joint name="left_hip_z" class="hip" axis="0 0 -1" range="-60 35" stiffness="10"/>
            <joint name="left_hip_y" class="hip" axis="0 1 0" range="-110 20" stiffness="20"/>
            <geom name="left_thigh1" size="0.06" fromto="0 0 0  0 -0.01 -0.34"/>
            <body name="left_shin" pos="0 -0.01 -0.403">
              <joint name="left_knee" axis="0 -1 0" pos="0 0 0.02" range="-160 -2" armature="0.006" stiffness="1"/>
              <geom name="left_shin1" size="0.049" fromto="0 0 0  0 0 -0.3"/>
              <body name="left_foot" pos="0 0 -0.45">
                <geom name="left_foot" type="sphere" size="0.075" pos="0 0 0.1"/>
              </body>
            </body>
          </body>
        </body>
      </body>

      <body name="right_upper_arm" pos="0 -0.17 0.06">
        <joint name="right_shoulder1" axis="2 1 1" pos="0 0 0" range="-85 60" armature="0.0068" stiffness="1"/>
        <joint name="right_shoulder2" axis="0 -1 1" pos="0 0 0" range="-85 60" armature="0.0051" stiffness="1"/>
        <geom name="right_uarm1" size="0.04 0.16" fromto="0 0 0  0.16 -0.16 -0.16"/>
        <body name="right_lower_arm" pos="0.18 -0.18 -0.18">
          <joint name="right_elbow" axis="0 -1 1" pos="0 0 0" range="-90 50" armature="0.0028" stiffness="0"/>
          <geom name="right_larm" size="0.031" fromto="0.01 0.01 0.01  0.17 0.17 0.17"/>
          <geom name="right_hand" type="sphere" size="0.04" pos="0.18 0.18 0.18"/>
        </body>
      </body>

      <body name="left_upper_arm" pos="0 0.17 0.06">
        <joint name="left_shoulder1" axis="2 -1 1" pos="0 0 0" range="-60 85" armature="0.0068" stiffness="1"/>
        <joint name="left_shoulder2" axis="0 1 1" pos="0 0 0" range="-60 85" armature="0.0051" stiffness="1"/>
        <geom name="left_uarm1" size="0.04 0.16" fromto="0 0 0  0.16 0.16 -0.16"/>
        <body name="left_lower_arm" pos="0.18 0.18 -0.18">
          <joint name="left_elbow" axis="0 -1 -1" pos="0 0 0" range="-90 50" armature="0.0028" stiffness="0"/>
          <geom name="left_larm" size="0.031" fromto="0.01 -0.01 0.01  0.17 -0.17 0.17"/>
          <geom name="left_hand" type="sphere" size="0.04" pos="0.18 -0.18 0.18"/>
        </body>
      </body>
    </body>
  </worldbody>

  <!-- coupled hip-knee tendons (no actuator or limit on them; kept for the
       benchmark's model layout) -->
  <tendon>
    <fixed name="left_hipknee">
      <joint joint="left_hip_y" coef="-1"/>
      <joint joint="left_knee" coef="1"/>
    </fixed>
    <fixed name="right_hipknee">
      <joint joint="right_hip_y" coef="-1"/>
      <joint joint="right_knee" coef="1"/>
    </fixed>
  </tendon>

  <actuator>
    <motor name="abdomen_y" joint="abdomen_y" gear="100"/>
    <motor name="abdomen_z" joint="abdomen_z" gear="100"/>
    <motor name="abdomen_x" joint="abdomen_x" gear="100"/>
    <motor name="right_hip_x" joint="right_hip_x" gear="100"/>
    <motor name="right_hip_z" joint="right_hip_z" gear="100"/>
    <motor name="right_hip_y" joint="right_hip_y" gear="300"/>
    <motor name="right_knee" joint="right_knee" gear="200"/>
    <motor name="left_hip_x" joint="left_hip_x" gear="100"/>
    <motor name="left_hip_z" joint="left_hip_z" gear="100"/>
    <motor name="left_hip_y" joint="left_hip_y" gear="300"/>
    <motor name="left_knee" joint="left_knee" gear="200"/>
    <motor name="right_shoulder1" joint="right_shoulder1" gear="25"/>
    <motor name="right_shoulder2" joint="right_shoulder2" gear="25"/>
    <motor name="right_elbow" joint="right_elbow" gear="25"/>
    <motor name="left_shoulder1" joint="left_shoulder1" gear="25"/>
    <motor name="left_shoulder2" joint="left_shoulder2" gear="25"/>
    <motor name="left_elbow" joint="left_elbow" gear="25"/>
  </actuator>
</mujoco>
