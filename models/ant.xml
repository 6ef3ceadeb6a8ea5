<!--
  posa model: ant (four-legged walker with a free-floating torso).

  Reproduces the physical figures of the Gymnasium v4 Ant benchmark model:
    nq 15, nv 14, nu 8; total body mass 0.911 kg (sphere torso and capsule
    legs, density 5, mass from geometry); motor gears 150 x 8, control
    range [-1, 1]; timestep 0.01 s with RK4 (env frame skip 5).
  Generalized coordinates, in order: root free joint (x y z, quaternion),
  then hip_1 ankle_1 (front left), hip_2 ankle_2 (front right),
  hip_3 ankle_3 (back), hip_4 ankle_4 (right back).
  Actuator order differs from joint order (as in the benchmark):
  hip_4 ankle_4 hip_1 ankle_1 hip_2 ankle_2 hip_3 ankle_3.
  Hips range [-30, 30] deg, ankles 30..70 deg in magnitude; actuated joints
  have armature 1 and damping 1. Geoms: margin 0.01, friction 1 0.5 0.5,
  colliding only with the floor (conaffinity 0).
  Coordinates local to the parent body; angles in degrees.
-->
<mujoco model="ant">
  <compiler angle="degree" inertiafromgeom="true"/>
  <option timestep="0.01" integrator="RK4"/>

  <default>
    <joint limited="true" armature="1" damping="1"/>
    <geom material="self" type="capsule" size="0.08" contype="1" conaffinity="0" condim="3" density="5"
          friction="1 0.5 0.5" margin="0.01"/>
    <motor ctrllimited="true" ctrlrange="-1 1" gear="150"/>
    <default class="hip">
      <joint type="hinge" axis="0 0 1" pos="0 0 0" range="-30 30"/>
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
    <geom name="floor" material="floor" type="plane" size="40 40 40" conaffinity="1"/>

    <body name="torso" pos="0 0 0.75">
      <geom name="torso_geom" type="sphere" size="0.25" pos="0 0 0"/>
      <joint name="root" type="free" pos="0 0 0" limited="false" armature="0" damping="0" margin="0.01"/>

      <body name="front_left_leg" pos="0 0 0">
        <geom name="aux_1_geom" fromto="0 0 0  0.2 0.2 0"/>
        <body name="aux_1" pos="0.2 0.2 0">
          <joint name="hip_1" class="hip"/>
          <geom name="left_leg_geom" fromto="0 0 0  0.2 0.2 0"/>
          <body name="front_left_foot" pos="0.2 0.2 0">
            <joint name="ankle_1" type="hinge" axis="-1 1 0" pos="0 0 0" range="30 70"/>
            <geom name="left_ankle_geom" fromto="0 0 0  0.4 0.4 0"/>
          </body>
        </body>
      </body>

      <body name="front_right_leg" pos="0 0 0">
        <geom name="aux_2_geom" fromto="0 0 0  -0.2 0.2 0"/>
        <body name="aux_2" pos="-0.2 0.2 0">
          <joint name="hip_2" class="hip"/>
          <geom name="right_leg_geom" fromto="0 0 0  -0.2 0.2 0"/>
          <body name="front_right_foot" pos="-0.2 0.2 0">
            <joint name="ankle_2" type="hinge" axis="1 1 0" pos="0 0 0" range="-70 -30"/>
            <geom name="right_ankle_geom" fromto="0 0 0  -0.4 0.4 0"/>
          </body>
        </body>
      </body>

      <body name="back_leg" pos="0 0 0">
        <geom name="aux_3_geom" fromto="0 0 0  -0.2 -0.2 0"/>
        <body name="aux_3" pos="-0.2 -0.2 0">
          <joint name="hip_3" class="hip"/>
          <geom name="back_leg_geom" fromto="0 0 0  -0.2 -0.2 0"/>
          <body name="back_foot" pos="-0.2 -0.2 0">
            <joint name="ankle_3" type="hinge" axis="-1 1 0" pos="0 0 0" range="-70 -30"/>
            <geom name="third_ankle_geom" fromto="0 0 0  -0.4 -0.4 0"/>
          </body>
        </body>
      </body>

      <body name="right_back_leg" pos="0 0 0">
        <geom name="aux_4_geom" fromto="0 0 0  0.2 -0.2 0"/>
        <body name="aux_4" pos="0.2 -0.2 0">
          <joint name="hip_4" class="hip"/>
          <geom name="rightback_leg_geom" fromto="0 0 0  0.2 -0.2 0"/>
          <body name="right_back_foot" pos="0.2 -0.2 0">
            <joint name="ankle_4" type="hinge" axis="1 1 0" pos="0 0 0" range="30 70"/>
            <geom name="fourth_ankle_geom" fromto="0 0 0  0.4 -0.4 0"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="hip_4" joint="hip_4"/>
    <motor name="ankle_4" joint="ankle_4"/>
    <motor name="hip_1" joint="hip_1"/>
    <motor name="ankle_1" joint="ankle_1"/>
    <motor name="hip_2" joint="hip_2"/>
    <motor name="ankle_2" joint="ankle_2"/>
    <motor name="hip_3" joint="hip_3"/>
    <motor name="ankle_3" joint="ankle_3"/>
  </actuator>
</mujoco>
